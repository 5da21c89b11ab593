//! The FMU's fidelity parameters (issue 16 item 3) through the C ABI: `fidelity` = rigid runs
//! the rigid model of the discrete shells (bitwise what `RigidModel` gives directly), flexible
//! (the default) is the model of before, the chosen model / mesh level / step are readable
//! outputs, bad values fail with messages that name the variable, and `auto` on the stiff
//! pendulum chooses rigid bodies (and restoring its FMU state does not estimate again).

use rkdms::dynamics::fidelity::{RIGID_STEP, RigidModel};
use rkdms::dynamics::rigid::RigidState;
use rkdms::dynamics::simulation::Simulation;
use rkdms::fmi::fmi2::*;
use rkdms::fmi::fmi3::*;
use rkdms::fmi::host::{Host, Host3};
use rkdms::fmi::model::{FidelityRequest, Overrides, build_model, build_model_with};
use rkdms::fmi::types::*;
use rkdms::fmi::types3::*;
use rkdms::fmi::variables::{self, VARIABLES, guid, instantiation_token};
use rkdms::scene::dynamic::DynamicScene;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}
fn res_dir() -> PathBuf {
    root().join("fmu/resources")
}
fn scene_file(name: &str) -> String {
    root().join("scenes").join(name).display().to_string()
}
fn vr(name: &str) -> u32 {
    VARIABLES
        .iter()
        .position(|v| v.name == name)
        .unwrap_or_else(|| panic!("{name}")) as u32
}
fn host3(scene: &str) -> Host3 {
    let mut h = Host3::new(
        "fid",
        &instantiation_token(),
        &format!("{}/", res_dir().display()),
        true,
    )
    .expect("instantiate");
    assert_eq!(h.set_string(vr("scene"), scene), fmi3OK);
    h
}
fn dynamic_scene(path: &str) -> DynamicScene {
    let text = std::fs::read_to_string(path).unwrap();
    match rkdms::scene::parse(&text, path).unwrap() {
        rkdms::scene::Scene::Dynamic(s) => s,
        _ => panic!("not a dynamic scene"),
    }
}
fn chosen(h: &mut Host3) -> (i32, i32, f64, f64) {
    let (s, i) = h.get_i32(&[vr("chosen_model"), vr("chosen_mesh_level")]);
    assert_eq!(s, fmi3OK);
    let (s, r) = h.get_f64(&[vr("chosen_step"), vr("estimated_error")], 2);
    assert_eq!(s, fmi3OK);
    (i[0], i[1], r[0], r[1])
}
fn d_of(h: &mut Host3) -> [f64; 3] {
    let (s, d) = h.get_f64(&[vr("D.x"), vr("D.y"), vr("D.z")], 3);
    assert_eq!(s, fmi3OK);
    [d[0], d[1], d[2]]
}

#[test]
fn rigid_runs_the_rigid_model_of_the_discrete_shells() {
    let scene = scene_file("double_pendulum.json");
    let mut h = host3(&scene);
    assert_eq!(
        h.set_i32(&[vr("mesh_level"), vr("fidelity")], &[2, 1]),
        fmi3OK
    );
    assert_eq!(h.initialize(0.0, None), fmi3OK, "{}", h.log_text());
    assert_eq!(chosen(&mut h), (1, 0, RIGID_STEP, -1.0));

    // The same model built directly: mass properties of the n = 2 shells.
    let mut d = dynamic_scene(&scene);
    d.apply(&Overrides {
        mesh_level: Some(2),
        ..Default::default()
    })
    .unwrap();
    let sim = Simulation::from_scene(&d, Path::new(&scene).parent().unwrap()).unwrap();
    let m = RigidModel::from_simulation(&sim).unwrap();
    let mut s = RigidState::rest(0.0);
    let e0 = m.pendulum.energy(&s);
    let hstep = 0.01;
    for k in 0..20 {
        let t = k as f64 * hstep;
        assert_eq!(h.do_step(t, hstep).0, fmi3OK, "{}", h.log_text());
        s = m.pendulum.advance(&s, s.t + hstep, RIGID_STEP);
        let want: [f64; 3] = m.position(&s, 3).into();
        assert_eq!(
            d_of(&mut h).map(f64::to_bits),
            want.map(f64::to_bits),
            "step {k}"
        );
    }
    let names = ["U_strain", "E_total", "T_kinetic", "reaction_A.z"];
    let (st, o) = h.get_f64(&names.map(vr), 4);
    assert_eq!(st, fmi3OK);
    assert_eq!(o[0], 0.0, "no strain energy in rigid bodies");
    assert!(
        (o[1] - e0).abs() < 1e-9 * e0.abs().max(1.0),
        "energy {} vs {e0}",
        o[1]
    );
    assert!(o[2] > 0.0, "it swings");
    // The pivot carries about the weight (plus the swing's loads), upwards.
    let mass = m.pendulum.body1.mass + m.pendulum.hinge.unwrap().body.mass;
    let g = -m.pendulum.gravity.z;
    assert!(
        o[3] > 0.1 * mass * g && o[3] < 5.0 * mass * g,
        "R_z = {}",
        o[3]
    );

    // Moving the pivot is beyond the rigid model: the step is discarded and says why.
    assert_eq!(h.set_f64(&[vr("pivot.x")], &[0.05]), fmi3OK);
    assert_eq!(h.do_step(0.2, hstep).0, fmi3Discard);
    assert!(
        h.log_text().contains("the rigid model holds the pivot"),
        "{}",
        h.log_text()
    );
}

#[test]
fn flexible_is_the_default_and_the_model_of_before() {
    let scene = scene_file("double_pendulum.json");
    let o = Overrides {
        mesh_level: Some(1),
        ..Default::default()
    };
    // Before issue 16 item 3 the FMU built exactly `build_model(scene, overrides)`.
    let mut before = build_model(Path::new(&scene), &o).unwrap();
    let mut hosts = [host3(&scene), host3(&scene)];
    assert_eq!(hosts[0].set_i32(&[vr("mesh_level")], &[1]), fmi3OK);
    assert_eq!(
        hosts[1].set_i32(&[vr("mesh_level"), vr("fidelity")], &[1, 0]),
        fmi3OK
    );
    for h in &mut hosts {
        assert_eq!(h.initialize(0.0, None), fmi3OK, "{}", h.log_text());
        let (s, f) = h.get_i32(&[vr("fidelity")]);
        assert_eq!((s, f[0]), (fmi3OK, 0));
        assert_eq!(chosen(h), (0, 1, 1e-3, -1.0));
    }
    for k in 0..3 {
        let t = k as f64 * 0.01;
        before.advance(0.01, &Default::default()).unwrap();
        let want = before.outputs().pos_d.map(f64::to_bits);
        for h in &mut hosts {
            assert_eq!(h.do_step(t, 0.01).0, fmi3OK);
            assert_eq!(d_of(h).map(f64::to_bits), want, "step {k}");
        }
    }
}

#[test]
fn bad_fidelity_values_fail_with_messages() {
    let scene = scene_file("double_pendulum.json");
    let mut h = host3(&scene);
    assert_eq!(h.set_i32(&[vr("fidelity")], &[3]), fmi3Error);
    assert_eq!(h.set_i32(&[vr("fidelity")], &[-1]), fmi3Error);
    let log = h.log_text();
    assert!(
        log.contains(
            "variable fidelity: value 3 is not a fidelity mode (0 = flexible, 1 = rigid, 2 = auto)"
        ),
        "{log}"
    );
    assert!(log.contains("variable fidelity: value -1"), "{log}");
    for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        for name in ["position_tolerance", "horizon"] {
            let mut h = host3(&scene);
            assert_eq!(h.set_f64(&[vr(name)], &[bad]), fmi3Error, "{name} = {bad}");
            assert!(
                // (FMI 3.0 adds the value reference after the name.)
                h.log_text().contains(&format!("variable {name}"))
                    && h.log_text().contains(&format!("value {bad}")),
                "{}",
                h.log_text()
            );
        }
    }
    // FMI 2.0: the same table, the same checks.
    let uri = format!("file://{}", res_dir().display());
    let mut h2 = Host::new("fid2", &guid(), &uri, true).expect("instantiate");
    assert_eq!(h2.set_integer(&[vr("fidelity")], &[7]), fmi2Error);
    assert_eq!(h2.set_real(&[vr("position_tolerance")], &[-2.0]), fmi2Error);
    let log = h2.log_text();
    assert!(log.contains("variable fidelity: value 7"), "{log}");
    assert!(
        log.contains("variable position_tolerance")
            && log.contains("value -2 is out of range (0, inf)"),
        "{log}"
    );
    // Valid values are kept and read back (in initialization mode, where getters may be called;
    // reading parameters does not build the model).
    assert_eq!(
        fmi2SetupExperiment(h2.c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
        fmi2OK
    );
    assert_eq!(fmi2EnterInitializationMode(h2.c), fmi2OK);
    assert_eq!(h2.set_integer(&[vr("fidelity")], &[2]), fmi2OK);
    assert_eq!(h2.set_real(&[vr("position_tolerance")], &[5e-3]), fmi2OK);
    assert_eq!(
        h2.get_real(&[vr("position_tolerance"), vr("horizon")]),
        (fmi2OK, vec![5e-3, 1.0])
    );
    let mut i = [0i32];
    assert_eq!(
        fmi2GetInteger(h2.c, &vr("fidelity"), 1, i.as_mut_ptr()),
        fmi2OK
    );
    assert_eq!(i[0], 2);

    // The plumbing scene has no fidelity choice: ExitInitializationMode says so.
    let mut p = host3(variables::PLUMBING_SCENE);
    assert_eq!(p.set_i32(&[vr("fidelity")], &[1]), fmi3OK);
    assert_eq!(p.initialize(0.0, None), fmi3Error);
    assert!(
        p.log_text().contains("fidelity must be 0 (flexible)"),
        "{}",
        p.log_text()
    );

    // A horizon shorter than the scene's fidelity sample is refused when the model is built.
    let o = Overrides::default();
    let auto = |tol: f64, horizon: f64| FidelityRequest::Auto {
        position_tolerance: tol,
        horizon,
    };
    let e = build_model_with(Path::new(&scene), &o, &auto(1e-2, 1e-3), None)
        .err()
        .expect("horizon below the sample")
        .to_string();
    assert!(e.contains("fidelity.auto.sample"), "{e}");

    // Scene inputs: an unknown mode and a non-positive tolerance name the key.
    let dir = std::env::temp_dir().join(format!("fmufid_scene_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    for (fid, want) in [
        (serde_json::json!("fast"), "unknown variant `fast`"),
        (
            serde_json::json!({"auto": {"position_tolerance": -1.0}}),
            "fidelity.auto.position_tolerance = -1",
        ),
        (
            serde_json::json!({"auto": {"position_tolerance": 1e-2, "levels": []}}),
            "fidelity.auto.levels",
        ),
    ] {
        v["fidelity"] = fid;
        let f = dir.join("bad.json");
        std::fs::write(&f, serde_json::to_string(&v).unwrap()).unwrap();
        let mut h = host3(&f.display().to_string());
        assert_eq!(h.initialize(0.0, None), fmi3Error);
        assert!(h.log_text().contains(want), "{want}: {}", h.log_text());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Measured: chooses rigid (estimate 3.1e-3 m within 5e-3 m); initialization takes 1.6 s at
/// release on one thread (loaded machine); restoring the serialized FMU state rebuilds
/// without estimating (0.44 s: the n = 4 shells the rigid bodies come from).
#[test]
fn auto_on_the_stiff_pendulum_chooses_rigid_and_a_restored_state_keeps_it() {
    let scene = scene_file("pendulum_stiff_auto.json");
    let mut h = host3(&scene);
    assert_eq!(h.set_i32(&[vr("fidelity")], &[2]), fmi3OK);
    assert_eq!(
        h.set_f64(&[vr("position_tolerance"), vr("horizon")], &[5e-3, 1.0]),
        fmi3OK
    );
    let t0 = std::time::Instant::now();
    assert_eq!(h.initialize(0.0, None), fmi3OK, "{}", h.log_text());
    let choosing = t0.elapsed().as_secs_f64();
    let c = chosen(&mut h);
    eprintln!("auto (stiff): {c:?}, initialization {choosing:.2} s");
    assert_eq!((c.0, c.1, c.2), (1, 0, RIGID_STEP), "{}", h.log_text());
    assert!(c.3 > 0.0 && c.3 <= 5e-3, "estimate {}", c.3);
    assert_eq!(h.do_step(0.0, 0.01).0, fmi3OK);

    // Serialize, restore into a fresh instance with the same parameters: same choice, same D,
    // and no estimation (far quicker than the first initialization).
    let mut st: fmi3FMUState = std::ptr::null_mut();
    assert_eq!(fmi3GetFMUState(h.c, &mut st), fmi3OK);
    let mut n = 0usize;
    assert_eq!(fmi3SerializedFMUStateSize(h.c, st, &mut n), fmi3OK);
    let mut bytes = vec![0u8; n];
    assert_eq!(
        fmi3SerializeFMUState(h.c, st, bytes.as_mut_ptr(), n),
        fmi3OK
    );
    assert_eq!(fmi3FreeFMUState(h.c, &mut st), fmi3OK);
    let d1 = d_of(&mut h);

    let mut g = host3(&scene);
    let mut st2: fmi3FMUState = std::ptr::null_mut();
    let t1 = std::time::Instant::now();
    assert_eq!(
        fmi3DeserializeFMUState(g.c, bytes.as_ptr(), n, &mut st2),
        fmi3OK
    );
    assert_eq!(fmi3SetFMUState(g.c, st2), fmi3OK, "{}", g.log_text());
    let restoring = t1.elapsed().as_secs_f64();
    assert_eq!(fmi3FreeFMUState(g.c, &mut st2), fmi3OK);
    eprintln!("restoring {restoring:.3} s");
    assert_eq!(chosen(&mut g), c);
    assert_eq!(d_of(&mut g).map(f64::to_bits), d1.map(f64::to_bits));
    assert!(restoring < choosing, "{restoring} s vs {choosing} s");
}
