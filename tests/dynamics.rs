//! Shell multibody dynamics: mass properties of an octant against closed forms, joints,
//! the Simulation API (exact end times, bit-identical restore, errors leave the state unchanged).

use rkdms::dynamics::simulation::{SimState, Simulation};
use rkdms::scene::dynamic::{DynamicScene, Overrides};
use std::path::Path;

fn scene() -> DynamicScene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/double_pendulum.json"
    ))
    .unwrap();
    match rkdms::scene::parse(&text, "double_pendulum.json").unwrap() {
        rkdms::scene::Scene::Dynamic(s) => s,
        _ => panic!("not a dynamic scene"),
    }
}

fn with(o: Overrides) -> DynamicScene {
    let mut s = scene();
    s.apply(&o).unwrap();
    s
}

/// Closed forms (benchmarks notes): m = ρ h π R²/2, centroid (R/2, R/2, R/2) from the sphere
/// centre, I_xx = (2/3) m R², I_xy = −m 2R²/(3π) (tensor sign).
#[test]
fn octant_mass_properties_match_closed_forms() {
    let (rho, h, r) = (7810.0, 0.01, 0.5);
    let m = rho * h * std::f64::consts::PI * r * r / 2.0;
    let mut prev: Option<[f64; 3]> = None;
    for n in mesh_levels() {
        let mut s = with(Overrides {
            mesh_level: Some(n),
            ..Default::default()
        });
        s.bodies.truncate(1);
        s.bodies[0].placement = None;
        // Stiffness on the default cell rule, mass exact on cells-deg4.
        s.bodies[0].basis.quadrature = None;
        let sim_body = rkdms::scene::common::build_body(
            &s.bodies[0].mesh,
            &s.bodies[0].map,
            &s.bodies[0].basis,
            &s.bodies[0].material,
            s.bodies[0].control_points,
            Path::new("."),
        )
        .unwrap();
        let tab = sim_body
            .basis
            .table(&rkdms::quadrature::Rule::Cells { degree: 4 })
            .unwrap();
        let mass = rkdms::dynamics::mass::MassMatrix::new(&sim_body.model, &tab, rho * h).unwrap();
        let p = mass.properties(&sim_body.model.x0);
        let e_m = (p.mass - m).abs() / m;
        let e_c = p
            .centroid
            .iter()
            .map(|c| (c - r / 2.0).abs() / (r / 2.0))
            .fold(0.0, f64::max);
        let ixx = 2.0 / 3.0 * m * r * r;
        let ixy = -m * 2.0 * r * r / (3.0 * std::f64::consts::PI);
        let e_i = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| {
                let want = if i == j { ixx } else { ixy };
                (p.inertia[i][j] - want).abs() / ixx
            })
            .fold(0.0, f64::max);
        println!(
            "n = {n}: mass {:.9} rel {e_m:.3e}, centroid rel {e_c:.3e}, inertia rel {e_i:.3e}",
            p.mass
        );
        // The error is the L² geometry error of the discrete octant: it falls at about second
        // order (measured 3.2e-6 / 8.4e-7 for the mass at n = 16 / 32, see the report).
        let e = [e_m, e_c, e_i];
        if let Some(pe) = prev {
            for k in 0..3 {
                assert!(
                    pe[k] / e[k] > 3.5,
                    "n = {n}: error {k} fell only from {} to {}",
                    pe[k],
                    e[k]
                );
            }
        }
        assert!(
            e.iter().all(|&x| x < 2e-3 * (2.0 / n as f64).powi(2)),
            "n = {n}: {e:?}"
        );
        prev = Some(e);
    }
}

fn mesh_levels() -> Vec<usize> {
    match std::env::var("RKDMS_MASS_LEVELS") {
        Ok(s) => s.split(',').map(|x| x.parse().unwrap()).collect(),
        Err(_) => vec![2, 4, 8],
    }
}

fn small() -> DynamicScene {
    // The n = 2 mesh and 2 ms steps keep these tests short (the default scene is n = 4, 1 ms).
    let mut s = with(Overrides {
        mesh_level: Some(2),
        max_step: Some(0.002),
        ..Default::default()
    });
    s.output.vtk_every = 0;
    s
}

#[test]
fn advance_hits_end_times_exactly_and_keeps_joints() {
    let mut sim = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    let o0 = sim.outputs();
    // Released from rest: A at the pivot (origin), B, C, D in the plane z = 0, T = 0.
    assert!(o0.pos_a.iter().all(|x| x.abs() < 1e-12), "{:?}", o0.pos_a);
    // Within the corner error of the n = 2 discrete geometry (L² fit, ~2e-3 m).
    for p in [o0.pos_b, o0.pos_c, o0.pos_d] {
        assert!(p[2].abs() < 5e-3, "{p:?}");
    }
    assert_eq!(o0.kinetic, 0.0);
    // ... and undeformed: the projection onto the joints (1.6e-4 m at n = 2) is the reference.
    assert!(sim.initial_projection > 1e-5);
    assert!(o0.strain.abs() < 1e-12, "U(0) = {}", o0.strain);
    let h = 0.0123;
    let s = sim.advance(h).unwrap();
    assert_eq!(s.steps, 7, "ceil(0.0123 / 0.002)");
    assert_eq!(sim.time(), h);
    let t1 = sim.time();
    sim.advance(0.1 - t1).unwrap();
    assert_eq!(sim.time(), 0.1);
    let o = sim.outputs();
    assert!(
        o.constraint_violation <= 1e-10,
        "{}",
        o.constraint_violation
    );
    assert!(o.pos_a.iter().all(|x| x.abs() <= 1e-10));
    // The bodies fall: D moves down, kinetic energy grows from the lost potential.
    assert!(o.pos_d[2] < -1e-3 && o.kinetic > 0.0 && o.gravity_potential < o0.gravity_potential);
    // Energy: T + U + V after 0.1 s, measured −1.48e-7 m g R; bound 3e-7 m g R (margin 2).
    let mgr = sim.mb.total_mass() * 9.81 * 0.5;
    println!("ΔE / (m g R) = {:.3e}", (o.total - o0.total) / mgr);
    assert!(
        (o.total - o0.total).abs() < 3e-7 * mgr,
        "{} vs {}",
        o.total,
        o0.total
    );
}

#[test]
fn restore_and_serde_replay_bit_for_bit_and_errors_leave_the_state() {
    let mut sim = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    sim.advance(0.01).unwrap();
    sim.set_force_d([0.0, 5.0, -20.0]);
    sim.set_pivot_position([0.0, 0.0, 1e-3]);
    let saved: SimState = sim.state();
    let text = serde_json::to_string(&saved).unwrap();
    sim.advance(0.01).unwrap();
    let a = sim.outputs();
    let sa = sim.state();
    sim.set_state(&saved).unwrap();
    sim.advance(0.01).unwrap();
    assert!(sim.state() == sa, "restored run differs");
    assert!(sim.outputs() == a);
    // Through JSON, into a fresh simulation.
    let back: SimState = serde_json::from_str(&text).unwrap();
    assert!(
        back == saved,
        "serde_json round trip of the state is not exact"
    );
    let mut sim2 = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    sim2.set_state(&back).unwrap();
    sim2.advance(0.01).unwrap();
    assert!(sim2.state() == sa, "replay in a fresh simulation differs");
    // Moved pivot is honoured exactly.
    assert!((sim2.outputs().pos_a[2] - 1e-3).abs() < 1e-12);
    // Bad steps: error, state unchanged.
    let before = sim2.state();
    for h in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        let e = sim2.advance(h).err().unwrap().to_string();
        assert!(e.contains("h ="), "{e}");
        assert!(sim2.state() == before);
    }
    // Non-convergence (one Newton iteration allowed): rejected, state unchanged.
    let mut s = small();
    s.integrator.newton.max_iterations = 1;
    let mut sim3 = Simulation::from_scene(&s, Path::new(".")).unwrap();
    let before = sim3.state();
    let e = sim3.advance(0.01).err().unwrap().to_string();
    assert!(e.contains("rejected"), "{e}");
    assert!(sim3.state() == before);
    // Corrupt states are refused.
    let mut bad = before.clone();
    bad.state.q.pop();
    assert!(
        sim3.set_state(&bad)
            .err()
            .unwrap()
            .to_string()
            .contains("entries")
    );
    let mut bad = before.clone();
    bad.state.v[3] = f64::NAN;
    assert!(
        sim3.set_state(&bad)
            .err()
            .unwrap()
            .to_string()
            .contains("not finite")
    );
}

#[test]
fn bad_scenes_are_named() {
    let err = |f: &dyn Fn(&mut DynamicScene)| {
        let mut s = small();
        f(&mut s);
        match s.validate() {
            Err(e) => e.to_string(),
            Ok(()) => Simulation::from_scene(&s, Path::new("."))
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default(),
        }
    };
    let e = err(&|s| s.integrator.rho_inf = 1.5);
    assert!(e.contains("rho_inf"), "{e}");
    let e = err(&|s| s.integrator.step = 0.0);
    assert!(e.contains("integrator.step"), "{e}");
    let e = err(&|s| {
        if let rkdms::scene::dynamic::JointSpec::Bodies { a, .. } = &mut s.joints[1] {
            a.at = rkdms::scene::dynamic::Param::Fraction([1.5, 0.2]);
        }
    });
    assert!(e.contains("outside") && e.contains("joints[1]"), "{e}");
    let e = err(&|s| {
        let j = s.joints[0].clone();
        s.joints.push(j);
    });
    assert!(e.contains("over-constrain"), "{e}");
    let e = err(&|s| s.points.remove("D").map(|_| ()).unwrap());
    assert!(e.contains("\"D\""), "{e}");
    for (o, key) in [
        (
            Overrides {
                young: Some(-1.0),
                ..Default::default()
            },
            "young",
        ),
        (
            Overrides {
                poisson: Some(0.5),
                ..Default::default()
            },
            "poisson",
        ),
        (
            Overrides {
                rho_inf: Some(-0.1),
                ..Default::default()
            },
            "rho_inf",
        ),
        (
            Overrides {
                max_step: Some(0.0),
                ..Default::default()
            },
            "max_step",
        ),
        (
            Overrides {
                mesh_level: Some(0),
                ..Default::default()
            },
            "mesh_level",
        ),
        (
            Overrides {
                mesh_level: Some(65),
                ..Default::default()
            },
            "mesh_level",
        ),
        (
            Overrides {
                density: Some(f64::NAN),
                ..Default::default()
            },
            "density",
        ),
    ] {
        let mut s = small();
        let e = s.apply(&o).err().unwrap().to_string();
        assert!(e.contains(key), "{e}");
    }
    let e = rkdms::scene::parse(r#"{"analysis": "dynamic", "bodies": [], "points": {}, "integrator": {"step": 0.1, "t_end": 1.0, "bogus": 1}}"#, "x.json").err().unwrap().to_string();
    assert!(e.contains("bogus") && e.contains("x.json:1:"), "{e}");
}

/// The radius override rescales the octant, its parametric mesh and the placement together:
/// the pendulum keeps its shape (corner plane z = 0, joints satisfied).
#[test]
fn radius_override_keeps_the_assembly_consistent() {
    let s = with(Overrides {
        radius: Some(0.25),
        ..Default::default()
    });
    let mut sim = Simulation::from_scene(&s, Path::new(".")).unwrap();
    let o = sim.outputs();
    let side = 0.25 * 2f64.sqrt();
    let bd = ((o.pos_b[0] - o.pos_d[0]).powi(2) + (o.pos_b[1] - o.pos_d[1]).powi(2)).sqrt();
    assert!((bd - side).abs() < 5e-3 * side, "{bd} vs {side}");
    assert!(sim.initial_projection < 1e-3 * side);
    sim.advance(0.004).unwrap();
    assert!(sim.outputs().constraint_violation <= 1e-10);
}

/// The paper's multiplier form and the exact elimination of the joints give the same motion
/// (within the Newton tolerance) and the same joint reactions (post-computed for elimination).
#[test]
fn multiplier_and_elimination_forms_agree() {
    forms_agree(rkdms::integrator::Scheme::GeneralizedAlpha);
    forms_agree(rkdms::integrator::Scheme::EnergyConserving);
}

fn forms_agree(scheme: rkdms::integrator::Scheme) {
    use rkdms::dynamics::eliminated::Eliminated;
    use rkdms::integrator::{DynamicSystem, GenAlpha};
    let mut tight = small();
    tight.integrator.newton.rtol = 1e-10;
    tight.integrator.newton.atol = 1e-12;
    tight.integrator.scheme = scheme;
    let small = || tight.clone();
    let mut sim = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    let h = 0.002;
    for _ in 0..10 {
        sim.advance(h).unwrap();
    }
    let zd = sim.outputs().pos_d;
    let lam = sim.raw_state().lambda.clone();
    let sim2 = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    let pd = sim2.named[3].clone();
    let (mb, st0, integ) = sim2.into_parts();
    let mut el = Eliminated::new(mb).unwrap();
    let mut ga = GenAlpha::new(integ.params, integ.newton)
        .unwrap()
        .with_scheme(scheme);
    let u0 = el.reduce_state(&st0.q);
    assert_eq!(el.num_dofs(), st0.q.len() - 9);
    let n = el.num_dofs();
    let mut st = ga.initialize(&mut el, 0.0, u0, vec![0.0; n]).unwrap();
    for _ in 0..10 {
        st = ga.step(&mut el, &st, h).unwrap().0;
    }
    let q = el.elim.expand(&st.q);
    let z2 = el.mb.point_position(&pd, &q);
    for c in 0..3 {
        assert!((z2[c] - zd[c]).abs() < 1e-7, "{z2:?} vs {zd:?}");
    }
    let v = el.elim.expand_homogeneous(&st.v);
    let a = el.elim.expand_homogeneous(&st.qdd);
    let l2 = el.reactions(st.t, &q, &v, &a).unwrap();
    let scale = lam.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // The reactions from q'' at t_{n+1} are generalized-α's multipliers; the energy-conserving
    // scheme's λ is the mean over the step (its z_D agrees above).
    if scheme == rkdms::integrator::Scheme::GeneralizedAlpha {
        for (x, y) in l2.iter().zip(&lam) {
            assert!((x - y).abs() < 1e-4 * scale, "{l2:?} vs {lam:?}");
        }
    }
}

#[test]
fn simulation_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Simulation>();
    assert_send::<SimState>();
}

/// Adaptive internal steps through the Simulation API: the end time is hit exactly and the
/// joints hold; with a tolerance that the maximum step (2 ms) already meets the controller takes
/// maximum steps, and with a tight one it refines and lands closer to a fine fixed-step run.
#[test]
fn adaptive_advance_hits_the_end_time() {
    let small = || {
        let mut s = small();
        s.integrator.scheme = rkdms::integrator::Scheme::GeneralizedAlpha;
        s
    };
    let adaptive = |rtol: f64| {
        let mut s = small();
        s.integrator.adaptive = Some(rkdms::integrator::Adaptive {
            atol: 0.1 * rtol,
            rtol,
            h_min: 1e-9,
            estimate: Default::default(),
            h_floor: None,
        });
        s.integrator.newton.rtol = 1e-10;
        s.integrator.newton.atol = 1e-12;
        Simulation::from_scene(&s, Path::new(".")).unwrap()
    };
    let mut sim = adaptive(1e-4);
    let st = sim.advance(0.013).unwrap();
    // Measured: 7 steps = ceil(0.013 / 0.002), the step limit (the last one split to land).
    assert_eq!(st.steps, 7, "{st:?}");
    assert_eq!(sim.time(), 0.013);
    sim.advance(0.007).unwrap();
    assert_eq!(sim.time(), 0.013 + 0.007);
    assert!(sim.outputs().constraint_violation <= 1e-10);
    // Accuracy over 0.05 s against fixed steps of 0.1 ms (their own error is ~(0.1/2)² of the
    // 2 ms one, ~1e-8 m).
    let mut fine = small();
    fine.integrator.step = 1e-4;
    fine.integrator.newton.rtol = 1e-10;
    fine.integrator.newton.atol = 1e-12;
    let mut reference = Simulation::from_scene(&fine, Path::new(".")).unwrap();
    reference.advance(0.05).unwrap();
    let d_ref = reference.outputs().pos_d;
    let run = |rtol: f64| {
        let mut sim = adaptive(rtol);
        let st = sim.advance(0.05).unwrap();
        assert_eq!(sim.time(), 0.05);
        let d = sim.outputs().pos_d;
        let err = (0..3).map(|c| (d[c] - d_ref[c]).abs()).fold(0.0, f64::max);
        (st.steps, err)
    };
    let (n_loose, e_loose) = run(1e-4);
    let (n_tight, e_tight) = run(1e-7);
    println!(
        "rtol 1e-4: {n_loose} steps, |Δx_D| {e_loose:.2e} m; rtol 1e-7: {n_tight} steps, {e_tight:.2e} m"
    );
    // Measured: 25 steps (the 2 ms limit), 2.8e-6 m; 75 steps, 1.0e-6 m. Bounds: 25 exactly,
    // more than 50, and the tight error below half the loose one (measured ratio 0.36).
    assert_eq!(n_loose, 25);
    assert!(n_tight > 50, "{n_tight}");
    assert!(e_tight < 0.5 * e_loose, "{e_tight} vs {e_loose}");
}

/// The rigid reference on its own: from rest, RK4 keeps T + V and the vertical angular
/// momentum about A (gravity exerts no torque about the vertical through A) to round-off level,
/// z_D(1 s) converges at fourth order, and the point velocities it reports are the time
/// derivatives of its point positions (so T is the kinetic energy of the actual motion).
#[test]
fn rigid_double_pendulum_conserves_energy_and_converges_at_fourth_order() {
    use nalgebra::Vector3;
    use rkdms::dynamics::rigid::{RigidPendulum, RigidState};
    let (p, d0) = RigidPendulum::octant_double_pendulum(0.5, 78.1, 9.81);
    let mgr = (p.body1.mass + p.hinge.unwrap().body.mass) * 9.81 * 0.5;
    let s0 = RigidState::rest(0.0);
    let e0 = p.energy(&s0);
    let mut z = Vec::new();
    for h in [4e-4, 2e-4, 1e-4] {
        let mut s = s0;
        let (mut de, mut lz, mut tmax) = (0.0f64, 0.0f64, 0.0f64);
        for i in 1..=100 {
            s = p.advance(&s, i as f64 * 0.01, h);
            de = de.max((p.energy(&s) - e0).abs() / mgr);
            lz = lz.max(p.angular_momentum(&s)[2].abs());
            tmax = tmax.max(p.kinetic(&s) / mgr);
        }
        println!(
            "h = {h}: max |ΔE|/(mgR) {de:.3e}, max |L_z| {lz:.3e}, z_D(1) {}",
            p.point_position(&s, 2, d0)[2]
        );
        // The motion is not trivial: the pendulum swings through most of its potential.
        assert!(tmax > 0.5, "{tmax}");
        assert!(de < 1e-10, "h = {h}: energy error {de:.3e}");
        assert!(lz < 1e-10, "h = {h}: L_z {lz:.3e}");
        z.push(p.point_position(&s, 2, d0)[2]);
    }
    let ratio = (z[0] - z[1]) / (z[1] - z[2]);
    println!("z_D(1 s) successive-difference ratio {ratio:.2}");
    assert!((ratio - 16.0).abs() < 2.0, "{ratio}");
    // Velocities against central differences of positions along the trajectory.
    let (t, dt) = (0.7, 1e-4);
    let s = p.advance(&s0, t, 1e-4);
    let fwd = p.advance(&s, t + dt, dt);
    let bwd = p.advance(&s0, t - dt, 1e-4);
    for (body, x0) in [(1, Vector3::new(0.3, 0.1, -0.1)), (2, d0)] {
        let fd = (p.point_position(&fwd, body, x0) - p.point_position(&bwd, body, x0)) / (2.0 * dt);
        let v = p.point_velocity(&s, body, x0);
        assert!(
            (fd - v).norm() < 1e-6 * v.norm().max(1.0),
            "body {body}: {fd} vs {v}"
        );
    }
}

/// One octant hung from its sphere centre (the pivot on the symmetry axis, centroid below it at
/// d = R√3/2): small swings about a horizontal axis have the compound-pendulum period
/// 2π √(I_⊥ / (m g d)) with I_⊥ = m R² (2/3 + 2/(3π)) (benchmarks §5 inertia about the centre).
#[test]
fn rigid_octant_small_swings_have_the_compound_pendulum_period() {
    use nalgebra::{Rotation3, Vector3, Vector4};
    use rkdms::dynamics::rigid::{RigidBody, RigidPendulum, RigidState};
    use std::f64::consts::PI;
    let (r, g) = (0.5, 9.81);
    let axis = Vector3::new(1.0, 1.0, 1.0).normalize();
    let rot = Rotation3::rotation_between(&axis, &-Vector3::z())
        .unwrap()
        .into_inner();
    let body = RigidBody::octant(r, 78.1, rot, Vector3::zeros());
    let p = RigidPendulum {
        pivot: Vector3::zeros(),
        body1: body,
        hinge: None,
        gravity: Vector3::new(0.0, 0.0, -g),
    };
    let d = r * 3f64.sqrt() / 2.0;
    let i_perp = body.mass * r * r * (2.0 / 3.0 + 2.0 / (3.0 * PI));
    let period = 2.0 * PI * (i_perp / (body.mass * g * d)).sqrt();
    let th0: f64 = 1e-3;
    let mut s = RigidState {
        quat: Vector4::new((th0 / 2.0).cos(), (th0 / 2.0).sin(), 0.0, 0.0),
        ..RigidState::rest(0.0)
    };
    // Upward zero crossings of the centroid's y (rotation about x swings it in the y-z plane).
    let y = |s: &RigidState| p.point_position(s, 1, body.centroid)[1];
    let h = 1e-3;
    let mut crossings = Vec::new();
    let mut prev = (s.t, y(&s));
    while crossings.len() < 4 {
        s = p.step(&s, h);
        let cur = (s.t, y(&s));
        if prev.1 < 0.0 && cur.1 >= 0.0 {
            crossings.push(prev.0 + (cur.0 - prev.0) * prev.1 / (prev.1 - cur.1));
        }
        prev = cur;
    }
    let measured = (crossings[3] - crossings[0]) / 3.0;
    println!("period {measured:.9} s, closed form {period:.9} s");
    // Finite amplitude lengthens it by θ₀²/16 ≈ 6e-8.
    assert!(
        (measured / period - 1.0).abs() < 2e-7,
        "{measured} vs {period}"
    );
    // The equilibrium used by the closed form: centroid straight below the pivot at d.
    assert!((p.body1.centroid - Vector3::new(0.0, 0.0, -d)).norm() < 1e-14);
}

/// Stiff limit: with E × 1e4 (n = 2, h = 2 ms, ρ∞ = 0.5 to damp the stiff modes, 1 s) the
/// shells move as the rigid double pendulum of `rkdms::dynamics::rigid`. Measured (this test,
/// `--nocapture`): max_t |z_D,flex − z_D,rigid| = 4.9e-3 m against the closed-form octants,
/// 5.9e-4 m against a rigid model of the discrete bodies (mass, centroid, inertia from their
/// mass matrices, joints at their discrete corners); the two rigid models differ by 4.9e-3 m.
/// So the budget is the mesh error (n = 2: mass properties off by ≤ 1.2e-3 relative, discrete
/// corners 1.75e-3 m below the exact plane, z_D(0) = −3.5e-3 m) plus the residual flexibility,
/// the elastic sag ≈ 2 U_max/(m g) = 5.2e-4 m for U_max = 5.2e-4 m g R. Tolerances with a margin
/// of about 2: 1e-2 m (closed form), 8e-3 m (rigid vs rigid), 1.5e-3 m (flex vs discrete rigid).
/// The comparison fails for a wrong model: against the rigid pendulum under 2g, or with the
/// joint at C dropped from the shells, the differences are ≥ 10× these tolerances.
#[test]
fn stiff_shells_follow_the_rigid_double_pendulum() {
    use rkdms::dynamics::rigid::{RigidPendulum, RigidState};
    use rkdms::study::dynamics::stiff_limit;
    let (n, scale, h, rho, t_end) = (2, 1e4, 0.002, 0.5, 1.0);
    let r = stiff_limit(&scene(), Path::new("."), n, scale, h, rho, t_end, 0.01).unwrap();
    println!(
        "max |dz|: closed form {:.3e}, discrete {:.3e}, rigid models {:.3e} m; max U {:.3e} m g R; {:.1} s",
        r.max_dz_closed_form, r.max_dz_discrete, r.max_dz_rigid_models, r.max_strain_rel, r.wall_s
    );
    // The motion is large: D falls by more than a metre.
    let zmin = r.z_d.iter().map(|x| x.2).fold(f64::INFINITY, f64::min);
    assert!(zmin < -1.0, "{zmin}");
    assert!(r.max_dz_closed_form < 1e-2, "{}", r.max_dz_closed_form);
    assert!(r.max_dz_rigid_models < 8e-3, "{}", r.max_dz_rigid_models);
    assert!(r.max_dz_discrete < 1.5e-3, "{}", r.max_dz_discrete);
    // Wrong physics is caught: the same shells against the rigid pendulum under 2g.
    let (p2, d0) = RigidPendulum::octant_double_pendulum(0.5, 78.1, 2.0 * 9.81);
    let mut s = RigidState::rest(0.0);
    let mut dz2: f64 = 0.0;
    for &(t, zf, ..) in &r.z_d {
        s = p2.advance(&s, t, 1e-4);
        dz2 = dz2.max((zf - p2.point_position(&s, 2, d0)[2]).abs());
    }
    // A missing joint at C is caught (0.5 s is enough to see it).
    let mut sc = scene();
    sc.joints.remove(2);
    let rc = stiff_limit(&sc, Path::new("."), n, scale, h, rho, 0.5, 0.01).unwrap();
    println!(
        "negative controls: 2g {dz2:.3e} m, no joint at C {:.3e} m",
        rc.max_dz_closed_form
    );
    assert!(
        dz2 > 0.1 && rc.max_dz_closed_form > 0.1,
        "{dz2} {}",
        rc.max_dz_closed_form
    );
}

/// Mass, first and second moments of a discrete body by direct quadrature of ρh, ρh x and
/// ρh x xᵀ over the discrete surface x(ξ) = Σ N_a(ξ) x_a with area element |x,ξ × x,η|
/// (no mass matrix involved). Returns (m, ∫x, ∫x xᵀ) times ρh.
fn direct_moments(
    tab: &rkdms::basis::table::BasisTable,
    x0: &[[f64; 3]],
    rho_h: f64,
) -> (f64, [f64; 3], [[f64; 3]; 3]) {
    let (mut m, mut s1, mut s2) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
    for q in 0..tab.qp_w.len() {
        let (mut x, mut a1, mut a2) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for e in tab.functions_at(q) {
            let p = x0[tab.node[e] as usize];
            for c in 0..3 {
                x[c] += tab.value[e] * p[c];
                a1[c] += tab.grad[e][0] * p[c];
                a2[c] += tab.grad[e][1] * p[c];
            }
        }
        let nrm = [
            a1[1] * a2[2] - a1[2] * a2[1],
            a1[2] * a2[0] - a1[0] * a2[2],
            a1[0] * a2[1] - a1[1] * a2[0],
        ];
        let w = rho_h * tab.qp_w[q] * (nrm[0].powi(2) + nrm[1].powi(2) + nrm[2].powi(2)).sqrt();
        m += w;
        for i in 0..3 {
            s1[i] += w * x[i];
            for j in 0..3 {
                s2[i][j] += w * x[i] * x[j];
            }
        }
    }
    (m, s1, s2)
}

/// The assembled mass matrix holds exactly the mass properties of the discrete surface: 1ᵀM1,
/// 1ᵀM x_i and x_iᵀ M x_j (through `MassMatrix::properties`) equal the direct quadrature of ρh,
/// ρh x, ρh x xᵀ on it, with the same rule to round-off (the basis is a partition of unity) and
/// with an independent higher rule to 1e-12 when M is assembled on a high rule (the area element
/// is not polynomial, so each rule has its own, exponentially small, quadrature error).
#[test]
fn mass_matrix_moments_equal_direct_quadrature_of_the_discrete_surface() {
    use rkdms::quadrature::Rule;
    let rho_h = 78.1;
    let mut s = with(Overrides {
        mesh_level: Some(4),
        ..Default::default()
    });
    s.bodies.truncate(1);
    s.bodies[0].placement = None;
    s.bodies[0].basis.quadrature = None;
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
    let x0 = &body.model.x0;
    let props = |deg: usize| {
        let tab = body.basis.table(&Rule::Cells { degree: deg }).unwrap();
        let mm = rkdms::dynamics::mass::MassMatrix::new(&body.model, &tab, rho_h).unwrap();
        (mm.properties(x0), direct_moments(&tab, x0, rho_h))
    };
    // Relative difference of (mass, centroid, inertia about the origin) against direct moments.
    let diff = |p: &rkdms::dynamics::mass::MassProperties, d: &(f64, [f64; 3], [[f64; 3]; 3])| {
        let (m, s1, s2) = d;
        let tr = s2[0][0] + s2[1][1] + s2[2][2];
        let mut e: f64 = (p.mass - m).abs() / m;
        for i in 0..3 {
            e = e.max((p.centroid[i] - s1[i] / m).abs() / (s1[i] / m).abs());
            for (j, &sij) in s2[i].iter().enumerate() {
                let want = if i == j { tr } else { 0.0 } - sij;
                e = e.max((p.inertia[i][j] - want).abs() / tr);
            }
        }
        e
    };
    // The node-level product M x equals the 3 × 3-block product on the pattern.
    {
        let tab = body.basis.table(&Rule::Cells { degree: 4 }).unwrap();
        let mm = rkdms::dynamics::mass::MassMatrix::new(&body.model, &tab, rho_h).unwrap();
        let n = body.model.num_dofs();
        let x: Vec<f64> = (0..n)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) / 17.0)
            .collect();
        let (mut y, mut yb) = (vec![1.0; n], vec![2.0; n]);
        mm.apply(&x, &mut y);
        mm.apply_blocks(&x, &mut yb);
        let scale = yb.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let err = y
            .iter()
            .zip(&yb)
            .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()));
        assert!(
            err <= 1e-14 * scale,
            "node vs block product: {err:e} of {scale:e}"
        );
    }
    let (p4, d4) = props(4);
    let (p12, d12) = props(12);
    let (_, d16) = props(16);
    let same4 = diff(&p4, &d4);
    let same12 = diff(&p12, &d12);
    let indep = diff(&p12, &d16);
    let rule4 = diff(&p4, &d16);
    println!(
        "same rule: {same4:.2e} (cells-deg4), {same12:.2e} (cells-deg12); M on cells-deg12 vs direct cells-deg16: {indep:.2e}; M on cells-deg4 (default) vs cells-deg16: {rule4:.2e}"
    );
    assert!(same4 < 1e-13 && same12 < 1e-13, "{same4} {same12}");
    assert!(indep < 1e-12, "{indep}");
    // The default rule's own quadrature error (measured 2.3e-10) is far below the geometry
    // error of the discrete octant (8e-5 at n = 4).
    assert!(rule4 < 1e-9, "{rule4}");
}

/// Runs `s` to `t_end` in 10 ms advances; returns (max |E − E0| / (m g R), z_D(t) samples, Newton
/// iterations, max |Φ|).
fn energy_run(s: &DynamicScene, t_end: f64) -> (f64, Vec<f64>, usize, f64) {
    let mut sim = Simulation::from_scene(s, Path::new(".")).unwrap();
    let mgr = sim.mb.total_mass() * s.gravity * 0.5;
    let e0 = sim.outputs().total;
    let (mut drift, mut z, mut it, mut viol) = (0.0f64, Vec::new(), 0, 0.0f64);
    let k = (t_end / 0.01).round() as usize;
    for i in 0..k {
        it += sim
            .advance((i + 1) as f64 * 0.01 - sim.time())
            .unwrap()
            .newton_iterations;
        let o = sim.outputs();
        drift = drift.max((o.total - e0).abs() / mgr);
        viol = viol.max(o.constraint_violation);
        z.push(o.pos_d[2]);
    }
    (drift, z, it, viol)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The discrete-gradient scheme keeps T + U + V to the Newton tolerance where generalized-α
/// (ρ∞ = 1, the same 2 ms steps) drifts, follows the same trajectory to the time error of the
/// step, and keeps the joints.
#[test]
fn energy_conserving_scheme_keeps_the_energy() {
    use rkdms::integrator::Scheme;
    let t_end = 0.4;
    let mut em = small();
    em.integrator.scheme = Scheme::EnergyConserving;
    let mut ga = small();
    ga.integrator.scheme = Scheme::GeneralizedAlpha;
    ga.integrator.rho_inf = 1.0;
    let mut fine = ga.clone();
    fine.integrator.step = 2.5e-4;
    let (d_em, z_em, it_em, v_em) = energy_run(&em, t_end);
    let (d_ga, z_ga, it_ga, _) = energy_run(&ga, t_end);
    let (_, z_ref, _, _) = energy_run(&fine, t_end);
    let (e_em, e_ga) = (max_abs_diff(&z_em, &z_ref), max_abs_diff(&z_ga, &z_ref));
    println!(
        "energy-conserving: drift {d_em:.3e}, |z_D − z_ref| {e_em:.3e} m, {it_em} iterations; \
         gen-α ρ∞ = 1: drift {d_ga:.3e}, {e_ga:.3e} m, {it_ga} iterations; max |Φ| {v_em:.1e}"
    );
    assert!(v_em <= 1e-10, "{v_em}");
    // Measured: 8.4e-7 (the Newton tolerance) against 6.3e-5, z_D errors 8.5e-5 and 8.4e-5 m.
    assert!(d_em < 3e-6, "{d_em}");
    assert!(d_em < 0.05 * d_ga, "{d_em} vs {d_ga}");
    assert!(e_em < 2.0 * e_ga.max(1e-5), "{e_em} vs {e_ga}");
}

/// The state-scaled Newton test with the constant-acceleration predictor (the defaults) takes
/// fewer iterations than the per-entry test with q'' = 0 (before issue 13) and stays as close to
/// a tightly converged run at the same step.
#[test]
fn state_scaled_newton_saves_iterations_at_unchanged_answers() {
    use rkdms::integrator::{Predictor, Scheme, ToleranceScale};
    let t_end = 0.4;
    let mut new = small();
    new.integrator.scheme = Scheme::GeneralizedAlpha;
    new.integrator.rho_inf = 0.9;
    let mut old = new.clone();
    old.integrator.newton.predictor = Predictor::ZeroAcceleration;
    old.integrator.newton.scale = ToleranceScale::Component;
    let mut tight = old.clone();
    tight.integrator.newton.rtol = 1e-10;
    tight.integrator.newton.atol = 1e-12;
    tight.integrator.newton.atol_lambda = 1e-9;
    tight.integrator.newton.max_iterations = 30;
    let (_, z_new, it_new, _) = energy_run(&new, t_end);
    let (_, z_old, it_old, _) = energy_run(&old, t_end);
    let (_, z_t, _, _) = energy_run(&tight, t_end);
    let (e_new, e_old) = (max_abs_diff(&z_new, &z_t), max_abs_diff(&z_old, &z_t));
    println!("new: {it_new} iterations, {e_new:.2e} m; old: {it_old} iterations, {e_old:.2e} m");
    // Measured: 598 against 846 iterations; 1.9e-6 m (old 1.6e-7 m) from the tight run.
    assert!(it_new < it_old, "{it_new} vs {it_old}");
    assert!(e_new < 1e-5, "{e_new}");
}

/// The default scene's integrator setting is the one `choose_step_case` picks from the
/// committed `steps` section (rerun `rkdms study dynamics --only steps` and update the scene
/// if this fails).
#[test]
fn the_default_scene_uses_the_chosen_integrator_setting() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rep: rkdms::study::dynamics::StudyReport = serde_json::from_str(
        &std::fs::read_to_string(root.join("docs/study/dynamics.json")).unwrap(),
    )
    .unwrap();
    assert!(!rep.steps.is_empty(), "no steps section in dynamics.json");
    let scene = scene();
    let it = &scene.integrator;
    match rkdms::study::dynamics::choose_step_case(&rep.steps) {
        Some(c) => {
            if c.case.scheme == rkdms::integrator::Scheme::GeneralizedAlpha {
                assert_eq!(it.rho_inf, c.case.rho_inf, "{}", c.case.label);
            }
            assert_eq!(it.step, c.case.step, "{}", c.case.label);
            assert_eq!(it.adaptive, c.case.adaptive, "{}", c.case.label);
            assert_eq!(it.newton.predictor, c.case.predictor);
            assert_eq!(it.newton.scale, c.case.scale);
            assert_eq!(it.scheme, c.case.scheme);
        }
        None => {
            // Nothing passes: the scene keeps the setting of the first default-Newton case.
            let c = rep
                .steps
                .iter()
                .find(|r| {
                    !r.reference && r.case.predictor == rkdms::integrator::Predictor::default()
                })
                .unwrap();
            assert_eq!((it.rho_inf, it.step), (c.case.rho_inf, c.case.step));
        }
    }
}

/// Adaptive energy-conserving steps with the error measured on the observed points (centres of
/// mass, joints, D; issue 13 item 3): the observed centres are the bodies' centroids, the
/// energy stays conserved, the joints hold, the tolerance controls the error against a fine
/// fixed-step run (tighter: smaller error, more residuals), and the loose tolerance evaluates
/// fewer residuals than fixed 2 ms steps.
#[test]
fn adaptive_energy_steps_on_observed_points() {
    use rkdms::integrator::{Adaptive, DynamicSystem, ErrorEstimate, Observation, Scheme};
    let t_end: f64 = 0.4;
    let sim = Simulation::from_scene(&small(), Path::new(".")).unwrap();
    let q0 = sim.mb.initial_positions();
    let mut y = Vec::new();
    assert!(sim.mb.observe(Observation::Centers, &q0, &mut y));
    assert_eq!(y.len(), 6);
    for (k, b) in sim.mb.bodies.iter().enumerate() {
        let c = b.mass.properties(&b.body.model.x0).centroid;
        for i in 0..3 {
            assert!((y[3 * k + i] - c[i]).abs() < 1e-12, "{y:?} {c:?}");
        }
    }
    assert!(sim.mb.observe(Observation::Points, &q0, &mut y));
    assert_eq!(y.len(), 6 + 3 * 3 + 3);
    let adaptive = |tol: f64| {
        let mut s = small();
        s.integrator.scheme = Scheme::EnergyConserving;
        s.integrator.step = 0.004;
        s.integrator.adaptive = Some(Adaptive {
            atol: tol,
            rtol: tol,
            h_min: 5e-5,
            estimate: ErrorEstimate::Points,
            h_floor: None,
        });
        s
    };
    let mut fixed = small();
    fixed.integrator.scheme = Scheme::EnergyConserving;
    let mut fine = fixed.clone();
    fine.integrator.step = 2.5e-4;
    // As energy_run, also counting the model's residual evaluations.
    let residual_run = |s: &DynamicScene| {
        let mut sim = Simulation::from_scene(s, Path::new(".")).unwrap();
        let mgr = sim.mb.total_mass() * s.gravity * 0.5;
        let e0 = sim.outputs().total;
        let r0 = sim.mb.times.residuals;
        let (mut drift, mut z, mut viol) = (0.0f64, Vec::new(), 0.0f64);
        for i in 0..(t_end / 0.01).round() as usize {
            sim.advance((i + 1) as f64 * 0.01 - sim.time()).unwrap();
            let o = sim.outputs();
            drift = drift.max((o.total - e0).abs() / mgr);
            viol = viol.max(o.constraint_violation);
            z.push(o.pos_d[2]);
        }
        (drift, z, viol, sim.mb.times.residuals - r0)
    };
    let (_, z_ref, _, _) = residual_run(&fine);
    let (_, z_fix, _, n_fix) = residual_run(&fixed);
    let (d_lo, z_lo, v_lo, n_lo) = residual_run(&adaptive(1e-5));
    let (d_hi, z_hi, v_hi, n_hi) = residual_run(&adaptive(1e-7));
    let (e_fix, e_lo, e_hi) = (
        max_abs_diff(&z_fix, &z_ref),
        max_abs_diff(&z_lo, &z_ref),
        max_abs_diff(&z_hi, &z_ref),
    );
    println!(
        "fixed 2 ms: {n_fix} residuals, {e_fix:.2e} m; adaptive tol 1e-5: {n_lo} residuals, \
         {e_lo:.2e} m, drift {d_lo:.1e}; tol 1e-7: {n_hi} residuals, {e_hi:.2e} m, drift {d_hi:.1e}"
    );
    // Measured (n = 2, 0.4 s): fixed 2 ms 790 residuals, 8.6e-5 m; tol 1e-5 436, 2.7e-4 m, drift
    // 3.9e-7; tol 1e-7 1371, 2.2e-5 m, drift 1.1e-7. The loose tolerance is not more accurate than
    // fixed 2 ms, so only the order of work and error is asserted, not a saving at equal error.
    assert!(v_lo.max(v_hi) <= 1e-10);
    assert!(d_lo.max(d_hi) < 3e-5, "{d_lo} {d_hi}");
    assert!(e_hi < e_lo, "{e_hi} vs {e_lo}");
    assert!(n_hi > n_lo, "{n_hi} vs {n_lo}");
    assert!(n_lo < n_fix, "{n_lo} vs {n_fix}");
}
