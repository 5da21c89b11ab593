//! `rkdms study dynamics`: mesh convergence of z_D(t) (Fig. 30), energy error against the step
//! (order), a work-precision chart (error of z_D against wall time over meshes and steps), a
//! stability map over (ρ∞, step), the stiff limit against the rigid reference
//! ([`crate::dynamics::rigid`]), the temporal frequency content of the deformation (why the
//! energy order is not clean at large steps) and the octant mass properties on fine meshes.
//! Results go to `docs/study/dynamics.{json,md}` and charts; `--only` re-runs some sections and
//! keeps the others from the saved JSON.

use crate::dynamics::rigid::{Hinge, RigidPendulum, RigidState};
use crate::dynamics::simulation::Simulation;
use crate::error::{Error, Result};
use crate::integrator::{Adaptive, ErrorEstimate, Predictor, Scheme, ToleranceScale};
use crate::plot::{Chart, Scale, Series};
use crate::scene::dynamic::{DynamicScene, Overrides};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct StudyOptions {
    pub meshes: Vec<usize>,
    pub steps: Vec<f64>,
    pub t_end: f64,
    /// Sampling interval of z_D (s); a multiple of every step.
    pub sample: f64,
    pub energy_steps: Vec<f64>,
    /// Simulated time of the energy runs (s).
    pub energy_t_end: f64,
    pub energy_rhos: Vec<f64>,
    pub stab_rhos: Vec<f64>,
    pub stab_steps: Vec<f64>,
    pub stab_mesh: usize,
    /// Stiff limit against the rigid reference: (mesh, Young's modulus factor).
    pub stiff: Vec<(usize, f64)>,
    pub stiff_step: f64,
    pub stiff_rho: f64,
    pub stiff_t_end: f64,
    /// Modal-energy analysis of the energy runs' mesh at this step and ρ∞.
    pub spectrum_step: f64,
    pub spectrum_rho: f64,
    /// Mesh levels of the octant mass-property convergence (one body, cells-deg4 mass rule).
    pub mass_levels: Vec<usize>,
    /// Cases of the `steps` section and its reference (same mesh as the scene).
    pub step_cases: Vec<StepCase>,
    pub step_reference: StepCase,
    pub steps_t_end: f64,
    /// Sections to run: any of [`SECTIONS`].
    pub sections: Vec<String>,
}

fn full_step_cases() -> Vec<StepCase> {
    let mut v = vec![StepCase {
        label: "gen-α ρ∞ = 0.9, h = 1 ms, Newton of before issue 13".into(),
        predictor: Predictor::ZeroAcceleration,
        scale: ToleranceScale::Component,
        ..StepCase::fixed(0.9, 0.001)
    }];
    for h in [0.001, 0.0005] {
        v.push(StepCase::fixed(0.9, h));
    }
    for h in [0.001, 0.0005, 0.008 / 24.0, 0.00025, 0.0002] {
        v.push(StepCase::fixed(1.0, h));
    }
    for h in [0.002, 0.001, 0.0005] {
        v.push(StepCase::energy(h));
    }
    v.push(StepCase {
        label: "adaptive ρ∞ = 0.9, rtol 1e-5, atol 1e-6 m, 50 µs ≤ h ≤ 1 ms".into(),
        adaptive: Some(Adaptive {
            atol: 1e-6,
            rtol: 1e-5,
            h_min: 5e-5,
            estimate: ErrorEstimate::Dofs,
            h_floor: None,
        }),
        ..StepCase::fixed(0.9, 0.001)
    });
    // Error estimated on the observed points (centres of mass, joints, D), issue 13 item 3.
    // Without a floor the estimate follows the elastic oscillation of the violent phase.
    v.push(StepCase::adaptive_energy(1e-6, ADAPTIVE_H_MAX, None));
    for (tol, floor) in [(1e-5, 0.001), (1e-6, 0.001), (1e-5, 0.0005)] {
        v.push(StepCase::adaptive_energy(tol, ADAPTIVE_H_MAX, Some(floor)));
    }
    v.push(StepCase::adaptive_alpha(1e-6, ADAPTIVE_H_MAX, Some(0.001)));
    v
}

/// Maximum step of the adaptive cases on the observed points (s).
pub const ADAPTIVE_H_MAX: f64 = 0.004;

pub const SECTIONS: [&str; 7] = [
    "grid",
    "energy",
    "stability",
    "stiff",
    "spectrum",
    "mass",
    "steps",
];

/// `--only redraw` runs nothing: the tables and charts are rewritten from the saved JSON.
pub const REDRAW: &str = "redraw";

fn floor_label(h_floor: Option<f64>) -> String {
    h_floor
        .map(|f| format!(", floor {:.1} ms", f * 1e3))
        .unwrap_or_default()
}

/// One integrator setting of the `steps` section (work-precision of the step choice on the
/// scene's own mesh).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepCase {
    pub label: String,
    pub rho_inf: f64,
    /// Fixed step, or the maximum step of the adaptive control (s).
    pub step: f64,
    #[serde(default)]
    pub adaptive: Option<Adaptive>,
    pub predictor: Predictor,
    pub scale: ToleranceScale,
    #[serde(default)]
    pub scheme: Scheme,
}

/// Adaptive steps with the error on the observed points, atol = rtol = `tol`, h ≥ 50 µs.
fn points_adaptive(tol: f64, h_floor: Option<f64>) -> Adaptive {
    Adaptive {
        atol: tol,
        rtol: tol,
        h_min: 5e-5,
        estimate: ErrorEstimate::Points,
        h_floor,
    }
}

impl StepCase {
    fn fixed(rho_inf: f64, step: f64) -> StepCase {
        StepCase {
            label: format!("gen-α ρ∞ = {rho_inf}, h = {:.3} ms", step * 1e3),
            rho_inf,
            step,
            adaptive: None,
            predictor: Predictor::default(),
            scale: ToleranceScale::default(),
            scheme: Scheme::GeneralizedAlpha,
        }
    }
    fn energy(step: f64) -> StepCase {
        StepCase {
            label: format!("energy-conserving, h = {:.3} ms", step * 1e3),
            scheme: Scheme::EnergyConserving,
            ..StepCase::fixed(1.0, step)
        }
    }
    /// Adaptive energy-conserving steps with the error on the observed points, atol = rtol =
    /// `tol`, 50 µs ≤ h ≤ `h_max`, accepted at `h_floor` whatever the estimate.
    pub fn adaptive_energy(tol: f64, h_max: f64, h_floor: Option<f64>) -> StepCase {
        StepCase {
            label: format!(
                "adaptive energy-conserving, points, tol {tol:e}, h ≤ {:.0} ms{}",
                h_max * 1e3,
                floor_label(h_floor)
            ),
            adaptive: Some(points_adaptive(tol, h_floor)),
            ..StepCase::energy(h_max)
        }
    }
    /// The same with generalized-α, ρ∞ = 0.9.
    pub fn adaptive_alpha(tol: f64, h_max: f64, h_floor: Option<f64>) -> StepCase {
        StepCase {
            label: format!(
                "adaptive gen-α ρ∞ = 0.9, points, tol {tol:e}, h ≤ {:.0} ms{}",
                h_max * 1e3,
                floor_label(h_floor)
            ),
            adaptive: Some(points_adaptive(tol, h_floor)),
            ..StepCase::fixed(0.9, h_max)
        }
    }
    /// Same integrator family and Newton options (the chart's series).
    fn family(&self) -> String {
        let mut f = match (self.scheme, self.adaptive) {
            (Scheme::EnergyConserving, Some(a)) => {
                format!("adaptive energy-conserving ({:?})", a.estimate)
            }
            (Scheme::EnergyConserving, None) => "energy-conserving".to_string(),
            (_, Some(a)) if a.estimate != ErrorEstimate::Dofs => {
                format!("adaptive ρ∞ = {} ({:?})", self.rho_inf, a.estimate)
            }
            (_, Some(a)) => format!("adaptive ρ∞ = {}, rtol {:e}", self.rho_inf, a.rtol),
            (_, None) => format!("gen-α ρ∞ = {}", self.rho_inf),
        };
        if self.predictor != Predictor::default() || self.scale != ToleranceScale::default() {
            f.push_str(&format!(
                " (Newton {:?} / {:?})",
                self.predictor, self.scale
            ));
        }
        f
    }
}

/// A run of the `steps` section: the case, the run, and max |z_D − z_D,ref| for t ≤
/// [`STEPS_ERROR_HORIZON`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepsRecord {
    pub case: StepCase,
    pub reference: bool,
    pub run: RunRecord,
    pub error_z_d: Option<f64>,
}

/// The z_D error of the `steps` section is measured for t ≤ this (s), where the runs at
/// different steps are still one trajectory (the motion is chaotic after about 1 s).
pub const STEPS_ERROR_HORIZON: f64 = 0.6;
/// Acceptance of issue 13: max |E − E0| / (m g R) over the run, and the z_D error (m).
pub const STEPS_MAX_DRIFT: f64 = 1e-2;
pub const STEPS_MAX_ERROR_Z_D: f64 = 5e-3;
/// Fixed-step settings may split at most this fraction of their steps (one in 200: with the
/// projected curvature the 1 ms step splits 2 of 2000 steps in the violent phase after 1 s).
pub const STEPS_MAX_SPLIT: f64 = 5e-3;

/// Fraction of the nominal steps t_reached / h of a fixed-step run that were split (each split
/// adds one step to the count).
pub fn split_fraction(r: &StepsRecord) -> f64 {
    let nominal = (r.run.t_reached / r.case.step).round().max(1.0);
    (r.run.steps as f64 - nominal).max(0.0) / nominal
}

/// Residual evaluations of a run (one per Newton iteration, plus one per step for the
/// energy-conserving scheme's ∇Π_n): the deterministic measure of work of the choice.
/// Counted by the model where recorded ([`RunRecord::residuals`]: also the iterations of
/// failed Newton attempts and of rejected adaptive steps, and the start); else from the counters.
pub fn residual_evaluations(r: &StepsRecord) -> usize {
    r.run.residuals.unwrap_or(
        r.run.newton
            + match r.case.scheme {
                Scheme::GeneralizedAlpha => 0,
                Scheme::EnergyConserving => r.run.steps,
            },
    )
}

/// The default integrator setting from the evidence: among the cases with the library's
/// default Newton options that ran to the end with energy drift below [`STEPS_MAX_DRIFT`]
/// and z_D error at most [`STEPS_MAX_ERROR_Z_D`], and, for fixed steps, split at most
/// [`STEPS_MAX_SPLIT`] of their steps (a Newton failure makes `Simulation` halve a step; the
/// failed attempt's iterations are counted in [`residual_evaluations`], but a real-time master
/// budgets per step, so a setting that only runs by splitting is out), the one with the
/// fewest [`residual_evaluations`]. None if no case passes.
pub fn choose_step_case(records: &[StepsRecord]) -> Option<&StepsRecord> {
    records
        .iter()
        .filter(|r| {
            !r.reference
                && r.run.failure.is_none()
                && r.case.predictor == Predictor::default()
                && r.case.scale == ToleranceScale::default()
                && r.run.max_energy_drift_rel < STEPS_MAX_DRIFT
                && r.error_z_d.is_some_and(|e| e <= STEPS_MAX_ERROR_Z_D)
                && (r.case.adaptive.is_some() || split_fraction(r) <= STEPS_MAX_SPLIT)
        })
        .min_by_key(|r| residual_evaluations(r))
}

impl StudyOptions {
    pub fn full() -> Self {
        StudyOptions {
            meshes: vec![2, 4, 8],
            steps: vec![0.004, 0.002, 0.001],
            t_end: 1.0,
            sample: 0.008,
            energy_steps: vec![0.004, 0.002, 0.001, 0.0005, 0.00025],
            energy_t_end: 2.0,
            energy_rhos: vec![0.9, 1.0, 0.6],
            stab_rhos: vec![0.0, 0.5, 0.8, 0.9, 1.0],
            stab_steps: vec![0.016, 0.008, 0.004, 0.002],
            stab_mesh: 2,
            stiff: vec![(2, 1e3), (2, 1e4), (4, 1e4)],
            stiff_step: 0.002,
            stiff_rho: 0.5,
            stiff_t_end: 1.0,
            spectrum_step: 0.00025,
            spectrum_rho: 0.9,
            mass_levels: vec![8, 16, 32, 48],
            step_cases: full_step_cases(),
            step_reference: StepCase::fixed(0.9, 0.00025),
            steps_t_end: 2.0,
            sections: SECTIONS.iter().map(|s| s.to_string()).collect(),
        }
    }
    pub fn quick() -> Self {
        StudyOptions {
            meshes: vec![2, 4],
            steps: vec![0.004, 0.002],
            t_end: 0.2,
            sample: 0.008,
            energy_steps: vec![0.004, 0.002],
            energy_t_end: 0.2,
            energy_rhos: vec![0.9],
            stab_rhos: vec![0.9, 1.0],
            stab_steps: vec![0.008, 0.004],
            stab_mesh: 2,
            stiff: vec![(2, 1e4)],
            stiff_step: 0.002,
            stiff_rho: 0.5,
            stiff_t_end: 0.2,
            spectrum_step: 0.001,
            spectrum_rho: 0.9,
            mass_levels: vec![2, 4],
            step_cases: vec![
                StepCase::fixed(0.9, 0.002),
                StepCase::fixed(1.0, 0.002),
                StepCase::energy(0.002),
            ],
            step_reference: StepCase::fixed(0.9, 0.001),
            steps_t_end: 0.2,
            sections: SECTIONS.iter().map(|s| s.to_string()).collect(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    pub mesh: usize,
    pub step: f64,
    pub rho_inf: f64,
    pub dofs: usize,
    pub wall_s: f64,
    pub steps: usize,
    pub newton: usize,
    /// Simulated time reached (= t_end unless failed).
    pub t_reached: f64,
    pub failure: Option<String>,
    pub max_energy_drift_rel: f64,
    /// E(t_end) − E(0), relative to m g R (negative = dissipation).
    pub final_energy_change_rel: f64,
    pub max_constraint_violation: f64,
    pub z_d: Vec<(f64, f64)>,
    /// E(1 s) − E(0) relative to m g R (runs of at least 1 s).
    #[serde(default)]
    pub energy_change_1s: Option<f64>,
    /// max_t |z_D − z_D,ref| (m), filled for the work-precision grid.
    pub error_z_d: Option<f64>,
    /// Residual evaluations counted by the model over the run, and up to
    /// [`STEPS_ERROR_HORIZON`] (with the wall time to there).
    #[serde(default)]
    pub residuals: Option<usize>,
    #[serde(default)]
    pub residuals_horizon: Option<usize>,
    #[serde(default)]
    pub wall_horizon_s: Option<f64>,
    /// Smallest and largest step taken (s).
    #[serde(default)]
    pub h_range: Option<(f64, f64)>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StudyReport {
    pub t_end: f64,
    pub grid: Vec<RunRecord>,
    /// max_t |z_D(n) − z_D(2n)| at the finest step, per successive mesh pair.
    pub mesh_differences: Vec<(usize, usize, f64)>,
    /// Simulated time of the energy runs (s).
    #[serde(default)]
    pub energy_t_end: f64,
    pub energy: Vec<RunRecord>,
    pub stability: Vec<RunRecord>,
    #[serde(default)]
    pub stiff: Vec<StiffLimit>,
    #[serde(default)]
    pub spectrum: Option<Spectrum>,
    #[serde(default)]
    pub mass: Vec<MassRecord>,
    /// Work-precision of the integrator settings on the scene's mesh.
    #[serde(default)]
    pub steps: Vec<StepsRecord>,
    #[serde(default)]
    pub steps_t_end: f64,
    /// Quadrature and membrane strain of the scene's bodies in the `steps` runs (the other
    /// sections may have been run on an earlier scene; their tables say nothing about it).
    #[serde(default)]
    pub steps_rule: String,
}

/// Mass properties of one discrete octant against the closed forms (benchmarks §5).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MassRecord {
    pub mesh: usize,
    pub nodes: usize,
    /// Relative errors: mass; centroid (max component / (R/2)); inertia about the sphere
    /// centre (max entry / I_xx).
    pub mass_rel: f64,
    pub centroid_rel: f64,
    pub inertia_rel: f64,
    /// Body build (basis, L² geometry fit) plus mass matrix.
    pub wall_s: f64,
}

/// Builds the first body of `scene` alone (own axes, no placement) at each level and compares
/// the mass properties of its mass matrix (cells-deg4 rule) with the octant's closed forms:
/// m = ρh πR²/2, centroid (R/2)(1,1,1), I_xx = (2/3) m R², I_xy = −2 m R²/(3π).
pub fn mass_convergence(
    scene: &DynamicScene,
    base: &Path,
    levels: &[usize],
) -> Result<Vec<MassRecord>> {
    use crate::scene::common::MapSpec;
    use std::f64::consts::PI;
    let mut out = Vec::new();
    for &n in levels {
        let mut s = scene.clone();
        s.apply(&Overrides {
            mesh_level: Some(n),
            ..Default::default()
        })?;
        let b = &s.bodies[0];
        let r = match b.map {
            MapSpec::Octant { radius } => radius,
            _ => {
                return Err(Error::Input(
                    "mass study: the first body must be an octant".into(),
                ));
            }
        };
        let rho_h = b.material.density.unwrap_or(0.0) * b.material.thickness;
        let tw = Instant::now();
        let mut basis = b.basis.clone();
        basis.quadrature = None;
        let body = crate::scene::common::build_body(
            &b.mesh,
            &b.map,
            &basis,
            &b.material,
            b.control_points,
            base,
        )?;
        let tab = body
            .basis
            .table(&crate::quadrature::Rule::Cells { degree: 4 })?;
        let mm = crate::dynamics::mass::MassMatrix::new(&body.model, &tab, rho_h)?;
        let p = mm.properties(&body.model.x0);
        let wall_s = tw.elapsed().as_secs_f64();
        let m = rho_h * PI * r * r / 2.0;
        let (ixx, ixy) = (2.0 / 3.0 * m * r * r, -2.0 * m * r * r / (3.0 * PI));
        let mut ei: f64 = 0.0;
        let mut ec: f64 = 0.0;
        for i in 0..3 {
            ec = ec.max((p.centroid[i] - r / 2.0).abs() / (r / 2.0));
            for j in 0..3 {
                let want = if i == j { ixx } else { ixy };
                ei = ei.max((p.inertia[i][j] - want).abs() / ixx);
            }
        }
        out.push(MassRecord {
            mesh: n,
            nodes: body.model.num_nodes(),
            mass_rel: (p.mass - m).abs() / m,
            centroid_rel: ec,
            inertia_rel: ei,
            wall_s,
        });
    }
    Ok(out)
}

fn one_run(
    scene: &DynamicScene,
    base: &Path,
    mesh: usize,
    step: f64,
    rho: f64,
    t_end: f64,
    sample: f64,
) -> Result<RunRecord> {
    let mut s = scene.clone();
    s.apply(&Overrides {
        mesh_level: Some(mesh),
        max_step: Some(step),
        rho_inf: Some(rho),
        ..Default::default()
    })?;
    record_run(&s, base, mesh, step, rho, t_end, sample)
}

/// Runs the prepared scene `s` to `t_end`, sampling every `sample` s.
fn record_run(
    s: &DynamicScene,
    base: &Path,
    mesh: usize,
    step: f64,
    rho: f64,
    t_end: f64,
    sample: f64,
) -> Result<RunRecord> {
    let mut sim = Simulation::from_scene(s, base)?;
    let mgr = sim.mb.total_mass() * s.gravity * crate::dynamics::run::radius_of(s);
    let o0 = sim.outputs();
    let e0 = o0.total;
    let mut rec = RunRecord {
        mesh,
        step,
        rho_inf: rho,
        dofs: sim.num_dofs(),
        wall_s: 0.0,
        steps: 0,
        newton: 0,
        t_reached: 0.0,
        failure: None,
        max_energy_drift_rel: 0.0,
        final_energy_change_rel: 0.0,
        max_constraint_violation: o0.constraint_violation,
        z_d: vec![(0.0, o0.pos_d[2])],
        energy_change_1s: None,
        error_z_d: None,
        residuals: None,
        residuals_horizon: None,
        wall_horizon_s: None,
        h_range: None,
    };
    let n = (t_end / sample).round() as usize;
    let r0 = sim.mb.times.residuals;
    let tw = Instant::now();
    for i in 0..n {
        match sim.advance((i + 1) as f64 * sample - sim.time()) {
            Ok(st) => {
                rec.steps += st.steps;
                rec.newton += st.newton_iterations;
                if st.steps > 0 {
                    let h = sample / st.steps as f64;
                    let (lo, hi) = rec.h_range.unwrap_or((h, h));
                    rec.h_range = Some((lo.min(h), hi.max(h)));
                }
                if ((i + 1) as f64 * sample - STEPS_ERROR_HORIZON).abs() < 0.5 * sample {
                    rec.residuals_horizon = Some(sim.mb.times.residuals - r0);
                    rec.wall_horizon_s = Some(tw.elapsed().as_secs_f64());
                }
            }
            Err(e) => {
                rec.failure = Some(e.to_string());
                break;
            }
        }
        let o = sim.outputs();
        let d = (o.total - e0) / mgr;
        rec.max_energy_drift_rel = rec.max_energy_drift_rel.max(d.abs());
        rec.final_energy_change_rel = d;
        rec.max_constraint_violation = rec.max_constraint_violation.max(o.constraint_violation);
        rec.z_d.push((sim.time(), o.pos_d[2]));
        if ((i + 1) as f64 * sample - 1.0).abs() < 0.5 * sample {
            rec.energy_change_1s = Some(d);
        }
        // Drift of the order of the whole energy scale: call it diverged and stop.
        if !d.is_finite() || d.abs() > 1.0 {
            rec.failure = Some(format!("energy error {d:.3e} m g R at t = {}", sim.time()));
            break;
        }
    }
    rec.wall_s = tw.elapsed().as_secs_f64();
    rec.t_reached = sim.time();
    rec.residuals = Some(sim.mb.times.residuals - r0);
    Ok(rec)
}

/// Runs every case of `o.step_cases` and the reference on the scene's mesh for
/// `o.steps_t_end`.
fn steps_section(
    scene: &DynamicScene,
    base: &Path,
    o: &StudyOptions,
    say: &dyn Fn(String),
) -> Result<Vec<StepsRecord>> {
    let mesh = match scene.bodies.first().map(|b| &b.mesh) {
        Some(crate::scene::common::MeshSpec::Triangle { n, .. }) => *n,
        _ => 0,
    };
    let run_case = |c: &StepCase, reference: bool| -> Result<StepsRecord> {
        let mut s = scene.clone();
        s.integrator.rho_inf = c.rho_inf;
        s.integrator.step = c.step;
        s.integrator.adaptive = c.adaptive;
        s.integrator.newton.predictor = c.predictor;
        s.integrator.newton.scale = c.scale;
        s.integrator.scheme = c.scheme;
        s.validate()?;
        let run = record_run(&s, base, mesh, c.step, c.rho_inf, o.steps_t_end, o.sample)?;
        say(format!(
            "steps {}: {:.1} s wall, {} steps, {:.2} Newton/step, drift {:.3e}, failure {:?}",
            c.label,
            run.wall_s,
            run.steps,
            run.newton as f64 / run.steps.max(1) as f64,
            run.max_energy_drift_rel,
            run.failure
        ));
        Ok(StepsRecord {
            case: c.clone(),
            reference,
            run,
            error_z_d: None,
        })
    };
    let reference = run_case(&o.step_reference, true)?;
    let within = |z: &[(f64, f64)]| -> Vec<(f64, f64)> {
        z.iter()
            .copied()
            .filter(|p| p.0 <= STEPS_ERROR_HORIZON + 1e-9)
            .collect()
    };
    let zr = within(&reference.run.z_d);
    let mut out = Vec::new();
    for c in &o.step_cases {
        let mut r = run_case(c, false)?;
        let z = within(&r.run.z_d);
        if r.run.failure.is_none() && z.len() == zr.len() {
            r.error_z_d = Some(max_diff(&z, &zr));
        }
        out.push(r);
    }
    out.push(reference);
    Ok(out)
}

fn max_diff(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.1 - y.1).abs())
        .fold(0.0, f64::max)
}

/// Runs the sections of `o.sections`; the others are taken from `prev` (a saved report) when
/// given, else left empty.
pub fn run(
    scene: &DynamicScene,
    base: &Path,
    o: &StudyOptions,
    log: bool,
    prev: Option<StudyReport>,
) -> Result<StudyReport> {
    let say = |m: String| {
        if log {
            eprintln!("{m}");
        }
    };
    for s in &o.sections {
        if !SECTIONS.contains(&s.as_str()) && s != REDRAW {
            return Err(Error::Input(format!(
                "study dynamics: unknown section \"{s}\" (one of {SECTIONS:?}, or \"{REDRAW}\")"
            )));
        }
    }
    let on = |s: &str| o.sections.iter().any(|x| x == s);
    let mut rep = prev.unwrap_or(StudyReport {
        t_end: o.t_end,
        grid: Vec::new(),
        mesh_differences: Vec::new(),
        energy_t_end: o.energy_t_end,
        energy: Vec::new(),
        stability: Vec::new(),
        stiff: Vec::new(),
        spectrum: None,
        mass: Vec::new(),
        steps: Vec::new(),
        steps_t_end: o.steps_t_end,
        steps_rule: String::new(),
    });
    let rho = scene.integrator.rho_inf;
    if on("grid") {
        let mut grid = Vec::new();
        for &m in &o.meshes {
            for &h in &o.steps {
                let r = one_run(scene, base, m, h, rho, o.t_end, o.sample)?;
                say(format!(
                    "grid n = {m}, h = {h}: {:.1} s wall, drift {:.3e}, failure {:?}",
                    r.wall_s, r.max_energy_drift_rel, r.failure
                ));
                grid.push(r);
            }
        }
        // Reference: finest mesh, finest step.
        let (mf, hf) = (
            *o.meshes
                .last()
                .ok_or_else(|| Error::Input("no meshes".into()))?,
            *o.steps
                .last()
                .ok_or_else(|| Error::Input("no steps".into()))?,
        );
        let reference = grid
            .iter()
            .find(|r| r.mesh == mf && r.step == hf)
            .map(|r| r.z_d.clone())
            .unwrap();
        for r in &mut grid {
            if r.failure.is_none() && !(r.mesh == mf && r.step == hf) {
                r.error_z_d = Some(max_diff(&r.z_d, &reference));
            }
        }
        let mut mesh_differences = Vec::new();
        for w in o.meshes.windows(2) {
            let a = grid
                .iter()
                .find(|r| r.mesh == w[0] && r.step == hf)
                .unwrap();
            let b = grid
                .iter()
                .find(|r| r.mesh == w[1] && r.step == hf)
                .unwrap();
            mesh_differences.push((w[0], w[1], max_diff(&a.z_d, &b.z_d)));
        }
        rep.t_end = o.t_end;
        rep.grid = grid;
        rep.mesh_differences = mesh_differences;
    }
    if on("energy") {
        let mut energy = Vec::new();
        for &rh in &o.energy_rhos {
            for &h in &o.energy_steps {
                let r = one_run(scene, base, o.meshes[0], h, rh, o.energy_t_end, o.sample)?;
                say(format!(
                    "energy rho {rh}, h = {h}: drift {:.3e} ({:.1} s)",
                    r.max_energy_drift_rel, r.wall_s
                ));
                energy.push(r);
            }
        }
        rep.energy_t_end = o.energy_t_end;
        rep.energy = energy;
    }
    if on("stability") {
        let mut stability = Vec::new();
        for &rh in &o.stab_rhos {
            for &h in &o.stab_steps {
                let r = one_run(scene, base, o.stab_mesh, h, rh, o.t_end, o.sample.max(h))?;
                say(format!(
                    "stability rho {rh}, h = {h}: drift {:.3e}, failure {:?}",
                    r.max_energy_drift_rel, r.failure
                ));
                stability.push(r);
            }
        }
        rep.stability = stability;
    }
    if on("stiff") {
        let mut stiff = Vec::new();
        for &(m, f) in &o.stiff {
            let r = stiff_limit(
                scene,
                base,
                m,
                f,
                o.stiff_step,
                o.stiff_rho,
                o.stiff_t_end,
                0.01,
            )?;
            say(format!(
                "stiff n = {m}, E x {f}: max |dz| {:.3e} (closed form), {:.3e} (discrete rigid)",
                r.max_dz_closed_form, r.max_dz_discrete
            ));
            stiff.push(r);
        }
        rep.stiff = stiff;
    }
    if on("mass") {
        rep.mass = mass_convergence(scene, base, &o.mass_levels)?;
        for r in &rep.mass {
            say(format!(
                "mass n = {}: {:.2e} / {:.2e} / {:.2e} ({:.1} s)",
                r.mesh, r.mass_rel, r.centroid_rel, r.inertia_rel, r.wall_s
            ));
        }
    }
    if on("steps") {
        rep.steps = steps_section(scene, base, o, &say)?;
        rep.steps_t_end = o.steps_t_end;
        rep.steps_rule = scene
            .bodies
            .iter()
            .map(|b| {
                format!(
                    "{} quadrature `{}`, membrane strain `{}`",
                    b.name,
                    b.basis.quadrature.as_deref().unwrap_or("default"),
                    b.basis.membrane_strain
                )
            })
            .collect::<Vec<_>>()
            .join("; ");
    }
    if on("spectrum") {
        let predict: Vec<(f64, f64)> = o
            .energy_rhos
            .iter()
            .flat_map(|&r| o.energy_steps.iter().map(move |&h| (r, h)))
            .collect();
        let sp = spectrum(
            scene,
            base,
            o.meshes[0],
            o.spectrum_step,
            o.spectrum_rho,
            o.energy_t_end,
            &predict,
        )?;
        say(format!(
            "spectrum: omega {:.1} .. {:.1} rad/s",
            sp.omega_first, sp.omega_max
        ));
        rep.spectrum = Some(sp);
    }
    Ok(rep)
}

/// Writes `dynamics.json`, `dynamics.md` and the charts into `out`.
pub fn write(report: &StudyReport, out: &Path) -> Result<()> {
    let distinct = |v: Vec<f64>| {
        let mut u: Vec<f64> = Vec::new();
        for x in v {
            if !u.contains(&x) {
                u.push(x);
            }
        }
        u
    };
    let meshes: Vec<usize> = distinct(report.grid.iter().map(|r| r.mesh as f64).collect())
        .into_iter()
        .map(|x| x as usize)
        .collect();
    let energy_rhos = distinct(report.energy.iter().map(|r| r.rho_inf).collect());
    let stab_rhos = distinct(report.stability.iter().map(|r| r.rho_inf).collect());
    std::fs::create_dir_all(out).map_err(|e| Error::Io {
        path: out.display().to_string(),
        msg: e.to_string(),
    })?;
    let io = |p: &Path, e: std::io::Error| Error::Io {
        path: p.display().to_string(),
        msg: e.to_string(),
    };
    let pj = out.join("dynamics.json");
    std::fs::write(&pj, serde_json::to_string_pretty(report).unwrap()).map_err(|e| io(&pj, e))?;
    // Fig. 30: z_D(t) per mesh at the finest step.
    let hf = report
        .grid
        .iter()
        .map(|r| r.step)
        .fold(f64::INFINITY, f64::min);
    let mut c = Chart::new(
        "z of D per mesh (n×n×6 per shell)",
        "t (s)",
        "z_D (m)",
        Scale::Linear,
        Scale::Linear,
    );
    for r in report.grid.iter().filter(|r| r.step == hf) {
        c.series.push(Series {
            marker: false,
            ..Series::new(format!("n = {}", r.mesh), r.z_d.clone())
        });
    }
    if !c.series.is_empty() {
        c.write(&out.join("dynamics.z_d"))?;
    }
    // Work-precision.
    let mut c = Chart::new(
        "Work-precision: max |z_D − z_D,ref| against wall time",
        "wall time (s)",
        "error (m)",
        Scale::Log10,
        Scale::Log10,
    );
    for &m in &meshes {
        let pts: Vec<(f64, f64)> = report
            .grid
            .iter()
            .filter(|r| r.mesh == m)
            .filter_map(|r| r.error_z_d.filter(|e| *e > 0.0).map(|e| (r.wall_s, e)))
            .collect();
        if !pts.is_empty() {
            c.series.push(Series::new(format!("n = {m}"), pts));
        }
    }
    if !c.series.is_empty() {
        c.write(&out.join("dynamics.work_precision"))?;
    }
    // Energy error against step.
    let mut c = Chart::new(
        "max |E(t) − E(0)| / (m g R)",
        "h (s)",
        "energy error",
        Scale::Log10,
        Scale::Log10,
    );
    for &rh in &energy_rhos {
        let pts: Vec<(f64, f64)> = report
            .energy
            .iter()
            .filter(|r| r.rho_inf == rh && r.failure.is_none())
            .map(|r| (r.step, r.max_energy_drift_rel))
            .collect();
        c.series.push(Series::new(format!("rho_inf = {rh}"), pts));
    }
    c.reference_slopes.push((2.0, "O(h^2)".into()));
    if !c.series.is_empty() {
        c.write(&out.join("dynamics.energy"))?;
    }
    // Stability map as a chart: drift per (ρ∞, h); failures at 1.
    let mut c = Chart::new(
        "Stability map: max energy error (1 = diverged)",
        "h (s)",
        "max |ΔE| / (m g R)",
        Scale::Log10,
        Scale::Log10,
    );
    for &rh in &stab_rhos {
        let pts: Vec<(f64, f64)> = report
            .stability
            .iter()
            .filter(|r| r.rho_inf == rh)
            .map(|r| {
                (
                    r.step,
                    if r.failure.is_some() {
                        1.0
                    } else {
                        r.max_energy_drift_rel.max(1e-12)
                    },
                )
            })
            .collect();
        c.series.push(Series::new(format!("rho_inf = {rh}"), pts));
    }
    if !c.series.is_empty() {
        c.write(&out.join("dynamics.stability"))?;
    }
    // Work-precision of the integrator settings: energy error and z_D error against wall time.
    let families = {
        let mut f: Vec<String> = Vec::new();
        for r in report.steps.iter().filter(|r| !r.reference) {
            let k = r.case.family();
            if !f.contains(&k) {
                f.push(k);
            }
        }
        f
    };
    for (name, title, xlabel, ylabel, pick) in [
        (
            "dynamics.steps_energy",
            "Integrator settings: max |E − E0| / (m g R) against wall time",
            "wall time (s)",
            "energy error",
            0usize,
        ),
        (
            "dynamics.steps_z_d",
            "Integrator settings: max |z_D − z_D,ref| (t ≤ 0.6 s) against wall time",
            "wall time (s)",
            "z_D error (m)",
            1,
        ),
        (
            "dynamics.steps_energy_work",
            "Integrator settings: max |E − E0| / (m g R) over 2 s against residual evaluations",
            "residual evaluations (2 s)",
            "energy error",
            2,
        ),
        (
            "dynamics.steps_z_d_work",
            "Integrator settings: max |z_D − z_D,ref| (t ≤ 0.6 s) against residual evaluations to 0.6 s",
            "residual evaluations (0.6 s)",
            "z_D error (m)",
            3,
        ),
    ] {
        let mut c = Chart::new(title, xlabel, ylabel, Scale::Log10, Scale::Log10);
        for f in &families {
            let pts: Vec<(f64, f64)> = report
                .steps
                .iter()
                .filter(|r| !r.reference && r.case.family() == *f && r.run.failure.is_none())
                .filter_map(|r| {
                    let y = if pick % 2 == 0 {
                        Some(r.run.max_energy_drift_rel)
                    } else {
                        r.error_z_d
                    };
                    let x = match pick {
                        0 | 1 => Some(r.run.wall_s),
                        2 => Some(residual_evaluations(r) as f64),
                        _ => r.run.residuals_horizon.map(|x| x as f64),
                    };
                    y.filter(|y| *y > 0.0).zip(x).map(|(y, x)| (x, y))
                })
                .collect();
            if !pts.is_empty() {
                c.series.push(Series::new(f.clone(), pts));
            }
        }
        if !c.series.is_empty() {
            c.write(&out.join(name))?;
        }
    }
    // Markdown tables.
    let mut md = String::from("# Dynamics study (double pendulum of two octant shells)\n\n");
    md.push_str(&format!("Command: `rkdms study dynamics`; simulated time {} s per grid and stability run, {} s per energy run.\n\n", report.t_end, report.energy_t_end));
    md.push_str("## Grid (mesh × step)\n\n| n | dofs | h (s) | wall (s) | Newton/step | max drift/(mgR) | E(t_end)−E(0) | max |Φ| (m) | err z_D (m) | failure |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &report.grid {
        md.push_str(&format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.3e} | {:.3e} | {:.1e} | {} | {} |\n",
            r.mesh,
            r.dofs,
            r.step,
            r.wall_s,
            r.newton as f64 / r.steps.max(1) as f64,
            r.max_energy_drift_rel,
            r.final_energy_change_rel,
            r.max_constraint_violation,
            r.error_z_d
                .map(|e| format!("{e:.3e}"))
                .unwrap_or("ref".into()),
            r.failure.as_deref().unwrap_or("")
        ));
    }
    md.push_str("\n## Successive meshes: max_t |z_D(n) − z_D(2n)| at the finest step\n\n| n | 2n | difference (m) |\n|---|---|---|\n");
    for (a, b, d) in &report.mesh_differences {
        md.push_str(&format!("| {a} | {b} | {d:.3e} |\n"));
    }
    md.push_str("\n## Energy error against step\n\nrate = log₂ of the drift ratio per halving of h. From the spectrum section: share of the deformation kinetic energy at ωh > 1, and the loss predicted from it and the spectral radius ρ(ωh).\n\n| ρ∞ | h (s) | max drift/(mgR) | E(t_end)−E(0) | E(1 s)−E(0) | rate | share ωh > 1 | predicted loss/(mgR) |\n|---|---|---|---|---|---|---|---|\n");
    let predicted = |rho: f64, h: f64| {
        report
            .spectrum
            .as_ref()
            .and_then(|s| {
                s.predicted
                    .iter()
                    .find(|p| p.0 == rho && p.1 == h)
                    .map(|p| format!("{:.2e} | {:.3e}", p.2, p.3))
            })
            .unwrap_or(" | ".into())
    };
    let mut prev: Option<(f64, f64, f64)> = None;
    for r in &report.energy {
        let rate = match prev {
            Some((rh, h, e)) if rh == r.rho_inf => format!(
                "{:.2}",
                (e / r.max_energy_drift_rel).ln() / (h / r.step).ln()
            ),
            _ => String::new(),
        };
        md.push_str(&format!(
            "| {} | {} | {:.3e} | {:.3e} | {} | {rate} | {} |\n",
            r.rho_inf,
            r.step,
            r.max_energy_drift_rel,
            r.final_energy_change_rel,
            r.energy_change_1s
                .map(|e| format!("{e:.3e}"))
                .unwrap_or_default(),
            predicted(r.rho_inf, r.step)
        ));
        prev = Some((r.rho_inf, r.step, r.max_energy_drift_rel));
    }
    md.push_str("\n## Stability map\n\n| ρ∞ | h (s) | max drift/(mgR) | t reached | failure |\n|---|---|---|---|---|\n");
    for r in &report.stability {
        md.push_str(&format!(
            "| {} | {} | {:.3e} | {:.3} | {} |\n",
            r.rho_inf,
            r.step,
            r.max_energy_drift_rel,
            r.t_reached,
            r.failure.as_deref().unwrap_or("")
        ));
    }
    if !report.stiff.is_empty() {
        md.push_str("\n## Stiff limit against the rigid double pendulum\n\nFlexible model with E scaled up against `dynamics::rigid` (RK4, h = 1e-4 s): closed-form octants, and a rigid model of the discrete bodies (mass properties from their mass matrices, joints at their discrete corners). max_t |Δz_D| over the run; elastic sag estimate 2 U_max/(m g).\n\n| n | E factor | h (s) | ρ∞ | t_end (s) | vs closed form (m) | vs discrete rigid (m) | rigid vs rigid (m) | max U/(mgR) | sag 2U/(mg) (m) | wall (s) |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in &report.stiff {
            md.push_str(&format!(
                "| {} | {:e} | {} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.2e} | {:.1} |\n",
                r.mesh,
                r.young_scale,
                r.step,
                r.rho_inf,
                r.t_end,
                r.max_dz_closed_form,
                r.max_dz_discrete,
                r.max_dz_rigid_models,
                r.max_strain_rel,
                // U = u m g R, sag = 2 U/(m g) = 2 u R with R = 0.5 m.
                2.0 * r.max_strain_rel * 0.5,
                r.wall_s
            ));
        }
    }
    if !report.mass.is_empty() {
        md.push_str("\n## Octant mass properties against the closed forms\n\nOne body in its own axes, mass matrix on cells-deg4 (exact for the products of the basis on flat cells; its own quadrature error is 2e-10), L² geometry fit. Relative errors; wall time of body build + mass matrix.\n\n| n | nodes | mass | centroid | inertia | wall (s) |\n|---|---|---|---|---|---|\n");
        for r in &report.mass {
            md.push_str(&format!(
                "| {} | {} | {:.2e} | {:.2e} | {:.2e} | {:.1} |\n",
                r.mesh, r.nodes, r.mass_rel, r.centroid_rel, r.inertia_rel, r.wall_s
            ));
        }
    }
    if let Some(sp) = &report.spectrum {
        md.push_str(&format!(
            "\n## Temporal frequency content of the deformation (n = {}, h = {} s, ρ∞ = {}, {} s)\n\nFree-free elastic modes of one body: ω = {:.1} … {:.1} rad/s. Deformation kinetic energy (velocity aligned back onto the reference, projected on the elastic modes) averaged over the run: {:.3e} J; its share per band of temporal angular frequency (Hann-windowed DFT at every step):\n\n| ω from (rad/s) | to (rad/s) | share |\n|---|---|---|\n",
            sp.mesh, sp.step, sp.rho_inf, sp.t_end, sp.omega_first, sp.omega_max, sp.mean_kinetic
        ));
        for b in &sp.bands {
            md.push_str(&format!("| {:.1} | {:.1} | {:.2e} |\n", b.0, b.1, b.2));
        }
        md.push_str(&format!(
            "\n90 %, 99 %, 99.9 % of it lie below ω = {:.0}, {:.0}, {:.0} rad/s.\n",
            sp.quantiles[0], sp.quantiles[1], sp.quantiles[2]
        ));
    }
    if !report.steps.is_empty() {
        md.push_str(&format!(
            "\n## Integrator settings (scene mesh, {} s): work-precision\n\nScene bodies: {}.\n\nEach run from `rkdms study dynamics --only steps`, one after the other in one process (wall times comparable within this table only). z_D error: max |z_D − z_D,ref| for t ≤ {STEPS_ERROR_HORIZON} s against the reference row. Charts against wall time: `dynamics.steps_energy.svg`, `dynamics.steps_z_d.svg`; against residual evaluations (counted by the model, failed and rejected attempts included): `dynamics.steps_energy_work.svg` (2 s), `dynamics.steps_z_d_work.svg` (to 0.6 s). h range: smallest and largest mean step over the 8 ms sampling windows.\n\n| setting | steps | Newton/step | residual evaluations | to 0.6 s | wall (s) | to 0.6 s | h range (ms) | max drift/(mgR) | E(t_end)−E(0) | max |Φ| (m) | z_D error (m) | failure |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            report.steps_t_end,
            if report.steps_rule.is_empty() {
                "not recorded (the run predates the record; the scene's paper rule then)"
            } else {
                &report.steps_rule
            }
        ));
        for r in &report.steps {
            md.push_str(&format!(
                "| {} | {} | {:.2} | {} | {} | {:.2} | {} | {} | {:.3e} | {:.3e} | {:.1e} | {} | {} |\n",
                r.case.label,
                r.run.steps,
                r.run.newton as f64 / r.run.steps.max(1) as f64,
                residual_evaluations(r),
                r.run.residuals_horizon.map(|x| x.to_string()).unwrap_or_default(),
                r.run.wall_s,
                r.run.wall_horizon_s.map(|x| format!("{x:.2}")).unwrap_or_default(),
                r.run
                    .h_range
                    .map(|(a, b)| format!("{:.3}–{:.3}", a * 1e3, b * 1e3))
                    .unwrap_or_default(),
                r.run.max_energy_drift_rel,
                r.run.final_energy_change_rel,
                r.run.max_constraint_violation,
                if r.reference {
                    "ref".to_string()
                } else {
                    r.error_z_d.map(|e| format!("{e:.3e}")).unwrap_or_default()
                },
                r.run.failure.as_deref().unwrap_or("")
            ));
        }
        md.push_str(&match choose_step_case(&report.steps) {
            Some(c) => format!(
                "\nChosen for the scene (`choose_step_case`: drift < {STEPS_MAX_DRIFT:e}, z_D error ≤ {STEPS_MAX_ERROR_Z_D:e} m, at most {STEPS_MAX_SPLIT:e} of the fixed steps split, fewest residual evaluations): **{}**.\n",
                c.case.label
            ),
            None => format!(
                "\nNo setting meets drift < {STEPS_MAX_DRIFT:e} with z_D error ≤ {STEPS_MAX_ERROR_Z_D:e} m (`choose_step_case`); the scene keeps its setting.\n"
            ),
        });
    }
    let pm = out.join("dynamics.md");
    std::fs::write(&pm, md).map_err(|e| io(&pm, e))?;
    Ok(())
}

/// Stiff-limit comparison: the flexible double pendulum with Young's modulus scaled up
/// against the rigid reference of [`crate::dynamics::rigid`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StiffLimit {
    pub mesh: usize,
    pub young_scale: f64,
    pub step: f64,
    pub rho_inf: f64,
    pub t_end: f64,
    pub wall_s: f64,
    /// max_t |z_D,flex − z_D,rigid| (m) against the closed-form octant.
    pub max_dz_closed_form: f64,
    /// The same against a rigid model built from the discrete bodies' mass matrices and joint
    /// points (isolates residual flexibility and time error).
    pub max_dz_discrete: f64,
    /// max_t |z_D,rigid(closed form) − z_D,rigid(discrete)| (m): the mass-property effect.
    pub max_dz_rigid_models: f64,
    /// max strain energy / (m g R).
    pub max_strain_rel: f64,
    /// (t, z_D flexible, z_D rigid closed form, z_D rigid discrete).
    pub z_d: Vec<(f64, f64, f64, f64)>,
}

/// Rigid model of the two placed discrete bodies: mass, centroid and central inertia from each
/// body's mass matrix at the initial (projected) configuration; pivot, hinge and D at the
/// discrete joint points. Returns the model and D₀.
pub fn discrete_rigid(sim: &Simulation) -> Result<(RigidPendulum, Vector3<f64>)> {
    if sim.mb.bodies.len() != 2 {
        return Err(Error::Input(
            "stiff limit: the rigid reference needs exactly two bodies".into(),
        ));
    }
    let q = &sim.raw_state().q;
    let body = |k: usize| sim.rigid_body(k);
    let pos = |k: usize| Vector3::from(sim.mb.point_position(&sim.named[k], q));
    let pend = RigidPendulum {
        pivot: pos(0),
        body1: body(sim.named[0].body),
        hinge: Some(Hinge {
            body: body(sim.named[3].body),
            b: pos(1),
            c: pos(2),
        }),
        gravity: Vector3::from(sim.mb.gravity),
    };
    Ok((pend, pos(3)))
}

/// Runs the flexible scene at mesh `mesh`, E × `young_scale`, fixed step `step`, ρ∞ `rho` to
/// `t_end`, sampling z_D every `sample` s, beside both rigid references (RK4, h = 1e-4 s).
/// The scene must be the double pendulum of benchmarks §5 (octant bodies, A/B/C/D corners).
#[allow(clippy::too_many_arguments)]
pub fn stiff_limit(
    scene: &DynamicScene,
    base: &Path,
    mesh: usize,
    young_scale: f64,
    step: f64,
    rho: f64,
    t_end: f64,
    sample: f64,
) -> Result<StiffLimit> {
    use crate::scene::common::MapSpec;
    let b0 = scene
        .bodies
        .first()
        .ok_or_else(|| Error::Input("stiff limit: no bodies".into()))?;
    let radius = match b0.map {
        MapSpec::Octant { radius } => radius,
        _ => {
            return Err(Error::Input(
                "stiff limit: the rigid reference needs octant bodies".into(),
            ));
        }
    };
    let areal = b0.material.density.unwrap_or(0.0) * b0.material.thickness;
    let mut s = scene.clone();
    s.output.vtk_every = 0;
    s.apply(&Overrides {
        mesh_level: Some(mesh),
        max_step: Some(step),
        rho_inf: Some(rho),
        young: Some(b0.material.young * young_scale),
        ..Default::default()
    })?;
    let mut sim = Simulation::from_scene(&s, base)?;
    let (closed, d_closed) = RigidPendulum::octant_double_pendulum(radius, areal, s.gravity);
    let (disc, d_disc) = discrete_rigid(&sim)?;
    let mgr = sim.mb.total_mass() * s.gravity * radius;
    let (mut rc, mut rd) = (RigidState::rest(0.0), RigidState::rest(0.0));
    let mut out = StiffLimit {
        mesh,
        young_scale,
        step,
        rho_inf: rho,
        t_end,
        wall_s: 0.0,
        max_dz_closed_form: 0.0,
        max_dz_discrete: 0.0,
        max_dz_rigid_models: 0.0,
        max_strain_rel: 0.0,
        z_d: Vec::new(),
    };
    let n = (t_end / sample).round() as usize;
    let tw = Instant::now();
    for i in 0..=n {
        let t = i as f64 * sample;
        if i > 0 {
            sim.advance(t - sim.time())?;
            rc = closed.advance(&rc, t, 1e-4);
            rd = disc.advance(&rd, t, 1e-4);
        }
        let o = sim.outputs();
        let zc = closed.point_position(&rc, 2, d_closed)[2];
        let zd = disc.point_position(&rd, 2, d_disc)[2];
        let zf = o.pos_d[2];
        out.max_dz_closed_form = out.max_dz_closed_form.max((zf - zc).abs());
        out.max_dz_discrete = out.max_dz_discrete.max((zf - zd).abs());
        out.max_dz_rigid_models = out.max_dz_rigid_models.max((zc - zd).abs());
        out.max_strain_rel = out.max_strain_rel.max(o.strain / mgr);
        out.z_d.push((t, zf, zc, zd));
    }
    out.wall_s = tw.elapsed().as_secs_f64();
    Ok(out)
}

/// Temporal frequency content of the deformation in a reference run, and the generalized-α
/// dissipation it implies for other steps.
///
/// Each body's free-free modes at its reference (`K φ = ω² M φ`, dense; the 6 rigid modes
/// dropped). At every step of the run the body is aligned back onto its reference (Kabsch) and
/// its velocity projected, `η'_k = φ_kᵀ M Rᵀ v`, so `½ Σ_k η'_k²` is the kinetic energy of the
/// deformation (exact by M-orthogonality, whatever the size of the deformation). The
/// Hann-windowed DFT of every η'_k(t), summed over k, gives the time-averaged deformation kinetic
/// energy per temporal frequency, T̄(ω). With equipartition (modal energy ≈ 2 T̄) the loss
/// predicted for step h is `t_end Σ_ω 2 T̄(ω) (−2 ln ρ(ω h)/h)`, ρ the spectral radius.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Spectrum {
    pub mesh: usize,
    pub step: f64,
    pub rho_inf: f64,
    pub t_end: f64,
    /// Lowest and highest elastic angular frequency of one free body (rad/s).
    pub omega_first: f64,
    pub omega_max: f64,
    /// Time-averaged deformation kinetic energy (J).
    pub mean_kinetic: f64,
    /// Bands (ω_low, ω_high, share of T̄), log-spaced.
    pub bands: Vec<(f64, f64, f64)>,
    /// ω (rad/s) below which 90 %, 99 %, 99.9 % of T̄ lies.
    pub quantiles: [f64; 3],
    /// Per (ρ∞, h): share of T̄ at ω h > 1, and the predicted loss / (m g R).
    pub predicted: Vec<(f64, f64, f64, f64)>,
}

/// Largest modulus of the eigenvalues of the generalized-α amplification matrix (Arnold–Brüls
/// form, state (q, v, a)) of the undamped oscillator q'' = −ω² q at Ω = ω h.
pub fn spectral_radius(rho_inf: f64, big_omega: f64) -> Result<f64> {
    let p = crate::integrator::GenAlphaParams::from_rho_inf(rho_inf)?;
    let (am, af, b, g) = (p.alpha_m, p.alpha_f, p.beta, p.gamma);
    let w2 = big_omega * big_omega; // h = 1
    // a1 (1 − α_m + (1 − α_f) β Ω²) = −α_m a0 − Ω² [(1 − α_f)(q0 + v0 + (½ − β) a0) + α_f q0].
    let den = 1.0 - am + (1.0 - af) * b * w2;
    let a_row = [
        -w2 / den,
        -w2 * (1.0 - af) / den,
        (-am - w2 * (1.0 - af) * (0.5 - b)) / den,
    ];
    let mut m = nalgebra::Matrix3::zeros();
    for j in 0..3 {
        let e0 = [1.0, 0.0, 0.0][j];
        let e1 = [0.0, 1.0, 0.0][j];
        let e2 = [0.0, 0.0, 1.0][j];
        let a1 = a_row[j];
        m[(0, j)] = e0 + e1 + (0.5 - b) * e2 + b * a1;
        m[(1, j)] = e1 + (1.0 - g) * e2 + g * a1;
        m[(2, j)] = a1;
    }
    // Balance as (Ω² q, Ω v, a) so the eigenvalues stay accurate at large Ω.
    let d = [w2.max(1.0), big_omega.max(1.0), 1.0];
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] *= d[i] / d[j];
        }
    }
    Ok(m.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max))
}

fn kabsch(x0: &[[f64; 3]], x: &[[f64; 3]]) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) {
    let n = x0.len() as f64;
    let c0 = x0.iter().map(|p| Vector3::from(*p)).sum::<Vector3<f64>>() / n;
    let c = x.iter().map(|p| Vector3::from(*p)).sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in x0.iter().zip(x) {
        h += (Vector3::from(*a) - c0) * (Vector3::from(*b) - c).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let r = vt.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    (r, c0, c)
}

/// In-place radix-2 FFT (length a power of two) of (re, im).
fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * std::f64::consts::PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (wr, wi) = ((ang * k as f64).cos(), (ang * k as f64).sin());
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
            }
        }
        len <<= 1;
    }
}

/// Runs the scene at `mesh`, `step`, `rho` to `t_end`, recording the modal deformation
/// velocities at every step; see [`Spectrum`]. `predict` lists (ρ∞, h) to predict losses for.
pub fn spectrum(
    scene: &DynamicScene,
    base: &Path,
    mesh: usize,
    step: f64,
    rho: f64,
    t_end: f64,
    predict: &[(f64, f64)],
) -> Result<Spectrum> {
    use crate::linalg::eigen::{generalized_eigen_dense, sparse_to_dense};
    let mut s = scene.clone();
    s.output.vtk_every = 0;
    s.apply(&Overrides {
        mesh_level: Some(mesh),
        max_step: Some(step),
        rho_inf: Some(rho),
        ..Default::default()
    })?;
    let mut sim = Simulation::from_scene(&s, base)?;
    let mgr = sim.mb.total_mass() * s.gravity * crate::dynamics::run::radius_of(&s);
    struct Modes {
        omega: Vec<f64>,
        mphi_t: nalgebra::DMatrix<f64>,
        x0: Vec<[f64; 3]>,
    }
    let mut modes = Vec::new();
    for b in &mut sim.mb.bodies {
        let model = &b.body.model;
        let x0 = model.x0.clone();
        let mut asm = crate::linalg::Assembler::new(model.pattern().clone());
        let mut f = vec![0.0; model.num_dofs()];
        model.tangent(&x0, &mut asm, &mut f)?;
        let k = sparse_to_dense(asm.matrix());
        let m = sparse_to_dense(b.mass.asm.matrix());
        let (lam, phi) = generalized_eigen_dense(&k, &m)?;
        let keep = 6..lam.len();
        let omega: Vec<f64> = keep.clone().map(|i| lam[i].max(0.0).sqrt()).collect();
        let sel = phi.columns(6, keep.len()).into_owned();
        modes.push(Modes {
            omega,
            mphi_t: (m * sel).transpose(),
            x0,
        });
    }
    let omega_first = modes[0].omega[0];
    let omega_max = modes[0].omega.last().copied().unwrap_or(0.0);
    let nsteps = (t_end / step).round() as usize;
    let nm: usize = modes.iter().map(|m| m.omega.len()).sum();
    // Modal velocities, sample-major.
    let mut etad = vec![0.0; nsteps * nm];
    for i in 0..nsteps {
        sim.advance((i + 1) as f64 * step - sim.time())?;
        let st = sim.raw_state();
        let mut col = 0;
        for (b, md) in sim.mb.bodies.iter().zip(&modes) {
            let r = b.offset..b.offset + b.num_dofs();
            let x: Vec<[f64; 3]> = st.q[r.clone()]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let (rot, _, _) = kabsch(&md.x0, &x);
            let mut v = nalgebra::DVector::zeros(3 * x.len());
            for a in 0..x.len() {
                let o = r.start + 3 * a;
                let vt = rot.transpose() * Vector3::new(st.v[o], st.v[o + 1], st.v[o + 2]);
                for k in 0..3 {
                    v[3 * a + k] = vt[k];
                }
            }
            let e = &md.mphi_t * v;
            etad[i * nm + col..i * nm + col + e.len()].copy_from_slice(e.as_slice());
            col += e.len();
        }
    }
    // Hann-windowed periodogram, normalised so that Σ_bins P = mean of ½ Σ_k η'_k².
    let nfft = nsteps.next_power_of_two();
    let win: Vec<f64> = (0..nsteps)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / nsteps as f64).cos())
        .collect();
    let wsum2: f64 = win.iter().map(|w| w * w).sum();
    let nbin = nfft / 2 + 1;
    let mut power = vec![0.0; nbin];
    let (mut re, mut im) = (vec![0.0; nfft], vec![0.0; nfft]);
    let mut mean_kinetic = 0.0;
    for k in 0..nm {
        re.iter_mut().for_each(|x| *x = 0.0);
        im.iter_mut().for_each(|x| *x = 0.0);
        for i in 0..nsteps {
            let x = etad[i * nm + k];
            re[i] = win[i] * x;
            mean_kinetic += 0.5 * x * x / nsteps as f64;
        }
        fft(&mut re, &mut im);
        for (b, p) in power.iter_mut().enumerate() {
            let two = if b == 0 || b == nfft / 2 { 1.0 } else { 2.0 };
            *p += two * 0.5 * (re[b] * re[b] + im[b] * im[b]) / wsum2 / nfft as f64;
        }
    }
    // Periodogram sums to the windowed mean square; rescale to the plain mean.
    let ptot: f64 = power.iter().sum();
    if ptot > 0.0 {
        power.iter_mut().for_each(|p| *p *= mean_kinetic / ptot);
    }
    let omega_of = |b: usize| 2.0 * std::f64::consts::PI * b as f64 / (nfft as f64 * step);
    let mut quantiles = [0.0; 3];
    let mut acc = 0.0;
    for (b, &p) in power.iter().enumerate() {
        acc += p;
        for (q, f) in quantiles.iter_mut().zip([0.9, 0.99, 0.999]) {
            if *q == 0.0 && acc >= f * mean_kinetic {
                *q = omega_of(b);
            }
        }
    }
    let n_band = 10;
    let (lo, hi) = (10.0f64, omega_of(nbin - 1));
    // The first band also holds everything below `lo`.
    let mut bands: Vec<(f64, f64, f64)> = (0..n_band)
        .map(|i| {
            let f = |j: usize| lo * (hi / lo).powf(j as f64 / n_band as f64);
            (if i == 0 { 0.0 } else { f(i) }, f(i + 1), 0.0)
        })
        .collect();
    for (b, &p) in power.iter().enumerate() {
        let w = omega_of(b);
        let i = bands.iter().position(|x| w < x.1).unwrap_or(n_band - 1);
        bands[i].2 += p / mean_kinetic.max(f64::MIN_POSITIVE);
    }
    let mut predicted = Vec::new();
    for &(r, h) in predict {
        let (mut above, mut loss) = (0.0, 0.0);
        for (b, &p) in power.iter().enumerate() {
            let w = omega_of(b);
            if w * h > 1.0 {
                above += p;
            }
            // ρ ≤ 1 up to round-off (exactly 1 at ρ∞ = 1).
            let rate = -2.0 * spectral_radius(r, w * h)?.min(1.0).ln() / h;
            loss += t_end * 2.0 * p * rate;
        }
        predicted.push((
            r,
            h,
            above / mean_kinetic.max(f64::MIN_POSITIVE),
            loss / mgr,
        ));
    }
    Ok(Spectrum {
        mesh,
        step,
        rho_inf: rho,
        t_end,
        omega_first,
        omega_max,
        mean_kinetic,
        bands,
        quantiles,
        predicted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ρ(Ω) of generalized-α: → ρ∞ at large Ω h, 1 − O(Ω⁴)-small at small Ω, 1 for ρ∞ = 1.
    #[test]
    fn spectral_radius_limits() {
        for r in [0.0, 0.5, 0.9] {
            let big = spectral_radius(r, 1e7).unwrap();
            assert!((big - r).abs() < 1e-4, "{r}: {big}");
            assert!(1.0 - spectral_radius(r, 1e-2).unwrap() < 1e-6, "{r}");
        }
        for w in [1e-3, 0.3, 3.0, 300.0] {
            assert!(
                (spectral_radius(1.0, w).unwrap() - 1.0).abs() < 1e-12,
                "{w}"
            );
        }
    }

    #[test]
    fn fft_matches_the_direct_dft() {
        let n = 16;
        let x: Vec<f64> = (0..n).map(|i| ((i * i) % 7) as f64 - 2.5).collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; n]);
        fft(&mut re, &mut im);
        for k in 0..n {
            let (mut a, mut b) = (0.0, 0.0);
            for (j, &v) in x.iter().enumerate() {
                let t = -2.0 * std::f64::consts::PI * (j * k) as f64 / n as f64;
                a += v * t.cos();
                b += v * t.sin();
            }
            assert!(
                (re[k] - a).abs() < 1e-12 && (im[k] - b).abs() < 1e-12,
                "{k}"
            );
        }
    }
}
