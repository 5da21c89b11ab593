//! Problems with known exact solutions, as small dense `StaticSystem`s.

use super::*;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use std::ops::ControlFlow;

type VecFn = Box<dyn Fn(&[f64]) -> Vec<f64>>;
type MatFn = Box<dyn Fn(&[f64]) -> DMatrix<f64>>;
type Predicate = Box<dyn Fn(&[f64]) -> bool>;

/// `r(u, λ) = f_int(u) − λ f_ref` with a dense tangent, factorized by LU.
struct Dense {
    f_int: VecFn,
    tangent: MatFn,
    f_ref: Vec<f64>,
    /// States outside this set are refused by `residual` (like inverted elements).
    admissible: Option<Predicate>,
    lu: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    factorizations: usize,
    solves: usize,
}

impl Dense {
    fn new(
        f_int: impl Fn(&[f64]) -> Vec<f64> + 'static,
        tangent: impl Fn(&[f64]) -> DMatrix<f64> + 'static,
        f_ref: Vec<f64>,
    ) -> Self {
        Self {
            f_int: Box::new(f_int),
            tangent: Box::new(tangent),
            f_ref,
            admissible: None,
            lu: None,
            factorizations: 0,
            solves: 0,
        }
    }
}

impl StaticSystem for Dense {
    fn dim(&self) -> usize {
        self.f_ref.len()
    }
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()> {
        if let Some(ok) = &self.admissible
            && !ok(u)
        {
            return Err(Error::Mesh(format!("inadmissible state {u:?}")));
        }
        let fi = (self.f_int)(u);
        for i in 0..r.len() {
            r[i] = fi[i] - lambda * self.f_ref[i];
        }
        if r.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Error::Linalg("non-finite residual".into()))
        }
    }
    fn load_vector(&mut self, _u: &[f64], out: &mut [f64]) -> Result<()> {
        out.copy_from_slice(&self.f_ref);
        Ok(())
    }
    fn factor_tangent(&mut self, u: &[f64], _lambda: f64) -> Result<()> {
        self.factorizations += 1;
        self.lu = Some((self.tangent)(u).lu());
        Ok(())
    }
    fn solve(&mut self, b: &mut [f64]) -> Result<()> {
        self.solves += 1;
        let lu = self.lu.as_ref().expect("factor before solve");
        let x = lu
            .solve(&DVector::from_column_slice(b))
            .ok_or_else(|| Error::Linalg("singular tangent".into()))?;
        b.copy_from_slice(x.as_slice());
        Ok(())
    }
}

fn keep_going(_: &PathPoint) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

// ---------------------------------------------------------------------------------------------
// Linear system.

fn linear() -> (Dense, DMatrix<f64>, Vec<f64>) {
    let k = DMatrix::from_row_slice(
        4,
        4,
        &[
            4.0, -1.0, 0.5, 0.0, //
            -1.0, 5.0, -2.0, 0.3, //
            0.5, -2.0, 6.0, -1.0, //
            0.0, 0.3, -1.0, 3.0,
        ],
    );
    let f = vec![1.0, -2.0, 0.5, 3.0];
    let (k1, k2) = (k.clone(), k.clone());
    let sys = Dense::new(
        move |u| (&k1 * DVector::from_column_slice(u)).as_slice().to_vec(),
        move |_| k2.clone(),
        f.clone(),
    );
    (sys, k, f)
}

#[test]
fn linear_system_one_iteration_exact() {
    let (mut sys, k, f) = linear();
    let lambda = 2.5;
    let exact = k
        .lu()
        .solve(&(DVector::from_column_slice(&f) * lambda))
        .unwrap();
    let mut u = vec![0.0; 4];
    let rep = newton(&mut sys, &mut u, lambda, &NewtonParams::default()).unwrap();
    assert!(rep.converged, "{rep:?}");
    assert_eq!(rep.iterations, 1);
    assert_eq!(rep.residual_norms.len(), 2);
    for i in 0..4 {
        assert!((u[i] - exact[i]).abs() < 1e-13, "{u:?} vs {exact}");
    }
    // Already converged: zero iterations.
    let rep = newton(&mut sys, &mut u, lambda, &NewtonParams::default()).unwrap();
    assert!(rep.converged && rep.iterations == 0);

    // Load stepping: one iteration for the first step, none after it (the secant predictor is
    // exact on a linear system); one iteration per step without the predictor. Arc length: the
    // predictor is exact.
    let stepping = LoadStepping {
        initial_increment: 0.5,
        max_increment: 1.0,
        lambda_end: lambda,
        ..Default::default()
    };
    let pts = stepping
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    assert_eq!(pts.last().unwrap().lambda, lambda);
    assert_eq!(pts[1].iterations, 1);
    assert!(pts[2..].iter().all(|p| p.iterations == 0), "{pts:?}");
    let plain = LoadStepping {
        secant_predictor: false,
        ..stepping.clone()
    };
    let pts = plain
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    assert_eq!(pts.last().unwrap().lambda, lambda);
    assert!(pts[1..].iter().all(|p| p.iterations == 1));
    let arc = ArcLength {
        initial_length: 0.3,
        lambda_end: lambda,
        ..Default::default()
    };
    let pts = arc
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    let last = pts.last().unwrap();
    assert_eq!(last.lambda, lambda);
    for p in &pts {
        for i in 0..4 {
            assert!((p.u[i] - exact[i] * p.lambda / lambda).abs() < 1e-12);
        }
    }
    assert!(pts[1..pts.len() - 1].iter().all(|p| p.iterations == 0));
}

// ---------------------------------------------------------------------------------------------
// Hardening spring f(u) = k u + c u³ = λ P.

const SK: f64 = 2.0;
const SC: f64 = 0.5;
const SP: f64 = 1.5;

fn spring() -> Dense {
    Dense::new(
        |u| vec![SK * u[0] + SC * u[0].powi(3)],
        |u| DMatrix::from_element(1, 1, SK + 3.0 * SC * u[0] * u[0]),
        vec![SP],
    )
}

/// The real root of `c u³ + k u − λ P = 0` (k, c > 0), hyperbolic form of Cardano's formula.
fn spring_exact(lambda: f64) -> f64 {
    let p = SK / SC;
    let q = -lambda * SP / SC;
    let s = (p / 3.0).sqrt();
    -2.0 * s * ((1.5 * q / p / s).asinh() / 3.0).sinh()
}

#[test]
fn hardening_spring_against_cubic_root() {
    let params = NewtonParams::default();
    for lambda in [0.0, 1e-3, 0.7, 3.0, 20.0, 150.0] {
        let u_ex = spring_exact(lambda);
        assert!((SK * u_ex + SC * u_ex.powi(3) - lambda * SP).abs() < 1e-12 * (1.0 + lambda));
        let stepping = LoadStepping {
            initial_increment: 0.5,
            max_increment: 10.0,
            lambda_end: lambda,
            ..Default::default()
        };
        let mut sys = spring();
        let mut calls = 0;
        let pts = stepping
            .run(&mut sys, &params, |_| {
                calls += 1;
                ControlFlow::Continue(())
            })
            .unwrap();
        assert_eq!(calls, pts.len());
        let last = pts.last().unwrap();
        assert_eq!(last.lambda, lambda);
        for p in &pts {
            let e = spring_exact(p.lambda);
            // |r| ≤ 1e-8 λ P and K ≥ λ P / u for the hardening spring: |u − e| ≤ 1e-8 |e|.
            assert!(
                (p.u[0] - e).abs() <= 1e-8 * e.abs() + 1e-15,
                "λ={}",
                p.lambda
            );
        }
        // Direct Newton from u = 0 for the moderate loads.
        if lambda <= 20.0 {
            let mut u = vec![0.0];
            let rep = newton(&mut sys, &mut u, lambda, &params).unwrap();
            assert!(rep.converged, "λ={lambda}: {rep:?}");
            assert!((u[0] - u_ex).abs() <= 1e-8 * u_ex.abs() + 1e-15);
        }
    }
}

#[test]
fn first_correction_overshoot_is_not_divergence() {
    // The hardening spring from u = 0.25 at λ = 1000: the first Newton step overshoots and
    // raises the residual by orders of magnitude; the iteration then contracts monotonically.
    let mut sys = spring();
    let lambda = 1000.0;
    let mut u = vec![0.25];
    let rep = newton(&mut sys, &mut u, lambda, &NewtonParams::default()).unwrap();
    assert!(rep.converged, "{rep:?}");
    assert!(
        rep.residual_norms[1] > 1e3 * rep.residual_norms[0],
        "{rep:?}"
    );
    let e = spring_exact(lambda);
    assert!((u[0] - e).abs() < 1e-8 * e);

    // The line search keeps the residual decreasing from the start instead.
    let mut u = vec![0.25];
    let params = NewtonParams {
        line_search: true,
        max_iterations: 60,
        ..Default::default()
    };
    let rep = newton(&mut sys, &mut u, lambda, &params).unwrap();
    assert!(rep.converged, "{rep:?}");
    assert!(rep.step_lengths.iter().any(|&a| a < 1.0));
    assert!((u[0] - e).abs() < 1e-8 * e);
}

#[test]
fn divergence_detected() {
    // r(u) = ∛u: Newton maps u to −2u, so |r| grows by 2^(1/3) per iteration from the start.
    let mut sys = Dense::new(
        |u| vec![u[0].cbrt()],
        |u| DMatrix::from_element(1, 1, 1.0 / (3.0 * u[0].cbrt().powi(2))),
        vec![1.0],
    );
    let params = NewtonParams {
        max_iterations: 60,
        divergence_factor: 100.0,
        max_contraction: None,
        ..Default::default()
    };
    let mut u = vec![1.0];
    let rep = newton(&mut sys, &mut u, 0.0, &params).unwrap();
    assert!(!rep.converged);
    assert!(
        matches!(rep.failure, Some(NewtonFailure::Diverged { growth }) if growth > 100.0),
        "{rep:?}"
    );
    // 2^(k/3) > 100 against the larger of the first two residuals (2^(1/3)): k = 21 corrections.
    assert_eq!(rep.iterations, 21, "{rep:?}");
    assert_eq!(u, vec![1.0], "u restored on failure");
    assert!(rep.into_result().is_err());
}

#[test]
fn newton_restores_u_on_failure() {
    // The spring refuses |u| > 1 (like an inverted element); the full Newton step from 0 at a
    // load whose solution is u = 0.9 leaves the admissible set.
    let mut sys = spring();
    sys.admissible = Some(Box::new(|u: &[f64]| u[0].abs() <= 1.0));
    let lambda = (SK * 0.9 + SC * 0.9f64.powi(3)) / SP;
    let start = vec![-0.2];
    let mut u = start.clone();
    let rep = newton(&mut sys, &mut u, lambda, &NewtonParams::default()).unwrap();
    assert!(
        matches!(rep.failure, Some(NewtonFailure::Inadmissible(_))),
        "{rep:?}"
    );
    assert_eq!(u, start);
    // Too few iterations: MaxIterations, u restored.
    let mut sys = spring();
    let params = NewtonParams {
        max_iterations: 2,
        ..Default::default()
    };
    let rep = newton(&mut sys, &mut u, lambda, &params).unwrap();
    assert_eq!(rep.failure, Some(NewtonFailure::MaxIterations));
    assert_eq!(rep.iterations, 2);
    assert_eq!(rep.residual_norms.len(), 3);
    assert_eq!(u, start);
    // With line search the refused states are backtracked over.
    let mut sys = spring();
    sys.admissible = Some(Box::new(|u: &[f64]| u[0].abs() <= 1.0));
    let params = NewtonParams {
        line_search: true,
        ..Default::default()
    };
    let rep = newton(&mut sys, &mut u, lambda, &params).unwrap();
    assert!(rep.converged, "{rep:?}");
    assert!((u[0] - 0.9).abs() < 1e-8);
    // Wrong dimension is an input error.
    assert!(newton(&mut sys, &mut [0.0, 0.0], 1.0, &params).is_err());
}

// ---------------------------------------------------------------------------------------------
// Von Mises two-bar truss: half span a, rise h, St. Venant–Kirchhoff bars (Green strain). The
// apex deflection w gives f_int(w) = EA/L³ · w (w − h)(w − 2h) = EA/L³ (w³ − 3h w² + 2h² w),
// L = √(a² + h²), exact for any w. Limit points at w = h (1 ∓ 1/√3) with f = ±EA/L³·2h³/(3√3);
// P is chosen so that the limit load factor is 1, so λ(w) = f_int(w)/P.

const EA: f64 = 2.0e3;
const A: f64 = 4.0;
const H: f64 = 0.8;

fn alpha() -> f64 {
    EA / (A * A + H * H).powf(1.5)
}

fn truss_p() -> f64 {
    alpha() * 2.0 * H.powi(3) / (3.0 * 3f64.sqrt())
}

fn truss_f(w: f64) -> f64 {
    alpha() * w * (w - H) * (w - 2.0 * H)
}

fn truss_k(w: f64) -> f64 {
    alpha() * (3.0 * w * w - 6.0 * H * w + 2.0 * H * H)
}

fn truss_lambda(w: f64) -> f64 {
    truss_f(w) / truss_p()
}

fn truss() -> Dense {
    Dense::new(
        |u| vec![truss_f(u[0])],
        |u| DMatrix::from_element(1, 1, truss_k(u[0])),
        vec![truss_p()],
    )
}

/// The root of λ(w) = λ on the far (post-snap) branch w > h (1 + 1/√3).
fn truss_far_root(lambda: f64) -> f64 {
    let (mut lo, mut hi) = (H * (1.0 + 1.0 / 3f64.sqrt()), 10.0 * H);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if truss_lambda(mid) < lambda {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

const W1: f64 = H * (1.0 - 0.577_350_269_189_625_8);
const W2: f64 = H * (1.0 + 0.577_350_269_189_625_8);

fn assert_on_truss_path(pts: &[PathPoint]) {
    for p in pts {
        let err = (p.lambda - truss_lambda(p.u[0])).abs();
        assert!(
            err <= 1e-8,
            "λ = {} at w = {}: error {err:e}",
            p.lambda,
            p.u[0]
        );
    }
}

#[test]
fn truss_limit_load_is_one() {
    assert!((truss_lambda(W1) - 1.0).abs() < 1e-14);
    assert!((truss_lambda(W2) + 1.0).abs() < 1e-14);
    assert!(truss_k(W1).abs() < 1e-12 * alpha());
}

#[test]
fn truss_load_control_fails_at_limit_point() {
    let stepping = LoadStepping {
        initial_increment: 0.2,
        min_increment: 1e-5,
        max_increment: 0.25,
        lambda_end: 1.5,
        ..Default::default()
    };
    let mut sys = truss();
    let mut seen = Vec::new();
    let fail = stepping
        .run(&mut sys, &NewtonParams::default(), |p| {
            seen.push(p.lambda);
            ControlFlow::Continue(())
        })
        .unwrap_err();
    let last = &fail.last_converged;
    assert!(
        matches!(fail.reason, PathFailureReason::StepTooSmall { .. }),
        "{fail}"
    );
    assert!(last.lambda > 0.97 && last.lambda <= 1.0, "{fail}");
    assert!(last.u[0] < W1, "stayed on the pre-buckling branch: {fail}");
    assert_on_truss_path(&fail.points);
    assert_eq!(seen.len(), fail.points.len());
    assert_eq!(fail.points.last().unwrap(), last);
    assert_eq!(fail.step, fail.points.len());
    assert!(fail.last_attempt.as_ref().is_some_and(|r| !r.converged));
    // Without the contraction test the same run jumps over the limit point to the remote branch
    // (a dynamic snap, not a static path): this is what the test is for.
    let no_test = NewtonParams {
        max_contraction: None,
        ..Default::default()
    };
    let jumped = stepping.run(&mut truss(), &no_test, keep_going).unwrap();
    assert!(jumped.last().unwrap().u[0] > W2);

    // Converts into the crate error for `?`.
    let e: Error = fail.clone().into();
    assert!(e.to_string().contains("last converged lambda"));

    // Resume from the failure with arc length: through the snap to lambda_end.
    let arc = ArcLength {
        initial_length: 0.02,
        max_length: 0.1,
        lambda_end: 1.5,
        ..Default::default()
    };
    let pts = arc
        .resume(
            &mut sys,
            &last.u,
            last.lambda,
            fail.last_increment.as_ref(),
            &NewtonParams::default(),
            keep_going,
        )
        .unwrap();
    assert_eq!(pts[0].iterations, 0, "the saved state is converged");
    assert_on_truss_path(&pts);
    let end = pts.last().unwrap();
    assert_eq!(end.lambda, 1.5);
    assert!((end.u[0] - truss_far_root(1.5)).abs() < 1e-10);
}

fn check_full_truss_path(pts: &[PathPoint]) {
    assert_on_truss_path(pts);
    let ws: Vec<f64> = pts.iter().map(|p| p.u[0]).collect();
    assert!(
        ws.windows(2).all(|w| w[1] > w[0]),
        "w increases along the path"
    );
    let near_max = pts.iter().map(|p| p.lambda).fold(f64::MIN, f64::max);
    let near_min = pts.iter().map(|p| p.lambda).fold(f64::MAX, f64::min);
    assert!(near_max > 0.98 && near_min < -0.98, "{near_max} {near_min}");
    assert!(
        ws.iter().any(|&w| w > W1 && w < W2),
        "on the unstable branch"
    );
}

#[test]
fn truss_arc_length_follows_snap_through() {
    let arc = ArcLength {
        initial_length: 0.05,
        max_length: 0.1,
        lambda_end: 1.5,
        ..Default::default()
    };
    let mut sys = truss();
    let pts = arc
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    check_full_truss_path(&pts);
    let end = pts.last().unwrap();
    assert_eq!(end.lambda, 1.5);
    assert!((end.u[0] - truss_far_root(1.5)).abs() < 1e-10);
    assert!(sys.solves <= 2 * sys.factorizations);

    // The callback can stop the run.
    let pts = arc
        .run(&mut truss(), &NewtonParams::default(), |p| {
            if p.lambda > 0.5 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .unwrap();
    assert!(pts.last().unwrap().lambda > 0.5 && pts.last().unwrap().lambda < 1.0);
}

#[test]
fn truss_displacement_control_follows_snap_through() {
    let target = truss_far_root(1.5);
    let control = DisplacementControl {
        dof: 0,
        initial_increment: 0.05,
        max_increment: 0.08,
        target,
        ..Default::default()
    };
    let mut sys = truss();
    let pts = control
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    check_full_truss_path(&pts);
    let end = pts.last().unwrap();
    assert_eq!(end.u[0], target);
    assert!((end.lambda - 1.5).abs() < 1e-8);
    assert!(sys.solves <= 2 * sys.factorizations);
}

// ---------------------------------------------------------------------------------------------
// Truss with a soft spring in series: the load P acts at the spring end v, the spring (k_s) joins
// v to the apex w. Equilibrium: f_truss(w) = k_s (v − w) = λ P, so λ(w) = f_truss(w)/P and
// v(w) = w + f_truss(w)/k_s. With k_s < EA/L³·h² the map w ↦ v has a local maximum: the path
// snaps back in v.

fn ks() -> f64 {
    0.5 * alpha() * H * H
}

fn spring_truss() -> Dense {
    Dense::new(
        |u| {
            let (w, v) = (u[0], u[1]);
            vec![truss_f(w) - ks() * (v - w), ks() * (v - w)]
        },
        |u| {
            let k = ks();
            DMatrix::from_row_slice(2, 2, &[truss_k(u[0]) + k, -k, -k, k])
        },
        vec![0.0, truss_p()],
    )
}

fn spring_truss_v(w: f64) -> f64 {
    w + truss_f(w) / ks()
}

/// The local maximum of v(w) (the snap-back point): v'(w) = 1 + f'(w)/k_s = 0.
fn snap_back_w() -> f64 {
    let c = 2.0 * H * H + ks() / alpha();
    H - (36.0 * H * H - 12.0 * c).sqrt() / 6.0
}

fn assert_on_spring_truss_path(pts: &[PathPoint]) {
    for p in pts {
        let (w, v) = (p.u[0], p.u[1]);
        let err_l = (p.lambda - truss_lambda(w)).abs();
        let err_v = (v - spring_truss_v(w)).abs();
        assert!(err_l <= 1e-8 && err_v <= 1e-8, "w {w} v {v} λ {}", p.lambda);
    }
}

#[test]
fn snap_back_needs_arc_length() {
    let wa = snap_back_w();
    let v_max = spring_truss_v(wa);
    assert!(wa > 0.0 && wa < H);
    let w_end = truss_far_root(1.5);
    let v_end = spring_truss_v(w_end);
    assert!(v_end > v_max);

    // Displacement control of the loaded point v: stops at the snap-back point.
    let wrong = DisplacementControl {
        dof: 1,
        initial_increment: 0.05,
        max_increment: 0.1,
        target: v_end,
        ..Default::default()
    };
    let mut sys = spring_truss();
    let fail = wrong
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap_err();
    let last = &fail.last_converged;
    assert!(
        matches!(fail.reason, PathFailureReason::StepTooSmall { .. }),
        "{fail}"
    );
    assert!(
        last.u[1] <= v_max && last.u[1] > v_max - 1e-3 * v_max.abs(),
        "{fail}"
    );
    assert!(last.u[0] < wa, "did not jump: {fail}");
    assert_on_spring_truss_path(&fail.points);

    // Displacement control of the apex w passes it.
    let right = DisplacementControl {
        dof: 0,
        target: w_end,
        ..wrong.clone()
    };
    let pts = right
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    assert_on_spring_truss_path(&pts);
    assert!((pts.last().unwrap().lambda - 1.5).abs() < 1e-8);

    // Arc length passes it, and so does an arc-length resume from the failed run.
    let arc = ArcLength {
        initial_length: 0.05,
        max_length: 0.1,
        lambda_end: 1.5,
        ..Default::default()
    };
    let pts = arc
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    assert_on_spring_truss_path(&pts);
    let end = pts.last().unwrap();
    assert_eq!(end.lambda, 1.5);
    assert!((end.u[0] - w_end).abs() < 1e-10 && (end.u[1] - v_end).abs() < 1e-10);
    let vs: Vec<f64> = pts.iter().map(|p| p.u[1]).collect();
    assert!(vs.windows(2).any(|v| v[1] < v[0]), "v snaps back");
    assert!(pts.windows(2).all(|p| p[1].u[0] > p[0].u[0]), "w increases");

    let pts = arc
        .resume(
            &mut sys,
            &last.u,
            last.lambda,
            fail.last_increment.as_ref(),
            &NewtonParams::default(),
            keep_going,
        )
        .unwrap();
    assert_on_spring_truss_path(&pts);
    assert_eq!(pts.last().unwrap().lambda, 1.5);
}

// ---------------------------------------------------------------------------------------------
// Resume, input errors, serde.

#[test]
fn resume_after_max_steps_reaches_the_end() {
    let stepping = LoadStepping {
        initial_increment: 0.5,
        max_increment: 1.0,
        lambda_end: 12.0,
        max_steps: 3,
        ..Default::default()
    };
    let mut sys = spring();
    let params = NewtonParams::default();
    let fail = stepping.run(&mut sys, &params, keep_going).unwrap_err();
    assert_eq!(fail.reason, PathFailureReason::MaxSteps(3));
    assert_eq!(fail.points.len(), 4);
    let last = fail.last_converged.clone();
    assert!(last.lambda > 0.0 && last.lambda < 12.0);

    let resumed = LoadStepping {
        max_steps: 1000,
        ..stepping
    };
    let pts = resumed
        .resume(&mut sys, &last.u, last.lambda, &params, keep_going)
        .unwrap();
    assert_eq!((pts[0].lambda, &pts[0].u), (last.lambda, &last.u));
    assert_eq!(pts[0].iterations, 0);
    let end = pts.last().unwrap();
    assert_eq!(end.lambda, 12.0);
    assert!((end.u[0] - spring_exact(12.0)).abs() < 1e-8 * spring_exact(12.0));

    // Unloading back to zero from the saved state.
    let back = LoadStepping {
        lambda_end: 0.0,
        ..resumed
    };
    let pts = back
        .resume(&mut sys, &end.u, end.lambda, &params, keep_going)
        .unwrap();
    assert_eq!(pts.last().unwrap().lambda, 0.0);
    assert!(pts.last().unwrap().u[0].abs() < 1e-12);
}

#[test]
fn invalid_input_is_a_path_failure() {
    let mut sys = spring();
    let bad = LoadStepping {
        cut: 1.5,
        ..Default::default()
    };
    let fail = bad
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap_err();
    assert!(matches!(fail.reason, PathFailureReason::Input(_)));
    let fail = LoadStepping::default()
        .resume(
            &mut sys,
            &[0.0, 1.0],
            0.0,
            &NewtonParams::default(),
            keep_going,
        )
        .unwrap_err();
    assert!(matches!(fail.reason, PathFailureReason::Input(_)));
    let fail = DisplacementControl {
        dof: 3,
        ..Default::default()
    }
    .run(&mut sys, &NewtonParams::default(), keep_going)
    .unwrap_err();
    assert!(matches!(fail.reason, PathFailureReason::Input(_)));
}

#[test]
fn params_serde_defaults() {
    let p: NewtonParams = serde_json::from_str("{}").unwrap();
    assert_eq!(p, NewtonParams::default());
    assert_eq!(p.max_iterations, 25);
    assert_eq!(p.residual_rel_tol, 1e-8);
    assert_eq!(p.increment_rel_tol, 1e-10);
    assert_eq!(p.divergence_factor, 1e3);
    assert!(!p.line_search);
    let p: NewtonParams = serde_json::from_str(r#"{"line_search": true}"#).unwrap();
    assert!(p.line_search && p.max_iterations == 25);
    let s: LoadStepping = serde_json::from_str(r#"{"lambda_end": 2.0}"#).unwrap();
    assert_eq!((s.growth, s.cut, s.easy_iterations), (1.5, 0.5, 6));
    let a: ArcLength =
        serde_json::from_str(&serde_json::to_string(&ArcLength::default()).unwrap()).unwrap();
    assert_eq!(a, ArcLength::default());
}

// ---------------------------------------------------------------------------------------------
// Issue 14: loads in the linear range, and the last load level.

/// A stiff (1e6) and a soft (1) spring, with a residual round-off floor of 1e-8 that does not
/// scale with the load (like the assembled membrane forces of a shell): a pseudo-random value
/// from the bits of `u`, mostly along the stiff direction.
fn noisy_springs() -> Dense {
    let noise = |u: &[f64]| {
        let h = u.iter().fold(0x9e37_79b9_7f4a_7c15_u64, |h, x| {
            (h ^ x.to_bits()).wrapping_mul(0x1000_0000_01b3)
        });
        1e-8 * ((h >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
    };
    Dense::new(
        move |u| {
            let e = noise(u);
            vec![1e6 * u[0] + e, u[1] + 1e-3 * u[1] * u[1] + 1e-4 * e]
        },
        |u| DMatrix::from_row_slice(2, 2, &[1e6, 0.0, 0.0, 1.0 + 2e-3 * u[1]]),
        vec![1.0, 1.0],
    )
}

#[test]
fn linear_range_load_converges_at_the_residual_floor() {
    for scale in [1e-6, 1e-4, 1.0] {
        let mut sys = noisy_springs();
        let mut u = vec![0.0; 2];
        let rep = newton(&mut sys, &mut u, scale, &NewtonParams::default()).unwrap();
        assert!(rep.converged, "scale {scale}: {rep:?}");
        assert!(rep.iterations <= 3, "scale {scale}: {rep:?}");
        // u₁ + 1e-3 u₁² = λ, to the round-off floor over the soft stiffness (5e-13) and the
        // residual tolerance (1e-8 relative).
        let exact = (-1.0 + (1.0 + 4e-3 * scale).sqrt()) / 2e-3;
        assert!(
            (u[1] - exact).abs() <= 1e-12 + 1e-8 * exact,
            "scale {scale}: {u:?} vs {exact}"
        );
        if scale == 1e-6 {
            // The residual is at its floor, far above the residual tolerance: the error
            // estimate, not the residual test, stopped the iteration.
            let tol = NewtonParams::default().tolerance(scale * 2f64.sqrt());
            assert!(rep.final_residual() > tol, "{rep:?}");
        }
    }
}

#[test]
fn load_stepping_lands_on_the_end_without_a_sliver_step() {
    // 10 increments of 0.05 add up to 0.49999999999999994, not 0.5.
    let (mut sys, _, _) = linear();
    let stepping = LoadStepping {
        initial_increment: 0.05,
        max_increment: 0.05,
        lambda_end: 0.5,
        ..Default::default()
    };
    let pts = stepping
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap();
    let lambdas: Vec<f64> = pts.iter().map(|p| p.lambda).collect();
    assert_eq!(pts.len(), 11, "{lambdas:?}");
    assert_eq!(*lambdas.last().unwrap(), 0.5);
    assert!(
        lambdas.windows(2).all(|w| w[1] - w[0] > 0.04),
        "{lambdas:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// Issue 14 item 2: a cut step grows back.

/// The hardening spring, whose states beyond u = `wall` are refused during the first `refusals`
/// residual calls (a hard first step that is cut), with no step "easy" by the iteration count
/// (`easy_iterations` 0).
fn cut_then_recover(secant: bool) -> Vec<PathPoint> {
    let mut sys = spring();
    let calls = std::rc::Rc::new(std::cell::Cell::new(0usize));
    let c = calls.clone();
    sys.admissible = Some(Box::new(move |u: &[f64]| {
        c.set(c.get() + 1);
        c.get() > 12 || u[0].abs() < 0.01
    }));
    let stepping = LoadStepping {
        initial_increment: 0.1,
        max_increment: 0.1,
        easy_iterations: 0,
        secant_predictor: secant,
        ..Default::default()
    };
    let params = NewtonParams {
        residual_rel_tol: 1e-12,
        ..Default::default()
    };
    stepping.run(&mut sys, &params, keep_going).unwrap()
}

#[test]
fn a_cut_step_grows_back_after_converged_steps() {
    for secant in [true, false] {
        let pts = cut_then_recover(secant);
        let sizes: Vec<f64> = pts.windows(2).map(|w| w[1].lambda - w[0].lambda).collect();
        // The first step was cut (below 0.01 / 1.5 of λ, the wall at u = 0.01).
        assert!(sizes[0] < 0.02, "{sizes:?}");
        // No step converged in easy_iterations = 0, yet the size grows back to the initial 0.1
        // (before the fix it stayed at the cut size, 0.0125 or less: 80 steps or more to λ = 1).
        assert!(
            pts.iter().skip(1).all(|p| p.iterations > 0),
            "{:?}",
            pts.iter().map(|p| p.iterations).collect::<Vec<_>>()
        );
        assert!(pts.len() < 25, "{} steps: {sizes:?}", pts.len() - 1);
        assert!(
            (sizes[sizes.len() - 2] - 0.1).abs() < 1e-12,
            "did not grow back: {sizes:?}"
        );
        let last = pts.last().unwrap();
        assert_eq!(last.lambda, 1.0);
        assert!((last.u[0] - spring_exact(1.0)).abs() < 1e-10);
    }
}

/// Growth after a cut stops at the iteration count the path took before it: a step that is harder
/// than the steps before the cut does not grow.
#[test]
fn recovery_does_not_grow_harder_steps() {
    // The truss approaches its limit point at λ = 1: iterations rise, steps are cut, and load
    // control must still stop there (not loop on grow-and-cut).
    let mut sys = truss();
    let stepping = LoadStepping {
        initial_increment: 0.2,
        max_increment: 0.2,
        lambda_end: 1.5,
        ..Default::default()
    };
    let fail = stepping
        .run(&mut sys, &NewtonParams::default(), keep_going)
        .unwrap_err();
    assert!(
        matches!(fail.reason, PathFailureReason::StepTooSmall { .. }),
        "{}",
        fail.reason
    );
    assert!(
        fail.last_converged.lambda > 0.99,
        "{}",
        fail.last_converged.lambda
    );
    assert!(fail.points.len() < 200, "{} points", fail.points.len());
}
