//! Generalized-α on small systems with exact answers: a rigid pendulum written as a constrained
//! particle (period, second order, energy), a linear oscillator (spectral radius → ρ∞ at large
//! steps), a spring-mass chain held by a multiplier (mode solution and reaction, second order).

use nalgebra::{DMatrix, DVector};
use rkdms::integrator::{
    DynamicSystem, GenAlpha, GenAlphaParams, JacobianPolicy, MatrixCoefficients, NewtonOptions,
    State,
};

type ForceFn = Box<dyn Fn(&[f64]) -> (DVector<f64>, DMatrix<f64>)>;
type ConsOut = (DVector<f64>, DMatrix<f64>, DMatrix<f64>, DVector<f64>);
type ConsFn = Box<dyn Fn(&[f64], &[f64], &[f64]) -> ConsOut>;

/// A dense test system: `M q'' + K q + f(q) + Φ_qᵀ λ = f_ext`, with user callbacks.
struct Dense {
    n: usize,
    m: usize,
    mass: DMatrix<f64>,
    /// internal force and its Jacobian
    force: ForceFn,
    /// Φ(q), Φ_q(q), Hessian term ∂(Φ_qᵀλ)/∂q, ζ(q, v)
    cons: ConsFn,
    f_ext: DVector<f64>,
    lu: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    factorizations: usize,
}

impl DynamicSystem for Dense {
    fn num_dofs(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.m
    }
    fn residual(
        &mut self,
        _t: f64,
        q: &[f64],
        v: &[f64],
        qdd: &[f64],
        l: &[f64],
        r: &mut [f64],
    ) -> rkdms::Result<()> {
        let (f, _) = (self.force)(q);
        let (_, g, _, _) = (self.cons)(q, v, l);
        let res = &self.mass * DVector::from_column_slice(qdd)
            + f
            + g.transpose() * DVector::from_column_slice(l)
            - &self.f_ext;
        r.copy_from_slice(res.as_slice());
        Ok(())
    }
    fn constraint(&mut self, _t: f64, q: &[f64], phi: &mut [f64]) -> rkdms::Result<()> {
        let l = vec![0.0; self.m];
        let (c, ..) = (self.cons)(q, &vec![0.0; self.n], &l);
        phi.copy_from_slice(c.as_slice());
        Ok(())
    }
    fn constraint_acceleration_rhs(
        &mut self,
        _t: f64,
        q: &[f64],
        v: &[f64],
        out: &mut [f64],
    ) -> rkdms::Result<()> {
        let l = vec![0.0; self.m];
        let (.., z) = (self.cons)(q, v, &l);
        out.copy_from_slice(z.as_slice());
        Ok(())
    }
    fn factorize(
        &mut self,
        _t: f64,
        q: &[f64],
        v: &[f64],
        l: &[f64],
        c: MatrixCoefficients,
    ) -> rkdms::Result<()> {
        let (_, k) = (self.force)(q);
        let (_, g, h, _) = (self.cons)(q, v, l);
        let (n, m) = (self.n, self.m);
        let mut a = DMatrix::zeros(n + m, n + m);
        let blk = &self.mass * c.c_m + (k + h) * c.c_k;
        a.view_mut((0, 0), (n, n)).copy_from(&blk);
        a.view_mut((0, n), (n, m)).copy_from(&g.transpose());
        a.view_mut((n, 0), (m, n)).copy_from(&g);
        self.lu = Some(a.lu());
        self.factorizations += 1;
        Ok(())
    }
    fn solve(&mut self, b: &mut [f64], c: &mut [f64]) -> rkdms::Result<()> {
        let mut rhs = DVector::zeros(self.n + self.m);
        rhs.as_mut_slice()[..self.n].copy_from_slice(b);
        rhs.as_mut_slice()[self.n..].copy_from_slice(c);
        let x = self.lu.as_ref().unwrap().solve(&rhs).unwrap();
        b.copy_from_slice(&x.as_slice()[..self.n]);
        c.copy_from_slice(&x.as_slice()[self.n..]);
        Ok(())
    }
}

const G: f64 = 9.81;
const L: f64 = 1.0;
const MASS: f64 = 2.0;

/// Planar particle on a massless rod: Φ = ½(|q|² − L²), gravity along −y.
fn pendulum() -> Dense {
    Dense {
        n: 2,
        m: 1,
        mass: DMatrix::identity(2, 2) * MASS,
        force: Box::new(|_q| (DVector::zeros(2), DMatrix::zeros(2, 2))),
        cons: Box::new(|q, v, l| {
            let c = DVector::from_element(1, 0.5 * (q[0] * q[0] + q[1] * q[1] - L * L));
            let g = DMatrix::from_row_slice(1, 2, &[q[0], q[1]]);
            let h = DMatrix::identity(2, 2) * l[0];
            let z = DVector::from_element(1, -(v[0] * v[0] + v[1] * v[1]));
            (c, g, h, z)
        }),
        f_ext: DVector::from_column_slice(&[0.0, -MASS * G]),
        lu: None,
        factorizations: 0,
    }
}

/// Complete elliptic integral of the first kind K(k) by the arithmetic-geometric mean.
fn ellip_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - k * k).sqrt());
    for _ in 0..40 {
        let (a1, b1) = (0.5 * (a + b), (a * b).sqrt());
        a = a1;
        b = b1;
    }
    std::f64::consts::PI / (2.0 * a)
}

fn energy(s: &State) -> f64 {
    0.5 * MASS * (s.v[0] * s.v[0] + s.v[1] * s.v[1]) + MASS * G * s.q[1]
}

/// Runs the pendulum from θ₀ = 60° at rest for `steps` steps of `h`; returns the final state and
/// max |E − E₀| / (m g L).
fn run_pendulum(rho: f64, h: f64, steps: usize, policy: JacobianPolicy) -> (State, f64, usize) {
    let th = 60f64.to_radians();
    let mut sys = pendulum();
    let newton = NewtonOptions {
        atol: 1e-12,
        rtol: 1e-11,
        atol_lambda: 1e-8,
        jacobian: policy,
        ..Default::default()
    };
    let mut ga = GenAlpha::new(GenAlphaParams::from_rho_inf(rho).unwrap(), newton).unwrap();
    let mut s = ga
        .initialize(
            &mut sys,
            0.0,
            vec![L * th.sin(), -L * th.cos()],
            vec![0.0, 0.0],
        )
        .unwrap();
    // Consistent start: λ₀ = m g cos θ₀ / L (seed sign: force on particle is −q λ).
    assert!(
        (s.lambda[0] - MASS * G * th.cos() / L).abs() < 1e-12,
        "{}",
        s.lambda[0]
    );
    let e0 = energy(&s);
    let mut drift: f64 = 0.0;
    for _ in 0..steps {
        s = ga.step(&mut sys, &s, h).unwrap().0;
        drift = drift.max((energy(&s) - e0).abs() / (MASS * G * L));
        let c = 0.5 * (s.q[0] * s.q[0] + s.q[1] * s.q[1] - L * L);
        assert!(c.abs() < 1e-12, "constraint violation {c}");
    }
    (s, drift, sys.factorizations)
}

#[test]
fn chung_hulbert_parameters() {
    let p = GenAlphaParams::from_rho_inf(1.0).unwrap();
    assert_eq!(
        (p.alpha_m, p.alpha_f, p.gamma, p.beta),
        (0.5, 0.5, 0.5, 0.25)
    );
    let p = GenAlphaParams::from_rho_inf(0.9).unwrap();
    assert!((p.alpha_m - 0.8 / 1.9).abs() < 1e-15 && (p.alpha_f - 0.9 / 1.9).abs() < 1e-15);
    assert!((p.beta - 1.0 / 1.9f64.powi(2)).abs() < 1e-15);
    for bad in [-0.1, 1.01, f64::NAN] {
        let e = GenAlphaParams::from_rho_inf(bad).err().unwrap().to_string();
        assert!(e.contains("rho_inf"), "{e}");
    }
}

#[test]
fn pendulum_period_second_order_and_energy() {
    let th: f64 = 60f64.to_radians();
    // The bob passes the bottom (0, −L) at a quarter of the exact period 4 √(L/g) K(sin θ₀/2).
    let quarter = (L / G).sqrt() * ellip_k((th / 2.0).sin());
    let x0 = [0.0, -L];
    let mut errs = Vec::new();
    let mut drifts = Vec::new();
    for n in [50usize, 100, 200, 400] {
        let (s, drift, _) =
            run_pendulum(0.9, quarter / n as f64, n, JacobianPolicy::EveryIteration);
        errs.push(((s.q[0] - x0[0]).powi(2) + (s.q[1] - x0[1]).powi(2)).sqrt());
        drifts.push(drift);
    }
    for k in 1..errs.len() {
        let rate = (errs[k - 1] / errs[k]).log2();
        assert!(rate > 1.85 && rate < 2.2, "position rates {errs:?}");
        let rate_e = (drifts[k - 1] / drifts[k]).log2();
        assert!(rate_e > 1.8 && rate_e < 2.3, "energy rates {drifts:?}");
    }
    assert!(errs[3] < 1e-4, "{errs:?}");
}

#[test]
fn jacobian_policies_agree_and_reuse_saves_factorizations() {
    let h = 2e-3;
    let (full, _, f_full) = run_pendulum(0.9, h, 300, JacobianPolicy::EveryIteration);
    let (step, _, f_step) = run_pendulum(0.9, h, 300, JacobianPolicy::EveryStep);
    let (reuse, _, f_reuse) = run_pendulum(0.9, h, 300, JacobianPolicy::Reuse { max_age: 20 });
    for s in [&step, &reuse] {
        for i in 0..2 {
            assert!(
                (s.q[i] - full.q[i]).abs() < 1e-9,
                "{:?} vs {:?}",
                s.q,
                full.q
            );
        }
        assert!((s.lambda[0] - full.lambda[0]).abs() < 1e-6);
    }
    assert!(
        f_reuse < f_step && f_step < f_full,
        "{f_reuse} {f_step} {f_full}"
    );
}

#[test]
fn failed_step_reports_and_leaves_the_record_unchanged() {
    let mut sys = pendulum();
    let newton = NewtonOptions {
        max_iterations: 1,
        atol: 1e-14,
        rtol: 1e-14,
        ..Default::default()
    };
    let mut ga = GenAlpha::new(GenAlphaParams::from_rho_inf(0.9).unwrap(), newton).unwrap();
    let s = ga
        .initialize(&mut sys, 0.0, vec![L, 0.0], vec![0.0, 0.0])
        .unwrap();
    let lin = ga.lin.clone();
    let e = ga.step(&mut sys, &s, 0.05).err().unwrap().to_string();
    assert!(e.contains("rejected") && e.contains("Newton"), "{e}");
    assert_eq!(ga.lin, lin);
    for h in [0.0, -1.0, f64::NAN] {
        assert!(ga.step(&mut sys, &s, h).is_err());
    }
}

/// Undamped oscillator q'' + ω² q = 0 at ω h = 10⁷: the amplification matrix on (q, v, a)
/// has spectral radius ρ∞.
#[test]
fn spectral_radius_at_large_steps_equals_rho_inf() {
    let omega2 = 1e14;
    for rho in [0.0, 0.5, 0.8, 0.9, 1.0] {
        let mut sys = Dense {
            n: 1,
            m: 0,
            mass: DMatrix::identity(1, 1),
            force: Box::new(move |q| {
                (
                    DVector::from_element(1, omega2 * q[0]),
                    DMatrix::from_element(1, 1, omega2),
                )
            }),
            cons: Box::new(|_, _, _| {
                (
                    DVector::zeros(0),
                    DMatrix::zeros(0, 1),
                    DMatrix::zeros(1, 1),
                    DVector::zeros(0),
                )
            }),
            f_ext: DVector::zeros(1),
            lu: None,
            factorizations: 0,
        };
        let newton = NewtonOptions {
            atol: 1e-300,
            rtol: 1e-14,
            ..Default::default()
        };
        let mut ga = GenAlpha::new(GenAlphaParams::from_rho_inf(rho).unwrap(), newton).unwrap();
        let h = 1.0;
        let mut amp = DMatrix::zeros(3, 3);
        for j in 0..3 {
            let mut e = [0.0; 3];
            e[j] = 1.0;
            let s = State {
                t: 0.0,
                q: vec![e[0]],
                v: vec![e[1]],
                qdd: vec![-omega2 * e[0]],
                a: vec![e[2]],
                lambda: vec![],
            };
            let (s1, _) = ga.step(&mut sys, &s, h).unwrap();
            // Scale q and v so the matrix entries are O(1): use (ω² q, ω v, a).
            let sc = [omega2, omega2.sqrt(), 1.0];
            let out = [s1.q[0], s1.v[0], s1.a[0]];
            for i in 0..3 {
                amp[(i, j)] = out[i] * sc[i] / sc[j];
            }
        }
        let radius = amp
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(
            (radius - rho).abs() < 1e-4,
            "rho_inf {rho}: spectral radius {radius}"
        );
    }
}

/// Fixed-free chain of N masses (mass m, springs k) whose wall node is held by a multiplier;
/// started in mode j it moves as φ cos ωt, and the wall reaction is λ = k q₁.
#[test]
fn spring_mass_chain_mode_and_reaction_second_order() {
    let (nm, k, m) = (5usize, 100.0f64, 0.5f64);
    let n = nm + 1;
    let j = 2usize;
    let arg = (2 * j - 1) as f64 * std::f64::consts::PI / (2.0 * (2 * nm + 1) as f64);
    // ω_j = 2 sqrt(k/m) sin((2j−1)π / (2(2N+1))), φ_i = sin(2 i (2j−1)π / (2(2N+1))).
    let omega = 2.0 * (k / m).sqrt() * arg.sin();
    let phi: Vec<f64> = (0..n).map(|i| (2.0 * i as f64 * arg).sin()).collect();
    let mut kmat = DMatrix::<f64>::zeros(n, n);
    for e in 0..nm {
        for (a, b, s) in [
            (e, e, 1.0),
            (e + 1, e + 1, 1.0),
            (e, e + 1, -1.0),
            (e + 1, e, -1.0),
        ] {
            kmat[(a, b)] += s * k;
        }
    }
    // The mode is an eigenvector of the free nodes: check the closed form first.
    let kphi: DVector<f64> = &kmat * DVector::from_vec(phi.clone());
    for i in 1..n {
        assert!(
            (kphi[i] - m * omega * omega * phi[i]).abs() < 1e-9 * k,
            "mode check at {i}"
        );
    }
    let t_end = 1.0;
    let mut errs = Vec::new();
    let mut lerrs = Vec::new();
    for steps in [100usize, 200, 400] {
        let km = kmat.clone();
        let mut sys = Dense {
            n,
            m: 1,
            mass: DMatrix::identity(n, n) * m,
            force: Box::new(move |q| (&km * DVector::from_column_slice(q), km.clone())),
            cons: Box::new(move |q, _, _| {
                let mut g = DMatrix::zeros(1, n);
                g[(0, 0)] = 1.0;
                (
                    DVector::from_element(1, q[0]),
                    g,
                    DMatrix::zeros(n, n),
                    DVector::zeros(1),
                )
            }),
            f_ext: DVector::zeros(n),
            lu: None,
            factorizations: 0,
        };
        let newton = NewtonOptions {
            atol: 1e-14,
            rtol: 1e-13,
            atol_lambda: 1e-12,
            ..Default::default()
        };
        let mut ga = GenAlpha::new(GenAlphaParams::from_rho_inf(0.8).unwrap(), newton).unwrap();
        let mut s = ga
            .initialize(&mut sys, 0.0, phi.clone(), vec![0.0; n])
            .unwrap();
        let h = t_end / steps as f64;
        for _ in 0..steps {
            s = ga.step(&mut sys, &s, h).unwrap().0;
            assert!(s.q[0].abs() < 1e-13);
        }
        let c = (omega * t_end).cos();
        errs.push(
            (1..n)
                .map(|i| (s.q[i] - phi[i] * c).abs())
                .fold(0.0, f64::max),
        );
        lerrs.push((s.lambda[0] - k * phi[1] * c).abs());
    }
    for i in 1..errs.len() {
        let r = (errs[i - 1] / errs[i]).log2();
        let rl = (lerrs[i - 1] / lerrs[i]).log2();
        assert!(r > 1.85 && r < 2.2, "{errs:?}");
        assert!(rl > 1.8 && rl < 2.3, "{lerrs:?}");
    }
}

/// Adaptive steps on the pendulum: the error is controlled by the tolerance (tighter tolerance,
/// smaller error, more steps, at the rate the O(h³) local error estimate implies). Adaptivity does
/// not save steps on this smooth motion: fixed steps of the same count (13 and 72) measured
/// errors 5.5e-3 and 1.8e-4, smaller than the adaptive ones, so no such claim is made.
#[test]
fn adaptive_steps_follow_the_tolerance() {
    use rkdms::integrator::Adaptive;
    let th: f64 = 60f64.to_radians();
    let quarter = (L / G).sqrt() * ellip_k((th / 2.0).sin());
    let mut errs = Vec::new();
    let mut counts = Vec::new();
    for rtol in [1e-3, 1e-5] {
        let mut sys = pendulum();
        let mut ga = GenAlpha::new(
            GenAlphaParams::from_rho_inf(0.9).unwrap(),
            NewtonOptions {
                atol: 1e-12,
                rtol: 1e-11,
                atol_lambda: 1e-8,
                ..Default::default()
            },
        )
        .unwrap();
        let ad = Adaptive {
            atol: rtol,
            rtol,
            h_min: 1e-9,
            estimate: Default::default(),
            h_floor: None,
        };
        let mut s = ga
            .initialize(
                &mut sys,
                0.0,
                vec![L * th.sin(), -L * th.cos()],
                vec![0.0, 0.0],
            )
            .unwrap();
        let mut h = 1e-3;
        let mut steps = 0;
        while quarter - s.t > 1e-14 {
            let (s1, used, next, _) = ga
                .step_adaptive(&mut sys, &s, h, quarter - s.t, &ad)
                .unwrap();
            assert!(used <= quarter - s.t + 1e-15);
            s = s1;
            h = next;
            steps += 1;
        }
        errs.push((s.q[0].powi(2) + (s.q[1] + L).powi(2)).sqrt());
        counts.push(steps);
    }
    println!("rtol 1e-3, 1e-5: errors {errs:?}, steps {counts:?}");
    // Measured: errors 1.51e-2 and 2.95e-4 (ratio 51), steps 13 and 72 (ratio 5.5; the local
    // error estimate is O(h³), so h ∝ tol^(1/3) and 100^(1/3) = 4.6). Bounds: error ratio > 30,
    // step ratio within 4–7, the tight error below 6e-4 (margin 2).
    let (er, cr) = (errs[0] / errs[1], counts[1] as f64 / counts[0] as f64);
    assert!(er > 30.0, "{errs:?}");
    assert!((4.0..7.0).contains(&cr), "{counts:?}");
    assert!(errs[1] < 6e-4, "{errs:?}");
}
