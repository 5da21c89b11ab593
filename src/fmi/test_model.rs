//! The **plumbing model**: a rigid spherical double pendulum of two point masses in Cartesian
//! coordinates, integrated with the Arnold–Brüls generalized-α scheme on the index-3 DAE
//! (dynamics.md §2–§4). It exists to develop and test the FMI layer against a real, small model
//! with the same interface as the shell `Simulation`; it is not the shell double pendulum.
//!
//! Geometry (SI units, gravity along −z): body 1 is a massless rod A→B with a point mass m at B,
//! body 2 a massless rod B→D with a point mass m at D; the output C coincides with B (the two
//! shells of the real model share the joint line B–C). Each rod has the length of an octant's
//! corner-to-corner chord, L = R√2, and each mass is that of an octant shell,
//! m = ρ h (π R²/2). Start: at rest, A = (0,0,0), B = A + (L,0,0), D = B + (0,L,0).
//! E, ν and the mesh level are validated but do not enter a rigid model (V = 0).
//!
//! Constraints Φ₁ = ½(|x_B − A|² − L²), Φ₂ = ½(|x_D − x_B|² − L²); equations
//! M q'' + Φ_qᵀ λ = f_ext, Φ(q) = 0 at t_{n+1}. The inputs move over each `advance` as
//! [`crate::dynamics::inputs`] describes (the pivot continuously from where it is, the force at
//! D held or extrapolated), evaluated at the end of each internal step. Newton stops on the weighted norm of dynamics.md §3 with
//! atol = rtol = `tolerance`; at most [`MAX_NEWTON`] iterations.

use super::model::{AdvanceStats, CoSimModel, Outputs, Overrides, decode_state, encode_state};
use crate::dynamics::inputs::{StepInputs, Trajectory};
use crate::error::{Error, Result};
use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Newton iterations per internal step before the step counts as failed.
pub const MAX_NEWTON: usize = 25;

/// Physical and numerical parameters (paper §5.5 values as defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PendulumParams {
    pub young: f64,
    pub poisson: f64,
    pub density: f64,
    pub radius: f64,
    pub thickness: f64,
    pub gravity: f64,
    pub rho_inf: f64,
    pub max_step: f64,
    pub tolerance: f64,
    pub mesh_level: usize,
}

impl Default for PendulumParams {
    fn default() -> Self {
        PendulumParams {
            young: 6.825e7,
            poisson: 0.3,
            density: 7810.0,
            radius: 0.5,
            thickness: 0.01,
            gravity: 9.81,
            rho_inf: 0.9,
            max_step: 1e-3,
            tolerance: 1e-8,
            mesh_level: 2,
        }
    }
}

impl PendulumParams {
    /// Applies overrides and validates every value; errors name the parameter.
    pub fn with(mut self, o: &Overrides) -> Result<Self> {
        macro_rules! take {
            ($f:ident) => {
                if let Some(v) = o.$f {
                    self.$f = v;
                }
            };
        }
        take!(young);
        take!(poisson);
        take!(density);
        take!(radius);
        take!(thickness);
        take!(gravity);
        take!(rho_inf);
        take!(max_step);
        take!(tolerance);
        take!(mesh_level);
        self.validate()?;
        Ok(self)
    }

    /// These parameters as the FMU's scene defaults (the pivot starts at the origin).
    pub fn defaults(&self) -> Overrides {
        Overrides {
            young: Some(self.young),
            poisson: Some(self.poisson),
            density: Some(self.density),
            radius: Some(self.radius),
            thickness: Some(self.thickness),
            gravity: Some(self.gravity),
            rho_inf: Some(self.rho_inf),
            max_step: Some(self.max_step),
            tolerance: Some(self.tolerance),
            mesh_level: Some(self.mesh_level),
            pivot: Some([0.0; 3]),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, v: f64, why: &str| {
            Err(Error::Input(format!("parameter {name} = {v}: {why}")))
        };
        let checks: [(&str, f64, bool, &str); 9] = [
            ("young", self.young, self.young > 0.0, "must be > 0"),
            (
                "poisson",
                self.poisson,
                self.poisson > -1.0 && self.poisson < 0.5,
                "must be in (-1, 0.5)",
            ),
            ("density", self.density, self.density > 0.0, "must be > 0"),
            ("radius", self.radius, self.radius > 0.0, "must be > 0"),
            (
                "thickness",
                self.thickness,
                self.thickness > 0.0 && self.thickness < self.radius,
                "must be in (0, radius)",
            ),
            ("gravity", self.gravity, self.gravity >= 0.0, "must be >= 0"),
            (
                "rho_inf",
                self.rho_inf,
                (0.0..=1.0).contains(&self.rho_inf),
                "must be in [0, 1]",
            ),
            (
                "max_step",
                self.max_step,
                self.max_step > 0.0,
                "must be > 0",
            ),
            (
                "tolerance",
                self.tolerance,
                self.tolerance > 0.0 && self.tolerance < 1.0,
                "must be in (0, 1)",
            ),
        ];
        for (name, v, ok, why) in checks {
            if !v.is_finite() {
                return bad(name, v, "must be finite");
            }
            if !ok {
                return bad(name, v, why);
            }
        }
        if !(1..=16).contains(&self.mesh_level) {
            return Err(Error::Input(format!(
                "parameter mesh_level = {}: must be in 1..=16",
                self.mesh_level
            )));
        }
        Ok(())
    }

    /// Generalized-α coefficients (Chung–Hulbert convention): (α_m, α_f, β, γ).
    pub fn alpha(&self) -> (f64, f64, f64, f64) {
        let r = self.rho_inf;
        let am = (2.0 * r - 1.0) / (r + 1.0);
        let af = r / (r + 1.0);
        let g = 0.5 + af - am;
        let b = 0.25 * (g + 0.5) * (g + 0.5);
        (am, af, b, g)
    }

    /// Mass of each body (kg): one octant shell, ρ h π R² / 2.
    pub fn mass(&self) -> f64 {
        self.density * self.thickness * std::f64::consts::PI * self.radius * self.radius / 2.0
    }

    /// Rod length (m): the octant chord R√2.
    pub fn length(&self) -> f64 {
        self.radius * std::f64::consts::SQRT_2
    }
}

type V6 = SVector<f64, 6>;
type V2 = SVector<f64, 2>;

/// Everything the integrator carries from step to step (serialized for the FMU state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PendulumState {
    pub params: PendulumParams,
    pub t: f64,
    /// q = (x_B, x_D), v = q', qdd = q'', acc = the algorithmic acceleration a.
    pub q: [f64; 6],
    pub v: [f64; 6],
    pub qdd: [f64; 6],
    pub acc: [f64; 6],
    pub lambda: [f64; 2],
    /// The pivot used by the current state, and the inputs for the next advance.
    pub pivot: [f64; 3],
    pub pivot_input: [f64; 3],
    pub force_d: [f64; 3],
    pub total_steps: u64,
    pub last: AdvanceStats,
}

/// The plumbing model (see the module documentation).
#[derive(Clone, Debug)]
pub struct RigidDoublePendulum {
    s: PendulumState,
}

impl RigidDoublePendulum {
    /// Consistent start at rest (q''₀ and λ₀ from the index-1 system, a₀ = q''₀).
    pub fn new(params: PendulumParams) -> Result<Self> {
        params.validate()?;
        let l = params.length();
        let q = [l, 0.0, 0.0, l, l, 0.0];
        let mut s = PendulumState {
            params,
            t: 0.0,
            q,
            v: [0.0; 6],
            qdd: [0.0; 6],
            acc: [0.0; 6],
            lambda: [0.0; 2],
            pivot: [0.0; 3],
            pivot_input: [0.0; 3],
            force_d: [0.0; 3],
            total_steps: 0,
            last: AdvanceStats::default(),
        };
        let (qdd, lambda) = consistent_acceleration(&s)?;
        s.qdd = qdd.into();
        s.acc = s.qdd;
        s.lambda = lambda.into();
        Ok(RigidDoublePendulum { s })
    }

    /// Reads a plumbing scene: a JSON object with `"analysis": "dynamic"` and
    /// `"plumbing": "rigid-double-pendulum"` (nothing else is read); errors name the file,
    /// line and column.
    pub fn from_scene_file(path: &Path, o: &Overrides) -> Result<Self> {
        let (_, v) = super::model::read_scene(path)?;
        if v.get("analysis").and_then(|a| a.as_str()) != Some("dynamic") {
            return Err(Error::Input(format!(
                "{}: key \"analysis\" must be \"dynamic\"",
                path.display()
            )));
        }
        let mut m = Self::new(PendulumParams::default().with(o)?)?;
        if let Some(p) = o.pivot {
            // The start translated rigidly with the pivot.
            if let Some(x) = p.iter().find(|x| !x.is_finite()) {
                return Err(Error::Input(format!("pivot = {p:?}: {x} is not finite")));
            }
            for i in 0..6 {
                m.s.q[i] += p[i % 3];
            }
            m.s.pivot = p;
            m.s.pivot_input = p;
        }
        Ok(m)
    }

    pub fn state_ref(&self) -> &PendulumState {
        &self.s
    }

    /// One generalized-α step of size `h` (state unchanged on error).
    fn step(&mut self, h: f64) -> Result<usize> {
        let s = &self.s;
        let p = &s.params;
        let (am, af, beta, gamma) = p.alpha();
        let m = p.mass();
        let qn = V6::from(s.q);
        let vn = V6::from(s.v);
        let qddn = V6::from(s.qdd);
        let an = V6::from(s.acc);
        let a_pred = (af * qddn - am * an) / (1.0 - am);
        let mut qdd = V6::zeros();
        let mut v = vn + h * (1.0 - gamma) * an + h * gamma * a_pred;
        let mut q = qn + h * vn + h * h * (0.5 - beta) * an + h * h * beta * a_pred;
        let mut lam = V2::from(s.lambda);
        let bp = (1.0 - am) / (beta * h * h * (1.0 - af));
        let gp = gamma / (beta * h);
        let sc = 1.0 / bp;
        let f = external_force(s);
        let pivot = Vector3::from(s.pivot_input);
        let tol = p.tolerance;
        for it in 1..=MAX_NEWTON {
            let (phi, g) = constraints(&q, &pivot, p.length());
            let r = m * qdd + g.transpose() * lam - f;
            let mut k = SMatrix::<f64, 8, 8>::zeros();
            // s·S_t = s β' M + s K_geo, with K_geo = ∂(Gᵀλ)/∂q.
            let kg = geometric_stiffness(&lam);
            let st = sc * (bp * m * SMatrix::<f64, 6, 6>::identity() + kg);
            k.fixed_view_mut::<6, 6>(0, 0).copy_from(&st);
            k.fixed_view_mut::<6, 2>(0, 6).copy_from(&g.transpose());
            k.fixed_view_mut::<2, 6>(6, 0).copy_from(&g);
            let mut rhs = SVector::<f64, 8>::zeros();
            rhs.fixed_rows_mut::<6>(0).copy_from(&(-sc * r));
            rhs.fixed_rows_mut::<2>(6).copy_from(&(-phi));
            let x = k.lu().solve(&rhs).ok_or_else(|| {
                Error::Linalg(format!(
                    "pendulum: singular Newton matrix at t = {}, h = {h}",
                    s.t
                ))
            })?;
            let dq = x.fixed_rows::<6>(0).into_owned();
            let dlt = x.fixed_rows::<2>(6).into_owned();
            q += dq;
            v += gp * dq;
            qdd += bp * dq;
            lam += dlt / sc;
            if !(q.iter().chain(lam.iter()).all(|x| x.is_finite())) {
                return Err(Error::Linalg(format!(
                    "pendulum: non-finite Newton iterate at t = {}, h = {h}",
                    s.t
                )));
            }
            let mut err = 0.0;
            for i in 0..6 {
                err += (dq[i] / (tol + tol * (q[i] - qn[i]).abs())).powi(2);
            }
            for j in 0..2 {
                err += (dlt[j] / (tol + tol * (sc * lam[j]).abs())).powi(2);
            }
            if (err / 8.0).sqrt() <= 1.0 {
                let s = &mut self.s;
                s.q = q.into();
                s.v = v.into();
                s.qdd = qdd.into();
                s.acc = (a_pred + (1.0 - af) / (1.0 - am) * qdd).into();
                s.lambda = lam.into();
                s.pivot = s.pivot_input;
                s.total_steps += 1;
                return Ok(it);
            }
        }
        Err(Error::Linalg(format!(
            "pendulum: Newton did not converge in {MAX_NEWTON} iterations at t = {}, h = {h}",
            s.t
        )))
    }
}

fn external_force(s: &PendulumState) -> V6 {
    let mg = s.params.mass() * s.params.gravity;
    V6::from([0.0, 0.0, -mg, s.force_d[0], s.force_d[1], s.force_d[2] - mg])
}

/// Φ and Φ_q at q for pivot A and rod length l.
fn constraints(q: &V6, a: &Vector3<f64>, l: f64) -> (V2, SMatrix<f64, 2, 6>) {
    let b = Vector3::new(q[0], q[1], q[2]);
    let d = Vector3::new(q[3], q[4], q[5]);
    let e1 = b - a;
    let e2 = d - b;
    let phi = V2::new(
        0.5 * (e1.norm_squared() - l * l),
        0.5 * (e2.norm_squared() - l * l),
    );
    let mut g = SMatrix::<f64, 2, 6>::zeros();
    for i in 0..3 {
        g[(0, i)] = e1[i];
        g[(1, i)] = -e2[i];
        g[(1, 3 + i)] = e2[i];
    }
    (phi, g)
}

fn geometric_stiffness(lam: &V2) -> SMatrix<f64, 6, 6> {
    let mut k = SMatrix::<f64, 6, 6>::zeros();
    for i in 0..3 {
        k[(i, i)] = lam[0] + lam[1];
        k[(3 + i, 3 + i)] = lam[1];
        k[(i, 3 + i)] = -lam[1];
        k[(3 + i, i)] = -lam[1];
    }
    k
}

/// Solves [M Gᵀ; G 0](q'', λ) = (f, −Ġ q̇) at the current state.
fn consistent_acceleration(s: &PendulumState) -> Result<(V6, V2)> {
    let m = s.params.mass();
    let q = V6::from(s.q);
    let v = V6::from(s.v);
    let (_, g) = constraints(&q, &Vector3::from(s.pivot), s.params.length());
    let mut k = SMatrix::<f64, 8, 8>::zeros();
    k.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&(m * SMatrix::<f64, 6, 6>::identity()));
    k.fixed_view_mut::<6, 2>(0, 6).copy_from(&g.transpose());
    k.fixed_view_mut::<2, 6>(6, 0).copy_from(&g);
    let vb = Vector3::new(v[0], v[1], v[2]);
    let vd = Vector3::new(v[3], v[4], v[5]);
    let mut rhs = SVector::<f64, 8>::zeros();
    rhs.fixed_rows_mut::<6>(0).copy_from(&external_force(s));
    rhs[6] = -vb.norm_squared();
    rhs[7] = -(vd - vb).norm_squared();
    let x = k
        .lu()
        .solve(&rhs)
        .ok_or_else(|| Error::Linalg("pendulum: singular initial system".into()))?;
    Ok((
        x.fixed_rows::<6>(0).into_owned(),
        x.fixed_rows::<2>(6).into_owned(),
    ))
}

/// Number of equal internal steps for an interval `h` with maximum step `max_step`, robust to
/// `h` differing from a multiple of `max_step` in the last bits (fmi.md §7.6).
pub fn substeps(h: f64, max_step: f64) -> usize {
    ((h / max_step - 1e-6).ceil() as usize).max(1)
}

impl RigidDoublePendulum {
    /// One advance with the inputs of the step (see [`crate::dynamics::inputs`]); the state is
    /// unchanged on error.
    pub fn advance_with(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats> {
        inputs.validate()?;
        let t_start = self.s.t;
        let pivot = inputs
            .pivot
            .as_ref()
            .map(|p| Trajectory::continuous(t_start, h, self.s.pivot_input, p));
        let force = inputs
            .force_d
            .as_ref()
            .map(|f| Trajectory::held(t_start, h, f));
        // advance_along restores the state (inputs included) when a step fails.
        let st = self.advance_along(h, pivot.as_ref(), force.as_ref())?;
        if let Some(p) = &pivot {
            self.s.pivot_input = p.end();
            self.s.pivot = p.end();
        }
        if let Some(f) = &inputs.force_d {
            self.s.force_d = f.value;
        }
        Ok(st)
    }

    /// Internal steps from t to t + h; the inputs follow their trajectories (evaluated at the
    /// end of each internal step, where the index-3 equations hold).
    fn advance_along(
        &mut self,
        h: f64,
        pivot: Option<&Trajectory>,
        force: Option<&Trajectory>,
    ) -> Result<AdvanceStats> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(Error::Input(format!(
                "advance: step {h} must be finite and > 0"
            )));
        }
        let saved = self.s.clone();
        let max_step = self.s.params.max_step;
        let n = substeps(h, max_step);
        // Snap to max_step when h is a multiple of it up to last-bit jitter, so that masters
        // that compute communication points differently run the identical internal steps.
        let dt = if (h / n as f64 - max_step).abs() <= 1e-9 * max_step {
            max_step
        } else {
            h / n as f64
        };
        let t0 = self.s.t;
        let mut stats = AdvanceStats {
            steps: 0,
            newton_iterations: 0,
        };
        for i in 0..n {
            let t1 = t0 + (i + 1) as f64 * dt;
            if let Some(p) = pivot {
                self.s.pivot_input = p.at(t1);
            }
            if let Some(f) = force {
                self.s.force_d = f.at(t1);
            }
            match self.step(dt) {
                Ok(it) => {
                    stats.steps += 1;
                    stats.newton_iterations += it;
                    self.s.t = t0 + (i + 1) as f64 * dt;
                }
                Err(e) => {
                    self.s = saved;
                    return Err(e);
                }
            }
        }
        self.s.t = t0 + h;
        self.s.last = stats;
        Ok(stats)
    }
}

impl CoSimModel for RigidDoublePendulum {
    fn time(&self) -> f64 {
        self.s.t
    }
    fn num_dofs(&self) -> usize {
        6
    }
    fn advance(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats> {
        self.advance_with(h, inputs)
    }
    fn pivot_position(&self) -> [f64; 3] {
        self.s.pivot_input
    }
    fn force_d(&self) -> [f64; 3] {
        self.s.force_d
    }
    fn outputs(&self) -> Outputs {
        let s = &self.s;
        let m = s.params.mass();
        let g = s.params.gravity;
        let b = [s.q[0], s.q[1], s.q[2]];
        let d = [s.q[3], s.q[4], s.q[5]];
        let kinetic = 0.5 * m * s.v.iter().map(|x| x * x).sum::<f64>();
        let gravity_potential = m * g * (b[2] + d[2]);
        let a = Vector3::from(s.pivot);
        let e1 = Vector3::from(b) - a;
        let e2 = Vector3::from(d) - Vector3::from(b);
        let l = s.params.length();
        Outputs {
            pos_a: s.pivot,
            pos_b: b,
            pos_c: b,
            pos_d: d,
            vel_d: [s.v[3], s.v[4], s.v[5]],
            reaction_a: (-s.lambda[0] * e1).into(),
            kinetic,
            strain: 0.0,
            gravity_potential,
            total: kinetic + gravity_potential,
            constraint_violation: (e1.norm() - l).abs().max((e2.norm() - l).abs()),
            newton_iterations: s.last.newton_iterations,
            steps: s.last.steps,
        }
    }
    fn state(&self) -> Result<Vec<u8>> {
        encode_state(&self.s)
    }
    fn set_state(&mut self, b: &[u8]) -> Result<()> {
        let s: PendulumState = decode_state(b)?;
        if s.params != self.s.params {
            return Err(Error::Input(
                "FMU state: saved with other parameters than this model".into(),
            ));
        }
        self.s = s;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(p: PendulumParams, t_end: f64, h: f64) -> (RigidDoublePendulum, f64) {
        let mut m = RigidDoublePendulum::new(p).unwrap();
        let e0 = m.outputs().total;
        let mut worst: f64 = 0.0;
        let n = (t_end / h).round() as usize;
        for _ in 0..n {
            m.advance(h, &StepInputs::default()).unwrap();
            worst = worst.max((m.outputs().total - e0).abs());
        }
        (m, worst)
    }

    #[test]
    fn alpha_coefficients_at_rho_one() {
        let p = PendulumParams {
            rho_inf: 1.0,
            ..Default::default()
        };
        assert_eq!(p.alpha(), (0.5, 0.5, 0.25, 0.5));
    }

    #[test]
    fn energy_error_is_second_order_and_constraints_hold() {
        // Reference energy scale m g L; ρ∞ = 0.9 dissipates at O(h²) (dynamics.md §7).
        let p = PendulumParams::default();
        let scale = p.mass() * p.gravity * p.length();
        let mut errs = Vec::new();
        for h in [4e-3, 2e-3, 1e-3] {
            let p = PendulumParams {
                max_step: h,
                ..Default::default()
            };
            let (m, worst) = run(p, 0.5, h);
            let o = m.outputs();
            assert!(
                o.constraint_violation < 1e-9,
                "violation {}",
                o.constraint_violation
            );
            errs.push(worst / scale);
        }
        for w in errs.windows(2) {
            let rate = (w[0] / w[1]).log2();
            assert!(rate > 1.7 && rate < 2.5, "energy rates {errs:?}");
        }
        assert!(errs[2] < 1e-3, "{errs:?}");
    }

    #[test]
    fn hanging_reaction_is_total_weight() {
        // Start hanging straight down at rest: λ gives a vertical reaction of 2 m g.
        let p = PendulumParams::default();
        let mut m = RigidDoublePendulum::new(p.clone()).unwrap();
        let l = p.length();
        m.s.q = [0.0, 0.0, -l, 0.0, 0.0, -2.0 * l];
        let (qdd, lam) = consistent_acceleration(&m.s).unwrap();
        m.s.qdd = qdd.into();
        m.s.acc = m.s.qdd;
        m.s.lambda = lam.into();
        m.advance(0.01, &StepInputs::default()).unwrap();
        let o = m.outputs();
        let w = 2.0 * p.mass() * p.gravity;
        assert!((o.reaction_a[2] - w).abs() < 1e-8 * w, "{:?}", o.reaction_a);
        assert!(o.reaction_a[0].abs() < 1e-8 && o.reaction_a[1].abs() < 1e-8);
        assert!((o.pos_d[2] + 2.0 * l).abs() < 1e-12);
    }

    #[test]
    fn advance_substeps_tolerate_jitter_and_state_replays_bitwise() {
        assert_eq!(substeps(0.1, 1e-3), 100);
        assert_eq!(substeps(0.10000000000000003, 1e-3), 100);
        assert_eq!(substeps(0.09999999999999998, 1e-3), 100);
        assert_eq!(substeps(0.1005, 1e-3), 101);
        let mut m = RigidDoublePendulum::new(PendulumParams::default()).unwrap();
        m.advance(0.05, &StepInputs::default()).unwrap();
        let st = m.state().unwrap();
        m.advance(0.05, &StepInputs::default()).unwrap();
        let first = m.outputs();
        m.set_state(&st).unwrap();
        m.advance(0.05, &StepInputs::default()).unwrap();
        assert_eq!(m.outputs(), first);
    }

    #[test]
    fn failed_advance_leaves_state_unchanged() {
        let mut m = RigidDoublePendulum::new(PendulumParams::default()).unwrap();
        m.advance(0.01, &StepInputs::default()).unwrap();
        let before = m.s.clone();
        let huge = StepInputs {
            force_d: Some(crate::dynamics::inputs::InputSignal::held([1e308; 3])),
            ..Default::default()
        };
        assert!(m.advance(0.01, &huge).is_err());
        assert_eq!(m.s, before);
    }
}
