//! Time integration of constrained second-order systems (index-3 DAE)
//!
//! ```text
//! M q'' + f_int(q) + Φ_qᵀ λ = f_ext(q, q', t),      Φ(q, t) = 0
//! ```
//!
//! The integrator talks to a model only through [`DynamicSystem`] (Chrono `ChIntegrableIIorder` /
//! OpenTurbine style): residual, constraint values, forming and factorising the iteration matrix
//! `c_m M + c_c C_t + c_k K_t` together with the constraint Jacobian, and solving the
//! saddle-point correction with the last factorisation. The same stepper therefore advances a
//! particle pendulum in a test and the multibody shells.
//!
//! * [`generalized_alpha`]: the Arnold–Brüls generalized-α step (Chung–Hulbert parameters),
//!   predictor / Newton / finalize, fixed and adaptive step sizes; beside it an
//!   energy-conserving discrete-gradient step ([`Scheme::EnergyConserving`]) on the same
//!   interface and Newton machinery.

pub mod generalized_alpha;

pub use generalized_alpha::{
    Adaptive, ErrorEstimate, GenAlpha, GenAlphaParams, JacobianPolicy, Linearization,
    NewtonOptions, Predictor, Scheme, StepStats, ToleranceScale,
};

use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Coefficients of the iteration matrix `c_m M + c_c C_t + c_k K_t`, where
/// `K_t = ∂(f_int + Φ_qᵀλ − f_ext)/∂q` and `C_t = −∂f_ext/∂q'`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatrixCoefficients {
    pub c_m: f64,
    pub c_c: f64,
    pub c_k: f64,
}

/// The model side of the integrator contract. All vectors are in the model's DOF order;
/// `lambda` and `phi` have [`DynamicSystem::num_constraints`] entries.
pub trait DynamicSystem {
    fn num_dofs(&self) -> usize;
    fn num_constraints(&self) -> usize;
    /// `r = M q'' + f_int(q) + Φ_qᵀ λ − f_ext(q, v, t)` (overwrites `r`).
    fn residual(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        qdd: &[f64],
        lambda: &[f64],
        r: &mut [f64],
    ) -> Result<()>;
    /// Constraint values `Φ(q, t)` (overwrites `phi`).
    fn constraint(&mut self, t: f64, q: &[f64], phi: &mut [f64]) -> Result<()>;
    /// Right-hand side ζ of the acceleration-level constraint `Φ_q q'' = ζ`
    /// (`ζ = −(Φ_q q')_q q' − 2 Φ_qt q' − Φ_tt`); zero for linear time-invariant joints.
    fn constraint_acceleration_rhs(
        &mut self,
        _t: f64,
        _q: &[f64],
        _v: &[f64],
        out: &mut [f64],
    ) -> Result<()> {
        out.iter_mut().for_each(|x| *x = 0.0);
        Ok(())
    }
    /// Forms and factorises the saddle-point matrix `[A Φ_qᵀ; Φ_q 0]` with
    /// `A = c_m M + c_c C_t + c_k K_t(q, v, λ)` at the given state.
    fn factorize(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        lambda: &[f64],
        coef: MatrixCoefficients,
    ) -> Result<()>;
    /// Solves `[A Φ_qᵀ; Φ_q 0] [x; y] = [b; c]` with the last factorisation; `b` is overwritten
    /// by `x` and `c` by `y`.
    fn solve(&mut self, b: &mut [f64], c: &mut [f64]) -> Result<()>;
    /// Potential energy Π at the `q` of the last [`DynamicSystem::residual`] call, whose
    /// gradient is the residual's `f_int − f_ext` (strain energy minus the work of the dead
    /// loads at their current values); None if the model does not provide it. Needed by the
    /// energy-conserving scheme only.
    fn last_potential(&self) -> Option<f64> {
        None
    }
    /// Kinetic energy ½ vᵀ M v; None if the model does not provide it (energy-conserving
    /// scheme only).
    fn kinetic_energy(&self, _v: &[f64]) -> Option<f64> {
        None
    }
    /// Observed points of the model, linear in `q` (3 entries per point, appended to `out`
    /// after clearing it), for the local error estimate of [`Adaptive`]; false if the model
    /// observes nothing (the default).
    fn observe(&self, _which: Observation, _q: &[f64], _out: &mut Vec<f64>) -> bool {
        false
    }
}

/// Which observed points [`DynamicSystem::observe`] returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Observation {
    /// Each body's centre of mass.
    Centers,
    /// Centres of mass, then the model's distinguished points (joints, loaded points).
    Points,
}

/// The integrator state at one time (everything a restart needs besides the Jacobian record).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub t: f64,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    /// True acceleration q''.
    pub qdd: Vec<f64>,
    /// Algorithmic acceleration a of the generalized-α recurrence.
    pub a: Vec<f64>,
    /// Lagrange multipliers (seed sign: the constraint force on the DOFs is −Φ_qᵀ λ).
    pub lambda: Vec<f64>,
}

impl State {
    /// Checks sizes and finiteness against a system with `n` DOFs and `m` constraints.
    pub fn check(&self, n: usize, m: usize) -> Result<()> {
        use crate::error::Error;
        for (name, v, len) in [
            ("q", &self.q, n),
            ("v", &self.v, n),
            ("qdd", &self.qdd, n),
            ("a", &self.a, n),
            ("lambda", &self.lambda, m),
        ] {
            if v.len() != len {
                return Err(Error::Input(format!(
                    "state: {name} has {} entries, the system has {len}",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::Input(format!(
                    "state: {name}[{i}] = {} is not finite",
                    v[i]
                )));
            }
        }
        if !self.t.is_finite() {
            return Err(Error::Input(format!("state: t = {} is not finite", self.t)));
        }
        Ok(())
    }
}
