//! Flexible multibody dynamics of Kirchhoff-Love shells (seed §4, §5.5).
//!
//! * [`mass`]: consistent mass ρh∫N_aN_b dA on the stiffness pattern, assembled once.
//! * [`joints`]: spherical joints (body–ground, body–body) at parametric points → constant
//!   constraint rows `G q = g`.
//! * [`multibody`]: several shell bodies in one [`crate::integrator::DynamicSystem`] with gravity,
//!   point loads, energies and joint reactions.
//! * [`inputs`]: inputs over one step (continuous pivot trajectories, held or extrapolated forces).
//! * [`simulation`]: the stepping API the CLI and the FMU use.
//! * [`fidelity`]: a stated position tolerance picks rigid or flexible bodies, the mesh level and
//!   the step (issue 16).
//! * [`rigid`]: a rigid two-body reference (quaternion + hinge angle, RK4) for the stiff limit.
//!
//! Units SI (m, kg, s, N). DOFs are the current control points of every body, concatenated
//! (body k occupies `offset_k .. offset_k + 3 n_k`, DOF = offset + 3a + i).

pub mod eliminated;
pub mod fidelity;
pub mod inputs;
pub mod joints;
pub mod mass;
pub mod multibody;
pub mod rigid;
pub mod run;
pub mod simulation;
