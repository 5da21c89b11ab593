//! The command line: JSON contracts and errors.
use std::process::Command;

fn rkdms() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rkdms"))
}

#[test]
fn study_basis_quick_prints_the_documented_json() {
    let dir = std::env::temp_dir().join(format!("rkdms-study-{}", std::process::id()));
    let out = rkdms()
        .args(["study", "basis", "--quick", "--json", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("one JSON object on stdout");
    let rows = v["rows"].as_array().unwrap();
    assert!(rows.len() >= 12);
    for r in rows {
        for key in [
            "basis",
            "offset",
            "quadrature",
            "problem",
            "n",
            "dofs",
            "error",
            "seconds",
        ] {
            assert!(r.get(key).is_some(), "row lacks '{key}': {r}");
        }
        let p = r["problem"].as_str().unwrap();
        assert!(["ss-plate", "clamped-plate", "plate-hole"].contains(&p));
    }
    // Every configuration of the quick grid solved the plate with a hole.
    assert!(
        rows.iter()
            .filter(|r| r["problem"] == "plate-hole")
            .all(|r| r["error"].is_f64())
    );
    for key in ["basis", "offset", "quadrature"] {
        assert!(v["default"].get(key).is_some());
    }
    assert!(v["properties"].as_array().unwrap().len() >= 4);
    assert!(dir.join("basis.json").exists() && dir.join("basis.md").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_basis_reports_times() {
    let out = rkdms()
        .args(["bench", "basis", "--n", "2", "--reps", "1", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v.as_array().unwrap();
    assert!(
        rows.iter()
            .all(|r| r["ns_per_point_1t"].as_f64().unwrap() > 0.0)
    );
}

#[test]
fn bad_arguments_are_clear_errors() {
    let out = rkdms()
        .args(["bench", "basis", "--n", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--n (0)"), "{err}");
    let out = rkdms().args(["study", "nonsense"]).output().unwrap();
    assert!(!out.status.success());
}
