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
    assert!((m - 30.670).abs() < 5e-4);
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
    // Energy: T + U + V stays within 1% of m g R after 0.1 s.
    let mgr = sim.mb.total_mass() * 9.81 * 0.5;
    assert!(
        (o.total - o0.total).abs() < 1e-2 * mgr,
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
    use rkdms::dynamics::eliminated::Eliminated;
    use rkdms::integrator::{DynamicSystem, GenAlpha};
    let mut tight = small();
    tight.integrator.newton.rtol = 1e-10;
    tight.integrator.newton.atol = 1e-12;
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
    let mut ga = GenAlpha::new(integ.params, integ.newton).unwrap();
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
    for (x, y) in l2.iter().zip(&lam) {
        assert!((x - y).abs() < 1e-4 * scale, "{l2:?} vs {lam:?}");
    }
}

#[test]
fn simulation_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Simulation>();
    assert_send::<SimState>();
}
