//! The model behind the FMU, seen through a narrow interface that mirrors
//! `crate::dynamics::simulation::Simulation` one to one, so that the adapter for the shell
//! double pendulum is a few lines (see [`build_model`]).
//!
//! Units: SI throughout (m, s, kg, N, J, Pa). Positions in the global frame, gravity along −z.

use crate::error::{Error, Result};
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
    let (text, head) = read_scene(scene)?;
    let origin = scene.display().to_string();
    if is_plumbing(&head) {
        let m = super::test_model::RigidDoublePendulum::from_scene_file(scene, overrides)?;
        return Ok(Box::new(m));
    }
    match crate::scene::parse(&text, &origin)? {
        crate::scene::Scene::Dynamic(mut d) => {
            d.apply(overrides)
                .map_err(|e| Error::Input(format!("{origin}: {e}")))?;
            let base = scene.parent().unwrap_or(Path::new("."));
            let sim = crate::dynamics::simulation::Simulation::from_scene(&d, base)?;
            Ok(Box::new(ShellPendulum { sim }))
        }
        crate::scene::Scene::Static(_) => Err(Error::Input(format!(
            "{origin}: a static scene cannot run in the FMU (\"analysis\" must be \"dynamic\")"
        ))),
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
