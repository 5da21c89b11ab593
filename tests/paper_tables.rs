//! The paper cases on a mid-size mesh, pinned to the committed tables of `docs/paper/`.
//!
//! Each test reads its row from the committed JSON (so that a change of a value must change the
//! table in the same commit, and the two cannot drift apart silently), reruns that row with the
//! parameters of the command recorded in the table (`"command"`), and asserts
//! * our value equals the table's within 0.5 % (the tolerance issue 18 asks for; the runs are
//!   deterministic and the measured difference is 0 on this machine),
//! * the error against the reference the table names is the error the table states, within the
//!   same 0.5 % of the reference (and the table's reference equals the library's constant).
//!
//! The coarse-mesh tests of `tests/shell_cases.rs` check the qualitative behaviour (monotonic
//! paths, symmetry); these pin the numbers the README quotes.
//!
//! Sensitivity, measured by scaling the bending stiffness by 1.02: the hemispheres' uB move by
//! −0.51 / −0.55 / −0.60 % (hole / rect / tri) and fail, while the membrane-dominated clamped
//! plate (−0.22 %) and pull-out cylinder (−0.09 … −0.16 %) stay inside 0.5 %.
use rkdms::cases::{clamped_plate, hemisphere, plate_hole, pullout_cylinder};
use rkdms::study::basis::{BasisKind, Config};
use serde_json::Value;
use std::time::Instant;

/// Relative tolerance for our value against the committed table.
const PIN: f64 = 5e-3;

fn table(rel: &str) -> Value {
    let path = format!("{}/docs/paper/{rel}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The last row (highest load level) of `basis` on `mesh`.
fn final_row<'a>(t: &'a Value, basis: &str, mesh: &str) -> &'a Value {
    t["rows"]
        .as_array()
        .unwrap()
        .iter()
        .rfind(|r| r["basis"] == basis && r["mesh"] == mesh)
        .unwrap_or_else(|| panic!("no row {basis} {mesh} in {}", t["case"]))
}

fn num(r: &Value, key: &str) -> f64 {
    r[key]
        .as_f64()
        .unwrap_or_else(|| panic!("row lacks number '{key}': {r}"))
}

fn command(t: &Value) -> &str {
    t["command"].as_str().unwrap()
}

/// `ours` against the table value and, when given, the reference: the error against the
/// reference must be the table's error within PIN (relative to the reference).
fn pin(what: &str, ours: f64, tab: f64, reference: Option<f64>) {
    let d = ours / tab - 1.0;
    println!(
        "{what}: ours {ours:.6}, table {tab:.6} (rel. diff {d:.2e}){}",
        reference
            .map(|r| format!(
                ", reference {r}: ours {:+.3} %, table {:+.3} %",
                100.0 * (ours / r - 1.0),
                100.0 * (tab / r - 1.0)
            ))
            .unwrap_or_default()
    );
    assert!(d.abs() < PIN, "{what}: {ours} vs table {tab}");
    if let Some(r) = reference {
        let (e, et) = (ours / r - 1.0, tab / r - 1.0);
        assert!(
            (e - et).abs() < PIN,
            "{what}: error {e:+.4} against {r}, table states {et:+.4}"
        );
    }
}

fn dms(rule: &str) -> Config {
    Config::new(BasisKind::Dms, 0.4, rule)
}

/// Plate with a hole (§5.1), default DMS (cells-deg2), N = 8 and 16: the L² stress errors and
/// the rate between them pinned to `docs/paper/plate-hole.json` (0.5977, 0.1862, rate 1.781);
/// the error at N = 16 below the paper's plain-DMS value there (0.217894, Table 2), which the
/// table records beside ours. 2.2 s in release on an idle core.
#[test]
fn plate_hole_pins_the_committed_table() {
    let t = table("plate-hole.json");
    assert!(command(&t).starts_with("rkdms paper plate-hole"));
    let t0 = Instant::now();
    let rows = plate_hole::run(&[dms("cells-deg2")], &[8, 16], &mut |_| {}).unwrap();
    println!("plate-hole 8, 16: {:.1} s", t0.elapsed().as_secs_f64());
    for r in &rows {
        let tr = final_row(&t, "dms", &r.mesh);
        assert_eq!(r.dofs as f64, num(tr, "dofs"));
        pin(
            &format!("plate-hole {} error", r.mesh),
            r.l2_stress_error.unwrap(),
            num(tr, "l2_stress_error"),
            None,
        );
    }
    let tr = final_row(&t, "dms", "16x16x2");
    pin(
        "plate-hole rate 8→16",
        rows[1].rate.unwrap(),
        num(tr, "rate"),
        None,
    );
    let paper = num(tr, "paper_l2_stress_error");
    assert_eq!(
        paper,
        plate_hole::PAPER.iter().find(|p| p.0 == 2178).unwrap().2
    );
    assert!(rows[1].l2_stress_error.unwrap() < paper);
}

/// Clamped plate (§5.2), follower pressure, q̄ = 375, cells-deg2: the paper's St. Venant-Kirchhoff
/// law on mesh II (table `clamped-plate.json` row II: 2.2100, −1.81 % from ABAQUS 2.2507), and
/// the Biot law on mesh III, the README's headline (`clamped-plate-biot/clamped-plate.json` row
/// III: 2.2516, +0.04 %). 4.8 s + 23 s in release on an idle core.
#[test]
fn clamped_plate_pins_the_committed_tables() {
    use clamped_plate::{ClampedPlate, QBAR_FINAL, W_FINAL_REF};
    use rkdms::basis::knots::KnotParams;
    use rkdms::shell::MembraneLaw;
    for (file, law, mesh, n) in [
        (
            "clamped-plate.json",
            MembraneLaw::SaintVenantKirchhoff,
            "II",
            10,
        ),
        (
            "clamped-plate-biot/clamped-plate.json",
            MembraneLaw::Biot,
            "III",
            20,
        ),
    ] {
        let t = table(file);
        assert_eq!(t["pressure"], "follower");
        assert_eq!(t["quadrature"], "cells-deg2");
        assert_eq!(num(&t, "reference_final_w_over_h"), W_FINAL_REF);
        // Default step of `rkdms paper clamped-plate` (the recorded command has no --step).
        assert!(!command(&t).contains("--step"));
        let tr = final_row(&t, "dms", mesh);
        assert_eq!(num(tr, "load"), QBAR_FINAL);
        let t0 = Instant::now();
        let plate = ClampedPlate::new(
            n,
            &KnotParams::default(),
            &"cells-deg2".parse().unwrap(),
            law,
        )
        .unwrap();
        assert_eq!(plate.model.num_dofs() as f64, num(tr, "dofs"));
        let (path, _) = plate.run(QBAR_FINAL, 25.0, true).unwrap();
        let (q, w, _) = *path.last().unwrap();
        assert_eq!(q, QBAR_FINAL);
        println!("{file} {mesh}: {:.1} s", t0.elapsed().as_secs_f64());
        pin(
            &format!("clamped plate {law} {mesh} w/h"),
            w,
            num(tr, "w_over_h"),
            Some(W_FINAL_REF),
        );
    }
}

/// Pull-out cylinder (§5.3) on 24 × 16 × 2 with cells-deg1 and arc 0.3
/// (`pull-out-cylinder-deg1/pull-out-cylinder.json`: 2.6436 / 4.4815 / 3.3390 at P_max,
/// −4.50 % / −1.53 % / +2.14 % from Sze 2.768 / 4.551 / 3.269). 46 s in release on an idle core,
/// the longest of these tests.
#[test]
fn pullout_cylinder_pins_the_committed_table() {
    use pullout_cylinder::{REF_UA, REF_UB, REF_UC};
    let t = table("pull-out-cylinder-deg1/pull-out-cylinder.json");
    assert!(command(&t).contains("--quadrature cells-deg1 --arc 0.3"));
    for (k, r) in [("uA", REF_UA), ("uB", REF_UB), ("uC", REF_UC)] {
        assert_eq!(num(&t["reference"], k), r, "reference {k}");
    }
    let tr = final_row(&t, "dms", "24x16x2");
    assert_eq!(num(tr, "load_factor"), 1.0);
    let t0 = Instant::now();
    let (rows, run) =
        pullout_cylinder::run_mesh(&dms("cells-deg1"), 24, 16, 0.3, &mut |_| {}).unwrap();
    println!("pull-out 24x16x2: {:.1} s", t0.elapsed().as_secs_f64());
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let last = rows.last().unwrap();
    assert_eq!(last.load_factor, 1.0);
    assert_eq!(last.dofs as f64, num(tr, "dofs"));
    pin("pull-out w_A", last.ua, num(tr, "uA"), Some(REF_UA));
    pin("pull-out -u_B", last.ub, num(tr, "uB"), Some(REF_UB));
    pin("pull-out -u_C", last.uc, num(tr, "uC"), Some(REF_UC));
}

/// One hemisphere variant at P = 400 (cells-deg1, step 50 as in the recorded command): radial
/// values against Sze, totals against the paper's S4R column the table records.
fn hemisphere_case(v: hemisphere::Variant, file: &str, n: usize) {
    let t = table(file);
    let cmd = command(&t);
    assert!(cmd.contains("--quadrature cells-deg1") && cmd.contains("--step 50"));
    assert_eq!(num(&t["reference"], "sze_radial_uA"), hemisphere::SZE_UA);
    assert_eq!(num(&t["reference"], "sze_radial_uB"), hemisphere::SZE_UB);
    let (_, (s4r_a, s4r_b)) = v.paper_table();
    let s4r = &t["reference"]["paper_s4r_total"];
    assert_eq!(
        (s4r[0].as_f64(), s4r[1].as_f64()),
        (Some(s4r_a), Some(s4r_b))
    );
    let tr = final_row(&t, "dms", &v.mesh_name(n));
    assert_eq!(num(tr, "load"), hemisphere::P_MAX);
    let t0 = Instant::now();
    let (rows, run) = hemisphere::run_mesh(
        &dms("cells-deg1"),
        v,
        n,
        50.0 / hemisphere::P_MAX,
        &mut |_| {},
    )
    .unwrap();
    println!(
        "{} {}: {:.1} s",
        v.case_name(),
        v.mesh_name(n),
        t0.elapsed().as_secs_f64()
    );
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let last = rows.last().unwrap();
    assert!((last.load - hemisphere::P_MAX).abs() < 1e-9);
    assert_eq!(last.dofs as f64, num(tr, "dofs"));
    let name = format!("{} {}", v.case_name(), v.mesh_name(n));
    pin(
        &format!("{name} uA"),
        last.ua,
        num(tr, "uA"),
        Some(hemisphere::SZE_UA),
    );
    pin(
        &format!("{name} uB"),
        last.ub,
        num(tr, "uB"),
        Some(hemisphere::SZE_UB),
    );
    pin(
        &format!("{name} |u(A)|"),
        last.ua_total,
        num(tr, "ua_total"),
        Some(s4r_a),
    );
    pin(
        &format!("{name} |u(B)|"),
        last.ub_total,
        num(tr, "ub_total"),
        Some(s4r_b),
    );
}

/// Hemisphere with the 18° hole (§5.4, Table 4), 16 × 16 × 2
/// (`hemisphere-hole-deg1/hemisphere-hole.json`: radial 3.3454 / 6.0252, −17.7 % / −26.3 % from
/// Sze 4.067 / 8.178; totals 4.8052 / 6.0252 against S4R 5.5211 / 8.152). 7.3 s.
#[test]
fn hemisphere_hole_pins_the_committed_table() {
    hemisphere_case(
        hemisphere::Variant::Hole,
        "hemisphere-hole-deg1/hemisphere-hole.json",
        16,
    );
}

/// Full hemisphere on the rectangle map (Table 5), 16 × 16 × 2
/// (`hemisphere-rect-deg1/hemisphere-rect.json`: radial 3.2337 / 5.5748; totals 4.7279 / 5.5748
/// against S4R 5.5850 / 8.1278). 9.1 s.
#[test]
fn hemisphere_rect_pins_the_committed_table() {
    hemisphere_case(
        hemisphere::Variant::Rect,
        "hemisphere-rect-deg1/hemisphere-rect.json",
        16,
    );
}

/// Full hemisphere on the triangle (octant) map (Table 6), 8 × 8 × 6
/// (`hemisphere-tri-deg1/hemisphere-tri.json`: radial 3.6979 / 6.9731; totals 5.2890 / 6.9731
/// against S4R 5.5850 / 8.1278). 5.9 s.
#[test]
fn hemisphere_tri_pins_the_committed_table() {
    hemisphere_case(
        hemisphere::Variant::Tri,
        "hemisphere-tri-deg1/hemisphere-tri.json",
        8,
    );
}

/// Issue 12's acceptance with the library defaults (regge1-stab, proj1-deg2, DMS ρ = 0.4):
/// the hemisphere with a hole at 16 × 16 × 2 within 1 % of Sze in both radial displacements
/// (measured 4.0289 / 8.1567, −0.94 % / −0.26 %; `rkdms paper hemisphere-hole --json`).
#[test]
fn hemisphere_hole_with_the_defaults_is_within_one_percent_at_16() {
    let membrane = rkdms::shell::assumed::MembraneStrain::default();
    let cfg = Config {
        basis: BasisKind::Dms,
        offset: rkdms::basis::knots::KnotParams::default().offset,
        quadrature: membrane.default_rule(),
        membrane,
    };
    let (rows, run) = hemisphere::run_mesh(
        &cfg,
        hemisphere::Variant::Hole,
        16,
        25.0 / hemisphere::P_MAX,
        &mut |_| {},
    )
    .unwrap();
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let last = rows.last().unwrap();
    assert!((last.load - hemisphere::P_MAX).abs() < 1e-9);
    let (ea, eb) = (
        last.ua / hemisphere::SZE_UA - 1.0,
        last.ub / hemisphere::SZE_UB - 1.0,
    );
    println!(
        "defaults 16x16x2: uA {:.4} ({:+.2} %), uB {:.4} ({:+.2} %)",
        last.ua,
        100.0 * ea,
        last.ub,
        100.0 * eb
    );
    assert!(ea.abs() < 0.01 && eb.abs() < 0.01, "{ea:+.4} / {eb:+.4}");
}
