//! Flexible shell dynamics against independent truth: the small-amplitude vibration period of a
//! free octant against the generalized eigenvalue of (K, M) (and the generalized-α period error
//! at the chosen step, from the scheme's amplification matrix), second-order convergence of the
//! energy error in h, and momentum balance of free shells without gravity.

mod common;
use nalgebra::{DMatrix, Matrix3};
use rkdms::dynamics::multibody::{BodyInput, Multibody, Rigid};
use rkdms::integrator::{
    DynamicSystem, GenAlpha, GenAlphaParams, JacobianPolicy, MatrixCoefficients, NewtonOptions,
    State,
};
use rkdms::linalg::{generalized_eigen_dense, sparse_to_dense};
use rkdms::quadrature::Rule;
use rkdms::scene::dynamic::{DynamicScene, Overrides};
use std::f64::consts::PI;
use std::path::Path;

fn scene(n: usize) -> DynamicScene {
    let mut s = common::default_dynamic_scene();
    s.apply(&Overrides {
        mesh_level: Some(n),
        ..Default::default()
    })
    .unwrap();
    s
}

/// The scene's first body (octant R = 0.5 m, h = 0.01 m, E = 6.825e7 Pa, ρ = 7810 kg/m³) on an
/// n-level mesh, unplaced, with the mass rule `Simulation` uses.
fn octant_input(n: usize) -> BodyInput {
    let s = scene(n);
    let b = &s.bodies[0];
    let body = rkdms::scene::common::build_body(
        &b.mesh,
        &b.map,
        &b.basis,
        &b.material,
        b.control_points,
        Path::new("."),
    )
    .unwrap();
    let rule = match b.basis.rule().unwrap() {
        Rule::Cells { .. } => Rule::Cells { degree: 4 },
        r => r,
    };
    BodyInput {
        name: b.name.clone(),
        areal_density: b.material.density.unwrap() * b.material.thickness,
        placement: Rigid::IDENTITY,
        mass_rule: rule,
        body,
    }
}

/// One free octant, no joints, no gravity.
fn free_octant(n: usize) -> Multibody {
    Multibody::new(vec![octant_input(n)], vec![], vec![], [0.0; 3]).unwrap()
}

/// Dense K_t(q) and M of all bodies (block diagonal), through the library's assembly.
fn stiffness_and_mass(mb: &mut Multibody, q: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut dense = |c_m: f64, c_k: f64| {
        mb.form_blocks(q, MatrixCoefficients { c_m, c_c: 0.0, c_k })
            .unwrap();
        sparse_to_dense(mb.global_block_matrix().as_ref())
    };
    let k = dense(0.0, 1.0);
    let m = dense(1.0, 0.0);
    (k, m)
}

fn tight_newton() -> NewtonOptions {
    NewtonOptions {
        atol: 1e-14,
        rtol: 1e-12,
        atol_lambda: 1e-8,
        max_iterations: 20,
        jacobian: JacobianPolicy::EveryIteration,
        ..Default::default()
    }
}

/// Exact discrete angular frequency ω̄ of the generalized-α recurrence (Arnold–Brüls form, as
/// in `integrator::generalized_alpha`) on ÿ = −ω² y with step h: the argument of the complex
/// eigenvalue pair of the 3 × 3 amplification matrix of (y, ẏ, a), divided by h.
fn discrete_omega(p: &GenAlphaParams, omega: f64, h: f64) -> f64 {
    let k = omega * omega;
    let (am, af, b, g) = (p.alpha_m, p.alpha_f, p.beta, p.gamma);
    let step = |y: f64, v: f64, a: f64| {
        // (1 − α_m) a₁ + α_m a₀ = (1 − α_f) q''₁ + α_f q''₀, q'' = −k y, y₁ = ŷ + h²β a₁.
        let yhat = y + h * v + h * h * (0.5 - b) * a;
        let a1 = (-am * a - af * k * y - (1.0 - af) * k * yhat)
            / ((1.0 - am) + (1.0 - af) * k * h * h * b);
        (
            yhat + h * h * b * a1,
            v + h * (1.0 - g) * a + h * g * a1,
            a1,
        )
    };
    let mut amp = Matrix3::zeros();
    for (j, e) in [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
        .into_iter()
        .enumerate()
    {
        let (y, v, a) = step(e.0, e.1, e.2);
        amp[(0, j)] = y;
        amp[(1, j)] = v;
        amp[(2, j)] = a;
    }
    let ev = amp.complex_eigenvalues();
    let l = ev
        .iter()
        .max_by(|x, y| x.im.abs().total_cmp(&y.im.abs()))
        .unwrap();
    assert!(l.im.abs() > 0.0, "no oscillatory root: {ev:?}");
    l.im.atan2(l.re).abs() / h
}

/// Small-amplitude free vibration of a free octant (n = 2, no gravity) in its first elastic
/// mode. The library's K (at the stress-free reference) and M give, through the dense
/// generalized eigensolver, six rigid modes (λ ≈ 0) and the first elastic ω. Started from
/// q₀ + A φ (A = 1e-6 m, 1e-4 of the thickness, so the geometric nonlinearity shifts the period
/// by ~(A/h)² ≈ 1e-8) with v = 0, at 50 steps per period and the scene's ρ∞ = 0.9, the modal
/// coordinate φᵀM(q − q₀) crosses zero every T̄/2, where T̄ = 2π/ω̄ is the period of the
/// generalized-α recurrence on ÿ = −ω²y (its amplification matrix; T̄/T − 1 = 1.3e-3 here, the
/// scheme's period elongation).
#[test]
fn free_octant_vibrates_with_the_period_of_the_k_m_eigenvalue() {
    let mut mb = free_octant(2);
    let q0 = mb.initial_positions();
    let n = q0.len();
    let (k, m) = stiffness_and_mass(&mut mb, &q0);
    let (lam, phi) = generalized_eigen_dense(&k, &m).unwrap();
    println!("n = {n} DOFs, first eigenvalues {:?}", &lam[..9]);
    // Six rigid modes of the free shell, then a clear gap.
    let rigid = lam[..6].iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(rigid < 1e-8 * lam[6], "rigid {rigid:e} vs {:e}", lam[6]);
    let omega = lam[6].sqrt();
    let period = 2.0 * PI / omega;
    let mode = phi.column(6).into_owned();
    let amp = 1e-6 / mode.amax();
    let q_init: Vec<f64> = q0
        .iter()
        .zip(mode.iter())
        .map(|(a, b)| a + amp * b)
        .collect();
    let m_mode = &m * &mode;
    let modal = |q: &[f64]| -> f64 {
        q.iter()
            .zip(&q0)
            .zip(m_mode.iter())
            .map(|((a, b), w)| (a - b) * w)
            .sum()
    };
    let params = GenAlphaParams::from_rho_inf(0.9).unwrap();
    let h = period / 50.0;
    let mut ga = GenAlpha::new(params, tight_newton()).unwrap();
    let mut s = ga.initialize(&mut mb, 0.0, q_init, vec![0.0; n]).unwrap();
    let y0 = modal(&s.q);
    assert!((y0 / amp - 1.0).abs() < 1e-9, "φᵀMφ = 1: {}", y0 / amp);
    let mut crossings = Vec::new();
    let mut prev = (s.t, y0);
    while crossings.len() < 9 {
        s = ga.step(&mut mb, &s, h).unwrap().0;
        let cur = (s.t, modal(&s.q));
        if prev.1.signum() != cur.1.signum() {
            crossings.push(prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1));
        }
        prev = cur;
    }
    // 9 crossings span 4 periods.
    let measured = (crossings[8] - crossings[0]) / 4.0;
    let discrete = 2.0 * PI / discrete_omega(&params, omega, h);
    let elongation = discrete / period - 1.0;
    let e_disc = measured / discrete - 1.0;
    println!(
        "ω = {omega:.6} rad/s, T = {period:.9e} s, T̄ (gen-α, h = T/50) = {discrete:.9e} s (T̄/T − 1 = {elongation:.3e}); measured {measured:.9e} s: vs T̄ {e_disc:.2e}, vs T {:.3e}",
        measured / period - 1.0
    );
    // Measured T_meas/T̄ − 1 = −1.15e-6; bound 1e-5 (margin ~9). For scale: the step's period
    // elongation is 1.3e-3, and an internal force 2 % stiffer than its tangent K (or a mass
    // matrix in the residual other than M) would move the period by 1 %.
    assert!(
        e_disc.abs() < 1e-5,
        "measured {measured} vs discrete {discrete}"
    );
    // Against the continuum period the difference is the scheme's period elongation.
    assert!(
        ((measured / period - 1.0) - elongation).abs() < 1e-5,
        "{measured} vs {period}"
    );
    // The amplification-matrix period itself: for ρ∞ = 1 the recurrence is the trapezoidal rule,
    // ω̄h = 2 atan(ωh/2) exactly; for ρ∞ = 0.9 the elongation is close to the trapezoidal Ω²/12
    // (measured 1.331e-3 = 1.011 Ω²/12 at Ω = ωh = 2π/50; bound within 3 % of Ω²/12).
    let big_omega = omega * h;
    let trap = discrete_omega(&GenAlphaParams::from_rho_inf(1.0).unwrap(), omega, h) * h;
    assert!(
        // Measured difference 3.1e-12 (the 3 × 3 eigensolver's round-off); bound 1e-10.
        (trap - 2.0 * (big_omega / 2.0).atan()).abs() < 1e-10,
        "{trap} vs {}",
        2.0 * (big_omega / 2.0).atan()
    );
    assert!(
        (elongation / (big_omega * big_omega / 12.0) - 1.0).abs() < 0.03,
        "{elongation}"
    );
}

/// Linear momentum Σ M v (per direction) and angular momentum Σ_a q_a × (M v)_a about the
/// origin of all bodies.
fn momenta(mb: &Multibody, q: &[f64], v: &[f64]) -> ([f64; 3], [f64; 3]) {
    let mut p = [0.0; 3];
    let mut l = [0.0; 3];
    for b in &mb.bodies {
        let r = b.offset..b.offset + b.num_dofs();
        let mut mv = vec![0.0; b.num_dofs()];
        b.mass.apply(&v[r.clone()], &mut mv);
        let qb = &q[r];
        for a in 0..mv.len() / 3 {
            let (x, f) = (&qb[3 * a..3 * a + 3], &mv[3 * a..3 * a + 3]);
            for c in 0..3 {
                p[c] += f[c];
            }
            l[0] += x[1] * f[2] - x[2] * f[1];
            l[1] += x[2] * f[0] - x[0] * f[2];
            l[2] += x[0] * f[1] - x[1] * f[0];
        }
    }
    (p, l)
}

fn energy(mb: &Multibody, s: &State) -> f64 {
    mb.kinetic(&s.v) + mb.strain(&s.q)
}

/// The double pendulum's two octants without the pivot and without gravity: two free shells
/// joined at B and C (n = 2).
fn free_pair() -> Multibody {
    let mut sc = scene(2);
    sc.gravity = 0.0;
    let sim = rkdms::dynamics::simulation::Simulation::from_scene(&sc, Path::new(".")).unwrap();
    let (mut mb, _, _) = sim.into_parts();
    // Joint 0 is the pivot (ground) joint: drop it.
    assert!(matches!(
        mb.joints[0],
        rkdms::dynamics::joints::Joint::Ground { .. }
    ));
    mb.joints.remove(0);
    let offsets: Vec<usize> = mb.bodies.iter().map(|b| b.offset).collect();
    mb.rows = rkdms::dynamics::joints::ConstraintRows::new(&mb.joints, &offsets);
    mb
}

/// An initial velocity with a rigid translation, a rigid spin about the centre of mass and an
/// elastic part (the second body's velocity field reversed for the pair), consistent with the
/// joints to first order: the joint rows are enforced on the velocity by projecting with M.
fn tumbling_velocity(mb: &mut Multibody, q: &[f64], elastic: f64) -> Vec<f64> {
    let n = q.len();
    let (w, vt) = ([0.7, -1.1, 0.4], [0.3, 0.2, -0.5]);
    let mut v = vec![0.0; n];
    let mut com = [0.0; 3];
    let mut mass = 0.0;
    for b in &mb.bodies {
        let p = b.mass.properties(&b.body.model.x0);
        let placed = momenta_of_positions(b, q);
        mass += p.mass;
        for c in 0..3 {
            com[c] += placed[c];
        }
    }
    for c in &mut com {
        *c /= mass;
    }
    for a in 0..n / 3 {
        let r = [
            q[3 * a] - com[0],
            q[3 * a + 1] - com[1],
            q[3 * a + 2] - com[2],
        ];
        let rot = [
            w[1] * r[2] - w[2] * r[1],
            w[2] * r[0] - w[0] * r[2],
            w[0] * r[1] - w[1] * r[0],
        ];
        for c in 0..3 {
            // Elastic part: a smooth non-rigid field (quadratic in position).
            v[3 * a + c] = vt[c] + rot[c] + elastic * r[(c + 1) % 3] * r[(c + 2) % 3];
        }
    }
    // Make G v = 0 (the joints' velocity constraint) with the M-orthogonal projection.
    let m_rows = mb.num_constraints();
    if m_rows > 0 {
        // rows.residual gives G v − g, and g = 0 for body-body joints.
        assert!(mb.rows.rhs.iter().all(|&x| x == 0.0));
        let mut gv = vec![0.0; m_rows];
        mb.rows.residual(&v, &mut gv);
        mb.factorize(
            0.0,
            q,
            &v,
            &vec![0.0; m_rows],
            MatrixCoefficients {
                c_m: 1.0,
                c_c: 0.0,
                c_k: 0.0,
            },
        )
        .unwrap();
        let mut dv = vec![0.0; n];
        gv.iter_mut().for_each(|x| *x = -*x);
        mb.solve(&mut dv, &mut gv).unwrap();
        v.iter_mut().zip(&dv).for_each(|(a, b)| *a += b);
    }
    v
}

/// ∫ρh x dA of a body in the configuration q (1ᵀ M x per direction).
fn momenta_of_positions(b: &rkdms::dynamics::multibody::ShellBody, q: &[f64]) -> [f64; 3] {
    let r = b.offset..b.offset + b.num_dofs();
    let mut mx = vec![0.0; b.num_dofs()];
    b.mass.apply(&q[r], &mut mx);
    let mut s = [0.0; 3];
    for a in 0..mx.len() / 3 {
        for c in 0..3 {
            s[c] += mx[3 * a + c];
        }
    }
    s
}

/// Momentum balance without gravity: a free octant, and the double pendulum's two octants
/// joined at B and C without the pivot, tumble and deform (rigid translation, spin about the
/// centre of mass, an elastic velocity field) for 0.05 s at h = 1 ms with the scene's ρ∞ = 0.9.
/// No external force acts, so linear momentum must be constant; the internal forces sum to zero
/// (partition of unity) and so do the joint reactions, and generalized-α preserves a linear
/// invariant of the equations exactly, so it is constant to round-off. Angular momentum is
/// conserved by the equations but not exactly by generalized-α (a quadratic invariant): its
/// drift converges at second order in h.
#[test]
fn free_shells_conserve_momentum() {
    for (name, build) in [
        ("free octant", free_octant as fn(usize) -> Multibody),
        ("joined pair", |_| free_pair()),
    ] {
        let mut drift = Vec::new();
        for h in [2e-3f64, 1e-3] {
            let mut mb = build(2);
            let q0 = mb.initial_positions();
            let v0 = tumbling_velocity(&mut mb, &q0, 2.0);
            let mut ga =
                GenAlpha::new(GenAlphaParams::from_rho_inf(0.9).unwrap(), tight_newton()).unwrap();
            let mut s = ga.initialize(&mut mb, 0.0, q0, v0).unwrap();
            let (p0, l0) = momenta(&mb, &s.q, &s.v);
            let pn = p0.iter().map(|x| x * x).sum::<f64>().sqrt();
            let ln = l0.iter().map(|x| x * x).sum::<f64>().sqrt();
            let (mut dp, mut dl, mut umax) = (0.0f64, 0.0f64, 0.0f64);
            let steps = (0.05 / h).round() as usize;
            for _ in 0..steps {
                s = ga.step(&mut mb, &s, h).unwrap().0;
                let (p, l) = momenta(&mb, &s.q, &s.v);
                for c in 0..3 {
                    dp = dp.max((p[c] - p0[c]).abs() / pn);
                    dl = dl.max((l[c] - l0[c]).abs() / ln);
                }
                umax = umax.max(mb.strain(&s.q) / mb.kinetic(&s.v));
            }
            println!(
                "{name}, h = {h}: |p| = {pn:.4} kg m/s, max rel. Δp {dp:.2e}; |L| = {ln:.4}, max rel. ΔL {dl:.2e}; max U/T {umax:.2e}; joints {:.1e}",
                mb.constraint_violation(&s.q)
            );
            // The shells deform: strain energy is a visible fraction of the kinetic energy.
            assert!(umax > 1e-4, "{umax}");
            // Measured max relative drift 4.7e-16 (octant), 7.3e-16 (pair): round-off. Bound
            // 1e-13 (margin ~100 for the accumulation of round-off over the steps).
            assert!(dp < 1e-13, "{name}, h = {h}: linear momentum drift {dp:e}");
            drift.push(dl);
        }
        let order = (drift[0] / drift[1]).log2();
        println!("{name}: angular momentum drift order {order:.2}");
        // Measured at h = 1 ms: 5.3e-6 (octant), 8.3e-7 (pair), orders 2.05 and 1.92. Bounds:
        // 1e-5 (margin 2 on the octant) and order within 1.8–2.2.
        assert!(
            drift[1] < 1e-5 && (1.8..2.2).contains(&order),
            "{name}: {drift:?}, order {order}"
        );
    }
}

/// Second-order convergence of the energy error: a free octant (n = 2, no gravity), stress-free,
/// is given the velocity ω A φ of its first elastic mode with A = 5 mm (half the thickness, so
/// the motion is geometrically nonlinear: the energy error at 40 steps per period is 2.4e-4
/// against 1.2e-4 at A = 1 µm). T + U is conserved by the equations; generalized-α (ρ∞ = 0.9)
/// over two periods at 40, 80 and 160 steps per period gives max_t |E − E₀| / E₀ = 2.43e-4,
/// 6.14e-5, 1.54e-5: orders 1.98 and 1.99 (bound 1.8–2.2). (Started instead from a displacement
/// along the mode, the quadratic membrane strain of the initial state sits in unresolved
/// membrane modes that ρ∞ < 1 damps at any h, and the error does not converge.)
#[test]
fn energy_error_converges_at_second_order_in_h() {
    let mut mb = free_octant(2);
    let q0 = mb.initial_positions();
    let (k, m) = stiffness_and_mass(&mut mb, &q0);
    let (lam, phi) = generalized_eigen_dense(&k, &m).unwrap();
    let period = 2.0 * PI / lam[6].sqrt();
    let mode = phi.column(6).into_owned();
    let amp = 5e-3 / mode.amax();
    let v_init: Vec<f64> = mode.iter().map(|b| amp * lam[6].sqrt() * b).collect();
    let mut errs = Vec::new();
    for per in [40usize, 80, 160] {
        let h = period / per as f64;
        let mut ga =
            GenAlpha::new(GenAlphaParams::from_rho_inf(0.9).unwrap(), tight_newton()).unwrap();
        let mut s = ga
            .initialize(&mut mb, 0.0, q0.clone(), v_init.clone())
            .unwrap();
        let e0 = energy(&mb, &s);
        let mut de = 0.0f64;
        for _ in 0..2 * per {
            s = ga.step(&mut mb, &s, h).unwrap().0;
            de = de.max((energy(&mb, &s) - e0).abs() / e0);
        }
        println!("{per} steps per period: max |ΔE|/E₀ = {de:.3e}");
        errs.push(de);
    }
    let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("orders {orders:?}");
    for o in &orders {
        assert!((1.8..2.2).contains(o), "orders {orders:?}, errors {errs:?}");
    }
    // The error itself: measured 2.43e-4 at 40 steps per period, bound 5e-4 (margin 2).
    assert!(errs[0] < 5e-4, "{errs:?}");
}
