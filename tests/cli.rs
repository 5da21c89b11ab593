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
    // The default it prints is the library's default ...
    let d = &v["default"];
    assert_eq!(d["basis"], "dms");
    assert_eq!(
        d["offset"].as_f64(),
        Some(rkdms::basis::knots::KnotParams::default().offset)
    );
    assert_eq!(
        d["quadrature"].as_str(),
        Some(rkdms::quadrature::Rule::default().to_string().as_str())
    );
    // ... and the errors it prints for it are the library's, for every problem of the grid.
    let cfg = rkdms::study::basis::Config::new(
        rkdms::study::basis::BasisKind::Dms,
        rkdms::basis::knots::KnotParams::default().offset,
        &rkdms::quadrature::Rule::default().to_string(),
    );
    let mut checked = 0;
    for r in rows.iter().filter(|r| {
        r["basis"] == "dms"
            && r["offset"].as_f64() == Some(cfg.offset)
            && r["quadrature"] == d["quadrature"]
    }) {
        let problem: &'static str = match r["problem"].as_str().unwrap() {
            "ss-plate" => "ss-plate",
            "clamped-plate" => "clamped-plate",
            _ => "plate-hole",
        };
        let n = r["n"].as_u64().unwrap() as usize;
        let lib = rkdms::study::basis::solve_problem(&cfg, problem, n);
        assert_eq!(r["dofs"].as_u64(), Some(lib.dofs as u64), "{r}");
        let (cli, lib) = (r["error"].as_f64().unwrap(), lib.error.unwrap());
        assert!(
            (cli / lib - 1.0).abs() < 1e-12,
            "{problem} n = {n}: {cli} vs {lib}"
        );
        checked += 1;
    }
    assert!(checked >= 3, "{checked} rows of the default configuration");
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
    // The paper's configurations and the default rule are among the rows.
    for (basis, rule) in [
        ("rkdms", "paper"),
        ("bezier", "paper"),
        (
            "dms",
            rkdms::quadrature::Rule::default().to_string().as_str(),
        ),
    ] {
        assert!(
            rows.iter()
                .any(|r| r["basis"] == basis && r["quadrature"] == rule),
            "no {basis} {rule} row"
        );
    }
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k}: {r}"));
    for r in rows {
        // n = 2: 2 n² triangles; the paper's rule has 27 points per element.
        assert_eq!(r["elements"], 8, "{r}");
        if r["quadrature"] == "paper" {
            assert_eq!(f(r, "points_per_element"), 27.0);
        }
        // The times are positive and the derived columns are those times: µs per element =
        // ns per point × points per element, speedup = one-thread / all-thread time per point.
        let (t1, ta) = (f(r, "ns_per_point_1t"), f(r, "ns_per_point_all"));
        assert!(
            t1 > 0.0 && ta > 0.0 && t1.is_finite() && ta.is_finite(),
            "{r}"
        );
        let us = t1 * f(r, "points_per_element") * 1e-3;
        assert!((f(r, "us_per_element_1t") / us - 1.0).abs() < 1e-9, "{r}");
        assert!((f(r, "speedup") / (t1 / ta) - 1.0).abs() < 1e-9, "{r}");
    }
}

#[test]
fn bench_shell_reports_setup_memory_and_time_per_mesh() {
    let out = rkdms()
        .args([
            "bench", "shell", "--only", "setup", "--meshes", "2,3", "--json", "--scene",
        ])
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenes/pullout_cylinder.json"
        ))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v["setup"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let pos = |r: &serde_json::Value, k: &str| {
        let x = r[k].as_f64().unwrap_or_else(|| panic!("{k}: {r}"));
        assert!(x.is_finite() && x > 0.0, "{k}: {r}");
        x
    };
    for (r, mesh) in rows.iter().zip(["2x2x2", "3x3x2"]) {
        assert_eq!(r["mesh"], mesh);
        pos(r, "setup_cpu_us_per_dof");
        pos(r, "solve_seconds");
        pos(&r["sizes"], "dofs");
        // /proc is there on the Linux machines this runs on.
        pos(r, "peak_bytes_per_dof");
        assert!(pos(r, "peak_mib") >= pos(r, "setup_peak_mib"));
        let names: Vec<&str> = r["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap())
            .collect();
        for n in [
            "table",
            "geometry",
            "model",
            "tangent+factorization",
            "solve",
        ] {
            assert!(names.contains(&n), "{names:?}");
        }
    }
    assert!(v["setup"]["growth"]["setup_cpu"].as_f64().is_some());
    for bad in [["--meshes", "4,x"], ["--only", "everything"]] {
        let out = rkdms().args(["bench", "shell"]).args(bad).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(bad[0]), "{err}");
    }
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

/// The repository root and the shipped pendulum at n = 2 with CSV output only.
fn small_pendulum() -> (std::path::PathBuf, serde_json::Value) {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenes/double_pendulum.json")).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&text.replace("\"n\": 4", "\"n\": 2")).unwrap();
    v["output"] = serde_json::json!({"csv": true, "vtk_every": 100000, "plots": false});
    (root, v)
}

/// A dynamic run that stops early prints its summary with the failure, keeps the series up to
/// there, and exits non-zero naming where it stopped (a sweep must not take it for a success).
#[test]
fn a_dynamic_run_that_stops_early_fails_with_its_summary() {
    let (root, mut v) = small_pendulum();
    v["integrator"]["t_end"] = 0.01.into();
    v["integrator"]["newton"]["max_iterations"] = 1.into();
    let dir = std::env::temp_dir().join(format!("rkdms-stop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("stop.json");
    std::fs::write(&scene, v.to_string()).unwrap();
    let out = rkdms()
        .current_dir(root.join("scenes"))
        .args(["run", "--json", "--out"])
        .arg(dir.join("out"))
        .arg(&scene)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("the run stopped early")
            && err.contains("energy-conserving step rejected at t = 0"),
        "{err}"
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the summary on stdout");
    assert!(
        s["failure"]
            .as_str()
            .unwrap()
            .contains("no convergence in 1 Newton iterations")
    );
    assert!(dir.join("out/series.csv").exists());
    // The last converged state is saved and named, for --resume.
    assert!(dir.join("out/state.json").exists());
    assert!(err.contains("--resume"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--resume` continues a dynamic run from its saved state bit for bit: 0 → 0.01 s, then
/// 0.01 → 0.02 s from the state, equals one run 0 → 0.02 s. A file that is not a dynamic state is
/// a clear error naming it.
#[test]
fn a_dynamic_run_resumes_from_its_state_bit_for_bit() {
    let (root, mut v) = small_pendulum();
    let dir = std::env::temp_dir().join(format!("rkdms-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut run = |t_end: f64, name: &str, resume: Option<std::path::PathBuf>| {
        v["integrator"]["t_end"] = t_end.into();
        let scene = dir.join(format!("{name}.json"));
        std::fs::write(&scene, v.to_string()).unwrap();
        let mut cmd = rkdms();
        cmd.current_dir(root.join("scenes"))
            .args(["run", "--json", "--out"])
            .arg(dir.join(name))
            .arg(&scene);
        if let Some(r) = resume {
            cmd.arg("--resume").arg(r);
        }
        cmd.output().unwrap()
    };
    let summary = |o: &std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let whole = summary(&run(0.02, "whole", None));
    let first = summary(&run(0.01, "first", None));
    let state = dir.join("first/state.json");
    assert_eq!(first["state_file"].as_str(), Some(state.to_str().unwrap()));
    let second = summary(&run(0.02, "second", Some(state)));
    assert_eq!(second["t_start"].as_f64(), Some(0.01));
    assert_eq!(second["final"], whole["final"]);
    // The drift keeps its t = 0 reference: the resumed run's drift is the whole run's over
    // t ≥ 0.01 against E(0), from the whole run's series.
    let csv = std::fs::read_to_string(dir.join("whole/series.csv")).unwrap();
    let mut lines = csv.lines();
    let col = lines
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "E_total")
        .unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let mg_r = whole["energy_reference_mgR"].as_f64().unwrap();
    let late = rows
        .iter()
        .filter(|r| r[0] >= 0.01 - 1e-12)
        .map(|r| (r[col] - rows[0][col]).abs() / mg_r)
        .fold(0.0f64, f64::max);
    assert_eq!(second["max_energy_drift_rel"].as_f64(), Some(late));
    // Not a dynamic state: the scene file itself.
    let bad = run(0.02, "bad", Some(dir.join("whole.json")));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("whole.json"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
