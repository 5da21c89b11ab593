//! Tolerance-driven fidelity of dynamic scenes (issue 16 item 1): `"fidelity": {"auto":
//! {"position_tolerance": 5e-3, "horizon": 1.0}}` picks, by measured estimates, the cheapest of
//! rigid bodies, flexible shells at one of the candidate mesh levels, and the integrator step, and
//! runs it.
//!
//! The error measure is `max_{t ∈ [0, horizon]} |x_D(t) − x_D,true(t)|` (m), sampled every
//! `sample` s; every estimate below is of that quantity.
//!
//! * **Rigid bodies** (one body on a ground joint at A, or two joined at B and C: the model of
//!   [`super::rigid`], RK4 at 1e-4 s), mass properties and joint points from the discrete bodies
//!   of the second candidate level. Its error is the sum of
//!   - the geometry error: |D_rigid(l₁) − D_rigid(l₂)| / (r − 1), r = l₂/l₁ (first order: the
//!     D trajectory of the discrete bodies' rigid model approaches the closed-form octants' at
//!     first order although the mass properties converge at second, docs/study/dynamics.md), and
//!   - the elastic error, from a **short flexible run** (not a modal static sag: the joint forces
//!     are point loads whose local deformation a modal estimate misses by 50–100×): the flexible
//!     bodies at level l₁ over `rigid_window` s against the rigid model of the same discrete
//!     bodies. Two views of the deflection at the peak load: max |ΔD| over the window × the load
//!     ratio (deflection ∝ load), and the sag 2 U_max / (m g) of the window's strain energy ×
//!     ratio² (U ∝ load²; the sag estimate of the stiff-limit study, 5.2e-4 m against 5.9e-4 m
//!     measured at n = 2). The ratio is the peak joint load over the horizon over the peak over
//!     the window (the rigid run's Σ_b m_b |a_b − g|). The larger view × 2, the measured growth
//!     of the sag from n = 2 to n = 4 (5.9e-4 m → 1.1e-3 m, docs/study/dynamics.md): the coarse
//!     mesh is too stiff.
//! * **Flexible shells** at levels l₁ < l₂ < … (runs at the scene's step h₀ over the horizon):
//!   with dᵢ = max_t |D(lᵢ) − D(lᵢ₊₁)| and order p (observed from d₁/d₂ with three levels,
//!   else assumed 2), e(lᵢ₊₁) = dᵢ/(rᵖ − 1) and e(lᵢ) = dᵢ rᵖ/(rᵖ − 1) (Richardson). The
//!   coarsest level with e(l) + e_step ≤ tolerance is chosen; the finest candidate level is the
//!   most the runner affords.
//! * **Step**: on the coarsest level, runs at h₀, 2h₀, 4h₀, 8h₀ (or h₀/2, h₀/4, h₀/8): with the
//!   second-order schemes e(h) = |D(h) − D(h/2)|/3 and e(2h) = 4|D(2h) − D(h)|/3; the largest
//!   step whose estimate is at most `step_fraction` × tolerance is chosen (measured on the
//!   coarsest mesh only, where the motion is the same slow swing; reported as such).
//!
//! When no candidate meets the tolerance the run says so (`"met": false`, a warning on stderr
//! and in `fidelity.md`) and runs the finest candidate: the double pendulum after its first swing
//! is such a case (n = 4 and n = 8 differ by 0.12 m in z_D after 1 s).

use super::rigid::{Hinge, RigidPendulum, RigidState};
use super::simulation::Simulation;
use crate::error::{Error, Result};
use crate::output::CsvWriter;
use crate::plot::{Chart, Scale, Series};
use crate::scene::RunOptions;
use crate::scene::dynamic::{AutoFidelity, DynamicScene, Fidelity, Overrides};
use nalgebra::Vector3;
use serde::Serialize;
use serde_json::json;
use std::time::Instant;

/// RK4 step of the rigid model (s): its energy error is 1e-12 over 1 s at this step.
pub const RIGID_STEP: f64 = 1e-4;
/// Order of the integrators (both schemes are second order) and the assumed spatial order.
const TIME_ORDER: f64 = 2.0;
const ASSUMED_MESH_ORDER: f64 = 2.0;
/// Order in n of the rigid model's D trajectory: first, measured (closed-form octants against
/// the discrete bodies' rigid model: 4.94e-3 m at n = 2, 2.66e-3 m at n = 4 in z_D over 1 s,
/// docs/study/dynamics.md), although the mass properties alone converge at second order.
const RIGID_GEOMETRY_ORDER: f64 = 1.0;
/// Factor on the elastic error seen on the coarsest mesh (see the module notes).
const COARSE_SAG_FACTOR: f64 = 2.0;
/// Step doublings / halvings tried at most.
const STEP_TRIES: usize = 3;

/// D sampled at `t_i = min(i · sample, horizon)`, i = 0..=N.
#[derive(Clone, Debug, Default)]
pub struct Track {
    pub d: Vec<[f64; 3]>,
    /// Max strain energy over the samples (J; 0 for the rigid model).
    pub strain_max: f64,
    pub seconds: f64,
    pub steps: usize,
    pub failure: Option<String>,
}

fn sample_times(horizon: f64, sample: f64) -> Vec<f64> {
    let n = (horizon / sample - 1e-9).ceil().max(1.0) as usize;
    (0..=n).map(|i| (i as f64 * sample).min(horizon)).collect()
}

/// max_i |a_i − b_i| (m) over the common samples, and the same in z alone; infinite if either
/// track stopped early.
pub fn max_difference(a: &Track, b: &Track) -> (f64, f64) {
    if a.failure.is_some() || b.failure.is_some() || a.d.len() != b.d.len() {
        return (f64::INFINITY, f64::INFINITY);
    }
    let mut m: f64 = 0.0;
    let mut mz: f64 = 0.0;
    for (p, q) in a.d.iter().zip(&b.d) {
        let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        m = m.max((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
        mz = mz.max(d[2].abs());
    }
    (m, mz)
}

/// The scene at mesh level `n` with max step `step`, fixed fidelity, no VTK.
pub fn level_scene(scene: &DynamicScene, n: usize, step: f64) -> Result<DynamicScene> {
    let mut s = scene.clone();
    s.fidelity = Fidelity::Fixed;
    s.apply(&Overrides {
        mesh_level: Some(n),
        max_step: Some(step),
        ..Default::default()
    })?;
    Ok(s)
}

/// Runs a built simulation from its initial state to `horizon`, sampling D.
pub fn flexible_track(sim: &mut Simulation, horizon: f64, sample: f64) -> Track {
    let t0 = Instant::now();
    let mut tr = Track {
        d: vec![sim.outputs().pos_d],
        ..Default::default()
    };
    for &t in &sample_times(horizon, sample)[1..] {
        match sim.advance(t - sim.time()) {
            Ok(s) => tr.steps += s.steps,
            Err(e) => {
                tr.failure = Some(format!("at t = {:.4} s: {e}", sim.time()));
                break;
            }
        }
        let o = sim.outputs();
        tr.d.push(o.pos_d);
        tr.strain_max = tr.strain_max.max(o.strain);
    }
    tr.seconds = t0.elapsed().as_secs_f64();
    tr
}

/// The rigid model of a simulation's discrete bodies at their initial (projected) state:
/// masses, centroids and central inertia from the mass matrices, pivot A, hinge B–C.
#[derive(Clone, Debug)]
pub struct RigidModel {
    pub pendulum: RigidPendulum,
    /// Initial positions of A, B, C, D and the rigid body (1 or 2) each belongs to.
    pub points: [(usize, Vector3<f64>); 4],
}

impl RigidModel {
    pub fn from_simulation(sim: &Simulation) -> Result<RigidModel> {
        use super::joints::Joint;
        let nb = sim.mb.bodies.len();
        let grounds = sim
            .mb
            .joints
            .iter()
            .filter(|j| matches!(j, Joint::Ground { .. }))
            .count();
        let links = sim.mb.joints.len() - grounds;
        let named = &sim.named;
        let b1 = named[0].body;
        let ok = match nb {
            1 => grounds == 1 && links == 0,
            2 => {
                grounds == 1
                    && links == 2
                    && named[1].body == b1
                    && named[2].body == b1
                    && named[3].body != b1
            }
            _ => false,
        };
        if !ok {
            return Err(Error::Input(format!(
                "the rigid model needs one body on a ground joint at A, or two bodies joined at \
                 B and C of the first with D on the second; the scene has {nb} bodies, {grounds} \
                 ground and {links} body-body joints"
            )));
        }
        let q = &sim.raw_state().q;
        let body = |k: usize| sim.rigid_body(k);
        let pos = |k: usize| Vector3::from(sim.mb.point_position(&named[k], q));
        let hinge = (nb == 2).then(|| Hinge {
            body: body(named[3].body),
            b: pos(1),
            c: pos(2),
        });
        let which = |k: usize| if named[k].body == b1 { 1 } else { 2 };
        Ok(RigidModel {
            pendulum: RigidPendulum {
                pivot: pos(0),
                body1: body(b1),
                hinge,
                gravity: Vector3::from(sim.mb.gravity),
            },
            points: [0, 1, 2, 3].map(|k| (which(k), pos(k))),
        })
    }

    pub fn position(&self, s: &RigidState, k: usize) -> Vector3<f64> {
        let (b, x0) = self.points[k];
        self.pendulum.point_position(s, b, x0)
    }

    /// D sampled like [`flexible_track`].
    pub fn track(&self, horizon: f64, sample: f64) -> Track {
        let t0 = Instant::now();
        let mut s = RigidState::rest(0.0);
        let mut tr = Track {
            d: vec![self.position(&s, 3).into()],
            ..Default::default()
        };
        for &t in &sample_times(horizon, sample)[1..] {
            s = self.pendulum.advance(&s, t, RIGID_STEP);
            tr.d.push(self.position(&s, 3).into());
        }
        tr.steps = (horizon / RIGID_STEP).ceil() as usize;
        tr.seconds = t0.elapsed().as_secs_f64();
        tr
    }

    /// The joint load factor max_t Σ_b m_b |a_b − g| over [0, t1] and over [0, t2] (N).
    pub fn peak_loads(&self, t1: f64, t2: f64) -> (f64, f64) {
        let h = self.load_history(t1.max(t2));
        let peak = |t: f64| {
            h.iter()
                .filter(|(s, _)| *s <= t + 1e-12)
                .fold(0.0f64, |m, (_, l)| m.max(*l))
        };
        (peak(t1), peak(t2))
    }

    /// (t, Σ_b m_b |a_b − g|) every 1 ms up to `t_end` (N), from centroid accelerations by
    /// second differences.
    pub fn load_history(&self, t_end: f64) -> Vec<(f64, f64)> {
        let p = &self.pendulum;
        let mut bodies = vec![(1, p.body1)];
        if let Some(h) = p.hinge {
            bodies.push((2, h.body));
        }
        let dt = 1e-3;
        let n = (t_end / dt).ceil() as usize + 2;
        let mut states = Vec::with_capacity(n + 1);
        let mut s = RigidState::rest(0.0);
        states.push(s);
        for i in 1..=n {
            s = p.advance(&s, i as f64 * dt, RIGID_STEP);
            states.push(s);
        }
        // At rest before release (t < 0 mirrors t > 0: the motion starts from rest).
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let mut load = 0.0;
            for (b, rb) in &bodies {
                let x = |k: usize| p.point_position(&states[k], *b, rb.centroid);
                let a = if i == 0 {
                    2.0 * (x(1) - x(0)) / (dt * dt)
                } else {
                    (x(i + 1) - 2.0 * x(i) + x(i - 1)) / (dt * dt)
                };
                load += rb.mass * (a - p.gravity).norm();
            }
            out.push((i as f64 * dt, load));
        }
        out
    }
}

/// One estimation run (the cost of choosing).
#[derive(Clone, Debug, Serialize)]
pub struct CostEntry {
    pub what: String,
    pub seconds: f64,
    pub steps: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// One window [0, window] of the rigid model's elastic estimate.
#[derive(Clone, Debug, Serialize)]
pub struct RigidWindow {
    pub window: f64,
    /// max |ΔD| flexible (level l₁) against rigid (same bodies) over the window (m).
    pub difference: f64,
    /// Max strain energy over the window (J).
    pub strain_max: f64,
    /// Peak joint load over the horizon / over the window (≥ 1).
    pub load_ratio: f64,
    /// 2 U ratio² / (m g) (m).
    pub sag_at_peak_load: f64,
    /// 2 × max(difference × ratio, sag) (m).
    pub estimate: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct RigidEstimate {
    /// Mesh level of the discrete bodies the rigid model is built from.
    pub level: usize,
    pub geometry_error: f64,
    /// The doubling windows of the elastic estimate.
    pub windows: Vec<RigidWindow>,
    pub elastic_error: f64,
    pub estimate: f64,
    pub method: &'static str,
}

#[derive(Clone, Debug, Serialize)]
pub struct MeshEstimate {
    pub level: usize,
    /// max_t |D(level) − D(next level)| (m), at the scene's step.
    pub difference_to_next: Option<f64>,
    pub order: f64,
    pub order_source: &'static str,
    pub estimate: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct StepEstimate {
    /// Mesh level the runs were on.
    pub level: usize,
    pub step: f64,
    pub estimate: f64,
}

/// What was chosen and why (the `fidelity` block of the summary).
#[derive(Clone, Debug, Serialize)]
pub struct Choice {
    pub position_tolerance: f64,
    pub horizon: f64,
    pub sample: f64,
    pub measure: &'static str,
    /// `rigid` or `flexible`.
    pub model: &'static str,
    pub level: Option<usize>,
    pub step: f64,
    /// The estimated error of the choice (m).
    pub estimate: f64,
    pub met: bool,
    pub warning: Option<String>,
    pub rigid: Option<RigidEstimate>,
    pub rigid_note: Option<String>,
    pub mesh: Vec<MeshEstimate>,
    pub step_search: Vec<StepEstimate>,
    /// Measured on this level.
    pub step_level: Option<usize>,
    pub runs: Vec<CostEntry>,
    pub seconds_choosing: f64,
    /// The rigid model when chosen (built while choosing, not again for the run).
    #[serde(skip)]
    pub rigid_model: Option<RigidModel>,
}

/// Estimates and chooses without running the choice (see the module notes).
pub fn choose(scene: &DynamicScene, a: &AutoFidelity, base: &std::path::Path) -> Result<Choice> {
    let t0 = Instant::now();
    let horizon = a.horizon(scene.integrator.t_end);
    let tol = a.position_tolerance;
    let h0 = scene.integrator.step;
    let levels = &a.levels;
    // Tracks are compared at multiples of the longest step tried, so that every step run reaches
    // the sample times with its own step (not with substeps cut by the sampling).
    let h_longest = h0 * 2f64.powi(STEP_TRIES as i32);
    let sample = (a.sample / h_longest - 1e-9).ceil().max(1.0) * h_longest;
    let mut runs: Vec<CostEntry> = Vec::new();
    let log = |what: String, tr: &Track, runs: &mut Vec<CostEntry>| {
        runs.push(CostEntry {
            what,
            seconds: tr.seconds,
            steps: tr.steps,
            failure: tr.failure.clone(),
        });
    };
    // Each level is built once; later runs at another step restart it from its initial state
    // (`Simulation::restart`), so choosing pays the set-up once per level.
    let built: std::cell::RefCell<Vec<(usize, Simulation, super::simulation::SimState)>> =
        Default::default();
    let build = |n: usize, h: f64, runs: &mut Vec<CostEntry>| -> Result<Simulation> {
        let tb = Instant::now();
        let cached = {
            let mut b = built.borrow_mut();
            b.iter().position(|e| e.0 == n).map(|i| b.swap_remove(i))
        };
        let (what, sim) = match cached {
            Some((_, mut sim, s0)) => {
                sim.restart(&s0, h)?;
                (format!("restart n = {n}"), sim)
            }
            None => (
                format!("build n = {n}"),
                Simulation::from_scene(&level_scene(scene, n, h)?, base)?,
            ),
        };
        runs.push(CostEntry {
            what,
            seconds: tb.elapsed().as_secs_f64(),
            steps: 0,
            failure: None,
        });
        Ok(sim)
    };
    // Hands a simulation back for reuse, with the initial state of its level.
    let keep = |n: usize, sim: Simulation, s0: super::simulation::SimState| {
        built.borrow_mut().push((n, sim, s0));
    };
    let mut choice = Choice {
        position_tolerance: tol,
        horizon,
        sample,
        measure: "max over the sampled t in [0, horizon] of |x_D - x_D,true| (m)",
        model: "flexible",
        level: None,
        step: h0,
        estimate: f64::INFINITY,
        met: false,
        warning: None,
        rigid: None,
        rigid_note: None,
        mesh: Vec::new(),
        step_search: Vec::new(),
        step_level: None,
        runs: Vec::new(),
        seconds_choosing: 0.0,
        rigid_model: None,
    };
    let l1 = levels[0];
    // The coarsest level's simulation, built once: the rigid window and the first mesh run.
    let mut sim1 = build(l1, h0, &mut runs)?;
    let s0_1 = sim1.state();
    let mut base_run: Option<Track> = None;

    // 1. Rigid bodies: the cheapest model, so estimated first.
    if !a.rigid {
        choice.rigid_note = Some("excluded by the scene (fidelity.auto.rigid = false)".into());
    } else if levels.len() < 2 {
        choice.rigid_note =
            Some("needs two candidate levels for the error of its mass properties".into());
    } else {
        match RigidModel::from_simulation(&sim1) {
            Err(e) => choice.rigid_note = Some(format!("not applicable: {e}")),
            Ok(r1) => {
                let sim2 = build(levels[1], h0, &mut runs)?;
                let s0_2 = sim2.state();
                let r2 = RigidModel::from_simulation(&sim2)?;
                keep(levels[1], sim2, s0_2);
                let tr1 = r1.track(horizon, sample);
                log(
                    format!("rigid (bodies of n = {l1}) over {horizon} s"),
                    &tr1,
                    &mut runs,
                );
                let tr2 = r2.track(horizon, sample);
                log(
                    format!("rigid (bodies of n = {}) over {horizon} s", levels[1]),
                    &tr2,
                    &mut runs,
                );
                let ratio = levels[1] as f64 / l1 as f64;
                let geometry =
                    max_difference(&tr1, &tr2).0 / (ratio.powf(RIGID_GEOMETRY_ORDER) - 1.0);
                let tl = Instant::now();
                let loads = r1.load_history(horizon);
                runs.push(CostEntry {
                    what: "rigid joint loads".into(),
                    seconds: tl.elapsed().as_secs_f64(),
                    steps: 0,
                    failure: None,
                });
                let peak_upto = |t: f64| {
                    loads
                        .iter()
                        .filter(|(s, _)| *s <= t + 1e-12)
                        .fold(0.0f64, |m, (_, l)| m.max(*l))
                };
                let p_h = peak_upto(horizon);
                let mg = sim1.mb.total_mass() * Vector3::from(sim1.mb.gravity).norm();
                // The flexible run of the coarsest level, from the start, window by window: the
                // elastic estimate is accepted once two successive windows (doubling) agree
                // within 1.5×; a window reaching the horizon compares the whole run directly.
                // The run is continued to the horizon for the mesh sequence if rigid fails.
                let times = sample_times(horizon, sample);
                let tw = Instant::now();
                let mut flex = Track {
                    d: vec![sim1.outputs().pos_d],
                    ..Default::default()
                };
                let mut next = 1;
                let mut advance_to = |t_to: f64, flex: &mut Track, sim: &mut Simulation| {
                    while next < times.len()
                        && times[next] <= t_to + 1e-12
                        && flex.failure.is_none()
                    {
                        match sim.advance(times[next] - sim.time()) {
                            Ok(st) => {
                                flex.steps += st.steps;
                                let o = sim.outputs();
                                flex.d.push(o.pos_d);
                                flex.strain_max = flex.strain_max.max(o.strain);
                            }
                            Err(e) => {
                                flex.failure = Some(format!("at t = {:.4} s: {e}", sim.time()))
                            }
                        }
                        next += 1;
                    }
                };
                let mut windows: Vec<RigidWindow> = Vec::new();
                let mut tau = a.rigid_window;
                let elastic = loop {
                    let tau_k = (sample * (tau / sample - 1e-9).ceil()).min(horizon);
                    advance_to(tau_k, &mut flex, &mut sim1);
                    if flex.failure.is_some() {
                        break f64::INFINITY;
                    }
                    let delta = flex
                        .d
                        .iter()
                        .zip(&tr1.d)
                        .map(|(p, q)| Vector3::from(*p).metric_distance(&Vector3::from(*q)))
                        .fold(0.0f64, f64::max);
                    let ratio = (p_h / peak_upto(tau_k)).max(1.0);
                    let sag = 2.0 * flex.strain_max * ratio * ratio / mg.max(f64::MIN_POSITIVE);
                    let e = COARSE_SAG_FACTOR * (ratio * delta).max(sag);
                    let prev = windows.last().map(|w| w.estimate);
                    windows.push(RigidWindow {
                        window: tau_k,
                        difference: delta,
                        strain_max: flex.strain_max,
                        load_ratio: ratio,
                        sag_at_peak_load: sag,
                        estimate: e,
                    });
                    if tau_k >= horizon - 1e-12 {
                        break e;
                    }
                    if let Some(p) = prev
                        && e <= 1.5 * p
                        && p <= 1.5 * e
                    {
                        break e.max(p);
                    }
                    tau *= 2.0;
                };
                flex.seconds = tw.elapsed().as_secs_f64();
                let reached = windows.last().map(|w| w.window).unwrap_or(0.0);
                log(
                    format!("flexible n = {l1}, h = {h0} s over {reached} s (rigid windows)"),
                    &flex,
                    &mut runs,
                );
                let est = geometry + elastic;
                choice.rigid = Some(RigidEstimate {
                    level: levels[1],
                    geometry_error: geometry,
                    windows,
                    elastic_error: elastic,
                    estimate: est,
                    method: "flexible run of the coarsest level against the rigid model of the \
                             same bodies over doubling windows until two agree within 1.5x (or \
                             the horizon): 2 x max(D difference x load ratio, sag 2 U ratio^2 / \
                             (m g)); geometry from the rigid models of two levels, first order",
                });
                if est <= tol {
                    choice.model = "rigid";
                    choice.level = Some(levels[1]);
                    choice.step = RIGID_STEP;
                    choice.estimate = est;
                    choice.met = true;
                    choice.rigid_model = Some(r2);
                    choice.runs = runs;
                    choice.seconds_choosing = t0.elapsed().as_secs_f64();
                    return Ok(choice);
                }
                // Not rigid: the same run continues to the horizon as the first mesh level.
                let tc = Instant::now();
                advance_to(horizon, &mut flex, &mut sim1);
                flex.seconds += tc.elapsed().as_secs_f64();
                runs.push(CostEntry {
                    what: format!("flexible n = {l1}, h = {h0} s from {reached} s to {horizon} s"),
                    seconds: tc.elapsed().as_secs_f64(),
                    steps: flex.steps,
                    failure: flex.failure.clone(),
                });
                base_run = Some(flex);
            }
        }
    }

    // 2. The step, on the coarsest level.
    let track_at = |n: usize, h: f64, runs: &mut Vec<CostEntry>| -> Result<Track> {
        let mut sim = build(n, h, runs)?;
        let s0 = sim.state();
        let tr = flexible_track(&mut sim, horizon, sample);
        keep(n, sim, s0);
        runs.push(CostEntry {
            what: format!("flexible n = {n}, h = {h} s over {horizon} s"),
            seconds: tr.seconds,
            steps: tr.steps,
            failure: tr.failure.clone(),
        });
        Ok(tr)
    };
    let t_base = match base_run {
        Some(t) => t,
        None => {
            let t = flexible_track(&mut sim1, horizon, sample);
            log(
                format!("flexible n = {l1}, h = {h0} s over {horizon} s"),
                &t,
                &mut runs,
            );
            t
        }
    };
    keep(l1, sim1, s0_1);
    if let Some(f) = &t_base.failure {
        return Err(Error::Linalg(format!(
            "fidelity: the coarsest candidate (n = {l1}, h = {h0} s) failed {f}"
        )));
    }
    let step_budget = a.step_fraction * tol;
    let c = 2f64.powf(TIME_ORDER) - 1.0;
    {
        let t2 = track_at(l1, 2.0 * h0, &mut runs)?;
        let d = max_difference(&t_base, &t2).0;
        let (e0, e2) = (d / c, d * (c + 1.0) / c);
        for (step, estimate) in [(h0, e0), (2.0 * h0, e2)] {
            choice.step_search.push(StepEstimate {
                level: l1,
                step,
                estimate,
            });
        }
        if e2 <= step_budget {
            // Longer steps: keep doubling while the estimate allows it (a failed run has an
            // infinite difference and ends the search).
            let (mut prev, mut h) = (t2, 2.0 * h0);
            for _ in 1..STEP_TRIES {
                let tn = track_at(l1, 2.0 * h, &mut runs)?;
                let en = max_difference(&prev, &tn).0 * (c + 1.0) / c;
                choice.step_search.push(StepEstimate {
                    level: l1,
                    step: 2.0 * h,
                    estimate: en,
                });
                if en > step_budget {
                    break;
                }
                h *= 2.0;
                prev = tn;
            }
        } else if e0 > step_budget {
            // Shorter steps: halve until the estimate fits.
            let (mut fine_prev, mut h) = (t_base.clone(), h0);
            for _ in 0..STEP_TRIES {
                let tn = track_at(l1, h / 2.0, &mut runs)?;
                h /= 2.0;
                let e = max_difference(&tn, &fine_prev).0 / c;
                choice.step_search.push(StepEstimate {
                    level: l1,
                    step: h,
                    estimate: e,
                });
                if e <= step_budget {
                    break;
                }
                fine_prev = tn;
            }
        }
    }
    choice.step_level = Some(l1);
    // The mesh levels are judged with the smallest step error the search offers (the step is
    // then the longest whose estimate fits what the mesh leaves, at most step_fraction × tol).
    let e_step = choice
        .step_search
        .iter()
        .min_by(|a, b| a.step.total_cmp(&b.step))
        .map(|s| s.estimate)
        .unwrap_or(0.0);

    // 3. The mesh levels at the scene's step.
    let mut tracks = vec![t_base];
    let mut diffs: Vec<f64> = Vec::new();
    let mut chosen: Option<(usize, f64)> = None;
    let mut best: (usize, f64) = (l1, f64::INFINITY);
    for i in 1..levels.len() {
        let tr = track_at(levels[i], h0, &mut runs)?;
        let d = max_difference(&tracks[i - 1], &tr).0;
        tracks.push(tr);
        diffs.push(d);
        let r = levels[i] as f64 / levels[i - 1] as f64;
        let (p, src) = match diffs.len() {
            k if k >= 2 && diffs[k - 2] > d && d > 0.0 => {
                let r0 = levels[i - 1] as f64 / levels[i - 2] as f64;
                let p = (diffs[k - 2] / d).ln() / r0.ln().max(r.ln());
                if (0.5..=8.0).contains(&p) {
                    (p, "observed")
                } else {
                    (ASSUMED_MESH_ORDER, "assumed")
                }
            }
            _ => (ASSUMED_MESH_ORDER, "assumed"),
        };
        let rp = r.powf(p);
        let e_coarse = d * rp / (rp - 1.0);
        let e_fine = d / (rp - 1.0);
        if let Some(m) = choice.mesh.last_mut() {
            // The coarser level's estimate from its difference to this one.
            m.difference_to_next = Some(d);
            m.order = p;
            m.order_source = src;
            m.estimate = e_coarse;
        } else {
            choice.mesh.push(MeshEstimate {
                level: levels[i - 1],
                difference_to_next: Some(d),
                order: p,
                order_source: src,
                estimate: e_coarse,
            });
        }
        choice.mesh.push(MeshEstimate {
            level: levels[i],
            difference_to_next: None,
            order: p,
            order_source: src,
            estimate: e_fine,
        });
        if e_coarse + e_step <= tol {
            chosen = Some((levels[i - 1], e_coarse + e_step));
            break;
        }
        if e_fine + e_step <= tol {
            chosen = Some((levels[i], e_fine + e_step));
            break;
        }
        best = (levels[i], e_fine + e_step);
    }
    match chosen {
        Some((l, e)) => {
            choice.level = Some(l);
            choice.estimate = e;
            choice.met = true;
            // A step found on the coarsest level is checked on the chosen finer one (its higher
            // frequencies may need a shorter step): halved until the estimate fits.
            let idx = levels.iter().position(|&x| x == l).unwrap_or(0);
            let e_mesh = e - e_step;
            let room = step_budget.min(tol - e_mesh);
            let (mut step, mut e_final) = choice
                .step_search
                .iter()
                .filter(|s| s.estimate <= room)
                .max_by(|a, b| a.step.total_cmp(&b.step))
                .or_else(|| {
                    choice
                        .step_search
                        .iter()
                        .min_by(|a, b| a.step.total_cmp(&b.step))
                })
                .map(|s| (s.step, s.estimate))
                .unwrap_or((h0, 0.0));
            if idx > 0 && step > h0 {
                let mut h = step;
                loop {
                    let tv = track_at(l, h, &mut runs)?;
                    let d = max_difference(&tracks[idx], &tv).0;
                    // d = C (h² − h₀²): the error C h² of the longer step.
                    let ev = d / (1.0 - (h0 / h).powf(TIME_ORDER));
                    choice.step_search.push(StepEstimate {
                        level: l,
                        step: h,
                        estimate: ev,
                    });
                    if e_mesh + ev <= tol {
                        e_final = ev;
                        break;
                    }
                    h /= 2.0;
                    if h <= h0 * (1.0 + 1e-9) {
                        h = h0;
                        e_final = choice.step_search[0].estimate;
                        break;
                    }
                }
                step = h;
            }
            choice.step = step;
            choice.estimate = e_mesh + e_final;
        }
        None => {
            let (l, e) = if levels.len() == 1 {
                (l1, f64::INFINITY)
            } else {
                best
            };
            choice.level = Some(l);
            choice.estimate = e;
            // The affordable model's own step: its mesh error dominates anyway.
            choice.step = h0;
            let growing = diffs.windows(2).any(|w| w[1] >= w[0]);
            choice.warning = Some(format!(
                "no affordable model meets the position tolerance {tol:e} m over {horizon} s: the \
                 best estimate is {e:.3e} m (flexible n = {l}, the finest candidate of {levels:?}; \
                 rigid: {}). {}Running n = {l} anyway; its D is NOT certified to the tolerance.",
                choice
                    .rigid
                    .as_ref()
                    .map(|r| format!("{:.3e} m", r.estimate))
                    .or(choice.rigid_note.clone())
                    .unwrap_or_default(),
                if growing {
                    "The differences between levels do not decrease with refinement (chaotic \
                     motion over this horizon?). "
                } else if levels.len() == 1 {
                    "One candidate level gives no mesh estimate. "
                } else {
                    ""
                }
            ));
        }
    }
    choice.runs = runs;
    choice.seconds_choosing = t0.elapsed().as_secs_f64();
    Ok(choice)
}

/// Runs the chosen rigid model to `t_end`: `series.csv` (t, A, B, C, D, energies), the z_D chart
/// and a summary.
fn run_rigid(
    scene: &DynamicScene,
    model: &RigidModel,
    opts: &RunOptions,
) -> Result<serde_json::Value> {
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::output::io_err(&opts.out, e))?;
    let h_out = scene.integrator.step;
    let t_end = scene.integrator.t_end;
    let p = &model.pendulum;
    let header = [
        "t",
        "ax",
        "ay",
        "az",
        "bx",
        "by",
        "bz",
        "cx",
        "cy",
        "cz",
        "dx",
        "dy",
        "dz",
        "T_kinetic",
        "V_gravity",
        "E_total",
    ];
    let mut csv = if scene.output.csv {
        Some(CsvWriter::create(&opts.out.join("series.csv"), &header)?)
    } else {
        None
    };
    let tw = Instant::now();
    let mut s = RigidState::rest(0.0);
    let e0 = p.energy(&s);
    let mut drift: f64 = 0.0;
    let mut zd = Vec::new();
    let n = (t_end / h_out).round().max(0.0) as usize;
    for i in 0..=n {
        if i > 0 {
            s = p.advance(&s, i as f64 * h_out, RIGID_STEP);
        }
        let mut row = vec![s.t];
        for k in 0..4 {
            row.extend(model.position(&s, k).iter());
        }
        let (t, v) = (p.kinetic(&s), p.potential(&s));
        row.extend([t, v, t + v]);
        drift = drift.max((t + v - e0).abs());
        zd.push((s.t, row[12]));
        if let Some(c) = &mut csv {
            c.row(&row)?;
        }
    }
    let wall = tw.elapsed().as_secs_f64();
    if scene.output.plots && zd.len() > 1 {
        let mut c = Chart::new(
            "z of D (rigid)",
            "t (s)",
            "z_D (m)",
            Scale::Linear,
            Scale::Linear,
        );
        c.series.push(Series {
            marker: false,
            ..Series::new("z_D", zd)
        });
        c.write(&opts.out.join("z_d"))?;
    }
    let pos = |k: usize| -> [f64; 3] { model.position(&s, k).into() };
    Ok(json!({
        "analysis": "dynamic",
        "model": "rigid",
        "t_end": s.t,
        "rigid_step": RIGID_STEP,
        "steps": (t_end / RIGID_STEP).ceil() as usize,
        "total_mass": p.body1.mass + p.hinge.map(|h| h.body.mass).unwrap_or(0.0),
        "max_energy_drift_abs": drift,
        "real_time_factor": if wall > 0.0 { s.t / wall } else { 0.0 },
        "final": {"A": pos(0), "B": pos(1), "C": pos(2), "D": pos(3),
                  "T_kinetic": p.kinetic(&s), "V_gravity": p.potential(&s), "E_total": p.energy(&s)},
        "seconds": {"stepping": wall},
    }))
}

/// `rkdms run` of a scene with `"fidelity": {"auto": ...}`: chooses, runs the choice to `t_end`
/// into `opts.out`, and adds the `fidelity` block to the summary (and `fidelity.md`).
pub fn run(scene: &DynamicScene, a: &AutoFidelity, opts: &RunOptions) -> Result<serde_json::Value> {
    let choice = choose(scene, a, &opts.base)?;
    if let Some(w) = &choice.warning {
        eprintln!("warning: {w}");
    }
    let tr = Instant::now();
    let level = choice.level.unwrap_or(a.levels[0]);
    let mut summary = if let Some(model) = &choice.rigid_model {
        run_rigid(scene, model, opts)?
    } else {
        let s = level_scene(scene, level, choice.step)?;
        super::run::run_fixed(&s, opts)?
    };
    let run_seconds = tr.elapsed().as_secs_f64();
    summary["model"] = choice.model.into();
    summary["mesh_level"] = json!(choice.level);
    let mut f = serde_json::to_value(&choice).map_err(|e| Error::Input(e.to_string()))?;
    f["seconds_run"] = run_seconds.into();
    summary["fidelity"] = f;
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::output::io_err(&opts.out, e))?;
    let path = opts.out.join("fidelity.md");
    std::fs::write(&path, report(&choice, run_seconds))
        .map_err(|e| crate::output::io_err(&path, e))?;
    Ok(summary)
}

/// `fidelity.md`: the choice, the estimates and the cost of choosing.
pub fn report(c: &Choice, run_seconds: f64) -> String {
    let mut s = format!(
        "# Fidelity chosen for a position tolerance of {:e} m over {} s\n\n",
        c.position_tolerance, c.horizon
    );
    s += &format!("Measure: {} (sampled every {} s).\n\n", c.measure, c.sample);
    match c.model {
        "rigid" => {
            s += &format!(
                "**Choice: rigid bodies** (mass properties of the n = {} bodies, RK4 at {} s), \
                 estimated error {:.3e} m.\n\n",
                c.level.unwrap_or(0),
                RIGID_STEP,
                c.estimate
            )
        }
        _ => {
            s += &format!(
                "**Choice: flexible shells at n = {}, step {} s**, estimated error {:.3e} m{}.\n\n",
                c.level.unwrap_or(0),
                c.step,
                c.estimate,
                if c.met {
                    ""
                } else {
                    " (NOT within the tolerance)"
                }
            )
        }
    }
    if let Some(w) = &c.warning {
        s += &format!("**Warning:** {w}\n\n");
    }
    s += "## Estimates\n\n";
    match (&c.rigid, &c.rigid_note) {
        (Some(r), _) => {
            s += &format!(
                "* rigid: {:.3e} m = geometry {:.3e} + elastic {:.3e} ({})\n",
                r.estimate, r.geometry_error, r.elastic_error, r.method
            );
            for w in &r.windows {
                s += &format!(
                    "  * window {:.3} s: D difference {:.3e} m, max U {:.3e} J, load ratio {:.2}, \
                     sag at the peak load {:.3e} m, estimate {:.3e} m\n",
                    w.window,
                    w.difference,
                    w.strain_max,
                    w.load_ratio,
                    w.sag_at_peak_load,
                    w.estimate
                );
            }
        }
        (None, Some(n)) => s += &format!("* rigid: {n}\n"),
        _ => {}
    }
    for m in &c.mesh {
        s += &format!(
            "* flexible n = {}: {:.3e} m (difference to the next level {}, order {:.2} {})\n",
            m.level,
            m.estimate,
            m.difference_to_next
                .map(|d| format!("{d:.3e} m"))
                .unwrap_or_else(|| "-".into()),
            m.order,
            m.order_source
        );
    }
    for e in &c.step_search {
        s += &format!(
            "* step {} s (on n = {}): {:.3e} m\n",
            e.step, e.level, e.estimate
        );
    }
    s += "\n## Cost of choosing (wall seconds)\n\n| run | s | steps |\n|---|---|---|\n";
    for r in &c.runs {
        s += &format!(
            "| {}{} | {:.3} | {} |\n",
            r.what,
            r.failure
                .as_ref()
                .map(|f| format!(" (failed {f})"))
                .unwrap_or_default(),
            r.seconds,
            r.steps
        );
    }
    s += &format!(
        "\nChoosing: {:.2} s; the chosen run: {:.2} s.\n",
        c.seconds_choosing, run_seconds
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_times_end_exactly_at_the_horizon() {
        let t = sample_times(0.25, 0.1);
        assert_eq!(t.len(), 4);
        assert_eq!(*t.last().unwrap(), 0.25);
        assert_eq!(sample_times(0.3, 0.1).len(), 4);
    }

    #[test]
    fn differences_of_failed_tracks_are_infinite() {
        let a = Track {
            d: vec![[0.0; 3], [1.0, 0.0, 0.0]],
            ..Default::default()
        };
        let b = Track {
            d: vec![[0.0; 3], [1.0, 0.0, 0.5]],
            ..Default::default()
        };
        assert_eq!(max_difference(&a, &b), (0.5, 0.5));
        let c = Track {
            failure: Some("x".into()),
            ..b.clone()
        };
        assert!(max_difference(&a, &c).0.is_infinite());
    }
}
