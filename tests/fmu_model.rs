//! The model behind the FMU as the FMI layer drives it: scene values read back (the declared
//! start values), the initial pivot, inputs that move over a step, and tiny internal steps.

use rkdms::dynamics::inputs::{InputSignal, StepInputs};
use rkdms::dynamics::simulation::Simulation;
use rkdms::fmi::model::scene_defaults;
use rkdms::scene::dynamic::{DynamicScene, Overrides};
use std::path::Path;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/double_pendulum.json");

fn scene() -> DynamicScene {
    let text = std::fs::read_to_string(SCENE).unwrap();
    match rkdms::scene::parse(&text, SCENE).unwrap() {
        rkdms::scene::Scene::Dynamic(s) => s,
        _ => panic!("not a dynamic scene"),
    }
}

fn sim(o: &Overrides) -> Simulation {
    let mut s = scene();
    s.apply(o).unwrap();
    Simulation::from_scene(&s, Path::new(SCENE).parent().unwrap()).unwrap()
}

#[test]
fn scene_values_read_back_and_applying_them_changes_nothing() {
    let s = scene();
    let p = s.parameters();
    assert_eq!(p.mesh_level, Some(4));
    assert_eq!(p.max_step, Some(1e-3));
    assert_eq!(p.tolerance, Some(1e-6), "the NewtonOptions default rtol");
    assert_eq!(p.radius, Some(0.5));
    assert_eq!(p.pivot, Some([0.0; 3]));
    assert!(p.young.is_some() && p.thickness.is_some() && p.density.is_some());
    assert_eq!(scene_defaults(Path::new(SCENE)).unwrap(), p);
    let mut t = scene();
    t.apply(&p).unwrap();
    assert_eq!(
        serde_json::to_string(&t).unwrap(),
        serde_json::to_string(&s).unwrap()
    );
    // Bodies that disagree have no single value.
    let mut u = scene();
    u.bodies[1].material.thickness = 0.02;
    assert_eq!(u.parameters().thickness, None);
    assert_eq!(u.parameters().young, p.young);
}

#[test]
fn a_moved_initial_pivot_translates_the_whole_motion() {
    let d = [0.3, -1.2, 2.5];
    let mut a = sim(&Overrides {
        mesh_level: Some(1),
        ..Default::default()
    });
    let mut b = sim(&Overrides {
        mesh_level: Some(1),
        pivot: Some(d),
        ..Default::default()
    });
    assert_eq!(b.pivot_position(), d);
    for _ in 0..5 {
        a.advance(0.01).unwrap();
        b.advance(0.01).unwrap();
    }
    let (oa, ob) = (a.outputs(), b.outputs());
    for (k, dk) in d.iter().enumerate() {
        // Translation invariance up to the round-off of coordinates of size ~2.5 m.
        assert!((ob.pos_d[k] - oa.pos_d[k] - dk).abs() < 1e-12, "{k}");
        assert!((ob.vel_d[k] - oa.vel_d[k]).abs() < 1e-9, "{k}");
    }
    assert!(ob.constraint_violation < 1e-12);
    // A scene without an explicit pivot cannot be moved: the error says what to add.
    let mut s = scene();
    if let rkdms::scene::dynamic::JointSpec::Ground { position, .. } = &mut s.joints[0] {
        *position = None;
    }
    let e = s
        .apply(&Overrides {
            pivot: Some(d),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("explicit position"), "{e}");
}

#[test]
fn the_pivot_follows_its_trajectory_and_a_failed_step_keeps_the_inputs() {
    let mut s = sim(&Overrides {
        mesh_level: Some(1),
        ..Default::default()
    });
    s.advance(0.01).unwrap();
    // Ramp to 2 mm with a velocity of 0.1 m/s: the end is value + u' h.
    let inp = StepInputs {
        pivot: Some(InputSignal {
            value: [2e-3, 0.0, 0.0],
            derivatives: vec![[0.1, 0.0, 0.0]],
        }),
        force_d: Some(InputSignal::held([0.0, 0.0, -50.0])),
    };
    s.advance_with(0.01, &inp).unwrap();
    assert_eq!(s.pivot_position(), [2e-3 + 0.1 * 0.01, 0.0, 0.0]);
    assert_eq!(s.force_d(), [0.0, 0.0, -50.0]);
    let o = s.outputs();
    assert!((o.pos_a[0] - (2e-3 + 1e-3)).abs() < 1e-15);
    assert!(o.constraint_violation < 1e-12);
    // A step that cannot converge leaves state and inputs as they were.
    let before = s.state();
    let huge = StepInputs {
        pivot: Some(InputSignal::held([5e-3, 0.0, 0.0])),
        force_d: Some(InputSignal::held([1e300, 0.0, 0.0])),
    };
    assert!(s.advance_with(0.01, &huge).is_err());
    assert_eq!(s.state(), before);
    // Non-finite inputs are refused before anything moves.
    let nan = StepInputs {
        pivot: None,
        force_d: Some(InputSignal::held([f64::NAN, 0.0, 0.0])),
    };
    let e = s.advance_with(0.01, &nan).unwrap_err().to_string();
    assert!(e.contains("force input at D"), "{e}");
    assert_eq!(s.state(), before);
}

#[test]
fn tiny_internal_steps_converge_and_agree_with_one_large_step() {
    // Before the multiplier round-off floor, 1e-7 s failed at t = 0 (Newton stagnated on Δλ
    // ~ 1.6e-4 N of round-off against a 1e-6 N tolerance).
    let mut coarse = sim(&Overrides {
        mesh_level: Some(2),
        ..Default::default()
    });
    coarse.advance(1e-5).unwrap();
    for h in [1e-6, 1e-7] {
        let mut fine = sim(&Overrides {
            mesh_level: Some(2),
            max_step: Some(h),
            ..Default::default()
        });
        let st = fine.advance(1e-5).unwrap();
        assert_eq!(st.steps, (1e-5 / h).round() as usize);
        assert!(st.newton_iterations <= 2 * st.steps, "{st:?}");
        let (a, b) = (fine.outputs(), coarse.outputs());
        for k in 0..3 {
            assert!((a.pos_d[k] - b.pos_d[k]).abs() < 1e-13, "{h} {k}");
        }
        // The resolution the floor grants at this step (N), measured on the factorization.
        let res = fine.multiplier_resolution(h);
        assert!(res.iter().all(|r| r.is_finite() && *r > 0.0));
        println!(
            "h = {h:e}: multiplier resolution up to {:.2e} N",
            res.iter().cloned().fold(0.0, f64::max)
        );
    }
}
