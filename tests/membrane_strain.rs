//! Acid tests of the assumed membrane strains (`shell::assumed`): force = ∇energy and tangent =
//! ∇force by finite differences at a large deformation, zero force under rigid motion, the
//! membrane and bending patch tests, and the count of zero-energy modes of free patches.

use rkdms::linalg::Assembler;
use rkdms::scene::common::{
    BasisSpec, Body, ControlPoints, MapSpec, MaterialSpec, MeshSpec, build_body,
};
use rkdms::shell::assumed::MembraneStrain;
use std::path::Path;

const VARIANTS: [MembraneStrain; 4] = [
    MembraneStrain::Regge1,
    MembraneStrain::L2P1,
    MembraneStrain::L2P0,
    MembraneStrain::Regge1Stab,
];

/// The rules with which both patch tests must pass: `cells-deg1`, the one point per knot cell of
/// `cells-centroid`, and the three points per triangle of the projected curvature rules (the
/// membrane of the assumed strains no longer needs the table's points for its moments; the
/// projected second derivatives reproduce constant curvature).
const RULES: [&str; 4] = ["cells-deg1", "cells-centroid", "proj1-deg2", "proj0-deg2"];

fn body_with(map: &str, n: usize, membrane: MembraneStrain, law: &str, rule: &str) -> Body {
    let mesh: MeshSpec = serde_json::from_str(&format!(
        r#"{{"rectangle": {{"nx": {n}, "ny": {n}, "size": [0.8, 0.6]}}}}"#
    ))
    .unwrap();
    let map: MapSpec = serde_json::from_str(map).unwrap();
    let basis = BasisSpec {
        quadrature: Some(rule.into()),
        membrane_strain: membrane,
        ..Default::default()
    };
    let mat: MaterialSpec = serde_json::from_str(&format!(
        r#"{{"young": 1000.0, "poisson": 0.3, "thickness": 0.02, "membrane_law": "{law}"}}"#
    ))
    .unwrap();
    build_body(
        &mesh,
        &map,
        &basis,
        &mat,
        ControlPoints::QuasiInterpolant,
        Path::new("."),
    )
    .unwrap()
}

const PLANE: &str = r#"{"plane": {}}"#;
const CYL: &str = r#"{"cylinder": {"radius": 0.7}}"#;

/// A large smooth deformation of the reference control points (stretch, bend, twist).
fn deformed(x0: &[[f64; 3]], amp: f64) -> Vec<[f64; 3]> {
    x0.iter()
        .map(|p| {
            let (x, y, z) = (p[0], p[1], p[2]);
            [
                x + amp * (0.3 * x + 0.2 * y * y),
                y + amp * (0.1 * x * y - 0.15 * y),
                z + amp * (0.5 * x * x - 0.3 * x * y + 0.2 * (3.0 * y).sin()),
            ]
        })
        .collect()
}

fn force(b: &Body, x: &[[f64; 3]]) -> Vec<f64> {
    let mut f = vec![0.0; 3 * x.len()];
    b.model.internal_force(x, &mut f);
    f
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

#[test]
fn force_and_tangent_are_the_derivatives_of_the_energy() {
    // Every variant with cells-deg1, and the assumed strains with the projected curvature rule.
    let cases = VARIANTS.map(|v| (v, "cells-deg1")).into_iter().chain([
        (MembraneStrain::Regge1, "proj1-deg2"),
        (MembraneStrain::L2P1, "proj1-deg2"),
    ]);
    for law in ["svk", "biot", "hencky"] {
        for (v, rule) in cases.clone() {
            let b = body_with(CYL, 2, v, law, rule);
            let x = deformed(&b.model.x0, 0.4);
            let f = force(&b, &x);
            let mut asm = Assembler::new(b.model.pattern().clone());
            let mut ft = vec![0.0; f.len()];
            let e = b.model.tangent(&x, &mut asm, &mut ft).unwrap();
            assert!(
                (e - b.model.energy(&x)).abs() <= 1e-12 * e.abs(),
                "{v} {law}"
            );
            assert!(
                max_abs(&f.iter().zip(&ft).map(|(a, b)| a - b).collect::<Vec<_>>())
                    <= 1e-12 * max_abs(&f)
            );
            let k = rkdms::linalg::eigen::sparse_to_dense(asm.matrix());
            let n = f.len();
            let hstep = 1e-6;
            let (mut ef, mut ek) = (0.0f64, 0.0f64);
            for i in (0..n).step_by(5) {
                let (a, c) = (i / 3, i % 3);
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[a][c] += hstep;
                xm[a][c] -= hstep;
                let fd_e = (b.model.energy(&xp) - b.model.energy(&xm)) / (2.0 * hstep);
                ef = ef.max((fd_e - f[i]).abs());
                let (fp, fm) = (force(&b, &xp), force(&b, &xm));
                for j in 0..n {
                    let fd_k = (fp[j] - fm[j]) / (2.0 * hstep);
                    ek = ek.max((fd_k - k[(j, i)]).abs());
                }
            }
            let (sf, sk) = (max_abs(&f), k.iter().fold(0.0f64, |a, x| a.max(x.abs())));
            println!(
                "{v} {rule} {law}: |FD(E) - f| / |f| = {:.1e}, |FD(f) - K| / |K| = {:.1e}",
                ef / sf,
                ek / sk
            );
            assert!(ef <= 1e-6 * sf, "{v} {law}: force vs energy {}", ef / sf);
            assert!(ek <= 1e-6 * sk, "{v} {law}: tangent vs force {}", ek / sk);
            // Symmetric.
            let asym = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .fold(0.0f64, |a, (i, j)| a.max((k[(i, j)] - k[(j, i)]).abs()));
            assert!(asym <= 1e-12 * sk, "{v} {law}: asymmetry {}", asym / sk);
        }
    }
}

#[test]
fn rigid_motions_give_zero_force() {
    for (v, rule) in VARIANTS
        .map(|v| (v, "cells-deg1"))
        .into_iter()
        .chain([(MembraneStrain::Regge1, "proj1-deg2")])
    {
        let b = body_with(CYL, 3, v, "svk", rule);
        let (c, s) = (0.6f64.cos(), 0.6f64.sin());
        let x: Vec<[f64; 3]> = b
            .model
            .x0
            .iter()
            .map(|p| {
                [
                    c * p[0] - s * p[2] + 0.3,
                    p[1] - 1.0,
                    s * p[0] + c * p[2] + 2.0,
                ]
            })
            .collect();
        // At the reference itself the moments vanish exactly (formed from x − X, no
        // cancellation): a start state with round-off forces would not be in equilibrium.
        assert!(
            force(&b, &b.model.x0).iter().all(|&v| v == 0.0),
            "{v} {rule}: nonzero force at the reference"
        );
        let f = force(&b, &x);
        // Scale: the force of a 1 % stretch.
        let st: Vec<[f64; 3]> = b
            .model
            .x0
            .iter()
            .map(|p| [1.01 * p[0], p[1], p[2]])
            .collect();
        let scale = max_abs(&force(&b, &st));
        assert!(
            max_abs(&f) <= 1e-11 * scale,
            "{v} {rule}: {}",
            max_abs(&f) / scale
        );
    }
}

/// Interior functions of a flat patch: those whose support does not reach the boundary.
fn interior(b: &Body) -> Vec<usize> {
    let nodes = b.model.num_nodes();
    let mut on_boundary = vec![false; nodes];
    let tab = &b.model.table;
    let mesh = b.basis().mesh();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for v in &mesh.vertices {
        lo = [lo[0].min(v.x), lo[1].min(v.y)];
        hi = [hi[0].max(v.x), hi[1].max(v.y)];
    }
    for t in 0..tab.num_elements() {
        let tri = mesh.triangle_points(t);
        let touches = tri.iter().any(|p| {
            (p.x - lo[0]).abs() < 1e-12
                || (p.x - hi[0]).abs() < 1e-12
                || (p.y - lo[1]).abs() < 1e-12
                || (p.y - hi[1]).abs() < 1e-12
        });
        if touches {
            for &a in &tab.elem_nodes[t] {
                on_boundary[a as usize] = true;
            }
        }
    }
    (0..nodes).filter(|&a| !on_boundary[a]).collect()
}

#[test]
fn membrane_and_bending_patch_tests_pass() {
    for (v, rule) in VARIANTS
        .iter()
        .copied()
        .chain([MembraneStrain::Exact])
        .flat_map(|v| RULES.map(|r| (v, r)))
        // The projected rules integrate the exact strain's membrane terms with their few points
        // only: they are meant for the assumed membrane strains, whose moments are exact.
        .filter(|&(v, r)| !(v == MembraneStrain::Exact && r.starts_with("proj")))
    {
        let b = body_with(PLANE, 4, v, "svk", rule);
        let inside = interior(&b);
        assert!(inside.len() >= 4);
        // Membrane: a homogeneous finite deformation x = F X + c (constant Green–Lagrange strain).
        let x: Vec<[f64; 3]> = b
            .model
            .x0
            .iter()
            .map(|p| {
                [
                    0.3 + 1.2 * p[0] - 0.2 * p[1],
                    -0.1 + 0.15 * p[0] + 0.9 * p[1],
                    0.1 * p[0] + 0.05 * p[1],
                ]
            })
            .collect();
        let f = force(&b, &x);
        let scale = max_abs(&f);
        let r = inside
            .iter()
            .flat_map(|&a| {
                let f = &f;
                (0..3).map(move |c| f[3 * a + c].abs())
            })
            .fold(0.0, f64::max);
        assert!(
            r <= 1e-12 * scale,
            "{v}, {rule}: membrane patch residual {:.2e}",
            r / scale
        );
        // Bending (linear range): a small quadratic deflection w has constant curvature.
        let eps = 1e-7;
        // The quasi-interpolant of the quadratic (exact for quadratics) as the deflection.
        let cw = b.basis().quasi_interpolate(&|p| {
            (
                p.x * p.x + 0.5 * p.x * p.y + 2.0 * p.y * p.y - p.x + 0.2,
                [2.0 * p.x + 0.5 * p.y - 1.0, 0.5 * p.x + 4.0 * p.y],
                [2.0, 0.5, 4.0],
            )
        });
        let x: Vec<[f64; 3]> = b
            .model
            .x0
            .iter()
            .zip(&cw)
            .map(|(p, w)| [p[0], p[1], eps * w])
            .collect();
        let f = force(&b, &x);
        let scale = max_abs(&f);
        let r = inside
            .iter()
            .map(|&a| f[3 * a + 2].abs())
            .fold(0.0, f64::max);
        // Linear range: the membrane strain of the deflection is O(ε²), relative O(ε).
        assert!(
            r <= 1e-6 * scale,
            "{v}, {rule}: bending patch residual {:.2e}",
            r / scale
        );
    }
}

/// Eigenvalues of K v = λ M v at the reference of a free patch (K the shell tangent at x0, M the
/// consistent mass), ascending.
fn free_spectrum(b: &Body) -> Vec<f64> {
    let n = b.model.num_dofs();
    let mut asm = Assembler::new(b.model.pattern().clone());
    let mut f = vec![0.0; n];
    b.model.tangent(&b.model.x0, &mut asm, &mut f).unwrap();
    let k = rkdms::linalg::eigen::sparse_to_dense(asm.matrix());
    // The mass with its own exact rule (a projected rule's few points would under-integrate it).
    let mass_table = b
        .basis
        .table(&rkdms::quadrature::Rule::Cells { degree: 4 })
        .unwrap();
    let mass = rkdms::dynamics::mass::MassMatrix::new(&b.model, &mass_table, 1.0).unwrap();
    let mut m = nalgebra::DMatrix::zeros(n, n);
    let mut e = vec![0.0; n];
    let mut y = vec![0.0; n];
    for j in 0..n {
        e.iter_mut().for_each(|v| *v = 0.0);
        e[j] = 1.0;
        mass.apply(&e, &mut y);
        for i in 0..n {
            m[(i, j)] = y[i];
        }
    }
    let mut ev = rkdms::linalg::generalized_eigenvalues_dense(&k, &m).unwrap();
    ev.sort_by(f64::total_cmp);
    ev
}

#[test]
fn free_patches_have_exactly_the_six_rigid_zero_energy_modes() {
    for (name, map) in [("flat plate", PLANE), ("curved patch", CYL)] {
        for (v, rule) in MembraneStrain::ALL
            .iter()
            .flat_map(|&v| RULES.map(|r| (v, r)))
        {
            let b = body_with(map, 3, v, "svk", rule);
            let ev = free_spectrum(&b);
            let top = ev.last().copied().unwrap();
            // Rigid modes sit at round-off (|λ| ~ 1e-12 λ_max); the softest elastic bending
            // mode of these patches at ~1e-6 λ_max. Threshold between them: 1e-9 λ_max.
            let zero = ev.iter().filter(|l| l.abs() < 1e-9 * top).count();
            println!(
                "{name}, {v}, {rule}: {zero} modes below 1e-9 λ_max; λ_6 = {:.2e}, λ_7 = {:.2e} (λ_max = {top:.2e})",
                ev[5] / top,
                ev[6] / top
            );
            if v == MembraneStrain::L2P0 {
                // The failure of the constant projection (6 V constraints): spurious modes,
                // measured 47 on the flat and 22 on the curved patch.
                assert!(zero > 12, "{name}, {v}, {rule}: {zero}");
            } else {
                assert_eq!(zero, 6, "{name}, {v}, {rule}");
                // The softest elastic mode: ~1e-5 λ_max with the exact curvature and its linear
                // projection; the constant projection (3 constraints per triangle) leaves a
                // near-zero bending mode on the flat plate (measured 2.2e-9 λ_max).
                if rule == "proj0-deg2" && name == "flat plate" {
                    assert!(
                        ev[6] < 1e-7 * top,
                        "{name}, {v}, {rule}: λ_7 {}",
                        ev[6] / top
                    );
                } else {
                    assert!(
                        ev[6] > 1e-6 * top,
                        "{name}, {v}, {rule}: λ_7 {}",
                        ev[6] / top
                    );
                }
            }
        }
    }
}

/// The library default membrane strain and its default rule are what the committed membrane
/// study (`rkdms study membrane --quick --quadrature proj1-deg2 …`, docs/study/membrane/proj1)
/// chose from its rows, and the study's own rule picks the same variant again from them.
#[test]
fn library_default_is_the_membrane_study_choice() {
    use rkdms::study::membrane::{StudyRow, choice};
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/study/membrane/proj1/membrane.json"
    ))
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let default = MembraneStrain::default();
    assert_eq!(v["choice"].as_str(), Some(default.name()));
    let command = v["command"].as_str().unwrap();
    assert!(
        command.contains(&format!("--quadrature {}", default.default_rule())),
        "{command}"
    );
    let rows: Vec<StudyRow> = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| StudyRow {
            case: r["case"].as_str().unwrap().into(),
            variant: r["variant"].as_str().unwrap().into(),
            mesh: r["mesh"].as_str().unwrap().into(),
            dofs: r["dofs"].as_u64().unwrap() as usize,
            error: r["error"].as_f64().unwrap_or(f64::NAN),
            seconds: r["seconds"].as_f64().unwrap_or(f64::NAN),
            failure: r["failure"].as_str().map(String::from),
        })
        .collect();
    assert!(rows.iter().any(|r| r.variant == "exact"));
    assert_eq!(choice(&rows).as_deref(), Some(default.name()));
}
