//! The committed headers `include/rkdms_fmi2.h` and `include/rkdms_fmi3.h` are what cbindgen
//! generates from the sources (set RKDMS_REGEN_HEADER=1 to rewrite them); the first declares
//! exactly the 34 FMI 2.0 functions, the second every function of the official fmi3Functions.h.

use std::path::Path;

fn generate(config: &str, types: &str, funcs: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(root.join(config)).expect(config);
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(root.join(types))
        .with_src(root.join(funcs))
        .generate()
        .expect("cbindgen failed");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).unwrap()
}

/// Compares (or with RKDMS_REGEN_HEADER=1 rewrites) a committed header; returns the fresh text.
fn check_committed(header: &str, fresh: String) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(header);
    if std::env::var("RKDMS_REGEN_HEADER").as_deref() == Ok("1") {
        std::fs::write(&path, &fresh).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "{header} is stale: regenerate with RKDMS_REGEN_HEADER=1 cargo test --release --test fmi_header"
    );
    fresh
}

#[test]
fn committed_fmi3_header_matches_cbindgen_output() {
    let fresh = check_committed(
        "include/rkdms_fmi3.h",
        generate("cbindgen_fmi3.toml", "src/fmi/types3.rs", "src/fmi/fmi3.rs"),
    );
    let names: Vec<String> = rkdms::fmi::state_machine3::ALL_FUNCS3
        .iter()
        .map(|f| format!("fmi3{f:?}"))
        .collect();
    assert_eq!(names.len(), 75);
    for f in &names {
        assert_eq!(
            fresh.matches(&format!("{f}(")).count(),
            1,
            "{f} declared once"
        );
    }
    assert_eq!(fresh.matches(");").count(), 75, "exactly 75 prototypes");
}

#[test]
fn committed_header_matches_cbindgen_output() {
    let fresh = check_committed(
        "include/rkdms_fmi2.h",
        generate("cbindgen.toml", "src/fmi/types.rs", "src/fmi/fmi2.rs"),
    );
    for f in [
        "fmi2GetTypesPlatform",
        "fmi2GetVersion",
        "fmi2SetDebugLogging",
        "fmi2Instantiate",
        "fmi2FreeInstance",
        "fmi2SetupExperiment",
        "fmi2EnterInitializationMode",
        "fmi2ExitInitializationMode",
        "fmi2Terminate",
        "fmi2Reset",
        "fmi2GetReal",
        "fmi2GetInteger",
        "fmi2GetBoolean",
        "fmi2GetString",
        "fmi2SetReal",
        "fmi2SetInteger",
        "fmi2SetBoolean",
        "fmi2SetString",
        "fmi2GetFMUstate",
        "fmi2SetFMUstate",
        "fmi2FreeFMUstate",
        "fmi2SerializedFMUstateSize",
        "fmi2SerializeFMUstate",
        "fmi2DeSerializeFMUstate",
        "fmi2GetDirectionalDerivative",
        "fmi2SetRealInputDerivatives",
        "fmi2GetRealOutputDerivatives",
        "fmi2DoStep",
        "fmi2CancelStep",
        "fmi2GetStatus",
        "fmi2GetRealStatus",
        "fmi2GetIntegerStatus",
        "fmi2GetBooleanStatus",
        "fmi2GetStringStatus",
    ] {
        assert_eq!(
            fresh.matches(&format!("{f}(")).count(),
            1,
            "{f} declared once"
        );
    }
    assert_eq!(fresh.matches(");").count(), 34, "exactly 34 prototypes");
}
