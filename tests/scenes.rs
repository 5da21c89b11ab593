//! Scene files: strict parsing with positions in errors, static runs against closed forms,
//! saved state and resume, bad input reported before any solve.

use rkdms::scene::{self, RunOptions, Scene};
use std::path::PathBuf;

fn opts(name: &str) -> RunOptions {
    let out = std::env::temp_dir().join(format!("rkdms_scene_{}_{name}", std::process::id()));
    RunOptions {
        out,
        base: PathBuf::from("."),
        progress: false,
        resume: None,
    }
}

/// The clamped quarter plate of `scenes/clamped_plate.json` on an `n × n × 2` mesh.
fn clamped(n: usize, lambda_end: f64, step: f64, extra: &str) -> String {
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
  "steps": {{"load_stepping": {{"lambda_end": {lambda_end}, "initial_increment": {step}, "max_increment": {step}{extra}}}}},
  "probes": [{{"name": "O", "point": [0.0, 0.0]}}],
  "output": {{"refine": 1}}
}}"#
    )
}

fn err(text: &str) -> String {
    match scene::parse(text, "t.json") {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn unknown_keys_and_bad_values_are_named_with_their_line() {
    let good = clamped(2, 1.0, 1.0, "");
    assert!(matches!(
        scene::parse(&good, "t.json").unwrap(),
        Scene::Static(_)
    ));
    let e = err(&good.replace("\"thickness\"", "\"thicknes\""));
    assert!(e.contains("t.json:5:") && e.contains("thicknes"), "{e}");
    let e = err(&good.replace("\"clamp\"", "\"clmp\""));
    assert!(e.contains("t.json:7:") && e.contains("clmp"), "{e}");
    let e = err(&good.replace("\"initial_increment\"", "\"initial_incr\""));
    assert!(
        e.contains("t.json:12:") && e.contains("initial_incr"),
        "{e}"
    );
    let e = err(&good.replace("\"x\"}", "\"w\"}"));
    assert!(e.contains("t.json:8:") && e.contains("`w`"), "{e}");
    let e = err("{\"analysis\": \"static\",\n \"mesh\": 3}");
    assert!(e.contains("t.json:2:"), "{e}");
    let missing = scene::load(std::path::Path::new("/nonexistent/scene.json"));
    assert!(
        missing
            .err()
            .unwrap()
            .to_string()
            .contains("/nonexistent/scene.json")
    );
}

fn run_text(text: &str, o: &RunOptions) -> rkdms::Result<serde_json::Value> {
    rkdms::runner::run(&scene::parse(text, "t.json")?, o)
}

#[test]
fn small_load_deflection_of_the_clamped_plate_converges_to_the_kirchhoff_solution() {
    // Linear regime (q̄ = 1): w/h = 0.020245 q̄ (Timoshenko & Woinowsky-Krieger). Measured with
    // this scene: relative error −18.6 % (4 × 4 × 2), −4.0 % (8 × 8), −2.4 % (10 × 10), i.e.
    // second order. A wrong boundary condition does not converge to the reference (symmetry by
    // fixing ∂u_x/∂x instead of the rotation gave 2.3375 against 2.1847 at q̄ = 375 on mesh II).
    let mut errors = Vec::new();
    for n in [4, 8] {
        let o = opts(&format!("linear{n}"));
        let s = run_text(&clamped(n, 1.0, 1.0, ""), &o).unwrap();
        let w = s["levels"].as_array().unwrap().last().unwrap()["probes"][0]["u"][2]
            .as_f64()
            .unwrap();
        errors.push(((w - 0.020245) / 0.020245).abs());
        let nodes = (n + 1) * (n + 1) + 3 * n * n + 2 * n;
        assert_eq!(s["dofs"].as_u64().unwrap() as usize, 3 * nodes);
        // Result files: one CSV row and one VTK frame per level (start + 1 step).
        let csv = std::fs::read_to_string(o.out.join("levels.csv")).unwrap();
        assert_eq!(csv.lines().count(), 3);
        assert!(
            csv.lines()
                .next()
                .unwrap()
                .starts_with("lambda,iterations,O.ux")
        );
        let pvd = std::fs::read_to_string(o.out.join("shell.pvd")).unwrap();
        assert_eq!(pvd.matches("<DataSet").count(), 2);
        assert!(o.out.join("shell_00001.vtu").exists());
        std::fs::remove_dir_all(&o.out).ok();
    }
    assert!(errors[1] < 0.05, "errors {errors:?}");
    assert!(
        errors[0] / errors[1] > 3.5,
        "rate below 1.8: errors {errors:?}"
    );
}

#[test]
fn a_stopped_run_saves_its_state_and_resumes_to_the_same_answer() {
    let full = opts("full");
    let a = run_text(&clamped(3, 200.0, 50.0, ""), &full).unwrap();
    let w_full = a["levels"].as_array().unwrap().last().unwrap()["probes"][0]["u"][2]
        .as_f64()
        .unwrap();
    // Stop after two steps (max_steps), then resume from the saved state.
    let mut part = opts("part");
    let text = clamped(3, 200.0, 50.0, ", \"max_steps\": 2");
    let e = run_text(&text, &part).err().unwrap().to_string();
    assert!(
        e.contains("state.json") && e.contains("lambda = 100"),
        "{e}"
    );
    part.resume = Some(part.out.join("state.json"));
    let b = run_text(&clamped(3, 200.0, 50.0, ""), &part).unwrap();
    let levels = b["levels"].as_array().unwrap();
    assert_eq!(levels[0]["lambda"].as_f64().unwrap(), 100.0);
    assert_eq!(
        levels[0]["iterations"].as_u64().unwrap(),
        0,
        "saved state is converged"
    );
    let w_res = levels.last().unwrap()["probes"][0]["u"][2]
        .as_f64()
        .unwrap();
    assert!(
        (w_res - w_full).abs() < 1e-9 * w_full.abs(),
        "{w_res} vs {w_full}"
    );
    // A state from another discretisation is refused.
    let mut other = opts("other");
    other.resume = part.resume.clone();
    let e = run_text(&clamped(4, 200.0, 50.0, ""), &other)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("resume: the saved state has"), "{e}");
    for o in [&full, &part, &other] {
        std::fs::remove_dir_all(&o.out).ok();
    }
}

#[test]
fn bad_models_are_reported_before_solving() {
    let o = opts("bad");
    let base = clamped(2, 1.0, 1.0, "");
    // No constraints: rigid-body modes.
    let free = base.replace(
        r#"{"clamp": {"edges": ["right", "top"]}},
    {"symmetry": {"edges": ["left"], "normal": "x"}},
    {"symmetry": {"edges": ["bottom"], "normal": "y"}}"#,
        "",
    );
    let e = run_text(&free, &o).err().unwrap().to_string();
    assert!(e.contains("rigid-body"), "{e}");
    let e = run_text(&base.replace("\"bottom\"]", "\"bottm\"]"), &o)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("'bottm'"), "{e}");
    let e = run_text(&base.replace("[0.0, 0.0]}]", "[11.0, 0.0]}]"), &o)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("probe 'O'") && e.contains("outside"), "{e}");
    let e = run_text(
        &base.replace("\"thickness\": 1.0", "\"thickness\": 0.0"),
        &o,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("thickness"), "{e}");
    let e = run_text(&base.replace("\"poisson\": 0.0", "\"poisson\": 0.5"), &o)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("Poisson"), "{e}");
    let e = run_text(&base.replace("1e-4]", "0.0]"), &o)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("no load"), "{e}");
    std::fs::remove_dir_all(&o.out).ok();
}

#[test]
fn every_shipped_scene_parses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "json") {
            scene::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn control_points_from_a_file_reproduce_the_mapped_geometry() {
    // The same plate with its reference control points written to a file and read back.
    let o = opts("cpfile");
    let text = clamped(4, 1.0, 1.0, "");
    let a = run_text(&text, &o).unwrap();
    let w_map = a["levels"][1]["probes"][0]["u"][2].as_f64().unwrap();
    let body = rkdms::scene::common::build_body(
        &serde_json::from_str(r#"{"rectangle": {"nx": 4, "ny": 4, "size": [10.0, 10.0]}}"#)
            .unwrap(),
        &serde_json::from_str(r#"{"plane": {}}"#).unwrap(),
        &Default::default(),
        &serde_json::from_str(r#"{"young": 12.0, "poisson": 0.0, "thickness": 1.0}"#).unwrap(),
        Default::default(),
        std::path::Path::new("."),
    )
    .unwrap();
    let cp = o.out.join("reference.txt");
    rkdms::scene::common::write_control_points(&cp, &body.model.x0).unwrap();
    let from_file = text.replace(
        r#""map": {"plane": {}}"#,
        &format!(
            r#""map": {{"control_points_file": {{"path": "{}"}}}}"#,
            cp.display()
        ),
    );
    let b = run_text(&from_file, &o).unwrap();
    let w_file = b["levels"][1]["probes"][0]["u"][2].as_f64().unwrap();
    assert_eq!(w_map, w_file);
    let deformed = rkdms::scene::common::read_control_points(
        &o.out.join("final_control_points.txt"),
        body.model.x0.len(),
    )
    .unwrap();
    assert!(
        deformed.iter().any(|p| p[2] > 0.01),
        "final file holds the deformed state"
    );
    // Errors name the file and line.
    std::fs::write(&cp, "0 0 0\n1 2\n").unwrap();
    let e = run_text(&from_file, &o).err().unwrap().to_string();
    assert!(
        e.contains("reference.txt:2:") && e.contains("three finite numbers"),
        "{e}"
    );
    std::fs::write(&cp, "0 0 0\n").unwrap();
    let e = run_text(&from_file, &o).err().unwrap().to_string();
    assert!(e.contains("1 control points for a mesh with"), "{e}");
    std::fs::remove_dir_all(&o.out).ok();
}

/// A strip [0, 1] × [0, 0.25] clamped at x = 0 with one load on the edge x = 1 (E = 12, ν = 0,
/// h = 0.1, so D = 1e-3 and the strip bends and stretches as a beam).
fn strip(load: &str) -> String {
    format!(
        r#"{{
  "analysis": "static",
  "mesh": {{"rectangle": {{"nx": 4, "ny": 1, "size": [1.0, 0.25]}}}},
  "map": {{"plane": {{}}}},
  "material": {{"young": 12.0, "poisson": 0.0, "thickness": 0.1}},
  "constraints": [{{"clamp": {{"edges": ["left"]}}}}],
  "loads": [{load}],
  "steps": {{"load_stepping": {{"lambda_end": 1.0, "initial_increment": 1.0}}}},
  "probes": [{{"name": "tip", "point": [1.0, 0.125]}}],
  "output": {{"vtk": false, "csv": false}}
}}"#
    )
}

#[test]
fn edge_traction_and_edge_moment_give_the_beam_solutions() {
    let o = opts("strip");
    let tip = |s: &serde_json::Value| -> Vec<f64> {
        let u = &s["levels"].as_array().unwrap().last().unwrap()["probes"][0]["u"];
        (0..3).map(|i| u[i].as_f64().unwrap()).collect()
    };
    // Tension t per unit length: St. Venant-Kirchhoff bar, (1 + e)(e + e²/2) E h = t, u = e L.
    let t = 1e-3;
    let s = run_text(
        &strip(&format!(
            r#"{{"edge_traction": {{"edges": ["right"], "force": [{t}, 0.0, 0.0]}}}}"#
        )),
        &o,
    )
    .unwrap();
    let mut e: f64 = t / 1.2;
    for _ in 0..50 {
        let g = (1.0 + e) * (e + 0.5 * e * e) * 1.2 - t;
        let dg = ((e + 0.5 * e * e) + (1.0 + e) * (1.0 + e)) * 1.2;
        e -= g / dg;
    }
    let u = tip(&s);
    assert!(
        (u[0] - e).abs() < 1e-9 * e.abs().max(1e-12) + 1e-12,
        "u = {} vs {e}",
        u[0]
    );
    assert!(u[1].abs() < 1e-12 && u[2].abs() < 1e-12);
    // End moment m per unit length, small rotation: w = m L² / (2 D) (quadratic, in the space).
    let m = 1e-6;
    let s = run_text(
        &strip(&format!(
            r#"{{"edge_moment": {{"edges": ["right"], "moment": {m}}}}}"#
        )),
        &o,
    )
    .unwrap();
    let w = tip(&s)[2];
    let exact = m / (2.0 * 1e-3);
    assert!((w.abs() - exact).abs() < 1e-4 * exact, "w = {w} vs {exact}");
    std::fs::remove_dir_all(&o.out).ok();
}

/// Centre deflection w(0)/h of a long plate of width L = 2a in cylindrical bending under a uniform
/// load, built-in edges that cannot move in-plane, ν = 0, von Kármán theory (Timoshenko &
/// Woinowsky-Krieger §3): D w'''' − N w'' = q with the membrane force N = E h ε, ε the mean of
/// ½ w'² over the span. With k² = N/D,
/// w(x) = q (L²/4 − x²)/(2N) + C (cosh kx − cosh kL/2), C = q L / (2 N k sinh(kL/2)),
/// and N is the root of N = E h ε(N) (found by bisection on log N). `qbar` = q a⁴/(D h).
fn cylindrical_bending_w0(qbar: f64, a: f64, h: f64) -> f64 {
    let (d, l) = (1.0, 2.0 * a);
    let q = qbar * d * h / a.powi(4);
    let eh = 12.0 * d / (h * h);
    let response = |n: f64| {
        let k = (n / d).sqrt();
        let c = q * l / (2.0 * n * k * (k * l / 2.0).sinh());
        // Simpson on w'² over [0, L/2] (the integrand is even).
        let m = 2000;
        let dx = l / 2.0 / m as f64;
        let mut s = 0.0;
        for i in 0..=m {
            let x = i as f64 * dx;
            let wp = -q * x / n + c * k * (k * x).sinh();
            let wgt = if i == 0 || i == m {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            s += wgt * 0.5 * wp * wp;
        }
        let eps = 2.0 * s * dx / 3.0 / l;
        let w0 = q * l * l / (8.0 * n) + c * (1.0 - (k * l / 2.0).cosh());
        (w0, eps)
    };
    let (mut lo, mut hi): (f64, f64) = (1e-12, 1e3);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if eh * response(mid).1 > mid {
            lo = mid
        } else {
            hi = mid
        }
    }
    response(lo).0 / h
}

#[test]
fn thin_strip_in_cylindrical_bending_matches_von_karman() {
    // A strip [0, a] × [0, a/4] of a thin plate (a/h = 1000, so strains and rotations are small
    // and the geometrically exact shell reduces to von Kármán's plate): symmetry at x = 0, clamped
    // at x = a, symmetry (no y-variation) on both long edges. The membrane force, found by the
    // solver from the stretching of the mid-surface, is what stiffens the plate: the linear
    // solution would give w/h = q̄/24 = 15.6 at q̄ = 375 instead of 2.62. Measured (cells-deg1),
    // worst relative error over the load levels: 4.0e-3 (10×2), 1.0e-3 (20×5); at q̄ = 375 on
    // 40×10 it is 2.3e-4 (second order).
    let (a, h): (f64, f64) = (10.0, 0.01);
    let mut errors = Vec::new();
    for (nx, ny) in [(10, 2), (20, 5)] {
        let text = format!(
            r#"{{
  "analysis": "static",
  "mesh": {{"rectangle": {{"nx": {nx}, "ny": {ny}, "size": [{a}, {b}]}}}},
  "map": {{"plane": {{}}}},
  "basis": {{"quadrature": "cells-deg1"}},
  "material": {{"young": {e}, "poisson": 0.0, "thickness": {h}}},
  "constraints": [
    {{"clamp": {{"edges": ["right"]}}}},
    {{"symmetry": {{"edges": ["left"], "normal": "x"}}}},
    {{"symmetry": {{"edges": ["bottom", "top"], "normal": "y"}}}}
  ],
  "loads": [{{"surface": {{"force": [0.0, 0.0, {q}]}}}}],
  "steps": {{"load_stepping": {{"lambda_end": 375.0, "initial_increment": 75.0, "max_increment": 75.0}}}},
  "probes": [{{"name": "O", "point": [0.0, 0.0]}}],
  "output": {{"refine": 1}}
}}"#,
            b = a / 4.0,
            e = 12.0 / (h * h * h),
            q = h / a.powi(4),
        );
        let o = opts(&format!("strip{nx}"));
        let s = run_text(&text, &o).unwrap();
        std::fs::remove_dir_all(&o.out).ok();
        let mut worst: f64 = 0.0;
        for level in s["levels"].as_array().unwrap() {
            let qbar = level["lambda"].as_f64().unwrap();
            if qbar == 0.0 {
                continue;
            }
            let w = level["probes"][0]["u"][2].as_f64().unwrap() / h;
            let want = cylindrical_bending_w0(qbar, a, h);
            worst = worst.max(((w - want) / want).abs());
        }
        let last = s["levels"].as_array().unwrap().last().unwrap();
        assert_eq!(last["lambda"].as_f64().unwrap(), 375.0);
        println!("{nx} x {ny}: worst relative error {worst:.3e}");
        errors.push(worst);
    }
    let want = cylindrical_bending_w0(375.0, a, h);
    assert!((want - 2.6213).abs() < 1e-3, "reference {want}");
    assert!(errors[1] < 2e-3, "errors {errors:?}");
    assert!(errors[0] / errors[1] > 3.0, "errors {errors:?}");
}

/// Issue 14, item 3: the narrow strip rolled by a large-rotation end moment
/// (`scenes/strip_rollup_narrow.json`) loses positive definiteness at about 84 % of the
/// full-circle moment; the run stops there with a critical-point report (load factor, softest
/// mode, how to continue) instead of a bare "not contracting" or Cholesky error.
#[test]
fn narrow_strip_rollup_reports_the_critical_point() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/strip_rollup_narrow.json");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"max_increment\": 0.02", "\"max_increment\": 0.1");
    let e = run_text(&text, &opts("narrow_strip"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("a limit or bifurcation point at lambda = 0.84"),
        "{e}"
    );
    assert!(e.contains("\"factorization\": \"lu\""), "{e}");
    // The softest mode is out of plane, mostly sideways (y): e.g. "mode x/y/z 0.010/0.950/0.040".
    let share = e.split("mode x/y/z ").nth(1).unwrap();
    let y: f64 = share.split('/').nth(1).unwrap().parse().unwrap();
    assert!(y > 0.5, "{e}");
}

/// Issue 14, item 3: the command the critical-point report gives continues the narrow strip past
/// its limit point. Arc length with LU follows the path over the top: λ falls again while the tip
/// swings sideways (the rolled strip tilts out of its plane), so the planar full circle is not on
/// the equilibrium path of the discretised strip (README, issue 14).
#[test]
fn narrow_strip_continues_past_its_limit_point_with_arc_length_and_lu() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/strip_rollup_narrow.json");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"max_increment\": 0.02", "\"max_increment\": 0.1");
    let o = opts("narrow_strip_continue");
    let e = run_text(&text, &o).unwrap_err().to_string();
    let state = o.out.join("state.json");
    assert!(e.contains(&format!("--resume {}", state.display())), "{e}");
    assert!(e.contains("\"arc_length\""), "{e}");
    let lambda_c = rkdms::scene::statics::read_state(&state).unwrap().lambda;
    // The scene with the two keys the report names, and a step limit for the test.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["factorization"] = "lu".into();
    v["steps"] = serde_json::json!({"arc_length": {"initial_length": 0.05, "max_length": 0.2,
        "lambda_end": 1.0, "max_steps": 40}});
    let o2 = RunOptions {
        resume: Some(state),
        ..opts("narrow_strip_continue_arc")
    };
    // Stops after max_steps (the path does not reach λ = 1); the levels are in levels.csv.
    let e = run_text(&v.to_string(), &o2).unwrap_err().to_string();
    assert!(e.contains("target not reached in 40 steps"), "{e}");
    let csv = std::fs::read_to_string(o2.out.join("levels.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let (lambda, uy): (Vec<f64>, Vec<f64>) = rows.iter().map(|r| (r[0], r[3])).unzip();
    let top = lambda.iter().cloned().fold(f64::MIN, f64::max);
    // Over the top within a few per mille of the reported point, then down again.
    assert!(top < lambda_c + 5e-3, "top {top} vs {lambda_c}");
    assert!(*lambda.last().unwrap() < top - 0.02, "{lambda:?}");
    // The tip moves sideways by much more than the mesh's drift on the primary path (< 0.03).
    let side = uy.iter().fold(0.0f64, |m, y| m.max(y.abs()));
    assert!(side > 0.1, "tip y {uy:?}");
}

/// The slit annular plate of `scenes/slit_annular_plate.json` runs from the scene file alone on
/// the polar map: the lifting line force at one side of the slit (tag `top`, φ = 2π) against the
/// clamped other side (`bottom`, φ = 0) lifts the free edge, the outer point B more than the
/// inner point A, monotonically along the whole path to q = 0.8. Measured (q = 0.8): 4×24×2
/// W_A = 13.34, W_B = 16.94; 8×48×2 13.67, 17.30 (README).
#[test]
fn slit_annular_plate_runs_from_its_polar_scene() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/slit_annular_plate.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let v = run_text(&text, &opts("slit_annulus")).unwrap();
    let levels = v["levels"].as_array().unwrap();
    let last = levels.last().unwrap();
    assert!(
        (last["lambda"].as_f64().unwrap() - 8.0).abs() < 1e-12,
        "{last}"
    );
    let w = |l: &serde_json::Value, name: &str| {
        l["probes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .unwrap()["along"]
            .as_f64()
            .unwrap()
    };
    let (wa, wb) = (w(last, "A"), w(last, "B"));
    assert!(0.0 < wa && wa < wb, "W_A = {wa}, W_B = {wb}");
    // Large deflection: more than the inner radius's 6 at A, and still rising.
    assert!(wa > 6.0, "W_A = {wa}");
    for pair in levels.windows(2) {
        for p in ["A", "B"] {
            assert!(w(&pair[1], p) >= w(&pair[0], p), "{p} falls: {pair:?}");
        }
    }
}
