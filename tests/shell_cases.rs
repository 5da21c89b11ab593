//! Coarse-mesh versions of the paper's shell cases (seconds). The full mesh sequences are run by
//! `rkdms paper CASE --out docs/paper`; the tolerances below come from those measured tables.
//! The values on mid-size meshes are pinned to the committed tables in `tests/paper_tables.rs`
//! (which also holds the plate with a hole).
use rkdms::cases::{hemisphere, pullout_cylinder};
use rkdms::study::basis::{BasisKind, Config};

fn dms() -> Config {
    Config::new(BasisKind::Dms, 0.4, "cells-deg2")
}

/// Pull-out cylinder on the coarsest mesh of the sequence (6 × 4 × 2): the arc-length path lands
/// on P_max, the symmetry conditions hold at the probe points, and the values lie below the
/// references by the amounts of the measured convergence table (6×4: −28 %, −26 %, −3 %;
/// 12×8: −12 %, −8 %, +5 %).
#[test]
fn pullout_cylinder_coarse_mesh_reaches_p_max_below_the_reference() {
    let (rows, run) = pullout_cylinder::run_mesh(&dms(), 6, 4, 0.3, &mut |_| {}).unwrap();
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let last = rows.last().unwrap();
    assert!((last.load_factor - 1.0).abs() < 1e-12);
    assert!(last.ua > 0.0 && last.ub > 0.0 && last.uc > 0.0);
    // docs/paper/pull-out-cylinder.json, row dms 6x4x2 at P_max (run there with --arc 0.2; the
    // end state does not depend on the path on this mesh): 1.99110 / 3.34629 / 3.15753,
    // −28.1 % / −26.5 % / −3.4 % from Sze. Measured here with arc 0.3: the same to 6 digits.
    // Bound: within 0.5 % of the table.
    println!(
        "6x4x2: w_A {:.6}, -u_B {:.6}, -u_C {:.6}",
        last.ua, last.ub, last.uc
    );
    for (v, t) in [
        (last.ua, 1.9911033412179968),
        (last.ub, 3.3462947800792273),
        (last.uc, 3.157534124128478),
    ] {
        assert!((v / t - 1.0).abs() < 5e-3, "{v} vs table {t}");
    }
    // Coarse meshes are stiff: the load point moves less than the reference.
    assert!(last.ua < pullout_cylinder::REF_UA && last.ub < pullout_cylinder::REF_UB);
    // Load increases monotonically up to the snap region on this mesh, and u_A with it.
    assert!(rows.windows(2).all(|w| w[1].ua > w[0].ua));
}

/// Hemisphere with the 18° hole, 4 × 4 × 2: runs to P = 400; the pulled point moves out, the
/// pushed one in; the vertical rigid mode is fixed at B. The coarse mesh locks strongly (paper
/// Table 4: |u| = 0.36 / 0.39 on 4 × 4 × 2); our measured radial values are in
/// docs/paper/hemisphere-hole.md.
#[test]
fn hemisphere_hole_coarse_mesh_runs_to_full_load_with_symmetry_and_vertical_fix() {
    let (rows, run) =
        hemisphere::run_mesh(&dms(), hemisphere::Variant::Hole, 4, 0.25, &mut |_| {}).unwrap();
    assert!(run.failure.is_none(), "{:?}", run.failure);
    let last = rows.last().unwrap();
    assert!((last.load - hemisphere::P_MAX).abs() < 1e-9);
    assert!(last.ua > 0.0 && last.ub > 0.0, "{} {}", last.ua, last.ub);
    assert!(last.ub_z.abs() < 1e-9, "vertical at B {}", last.ub_z);
    // docs/paper/hemisphere-hole.json, row dms 4x4x2 at P = 400 (run there with --step 50):
    // radial 0.465960 / 0.549339, measured here with step 100: the same to 6 digits. Bound:
    // within 0.5 % of the table.
    println!("4x4x2: uA {:.6}, uB {:.6}", last.ua, last.ub);
    for (v, t) in [(last.ua, 0.4659604954653914), (last.ub, 0.5493392571789207)] {
        assert!((v / t - 1.0).abs() < 5e-3, "{v} vs table {t}");
    }
    // Below the converged radial values (locking), above the paper's coarse totals.
    assert!(last.ua < hemisphere::SZE_UA && last.ub < hemisphere::SZE_UB);
    assert!(last.ua_total > 0.3638 && last.ub_total > 0.3916);
}
