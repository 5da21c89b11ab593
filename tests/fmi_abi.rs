//! The FMU through its C ABI, driven in-process by `rkdms::fmi::host::Host`: agreement with
//! direct calls of the model, bit-for-bit replay, misuse (state machine, value references,
//! NaN/inf, NULL pointers, h <= 0, stop time), bad parameters, scene files and URIs, the
//! discard path, a forced panic (child process), and instances in parallel threads.

use rkdms::fmi::fmi2::*;
use rkdms::fmi::host::Host;
use rkdms::fmi::instance::{Snapshot, deserialize, serialize};
use rkdms::fmi::model::{Overrides, build_model};
use rkdms::fmi::types::*;
use rkdms::fmi::variables::{self, VARIABLES, guid};
use std::path::{Path, PathBuf};

fn res_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fmu/resources")
}
fn uri() -> String {
    format!("file://{}", res_dir().display())
}
fn vr(name: &str) -> u32 {
    VARIABLES
        .iter()
        .position(|v| v.name == name)
        .unwrap_or_else(|| panic!("{name}")) as u32
}
/// An instance of the rigid plumbing model (fast; the shell model has its own tests).
fn host() -> Host {
    let mut h = Host::new("t", &guid(), &uri(), false).expect("instantiate");
    assert_eq!(h.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi2OK);
    h
}
fn outs() -> Vec<u32> {
    [
        "B.x",
        "B.y",
        "B.z",
        "D.x",
        "D.y",
        "D.z",
        "v_D.x",
        "v_D.z",
        "reaction_A.z",
        "T_kinetic",
        "V_gravity",
        "E_total",
        "constraint_violation",
    ]
    .iter()
    .map(|n| vr(n))
    .collect()
}

#[test]
fn fmu_equals_direct_model_bitwise_and_tolerates_jitter() {
    let mut f = host();
    assert_eq!(f.initialize(0.0, Some(1.0)), fmi2OK);
    let mut m = build_model(
        &res_dir().join(variables::PLUMBING_SCENE),
        &Overrides::default(),
    )
    .unwrap();
    for i in 0..20 {
        assert_eq!(f.do_step(i as f64 * 0.05, 0.05), fmi2OK);
        m.advance(0.05, &Default::default()).unwrap();
    }
    let (s, y) = f.get_real(&outs());
    assert_eq!(s, fmi2OK);
    let o = m.outputs();
    let direct = [
        o.pos_b[0],
        o.pos_b[1],
        o.pos_b[2],
        o.pos_d[0],
        o.pos_d[1],
        o.pos_d[2],
        o.vel_d[0],
        o.vel_d[2],
        o.reaction_a[2],
        o.kinetic,
        o.gravity_potential,
        o.total,
        o.constraint_violation,
    ];
    assert_eq!(y, direct, "FMU and direct model differ");

    // Master-style communication points t_n = n * 0.1 (h jitters in the last bits).
    let mut g = host();
    g.initialize(0.0, None);
    let mut m2 = build_model(
        &res_dir().join(variables::PLUMBING_SCENE),
        &Overrides::default(),
    )
    .unwrap();
    for n in 0..10 {
        let (t, t1) = (n as f64 * 0.1, (n + 1) as f64 * 0.1);
        assert_eq!(g.do_step(t, t1 - t), fmi2OK);
        m2.advance(0.1, &Default::default()).unwrap();
    }
    let (_, y) = g.get_real(&[vr("D.z"), vr("reaction_A.z")]);
    // Jittered h snaps to the same 1 ms internal steps: bit-identical to exact 0.1 s steps.
    assert_eq!(y, [m2.outputs().pos_d[2], m2.outputs().reaction_a[2]]);
    let mut steps = 0;
    assert_eq!(fmi2GetInteger(g.c, &vr("steps"), 1, &mut steps), fmi2OK);
    assert_eq!(steps, 100, "0.1 s at max_step 1 ms is 100 internal steps");
}

#[test]
fn state_replay_and_serialization_are_bit_identical() {
    let mut f = host();
    f.set_real(&[vr("force_D.z")], &[-100.0]);
    f.initialize(0.0, None);
    for i in 0..4 {
        f.do_step(i as f64 * 0.05, 0.05);
    }
    let mut s: fmi2FMUstate = std::ptr::null_mut();
    assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
    let run = |f: &mut Host| {
        for i in 4..8 {
            assert_eq!(f.do_step(i as f64 * 0.05, 0.05), fmi2OK);
        }
        f.get_real(&outs()).1
    };
    let a = run(&mut f);
    assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
    assert_eq!(run(&mut f), a);
    // Serialize, deserialize into a fresh instance, continue there.
    let mut n = 0usize;
    assert_eq!(fmi2SerializedFMUstateSize(f.c, s, &mut n), fmi2OK);
    let mut blob = vec![0 as fmi2Byte; n];
    assert_eq!(fmi2SerializeFMUstate(f.c, s, blob.as_mut_ptr(), n), fmi2OK);
    let mut g = host();
    let mut s2: fmi2FMUstate = std::ptr::null_mut();
    assert_eq!(
        fmi2DeSerializeFMUstate(g.c, blob.as_ptr(), n, &mut s2),
        fmi2OK
    );
    assert_eq!(fmi2SetFMUstate(g.c, s2), fmi2OK);
    assert_eq!(run(&mut g), a);
    // GetFMUstate into an existing state overwrites it in place.
    let before = s;
    assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
    assert_eq!(s, before);
    for p in [&mut s, &mut s2] {
        assert_eq!(fmi2FreeFMUstate(f.c, p), fmi2OK);
        assert!(p.is_null());
    }
    // A blob of another FMU (other GUID, valid checksum) is refused.
    let b: &[u8] = unsafe { std::slice::from_raw_parts(blob.as_ptr() as *const u8, n) };
    let snap: Snapshot = deserialize(b, &guid()).unwrap();
    let other = serialize(&snap, "{00000000-0000-0000-0000-000000000000}").unwrap();
    let err = match deserialize(&other, &guid()) {
        Err(rkdms::fmi::instance::Fail::Arg(m)) => m,
        _ => panic!("accepted a foreign state"),
    };
    assert!(err.contains("another FMU"), "{err}");
}

#[test]
fn misuse_returns_error_and_logs_why() {
    let mut f = host();
    // Illegal call sequences in the instantiated state.
    assert_eq!(f.do_step(0.0, 0.1), fmi2Error);
    assert_eq!(fmi2Terminate(f.c), fmi2Error);
    let mut y = 0.0;
    assert_eq!(fmi2GetReal(f.c, &vr("D.z"), 1, &mut y), fmi2Error);
    assert!(
        f.log_text().contains("Illegal call sequence"),
        "{}",
        f.log_text()
    );
    // Bad values name the variable; nothing is stored.
    for (name, v) in [
        ("young", 0.0),
        ("poisson", 0.5),
        ("density", f64::NAN),
        ("thickness", f64::INFINITY),
        ("rho_inf", 1.5),
        ("max_step", -1e-3),
        ("pivot.x", f64::NAN),
        ("force_D.z", f64::NEG_INFINITY),
    ] {
        assert_eq!(f.set_real(&[vr(name)], &[v]), fmi2Error, "{name} = {v}");
        assert!(
            f.log_text().contains(&format!("variable {name}")),
            "{name}: {}",
            f.log_text()
        );
    }
    for level in [0, -3, 17, 1_000_000] {
        assert_eq!(f.set_integer(&[vr("mesh_level")], &[level]), fmi2Error);
    }
    assert!(f.log_text().contains("variable mesh_level"));
    assert_eq!(
        f.set_real(&[vr("D.x")], &[1.0]),
        fmi2Error,
        "outputs are not settable"
    );
    assert_eq!(f.set_real(&[9999], &[1.0]), fmi2Error);
    assert_eq!(
        f.set_real(&[vr("mesh_level")], &[1.0]),
        fmi2Error,
        "integer vr through SetReal"
    );
    assert_eq!(fmi2SetReal(f.c, std::ptr::null(), 1, &1.0), fmi2Error);
    assert_eq!(fmi2GetFMUstate(f.c, std::ptr::null_mut()), fmi2Error);
    assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 1), fmi2Error);
    fmi2FreeInstance(std::ptr::null_mut());
    // Still usable, and values unchanged.
    assert_eq!(f.initialize(0.0, Some(0.2)), fmi2OK);
    let (_, e) = f.get_real(&[vr("young")]);
    assert_eq!(e[0], 6.825e7);
    assert_eq!(
        f.set_real(&[vr("young")], &[1e9]),
        fmi2Error,
        "fixed parameter after init"
    );
    assert_eq!(f.do_step(0.0, 0.0), fmi2Error);
    assert_eq!(f.do_step(0.0, -0.1), fmi2Error);
    assert_eq!(f.do_step(0.0, f64::NAN), fmi2Error);
    assert_eq!(f.do_step(0.05, 0.1), fmi2Error, "wrong communication point");
    assert_eq!(f.do_step(0.0, 0.3), fmi2Error, "past stop time");
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    assert_eq!(
        f.do_step(0.1, 0.1 + 1e-14),
        fmi2OK,
        "stop time compared with a tolerance"
    );
    assert_eq!(fmi2CancelStep(f.c), fmi2Error);
    let mut st = 0;
    assert_eq!(fmi2GetStatus(f.c, fmi2DoStepStatus, &mut st), fmi2Discard);
    assert_eq!(
        fmi2GetDirectionalDerivative(
            f.c,
            std::ptr::null(),
            0,
            std::ptr::null(),
            0,
            std::ptr::null(),
            std::ptr::null_mut()
        ),
        fmi2Error
    );
    // Reset brings back the defaults.
    assert_eq!(fmi2Reset(f.c), fmi2OK);
    assert_eq!(f.set_real(&[vr("young")], &[1e9]), fmi2OK);
    assert_eq!(fmi2Reset(f.c), fmi2OK);
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi2OK);
    assert_eq!(f.initialize(0.0, None), fmi2OK);
    assert_eq!(f.get_real(&[vr("young")]).1[0], 6.825e7);
    // Wrong GUID, wrong type, empty name.
    assert!(Host::new("t", "{wrong}", &uri(), false).is_none());
    let text = {
        let m = rkdms::fmi::host::Messages::default();
        let cb = rkdms::fmi::host::callbacks(&m);
        let c = fmi2Instantiate(
            c"x".as_ptr(),
            fmi2CoSimulation,
            c"{wrong}".as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0,
        );
        assert!(c.is_null());
        m.into_inner()
            .unwrap()
            .into_iter()
            .map(|x| x.2)
            .collect::<String>()
    };
    assert!(text.contains("Wrong GUID"), "{text}");
    assert!(Host::new("", &guid(), &uri(), false).is_none());
}

#[test]
fn scene_files_and_resource_uris_fail_with_their_names() {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fmi_abi");
    std::fs::create_dir_all(&tmp).unwrap();
    let bad = tmp.join("bad.json");
    std::fs::write(&bad, "{\"analysis\": \"dynamic\",\n  oops}").unwrap();
    for (scene, expect) in [
        (
            "/no/such/dir/100%.json".to_string(),
            "/no/such/dir/100%.json".to_string(),
        ),
        (bad.display().to_string(), format!("{}:2:", bad.display())),
    ] {
        let mut f = host();
        assert_eq!(f.set_string(vr("scene"), &scene), fmi2OK);
        assert_eq!(f.initialize(0.0, None), fmi2Error, "{scene}");
        assert!(
            f.log_text().contains(&expect),
            "{expect} not in {}",
            f.log_text()
        );
        assert_eq!(f.do_step(0.0, 0.1), fmi2Error, "error state");
        assert_eq!(fmi2Reset(f.c), fmi2OK, "Reset recovers");
    }
    // An unusable URI matters only for a scene relative to the resources.
    for u in ["http://example/x", "file://otherhost/r", "file:///a%zz"] {
        let mut f = Host::new("t", &guid(), u, false).expect("instantiate");
        assert_eq!(f.initialize(0.0, None), fmi2Error);
        assert!(f.log_text().contains(u), "{u}: {}", f.log_text());
        let mut g = Host::new("t", &guid(), u, false).unwrap();
        g.set_string(
            vr("scene"),
            &res_dir()
                .join(variables::PLUMBING_SCENE)
                .display()
                .to_string(),
        );
        assert_eq!(
            g.initialize(0.0, None),
            fmi2OK,
            "absolute scene needs no resources"
        );
    }
    // file:/ and percent escapes.
    let spaced = tmp.join("a b");
    std::fs::create_dir_all(&spaced).unwrap();
    std::fs::copy(
        res_dir().join(variables::PLUMBING_SCENE),
        spaced.join("double_pendulum.json"),
    )
    .unwrap();
    let p = spaced.display().to_string().replace(' ', "%20");
    for u in [format!("file:{p}"), format!("file://localhost{p}/")] {
        let mut f = Host::new("t", &guid(), &u, false).unwrap();
        assert_eq!(f.initialize(0.0, None), fmi2OK, "{u}: {}", f.log_text());
    }
}

#[test]
fn failed_step_discards_and_keeps_the_state() {
    let mut f = host();
    f.initialize(0.0, None);
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    let before = f.get_real(&outs()).1;
    let mut s: fmi2FMUstate = std::ptr::null_mut();
    fmi2GetFMUstate(f.c, &mut s);
    assert_eq!(
        f.set_real(
            &[vr("force_D.x"), vr("force_D.y"), vr("force_D.z")],
            &[1e308; 3]
        ),
        fmi2OK
    );
    assert_eq!(f.do_step(0.1, 0.1), fmi2Discard);
    let mut term = 0;
    assert_eq!(fmi2GetBooleanStatus(f.c, fmi2Terminated, &mut term), fmi2OK);
    assert_eq!(term, fmi2True);
    let mut t = 0.0;
    assert_eq!(
        fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
        fmi2OK
    );
    assert_eq!(t, 0.1);
    assert_eq!(
        f.get_real(&outs()).1,
        before,
        "outputs at the last successful time"
    );
    assert_eq!(f.do_step(0.1, 0.1), fmi2Error, "no DoStep in stepFailed");
    assert!(f.log_text().contains("failed"));
    assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK, "roll back");
    assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
    fmi2FreeFMUstate(f.c, &mut s);
}

#[test]
#[ignore = "child of forced_panic_is_caught (needs RKDMS_FMU_TEST_PANIC=1)"]
fn panic_guard_child() {
    let mut f = host();
    f.initialize(0.0, None);
    assert_eq!(f.set_integer(&[variables::TEST_PANIC_VR], &[1]), fmi2OK);
    assert_eq!(f.do_step(0.0, 0.1), fmi2Error);
    assert!(
        f.log_text().contains("internal error (panic)"),
        "{}",
        f.log_text()
    );
    assert_eq!(f.do_step(0.0, 0.1), fmi2Error, "error state after a panic");
    assert_eq!(fmi2Reset(f.c), fmi2OK);
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi2OK);
    assert_eq!(f.initialize(0.0, None), fmi2OK);
    assert_eq!(f.set_integer(&[variables::TEST_PANIC_VR], &[2]), fmi2Error);
    assert_eq!(fmi2Reset(f.c), fmi2OK);
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi2OK);
    assert_eq!(f.initialize(0.0, None), fmi2OK);
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    println!("CHILD OK");
}

#[test]
fn forced_panic_is_caught() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "panic_guard_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(variables::TEST_PANIC_ENV, "1")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("CHILD OK"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Without the environment variable the hook is just a bad value reference.
    let mut f = host();
    assert_eq!(f.set_integer(&[variables::TEST_PANIC_VR], &[1]), fmi2Error);
}

#[test]
fn parallel_instances_equal_sequential_runs() {
    let job = |force: f64| {
        let mut f = host();
        f.set_real(&[vr("force_D.y")], &[force]);
        f.initialize(0.0, None);
        for i in 0..10 {
            assert_eq!(f.do_step(i as f64 * 0.05, 0.05), fmi2OK);
        }
        f.get_real(&outs()).1
    };
    let seq: Vec<_> = [10.0, -30.0].iter().map(|&x| job(x)).collect();
    let par: Vec<_> = std::thread::scope(|s| {
        let h: Vec<_> = [10.0, -30.0]
            .iter()
            .map(|&x| s.spawn(move || job(x)))
            .collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(seq, par);
    assert_ne!(seq[0], seq[1]);
}
