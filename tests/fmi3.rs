//! The FMI 3.0 FMU through its C ABI, driven in-process by `rkdms::fmi::host::Host3`:
//! bitwise agreement with the FMI 2.0 entry points for the same steps and inputs (scalars under
//! the same value references, arrays beside them), the DoStep outputs, FMU state replay and
//! serialization, misuse (state machine, value references, array sizes, NaN, h <= 0, NULL),
//! refused capabilities, logging per spec.

use rkdms::fmi::fmi2::*;
use rkdms::fmi::fmi3::*;
use rkdms::fmi::host::{Host, Host3};
use rkdms::fmi::types::*;
use rkdms::fmi::types3::*;
use rkdms::fmi::variables::{
    self, ARRAYS, Causality, TIME_VR, Type, VARIABLES, guid, instantiation_token,
};
use std::ffi::CString;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}
fn res_dir() -> PathBuf {
    root().join("fmu/resources")
}
fn res_path() -> String {
    format!("{}/", res_dir().display())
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
fn avr(name: &str) -> u32 {
    ARRAYS.iter().find(|a| a.name == name).expect(name).vr
}
fn outputs_of(ty: Type) -> Vec<u32> {
    VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output && v.ty == ty)
        .map(|(i, _)| i as u32)
        .collect()
}
fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn host3(logging: bool) -> Host3 {
    let mut h =
        Host3::new("t3", &instantiation_token(), &res_path(), logging).expect("instantiate");
    assert_eq!(h.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi3OK);
    h
}
fn host2() -> Host {
    let mut h = Host::new("t2", &guid(), &uri(), false).expect("instantiate");
    assert_eq!(h.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi2OK);
    h
}

/// Drives a 2.0 and a 3.0 instance through the same calls and compares every output bitwise
/// after every step; the 3.0 arrays equal their scalar elements bitwise.
fn run_both(scene: &str, params: &[(&str, f64)], int_params: &[(&str, i32)], steps: &[f64]) {
    let mut a = Host::new("t2", &guid(), &uri(), false).expect("2.0");
    let mut b = Host3::new("t3", &instantiation_token(), &res_path(), false).expect("3.0");
    assert_eq!(a.set_string(vr("scene"), scene), fmi2OK);
    assert_eq!(b.set_string(vr("scene"), scene), fmi3OK);
    for (n, x) in params {
        assert_eq!(a.set_real(&[vr(n)], &[*x]), fmi2OK, "{n}");
        assert_eq!(b.set_f64(&[vr(n)], &[*x]), fmi3OK, "{n}");
    }
    for (n, x) in int_params {
        assert_eq!(a.set_integer(&[vr(n)], &[*x]), fmi2OK, "{n}");
        assert_eq!(b.set_i32(&[vr(n)], &[*x]), fmi3OK, "{n}");
    }
    assert_eq!(a.initialize(0.0, None), fmi2OK);
    assert_eq!(b.initialize(0.0, None), fmi3OK);
    let reals = outputs_of(Type::Real);
    let ints = outputs_of(Type::Integer);
    let arrays: Vec<u32> = ARRAYS.iter().map(|a| a.vr).collect();
    let mut t = 0.0;
    for (k, &h) in steps.iter().enumerate() {
        // Inputs change during the run: the pivot ramps, the force at D is held.
        if k == 1 {
            let p = [vr("pivot.x"), vr("force_D.z")];
            assert_eq!(a.set_real(&p, &[2e-3, -5.0]), fmi2OK);
            assert_eq!(b.set_f64(&p, &[2e-3, -5.0]), fmi3OK);
        }
        assert_eq!(a.do_step(t, h), fmi2OK, "2.0 step {k}");
        let (s, f) = b.do_step(t, h);
        assert_eq!(s, fmi3OK, "3.0 step {k}: {}", b.log_text());
        t += h;
        assert!(!f.event_handling_needed && !f.early_return && !f.terminate_simulation);
        assert_eq!(f.last_successful_time.to_bits(), t.to_bits());
        let (s2, y2) = a.get_real(&reals);
        let (s3, y3) = b.get_f64(&reals, reals.len());
        assert_eq!((s2, s3), (fmi2OK, fmi3OK));
        assert_eq!(bits(&y2), bits(&y3), "step {k}: scalar outputs differ");
        let mut i2 = vec![0; ints.len()];
        assert_eq!(
            fmi2GetInteger(a.c, ints.as_ptr(), ints.len(), i2.as_mut_ptr()),
            fmi2OK
        );
        assert_eq!(b.get_i32(&ints), (fmi3OK, i2));
        let (s, ya) = b.get_f64(&arrays, 3 * arrays.len());
        assert_eq!(s, fmi3OK);
        let elems: Vec<u32> = ARRAYS.iter().flat_map(|a| a.element_vrs()).collect();
        assert_eq!(bits(&ya), bits(&a.get_real(&elems).1), "step {k}: arrays");
        let (s, tm) = b.get_f64(&[TIME_VR], 1);
        assert_eq!((s, tm[0].to_bits()), (fmi3OK, t.to_bits()));
    }
}

#[test]
fn fmi3_outputs_equal_fmi2_bitwise_plumbing() {
    run_both(
        variables::PLUMBING_SCENE,
        &[("max_step", 2e-3), ("rho_inf", 0.8)],
        &[],
        &[0.05, 0.05, 0.03, 0.07, 0.05],
    );
}

#[test]
fn fmi3_outputs_equal_fmi2_bitwise_shell() {
    let scene = root().join("scenes/double_pendulum.json");
    run_both(
        &scene.display().to_string(),
        &[("max_step", 2e-3)],
        &[("mesh_level", 1)],
        &[4e-3, 4e-3],
    );
}

#[test]
fn state_replay_and_serialization_are_bit_identical() {
    let mut f = host3(true);
    assert_eq!(f.initialize(0.0, Some(1.0)), fmi3OK);
    for i in 0..3 {
        assert_eq!(f.do_step(i as f64 * 0.05, 0.05).0, fmi3OK);
    }
    let reals = outputs_of(Type::Real);
    let mut s: fmi3FMUState = std::ptr::null_mut();
    assert_eq!(fmi3GetFMUState(f.c, &mut s), fmi3OK);
    let run = |f: &mut Host3| {
        for i in 3..6 {
            assert_eq!(f.do_step(i as f64 * 0.05, 0.05).0, fmi3OK);
        }
        bits(&f.get_f64(&reals, reals.len()).1)
    };
    let first = run(&mut f);
    assert_eq!(fmi3SetFMUState(f.c, s), fmi3OK);
    assert_eq!(run(&mut f), first, "replay after fmi3SetFMUState");
    let mut n = 0usize;
    assert_eq!(fmi3SerializedFMUStateSize(f.c, s, &mut n), fmi3OK);
    let mut buf = vec![0u8; n];
    assert_eq!(fmi3SerializeFMUState(f.c, s, buf.as_mut_ptr(), n), fmi3OK);
    assert_eq!(
        fmi3SerializeFMUState(f.c, s, buf.as_mut_ptr(), n - 1),
        fmi3Error
    );
    assert!(f.log_text().contains("fmi3SerializedFMUStateSize"));
    // A fresh instance continues identically from the blob.
    let mut g = host3(true);
    let mut s2: fmi3FMUState = std::ptr::null_mut();
    buf[n / 2] ^= 1;
    assert_eq!(
        fmi3DeserializeFMUState(g.c, buf.as_ptr(), n, &mut s2),
        fmi3Error
    );
    assert!(s2.is_null());
    assert!(
        g.log_text().contains("checksum mismatch"),
        "{}",
        g.log_text()
    );
    buf[n / 2] ^= 1;
    assert_eq!(
        fmi3DeserializeFMUState(g.c, buf.as_ptr(), n, &mut s2),
        fmi3OK
    );
    assert_eq!(fmi3SetFMUState(g.c, s2), fmi3OK);
    assert_eq!(
        run(&mut g),
        first,
        "replay after deserialize in another instance"
    );
    // A 2.0 blob is refused by the 3.0 instance (other GUID).
    let h2 = host2();
    let mut s20: fmi2FMUstate = std::ptr::null_mut();
    assert_eq!(fmi2GetFMUstate(h2.c, &mut s20), fmi2OK);
    let mut n2 = 0usize;
    assert_eq!(fmi2SerializedFMUstateSize(h2.c, s20, &mut n2), fmi2OK);
    let mut b2 = vec![0i8; n2];
    assert_eq!(
        fmi2SerializeFMUstate(h2.c, s20, b2.as_mut_ptr() as *mut fmi2Byte, n2),
        fmi2OK
    );
    let mut s3: fmi3FMUState = std::ptr::null_mut();
    assert_eq!(
        fmi3DeserializeFMUState(g.c, b2.as_ptr() as *const u8, n2, &mut s3),
        fmi3Error
    );
    assert!(g.log_text().contains("saved by another FMU"));
    for (c, st) in [(f.c, &mut s), (g.c, &mut s2)] {
        assert_eq!(fmi3FreeFMUState(c, st), fmi3OK);
        assert!(st.is_null());
    }
    assert_eq!(fmi2FreeFMUstate(h2.c, &mut s20), fmi2OK);
}

fn last_error(h: &Host3) -> String {
    let m = h.messages.lock().unwrap();
    m.iter()
        .rev()
        .find(|(s, _, _)| *s == fmi3Error)
        .map(|(_, _, t)| t.clone())
        .unwrap_or_default()
}

/// Asserts an fmi3Error whose last logged error message contains every part.
fn expect_error(h: &Host3, status: fmi3Status, parts: &[&str]) {
    assert_eq!(status, fmi3Error, "{parts:?}");
    let m = last_error(h);
    for p in parts {
        assert!(m.contains(p), "message {m:?} lacks {p:?}");
    }
}

#[test]
fn misuse_returns_errors_with_messages() {
    let mut f = host3(true);
    let pa = avr("pos_A");
    // Wrong state: no DoStep, no outputs before initialization.
    let s = f.do_step(0.0, 0.1).0;
    expect_error(
        &f,
        s,
        &["fmi3DoStep", "Illegal call sequence", "Instantiated"],
    );
    let s = fmi3ExitInitializationMode(f.c);
    expect_error(
        &f,
        s,
        &["fmi3ExitInitializationMode", "Illegal call sequence"],
    );
    // Bad value references, naming the reference and the right type where there is one.
    let s = f.set_f64(&[12345], &[1.0]);
    expect_error(&f, s, &["fmi3SetFloat64", "value reference 12345"]);
    let s = f.set_f64(&[vr("mesh_level")], &[1.0]);
    expect_error(&f, s, &["value reference 9", "mesh_level", "Int32"]);
    let x = [1.0f32];
    let s = fmi3SetFloat32(f.c, &vr("young"), 1, x.as_ptr(), 1);
    expect_error(&f, s, &["fmi3SetFloat32", "young", "Float64"]);
    // NaN and infinite inputs and parameters.
    let s = f.set_f64(&[vr("force_D.x")], &[f64::NAN]);
    expect_error(&f, s, &["fmi3SetFloat64", "force_D.x", "NaN", "not finite"]);
    let s = f.set_f64(&[vr("young")], &[f64::INFINITY]);
    expect_error(&f, s, &["young", "inf"]);
    let s = f.set_f64(&[vr("young")], &[-1.0]);
    expect_error(&f, s, &["young", "-1", "out of range"]);
    // Outputs, arrays and time cannot be set.
    let s = f.set_f64(&[pa], &[0.0; 3]);
    expect_error(&f, s, &["pos_A", "output"]);
    let s = f.set_f64(&[TIME_VR], &[0.0]);
    expect_error(&f, s, &["time", "independent"]);
    // Array sizes that do not match.
    assert_eq!(f.initialize(0.0, Some(1.0)), fmi3OK);
    let (s, _) = f.get_f64(&[pa], 1);
    expect_error(
        &f,
        s,
        &["fmi3GetFloat64", "nValues = 1", "pos_A[3]", "3 values"],
    );
    let (s, _) = f.get_f64(&[pa, vr("E_total")], 3);
    expect_error(&f, s, &["nValues = 3", "pos_A[3], E_total", "4 values"]);
    let s = f.set_f64(&[vr("pivot.x")], &[0.0, 1.0]);
    expect_error(
        &f,
        s,
        &["fmi3SetFloat64", "nValues = 2", "pivot.x", "holds 1 value"],
    );
    let (s, y) = f.get_f64(&[pa, vr("E_total")], 4);
    assert_eq!(s, fmi3OK);
    assert!(y.iter().all(|v| v.is_finite()));
    // Parameters are fixed after initialization.
    let s = f.set_f64(&[vr("max_step")], &[1e-3]);
    expect_error(
        &f,
        s,
        &["max_step", "fixed parameter", "fmi3ExitInitializationMode"],
    );
    // h <= 0, NaN time, wrong communication point, past the stop time.
    for h in [0.0, -0.1, f64::NAN] {
        let s = f.do_step(0.0, h).0;
        expect_error(&f, s, &["fmi3DoStep", "communicationStepSize", "> 0"]);
    }
    let s = f.do_step(0.3, 0.1).0;
    expect_error(&f, s, &["currentCommunicationPoint = 0.3"]);
    let s = f.do_step(0.0, 2.0).0;
    expect_error(&f, s, &["stopTime = 1"]);
    // NULL pointers.
    let mut b = false;
    let mut t = 0.0;
    let s = fmi3DoStep(
        f.c,
        0.0,
        0.1,
        true,
        std::ptr::null_mut(),
        &mut b,
        &mut b,
        &mut t,
    );
    expect_error(&f, s, &["eventHandlingNeeded is NULL"]);
    let s = fmi3GetFloat64(f.c, &pa, 1, std::ptr::null_mut(), 3);
    expect_error(&f, s, &["values is NULL"]);
    assert_eq!(
        fmi3DoStep(
            std::ptr::null_mut(),
            0.0,
            0.1,
            true,
            &mut b,
            &mut b,
            &mut b,
            &mut t
        ),
        fmi3Error
    );
    // Capabilities the FMU does not declare.
    let s = fmi3EnterEventMode(f.c);
    expect_error(&f, s, &["fmi3EnterEventMode", "no Event Mode"]);
    let s = fmi3EnterConfigurationMode(f.c);
    expect_error(&f, s, &["fmi3EnterConfigurationMode", "structural"]);
    let s = fmi3SetTime(f.c, 0.0);
    expect_error(
        &f,
        s,
        &["fmi3SetTime", "model exchange", "co-simulation only"],
    );
    let s = fmi3ActivateModelPartition(f.c, 0, 0.0);
    expect_error(
        &f,
        s,
        &["fmi3ActivateModelPartition", "scheduled execution"],
    );
    let mut nd = 0usize;
    let s = fmi3GetNumberOfVariableDependencies(f.c, vr("D.x"), &mut nd);
    expect_error(&f, s, &["providesPerElementDependencies = false"]);
    let mut d = [0.0];
    let s = fmi3GetOutputDerivatives(f.c, &vr("D.x"), 1, &1, d.as_mut_ptr(), 1);
    expect_error(&f, s, &["maxOutputDerivativeOrder = 0"]);
    // None of the above changed anything: a step still runs from 0.
    let (s, fl) = f.do_step(0.0, 0.1);
    assert_eq!(s, fmi3OK, "{}", f.log_text());
    assert_eq!(fl.last_successful_time, 0.1);
    // After Terminate no DoStep; Reset returns to Instantiated.
    assert_eq!(fmi3Terminate(f.c), fmi3OK);
    let s = f.do_step(0.1, 0.1).0;
    expect_error(
        &f,
        s,
        &["fmi3DoStep", "Illegal call sequence", "Terminated"],
    );
    assert_eq!(fmi3Reset(f.c), fmi3OK);
    // Reset forgets every value set, the scene too.
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi3OK);
    assert_eq!(f.initialize(0.0, None), fmi3OK);
    assert_eq!(f.do_step(0.0, 0.1).0, fmi3OK);
    // An instance of the other API is refused by either (they share the instance type).
    let h2 = host2();
    assert_eq!(fmi3Terminate(h2.c), fmi3Error);
    assert!(
        h2.log_text()
            .contains("fmi3Terminate: the instance was made by fmi2Instantiate")
    );
    assert_eq!(fmi2Terminate(f.c), fmi2Error);
    assert!(
        f.log_text()
            .contains("fmi2Terminate: the instance was made by fmi3InstantiateCoSimulation")
    );
}

#[test]
fn instantiation_refusals_are_logged() {
    let bad = Host3::new(
        "x",
        "{00000000-0000-0000-0000-000000000000}",
        &res_path(),
        true,
    )
    .err()
    .expect("wrong token refused");
    assert!(bad.contains("Wrong instantiationToken"), "{bad}");
    let two = Host3::new("x", &guid(), &res_path(), true)
        .err()
        .expect("2.0 GUID refused");
    assert!(two.contains("expected"), "{two}");
    let empty = Host3::new("", &instantiation_token(), &res_path(), true)
        .err()
        .expect("empty name refused");
    assert!(empty.contains("instanceName"), "{empty}");
    // eventModeUsed = true and model exchange are refused with a message.
    let messages = std::sync::Mutex::new(Vec::<String>::new());
    unsafe extern "C" fn lg(
        env: fmi3InstanceEnvironment,
        _s: fmi3Status,
        _c: fmi3String,
        m: fmi3String,
    ) {
        let m = unsafe { std::ffi::CStr::from_ptr(m) }
            .to_string_lossy()
            .into_owned();
        unsafe { &*(env as *const std::sync::Mutex<Vec<String>>) }
            .lock()
            .unwrap()
            .push(m);
    }
    let env = &messages as *const _ as *mut std::ffi::c_void;
    let (n, t, r) = (
        CString::new("x").unwrap(),
        CString::new(instantiation_token()).unwrap(),
        CString::new(res_path()).unwrap(),
    );
    let c = fmi3InstantiateCoSimulation(
        n.as_ptr(),
        t.as_ptr(),
        r.as_ptr(),
        false,
        true,
        true,
        false,
        std::ptr::null(),
        0,
        env,
        Some(lg),
        None,
    );
    assert!(c.is_null());
    let c = fmi3InstantiateModelExchange(
        n.as_ptr(),
        t.as_ptr(),
        r.as_ptr(),
        false,
        true,
        env,
        Some(lg),
    );
    assert!(c.is_null());
    let m = messages.lock().unwrap().join("\n");
    assert!(m.contains("eventModeUsed = true"), "{m}");
    assert!(
        m.contains("fmi3InstantiateModelExchange: this FMU supports co-simulation only"),
        "{m}"
    );
    assert_eq!(
        unsafe { std::ffi::CStr::from_ptr(fmi3GetVersion()) }.to_str(),
        Ok("3.0")
    );
}

#[test]
fn logging_follows_logging_on_and_set_debug_logging() {
    // loggingOn = false: the callback is never called (FMI 3.0), not even for errors.
    let mut f = host3(false);
    assert_eq!(f.set_f64(&[12345], &[1.0]), fmi3Error);
    assert!(f.messages.lock().unwrap().is_empty());
    // Enabling the error category passes errors on, without the call-by-call events.
    let cat = CString::new("logStatusError").unwrap();
    let p = cat.as_ptr();
    assert_eq!(fmi3SetDebugLogging(f.c, true, 1, &p), fmi3OK);
    assert_eq!(f.set_f64(&[12345], &[1.0]), fmi3Error);
    let m = f.messages.lock().unwrap().clone();
    assert_eq!(m.len(), 1, "{m:?}");
    assert_eq!(m[0].1, "logStatusError");
    assert!(m[0].2.contains("value reference 12345"));
    let bad = CString::new("nope").unwrap();
    let p = bad.as_ptr();
    assert_eq!(fmi3SetDebugLogging(f.c, true, 1, &p), fmi3Error);
    assert!(last_error(&f).contains("unknown log category \"nope\""));
}

#[test]
fn a_failed_step_discards_and_asks_to_terminate() {
    let mut f = host3(true);
    assert_eq!(f.initialize(0.0, None), fmi3OK);
    assert_eq!(f.do_step(0.0, 0.1).0, fmi3OK);
    let reals = outputs_of(Type::Real);
    let before = bits(&f.get_f64(&reals, reals.len()).1);
    let mut s: fmi3FMUState = std::ptr::null_mut();
    assert_eq!(fmi3GetFMUState(f.c, &mut s), fmi3OK);
    let force = [vr("force_D.x"), vr("force_D.y"), vr("force_D.z")];
    assert_eq!(f.set_f64(&force, &[1e308; 3]), fmi3OK);
    let (st, fl) = f.do_step(0.1, 0.1);
    assert_eq!(st, fmi3Discard);
    assert!(fl.terminate_simulation && !fl.early_return && !fl.event_handling_needed);
    assert_eq!(fl.last_successful_time, 0.1);
    assert!(f.log_text().contains("fmi3DoStep from t = 0.1"));
    assert_eq!(bits(&f.get_f64(&reals, reals.len()).1), before);
    let st = f.do_step(0.1, 0.1).0;
    expect_error(&f, st, &["Illegal call sequence", "StepDiscarded"]);
    assert_eq!(fmi3SetFMUState(f.c, s), fmi3OK, "roll back");
    assert_eq!(f.do_step(0.1, 0.1).0, fmi3OK);
    assert_eq!(fmi3FreeFMUState(f.c, &mut s), fmi3OK);
}

#[test]
fn package_writes_the_fmi3_layout_and_refuses_other_versions() {
    use rkdms::fmi::package::{PackageInputs, write_fmu};
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fmi3_pkg");
    std::fs::create_dir_all(&tmp).unwrap();
    // A stand-in library: the layout, not the binary, is under test here.
    let lib = tmp.join("libfake.so");
    std::fs::write(&lib, b"not a library").unwrap();
    let mut inputs = PackageInputs::from_repo(root());
    inputs.library = lib;
    inputs.keep_debug = true;
    inputs.fmi_version = 3;
    let out = tmp.join("r3.fmu");
    let entries = write_fmu(&inputs, &out).unwrap();
    assert!(
        entries.contains(&"binaries/x86_64-linux/rkdms.so".to_string()),
        "{entries:?}"
    );
    assert!(
        !entries.iter().any(|e| e.contains("linux64")),
        "{entries:?}"
    );
    let mut z = zip::ZipArchive::new(std::fs::File::open(&out).unwrap()).unwrap();
    let mut xml = String::new();
    std::io::Read::read_to_string(&mut z.by_name("modelDescription.xml").unwrap(), &mut xml)
        .unwrap();
    assert!(xml.contains(r#"fmiVersion="3.0""#));
    assert!(xml.contains(&instantiation_token()));
    inputs.fmi_version = 2;
    let e2 = write_fmu(&inputs, &tmp.join("r2.fmu")).unwrap();
    assert!(
        e2.contains(&"binaries/linux64/rkdms.so".to_string()),
        "{e2:?}"
    );
    inputs.fmi_version = 4;
    let e = write_fmu(&inputs, &tmp.join("r4.fmu"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("FMI version 4"), "{e}");
}

#[test]
#[ignore = "child of forced_panic_is_caught_fmi3 (needs RKDMS_FMU_TEST_PANIC=1)"]
fn panic_guard_child_fmi3() {
    let mut f = host3(true);
    assert_eq!(f.initialize(0.0, None), fmi3OK);
    assert_eq!(f.set_i32(&[variables::TEST_PANIC_VR], &[1]), fmi3OK);
    assert_eq!(f.do_step(0.0, 0.1).0, fmi3Error);
    assert!(
        last_error(&f).contains("fmi3DoStep: internal error (panic): forced panic in fmi3DoStep"),
        "{}",
        f.log_text()
    );
    let s = f.do_step(0.0, 0.1).0;
    expect_error(&f, s, &["Illegal call sequence", "Error"]);
    assert_eq!(fmi3Reset(f.c), fmi3OK);
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi3OK);
    assert_eq!(f.initialize(0.0, None), fmi3OK);
    let s = f.set_i32(&[variables::TEST_PANIC_VR], &[2]);
    expect_error(&f, s, &["fmi3SetInt32: internal error (panic)"]);
    assert_eq!(fmi3Reset(f.c), fmi3OK);
    assert_eq!(f.set_string(vr("scene"), variables::PLUMBING_SCENE), fmi3OK);
    assert_eq!(f.initialize(0.0, None), fmi3OK);
    assert_eq!(f.do_step(0.0, 0.1).0, fmi3OK);
    println!("CHILD OK");
}

#[test]
fn forced_panic_is_caught_fmi3() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "panic_guard_child_fmi3",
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
    let mut f = host3(true);
    let s = f.set_i32(&[variables::TEST_PANIC_VR], &[1]);
    expect_error(&f, s, &["value reference 1000000"]);
}
