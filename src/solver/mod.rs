//! Nonlinear static solution: Newton–Raphson on a [`StaticSystem`] and path following in the load
//! factor (load stepping, spherical arc length, displacement control).
//!
//! The layer only sees the narrow [`StaticSystem`] interface, so it is independent of the element:
//! a model in reduced (constraint-eliminated) coordinates `u ∈ Rⁿ` provides the residual
//! `r(u, λ) = f_int(u) − λ f_ref`, the reference load `f_ref = −∂r/∂λ`, and factorizes/solves its
//! tangent `K = ∂r/∂u`. Everything here is written with plain slices and the two operations
//! "factor" and "solve with the last factor"; the path-following correctors use bordering (two
//! solves per factorization: `K⁻¹r` and `K⁻¹f_ref`), so the model never has to assemble an
//! augmented matrix.
//!
//! * [`newton`]: one Newton solve at a fixed load factor ([`NewtonParams`], [`NewtonReport`]);
//!   on failure `u` is restored and the report says why ([`NewtonFailure`]).
//! * [`LoadStepping`]: λ from the start to `lambda_end` in adaptive increments; cannot pass limit
//!   points (it stops with a [`PathFailure`] holding the last converged state).
//! * [`ArcLength`]: Crisfield's spherical arc length with the quadratic constraint; follows the
//!   path through load limit points and snap-backs.
//! * [`DisplacementControl`]: one component of `u` is the path parameter, λ is solved for by
//!   bordering; passes load limit points, not limit points of the controlled component.
//!
//! All three return the converged [`PathPoint`]s and call a callback after each one (progress and
//! output; the callback can stop the run). Failures carry the last converged state, so a run can
//! be reported and resumed (`resume` on each driver).

mod newton;
mod path;

#[cfg(test)]
mod tests;

pub use newton::{NewtonFailure, NewtonParams, NewtonReport, newton};
pub use path::{
    ArcLength, DisplacementControl, Increment, LoadStepping, PathFailure, PathFailureReason,
    PathPoint, PathResult,
};

use crate::Result;

/// A discretised static problem in reduced (constraint-eliminated) coordinates `u ∈ Rⁿ`, with a
/// load factor λ: residual `r(u, λ) = f_int(u) − λ f_ref` (other dead loads are handled by the
/// model and are part of `r`).
pub trait StaticSystem {
    /// Number of unknowns `n`.
    fn dim(&self) -> usize;
    /// `r(u, λ)` into `r`; `Err` for non-finite or inadmissible states (e.g. inverted elements).
    /// The solvers treat an `Err` here as "this trial state is not admissible" and back off.
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()>;
    /// The reference load vector `f_ref = −∂r/∂λ` at `u` (constant for dead loads, `u`-dependent
    /// for follower loads).
    fn load_vector(&mut self, u: &[f64], out: &mut [f64]) -> Result<()>;
    /// Factorize the tangent `K = ∂r/∂u` at `(u, λ)`. The model owns the sparse matrix and the
    /// symbolic analysis (which it reuses while the pattern is unchanged); only the numeric
    /// factorization is expected here.
    fn factor_tangent(&mut self, u: &[f64], lambda: f64) -> Result<()>;
    /// Solve `K x = b` with the last factorization, in place.
    fn solve(&mut self, b: &mut [f64]) -> Result<()>;
    /// Told by [`newton`] under [`NewtonParams::mixed_tangent`] that the next iterate is
    /// `u + du` (formed as `u[i] + du[i]`): a model may then factor its tangent there with the
    /// stress of the linearised prediction instead of that of the new strain. Default: nothing.
    fn correction(&mut self, _u: &[f64], _du: &[f64]) -> Result<()> {
        Ok(())
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub(crate) fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn all_finite(a: &[f64]) -> bool {
    a.iter().all(|x| x.is_finite())
}
