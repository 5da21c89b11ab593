//! Path following in the load factor: load stepping, spherical arc length (Crisfield) and
//! displacement control, behind one adaptive step driver.

use super::newton::{Check, Monitor, inadmissible};
use super::{
    NewtonFailure, NewtonParams, NewtonReport, StaticSystem, all_finite, dot, newton, norm,
};
use crate::Error;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::ControlFlow;

/// A converged equilibrium state on the path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathPoint {
    /// Load factor λ.
    pub lambda: f64,
    /// Reduced coordinates `u`.
    pub u: Vec<f64>,
    /// Corrector iterations it took (Newton iterations for the start point).
    pub iterations: usize,
}

/// The increment `(Δu, Δλ)` of a converged step (the arc-length predictor takes its direction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Increment {
    pub du: Vec<f64>,
    pub dlambda: f64,
}

/// Why a path-following run stopped before its target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PathFailureReason {
    /// Invalid input (dimensions, step-control parameters, Newton parameters).
    Input(String),
    /// The start state could not be brought into equilibrium.
    Start(NewtonFailure),
    /// A step failed and the cut step size fell below the minimum.
    StepTooSmall {
        /// Size of the last attempt (load increment, arc length or displacement increment).
        size: f64,
        /// Why that attempt failed.
        failure: NewtonFailure,
    },
    /// `max_steps` converged steps without reaching the target.
    MaxSteps(usize),
}

impl fmt::Display for PathFailureReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Input(m) => write!(f, "invalid input: {m}"),
            Self::Start(e) => write!(f, "start state not in equilibrium: {e}"),
            Self::StepTooSmall { size, failure } => {
                write!(
                    f,
                    "step size {size:.3e} below the minimum, last attempt: {failure}"
                )
            }
            Self::MaxSteps(n) => write!(f, "target not reached in {n} steps"),
        }
    }
}

/// A path-following run that stopped before its target. Carries the last converged state (and the
/// increment that led to it) so the caller can report and resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathFailure {
    /// Index of the step that failed (the start point is step 0).
    pub step: usize,
    /// Why.
    pub reason: PathFailureReason,
    /// The last converged state (the start state if no step converged, or if the start failed).
    pub last_converged: PathPoint,
    /// The increment of the last converged step, if any (for an arc-length resume).
    pub last_increment: Option<Increment>,
    /// The record of the last failed attempt.
    pub last_attempt: Option<NewtonReport>,
    /// All converged points of the run, the start first.
    pub points: Vec<PathPoint>,
}

impl fmt::Display for PathFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "path following stopped at step {} ({}); last converged lambda = {}",
            self.step, self.reason, self.last_converged.lambda
        )
    }
}

impl std::error::Error for PathFailure {}

impl From<PathFailure> for Error {
    fn from(p: PathFailure) -> Self {
        Error::Linalg(format!("nonlinear solution: {p}"))
    }
}

impl From<Box<PathFailure>> for Error {
    fn from(p: Box<PathFailure>) -> Self {
        (*p).into()
    }
}

/// Result of a path-following run: the converged points, the start first (the failure is boxed,
/// it carries whole states).
pub type PathResult = std::result::Result<Vec<PathPoint>, Box<PathFailure>>;

/// Load control: λ from the start value to `lambda_end` in adaptive increments, a Newton solve
/// per increment (starting from the last converged `u`, so the first iteration is the tangent
/// predictor).
///
/// After a step that converged in at most `easy_iterations` the increment grows by `growth` (up to
/// `max_increment`); a failed step is retried with the increment times `cut`; below
/// `min_increment` the run stops with a [`PathFailure`]. A cut increment grows back: until it is
/// again at the size that failed, a step counts as easy also when it took no more iterations
/// than the last converged step before the cut (any converged step, if the first step was cut). The last increment is shortened to land
/// on `lambda_end` exactly. Load control cannot pass a limit point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadStepping {
    /// First load increment |Δλ|. Default 0.1.
    pub initial_increment: f64,
    /// Smallest increment tried before giving up. Default 1e-6.
    pub min_increment: f64,
    /// Largest increment. Default 0.5.
    pub max_increment: f64,
    /// Increment factor after an easy step. Default 1.5.
    pub growth: f64,
    /// Increment factor after a failed step. Default 0.5.
    pub cut: f64,
    /// A step is easy if it converged in at most this many iterations. Default 6
    /// (docs/study/static_steps.md).
    pub easy_iterations: usize,
    /// Target load factor. Default 1.
    pub lambda_end: f64,
    /// Maximum number of converged steps. Default 10 000.
    pub max_steps: usize,
    /// Start each step's Newton iteration from the secant extrapolation of the previous
    /// increment, u₀ + (Δλ/Δλ_prev) Δu_prev, instead of from u₀. Default true.
    pub secant_predictor: bool,
}

impl Default for LoadStepping {
    fn default() -> Self {
        Self {
            initial_increment: 0.1,
            min_increment: 1e-6,
            max_increment: 0.5,
            growth: 1.5,
            cut: 0.5,
            easy_iterations: 6,
            lambda_end: 1.0,
            max_steps: 10_000,
            secant_predictor: true,
        }
    }
}

/// Spherical arc length (Crisfield/Riks): each step solves for `(u, λ)` on the sphere
/// `‖Δu‖² + ψ² Δλ² ‖f_ref‖² = Δs²` around the last converged point, `f_ref` taken there.
///
/// Predictor along the tangent `K⁻¹ f_ref`, oriented by the previous increment (the first step in
/// the direction of `lambda_end`). Corrector: bordering, `δu = −K⁻¹ r + δλ K⁻¹ f_ref` (one
/// factorization, two solves per iteration), δλ from the quadratic constraint, the root chosen by
/// the smaller angle between the new and the current step increment. The arc length adapts like
/// the load increment of [`LoadStepping`]. The run ends when λ crosses `lambda_end`; the crossing
/// step is then pulled onto `lambda_end` exactly by a Newton solve from the interpolated state
/// (kept as is if that fails).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArcLength {
    /// First arc length Δs (in the norm `√(‖Δu‖² + ψ²Δλ²‖f_ref‖²)`). Default 0.1.
    pub initial_length: f64,
    /// Smallest arc length tried before giving up. Default 1e-8.
    pub min_length: f64,
    /// Largest arc length. Default 1.
    pub max_length: f64,
    /// Arc-length factor after an easy step. Default 1.5.
    pub growth: f64,
    /// Arc-length factor after a failed step. Default 0.5.
    pub cut: f64,
    /// A step is easy if it converged in at most this many iterations. Default 6
    /// (docs/study/static_steps.md).
    pub easy_iterations: usize,
    /// Load scaling ψ of the constraint (1: spherical, 0: cylindrical). Default 1.
    pub psi: f64,
    /// The run ends when λ crosses this value. Default 1.
    pub lambda_end: f64,
    /// Maximum number of converged steps. Default 10 000.
    pub max_steps: usize,
}

impl Default for ArcLength {
    fn default() -> Self {
        Self {
            initial_length: 0.1,
            min_length: 1e-8,
            max_length: 1.0,
            growth: 1.5,
            cut: 0.5,
            easy_iterations: 6,
            psi: 1.0,
            lambda_end: 1.0,
            max_steps: 10_000,
        }
    }
}

/// Displacement control: component `dof` of `u` is the path parameter, stepped from its start
/// value to `target`; λ is an unknown, found by bordering (`δu = −K⁻¹ r + δλ K⁻¹ f_ref` with δλ
/// such that `u[dof]` takes its prescribed value; one factorization, two solves per iteration).
///
/// Passes load limit points; fails at limit points of `u[dof]` itself (snap-back in that
/// component). Step adaptation as in [`LoadStepping`]; the last increment lands on `target`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisplacementControl {
    /// The controlled component of `u`.
    pub dof: usize,
    /// First increment `|Δu[dof]|`. Default 0.1.
    pub initial_increment: f64,
    /// Smallest increment tried before giving up. Default 1e-8.
    pub min_increment: f64,
    /// Largest increment. Default 1.
    pub max_increment: f64,
    /// Increment factor after an easy step. Default 1.5.
    pub growth: f64,
    /// Increment factor after a failed step. Default 0.5.
    pub cut: f64,
    /// A step is easy if it converged in at most this many iterations. Default 4.
    pub easy_iterations: usize,
    /// Target value of `u[dof]`. Default 1.
    pub target: f64,
    /// Maximum number of converged steps. Default 10 000.
    pub max_steps: usize,
}

impl Default for DisplacementControl {
    fn default() -> Self {
        Self {
            dof: 0,
            initial_increment: 0.1,
            min_increment: 1e-8,
            max_increment: 1.0,
            growth: 1.5,
            cut: 0.5,
            easy_iterations: 4,
            target: 1.0,
            max_steps: 10_000,
        }
    }
}

/// Relative distance to the target below which a step lands on it (a few hundred ulps of the
/// accumulated increments).
const SNAP_REL: f64 = 1e-12;

/// Step-size control shared by the three drivers.
struct Control {
    initial: f64,
    min: f64,
    max: f64,
    growth: f64,
    cut: f64,
    easy_iterations: usize,
    max_steps: usize,
}

/// The step-size control shared by the three path drivers, read from each driver's own
/// (differently named) size fields.
macro_rules! step_control {
    ($ty:ty, $initial:ident, $min:ident, $max:ident) => {
        impl $ty {
            fn control(&self) -> Control {
                Control {
                    initial: self.$initial,
                    min: self.$min,
                    max: self.$max,
                    growth: self.growth,
                    cut: self.cut,
                    easy_iterations: self.easy_iterations,
                    max_steps: self.max_steps,
                }
            }
        }
    };
}
step_control!(
    LoadStepping,
    initial_increment,
    min_increment,
    max_increment
);
step_control!(ArcLength, initial_length, min_length, max_length);
step_control!(
    DisplacementControl,
    initial_increment,
    min_increment,
    max_increment
);

impl Control {
    fn validate(&self) -> std::result::Result<(), String> {
        let ok = self.initial > 0.0
            && self.min > 0.0
            && self.min <= self.max
            && self.max.is_finite()
            && self.growth >= 1.0
            && self.growth.is_finite()
            && self.cut > 0.0
            && self.cut < 1.0;
        if ok {
            Ok(())
        } else {
            Err(format!(
                "step control needs 0 < min <= max < inf, initial > 0, growth >= 1, 0 < cut < 1 \
                 (initial {}, min {}, max {}, growth {}, cut {})",
                self.initial, self.min, self.max, self.growth, self.cut
            ))
        }
    }
}

/// One path-following method: how a step of a given size is attempted.
trait Corrector {
    /// Distance from the state to the target in the step-size measure (∞ if not measurable).
    fn remaining(&self, u: &[f64], lambda: f64) -> f64;
    /// Attempt a step of `size` from the converged `(u0, lambda0)` into `(u, lambda)` (which hold
    /// a copy of the start on entry). `to_target` says the size is the full remaining distance.
    /// Returns whether the target has been reached.
    #[allow(clippy::too_many_arguments)]
    fn attempt<S: StaticSystem + ?Sized>(
        &mut self,
        system: &mut S,
        u0: &[f64],
        lambda0: f64,
        previous: Option<&Increment>,
        size: f64,
        to_target: bool,
        params: &NewtonParams,
        u: &mut [f64],
        lambda: &mut f64,
        report: &mut NewtonReport,
    ) -> std::result::Result<bool, NewtonFailure>;
}

struct Run<'a, S: ?Sized, F> {
    system: &'a mut S,
    params: &'a NewtonParams,
    on_point: F,
    points: Vec<PathPoint>,
}

impl<S: StaticSystem + ?Sized, F: FnMut(&PathPoint) -> ControlFlow<()>> Run<'_, S, F> {
    fn fail(
        self,
        step: usize,
        reason: PathFailureReason,
        start: PathPoint,
        last_increment: Option<Increment>,
        last_attempt: Option<NewtonReport>,
    ) -> PathResult {
        let last_converged = self.points.last().cloned().unwrap_or(start);
        Err(Box::new(PathFailure {
            step,
            reason,
            last_converged,
            last_increment,
            last_attempt,
            points: self.points,
        }))
    }

    /// Record a converged point; `true` if the callback asks to stop.
    fn push(&mut self, point: PathPoint) -> bool {
        let stop = (self.on_point)(&point).is_break();
        self.points.push(point);
        stop
    }

    fn follow<C: Corrector>(
        mut self,
        corrector: &mut C,
        control: &Control,
        u_start: &[f64],
        lambda_start: f64,
        previous: Option<&Increment>,
    ) -> PathResult {
        let start = PathPoint {
            lambda: lambda_start,
            u: u_start.to_vec(),
            iterations: 0,
        };
        let n = self.system.dim();
        let input_error = match (control.validate(), self.params.validate()) {
            (Err(m), _) => Some(m),
            (_, Err(e)) => Some(e.to_string()),
            _ if u_start.len() != n => Some(format!(
                "start state has length {}, the system has dimension {n}",
                u_start.len()
            )),
            _ if !lambda_start.is_finite() || !all_finite(u_start) => {
                Some("start state is not finite".to_string())
            }
            _ if previous.is_some_and(|p| p.du.len() != n) => {
                Some("previous increment has the wrong length".to_string())
            }
            _ => None,
        };
        if let Some(m) = input_error {
            return self.fail(0, PathFailureReason::Input(m), start, None, None);
        }

        // The start state, brought into equilibrium (0 iterations if it already is).
        let mut u = u_start.to_vec();
        let mut lambda = lambda_start;
        let report = match newton(self.system, &mut u, lambda, self.params) {
            Ok(r) => r,
            Err(e) => {
                let reason = PathFailureReason::Input(e.to_string());
                return self.fail(0, reason, start, None, None);
            }
        };
        if let Some(f) = report.failure.clone() {
            return self.fail(0, PathFailureReason::Start(f), start, None, Some(report));
        }
        let point = PathPoint {
            lambda,
            u: u.clone(),
            iterations: report.iterations,
        };
        if self.push(point) || corrector.remaining(&u, lambda) == 0.0 {
            return Ok(self.points);
        }

        let mut previous = previous.cloned();
        let mut size = control.initial.min(control.max);
        let mut step = 1;
        // Recovery after a cut: the size before the first cut of the current stretch and the
        // iterations the last converged step took before it (none before the first step). While
        // the size is below it, a converged step that took no more iterations than that counts as
        // easy, so that a cut size grows back even where no step converges in `easy_iterations`
        // (with a tight tolerance the count hardly depends on the size: Newton converges
        // quadratically from any small enough step).
        let mut recovery: Option<(f64, usize)> = None;
        let mut last_iterations: Option<usize> = None;
        let mut u_new = vec![0.0; n];
        loop {
            if step > control.max_steps {
                let reason = PathFailureReason::MaxSteps(control.max_steps);
                return self.fail(step, reason, start, previous, None);
            }
            let remaining = corrector.remaining(&u, lambda);
            // A size within round-off of the remaining distance lands on the target: otherwise
            // λ = 0.49999999999999994 is followed by a sliver step to 0.5 with 0 iterations.
            let to_target = size >= remaining * (1.0 - SNAP_REL);
            let attempt_size = if to_target { remaining } else { size };
            u_new.copy_from_slice(&u);
            let mut lambda_new = lambda;
            let mut report = NewtonReport::new(lambda);
            let outcome = corrector.attempt(
                self.system,
                &u,
                lambda,
                previous.as_ref(),
                attempt_size,
                to_target,
                self.params,
                &mut u_new,
                &mut lambda_new,
                &mut report,
            );
            match outcome {
                Ok(reached) => {
                    let du = u_new.iter().zip(&u).map(|(a, b)| a - b).collect();
                    previous = Some(Increment {
                        du,
                        dlambda: lambda_new - lambda,
                    });
                    u.copy_from_slice(&u_new);
                    lambda = lambda_new;
                    let point = PathPoint {
                        lambda,
                        u: u.clone(),
                        iterations: report.iterations,
                    };
                    if self.push(point) || reached {
                        return Ok(self.points);
                    }
                    let recovering =
                        recovery.is_some_and(|(_, reference)| report.iterations <= reference);
                    if report.iterations <= control.easy_iterations || recovering {
                        size = (size * control.growth).min(control.max);
                    }
                    if recovery.is_some_and(|(before, _)| size >= before) {
                        recovery = None;
                    }
                    last_iterations = Some(report.iterations);
                    step += 1;
                }
                Err(failure) => {
                    report.converged = false;
                    report.failure = Some(failure.clone());
                    if recovery.is_none() {
                        recovery = Some((attempt_size, last_iterations.unwrap_or(usize::MAX)));
                    }
                    size = attempt_size * control.cut;
                    if size < control.min {
                        let reason = PathFailureReason::StepTooSmall {
                            size: attempt_size,
                            failure,
                        };
                        return self.fail(step, reason, start, previous, Some(report));
                    }
                }
            }
        }
    }
}

struct LoadCorrector {
    lambda_end: f64,
    secant_predictor: bool,
}

impl Corrector for LoadCorrector {
    fn remaining(&self, _u: &[f64], lambda: f64) -> f64 {
        (self.lambda_end - lambda).abs()
    }

    fn attempt<S: StaticSystem + ?Sized>(
        &mut self,
        system: &mut S,
        _u0: &[f64],
        lambda0: f64,
        previous: Option<&Increment>,
        size: f64,
        to_target: bool,
        params: &NewtonParams,
        u: &mut [f64],
        lambda: &mut f64,
        report: &mut NewtonReport,
    ) -> std::result::Result<bool, NewtonFailure> {
        let target = if to_target {
            self.lambda_end
        } else {
            lambda0 + (self.lambda_end - lambda0).signum() * size
        };
        // Secant predictor: u₀ + (Δλ / Δλ_prev) Δu_prev (`u` enters as a copy of u₀).
        if self.secant_predictor
            && let Some(prev) = previous
            && prev.dlambda != 0.0
        {
            let scale = (target - lambda0) / prev.dlambda;
            if scale > 0.0 && scale.is_finite() {
                for (ui, di) in u.iter_mut().zip(&prev.du) {
                    *ui += scale * di;
                }
            }
        }
        *report = newton(system, u, target, params)
            .map_err(|e| NewtonFailure::Inadmissible(e.to_string()))?;
        match report.failure.clone() {
            Some(f) => Err(f),
            None => {
                *lambda = target;
                Ok(to_target)
            }
        }
    }
}

impl LoadStepping {
    /// From `u = 0`, λ = 0 to `lambda_end`. `on_point` is called after every converged point (the
    /// start first) and can stop the run with `ControlFlow::Break`.
    pub fn run<S, F>(&self, system: &mut S, params: &NewtonParams, on_point: F) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let u = vec![0.0; system.dim()];
        self.resume(system, &u, 0.0, params, on_point)
    }

    /// From a saved state `(u, λ)` (e.g. [`PathFailure::last_converged`]) to `lambda_end`. The
    /// state is first re-equilibrated (0 iterations if it is converged) and reported as the first
    /// point.
    pub fn resume<S, F>(
        &self,
        system: &mut S,
        u: &[f64],
        lambda: f64,
        params: &NewtonParams,
        on_point: F,
    ) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let run = Run {
            system,
            params,
            on_point,
            points: Vec::new(),
        };
        let mut corrector = LoadCorrector {
            lambda_end: self.lambda_end,
            secant_predictor: self.secant_predictor,
        };
        run.follow(&mut corrector, &self.control(), u, lambda, None)
    }
}

struct ArcCorrector {
    psi: f64,
    lambda_end: f64,
    /// Initial direction of λ without a previous increment.
    direction: f64,
    r: Vec<f64>,
    f: Vec<f64>,
    dr: Vec<f64>,
    df: Vec<f64>,
}

impl Corrector for ArcCorrector {
    fn remaining(&self, _u: &[f64], lambda: f64) -> f64 {
        if lambda == self.lambda_end {
            0.0
        } else {
            f64::INFINITY
        }
    }

    fn attempt<S: StaticSystem + ?Sized>(
        &mut self,
        system: &mut S,
        u0: &[f64],
        lambda0: f64,
        previous: Option<&Increment>,
        size: f64,
        _to_target: bool,
        params: &NewtonParams,
        u: &mut [f64],
        lambda: &mut f64,
        report: &mut NewtonReport,
    ) -> std::result::Result<bool, NewtonFailure> {
        let n = u.len();
        let ds2 = size * size;
        let Self { r, f, dr, df, .. } = self;
        r.resize(n, 0.0);
        f.resize(n, 0.0);
        dr.resize(n, 0.0);
        df.resize(n, 0.0);
        let load = |e: crate::Error| NewtonFailure::Load(e.to_string());
        let tangent = |e: crate::Error| NewtonFailure::Tangent(e.to_string());
        let solve = |e: crate::Error| NewtonFailure::Solve(e.to_string());

        // Load scaling of the constraint, from f_ref at the start of the step.
        system.load_vector(u0, f).map_err(load)?;
        let ff = self.psi * self.psi * dot(f, f);

        // Predictor along the tangent t = K⁻¹ f_ref at the converged state.
        system.factor_tangent(u0, lambda0).map_err(tangent)?;
        df.copy_from_slice(f);
        system.solve(df).map_err(solve)?;
        let scale = (dot(df, df) + ff).sqrt();
        if !(scale.is_finite() && scale > 0.0) {
            return Err(NewtonFailure::NonFinite);
        }
        let orientation = match previous {
            Some(p) => {
                let c = dot(df, &p.du) + ff * p.dlambda;
                if c != 0.0 {
                    c.signum()
                } else {
                    p.dlambda.signum()
                }
            }
            None => self.direction,
        };
        let dl = orientation * size / scale;
        if params.mixed_tangent {
            let d: Vec<f64> = df.iter().map(|x| dl * x).collect();
            system.correction(u0, &d).map_err(inadmissible)?;
        }
        for i in 0..n {
            u[i] = u0[i] + dl * df[i];
        }
        *lambda = lambda0 + dl;
        report.lambda = *lambda;

        let mut monitor = Monitor::new(params, true);
        let mut small = false;
        loop {
            system.residual(u, *lambda, r).map_err(inadmissible)?;
            system.load_vector(u, f).map_err(load)?;
            let tol = params.tolerance(lambda.abs() * norm(f));
            if monitor.residual(report, norm(r), tol, small, true, true)? == Check::Converged {
                break;
            }
            system.factor_tangent(u, *lambda).map_err(tangent)?;
            for (d, ri) in dr.iter_mut().zip(r.iter()) {
                *d = -ri;
            }
            system.solve(dr).map_err(solve)?;
            df.copy_from_slice(f);
            system.solve(df).map_err(solve)?;
            if !(all_finite(dr) && all_finite(df)) {
                return Err(NewtonFailure::NonFinite);
            }
            // Δu = u − u0, w = Δu + δu_r; ‖w + δλ δu_f‖² + ψ²‖f‖² (Δλ + δλ)² = Δs².
            let dlam = *lambda - lambda0;
            let (mut w_df, mut w_w, mut w_du) = (0.0, 0.0, 0.0);
            let mut df_du = 0.0;
            for i in 0..n {
                let du = u[i] - u0[i];
                let w = du + dr[i];
                w_df += w * df[i];
                w_w += w * w;
                w_du += w * du;
                df_du += df[i] * du;
            }
            let a = dot(df, df) + ff;
            let b = 2.0 * (w_df + ff * dlam);
            let c = w_w + ff * dlam * dlam - ds2;
            let mut disc = b * b - 4.0 * a * c;
            if disc < 0.0 {
                // Round-off tolerance on a tangent (double) root.
                if disc >= -1e-12 * (b * b + (4.0 * a * c).abs()) {
                    disc = 0.0;
                } else {
                    return Err(NewtonFailure::NoArcLengthRoot);
                }
            }
            let q = -0.5 * (b + b.signum() * disc.sqrt());
            let roots = if q != 0.0 { [q / a, c / q] } else { [0.0, 0.0] };
            // Angle with the current step increment: maximise (Δu_new·Δu + ψ²‖f‖² Δλ_new Δλ).
            let cosine = |dl: f64| w_du + dl * df_du + ff * (dlam + dl) * dlam;
            let dl = if cosine(roots[0]) >= cosine(roots[1]) {
                roots[0]
            } else {
                roots[1]
            };
            let mut cn2 = ff * dl * dl;
            for i in 0..n {
                let d = dr[i] + dl * df[i];
                cn2 += d * d;
            }
            let scale = (dot(u, u) + ff * *lambda * *lambda).sqrt();
            monitor.correction(report, cn2.sqrt(), scale)?;
            if params.mixed_tangent {
                let d: Vec<f64> = (0..n).map(|i| dr[i] + dl * df[i]).collect();
                system.correction(u, &d).map_err(inadmissible)?;
            }
            let mut dn2 = 0.0;
            for i in 0..n {
                let d = dr[i] + dl * df[i];
                u[i] += d;
                dn2 += d * d;
            }
            *lambda += dl;
            report.lambda = *lambda;
            report.step_lengths.push(1.0);
            small = (dn2.sqrt() <= params.increment_rel_tol * norm(u)
                && dl.abs() <= params.increment_rel_tol * lambda.abs())
                || monitor.estimate_small();
        }

        // A converged point behind the start (the increment at more than 90° to the previous
        // one, in the arc-length norm) is the path traced backwards: near a limit point a long
        // step can converge to the root on the part already followed. Reject it; the cut step
        // goes on.
        if let Some(p) = previous {
            let mut c = ff * (*lambda - lambda0) * p.dlambda;
            for i in 0..n {
                c += (u[i] - u0[i]) * p.du[i];
            }
            if c < 0.0 {
                return Err(NewtonFailure::Reversed);
            }
        }

        // Crossing lambda_end: pull the point onto it.
        let end = self.lambda_end;
        if (lambda0 - end) * (*lambda - end) > 0.0 || *lambda == lambda0 {
            return Ok(false);
        }
        if *lambda != end {
            let theta = (end - lambda0) / (*lambda - lambda0);
            let mut trial: Vec<f64> = (0..n).map(|i| u0[i] + theta * (u[i] - u0[i])).collect();
            if let Ok(landing) = newton(system, &mut trial, end, params)
                && landing.converged
            {
                u.copy_from_slice(&trial);
                *lambda = end;
                report.lambda = end;
                report.iterations += landing.iterations;
                report.residual_norms.extend(landing.residual_norms);
                report.correction_norms.extend(landing.correction_norms);
                report.step_lengths.extend(landing.step_lengths);
                report.tolerance = landing.tolerance;
            }
        }
        Ok(true)
    }
}

impl ArcLength {
    /// From `u = 0`, λ = 0 until λ crosses `lambda_end`; see [`LoadStepping::run`].
    pub fn run<S, F>(&self, system: &mut S, params: &NewtonParams, on_point: F) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let u = vec![0.0; system.dim()];
        self.resume(system, &u, 0.0, None, params, on_point)
    }

    /// From a saved state `(u, λ)`; `previous` (e.g. [`PathFailure::last_increment`]) orients the
    /// first predictor, without it the first step goes towards `lambda_end`.
    pub fn resume<S, F>(
        &self,
        system: &mut S,
        u: &[f64],
        lambda: f64,
        previous: Option<&Increment>,
        params: &NewtonParams,
        on_point: F,
    ) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let mut corrector = ArcCorrector {
            psi: self.psi,
            lambda_end: self.lambda_end,
            direction: if self.lambda_end >= lambda { 1.0 } else { -1.0 },
            r: Vec::new(),
            f: Vec::new(),
            dr: Vec::new(),
            df: Vec::new(),
        };
        let run = Run {
            system,
            params,
            on_point,
            points: Vec::new(),
        };
        if !(self.psi >= 0.0 && self.psi.is_finite() && self.lambda_end.is_finite()) {
            let start = PathPoint {
                lambda,
                u: u.to_vec(),
                iterations: 0,
            };
            let reason = PathFailureReason::Input(format!(
                "arc length needs finite psi >= 0 and lambda_end (psi {}, lambda_end {})",
                self.psi, self.lambda_end
            ));
            return run.fail(0, reason, start, None, None);
        }
        run.follow(&mut corrector, &self.control(), u, lambda, previous)
    }
}

struct DisplacementCorrector {
    dof: usize,
    target: f64,
    r: Vec<f64>,
    f: Vec<f64>,
    dr: Vec<f64>,
    df: Vec<f64>,
}

impl Corrector for DisplacementCorrector {
    fn remaining(&self, u: &[f64], _lambda: f64) -> f64 {
        (self.target - u[self.dof]).abs()
    }

    fn attempt<S: StaticSystem + ?Sized>(
        &mut self,
        system: &mut S,
        u0: &[f64],
        _lambda0: f64,
        _previous: Option<&Increment>,
        size: f64,
        to_target: bool,
        params: &NewtonParams,
        u: &mut [f64],
        lambda: &mut f64,
        report: &mut NewtonReport,
    ) -> std::result::Result<bool, NewtonFailure> {
        let n = u.len();
        let j = self.dof;
        let prescribed = if to_target {
            self.target
        } else {
            u0[j] + (self.target - u0[j]).signum() * size
        };
        let Self { r, f, dr, df, .. } = self;
        r.resize(n, 0.0);
        f.resize(n, 0.0);
        dr.resize(n, 0.0);
        df.resize(n, 0.0);
        let mut monitor = Monitor::new(params, true);
        let mut small = false;
        loop {
            system.residual(u, *lambda, r).map_err(inadmissible)?;
            system
                .load_vector(u, f)
                .map_err(|e| NewtonFailure::Load(e.to_string()))?;
            let tol = params.tolerance(lambda.abs() * norm(f));
            let on_constraint = u[j] == prescribed;
            // The first residual (before the prescribed increment is applied) is not a
            // divergence reference: it is the converged residual of the previous point.
            let check =
                monitor.residual(report, norm(r), tol, small, on_constraint, on_constraint)?;
            if check == Check::Converged {
                return Ok(to_target);
            }
            system
                .factor_tangent(u, *lambda)
                .map_err(|e| NewtonFailure::Tangent(e.to_string()))?;
            for (d, ri) in dr.iter_mut().zip(r.iter()) {
                *d = -ri;
            }
            system
                .solve(dr)
                .map_err(|e| NewtonFailure::Solve(e.to_string()))?;
            df.copy_from_slice(f);
            system
                .solve(df)
                .map_err(|e| NewtonFailure::Solve(e.to_string()))?;
            if !(all_finite(dr) && all_finite(df)) {
                return Err(NewtonFailure::NonFinite);
            }
            let pivot = df[j];
            if pivot == 0.0 {
                return Err(NewtonFailure::ControlPivot);
            }
            let dl = (prescribed - u[j] - dr[j]) / pivot;
            if !dl.is_finite() {
                return Err(NewtonFailure::ControlPivot);
            }
            let mut dn2 = 0.0;
            for i in 0..n {
                let d = dr[i] + dl * df[i];
                dn2 += d * d;
            }
            monitor.correction(report, dn2.sqrt(), norm(u))?;
            for i in 0..n {
                u[i] += dr[i] + dl * df[i];
            }
            u[j] = prescribed;
            *lambda += dl;
            report.lambda = *lambda;
            report.step_lengths.push(1.0);
            small = (dn2.sqrt() <= params.increment_rel_tol * norm(u)
                && dl.abs() <= params.increment_rel_tol * lambda.abs())
                || monitor.estimate_small();
        }
    }
}

impl DisplacementControl {
    /// From `u = 0`, λ = 0 until `u[dof]` reaches `target`; see [`LoadStepping::run`].
    pub fn run<S, F>(&self, system: &mut S, params: &NewtonParams, on_point: F) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let u = vec![0.0; system.dim()];
        self.resume(system, &u, 0.0, params, on_point)
    }

    /// From a saved state `(u, λ)` until `u[dof]` reaches `target`.
    pub fn resume<S, F>(
        &self,
        system: &mut S,
        u: &[f64],
        lambda: f64,
        params: &NewtonParams,
        on_point: F,
    ) -> PathResult
    where
        S: StaticSystem + ?Sized,
        F: FnMut(&PathPoint) -> ControlFlow<()>,
    {
        let run = Run {
            system,
            params,
            on_point,
            points: Vec::new(),
        };
        if self.dof >= u.len() || !self.target.is_finite() {
            let start = PathPoint {
                lambda,
                u: u.to_vec(),
                iterations: 0,
            };
            let reason = PathFailureReason::Input(format!(
                "displacement control of component {} (of {}) to target {}",
                self.dof,
                u.len(),
                self.target
            ));
            return run.fail(0, reason, start, None, None);
        }
        let mut corrector = DisplacementCorrector {
            dof: self.dof,
            target: self.target,
            r: Vec::new(),
            f: Vec::new(),
            dr: Vec::new(),
            df: Vec::new(),
        };
        run.follow(&mut corrector, &self.control(), u, lambda, None)
    }
}
