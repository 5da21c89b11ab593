//! The mixed-integration-point Newton (`"newton": {"mixed_tangent": true}`, Magisano, Leonetti &
//! Garcea, CMAME 313 (2017)) changes only the iteration: the tangent at a state whose membrane
//! moments are those of `x` is the plain tangent, the converged answer is the plain Newton
//! answer to the solver's tolerance, and on a bending-dominated thin shell it needs fewer
//! factorizations.

use rkdms::linalg::Assembler;
use rkdms::scene::common::{BasisSpec, ControlPoints, MapSpec, MaterialSpec, MeshSpec, build_body};
use rkdms::scene::{self, RunOptions};
use rkdms::shell::assumed::MembraneStrain;
use serde_json::Value;
use std::path::{Path, PathBuf};

#[test]
fn the_tangent_at_the_iterates_own_membrane_state_is_the_plain_tangent() {
    let mesh: MeshSpec =
        serde_json::from_str(r#"{"rectangle": {"nx": 3, "ny": 3, "size": [0.8, 0.6]}}"#).unwrap();
    let map: MapSpec = serde_json::from_str(r#"{"cylinder": {"radius": 0.7}}"#).unwrap();
    for law in ["svk", "hencky"] {
        let basis = BasisSpec {
            quadrature: Some("proj1-deg2".into()),
            membrane_strain: MembraneStrain::Regge1,
            ..Default::default()
        };
        let mat: MaterialSpec = serde_json::from_str(&format!(
            r#"{{"young": 1000.0, "poisson": 0.3, "thickness": 0.02, "membrane_law": "{law}"}}"#
        ))
        .unwrap();
        let b = build_body(
            &mesh,
            &map,
            &basis,
            &mat,
            ControlPoints::QuasiInterpolant,
            Path::new("."),
        )
        .unwrap();
        let m = &b.model;
        // A large deformation, and a correction dx: the state linearised along dx = 0 is the
        // iterate's own; along dx ≠ 0 it differs from the moments of x + dx by the quadratic term.
        let x: Vec<[f64; 3]> =
            m.x0.iter()
                .map(|p| {
                    [
                        1.1 * p[0] + 0.1 * p[1] * p[1],
                        p[1],
                        p[2] + 0.3 * p[0] * p[0],
                    ]
                })
                .collect();
        let zero = vec![[0.0; 3]; x.len()];
        let own = m.linearised_membrane_state(&x, &zero).unwrap();
        let mut a1 = Assembler::new(m.pattern().clone());
        let mut a2 = Assembler::new(m.pattern().clone());
        let mut f1 = vec![0.0; 3 * x.len()];
        let mut f2 = vec![0.0; 3 * x.len()];
        m.tangent(&x, &mut a1, &mut f1).unwrap();
        m.tangent_with_membrane_state(&x, 0.0, &own, &mut a2, &mut f2)
            .unwrap();
        let (k1, k2) = (a1.matrix().val(), a2.matrix().val());
        let scale = k1.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = k1
            .iter()
            .zip(k2)
            .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
        assert!(diff <= 1e-14 * scale, "{law}: {diff:e} of {scale:e}");
        // Along a real correction the state is the linear prediction, not the new strain.
        let dx: Vec<[f64; 3]> =
            m.x0.iter()
                .map(|p| [0.0, 0.05 * p[0], 0.2 * p[0] * p[1]])
                .collect();
        let x1: Vec<[f64; 3]> = x
            .iter()
            .zip(&dx)
            .map(|(a, d)| [a[0] + d[0], a[1] + d[1], a[2] + d[2]])
            .collect();
        let lin = m.linearised_membrane_state(&x, &dx).unwrap();
        let new = m.linearised_membrane_state(&x1, &zero).unwrap();
        let gap = lin
            .iter()
            .zip(&new)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs()))
            .fold(0.0f64, f64::max);
        assert!(
            gap > 1e-6,
            "{law}: the prediction equals the new strain ({gap:e})"
        );
    }
}

fn run(text: &str, tag: &str) -> Value {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("rkdms_mixed_{tag}_{}", std::process::id()));
    let opts = RunOptions {
        out: out.clone(),
        base: root.join("scenes"),
        progress: false,
        resume: None,
    };
    let s = rkdms::runner::run(&scene::parse(text, "t.json").unwrap(), &opts).unwrap();
    std::fs::remove_dir_all(&out).ok();
    s
}

/// The shipped hemisphere with a hole (R/t = 250) on 8×8×2 with the projected curvature and the
/// Regge membrane, with and without the mixed tangent.
#[test]
fn mixed_tangent_gives_the_same_answer_with_fewer_factorizations_on_the_hemisphere() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenes/hemisphere_hole.json")).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    v["mesh"]["rectangle"]["nx"] = 8.into();
    v["mesh"]["rectangle"]["ny"] = 8.into();
    v["basis"] = serde_json::json!({"quadrature": "proj1-deg2", "membrane_strain": "regge1"});
    v.as_object_mut().unwrap().remove("output");
    v["newton"]["mixed_tangent"] = false.into();
    let plain = run(&v.to_string(), "plain");
    v["newton"]["mixed_tangent"] = true.into();
    let mixed = run(&v.to_string(), "mixed");
    let probes = |s: &Value| -> Vec<f64> {
        let last = s["levels"].as_array().unwrap().last().unwrap();
        assert_eq!(last["lambda"].as_f64().unwrap(), 1.0);
        last["probes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["along"].as_f64().unwrap())
            .collect()
    };
    let (a, b) = (probes(&plain), probes(&mixed));
    for (p, q) in a.iter().zip(&b) {
        assert!((p - q).abs() <= 1e-7 * p.abs(), "{a:?} vs {b:?}");
    }
    let (fp, fm) = (
        plain["factorizations"].as_u64().unwrap(),
        mixed["factorizations"].as_u64().unwrap(),
    );
    println!("factorizations: plain {fp}, mixed {fm}; probes {a:?} / {b:?}");
    assert!(fm < fp, "mixed {fm} not below plain {fp}");
}

/// The default is on: chosen by `scripts/mixed_tangent_compare.py` (docs/study/mixed_tangent.md),
/// never more factorizations than plain Newton on the shipped static scenes.
#[test]
fn the_mixed_tangent_is_the_default() {
    assert!(rkdms::solver::NewtonParams::default().mixed_tangent);
    let p: rkdms::solver::NewtonParams = serde_json::from_str("{}").unwrap();
    assert!(p.mixed_tangent);
}
