//! Rotation-free Kirchhoff-Love thin shells (paper §3.1): per-quadrature-point kernels of the
//! geometrically exact shell with a St. Venant-Kirchhoff material, total Lagrangian, with the
//! current control points x_a ∈ R³ as the only unknowns (3 translational DOFs per function).
//!
//! * [`kinematics`]: mid-surface geometry from control points, the reference point data
//!   ([`RefPoint`]: metric, curvature, local Cartesian frame, T0 of Eq. 17, dA).
//! * [`material`]: [`ShellMaterial`] (E, ν, h), plane-stress C, resultants and moments.
//! * [`element`]: energy W·dA, internal force and consistent tangent at one point.
//! * [`assumed`]: assumed membrane strains per triangle (Regge, L² projections) against
//!   membrane locking.
//!
//! Units are the caller's (consistent); signs, frames and the Voigt order [11, 22, 2·12] are
//! documented at the top of each file.

pub mod assumed;
pub mod discretisation;
pub mod element;
pub mod geometry;
pub(crate) mod jet_kernel;
pub mod kinematics;
pub mod loads;
pub mod material;
pub mod model;
pub mod statics;
#[cfg(test)]
mod testutil;

pub use element::{
    PointState, point_energy, point_energy_force, point_energy_force_tangent, point_force,
    point_force_tangent, point_kernel, point_state,
};
pub use kinematics::{RefPoint, SurfacePoint};
pub use material::{MembraneLaw, ShellMaterial};
