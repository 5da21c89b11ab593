//! Newton–Raphson at a fixed load factor, and the convergence bookkeeping shared with the
//! path-following correctors.

use super::{StaticSystem, all_finite, norm};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Convergence and safeguard settings of a Newton solve (also used by the path-following
/// correctors).
///
/// Convergence: `‖r‖ ≤ max(residual_rel_tol · |λ| ‖f_ref‖, residual_abs_tol)`, or a correction
/// below `increment_rel_tol · ‖u‖` (round-off level: nothing more can be gained), or Deuflhard's
/// estimate of the error left after a contracting correction, `Θ/(1−Θ) ‖δu_k‖` with
/// `Θ = ‖δu_k‖/‖δu_{k−1}‖ < 1`, below `increment_rel_tol · ‖u‖`. The last criterion is what makes
/// loads in the linear range converge: the residual of the assembled internal forces has a
/// round-off floor set by the membrane stiffness, not by the load (about 2e-8 on the hemisphere
/// with hole whatever the load), so for small loads the residual test cannot be met, while the
/// corrections still contract from the linear solve to round-off in one step. Failure: no
/// convergence within `max_iterations`, a residual that is not finite or grows by
/// `divergence_factor` over the first one, a correction that is not smaller than
/// `max_contraction` times the previous one, or a trial state the model refuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NewtonParams {
    /// Maximum number of Newton corrections (tangent solves). Default 25.
    pub max_iterations: usize,
    /// Residual tolerance relative to the load norm `|λ| ‖f_ref‖`. Default 1e-8.
    pub residual_rel_tol: f64,
    /// Absolute floor of the residual tolerance (in the units of `r`), governs near λ = 0 and for
    /// pure dead-load states; never more than 1e-3 of a nonzero load norm. Default 1e-10.
    pub residual_abs_tol: f64,
    /// Converged when a correction satisfies `‖δu‖ ≤ increment_rel_tol · ‖u‖` (and, in the
    /// path-following correctors, `|δλ| ≤ increment_rel_tol · |λ|`). Default 1e-10.
    pub increment_rel_tol: f64,
    /// Backtracking line search on `‖r‖` (Armijo condition with safeguarded quadratic
    /// interpolation; inadmissible trial states are halved). Default off. Only used by [`newton`]
    /// (and therefore load stepping); the arc-length and displacement-control correctors take full
    /// steps.
    pub line_search: bool,
    /// Maximum number of step-length reductions per line search. Default 10.
    pub line_search_max_backtracks: usize,
    /// Divergence: fail when `‖r‖` exceeds this factor times the larger of the first two residuals
    /// of the solve (the first correction may raise the residual; that is not divergence).
    /// Default 1e3.
    pub divergence_factor: f64,
    /// Contraction test (Deuflhard's monotonicity idea on the correction norms): fail when a
    /// correction is at least this factor times the previous one, i.e. the iteration does not
    /// contract. This is what stops a load-controlled step past a limit point from jumping to a
    /// remote branch. `None` disables it; it is not applied while line search is on. Default
    /// `Some(4.0)`, the setting `rkdms study static-steps` chose (docs/study/static_steps.md): at
    /// 1.0 the first corrections of smooth large-rotation steps, which often grow before Newton
    /// settles, fail the test and cut the steps (3–8× the factorizations); at 8 and without the
    /// test, load stepping jumps over the two-bar truss's limit point.
    pub max_contraction: Option<f64>,
    /// Mixed-integration-point Newton (Magisano, Leonetti & Garcea, CMAME 313 (2017)): after
    /// each full correction the model is told the step ([`StaticSystem::correction`]) and may
    /// form the next tangent with the stress of the linearised strain prediction. The residual,
    /// the tests and the converged answer are those of plain Newton; only the iteration changes.
    /// Used by the assumed membrane strains (their membrane stress); a no-op for the exact
    /// strain. Default on: with `regge1` + `proj1-deg2` on the shipped static scenes it needs
    /// 1.0–2.5× fewer factorizations for the same answer (hemisphere with a hole 91 → 49, roll-up
    /// 198 → 79, pull-out cylinder 223 → 186, clamped plate 43 → 43; never more), measured by
    /// `python3 scripts/mixed_tangent_compare.py` (docs/study/mixed_tangent.md).
    pub mixed_tangent: bool,
}

impl Default for NewtonParams {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            residual_rel_tol: 1e-8,
            residual_abs_tol: 1e-10,
            increment_rel_tol: 1e-10,
            line_search: false,
            line_search_max_backtracks: 10,
            divergence_factor: 1e3,
            max_contraction: Some(4.0),
            mixed_tangent: true,
        }
    }
}

impl NewtonParams {
    /// Check the values (non-negative tolerances, at least one iteration, ...).
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::Input(format!("NewtonParams: {what}")));
        if self.max_iterations == 0 {
            return bad("max_iterations must be at least 1");
        }
        for (name, v) in [
            ("residual_rel_tol", self.residual_rel_tol),
            ("residual_abs_tol", self.residual_abs_tol),
            ("increment_rel_tol", self.increment_rel_tol),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(&format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        if self.residual_rel_tol == 0.0 && self.residual_abs_tol == 0.0 {
            return bad("residual_rel_tol and residual_abs_tol are both zero");
        }
        if self.divergence_factor.is_nan() || self.divergence_factor <= 1.0 {
            return bad(&format!(
                "divergence_factor must be > 1, got {}",
                self.divergence_factor
            ));
        }
        if let Some(c) = self.max_contraction
            && (c.is_nan() || c <= 0.0)
        {
            return bad(&format!("max_contraction must be > 0, got {c}"));
        }
        Ok(())
    }

    /// The residual tolerance for a load norm `|λ| ‖f_ref‖`. Under a load the absolute floor is
    /// capped at 1e-3 of it: a load below `residual_abs_tol` (a linear-range check of a soft
    /// structure) must not be "converged" at u = 0.
    pub fn tolerance(&self, load_norm: f64) -> f64 {
        let floor = if load_norm > 0.0 {
            self.residual_abs_tol.min(1e-3 * load_norm)
        } else {
            self.residual_abs_tol
        };
        (self.residual_rel_tol * load_norm).max(floor)
    }
}

/// Why a Newton solve (or a path-following corrector) failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NewtonFailure {
    /// Not converged within `max_iterations`.
    MaxIterations,
    /// The residual grew by `growth` over the larger of the first two residuals of the solve.
    Diverged { growth: f64 },
    /// A residual or a correction is not finite.
    NonFinite,
    /// A correction was `ratio` times the previous one (`ratio ≥ max_contraction`).
    NotContracting { ratio: f64 },
    /// The model refused a state (its `residual` returned an error, e.g. inverted elements).
    Inadmissible(String),
    /// The tangent could not be factorized.
    Tangent(String),
    /// The solve with the factorized tangent failed.
    Solve(String),
    /// The model could not evaluate the reference load.
    Load(String),
    /// The line search found no acceptable step length.
    LineSearch,
    /// Arc length: the constraint has no real root for this correction (discriminant < 0).
    NoArcLengthRoot,
    /// Arc length: the corrector converged behind the start of the step (the increment points
    /// backwards along the path, at more than 90° to the previous one).
    Reversed,
    /// Displacement control: the controlled component does not respond to the load,
    /// `(K⁻¹ f_ref)_j = 0` (a limit point of the controlled component).
    ControlPivot,
}

impl fmt::Display for NewtonFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MaxIterations => write!(f, "no convergence within the iteration limit"),
            Self::Diverged { growth } => {
                write!(f, "diverged (residual grew {growth:.3e}x)")
            }
            Self::NonFinite => write!(f, "non-finite residual or correction"),
            Self::NotContracting { ratio } => {
                write!(
                    f,
                    "not contracting (correction {ratio:.3e}x the previous one)"
                )
            }
            Self::Inadmissible(m) => write!(f, "inadmissible state: {m}"),
            Self::Tangent(m) => write!(f, "tangent factorization failed: {m}"),
            Self::Solve(m) => write!(f, "tangent solve failed: {m}"),
            Self::Load(m) => write!(f, "reference load failed: {m}"),
            Self::LineSearch => write!(f, "line search found no acceptable step"),
            Self::NoArcLengthRoot => write!(f, "arc-length constraint has no real root"),
            Self::Reversed => write!(f, "arc length converged behind the start of the step"),
            Self::ControlPivot => {
                write!(f, "controlled component does not respond to the load")
            }
        }
    }
}

/// The record of one Newton solve (or one path-following step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NewtonReport {
    /// Whether the solve converged (then `failure` is `None`).
    pub converged: bool,
    /// Number of corrections (tangent factorizations and solves) done.
    pub iterations: usize,
    /// `‖r‖` at every iterate, the starting point first.
    pub residual_norms: Vec<f64>,
    /// Norm of every Newton correction (before line-search scaling).
    pub correction_norms: Vec<f64>,
    /// Step length of every correction (1 without line search).
    pub step_lengths: Vec<f64>,
    /// The residual tolerance used (of the last iterate in the path correctors).
    pub tolerance: f64,
    /// The load factor (at the end of the solve).
    pub lambda: f64,
    /// Why it failed.
    pub failure: Option<NewtonFailure>,
}

impl NewtonReport {
    pub(crate) fn new(lambda: f64) -> Self {
        Self {
            converged: false,
            iterations: 0,
            residual_norms: Vec::new(),
            correction_norms: Vec::new(),
            step_lengths: Vec::new(),
            tolerance: 0.0,
            lambda,
            failure: None,
        }
    }

    /// `Ok(self)` if converged, otherwise an [`Error`] naming the failure.
    pub fn into_result(self) -> Result<Self> {
        match &self.failure {
            None if self.converged => Ok(self),
            failure => Err(Error::Linalg(format!(
                "Newton at lambda = {}: {} after {} iterations (residual {:.3e}, tolerance {:.3e})",
                self.lambda,
                failure
                    .as_ref()
                    .map_or_else(|| "not converged".to_string(), |f| f.to_string()),
                self.iterations,
                self.residual_norms.last().copied().unwrap_or(f64::NAN),
                self.tolerance
            ))),
        }
    }

    /// The last residual norm.
    pub fn final_residual(&self) -> f64 {
        self.residual_norms.last().copied().unwrap_or(f64::NAN)
    }
}

/// Outcome of a residual check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Check {
    Converged,
    Continue,
}

/// Convergence, divergence and contraction bookkeeping of one iteration, recorded in a report.
pub(crate) struct Monitor<'a> {
    params: &'a NewtonParams,
    contraction: Option<f64>,
    r0: Option<f64>,
    reference_count: usize,
    prev_correction: Option<f64>,
    /// The error estimate after the last correction is below the increment tolerance.
    estimate_small: bool,
}

impl<'a> Monitor<'a> {
    pub(crate) fn new(params: &'a NewtonParams, contraction: bool) -> Self {
        Self {
            params,
            contraction: if contraction {
                params.max_contraction
            } else {
                None
            },
            r0: None,
            reference_count: 0,
            prev_correction: None,
            estimate_small: false,
        }
    }

    /// Record the residual norm `rn` of the current iterate and decide. `may_converge` is false
    /// while a constraint is not yet satisfied; `reference` says whether `rn` may serve as the
    /// divergence reference (the first such residual is used).
    pub(crate) fn residual(
        &mut self,
        report: &mut NewtonReport,
        rn: f64,
        tol: f64,
        small_increment: bool,
        may_converge: bool,
        reference: bool,
    ) -> std::result::Result<Check, NewtonFailure> {
        report.residual_norms.push(rn);
        report.tolerance = tol;
        if !rn.is_finite() {
            return Err(NewtonFailure::NonFinite);
        }
        if may_converge && (rn <= tol || small_increment) {
            report.converged = true;
            return Ok(Check::Converged);
        }
        // The reference is the larger of the first two eligible residuals: the first correction
        // of a load step from equilibrium routinely raises the residual by orders of magnitude
        // (the linear step stretches the mid-surface), which is not divergence.
        match (self.r0, self.reference_count) {
            (Some(r0), n) if n >= 2 => {
                let growth = rn / r0;
                if growth > self.params.divergence_factor {
                    return Err(NewtonFailure::Diverged { growth });
                }
            }
            (r0, n) if reference => {
                self.r0 = Some(r0.unwrap_or(0.0).max(rn).max(tol));
                self.reference_count = n + 1;
            }
            _ => {}
        }
        if report.iterations >= self.params.max_iterations {
            return Err(NewtonFailure::MaxIterations);
        }
        Ok(Check::Continue)
    }

    /// Record a correction of norm `cn` (before it is applied) at a state of norm `scale` (in the
    /// norm of `cn`), apply the contraction test and update the error estimate.
    /// Whether the error estimate after the last recorded correction is within
    /// `increment_rel_tol` (valid for a full step; the caller ignores it after a line search).
    pub(crate) fn estimate_small(&self) -> bool {
        self.estimate_small
    }

    pub(crate) fn correction(
        &mut self,
        report: &mut NewtonReport,
        cn: f64,
        scale: f64,
    ) -> std::result::Result<(), NewtonFailure> {
        report.correction_norms.push(cn);
        self.estimate_small = false;
        if !cn.is_finite() {
            return Err(NewtonFailure::NonFinite);
        }
        if let Some(prev) = self.prev_correction
            && prev > 0.0
        {
            let ratio = cn / prev;
            if let Some(limit) = self.contraction
                && ratio >= limit
            {
                return Err(NewtonFailure::NotContracting { ratio });
            }
            // ‖u* − u_{k+1}‖ ≲ Θ/(1−Θ) ‖δu_k‖ for a contracting iteration (Deuflhard).
            self.estimate_small =
                ratio < 1.0 && ratio / (1.0 - ratio) * cn <= self.params.increment_rel_tol * scale;
        }
        self.prev_correction = Some(cn);
        report.iterations += 1;
        Ok(())
    }
}

pub(crate) fn inadmissible(e: Error) -> NewtonFailure {
    NewtonFailure::Inadmissible(e.to_string())
}

/// Solve `r(u, λ) = 0` for `u` at fixed `λ` by Newton–Raphson, starting from `u`.
///
/// On convergence `u` holds the solution; on failure `u` is restored to its value on entry. In
/// both cases the report gives the iterations, the residual history and (on failure) the reason:
/// a failure to converge is not an `Err`, so a caller (load stepping) can react to it. `Err` is
/// returned only for invalid input (`u.len() != dim`, invalid parameters).
///
/// The tolerance uses `‖f_ref‖` at the starting point. Each iteration factorizes the tangent at
/// the current iterate and does one solve.
pub fn newton<S: StaticSystem + ?Sized>(
    system: &mut S,
    u: &mut [f64],
    lambda: f64,
    params: &NewtonParams,
) -> Result<NewtonReport> {
    params.validate()?;
    let n = system.dim();
    if u.len() != n {
        return Err(Error::Input(format!(
            "newton: u has length {}, the system has dimension {n}",
            u.len()
        )));
    }
    if !lambda.is_finite() {
        return Err(Error::Input(format!("newton: lambda = {lambda}")));
    }
    let start = u.to_vec();
    let mut report = NewtonReport::new(lambda);
    if let Err(failure) = iterate(system, u, lambda, params, &mut report) {
        u.copy_from_slice(&start);
        report.converged = false;
        report.failure = Some(failure);
    }
    Ok(report)
}

fn iterate<S: StaticSystem + ?Sized>(
    system: &mut S,
    u: &mut [f64],
    lambda: f64,
    params: &NewtonParams,
    report: &mut NewtonReport,
) -> std::result::Result<(), NewtonFailure> {
    let n = u.len();
    let mut f = vec![0.0; n];
    system
        .load_vector(u, &mut f)
        .map_err(|e| NewtonFailure::Load(e.to_string()))?;
    let tol = params.tolerance(lambda.abs() * norm(&f));
    let mut r = vec![0.0; n];
    system.residual(u, lambda, &mut r).map_err(inadmissible)?;
    let mut rn = norm(&r);
    let mut monitor = Monitor::new(params, !params.line_search);
    let mut small = false;
    let mut d = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut r_trial = vec![0.0; n];
    loop {
        if monitor.residual(report, rn, tol, small, true, true)? == Check::Converged {
            return Ok(());
        }
        system
            .factor_tangent(u, lambda)
            .map_err(|e| NewtonFailure::Tangent(e.to_string()))?;
        for (di, ri) in d.iter_mut().zip(&r) {
            *di = -ri;
        }
        system
            .solve(&mut d)
            .map_err(|e| NewtonFailure::Solve(e.to_string()))?;
        if !all_finite(&d) {
            report.correction_norms.push(f64::NAN);
            return Err(NewtonFailure::NonFinite);
        }
        let dn = norm(&d);
        monitor.correction(report, dn, norm(u))?;
        let alpha = if params.line_search {
            line_search(system, u, lambda, &d, rn, params, &mut trial, &mut r_trial)?
        } else {
            if params.mixed_tangent {
                system.correction(u, &d).map_err(inadmissible)?;
            }
            for i in 0..n {
                trial[i] = u[i] + d[i];
            }
            system
                .residual(&trial, lambda, &mut r_trial)
                .map_err(inadmissible)?;
            1.0
        };
        report.step_lengths.push(alpha);
        u.copy_from_slice(&trial);
        std::mem::swap(&mut r, &mut r_trial);
        rn = norm(&r);
        small = alpha * dn <= params.increment_rel_tol * norm(u)
            || (alpha == 1.0 && monitor.estimate_small());
    }
}

/// Backtracking on `‖r(u + α d)‖` with the Armijo condition; returns α with `trial = u + α d`
/// and `r_trial` its residual.
#[allow(clippy::too_many_arguments)]
fn line_search<S: StaticSystem + ?Sized>(
    system: &mut S,
    u: &[f64],
    lambda: f64,
    d: &[f64],
    rn: f64,
    params: &NewtonParams,
    trial: &mut [f64],
    r_trial: &mut [f64],
) -> std::result::Result<f64, NewtonFailure> {
    const ARMIJO: f64 = 1e-4;
    let mut alpha = 1.0;
    for _ in 0..=params.line_search_max_backtracks {
        for i in 0..u.len() {
            trial[i] = u[i] + alpha * d[i];
        }
        let next = match system.residual(trial, lambda, r_trial) {
            Ok(()) => {
                let rt = norm(r_trial);
                if rt.is_finite() && rt <= (1.0 - ARMIJO * alpha) * rn {
                    return Ok(alpha);
                }
                if rt.is_finite() {
                    // φ(α) = ‖r(u + α d)‖², φ(0) = rn², φ'(0) = −2 rn² for the Newton direction.
                    let phi0 = rn * rn;
                    let curvature = (rt * rt - phi0 + 2.0 * phi0 * alpha) / (alpha * alpha);
                    if curvature > 0.0 {
                        (phi0 / curvature).clamp(0.1 * alpha, 0.5 * alpha)
                    } else {
                        0.5 * alpha
                    }
                } else {
                    0.5 * alpha
                }
            }
            Err(_) => 0.5 * alpha,
        };
        alpha = next;
    }
    Err(NewtonFailure::LineSearch)
}
