//! The model behind the FMU, seen through a narrow interface that mirrors
//! `crate::dynamics::simulation::Simulation` one to one, so that the adapter for the shell
//! double pendulum is a few lines (see [`build_model`]).
//!
//! Units: SI throughout (m, s, kg, N, J, Pa). Positions in the global frame, gravity along −z.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Statistics of one `advance` (mirrors `AdvanceStats`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AdvanceStats {
    pub steps: usize,
    pub newton_iterations: usize,
}

/// The outputs of the current state (mirrors `Outputs`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    pub pos_a: [f64; 3],
    pub pos_b: [f64; 3],
    pub pos_c: [f64; 3],
    pub pos_d: [f64; 3],
    pub vel_d: [f64; 3],
    /// Force the ground pivot exerts on the pendulum at A (N).
    pub reaction_a: [f64; 3],
    /// T: kinetic energy (J).
    pub kinetic: f64,
    /// V: deformation (strain) energy (J).
    pub strain: f64,
    /// U: gravitational potential, m g z summed (J).
    pub gravity_potential: f64,
    /// T + U + V (J).
    pub total: f64,
    /// Max-norm of the position constraint residual (m).
    pub constraint_violation: f64,
    /// Of the last `advance`.
    pub newton_iterations: usize,
    /// Of the last `advance`.
    pub steps: usize,
}

/// Parameter overrides (mirrors `crate::scene::dynamic::Overrides`); `None` keeps the scene's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Overrides {
    pub young: Option<f64>,
    pub poisson: Option<f64>,
    pub density: Option<f64>,
    pub radius: Option<f64>,
    pub thickness: Option<f64>,
    pub gravity: Option<f64>,
    pub rho_inf: Option<f64>,
    pub max_step: Option<f64>,
    pub tolerance: Option<f64>,
    pub mesh_level: Option<usize>,
}

/// What the FMI layer needs from a time integrator.
///
/// `advance(h)` integrates exactly from `t` to `t + h` with internal steps no longer than the
/// maximum step; on `Err` the state is unchanged. Inputs set by the two setters are held
/// constant over the next `advance`. `state`/`set_state` exchange an opaque, exact
/// (bit-for-bit) encoding of everything needed to continue identically.
pub trait CoSimModel: Send {
    fn time(&self) -> f64;
    fn num_dofs(&self) -> usize;
    fn advance(&mut self, h: f64) -> Result<AdvanceStats>;
    fn set_pivot_position(&mut self, p: [f64; 3]);
    fn set_force_d(&mut self, f: [f64; 3]);
    fn outputs(&self) -> Outputs;
    fn state(&self) -> Result<Vec<u8>>;
    fn set_state(&mut self, s: &[u8]) -> Result<()>;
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
/// Today: the rigid plumbing double pendulum of [`super::test_model`] (the shell `Simulation` of
/// the dynamics branch is not merged yet). To switch, replace the body with
/// `Simulation::from_scene(&scene_with_overrides, base)` wrapped in a small `CoSimModel` impl
/// (state via [`encode_state`]/[`decode_state`] of `SimState`).
pub fn build_model(scene: &Path, overrides: &Overrides) -> Result<Box<dyn CoSimModel>> {
    let m = super::test_model::RigidDoublePendulum::from_scene_file(scene, overrides)?;
    Ok(Box::new(m))
}
