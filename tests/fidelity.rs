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
    rkdms::runner::run(&scene::parse(text, "t.json")?, o)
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
    let s = rkdms::runner::run(&scene::load(&path).unwrap(), &o).unwrap();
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

// ---- Dynamic scenes: "fidelity": {"auto": ...} ----

use rkdms::scene::dynamic::DynamicScene;

/// The shipped pendulum with E × `young_factor`, run to `t_end`, no VTK or plots.
fn pendulum(young_factor: f64, t_end: f64, fidelity: &str) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/double_pendulum.json"
    ))
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for b in v["bodies"].as_array_mut().unwrap() {
        let e = b["material"]["young"].as_f64().unwrap();
        b["material"]["young"] = (e * young_factor).into();
    }
    v["integrator"]["t_end"] = t_end.into();
    v["output"] = serde_json::json!({"csv": true, "vtk_every": 0, "plots": false});
    if !fidelity.is_empty() {
        v["fidelity"] = serde_json::from_str(fidelity).unwrap();
    }
    serde_json::to_string_pretty(&v).unwrap()
}

/// z_D(t) of a run's series.csv.
fn z_d(dir: &std::path::Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(dir.join("series.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (it, iz) = (0, head.iter().position(|h| *h == "dz").unwrap());
    lines
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (c[it], c[iz])
        })
        .collect()
}

/// max |z_a − z_b| at the times both series share (1e-9 s), and how many they share.
fn max_dz(a: &[(f64, f64)], b: &[(f64, f64)]) -> (f64, usize) {
    let mut m: f64 = 0.0;
    let mut n = 0;
    for (t, z) in a {
        if let Some((_, w)) = b.iter().find(|(s, _)| (s - t).abs() < 1e-9) {
            m = m.max((z - w).abs());
            n += 1;
        }
    }
    (m, n)
}

fn dynamic(text: &str) -> DynamicScene {
    match scene::parse(text, "p.json").unwrap() {
        scene::Scene::Dynamic(s) => s,
        _ => panic!("not dynamic"),
    }
}

#[test]
fn the_stiff_pendulum_runs_rigid_within_the_tolerance_of_the_flexible_shells() {
    // E × 1e4, 5 mm over 0.3 s: the rigid model is chosen, and its z_D stays within the
    // tolerance of the flexible n = 4 run (the independent check).
    let (tol, t) = (5e-3, 0.3);
    let o = opts("stiff_auto");
    let auto = format!(r#"{{"auto": {{"position_tolerance": {tol}, "horizon": {t}}}}}"#);
    let s = rkdms::runner::run(
        &scene::Scene::Dynamic(dynamic(&pendulum(1e4, t, &auto))),
        &o,
    )
    .unwrap();
    let f = &s["fidelity"];
    assert_eq!(f["model"], "rigid", "{f:#}");
    assert_eq!(f["met"], true);
    let est = f["estimate"].as_f64().unwrap();
    assert!(est <= tol, "{f:#}");
    let r = opts("stiff_n4");
    rkdms::runner::run(&scene::Scene::Dynamic(dynamic(&pendulum(1e4, t, ""))), &r).unwrap();
    let (dz, n) = max_dz(&z_d(&o.out), &z_d(&r.out));
    assert!(n >= 300, "{n} common samples");
    assert!(dz <= tol, "rigid against flexible n = 4: {dz}");
    // The estimate includes the rigid model's geometry error against the exact octants, which
    // the n = 4 shells share: so it is an upper bound here (2.9e-3 against 8.8e-5 m measured).
    assert!(est >= dz, "estimate {est}, measured {dz}");
    let md = std::fs::read_to_string(o.out.join("fidelity.md")).unwrap();
    assert!(md.contains("Choice: rigid bodies"), "{md}");
    for d in [&o.out, &r.out] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn a_tolerance_no_candidate_meets_is_reported_not_hidden() {
    // The default pendulum: 1e-4 m over 0.2 s is beyond n = 2 and n = 4 (they differ by
    // about 1e-2 m there); the run says so and still runs the finest candidate.
    let o = opts("unmet");
    let auto = r#"{"auto": {"position_tolerance": 1e-4, "horizon": 0.2}}"#;
    let s = rkdms::runner::run(
        &scene::Scene::Dynamic(dynamic(&pendulum(1.0, 0.2, auto))),
        &o,
    )
    .unwrap();
    let f = &s["fidelity"];
    assert_eq!(f["met"], false, "{f:#}");
    assert_eq!(f["model"], "flexible");
    assert_eq!(f["level"], 4);
    let w = f["warning"].as_str().unwrap();
    assert!(w.contains("no affordable model meets"), "{w}");
    assert!(f["estimate"].as_f64().unwrap() > 1e-4);
    // The rigid estimate is far above the tolerance for these soft shells.
    assert!(f["rigid"]["estimate"].as_f64().unwrap() > 1e-3, "{f:#}");
    let md = std::fs::read_to_string(o.out.join("fidelity.md")).unwrap();
    assert!(md.contains("**Warning:**"), "{md}");
    assert!(o.out.join("series.csv").exists());
    std::fs::remove_dir_all(&o.out).ok();
}

#[test]
fn bad_fidelity_blocks_are_named() {
    let bad = |fid: &str| -> String {
        let text = pendulum(1.0, 0.1, fid);
        match scene::parse(&text, "p.json") {
            Err(e) => e.to_string(),
            Ok(scene::Scene::Dynamic(s)) => s
                .validate()
                .err()
                .unwrap_or_else(|| panic!("accepted {fid}"))
                .to_string(),
            Ok(_) => unreachable!(),
        }
    };
    let e = bad(r#"{"automatic": {"position_tolerance": 1e-3}}"#);
    assert!(
        e.contains("p.json:") && e.contains("automatic") && e.contains("auto"),
        "{e}"
    );
    let e = bad(r#""adaptive""#);
    assert!(e.contains("adaptive") && e.contains("fixed"), "{e}");
    for (fid, want) in [
        (
            r#"{"auto": {"position_tolerance": 0}}"#,
            "fidelity.auto.position_tolerance = 0",
        ),
        (
            r#"{"auto": {"position_tolerance": -1e-3}}"#,
            "fidelity.auto.position_tolerance = -0.001",
        ),
        (
            r#"{"auto": {"position_tolerance": 1e-3, "horizon": -1}}"#,
            "fidelity.auto.horizon = -1",
        ),
        (
            r#"{"auto": {"position_tolerance": 1e-3, "levels": [4, 2]}}"#,
            "fidelity.auto.levels",
        ),
        (
            r#"{"auto": {"position_tolerance": 1e-3, "levels": []}}"#,
            "fidelity.auto.levels",
        ),
        (
            r#"{"auto": {"position_tolerance": 1e-3, "step_fraction": 1.5}}"#,
            "step_fraction = 1.5",
        ),
    ] {
        let e = bad(fid);
        assert!(e.contains(want), "{fid}: {e}");
    }
    // Non-finite: JSON has no NaN or infinity; an overflowing literal is a parse error.
    let text = pendulum(1.0, 0.1, r#"{"auto": {"position_tolerance": 0.123456}}"#)
        .replace("0.123456", "1e999");
    let e = scene::parse(&text, "p.json").err().unwrap().to_string();
    assert!(e.contains("p.json:") && e.contains("out of range"), "{e}");
    let e = bad(r#"{"auto": {"position_tolerance": 1e-3, "horizn": 1}}"#);
    assert!(e.contains("horizn"), "{e}");
    // "fixed" is today's behaviour and is accepted.
    assert!(matches!(
        scene::parse(&pendulum(1.0, 0.1, r#""fixed""#), "p.json"),
        Ok(scene::Scene::Dynamic(_))
    ));
}

/// Acceptance of issue 16 item 1, stiff pendulum (about 20 s on one thread; not in CI):
/// E × 1e4, 5 mm over 1 s picks the rigid model, whose z_D stays within 5 mm of the flexible
/// n = 4 run. The cost ratio is measured by `rkdms run` (docs/study/fidelity.md), not asserted.
#[test]
#[ignore]
fn acceptance_stiff_pendulum_over_one_second_is_rigid() {
    let (tol, t) = (5e-3, 1.0);
    let o = opts("acc_stiff");
    let auto = format!(r#"{{"auto": {{"position_tolerance": {tol}, "horizon": {t}}}}}"#);
    let s = rkdms::runner::run(
        &scene::Scene::Dynamic(dynamic(&pendulum(1e4, t, &auto))),
        &o,
    )
    .unwrap();
    assert_eq!(s["fidelity"]["model"], "rigid");
    let r = opts("acc_stiff_n4");
    rkdms::runner::run(&scene::Scene::Dynamic(dynamic(&pendulum(1e4, t, ""))), &r).unwrap();
    let (dz, n) = max_dz(&z_d(&o.out), &z_d(&r.out));
    assert!(n >= 1000 && dz <= tol, "{dz} over {n} samples");
    for d in [&o.out, &r.out] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// Acceptance of issue 16 item 1, default pendulum (about 30 s on one thread; not in CI):
/// 1 cm over 0.3 s picks a flexible level and step whose z_D is within 1 cm of the finer n = 8
/// run at 1 ms; 1 cm over 2 s is not met and the run says so.
#[test]
#[ignore]
fn acceptance_default_pendulum_flexible_choice_and_an_unmet_horizon() {
    let (tol, t) = (1e-2, 0.3);
    let o = opts("acc_default");
    let auto = format!(r#"{{"auto": {{"position_tolerance": {tol}, "horizon": {t}}}}}"#);
    let s = rkdms::runner::run(
        &scene::Scene::Dynamic(dynamic(&pendulum(1.0, t, &auto))),
        &o,
    )
    .unwrap();
    let f = &s["fidelity"];
    assert_eq!(f["model"], "flexible", "{f:#}");
    assert_eq!(f["met"], true, "{f:#}");
    let mut fine = dynamic(&pendulum(1.0, t, ""));
    fine.apply(&rkdms::scene::dynamic::Overrides {
        mesh_level: Some(8),
        ..Default::default()
    })
    .unwrap();
    let r = opts("acc_default_n8");
    rkdms::runner::run(&scene::Scene::Dynamic(fine), &r).unwrap();
    let (dz, n) = max_dz(&z_d(&o.out), &z_d(&r.out));
    assert!(n >= 10 && dz <= tol, "{dz} over {n} samples");
    let o2 = opts("acc_2s");
    let auto = r#"{"auto": {"position_tolerance": 1e-2, "horizon": 2.0}}"#;
    let s = rkdms::runner::run(
        &scene::Scene::Dynamic(dynamic(&pendulum(1.0, 2.0, auto))),
        &o2,
    )
    .unwrap();
    assert_eq!(s["fidelity"]["met"], false);
    assert!(
        s["fidelity"]["warning"]
            .as_str()
            .unwrap()
            .contains("no affordable model")
    );
    for d in [&o.out, &r.out, &o2.out] {
        std::fs::remove_dir_all(d).ok();
    }
}
