//! The stepping API used by `rkdms run` and the FMU: build from a scene, advance exactly to
//! t + h, read outputs, save and restore the complete state bit for bit.

use super::inputs::{StepInputs, Trajectory};
use super::joints::{BodyPoint, Joint};
use super::multibody::{BodyInput, Multibody, Rigid};
use crate::error::{Error, Result};
use crate::integrator::{
    Adaptive, DynamicSystem, GenAlpha, GenAlphaParams, Linearization, MatrixCoefficients, State,
    StepStats,
};
use crate::quadrature::Rule;
use crate::scene::common::build_body;
use crate::scene::dynamic::{DynamicScene, JointSpec, Param, PointSpec, RotationSpec, TargetSpec};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Counters of one [`Simulation::advance`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AdvanceStats {
    pub steps: usize,
    pub newton_iterations: usize,
}

/// Outputs at the current time (SI).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    pub pos_a: [f64; 3],
    pub pos_b: [f64; 3],
    pub pos_c: [f64; 3],
    pub pos_d: [f64; 3],
    pub vel_d: [f64; 3],
    /// Force of the ground on the body at A (N).
    pub reaction_a: [f64; 3],
    pub kinetic: f64,
    pub strain: f64,
    pub gravity_potential: f64,
    pub total: f64,
    /// max |Φ| (m).
    pub constraint_violation: f64,
    pub newton_iterations: usize,
    /// Internal steps of the last advance.
    pub steps: usize,
}

/// Everything needed to continue bit-identically.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    pub version: u32,
    pub state: State,
    /// Next adaptive step proposal (s).
    pub h_next: f64,
    pub step_count: u64,
    pub pivot: [f64; 3],
    pub force_d: [f64; 3],
    pub lin: Option<Linearization>,
    pub last: AdvanceStats,
}

pub const SIM_STATE_VERSION: u32 = 1;

/// A running dynamic scene.
pub struct Simulation {
    pub mb: Multibody,
    integ: GenAlpha,
    st: State,
    h_max: f64,
    adaptive: Option<Adaptive>,
    h_next: f64,
    step_count: u64,
    pivot_joint: usize,
    /// Named points A, B, C, D.
    pub named: [BodyPoint; 4],
    force_d: [f64; 3],
    last: AdvanceStats,
    /// Max |Δq| of the initial mass-weighted projection onto G q = g (m).
    pub initial_projection: f64,
    pub t_end: f64,
}

fn resolve(p: &Param, bbox: ([f64; 2], [f64; 2])) -> [f64; 2] {
    match p {
        Param::Param(x) => *x,
        Param::Fraction(f) => [
            bbox.0[0] + f[0] * (bbox.1[0] - bbox.0[0]),
            bbox.0[1] + f[1] * (bbox.1[1] - bbox.0[1]),
        ],
    }
}

/// Rotation taking the centred triangle `p` onto the similar centred triangle `q` (Kabsch,
/// proper rotation); an error if the shapes are not similar to 1e-6.
fn rotation_from_points(p: [[f64; 3]; 3], q: [[f64; 3]; 3], what: &str) -> Result<[[f64; 3]; 3]> {
    use nalgebra::{Matrix3, Vector3};
    let cen = |t: [[f64; 3]; 3]| {
        let c = (Vector3::from(t[0]) + Vector3::from(t[1]) + Vector3::from(t[2])) / 3.0;
        let v: Vec<Vector3<f64>> = t.iter().map(|x| Vector3::from(*x) - c).collect();
        let s = v.iter().map(|x| x.norm_squared()).sum::<f64>().sqrt();
        (v, s)
    };
    let (pv, ps) = cen(p);
    let (qv, qs) = cen(q);
    if !(ps > 0.0 && qs > 0.0 && ps.is_finite() && qs.is_finite()) {
        return Err(Error::Input(format!(
            "{what}: degenerate placement triangle"
        )));
    }
    let mut h = Matrix3::zeros();
    for k in 0..3 {
        h += (pv[k] / ps) * (qv[k] / qs).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let r = vt.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let mut err: f64 = 0.0;
    for k in 0..3 {
        err = err.max((r * (pv[k] / ps) - qv[k] / qs).norm());
    }
    if err > 1e-6 {
        return Err(Error::Input(format!(
            "{what}: the target triangle is not similar to the body points (misfit {err:.2e})"
        )));
    }
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = r[(i, j)];
        }
    }
    Ok(out)
}

impl Simulation {
    pub fn from_scene(scene: &DynamicScene, base: &Path) -> Result<Simulation> {
        scene.validate()?;
        let mut inputs: Vec<BodyInput> = Vec::new();
        let mut bboxes = Vec::new();
        let mut surfaces = Vec::new();
        let index = |name: &str| scene.bodies.iter().position(|b| b.name == name).unwrap();
        for bs in &scene.bodies {
            let body = build_body(
                &bs.mesh,
                &bs.map,
                &bs.basis,
                &bs.material,
                bs.control_points,
                base,
            )
            .map_err(|e| Error::Input(format!("bodies[{}]: {e}", bs.name)))?;
            let mesh = body.basis().mesh();
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for v in &mesh.vertices {
                lo = [lo[0].min(v.x), lo[1].min(v.y)];
                hi = [hi[0].max(v.x), hi[1].max(v.y)];
            }
            bboxes.push((lo, hi));
            surfaces.push(bs.map.build()?);
            // Default mass rule: exact cells-deg4 when the stiffness uses cells (same support
            // pattern); otherwise the stiffness rule itself, whose pattern holds the mass.
            let rule: Rule = match &bs.mass_quadrature {
                Some(s) => s.parse()?,
                None => match bs.basis.rule()? {
                    Rule::Cells { .. } | Rule::CellCentroids | Rule::Projected { .. } => {
                        Rule::Cells { degree: 4 }
                    }
                    r => r,
                },
            };
            let areal = bs.material.density.unwrap() * bs.material.thickness;
            inputs.push(BodyInput {
                name: bs.name.clone(),
                body,
                areal_density: areal,
                placement: Rigid::IDENTITY,
                mass_rule: rule,
            });
        }
        let point = |inputs: &[BodyInput], p: &PointSpec, what: &str| -> Result<BodyPoint> {
            let k = index(&p.body);
            BodyPoint::new(inputs[k].body.basis(), k, resolve(&p.at, bboxes[k]), what)
        };
        let flat =
            |x: &[[f64; 3]]| -> Vec<f64> { x.iter().flat_map(|v| v.iter().copied()).collect() };
        // Placements in body order (targets may refer to earlier bodies).
        for (k, bs) in scene.bodies.iter().enumerate() {
            let Some(pl) = &bs.placement else { continue };
            let what = format!("bodies[{}].placement", bs.name);
            let rot = match &pl.rotation {
                RotationSpec::Matrix(m) => {
                    let r = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
                    let e = (r * r.transpose() - nalgebra::Matrix3::identity()).norm();
                    if !(e < 1e-9 && r.determinant() > 0.0) {
                        return Err(Error::Input(format!(
                            "{what}.rotation: matrix is not a proper rotation (|RRᵀ − I| = {e:.2e})"
                        )));
                    }
                    *m
                }
                RotationSpec::Points { from, to } => {
                    let mut p = [[0.0; 3]; 3];
                    for i in 0..3 {
                        let x = resolve(&from[i], bboxes[k]);
                        p[i] = surfaces[k].position(&crate::geom::Vec2::new(x[0], x[1]));
                    }
                    rotation_from_points(p, *to, &what)?
                }
            };
            let anchor = BodyPoint::new(
                inputs[k].body.basis(),
                k,
                resolve(&pl.anchor, bboxes[k]),
                &format!("{what}.anchor"),
            )?;
            let local = anchor.position(&flat(&inputs[k].body.model.x0));
            let target = match &pl.to {
                TargetSpec::Position(p) => *p,
                TargetSpec::Point(ps) => {
                    let j = index(&ps.body);
                    if j >= k {
                        return Err(Error::Input(format!(
                            "{what}.to: body \"{}\" is not placed before \"{}\"",
                            ps.body, bs.name
                        )));
                    }
                    let tp = point(&inputs, ps, &format!("{what}.to"))?;
                    let q: Vec<f64> = inputs[j]
                        .body
                        .model
                        .x0
                        .iter()
                        .flat_map(|x| inputs[j].placement.apply(*x))
                        .collect();
                    tp.position(&q)
                }
            };
            let mut rigid = Rigid {
                rot,
                trans: [0.0; 3],
            };
            let moved = rigid.apply(local);
            rigid.trans = [
                target[0] - moved[0],
                target[1] - moved[1],
                target[2] - moved[2],
            ];
            inputs[k].placement = rigid;
        }
        // Joints (ground positions default to the placed initial position of the point).
        let mut joints = Vec::new();
        for (i, j) in scene.joints.iter().enumerate() {
            match j {
                JointSpec::Ground {
                    point: ps,
                    position,
                } => {
                    let p = point(&inputs, ps, &format!("joints[{i}].ground.point"))?;
                    let k = p.body;
                    let q: Vec<f64> = inputs[k]
                        .body
                        .model
                        .x0
                        .iter()
                        .flat_map(|x| inputs[k].placement.apply(*x))
                        .collect();
                    let pos = position.unwrap_or_else(|| p.position(&q));
                    joints.push(Joint::Ground {
                        point: p,
                        position: pos,
                    });
                }
                JointSpec::Bodies { a, b } => {
                    let pa = point(&inputs, a, &format!("joints[{i}].bodies.a"))?;
                    let pb = point(&inputs, b, &format!("joints[{i}].bodies.b"))?;
                    if pa.body == pb.body {
                        return Err(Error::Input(format!(
                            "joints[{i}]: both points are on body \"{}\"",
                            a.body
                        )));
                    }
                    joints.push(Joint::Bodies { a: pa, b: pb });
                }
            }
        }
        let mut named = Vec::new();
        for key in ["A", "B", "C", "D"] {
            let ps = scene.points.get(key).ok_or_else(|| {
                Error::Input(format!("points: the named point \"{key}\" is required"))
            })?;
            named.push(point(&inputs, ps, &format!("points.{key}"))?);
        }
        let named: [BodyPoint; 4] = named.try_into().unwrap();
        let pivot_joint = joints
            .iter()
            .position(|j| matches!(j, Joint::Ground { point, .. } if point.body == named[0].body && point.param == named[0].param))
            .ok_or_else(|| Error::Input("joints: point A must be the point of a ground joint (the pivot)".into()))?;
        let point_loads = vec![(named[3].clone(), [0.0; 3])];
        let mut mb = Multibody::new(inputs, joints, point_loads, [0.0, 0.0, -scene.gravity])
            .map_err(|e| Error::Input(format!("scene: {e}")))?;
        let it = &scene.integrator;
        let params = GenAlphaParams::from_rho_inf(it.rho_inf)?;
        let mut integ = GenAlpha::new(params, it.newton)?.with_scheme(it.scheme);
        // Mass-weighted projection of the placed configuration onto G q = g.
        let mut q0 = mb.initial_positions();
        let (n, m) = (mb.num_dofs(), mb.num_constraints());
        let mut phi = vec![0.0; m];
        mb.constraint(0.0, &q0, &mut phi)?;
        mb.factorize(
            0.0,
            &q0,
            &vec![0.0; n],
            &vec![0.0; m],
            MatrixCoefficients {
                c_m: 1.0,
                c_c: 0.0,
                c_k: 0.0,
            },
        )?;
        let mut dq = vec![0.0; n];
        phi.iter_mut().for_each(|x| *x = -*x);
        mb.solve(&mut dq, &mut phi)?;
        let initial_projection = dq.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        q0.iter_mut().zip(&dq).for_each(|(a, b)| *a += b);
        // Released from rest undeformed: the projected configuration is the reference.
        mb.set_reference(&q0)?;
        let st = integ.initialize(&mut mb, 0.0, q0, vec![0.0; n])?;
        Ok(Simulation {
            mb,
            integ,
            st,
            h_max: it.step,
            h_next: it.step,
            adaptive: it.adaptive,
            step_count: 0,
            pivot_joint,
            named,
            force_d: [0.0; 3],
            last: AdvanceStats::default(),
            initial_projection,
            t_end: it.t_end,
        })
    }

    /// The multibody system and the current state (for running another formulation on it).
    pub fn into_parts(self) -> (Multibody, State, GenAlpha) {
        (self.mb, self.st, self.integ)
    }

    pub fn time(&self) -> f64 {
        self.st.t
    }
    pub fn num_dofs(&self) -> usize {
        self.mb.num_dofs()
    }
    pub fn raw_state(&self) -> &State {
        &self.st
    }
    pub fn params(&self) -> GenAlphaParams {
        self.integ.params
    }
    /// How finely the multipliers (N) can be resolved at step h with the current iteration
    /// matrix (empty before the first factorization).
    pub fn multiplier_resolution(&self, h: f64) -> Vec<f64> {
        self.integ.multiplier_resolution(h)
    }

    /// Integrates exactly from time() to time() + h with internal generalized-α steps of at most
    /// the scene's max step: fixed steps use ceil(h / h_max (1 − 1e-12)) equal substeps (so h
    /// differing from a multiple in the last bits does not add a sliver step) and the end time
    /// is set to exactly time() + h; adaptive steps even out the last two. A failing substep is
    /// retried as 2, 4, 8 smaller ones. On Err the state is exactly as before the call.
    pub fn advance(&mut self, h: f64) -> Result<AdvanceStats> {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::Input(format!(
                "advance: h = {h} must be positive and finite"
            )));
        }
        let saved = self.state();
        match self.advance_inner(h) {
            Ok(s) => {
                self.last = s;
                Ok(s)
            }
            Err(e) => {
                self.set_state(&saved)?;
                Err(e)
            }
        }
    }

    /// [`Self::advance`] with inputs that move over the step (see [`super::inputs`]): the pivot
    /// follows a continuous trajectory from where it is, the force at D is held or
    /// extrapolated. After the step the pivot rests at the trajectory's end and the force at
    /// the value set. On Err the state (inputs included) is exactly as before the call.
    pub fn advance_with(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats> {
        inputs.validate()?;
        let t0 = self.st.t;
        let mut pivot_end = None;
        if let Some(p) = &inputs.pivot {
            let tr = Trajectory::continuous(t0, h, self.pivot_position(), p);
            pivot_end = Some(tr.end());
            self.mb.set_ground_motion(self.pivot_joint, tr)?;
        }
        if let Some(f) = &inputs.force_d {
            self.mb.set_load_motion(0, Trajectory::held(t0, h, f))?;
        }
        let r = self.advance(h);
        self.mb.clear_motion();
        // On Err, advance restored the state, pivot and force included.
        let s = r?;
        if let Some(p) = pivot_end {
            self.set_pivot_position(p);
        }
        if let Some(f) = &inputs.force_d {
            self.set_force_d(f.value);
        }
        Ok(s)
    }

    fn advance_inner(&mut self, h: f64) -> Result<AdvanceStats> {
        let t_target = self.st.t + h;
        let mut stats = AdvanceStats::default();
        let mut tot = StepStats::default();
        if let Some(ad) = self.adaptive {
            let mut remaining = h;
            while remaining > 0.0 {
                let mut try_h = self.h_next.min(self.h_max);
                let last = try_h >= remaining * (1.0 - 1e-9);
                if last {
                    try_h = remaining;
                } else if try_h > 0.5 * remaining {
                    try_h = 0.5 * remaining;
                }
                let (mut s1, used, next, st) =
                    self.integ
                        .step_adaptive(&mut self.mb, &self.st, try_h, remaining, &ad)?;
                remaining -= used;
                if used >= try_h && last || remaining <= 1e-12 * h {
                    s1.t = t_target;
                    remaining = 0.0;
                }
                self.st = s1;
                self.h_next = next;
                tot.add(&st);
            }
        } else {
            let k = ((h / self.h_max) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
            let hs = h / k as f64;
            for i in 0..k {
                let (mut s1, st) = self.step_robust(hs)?;
                if i + 1 == k {
                    s1.t = t_target;
                }
                self.st = s1;
                tot.add(&st);
            }
        }
        stats.steps = tot.steps;
        stats.newton_iterations = tot.iterations;
        self.step_count += stats.steps as u64;
        Ok(stats)
    }

    /// One step of `hs`; on Newton failure split into halves (up to 3 levels).
    fn step_robust(&mut self, hs: f64) -> Result<(State, StepStats)> {
        match self.integ.step(&mut self.mb, &self.st, hs) {
            Ok(r) => Ok(r),
            Err(e) => {
                let mut k = 2;
                let mut last = e;
                for _ in 0..3 {
                    let start = self.st.clone();
                    let h2 = hs / k as f64;
                    let mut cur = start.clone();
                    let mut tot = StepStats::default();
                    let mut ok = true;
                    for _ in 0..k {
                        match self.integ.step(&mut self.mb, &cur, h2) {
                            Ok((s1, st)) => {
                                cur = s1;
                                tot.add(&st);
                            }
                            Err(e2) => {
                                last = e2;
                                ok = false;
                                break;
                            }
                        }
                    }
                    if ok {
                        return Ok((cur, tot));
                    }
                    k *= 2;
                }
                Err(last)
            }
        }
    }

    /// Prescribed position of the ground point of the joint at A (m).
    pub fn set_pivot_position(&mut self, p: [f64; 3]) {
        // The pivot joint is a ground joint by construction.
        let _ = self.mb.set_ground_position(self.pivot_joint, p);
    }

    /// External dead force (N) at D.
    pub fn force_d(&self) -> [f64; 3] {
        self.force_d
    }

    /// Sets the external dead force (N) at D.
    pub fn set_force_d(&mut self, f: [f64; 3]) {
        self.force_d = f;
        self.mb.point_loads[0].1 = f;
    }

    pub fn pivot_position(&self) -> [f64; 3] {
        match &self.mb.joints[self.pivot_joint] {
            Joint::Ground { position, .. } => *position,
            _ => unreachable!("the pivot joint is a ground joint"),
        }
    }

    pub fn outputs(&self) -> Outputs {
        let q = &self.st.q;
        let pos = |k: usize| self.mb.point_position(&self.named[k], q);
        let (t, u, v) = (
            self.mb.kinetic(&self.st.v),
            self.mb.strain(q),
            self.mb.gravity_potential(q),
        );
        Outputs {
            pos_a: pos(0),
            pos_b: pos(1),
            pos_c: pos(2),
            pos_d: pos(3),
            vel_d: self.mb.point_position(&self.named[3], &self.st.v),
            reaction_a: self.mb.joint_force(self.pivot_joint, &self.st.lambda),
            kinetic: t,
            strain: u,
            gravity_potential: v,
            total: t + u + v,
            constraint_violation: self.mb.constraint_violation(q),
            newton_iterations: self.last.newton_iterations,
            steps: self.last.steps,
        }
    }

    /// Body `k` as a rigid body in the current configuration: its discrete mass, centroid and
    /// inertia about the centroid (kg, m, kg m²), from the consistent mass matrix.
    pub fn rigid_body(&self, k: usize) -> crate::dynamics::rigid::RigidBody {
        use nalgebra::{Matrix3, Vector3};
        let b = &self.mb.bodies[k];
        let x: Vec<[f64; 3]> = self.st.q[b.offset..b.offset + b.num_dofs()]
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let p = b.mass.properties(&x);
        let c = Vector3::from(p.centroid);
        let io = Matrix3::from_fn(|i, j| p.inertia[i][j]);
        crate::dynamics::rigid::RigidBody {
            mass: p.mass,
            centroid: c,
            inertia: io - p.mass * (Matrix3::identity() * c.norm_squared() - c * c.transpose()),
        }
    }

    pub fn state(&self) -> SimState {
        SimState {
            version: SIM_STATE_VERSION,
            state: self.st.clone(),
            h_next: self.h_next,
            step_count: self.step_count,
            pivot: self.pivot_position(),
            force_d: self.force_d,
            lin: self.integ.lin.clone(),
            last: self.last,
        }
    }

    /// Back to a saved state (usually the initial one) with another fixed step: what a fresh
    /// build of the same scene at `max_step` would do from there, without the set-up.
    pub fn restart(&mut self, s: &SimState, max_step: f64) -> Result<()> {
        if !(max_step.is_finite() && max_step > 0.0) {
            return Err(Error::Input(format!(
                "restart: max_step = {max_step} must be positive and finite"
            )));
        }
        self.set_state(s)?;
        self.h_max = max_step;
        self.h_next = max_step;
        Ok(())
    }

    pub fn set_state(&mut self, s: &SimState) -> Result<()> {
        if s.version != SIM_STATE_VERSION {
            return Err(Error::Input(format!(
                "state: version {} is not the supported version {SIM_STATE_VERSION}",
                s.version
            )));
        }
        let (n, m) = (self.mb.num_dofs(), self.mb.num_constraints());
        s.state.check(n, m)?;
        if !(s.h_next.is_finite() && s.h_next > 0.0) {
            return Err(Error::Input(format!(
                "state: h_next = {} must be positive",
                s.h_next
            )));
        }
        if s.pivot.iter().chain(&s.force_d).any(|x| !x.is_finite()) {
            return Err(Error::Input("state: non-finite input".into()));
        }
        if let Some(l) = &s.lin {
            if l.q.len() != n || l.v.len() != n || l.lambda.len() != m {
                return Err(Error::Input(
                    "state: Jacobian record has the wrong size".into(),
                ));
            }
            if l.q
                .iter()
                .chain(&l.v)
                .chain(&l.lambda)
                .any(|x| !x.is_finite())
            {
                return Err(Error::Input("state: Jacobian record is not finite".into()));
            }
        }
        if self.integ.lin != s.lin {
            self.integ.restore_jacobian(&mut self.mb, s.lin.clone())?;
        }
        self.st = s.state.clone();
        self.h_next = s.h_next;
        self.step_count = s.step_count;
        self.set_pivot_position(s.pivot);
        self.set_force_d(s.force_d);
        self.last = s.last;
        Ok(())
    }
}
