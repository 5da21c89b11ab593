//! Issue 16: a stated tolerance picks the mesh (static probe tolerance) and the model, mesh and
//! step (dynamic `fidelity` block). Every accuracy claim is checked against independent truth:
//! the Kirchhoff solution of the clamped plate, finer runs and the rigid reference.

use rkdms::scene::{self, RunOptions};
use std::path::PathBuf;

fn opts(name: &str) -> RunOptions {
    let out = std::env::temp_dir().join(format!("rkdms_fid16_{}_{name}", std::process::id()));
    RunOptions {
        out,
        base: PathBuf::from(env!("CARGO_MANIFEST_DIR")),
        progress: false,
        resume: None,
    }
}

/// The clamped quarter plate of tests/scenes.rs in its linear range (q̄ = 1): w/h at the centre
/// = 0.020245 (Timoshenko & Woinowsky-Krieger), second order on these meshes.
fn clamped(n: usize, accuracy: &str) -> String {
    format!(
        r#"{{
  "analysis": "static",
  "mesh": {{"rectangle": {{"nx": {n}, "ny": {n}, "size": [10.0, 10.0]}}}},
  "map": {{"plane": {{}}}},
  "material": {{"young": 12.0, "poisson": 0.0, "thickness": 1.0}},
  "constraints": [
    {{"clamp": {{"edges": ["right", "top"]}}}},
    {{"symmetry": {{"edges": ["left"], "normal": "x"}}}},
    {{"symmetry": {{"edges": ["bottom"], "normal": "y"}}}}
  ],
  "loads": [{{"surface": {{"force": [0.0, 0.0, 1e-4]}}}}],
  "steps": {{"load_stepping": {{"lambda_end": 1.0, "initial_increment": 1.0, "max_increment": 1.0}}}},
  "probes": [{{"name": "O", "point": [0.0, 0.0]}}],
  "output": {{"vtk": false}}{accuracy}
}}"#
    )
}

const W_REF: f64 = 0.020245;

fn run_text(text: &str, o: &RunOptions) -> rkdms::Result<serde_json::Value> {
    scene::run(&scene::parse(text, "t.json")?, o)
}

#[test]
fn a_probe_tolerance_refines_the_plate_until_the_estimate_is_below_it() {
    let tol = 0.02;
    let o = opts("plate");
    let s = run_text(
        &clamped(
            4,
            &format!(r#", "accuracy": {{"probes": ["O"], "relative": {tol}}}"#),
        ),
        &o,
    )
    .unwrap();
    let a = &s["accuracy"];
    assert_eq!(a["reached"], true, "{a:#}");
    let levels = a["levels"].as_array().unwrap();
    // n = 4, 6, 9, 14, ...: at least three levels (the observed order) and more DOFs each time.
    assert!(levels.len() >= 3, "{a:#}");
    let ns: Vec<f64> = levels.iter().map(|l| l["n"].as_f64().unwrap()).collect();
    assert_eq!(&ns[..3], &[4.0, 6.0, 9.0]);
    let e = &a["estimates"]["O"];
    assert_eq!(e["order_source"], "observed");
    let est = e["relative"].as_f64().unwrap();
    let w = e["value"].as_f64().unwrap();
    let truth = (w - W_REF).abs() / W_REF;
    // The estimate is below the tolerance, the true error too (within 1.5 x), and the estimate
    // brackets the true error within a factor 3 either way.
    assert!(est < tol, "{e}");
    assert!(truth < 1.5 * tol, "true error {truth}, {e}");
    assert!(
        est / truth < 3.0 && truth / est < 3.0,
        "estimate {est}, true {truth}"
    );
    // The observed order of the DMS displacements on the plate is about two.
    let p = e["order"].as_f64().unwrap();
    assert!((1.5..3.0).contains(&p), "order {p}");
    // The summary is the finest level's, its files in level_K, and the report beside them.
    assert_eq!(s["dofs"], levels.last().unwrap()["dofs"]);
    let md = std::fs::read_to_string(o.out.join("accuracy.md")).unwrap();
    assert!(md.contains("Every estimate is below the tolerance"), "{md}");
    assert!(
        o.out
            .join(format!("level_{}/levels.csv", levels.len() - 1))
            .exists()
    );
    std::fs::remove_dir_all(&o.out).ok();
}

#[test]
fn an_unreachable_probe_tolerance_is_reported_not_hidden() {
    let o = opts("capped");
    let s = run_text(
        &clamped(
            4,
            r#", "accuracy": {"probes": ["O"], "relative": 1e-6, "max_levels": 3}"#,
        ),
        &o,
    )
    .unwrap();
    let a = &s["accuracy"];
    assert_eq!(a["reached"], false);
    assert!(
        a["not_reached_reason"]
            .as_str()
            .unwrap()
            .contains("max_levels = 3"),
        "{a:#}"
    );
    assert_eq!(a["levels"].as_array().unwrap().len(), 3);
    let md = std::fs::read_to_string(o.out.join("accuracy.md")).unwrap();
    assert!(md.contains("NOT reached"), "{md}");
    std::fs::remove_dir_all(&o.out).ok();
}

#[test]
fn bad_accuracy_blocks_are_named() {
    let o = opts("bad");
    for (block, want) in [
        (
            r#"{"probes": ["O"], "relative": 0.0}"#,
            "accuracy.relative = 0",
        ),
        (
            r#"{"probes": ["O"], "relative": -1}"#,
            "accuracy.relative = -1",
        ),
        (
            r#"{"probes": ["O"], "relative": 0.01, "factor": 1.0}"#,
            "accuracy.factor = 1",
        ),
        (
            r#"{"probes": ["Q"], "relative": 0.01}"#,
            "'Q' is not a probe",
        ),
        (r#"{"probes": [], "relative": 0.01}"#, "accuracy.probes"),
        (
            r#"{"probes": ["O"], "relative": 0.01, "max_levels": 1}"#,
            "max_levels = 1",
        ),
    ] {
        let e = run_text(&clamped(4, &format!(", \"accuracy\": {block}")), &o)
            .err()
            .unwrap_or_else(|| panic!("accepted {block}"))
            .to_string();
        assert!(e.contains(want), "{block}: {e}");
    }
    // Unknown keys and non-numbers are parse errors with their position.
    let e = run_text(
        &clamped(4, r#", "accuracy": {"probes": ["O"], "relativ": 0.01}"#),
        &o,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("t.json:") && e.contains("relativ"), "{e}");
    std::fs::remove_dir_all(&o.out).ok();
}

/// Acceptance of issue 16 item 2 (65 s on one thread, so not in CI; docs/study/fidelity.md):
/// `scenes/hemisphere_hole_auto.json` with a 1 % probe tolerance stops at a mesh within 1.5 % of
/// Sze's radial displacements (A 4.067, B 8.178) and the estimate brackets the true error within
/// a factor 3.
#[test]
#[ignore]
fn hemisphere_with_a_hole_meets_a_one_percent_probe_tolerance() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/hemisphere_hole_auto.json");
    let o = opts("hemisphere");
    let s = scene::run(&scene::load(&path).unwrap(), &o).unwrap();
    let a = &s["accuracy"];
    assert_eq!(a["reached"], true, "{a:#}");
    for (p, sze) in [("A", 4.067), ("B", 8.178)] {
        let e = &a["estimates"][p];
        let v = e["value"].as_f64().unwrap();
        let truth = (v - sze).abs() / sze;
        let est = e["relative"].as_f64().unwrap();
        assert!(truth < 0.015, "{p}: {v} against {sze}");
        assert!(est < 0.01, "{p}: {e}");
        assert!(
            est / truth < 3.0 && truth / est < 3.0,
            "{p}: estimate {est}, true {truth}"
        );
    }
    std::fs::remove_dir_all(&o.out).ok();
}
