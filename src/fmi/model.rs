//! The model behind the FMU, seen through a narrow interface that mirrors
//! `crate::dynamics::simulation::Simulation` one to one, so that the adapter for the shell
//! double pendulum is a few lines (see [`build_model`]).
//!
//! Units: SI throughout (m, s, kg, N, J, Pa). Positions in the global frame, gravity along −z.

use crate::dynamics::fidelity::{RIGID_STEP, RigidModel};
use crate::dynamics::rigid::RigidState;
use crate::error::{Error, Result};
use crate::scene::dynamic::{AutoFidelity, DynamicScene, Fidelity};
use serde::{Deserialize, Serialize};
use std::path::Path;

// The FMI layer speaks the types of the simulation it drives: one definition each.
pub use crate::dynamics::inputs::{InputSignal, StepInputs};
pub use crate::dynamics::simulation::{AdvanceStats, Outputs};
pub use crate::scene::dynamic::Overrides;

/// What the FMI layer needs from a time integrator.
///
/// `advance(h, inputs)` integrates exactly from `t` to `t + h` with internal steps no longer
/// than the maximum step; the inputs move over the step as [`crate::dynamics::inputs`]
/// describes (the pivot continuously from where it is, the force held or extrapolated), and
/// `None` holds an input where it is. On `Err` the state is unchanged. `state`/`set_state`
/// exchange an opaque, exact (bit-for-bit) encoding of everything needed to continue
/// identically.
pub trait CoSimModel: Send {
    fn time(&self) -> f64;
    fn num_dofs(&self) -> usize;
    fn advance(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats>;
    /// Where the pivot A is now (m).
    fn pivot_position(&self) -> [f64; 3];
    /// The force at D now (N).
    fn force_d(&self) -> [f64; 3];
    fn outputs(&self) -> Outputs;
    fn state(&self) -> Result<Vec<u8>>;
    fn set_state(&mut self, s: &[u8]) -> Result<()>;
}

/// The values a scene gives the FMU's parameters and the pivot input when the master sets
/// none, as [`Overrides`] read from the scene: the declared start values of
/// `modelDescription.xml` (for the packaged scene) and what the getters return. `None` where
/// the scene has no single value (e.g. bodies of different thickness): such a parameter must
/// be set to be read.
pub type SceneDefaults = Overrides;

/// The scene's text and its JSON value; errors name the file (and line and column).
pub(super) fn read_scene(scene: &Path) -> Result<(String, serde_json::Value)> {
    let text = std::fs::read_to_string(scene).map_err(|e| Error::Io {
        path: scene.display().to_string(),
        msg: e.to_string(),
    })?;
    let head: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| crate::scene::json_error(&scene.display().to_string(), &e))?;
    Ok((text, head))
}

fn is_plumbing(head: &serde_json::Value) -> bool {
    head.get("plumbing").and_then(|v| v.as_str()) == Some("rigid-double-pendulum")
}

/// The [`SceneDefaults`] of a scene file (the inverse of applying [`Overrides`]).
pub fn scene_defaults(scene: &Path) -> Result<SceneDefaults> {
    let (text, head) = read_scene(scene)?;
    if is_plumbing(&head) {
        return Ok(super::test_model::PendulumParams::default().defaults());
    }
    let origin = scene.display().to_string();
    match crate::scene::parse(&text, &origin)? {
        crate::scene::Scene::Dynamic(d) => Ok(d.parameters()),
        crate::scene::Scene::Static(_) => Err(Error::Input(format!(
            "{origin}: a static scene cannot run in the FMU (\"analysis\" must be \"dynamic\")"
        ))),
    }
}

/// Encodes a serde state exactly (serde_json with `float_roundtrip`: every finite f64 comes back
/// bit-identical).
pub fn encode_state<S: Serialize>(s: &S) -> Result<Vec<u8>> {
    serde_json::to_vec(s).map_err(|e| Error::Input(format!("FMU state: cannot encode: {e}")))
}

/// Inverse of [`encode_state`].
pub fn decode_state<S: for<'de> Deserialize<'de>>(b: &[u8]) -> Result<S> {
    serde_json::from_slice(b).map_err(|e| Error::Input(format!("FMU state: cannot decode: {e}")))
}

/// The one place that chooses the model behind the FMU.
///
/// A scene with the key `"plumbing": "rigid-double-pendulum"` selects the rigid plumbing
/// model of [`super::test_model`] (used by the FMI tests: fast, same interface). Every other
/// scene is a [`crate::scene::dynamic::DynamicScene`] run by the shell
/// [`Simulation`](crate::dynamics::simulation::Simulation); its relative paths are resolved
/// against the scene's directory. Overrides left `None` keep the scene's values.
pub fn build_model(scene: &Path, overrides: &Overrides) -> Result<Box<dyn CoSimModel>> {
    build_model_with(scene, overrides, &FidelityRequest::Flexible, None).map(|(m, _)| m)
}

/// The FMU's `fidelity` parameters as the master set them (what a model is built from, with
/// the scene and the [`Overrides`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum FidelityRequest {
    /// The scene's shells at its (overridden) mesh level and step: the FMU before issue 16.
    #[default]
    Flexible,
    /// [`RigidModel`] of the discrete shells at the (overridden) mesh level.
    Rigid,
    /// [`crate::dynamics::fidelity::choose`] with this tolerance (m) and horizon (s); the other
    /// settings from the scene's `fidelity.auto` block, or its defaults.
    Auto {
        position_tolerance: f64,
        horizon: f64,
    },
}

/// What was built (the outputs `chosen_*` and `estimated_error`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chosen {
    pub rigid: bool,
    /// Mesh level of the flexible shells, or of the discrete bodies the rigid model's mass
    /// properties come from (0 where the bodies differ).
    pub level: usize,
    /// Maximum internal step (s).
    pub step: f64,
    /// The estimate of `fidelity = auto` (m).
    pub estimate: Option<f64>,
    /// `fidelity = auto`: whether the estimate is within the tolerance (if not, the finest
    /// candidate runs and the FMU logs a warning).
    #[serde(default)]
    pub met: Option<bool>,
}

impl Chosen {
    /// `chosen_mesh_level`: 0 for rigid.
    pub fn mesh_level(&self) -> usize {
        if self.rigid { 0 } else { self.level }
    }
}

fn flexible(
    d: &DynamicScene,
    base: &Path,
    estimate: Option<f64>,
) -> Result<(Box<dyn CoSimModel>, Chosen)> {
    let sim = crate::dynamics::simulation::Simulation::from_scene(d, base)?;
    let chosen = Chosen {
        rigid: false,
        level: d.parameters().mesh_level.unwrap_or(0),
        step: d.integrator.step,
        estimate,
        met: None,
    };
    Ok((Box::new(ShellPendulum { sim }), chosen))
}

fn rigid(model: RigidModel, level: usize, estimate: Option<f64>) -> (Box<dyn CoSimModel>, Chosen) {
    let chosen = Chosen {
        rigid: true,
        level,
        step: RIGID_STEP,
        estimate,
        met: None,
    };
    (Box::new(RigidFmuModel::new(model)), chosen)
}

/// [`build_model`] with a fidelity. `hint` is a previous choice of the same request (an FMU
/// state being restored): `auto` then builds it again without estimating.
pub fn build_model_with(
    scene: &Path,
    overrides: &Overrides,
    fidelity: &FidelityRequest,
    hint: Option<&Chosen>,
) -> Result<(Box<dyn CoSimModel>, Chosen)> {
    let (text, head) = read_scene(scene)?;
    let origin = scene.display().to_string();
    if is_plumbing(&head) {
        if *fidelity != FidelityRequest::Flexible {
            return Err(Error::Input(format!(
                "{origin}: the plumbing scene has its own rigid model and no fidelity choice: fidelity must be 0 (flexible), not {fidelity:?}"
            )));
        }
        let m = super::test_model::RigidDoublePendulum::from_scene_file(scene, overrides)?;
        let step = overrides
            .max_step
            .or(super::test_model::PendulumParams::default()
                .defaults()
                .max_step)
            .unwrap_or(0.0);
        let chosen = Chosen {
            rigid: false,
            level: 0,
            step,
            estimate: None,
            met: None,
        };
        return Ok((Box::new(m), chosen));
    }
    let mut d = match crate::scene::parse(&text, &origin)? {
        crate::scene::Scene::Dynamic(d) => d,
        crate::scene::Scene::Static(_) => {
            return Err(Error::Input(format!(
                "{origin}: a static scene cannot run in the FMU (\"analysis\" must be \"dynamic\")"
            )));
        }
    };
    d.apply(overrides)
        .map_err(|e| Error::Input(format!("{origin}: {e}")))?;
    let base = scene.parent().unwrap_or(Path::new("."));
    match fidelity {
        FidelityRequest::Flexible => flexible(&d, base, None),
        FidelityRequest::Rigid => {
            let sim = crate::dynamics::simulation::Simulation::from_scene(&d, base)?;
            let m = RigidModel::from_simulation(&sim)
                .map_err(|e| Error::Input(format!("{origin}: fidelity rigid: {e}")))?;
            Ok(rigid(m, d.parameters().mesh_level.unwrap_or(0), None))
        }
        FidelityRequest::Auto {
            position_tolerance,
            horizon,
        } => {
            let mut a = match &d.fidelity {
                Fidelity::Auto(a) => a.clone(),
                Fidelity::Fixed => serde_json::from_value::<AutoFidelity>(serde_json::json!({
                    "position_tolerance": position_tolerance
                }))
                .map_err(|e| Error::Input(format!("fidelity auto: {e}")))?,
            };
            a.position_tolerance = *position_tolerance;
            a.horizon = Some(*horizon);
            a.validate(d.integrator.t_end)
                .map_err(|e| Error::Input(format!("{origin}: fidelity auto: {e}")))?;
            if let Some(c) = hint {
                // Restoring a state: the same choice, without estimating again.
                // choose builds the rigid bodies at the scene's step (as here).
                let step = if c.rigid { d.integrator.step } else { c.step };
                let s = crate::dynamics::fidelity::level_scene(&d, c.level, step)?;
                if c.rigid {
                    let sim = crate::dynamics::simulation::Simulation::from_scene(&s, base)?;
                    return Ok(rigid(
                        RigidModel::from_simulation(&sim)?,
                        c.level,
                        c.estimate,
                    ));
                }
                return flexible(&s, base, c.estimate);
            }
            let c = crate::dynamics::fidelity::choose(&d, &a, base)
                .map_err(|e| Error::Input(format!("{origin}: fidelity auto: {e}")))?;
            let level = c.level.unwrap_or(a.levels[0]);
            let (m, mut chosen) = match c.rigid_model {
                Some(m) => rigid(m, level, Some(c.estimate)),
                None => {
                    let s = crate::dynamics::fidelity::level_scene(&d, level, c.step)?;
                    flexible(&s, base, Some(c.estimate))?
                }
            };
            chosen.met = Some(c.met);
            Ok((m, chosen))
        }
    }
}

/// Rigid bodies behind the FMU (`fidelity = rigid`, or `auto` choosing them): the minimal
/// coordinates of [`crate::dynamics::rigid`], RK4 at [`RIGID_STEP`]. The pivot is held where
/// the model was built (a pivot set before the start places it) and no force acts at D: a step
/// that asks to move the pivot or to apply a force fails (state kept). U_strain and the
/// constraint violation are 0 (no deformation; the joints are exact in these coordinates).
pub struct RigidFmuModel {
    model: RigidModel,
    s: RigidState,
    last: AdvanceStats,
}

/// The rigid model's FMU state: the rigid state as numbers (exact through [`encode_state`]).
#[derive(Serialize, Deserialize)]
struct RigidSaved {
    t: f64,
    quat: [f64; 4],
    theta: f64,
    omega: [f64; 3],
    theta_dot: f64,
    last: AdvanceStats,
}

impl RigidFmuModel {
    pub fn new(model: RigidModel) -> RigidFmuModel {
        RigidFmuModel {
            model,
            s: RigidState::rest(0.0),
            last: AdvanceStats::default(),
        }
    }
}

fn moves(sig: &Option<InputSignal>, now: [f64; 3]) -> bool {
    sig.as_ref().is_some_and(|s| {
        let off = (0..3).any(|i| (s.value[i] - now[i]).abs() > 1e-12 * now[i].abs().max(1.0));
        off || s.derivatives.iter().flatten().any(|x| *x != 0.0)
    })
}

impl CoSimModel for RigidFmuModel {
    fn time(&self) -> f64 {
        self.s.t
    }
    fn num_dofs(&self) -> usize {
        if self.model.pendulum.hinge.is_some() {
            4
        } else {
            3
        }
    }
    fn advance(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats> {
        if moves(&inputs.pivot, self.pivot_position()) {
            return Err(Error::Input(format!(
                "fidelity rigid: the rigid model holds the pivot at {:?}; the pivot input cannot move it (use fidelity = 0, flexible)",
                self.pivot_position()
            )));
        }
        if moves(&inputs.force_d, [0.0; 3]) {
            return Err(Error::Input(
                "fidelity rigid: the rigid model takes no force at D (use fidelity = 0, flexible)"
                    .into(),
            ));
        }
        let t1 = self.s.t + h;
        self.s = self.model.pendulum.advance(&self.s, t1, RIGID_STEP);
        self.last = AdvanceStats {
            steps: (h / RIGID_STEP * (1.0 - 1e-12)).ceil().max(1.0) as usize,
            newton_iterations: 0,
        };
        Ok(self.last)
    }
    fn pivot_position(&self) -> [f64; 3] {
        self.model.pendulum.pivot.into()
    }
    fn force_d(&self) -> [f64; 3] {
        [0.0; 3]
    }
    fn outputs(&self) -> Outputs {
        let m = &self.model;
        let p = &m.pendulum;
        let s = &self.s;
        let pos = |k: usize| -> [f64; 3] { m.position(s, k).into() };
        let (body_d, d0) = m.points[3];
        let kinetic = p.kinetic(s);
        let gravity_potential = p.potential(s);
        Outputs {
            pos_a: pos(0),
            pos_b: pos(1),
            pos_c: pos(2),
            pos_d: pos(3),
            vel_d: p.point_velocity(s, body_d, d0).into(),
            reaction_a: p.pivot_reaction(s).into(),
            kinetic,
            strain: 0.0,
            gravity_potential,
            total: kinetic + gravity_potential,
            constraint_violation: 0.0,
            newton_iterations: 0,
            steps: self.last.steps,
        }
    }
    fn state(&self) -> Result<Vec<u8>> {
        let s = &self.s;
        encode_state(&RigidSaved {
            t: s.t,
            quat: s.quat.into(),
            theta: s.theta,
            omega: s.omega.into(),
            theta_dot: s.theta_dot,
            last: self.last,
        })
    }
    fn set_state(&mut self, b: &[u8]) -> Result<()> {
        let r: RigidSaved = decode_state(b)?;
        self.s = RigidState {
            t: r.t,
            quat: r.quat.into(),
            theta: r.theta,
            omega: r.omega.into(),
            theta_dot: r.theta_dot,
        };
        self.last = r.last;
        Ok(())
    }
}

/// The shell double pendulum behind the FMU: a thin adapter over `Simulation`.
pub struct ShellPendulum {
    pub sim: crate::dynamics::simulation::Simulation,
}

impl CoSimModel for ShellPendulum {
    fn time(&self) -> f64 {
        self.sim.time()
    }
    fn num_dofs(&self) -> usize {
        self.sim.num_dofs()
    }
    fn advance(&mut self, h: f64, inputs: &StepInputs) -> Result<AdvanceStats> {
        self.sim.advance_with(h, inputs)
    }
    fn pivot_position(&self) -> [f64; 3] {
        self.sim.pivot_position()
    }
    fn force_d(&self) -> [f64; 3] {
        self.sim.force_d()
    }
    fn outputs(&self) -> Outputs {
        self.sim.outputs()
    }
    fn state(&self) -> Result<Vec<u8>> {
        encode_state(&self.sim.state())
    }
    fn set_state(&mut self, s: &[u8]) -> Result<()> {
        let st: crate::dynamics::simulation::SimState = decode_state(s)?;
        self.sim.set_state(&st)
    }
}
