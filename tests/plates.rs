//! Linear plates and membranes on the bases against closed-form solutions: convergence, exact
//! boundary conditions, patch tests and the free-plate spectrum (issue 2 acid tests).
use rkdms::basis::dms::Dms;
use rkdms::basis::evaluate;
use rkdms::basis::knots::KnotParams;
use rkdms::geom::Vec2;
use rkdms::mesh::generate::{Diagonal, rectangle};
use rkdms::plate::exact::{CLAMPED_SQUARE_CENTRE, navier_uniform};
use rkdms::plate::kirchhoff::{BcMethod, Support, solve};
use rkdms::quadrature::Rule;
use rkdms::study::basis::{
    BasisKind, Built, Config, free_plate_modes, patch_residuals, solve_problem,
};

fn cfg(basis: BasisKind, offset: f64, rule: &str) -> Config {
    Config {
        membrane: rkdms::shell::assumed::MembraneStrain::Exact,
        basis,
        offset,
        quadrature: rule.parse().unwrap(),
    }
}

fn rate(e1: f64, e2: f64) -> f64 {
    (e1 / e2).log2()
}

#[test]
fn dms_plates_converge_at_second_order() {
    let c = cfg(BasisKind::Dms, 0.4, "cells-deg2");
    for problem in ["ss-plate", "clamped-plate"] {
        let r8 = solve_problem(&c, problem, 8);
        let r16 = solve_problem(&c, problem, 16);
        let (e8, e16) = (r8.error.unwrap(), r16.error.unwrap());
        assert!(e16 < 0.05, "{problem}: error {e16} on 16x16x2");
        assert!(
            rate(e8, e16) > 1.8,
            "{problem}: rate {} ({e8} -> {e16})",
            rate(e8, e16)
        );
    }
}

#[test]
fn navier_reference_matches_timoshenko() {
    let w = navier_uniform(&Vec2::new(0.5, 0.5), 1.0, 1.0, 1.0);
    assert!((w - 0.00406235).abs() < 1e-8);
}

#[test]
fn clamped_conditions_hold_along_the_whole_edge() {
    let mesh = rectangle(6, 6, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let dms = Dms::new(
        mesh.clone(),
        &KnotParams {
            offset: 0.25,
            ..Default::default()
        },
    )
    .unwrap();
    let table =
        rkdms::basis::table::BasisTable::build(&dms, None, &"cells-deg2".parse::<Rule>().unwrap())
            .unwrap();
    let supports: Vec<(u32, Support)> = (0..4).map(|t| (t, Support::Clamped)).collect();
    let (c, stats) = solve(&dms, &table, 1.0, 0.3, &supports, BcMethod::Trace, &|_| 1.0).unwrap();
    assert!(
        stats.constraint_rank < stats.constraint_rows,
        "redundant rows are expected and removed"
    );
    let wc = evaluate(&dms, &c, &Vec2::new(0.5, 0.5)).unwrap().0;
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..200 {
        let s = (k as f64 + 0.37) / 200.0;
        for (p, n) in [
            (Vec2::new(s, 0.0), Vec2::new(0.0, -1.0)),
            (Vec2::new(1.0, s), Vec2::new(1.0, 0.0)),
            (Vec2::new(s, 1.0), Vec2::new(0.0, 1.0)),
            (Vec2::new(0.0, s), Vec2::new(-1.0, 0.0)),
        ] {
            let (w, g, _) = evaluate(&dms, &c, &p).unwrap();
            worst.0 = worst.0.max(w.abs());
            worst.1 = worst.1.max((g[0] * n.x + g[1] * n.y).abs());
        }
    }
    assert!(
        worst.0 < 1e-12 * wc && worst.1 < 1e-11 * wc,
        "boundary residuals {worst:?} (w_c = {wc})"
    );
    // A conforming C¹ discretisation is stiff on coarse meshes: 0 < w_c < exact. Measured
    // w_c / exact = 0.601503 on this 6×6×2 mesh (offset 0.25, cells-deg2); bound: that value
    // within 0.5 % (a 2 % change of the bending stiffness moves it by 2 %).
    let ratio = wc / CLAMPED_SQUARE_CENTRE;
    println!("w_c / exact = {ratio:.6}");
    assert!(
        (ratio / 0.601503 - 1.0).abs() < 5e-3,
        "w_c = {wc}, ratio {ratio}"
    );
}

#[test]
fn fixing_boundary_coefficients_is_not_enough_for_dms() {
    // dms.md §7: interior DMS functions reach the boundary trace.
    let mesh = rectangle(6, 6, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let dms = Dms::new(
        mesh,
        &KnotParams {
            offset: 0.25,
            ..Default::default()
        },
    )
    .unwrap();
    let table =
        rkdms::basis::table::BasisTable::build(&dms, None, &"cells-deg2".parse::<Rule>().unwrap())
            .unwrap();
    let supports: Vec<(u32, Support)> = (0..4).map(|t| (t, Support::SimplySupported)).collect();
    let (c, _) = solve(&dms, &table, 1.0, 0.3, &supports, BcMethod::Nodal, &|_| 1.0).unwrap();
    let wc = evaluate(&dms, &c, &Vec2::new(0.5, 0.5)).unwrap().0;
    let w_edge = evaluate(&dms, &c, &Vec2::new(0.5, 0.0)).unwrap().0;
    assert!(
        w_edge.abs() > 1e-3 * wc,
        "nodal BC unexpectedly exact: w(edge) = {w_edge}, w_c = {wc}"
    );
}

#[test]
fn patch_tests_pass_with_cell_integration_and_fail_with_the_paper_rule() {
    let mesh = rectangle(6, 6, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    for offset in [0.08, 0.4] {
        let built = Built::new(&cfg(BasisKind::Dms, offset, "cells-deg2"), mesh.clone()).unwrap();
        // One point per cell sub-triangle suffices: on each cell the membrane integrand of the
        // patch test is linear and the bending integrand constant.
        for rule in ["cells-deg2", "cells-deg1"] {
            let t = built.table(&rule.parse().unwrap()).unwrap();
            let (m, b) = patch_residuals(built.basis(), &t).unwrap();
            assert!(m < 1e-12 && b < 1e-12, "DMS ρ={offset} {rule}: {m:e} {b:e}");
        }
        let t = built.table(&"paper".parse().unwrap()).unwrap();
        let (m, b) = patch_residuals(built.basis(), &t).unwrap();
        assert!(
            m > 1e-5 && b > 1e-5,
            "DMS ρ={offset} paper rule passes unexpectedly: {m:e} {b:e}"
        );
    }
    // RKDMS is rational: no rule passes exactly, the paper rule least of all.
    let built = Built::new(&cfg(BasisKind::Rkdms, 0.08, "paper"), mesh).unwrap();
    let t = built.table(&"paper".parse().unwrap()).unwrap();
    let (m, b) = patch_residuals(built.basis(), &t).unwrap();
    assert!(m > 1e-5 || b > 1e-5, "RKDMS paper rule: {m:e} {b:e}");
}

#[test]
fn free_plate_has_exactly_three_rigid_modes_with_exact_integration() {
    let mesh = rectangle(4, 4, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let built = Built::new(&cfg(BasisKind::Dms, 0.25, "cells-deg2"), mesh.clone()).unwrap();
    let k = built.table(&"cells-deg2".parse().unwrap()).unwrap();
    let m = built.table(&"cells-deg4".parse().unwrap()).unwrap();
    let (zero, l4) = free_plate_modes(built.basis(), &k, &m).unwrap();
    assert_eq!(zero, 3, "DMS exact integration: λ₄ = {l4}");
    // First elastic eigenvalue (continuum value ≈ 250): measured λ₄ = 261.663 on this 4×4×2
    // mesh; bound: within 0.5 % of it.
    println!("λ₄ = {l4}");
    assert!((l4 / 261.663 - 1.0).abs() < 5e-3, "λ₄ = {l4}");
    // The C⁰ Bézier basis: piecewise-linear functions carry no bending energy.
    let built = Built::new(&cfg(BasisKind::Bezier, 0.0, "gauss-deg4"), mesh.clone()).unwrap();
    let k = built.table(&"gauss-deg4".parse().unwrap()).unwrap();
    let (zero, _) = free_plate_modes(built.basis(), &k, &k).unwrap();
    assert_eq!(
        zero, 25,
        "Bézier: one zero mode per vertex (P1 interpolants)"
    );
    // RKDMS with the paper's rule: spurious soft modes (dms.md §5).
    let built = Built::new(&cfg(BasisKind::Rkdms, 0.08, "paper"), mesh).unwrap();
    let k = built.table(&"paper".parse().unwrap()).unwrap();
    let m = built.table(&"sub8-deg5".parse().unwrap()).unwrap();
    let (zero, _) = free_plate_modes(built.basis(), &k, &m).unwrap();
    assert!(
        zero > 3,
        "RKDMS with the paper rule has {zero} modes below 1"
    );
}

#[test]
fn plate_with_hole_converges_for_dms_with_cells() {
    let c = cfg(BasisKind::Dms, 0.4, "cells-deg4");
    let r8 = solve_problem(&c, "plate-hole", 8);
    let r16 = solve_problem(&c, "plate-hole", 16);
    let (e8, e16) = (r8.error.unwrap(), r16.error.unwrap());
    // Measured: 2.9e-2 -> 9.1e-3 (rate 1.7), 1.8 from 16 to 32 (see docs/study/basis.md).
    assert!(
        e16 < 1.2e-2 && rate(e8, e16) > 1.5,
        "plate-hole: {e8} -> {e16}"
    );
}

#[test]
fn c0_bezier_plate_is_a_clear_error_not_a_panic() {
    let r = solve_problem(
        &cfg(BasisKind::Bezier, 0.0, "gauss-deg4"),
        "clamped-plate",
        4,
    );
    let f = r.failure.expect("Bézier cannot solve the Kirchhoff plate");
    assert!(
        f.contains("not positive definite") && f.contains("C⁰"),
        "{f}"
    );
}

#[test]
fn basis_names_are_reported() {
    let mesh = rectangle(2, 2, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let b = Built::new(&cfg(BasisKind::Rkdms, 0.08, "paper"), mesh).unwrap();
    assert_eq!(b.basis().name(), "rkdms");
}

/// The library defaults are the configuration the committed study chose from its evidence.
#[test]
fn library_defaults_match_the_committed_study() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/study/basis.json"
    ))
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let d = &v["default"];
    assert_eq!(d["basis"], "dms");
    assert_eq!(d["offset"].as_f64().unwrap(), KnotParams::default().offset);
    assert_eq!(
        d["quadrature"].as_str().unwrap(),
        Rule::default().to_string()
    );
    // And the study's own rule picks the same default from the saved rows.
    let report: rkdms::study::basis::StudyReport = serde_json::from_str(&text).unwrap();
    let again = rkdms::study::basis::choose_default(&report.rows, &report.properties);
    assert_eq!(again.quadrature, Rule::default().to_string());
    assert_eq!(again.offset, KnotParams::default().offset);
}
