//! Loads in the linear range (issue 14, item 1): each paper case with its loads scaled by 1e-9
//! and 1e-6 converges in one load step in at most 3 Newton iterations, the two answers scaled
//! back agree to 1e-3, and what differs (geometric nonlinearity) shrinks with the scale.
//!
//! The plate with a hole is checked at 1e-8 instead of 1e-9: its design load is a membrane
//! strain of 1e-3, so 1e-9 is a strain of 1e-12, and the strain of `x = X + u` with |X| ≈ 2 has a
//! round-off of about 1e-15 (a relative noise of 1e-3 in every correction, which no convergence
//! test can remove; the element would have to form strains from ∇u).
//!
//! Coarse meshes and the default quadrature (cells-deg2) keep it short.

use rkdms::scene::{self, RunOptions, Scene};
use serde_json::{Value, json};
use std::path::PathBuf;

/// The paper cases as scenes: (name, smallest and largest load scale, scene with its design load
/// at λ = 1).
fn cases() -> Vec<(&'static str, f64, f64, Value)> {
    let read = |f: &str| -> Value {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(f);
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let mut hemi = read("hemisphere_hole.json");
    hemi["mesh"]["rectangle"]["nx"] = json!(8);
    hemi["mesh"]["rectangle"]["ny"] = json!(8);
    let mut cyl = read("pullout_cylinder.json");
    cyl["mesh"]["rectangle"]["nx"] = json!(8);
    cyl["mesh"]["rectangle"]["ny"] = json!(8);
    let mut plate = read("clamped_plate.json");
    plate["mesh"]["rectangle"]["nx"] = json!(4);
    plate["mesh"]["rectangle"]["ny"] = json!(4);
    // The scene's λ is q̄ per 1e-4 of q; the paper's final load is q̄ = 375.
    plate["loads"][0]["surface"]["force"] = json!([0.0, 0.0, 375e-4]);
    // Plate with a hole (paper §5.1) as a flat shell: tension 1 on the right edge, symmetry on
    // the left and bottom, w = 0 on the outer edges (the in-plane problem does not bend).
    let hole = json!({
        "analysis": "static",
        "mesh": {"plate_with_hole": {"n": 4, "radius": 0.5, "side": 2.0}},
        "map": {"plane": {}},
        "material": {"young": 1000.0, "poisson": 0.3, "thickness": 0.1},
        "constraints": [
            {"symmetry": {"edges": ["left"], "normal": "x"}},
            {"symmetry": {"edges": ["bottom"], "normal": "y"}},
            {"fix": {"edges": ["right", "top"], "components": ["z"]}}
        ],
        "loads": [{"edge_traction": {"edges": ["right"], "force": [0.1, 0.0, 0.0]}}],
        "probes": [
            {"name": "H", "point": [0.0, 0.5]},
            {"name": "R", "point": [2.0, 2.0]}
        ]
    });
    vec![
        ("hemisphere-hole 8x8x2", 1e-9, 1e-3, hemi),
        ("pull-out-cylinder 8x8x2", 1e-9, 1e-3, cyl),
        ("clamped-plate 4x4x2", 1e-9, 1e-3, plate),
        // Its nonlinearity at 1e-3 (a strain of 1e-6) is below the round-off at 1e-8.
        ("plate-hole 4", 1e-8, 1.0, hole),
    ]
}

/// Loads × `scale`, one load step to λ = 1, default Newton settings.
fn scaled(base: &Value, scale: f64) -> Value {
    let mut s = base.clone();
    for l in s["loads"].as_array_mut().unwrap() {
        let body = l.as_object_mut().unwrap().values_mut().next().unwrap();
        let f = body["force"].as_array_mut().unwrap();
        for c in f.iter_mut() {
            *c = json!(c.as_f64().unwrap() * scale);
        }
    }
    let obj = s.as_object_mut().unwrap();
    obj.remove("newton");
    obj.insert(
        "steps".into(),
        json!({"load_stepping": {"lambda_end": 1.0, "initial_increment": 1.0,
                                 "max_increment": 1.0, "min_increment": 0.5}}),
    );
    obj.insert("output".into(), json!({"vtk": false, "csv": false}));
    s
}

/// (Newton iterations of the step, probe displacements divided by `scale`).
fn solve(name: &str, base: &Value, scale: f64) -> (usize, Vec<[f64; 3]>) {
    let text = serde_json::to_string(&scaled(base, scale)).unwrap();
    let Scene::Static(sc) = scene::parse(&text, "t.json").unwrap() else {
        panic!("not static")
    };
    let out = std::env::temp_dir().join(format!(
        "rkdms_linear_range_{}_{}",
        std::process::id(),
        name.replace(' ', "_")
    ));
    let opts = RunOptions {
        out: out.clone(),
        base: PathBuf::from("."),
        progress: false,
        resume: None,
    };
    let summary = rkdms::runner::run(&scene::Scene::Static(sc), &opts)
        .unwrap_or_else(|e| panic!("{name} at load scale {scale:e}: {e}"));
    let _ = std::fs::remove_dir_all(&out);
    let levels = summary["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 2, "{name}: one step: {levels:?}");
    let last = &levels[1];
    assert_eq!(last["lambda"].as_f64(), Some(1.0));
    let u = last["probes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let u = p["u"].as_array().unwrap();
            [0, 1, 2].map(|k| u[k].as_f64().unwrap() / scale)
        })
        .collect();
    (last["iterations"].as_u64().unwrap() as usize, u)
}

/// Largest probe difference relative to the largest probe displacement.
fn rel_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let big = b.iter().map(norm).fold(0.0, f64::max);
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| norm(&[x[0] - y[0], x[1] - y[1], x[2] - y[2]]))
        .fold(0.0, f64::max);
    d / big
}

#[test]
fn paper_cases_converge_in_the_linear_range_and_scale_linearly() {
    for (name, small, large, base) in cases() {
        let (it9, u9) = solve(name, &base, small);
        let (it6, u6) = solve(name, &base, 1e-6);
        let (it3, u3) = solve(name, &base, large);
        let d6 = rel_diff(&u6, &u9);
        let d3 = rel_diff(&u3, &u9);
        eprintln!(
            "{name}: iterations {it9} ({small:e}) {it6} (1e-6) {it3} ({large:e}); scaled-back \
             difference to {small:e}: {d6:.3e} (1e-6), {d3:.3e} ({large:e})"
        );
        assert!(it9 <= 3 && it6 <= 3, "{name}: {it9}, {it6} iterations");
        assert!(d6 <= 1e-3, "{name}: 1e-6 vs 1e-9 differ by {d6:e}");
        // What differs is geometric nonlinearity, which grows with the load: about 1000× from
        // 1e-6 to 1e-3 for a quadratic term, less where the round-off of the 1e-9 answer
        // (≈ 4e-6 on the hemisphere) is part of d6.
        assert!(
            d3 >= 100.0 * d6,
            "{name}: {d3:e} ({large:e}) vs {d6:e} (1e-6)"
        );
    }
}
