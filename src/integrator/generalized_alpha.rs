//! Generalized-α for the index-3 DAE in the Arnold–Brüls form (Multibody Syst. Dyn. 18, 2007):
//! equilibrium and constraints hold exactly at t_{n+1}; only the algorithmic acceleration `a`
//! is α-averaged and carried as state.
//!
//! ```text
//! q_{n+1} = q_n + h v_n + h² (½ − β) a_n + h² β a_{n+1}
//! v_{n+1} = v_n + h (1 − γ) a_n + h γ a_{n+1}
//! (1 − α_m) a_{n+1} + α_m a_n = (1 − α_f) q''_{n+1} + α_f q''_n
//! ```
//!
//! Newton on the scaled saddle-point system (s = β h², Bottasso–Bauchau–Cardona 2007), so the
//! matrix is O(1) in h: `[s S_t, Φ_qᵀ; Φ_q, 0] [Δq; Δλ̃] = −[s r; Φ]`, `Δλ = Δλ̃ / s`,
//! `S_t = β' M + γ' C_t + K_t`, `β' = (1 − α_m)/(β h² (1 − α_f))`, `γ' = γ/(β h)`.
//! Convergence: weighted RMS of both Δq and Δλ ≤ 1 (OpenTurbine / Chrono style).

use super::{DynamicSystem, MatrixCoefficients, State};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Chung–Hulbert parameters (the convention of Arnold–Brüls and OpenTurbine; MFEM and OpenSees
/// use the complement α ↦ 1 − α).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenAlphaParams {
    pub rho_inf: f64,
    pub alpha_m: f64,
    pub alpha_f: f64,
    pub beta: f64,
    pub gamma: f64,
}

impl GenAlphaParams {
    /// `α_m = (2ρ∞ − 1)/(ρ∞ + 1)`, `α_f = ρ∞/(ρ∞ + 1)`, `γ = ½ + α_f − α_m`,
    /// `β = (γ + ½)²/4`. ρ∞ is the spectral radius at infinite step size, in [0, 1].
    pub fn from_rho_inf(rho_inf: f64) -> Result<GenAlphaParams> {
        if !(rho_inf.is_finite() && (0.0..=1.0).contains(&rho_inf)) {
            return Err(Error::Input(format!(
                "generalized-α: rho_inf = {rho_inf} must lie in [0, 1]"
            )));
        }
        let alpha_m = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0);
        let alpha_f = rho_inf / (rho_inf + 1.0);
        let gamma = 0.5 + alpha_f - alpha_m;
        let beta = 0.25 * (gamma + 0.5) * (gamma + 0.5);
        Ok(GenAlphaParams {
            rho_inf,
            alpha_m,
            alpha_f,
            beta,
            gamma,
        })
    }

    /// Iteration-matrix coefficients of the scaled system for step `h`:
    /// `s β' M + s γ' C_t + s K_t` with `s = β h²`.
    pub fn coefficients(&self, h: f64) -> MatrixCoefficients {
        let s = self.beta * h * h;
        MatrixCoefficients {
            c_m: (1.0 - self.alpha_m) / (1.0 - self.alpha_f),
            c_c: s * self.gamma / (self.beta * h),
            c_k: s,
        }
    }
}

/// When the iteration matrix is formed again.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum JacobianPolicy {
    /// Full Newton.
    EveryIteration,
    /// Modified Newton: once per step.
    #[default]
    EveryStep,
    /// Reused across steps; refreshed after `max_age` steps, on slow convergence (contraction
    /// rate above `NewtonOptions::refresh_rate`) and on failure (the step is then retried).
    Reuse { max_age: usize },
}

/// The time-stepping scheme of [`GenAlpha`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Arnold–Brüls generalized-α (numerical dissipation set by ρ∞).
    #[default]
    GeneralizedAlpha,
    /// Energy-conserving discrete-gradient step (no numerical dissipation; ρ∞ unused):
    ///
    /// ```text
    /// M (v_{n+1} − v_n)/h + ∇̄Π(q_n, q_{n+1}) + Φ_qᵀ λ = 0,   q_{n+1} − q_n = h (v_n + v_{n+1})/2,
    /// Φ(q_{n+1}) = 0,
    /// ∇̄Π = ½ (∇Π_n + ∇Π_{n+1}) + [Π_{n+1} − Π_n − ½ (∇Π_n + ∇Π_{n+1})·Δq] Δq / |Δq|²
    /// ```
    ///
    /// so ∇̄Π·Δq = Π_{n+1} − Π_n exactly and, for constraints linear in q (the spherical joints),
    /// λ·Φ_q Δq = λ·(Φ_{n+1} − Φ_n) = 0: T + Π is conserved to the Newton tolerance for
    /// conservative loads. Needs [`DynamicSystem::last_potential`] and
    /// [`DynamicSystem::kinetic_energy`]; fixed steps only. The state's `qdd` and `a` hold the
    /// mean acceleration (v_{n+1} − v_n)/h, `lambda` the multiplier of the step.
    EnergyConserving,
}

/// Newton predictor (the start of the iteration for q''_{n+1}; a, v and q follow from the
/// recurrence, λ starts from the last step).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Predictor {
    /// q''_{n+1} = 0 (OpenTurbine).
    ZeroAcceleration,
    /// q''_{n+1} = q''_n. On the double pendulum (n = 4, h = 1 ms, ρ∞ = 0.9, 2 s) with state
    /// scaled tolerances: 4.47 Newton iterations per step against 4.55 with q'' = 0
    /// (`docs/study/dynamics.notes.md`, "Newton iterations").
    #[default]
    ConstantAcceleration,
    /// Energy-conserving scheme only (generalized-α treats it as `ConstantAcceleration`):
    /// the mean acceleration of the step extrapolated linearly from the last two steps,
    /// 2 a_{n−1/2} − a_{n−3/2} (the state's `a` holds the previous step's mean acceleration).
    /// Not better on the double pendulum (default scene, 2 s): 9279 Newton iterations against
    /// 9144, 1742 against 1588 up to 0.6 s (the extrapolation amplifies the step-to-step
    /// oscillation of the accelerations), 7537 against 7556 after (`docs/study/dynamics.notes.md`).
    LinearAcceleration,
}

/// What the relative Newton tolerance is relative to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ToleranceScale {
    /// Each entry to itself: `atol + rtol |q_i|`, `atol_lambda + rtol |λ_j|` (entries near zero,
    /// such as an unloaded joint direction, are held to the absolute tolerance alone).
    Component,
    /// To the size of the state at the start of the step: `atol + rtol max_i |q_i|`,
    /// `atol_lambda + rtol max_j |λ_j|`.
    #[default]
    State,
}

/// Newton tolerances and Jacobian policy. Defaults (atol 1e-8 m, rtol 1e-6, atol_lambda 1e-6 N)
/// measured on the pendulum at n = 2: against rtol 1e-8 / atol 1e-10, z_D(0.5 s) changes by
/// < 1e-6 m and the Newton iterations per step fall from 5.1 to 4.1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewtonOptions {
    /// Absolute tolerance on Δq (units of q, m for the shells).
    #[serde(default = "d_atol")]
    pub atol: f64,
    /// Relative tolerance on Δq and Δλ.
    #[serde(default = "d_rtol")]
    pub rtol: f64,
    /// Absolute tolerance on Δλ (units of λ, N for the spherical joints).
    #[serde(default = "d_atol_lambda")]
    pub atol_lambda: f64,
    #[serde(default = "d_max_iter")]
    pub max_iterations: usize,
    #[serde(default)]
    pub jacobian: JacobianPolicy,
    /// Contraction rate of successive corrections above which a stale Jacobian is refreshed.
    #[serde(default = "d_refresh_rate")]
    pub refresh_rate: f64,
    #[serde(default)]
    pub predictor: Predictor,
    #[serde(default)]
    pub scale: ToleranceScale,
}

fn d_atol() -> f64 {
    1e-8
}
fn d_rtol() -> f64 {
    1e-6
}
fn d_atol_lambda() -> f64 {
    1e-6
}
fn d_max_iter() -> usize {
    12
}
fn d_refresh_rate() -> f64 {
    0.3
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            atol: d_atol(),
            rtol: d_rtol(),
            atol_lambda: d_atol_lambda(),
            max_iterations: d_max_iter(),
            jacobian: JacobianPolicy::default(),
            refresh_rate: d_refresh_rate(),
            predictor: Predictor::default(),
            scale: ToleranceScale::default(),
        }
    }
}

impl NewtonOptions {
    pub fn validate(&self) -> Result<()> {
        for (k, v) in [
            ("atol", self.atol),
            ("rtol", self.rtol),
            ("atol_lambda", self.atol_lambda),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Input(format!(
                    "newton: {k} = {v} must be finite and non-negative"
                )));
            }
        }
        if self.atol == 0.0 && self.rtol == 0.0 {
            return Err(Error::Input("newton: atol and rtol are both zero".into()));
        }
        if self.max_iterations == 0 {
            return Err(Error::Input(
                "newton: max_iterations must be at least 1".into(),
            ));
        }
        if let JacobianPolicy::Reuse { max_age: 0 } = self.jacobian {
            return Err(Error::Input(
                "newton: jacobian reuse max_age must be at least 1".into(),
            ));
        }
        if !(self.refresh_rate > 0.0 && self.refresh_rate < 1.0) {
            return Err(Error::Input(format!(
                "newton: refresh_rate = {} must lie in (0, 1)",
                self.refresh_rate
            )));
        }
        Ok(())
    }
}

/// Where the current factorisation was formed: enough to rebuild it bit for bit after a
/// restore (the factorisation itself is never serialised).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Linearization {
    pub t: f64,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub lambda: Vec<f64>,
    pub coef: MatrixCoefficients,
    /// Completed steps since it was formed.
    pub age: usize,
}

/// Counters of one step (or summed over several).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    pub steps: usize,
    pub iterations: usize,
    pub factorizations: usize,
    pub rejected: usize,
}

impl StepStats {
    pub fn add(&mut self, o: &StepStats) {
        self.steps += o.steps;
        self.iterations += o.iterations;
        self.factorizations += o.factorizations;
        self.rejected += o.rejected;
    }
}

/// Step-size control from a local error estimate, `e = k (q''_{n+1} − q''_n)` with
/// `k = h² |β − 1/6|` (generalized-α: the leading Newmark-family truncation term) or `k = h²/12`
/// (energy-conserving: the trapezoidal rule's h³ q'''/12 with q''' ≈ Δa/h, a the mean
/// acceleration of a step), measured on [`Adaptive::estimate`] with weights `atol + rtol |y|`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Adaptive {
    pub atol: f64,
    pub rtol: f64,
    pub h_min: f64,
    /// What the error is measured on.
    #[serde(default)]
    pub estimate: ErrorEstimate,
    /// A step that could not be halved without falling below this (s) is accepted whatever
    /// the estimate says (Newton failures still halve it, down to `h_min`). On the shells the
    /// estimate follows the elastic oscillation that neither the step nor the mesh resolves in
    /// the violent phase; the floor keeps the step there at the fixed step that meets the
    /// accuracy target, and the estimate lengthens it where the motion allows.
    #[serde(default)]
    pub h_floor: Option<f64>,
}

/// The quantities the local error estimate of [`Adaptive`] is measured on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ErrorEstimate {
    /// Every DOF, WRMS (the first controller). On the shells its estimate follows the
    /// step-to-step oscillation of the accelerations of the elastic modes.
    #[default]
    Dofs,
    /// The model's observed points ([`super::DynamicSystem::observe`]; for the multibody shells
    /// each body's centre of mass, the joint points and the loaded points), max over the points
    /// of |e_p| / (atol + rtol |y_p|). The rigid-body-like motion the outputs are made of;
    /// falls back to [`ErrorEstimate::Dofs`] if the model observes nothing. With it the
    /// controller changes h by powers of two only: an accepted step is kept, or doubled when the
    /// estimate allows a factor 2 and Newton did not fail in it; a rejected one is halved as
    /// often as the estimate asks (so a reused iteration matrix stays valid between the rare
    /// changes: with continuous factors the pendulum refactorised nearly every step).
    Points,
    /// As [`ErrorEstimate::Points`] with the bodies' centres of mass only.
    Centers,
}

impl Adaptive {
    pub fn validate(&self) -> Result<()> {
        for (k, v) in [
            ("atol", self.atol),
            ("rtol", self.rtol),
            ("h_min", self.h_min),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Input(format!(
                    "adaptive: {k} = {v} must be positive and finite"
                )));
            }
        }
        if let Some(f) = self.h_floor {
            if !(f.is_finite() && f >= self.h_min) {
                return Err(Error::Input(format!(
                    "adaptive: h_floor = {f} must be finite and at least h_min = {}",
                    self.h_min
                )));
            }
        }
        Ok(())
    }
}

/// How many times the measured round-off response of the multipliers a Δλ may be and still
/// count as converged (see [`GenAlpha::multiplier_resolution`]).
pub const MULTIPLIER_ROUNDOFF_FACTOR: f64 = 4.0;

/// The stepper: parameters, Newton options and the record of the current factorisation.
#[derive(Clone, Debug)]
pub struct GenAlpha {
    pub params: GenAlphaParams,
    pub newton: NewtonOptions,
    pub lin: Option<Linearization>,
    /// Per constraint: |Δλ̃| of the current iteration matrix for a constraint residual of one
    /// ulp of the largest coordinate (ε max|q|, both sign patterns). Δλ = Δλ̃ / (β h²), so
    /// the multipliers cannot be resolved below ≈ this / (β h²): the index-3 conditioning.
    /// Recomputed whenever the matrix is formed or restored; never serialised.
    multiplier_resolution: Vec<f64>,
    pub scheme: Scheme,
}

/// The sizes the relative tolerance refers to under [`ToleranceScale::State`]: max |q| and
/// max |λ| at the start of the step, or of the predicted state where those are zero (a step
/// from rest at the origin); None per entry under [`ToleranceScale::Component`].
fn state_scale(scale: ToleranceScale, s0: &State, pred: &State) -> (Option<f64>, Option<f64>) {
    let max_abs = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    match scale {
        ToleranceScale::Component => (None, None),
        ToleranceScale::State => {
            let q = max_abs(&s0.q);
            let l = max_abs(&s0.lambda);
            (
                Some(if q > 0.0 { q } else { max_abs(&pred.q) }),
                Some(if l > 0.0 { l } else { max_abs(&pred.lambda) }),
            )
        }
    }
}

/// What the Newton loop does after a correction.
enum Decision {
    Converged,
    /// Stop this attempt (the message says why).
    Failed(String),
    /// Iterate again; the message is the failure text should the iterations run out.
    Continue(String),
}

/// The Newton bookkeeping both schemes share: whether the iteration matrix is fresh, whether a
/// stale one was used, whether it must be refreshed, and the last correction norm.
struct NewtonTrack {
    fresh: bool,
    stale_used: bool,
    force_refresh: bool,
    err_prev: f64,
}

impl NewtonTrack {
    /// `force_refresh`: form the matrix at the first iteration (the retry of a failed attempt).
    fn new(force_refresh: bool) -> NewtonTrack {
        NewtonTrack {
            fresh: false,
            stale_used: false,
            force_refresh,
            err_prev: f64::INFINITY,
        }
    }

    /// Whether to form and factorise the iteration matrix at this iteration. Under reuse, a
    /// matrix formed for another step size is refreshed when its stiffness coefficient c_k
    /// differs by more than `refresh_rate` relative (the contraction of modified Newton on the
    /// stiff modes is about |1 − c_k/c_k,old|); fixed steps never trigger this.
    fn needs_factorization(
        &self,
        policy: JacobianPolicy,
        lin: Option<&Linearization>,
        coef: MatrixCoefficients,
        refresh_rate: f64,
    ) -> bool {
        match policy {
            JacobianPolicy::EveryIteration => true,
            JacobianPolicy::EveryStep => !self.fresh,
            JacobianPolicy::Reuse { max_age } => match lin {
                None => true,
                Some(l) => {
                    !self.fresh
                        && (self.force_refresh
                            || l.age >= max_age
                            || (l.coef.c_k / coef.c_k - 1.0).abs() > refresh_rate)
                }
            },
        }
    }

    fn factorized(&mut self) {
        self.fresh = true;
        self.force_refresh = false;
    }

    fn reused(&mut self) {
        if !self.fresh {
            self.stale_used = true;
        }
    }

    /// The convergence decision after correction `it` with WRMS norm `err`: converged (≤ 1,
    /// and ≤ 1e-3 at the first iteration), failed (non-finite, or growing corrections), or go
    /// on, with a refresh of a stale matrix when the contraction rate exceeds `refresh_rate`.
    fn decide(&mut self, err: f64, it: usize, opts: &NewtonOptions) -> Decision {
        if !err.is_finite() {
            return Decision::Failed(format!("non-finite Newton correction at iteration {it}"));
        }
        let rate = err / self.err_prev;
        if err <= 1.0 && (it > 0 || err <= 1e-3) {
            return Decision::Converged;
        }
        if it > 0 && rate >= 1.0 {
            return Decision::Failed(format!(
                "Newton corrections grow (WRMS {:.3e} -> {err:.3e} at iteration {it})",
                self.err_prev
            ));
        }
        if it > 0
            && rate > opts.refresh_rate
            && !matches!(opts.jacobian, JacobianPolicy::EveryIteration)
        {
            self.force_refresh = true;
            self.fresh = false;
        }
        self.err_prev = err;
        Decision::Continue(format!(
            "no convergence in {} Newton iterations (last WRMS correction {err:.3e})",
            opts.max_iterations
        ))
    }
}

enum Outcome {
    Converged(State, StepStats),
    Failed(String),
}

impl GenAlpha {
    pub fn new(params: GenAlphaParams, newton: NewtonOptions) -> Result<GenAlpha> {
        newton.validate()?;
        Ok(GenAlpha {
            params,
            newton,
            lin: None,
            multiplier_resolution: Vec::new(),
            scheme: Scheme::default(),
        })
    }

    /// The same stepper with another scheme.
    pub fn with_scheme(mut self, scheme: Scheme) -> GenAlpha {
        self.scheme = scheme;
        self.lin = None;
        self
    }

    /// The scaling s of the multipliers in the Newton system at step h (Δλ = Δλ̃ / s).
    fn multiplier_scale(&self, h: f64) -> f64 {
        match self.scheme {
            Scheme::GeneralizedAlpha => self.params.beta * h * h,
            Scheme::EnergyConserving => 0.5 * h * h,
        }
    }

    /// Consistent start: `[M Φ_qᵀ; Φ_q 0] [q''₀; λ₀] = [f_ext − f_int(q₀); ζ]`, `a₀ = q''₀`.
    /// Leaves no reusable iteration matrix.
    pub fn initialize<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        t0: f64,
        q0: Vec<f64>,
        v0: Vec<f64>,
    ) -> Result<State> {
        let (n, m) = (sys.num_dofs(), sys.num_constraints());
        let zero_n = vec![0.0; n];
        let zero_m = vec![0.0; m];
        let mut r = vec![0.0; n];
        sys.residual(t0, &q0, &v0, &zero_n, &zero_m, &mut r)?;
        let mut zeta = vec![0.0; m];
        sys.constraint_acceleration_rhs(t0, &q0, &v0, &mut zeta)?;
        self.lin = None;
        sys.factorize(
            t0,
            &q0,
            &v0,
            &zero_m,
            MatrixCoefficients {
                c_m: 1.0,
                c_c: 0.0,
                c_k: 0.0,
            },
        )?;
        r.iter_mut().for_each(|x| *x = -*x);
        sys.solve(&mut r, &mut zeta)?;
        let s = State {
            t: t0,
            q: q0,
            v: v0,
            a: r.clone(),
            qdd: r,
            lambda: zeta,
        };
        s.check(n, m)?;
        Ok(s)
    }

    /// Rebuilds the factorisation recorded in `lin` (after a state restore).
    pub fn restore_jacobian<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        lin: Option<Linearization>,
    ) -> Result<()> {
        if let Some(l) = &lin {
            sys.factorize(l.t, &l.q, &l.v, &l.lambda, l.coef)?;
            self.probe_multiplier_resolution(sys, &l.q)?;
        }
        self.lin = lin;
        Ok(())
    }

    /// Measures [`Self::multiplier_resolution`] on the matrix just factorised at `q`: two solves
    /// with zero force residual and constraint residuals ±ε max|q| (all +, then alternating).
    fn probe_multiplier_resolution<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        q: &[f64],
    ) -> Result<()> {
        let (n, m) = (sys.num_dofs(), sys.num_constraints());
        self.multiplier_resolution.clear();
        self.multiplier_resolution.resize(m, 0.0);
        if m == 0 {
            return Ok(());
        }
        let e = f64::EPSILON * q.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let mut b = vec![0.0; n];
        let mut c = vec![0.0; m];
        for alternate in [false, true] {
            b.iter_mut().for_each(|x| *x = 0.0);
            for (j, cj) in c.iter_mut().enumerate() {
                *cj = if alternate && j % 2 == 1 { -e } else { e };
            }
            sys.solve(&mut b, &mut c)?;
            for (r, cj) in self.multiplier_resolution.iter_mut().zip(&c) {
                *r = r.max(cj.abs());
            }
        }
        Ok(())
    }

    /// Resolution of the multipliers at step h (N for the spherical joints): below it a Δλ is
    /// round-off of the constraint equations, not a Newton correction.
    pub fn multiplier_resolution(&self, h: f64) -> Vec<f64> {
        let sc = self.multiplier_scale(h);
        self.multiplier_resolution.iter().map(|r| r / sc).collect()
    }

    /// One step of size `h` from `s`. On error the Jacobian record and factorisation are as
    /// before the call (so the caller's state is untouched and a retry is reproducible).
    /// Applies one Newton correction (r for q, scaled c for λ) to `st`, the velocity and
    /// acceleration through `kin` (the scheme's dq ↦ (dv, dq'')), and returns its weighted RMS
    /// norm, the convergence measure of both schemes.
    fn apply_correction(
        &self,
        st: &mut State,
        r: &[f64],
        c: &[f64],
        sc: f64,
        (q_scale, l_scale): (Option<f64>, Option<f64>),
        kin: impl Fn(&mut State, usize, f64),
    ) -> f64 {
        let opts = &self.newton;
        let (n, m) = (r.len(), c.len());
        let mut sum = 0.0;
        for (i, &dq) in r.iter().enumerate() {
            st.q[i] += dq;
            kin(st, i, dq);
            let w = opts.atol + opts.rtol * q_scale.unwrap_or(st.q[i].abs());
            sum += (dq / w) * (dq / w);
        }
        for (j, &cj) in c.iter().enumerate() {
            let dl = cj / sc;
            st.lambda[j] += dl;
            // The multipliers are resolved only to the round-off of the index-3
            // equations, which grows as 1/h²: without this floor tiny steps never pass.
            let floor = MULTIPLIER_ROUNDOFF_FACTOR
                * self.multiplier_resolution.get(j).copied().unwrap_or(0.0)
                / sc;
            let w = opts.atol_lambda + opts.rtol * l_scale.unwrap_or(st.lambda[j].abs()) + floor;
            sum += (dl / w) * (dl / w);
        }
        (sum / (n + m).max(1) as f64).sqrt()
    }

    pub fn step<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        s: &State,
        h: f64,
    ) -> Result<(State, StepStats)> {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::Input(format!(
                "generalized-α: step h = {h} must be positive and finite"
            )));
        }
        let saved = self.lin.clone();
        let outcome = match self.scheme {
            Scheme::GeneralizedAlpha => self.try_step(sys, s, h),
            Scheme::EnergyConserving => self.try_step_energy(sys, s, h),
        };
        let name = match self.scheme {
            Scheme::GeneralizedAlpha => "generalized-α",
            Scheme::EnergyConserving => "energy-conserving",
        };
        match outcome {
            Ok(Outcome::Converged(st, stats)) => Ok((st, stats)),
            Ok(Outcome::Failed(msg)) => {
                self.rollback(sys, saved)?;
                Err(Error::Linalg(format!(
                    "{name} step rejected at t = {} with h = {h}: {msg}",
                    s.t
                )))
            }
            Err(e) => {
                self.rollback(sys, saved)?;
                Err(Error::Linalg(format!(
                    "{name} step rejected at t = {} with h = {h}: {e}",
                    s.t
                )))
            }
        }
    }

    fn rollback<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        saved: Option<Linearization>,
    ) -> Result<()> {
        if self.lin != saved {
            let r = self.restore_jacobian(sys, saved);
            if r.is_err() {
                self.lin = None;
            }
            r?;
        }
        Ok(())
    }

    fn try_step<S: DynamicSystem>(&mut self, sys: &mut S, s0: &State, h: f64) -> Result<Outcome> {
        let (n, m) = (sys.num_dofs(), sys.num_constraints());
        let GenAlphaParams {
            alpha_m: am,
            alpha_f: af,
            beta,
            gamma,
            ..
        } = self.params;
        let sc = beta * h * h;
        let beta_p = (1.0 - am) / (sc * (1.0 - af));
        let gamma_p = gamma / (beta * h);
        let coef = self.params.coefficients(h);
        let t1 = s0.t + h;
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        let mut r = vec![0.0; n];
        let mut c = vec![0.0; m];
        let policy = self.newton.jacobian;
        let opts = self.newton;
        let mut last_msg = String::new();
        for attempt in 0..2 {
            // Predictor: q''_{n+1} = 0 or q''_n, a, v and q from the recurrence, λ from the last
            // step.
            let mut st = State {
                t: t1,
                q: s0.q.clone(),
                v: s0.v.clone(),
                qdd: vec![0.0; n],
                a: vec![0.0; n],
                lambda: s0.lambda.clone(),
            };
            let kq = (1.0 - af) / (1.0 - am);
            for i in 0..n {
                let x = match opts.predictor {
                    Predictor::ZeroAcceleration => 0.0,
                    Predictor::ConstantAcceleration | Predictor::LinearAcceleration => s0.qdd[i],
                };
                st.qdd[i] = x;
                // `a` holds the part without q''_{n+1}; the finalisation adds kq q''_{n+1}.
                let base = (af * s0.qdd[i] - am * s0.a[i]) / (1.0 - am);
                st.a[i] = base;
                let a1 = base + kq * x;
                st.v[i] = s0.v[i] + h * (1.0 - gamma) * s0.a[i] + h * gamma * a1;
                st.q[i] =
                    s0.q[i] + h * s0.v[i] + h * h * (0.5 - beta) * s0.a[i] + h * h * beta * a1;
            }
            let mut nt = NewtonTrack::new(attempt > 0);
            let (q_scale, l_scale) = state_scale(opts.scale, s0, &st);
            let mut converged = false;
            for it in 0..opts.max_iterations {
                sys.residual(t1, &st.q, &st.v, &st.qdd, &st.lambda, &mut r)?;
                sys.constraint(t1, &st.q, &mut c)?;
                if let Some(i) = r.iter().chain(&c).position(|x| !x.is_finite()) {
                    last_msg = format!("non-finite residual entry {i} at Newton iteration {it}");
                    break;
                }
                let need =
                    nt.needs_factorization(policy, self.lin.as_ref(), coef, opts.refresh_rate);
                if need {
                    // Record first: a failing factorisation leaves no usable matrix.
                    self.lin = None;
                    sys.factorize(t1, &st.q, &st.v, &st.lambda, coef)?;
                    self.probe_multiplier_resolution(sys, &st.q)?;
                    self.lin = Some(Linearization {
                        t: t1,
                        q: st.q.clone(),
                        v: st.v.clone(),
                        lambda: st.lambda.clone(),
                        coef,
                        age: 0,
                    });
                    stats.factorizations += 1;
                    nt.factorized();
                } else {
                    nt.reused();
                }
                r.iter_mut().for_each(|x| *x *= -sc);
                c.iter_mut().for_each(|x| *x = -*x);
                sys.solve(&mut r, &mut c)?;
                stats.iterations += 1;
                let err =
                    self.apply_correction(&mut st, &r, &c, sc, (q_scale, l_scale), |st, i, dq| {
                        st.v[i] += gamma_p * dq;
                        st.qdd[i] += beta_p * dq;
                    });
                match nt.decide(err, it, &opts) {
                    Decision::Converged => {
                        converged = true;
                        break;
                    }
                    Decision::Failed(msg) => {
                        last_msg = msg;
                        break;
                    }
                    Decision::Continue(msg) => last_msg = msg,
                }
            }
            if converged {
                // a_{n+1} += (1 − α_f)/(1 − α_m) q''_{n+1}
                let k = (1.0 - af) / (1.0 - am);
                for i in 0..n {
                    st.a[i] += k * st.qdd[i];
                }
                if let Some(l) = &mut self.lin {
                    l.age += 1;
                }
                return Ok(Outcome::Converged(st, stats));
            }
            // Retry once with a fresh Jacobian at every iteration start if a stale one was used.
            if !(nt.stale_used || matches!(policy, JacobianPolicy::Reuse { .. })) || attempt == 1 {
                break;
            }
            stats.rejected += 1;
        }
        Ok(Outcome::Failed(last_msg))
    }

    /// The [`Scheme::EnergyConserving`] step (same Newton options, Jacobian policy and
    /// convergence test as generalized-α). Unknowns q_{n+1}, λ; equations scaled by s = h²/2,
    /// iteration matrix `M + (h/2) C_t + (h²/4) K_t` (the exact Jacobian but for the
    /// discrete-gradient correction).
    fn try_step_energy<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        s0: &State,
        h: f64,
    ) -> Result<Outcome> {
        let (n, m) = (sys.num_dofs(), sys.num_constraints());
        let sc = 0.5 * h * h;
        let coef = MatrixCoefficients {
            c_m: 1.0,
            c_c: 0.5 * h,
            c_k: 0.25 * h * h,
        };
        let t1 = s0.t + h;
        let mut stats = StepStats {
            steps: 1,
            ..Default::default()
        };
        let unsupported = || {
            Error::Input(
                "energy-conserving scheme: the model provides no potential or kinetic energy"
                    .into(),
            )
        };
        // Start of the step: ∇Π_n, Π_n, T_n, Φ(q_n) at t_{n+1} (so Φ_{n+1} − Φ_n = Φ_q Δq for
        // linear constraints, also under prescribed motion).
        let zero_n = vec![0.0; n];
        let zero_m = vec![0.0; m];
        let mut g0 = vec![0.0; n];
        sys.residual(s0.t, &s0.q, &s0.v, &zero_n, &zero_m, &mut g0)?;
        let pi0 = sys.last_potential().ok_or_else(unsupported)?;
        let t_kin0 = sys.kinetic_energy(&s0.v).ok_or_else(unsupported)?;
        let mut phi0 = vec![0.0; m];
        sys.constraint(t1, &s0.q, &mut phi0)?;
        let mut r = vec![0.0; n];
        let mut c = vec![0.0; m];
        let mut phi1 = vec![0.0; m];
        let policy = self.newton.jacobian;
        let opts = self.newton;
        let mut last_msg = String::new();
        for attempt in 0..2 {
            // Predictor: v_{n+1} = v_n + h q''_n (or v_n), λ from the last step.
            let mut st = State {
                t: t1,
                q: s0.q.clone(),
                v: s0.v.clone(),
                qdd: vec![0.0; n],
                a: vec![0.0; n],
                lambda: s0.lambda.clone(),
            };
            for i in 0..n {
                let acc = match opts.predictor {
                    Predictor::ZeroAcceleration => 0.0,
                    Predictor::ConstantAcceleration => s0.qdd[i],
                    Predictor::LinearAcceleration => 2.0 * s0.qdd[i] - s0.a[i],
                };
                st.qdd[i] = acc;
                st.v[i] = s0.v[i] + h * acc;
                st.q[i] = s0.q[i] + h * s0.v[i] + 0.5 * h * h * acc;
            }
            let (q_scale, l_scale) = state_scale(opts.scale, s0, &st);
            let mut nt = NewtonTrack::new(attempt > 0);
            let mut converged = false;
            for it in 0..opts.max_iterations {
                // r = 2 M a + ∇Π_{n+1} + 2 Φ_qᵀ λ, so ½ (r + ∇Π_n) = M a + ½ (∇Π_n + ∇Π_{n+1}) + Φ_qᵀ λ.
                let two_a: Vec<f64> = st.qdd.iter().map(|x| 2.0 * x).collect();
                let two_l: Vec<f64> = st.lambda.iter().map(|x| 2.0 * x).collect();
                sys.residual(t1, &st.q, &st.v, &two_a, &two_l, &mut r)?;
                let pi1 = sys.last_potential().ok_or_else(unsupported)?;
                let t_kin1 = sys.kinetic_energy(&st.v).ok_or_else(unsupported)?;
                sys.constraint(t1, &st.q, &mut phi1)?;
                if let Some(i) = r.iter().chain(&phi1).position(|x| !x.is_finite()) {
                    last_msg = format!("non-finite residual entry {i} at Newton iteration {it}");
                    break;
                }
                // ∇Π_{n+1}·Δq = r·Δq − 2 (M a)·Δq − 2 λ·Φ_q Δq, (M a)·Δq = T_{n+1} − T_n.
                let mut r_dq = 0.0;
                let mut g0_dq = 0.0;
                let mut dq2 = 0.0;
                for i in 0..n {
                    let dq = st.q[i] - s0.q[i];
                    r_dq += r[i] * dq;
                    g0_dq += g0[i] * dq;
                    dq2 += dq * dq;
                }
                let l_dphi: f64 = st
                    .lambda
                    .iter()
                    .zip(phi1.iter().zip(&phi0))
                    .map(|(l, (a, b))| l * (a - b))
                    .sum();
                let g1_dq = r_dq - 2.0 * (t_kin1 - t_kin0) - 2.0 * l_dphi;
                let corr = if dq2 > 0.0 {
                    ((pi1 - pi0) - 0.5 * (g0_dq + g1_dq)) / dq2
                } else {
                    0.0
                };
                for i in 0..n {
                    let dq = st.q[i] - s0.q[i];
                    r[i] = -sc * (0.5 * (r[i] + g0[i]) + corr * dq);
                }
                c.copy_from_slice(&phi1);
                c.iter_mut().for_each(|x| *x = -*x);
                let need =
                    nt.needs_factorization(policy, self.lin.as_ref(), coef, opts.refresh_rate);
                if need {
                    self.lin = None;
                    sys.factorize(t1, &st.q, &st.v, &two_l, coef)?;
                    self.probe_multiplier_resolution(sys, &st.q)?;
                    self.lin = Some(Linearization {
                        t: t1,
                        q: st.q.clone(),
                        v: st.v.clone(),
                        lambda: two_l.clone(),
                        coef,
                        age: 0,
                    });
                    stats.factorizations += 1;
                    nt.factorized();
                } else {
                    nt.reused();
                }
                sys.solve(&mut r, &mut c)?;
                stats.iterations += 1;
                // v_{n+1} = 2 Δq / h − v_n, a = (v_{n+1} − v_n)/h.
                let err =
                    self.apply_correction(&mut st, &r, &c, sc, (q_scale, l_scale), |st, i, dq| {
                        st.v[i] += 2.0 * dq / h;
                        st.qdd[i] += 2.0 * dq / (h * h);
                    });
                match nt.decide(err, it, &opts) {
                    Decision::Converged => {
                        converged = true;
                        break;
                    }
                    Decision::Failed(msg) => {
                        last_msg = msg;
                        break;
                    }
                    Decision::Continue(msg) => last_msg = msg,
                }
            }
            if converged {
                // The previous step's mean acceleration (the linear predictor's second point);
                // equal to qdd in every other respect of the state.
                if opts.predictor == Predictor::LinearAcceleration {
                    st.a.copy_from_slice(&s0.qdd);
                } else {
                    st.a.copy_from_slice(&st.qdd);
                }
                if let Some(l) = &mut self.lin {
                    l.age += 1;
                }
                return Ok(Outcome::Converged(st, stats));
            }
            if !(nt.stale_used || matches!(policy, JacobianPolicy::Reuse { .. })) || attempt == 1 {
                break;
            }
            stats.rejected += 1;
        }
        Ok(Outcome::Failed(last_msg))
    }

    /// Local error estimate of the step `s0 → s1` (≤ 1 is acceptable) on the DOFs (WRMS).
    pub fn error_estimate(&self, ad: &Adaptive, s0: &State, s1: &State, h: f64) -> f64 {
        let k = self.error_factor(h);
        let n = s0.q.len().max(1);
        let mut sum = 0.0;
        for i in 0..s0.q.len() {
            let e = k * (s1.qdd[i] - s0.qdd[i]);
            let w = ad.atol + ad.rtol * s1.q[i].abs().max(s0.q[i].abs());
            sum += (e / w) * (e / w);
        }
        (sum / n as f64).sqrt()
    }

    /// The factor k of the error estimate `e = k (q''_{n+1} − q''_n)` of the scheme.
    fn error_factor(&self, h: f64) -> f64 {
        match self.scheme {
            Scheme::GeneralizedAlpha => h * h * (self.params.beta - 1.0 / 6.0).abs(),
            Scheme::EnergyConserving => h * h / 12.0,
        }
    }

    /// Local error estimate of the step on the model's observed points (see
    /// [`ErrorEstimate::Points`]), max over the points (3 entries each) of
    /// |e_p| / (atol + rtol |y_p|); None if the model observes nothing.
    pub fn observed_error_estimate<S: DynamicSystem>(
        &self,
        sys: &S,
        ad: &Adaptive,
        s0: &State,
        s1: &State,
        h: f64,
    ) -> Option<f64> {
        let which = match ad.estimate {
            ErrorEstimate::Dofs => return None,
            ErrorEstimate::Points => super::Observation::Points,
            ErrorEstimate::Centers => super::Observation::Centers,
        };
        let k = self.error_factor(h);
        let d: Vec<f64> = s1
            .qdd
            .iter()
            .zip(&s0.qdd)
            .map(|(a, b)| k * (a - b))
            .collect();
        let mut e = Vec::new();
        let mut y = Vec::new();
        if !sys.observe(which, &d, &mut e) || !sys.observe(which, &s1.q, &mut y) {
            return None;
        }
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        Some(
            e.chunks(3)
                .zip(y.chunks(3))
                .map(|(e, y)| norm(e) / (ad.atol + ad.rtol * norm(y)))
                .fold(0.0, f64::max),
        )
    }

    /// One accepted adaptive step of at most `h_try` (and at most `h_limit`): rejected attempts
    /// shrink h by the error estimate (or halve it on Newton failure). Returns the new state,
    /// the step taken, the proposed next step and the counters (of the accepted attempt and
    /// the rejected ones that converged; a failed Newton attempt reports no counts). With the
    /// environment variable `RKDMS_TRACE_ADAPTIVE` set, every attempt is printed to stderr
    /// (t, h, estimate, iterations, factorizations, or the Newton failure).
    pub fn step_adaptive<S: DynamicSystem>(
        &mut self,
        sys: &mut S,
        s: &State,
        h_try: f64,
        h_limit: f64,
        ad: &Adaptive,
    ) -> Result<(State, f64, f64, StepStats)> {
        let mut h = h_try.min(h_limit);
        let mut total = StepStats::default();
        let mut newton_failed = false;
        loop {
            // A step that lands on h_limit may be below h_min (the end of an advance).
            if h < ad.h_min && h < h_limit {
                return Err(Error::Linalg(format!(
                    "adaptive steps: step fell below h_min = {} at t = {}",
                    ad.h_min, s.t
                )));
            }
            match self.step(sys, s, h) {
                Ok((s1, st)) => {
                    total.iterations += st.iterations;
                    total.factorizations += st.factorizations;
                    let observed = self.observed_error_estimate(sys, ad, s, &s1, h);
                    let err = observed.unwrap_or_else(|| self.error_estimate(ad, s, &s1, h));
                    if std::env::var_os("RKDMS_TRACE_ADAPTIVE").is_some() {
                        eprintln!(
                            "adaptive t {:.6} h {:.3e} err {:.3e} it {} fact {}",
                            s.t, h, err, st.iterations, st.factorizations
                        );
                    }
                    let mut fac = if err > 0.0 {
                        (0.9 * err.powf(-1.0 / 3.0)).clamp(0.2, 2.0)
                    } else {
                        2.0
                    };
                    let floored = ad.h_floor.is_some_and(|f| 0.5 * h < f * (1.0 - 1e-9));
                    if err <= 1.0 || floored {
                        if observed.is_some() {
                            // Steps in powers of two: h doubles when the estimate allows a
                            // factor 2 (and Newton did not fail), else stays, so the reused
                            // iteration matrix stays valid between the rare changes.
                            // Below the floor (after Newton failures) h doubles back to it.
                            let below = ad.h_floor.is_some_and(|f| 2.0 * h <= f * (1.0 + 1e-9));
                            fac = if !newton_failed && (fac >= 2.0 || below) {
                                2.0
                            } else {
                                1.0
                            };
                        }
                        total.steps += 1;
                        return Ok((s1, h, h * fac, total));
                    }
                    total.rejected += 1;
                    h = if observed.is_some() {
                        // Halve as often as the estimate asks (at least once).
                        let k = (1.0 / fac.min(0.9)).log2().ceil().max(1.0);
                        Self::shrunk(h * 0.5f64.powf(k), h_limit)
                    } else {
                        Self::shrunk(h * fac.min(0.9), h_limit)
                    };
                }
                Err(e) => {
                    if std::env::var_os("RKDMS_TRACE_ADAPTIVE").is_some() {
                        eprintln!("adaptive t {:.6} h {:.3e} failed: {e}", s.t, h);
                    }
                    total.rejected += 1;
                    newton_failed = true;
                    h = Self::shrunk(0.5 * h, h_limit);
                }
            }
        }
    }

    /// A retried step of `h` < `h_limit` that would leave a sliver of less than a quarter
    /// of itself before `h_limit` takes half of `h_limit` instead (two even steps to land).
    fn shrunk(h: f64, h_limit: f64) -> f64 {
        if h < h_limit && h_limit - h < 0.25 * h {
            0.5 * h_limit
        } else {
            h
        }
    }
}
