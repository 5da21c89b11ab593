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
/// A scene with the key `"plumbing": "rigid-double-pendulum"` selects the rigid plumbing
/// model of [`super::test_model`] (used by the FMI tests: fast, same interface). Every other
/// scene is a [`crate::scene::dynamic::DynamicScene`] run by the shell
/// [`Simulation`](crate::dynamics::simulation::Simulation); its relative paths are resolved
/// against the scene's directory. Overrides left `None` keep the scene's values.
pub fn build_model(scene: &Path, overrides: &Overrides) -> Result<Box<dyn CoSimModel>> {
    let text = std::fs::read_to_string(scene).map_err(|e| Error::Io {
        path: scene.display().to_string(),
        msg: e.to_string(),
    })?;
    let origin = scene.display().to_string();
    let head: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| crate::scene::json_error(&origin, &e))?;
    if head.get("plumbing").and_then(|v| v.as_str()) == Some("rigid-double-pendulum") {
        let m = super::test_model::RigidDoublePendulum::from_scene_file(scene, overrides)?;
        return Ok(Box::new(m));
    }
    match crate::scene::parse(&text, &origin)? {
        crate::scene::Scene::Dynamic(mut d) => {
            d.apply(&crate::scene::dynamic::Overrides {
                young: overrides.young,
                poisson: overrides.poisson,
                density: overrides.density,
                radius: overrides.radius,
                thickness: overrides.thickness,
                gravity: overrides.gravity,
                rho_inf: overrides.rho_inf,
                max_step: overrides.max_step,
                tolerance: overrides.tolerance,
                mesh_level: overrides.mesh_level,
            })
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
    fn advance(&mut self, h: f64) -> Result<AdvanceStats> {
        let s = self.sim.advance(h)?;
        Ok(AdvanceStats {
            steps: s.steps,
            newton_iterations: s.newton_iterations,
        })
    }
    fn set_pivot_position(&mut self, p: [f64; 3]) {
        self.sim.set_pivot_position(p)
    }
    fn set_force_d(&mut self, f: [f64; 3]) {
        self.sim.set_force_d(f)
    }
    fn outputs(&self) -> Outputs {
        let o = self.sim.outputs();
        Outputs {
            pos_a: o.pos_a,
            pos_b: o.pos_b,
            pos_c: o.pos_c,
            pos_d: o.pos_d,
            vel_d: o.vel_d,
            reaction_a: o.reaction_a,
            kinetic: o.kinetic,
            strain: o.strain,
            gravity_potential: o.gravity_potential,
            total: o.total,
            constraint_violation: o.constraint_violation,
            newton_iterations: o.newton_iterations,
            steps: o.steps,
        }
    }
    fn state(&self) -> Result<Vec<u8>> {
        encode_state(&self.sim.state())
    }
    fn set_state(&mut self, s: &[u8]) -> Result<()> {
        let st: crate::dynamics::simulation::SimState = decode_state(s)?;
        self.sim.set_state(&st)
    }
}
