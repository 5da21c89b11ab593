//! The nonlinear shell on the clamped square plate (paper §5.2, benchmarks.md §2): the small-load
//! limit equals the independently assembled linear Kirchhoff plate, and the large-deflection
//! response stiffens below the linear line towards the reference w/h = 2.2507 at q̄ = 375.
use rkdms::basis::dms::Dms;
use rkdms::basis::knots::KnotParams;
use rkdms::basis::table::BasisTable;
use rkdms::basis::{Basis, evaluate};
use rkdms::constraints::{EdgePoints, EdgeQuantity, edge_rows};
use rkdms::geom::Vec2;
use rkdms::mesh::generate::{Diagonal, rectangle};
use rkdms::plate::kirchhoff::{self, BcMethod, Support};
use rkdms::quadrature::Rule;
use rkdms::shell::ShellMaterial;
use rkdms::shell::assumed::MembraneStrain;
use rkdms::shell::model::ShellModel;
use rkdms::shell::statics::ShellStatic;
use rkdms::solver::{LoadStepping, NewtonParams, StaticSystem, newton};

const A: f64 = 10.0; // half side; quarter plate [0, a]²
const QBAR_PER_Q: f64 = 1e4; // q̄ = q a⁴ / (D h) with D = h = 1

struct Setup {
    dms: Dms,
    model: ShellModel,
    rows: Vec<rkdms::linalg::ConstraintRow>,
}

fn setup(n: usize, rule: &str) -> Setup {
    let mesh = rectangle(n, n, 0.0, 0.0, A, A, Diagonal::Slash).unwrap();
    let dms = Dms::new(mesh.clone(), &KnotParams::default()).unwrap();
    let table = BasisTable::build(&dms, None, &rule.parse::<Rule>().unwrap()).unwrap();
    let cx = dms.quasi_interpolate(&|p: &Vec2| (p.x, [1.0, 0.0], [0.0; 3]));
    let cy = dms.quasi_interpolate(&|p: &Vec2| (p.y, [0.0, 1.0], [0.0; 3]));
    let x0: Vec<[f64; 3]> = cx.iter().zip(&cy).map(|(x, y)| [*x, *y, 0.0]).collect();
    let model = ShellModel::new(table, x0, ShellMaterial::new(12.0, 0.0, 1.0).unwrap()).unwrap();
    let m = dms.mesh();
    let (bottom, right, top, left) = (
        m.tag_id("bottom").unwrap(),
        m.tag_id("right").unwrap(),
        m.tag_id("top").unwrap(),
        m.tag_id("left").unwrap(),
    );
    let pts = EdgePoints::for_basis(&dms);
    let zero = |_: &Vec2| 0.0;
    let mut rows = Vec::new();
    for c in 0..3 {
        rows.extend(
            edge_rows(&dms, &[right, top], EdgeQuantity::Value, c, 3, &zero, &pts).unwrap(),
        );
    }
    rows.extend(
        edge_rows(
            &dms,
            &[right, top, bottom, left],
            EdgeQuantity::NormalSlope,
            2,
            3,
            &zero,
            &pts,
        )
        .unwrap(),
    );
    rows.extend(edge_rows(&dms, &[left], EdgeQuantity::Value, 0, 3, &zero, &pts).unwrap());
    rows.extend(edge_rows(&dms, &[bottom], EdgeQuantity::Value, 1, 3, &zero, &pts).unwrap());
    Setup { dms, model, rows }
}

fn centre_w(s: &Setup, sys: &ShellStatic, u: &[f64]) -> f64 {
    let x = sys.positions(u);
    let cz: Vec<f64> = x.iter().map(|p| p[2]).collect();
    evaluate(&s.dms, &cz, &Vec2::new(0.0, 0.0)).unwrap().0
}

/// For the exact strain and every assumed membrane strain that keeps the rigid modes only: at
/// a small load the membrane is decoupled, so the assumed strain must not change the plate.
#[test]
fn small_load_limit_equals_the_linear_plate() {
    for v in [
        MembraneStrain::Exact,
        MembraneStrain::Regge1,
        MembraneStrain::L2P1,
        MembraneStrain::Regge1Stab,
    ] {
        let Setup { dms, model, rows } = setup(6, "cells-deg4");
        let model = model.with_membrane_strain(v, &dms).unwrap();
        assert_eq!(model.membrane_strain(), v);
        small_load_check(&Setup { dms, model, rows }, v);
    }
}

fn small_load_check(s: &Setup, v: MembraneStrain) {
    let qbar = 1e-3;
    let q = qbar / QBAR_PER_Q;
    let f = s.model.dead_load([0.0, 0.0, 1.0]);
    let mut sys = ShellStatic::new(&s.model, &s.rows, f).unwrap();
    let mut u = vec![0.0; sys.dim()];
    let rep = newton(&mut sys, &mut u, q, &NewtonParams::default()).unwrap();
    assert!(rep.converged, "{v}: {rep:?}");
    let w_shell = centre_w(s, &sys, &u);
    // The linear plate with the same basis and quadrature, assembled by the plate module.
    let m = s.dms.mesh();
    let tag = |n: &str| m.tag_id(n).unwrap();
    let supports = [
        (tag("right"), Support::Clamped),
        (tag("top"), Support::Clamped),
        (tag("left"), Support::Symmetry),
        (tag("bottom"), Support::Symmetry),
    ];
    let (c, _) = kirchhoff::solve(
        &s.dms,
        &s.model.table,
        1.0,
        0.0,
        &supports,
        BcMethod::Trace,
        &|_| q,
    )
    .unwrap();
    let w_plate = evaluate(&s.dms, &c, &Vec2::new(0.0, 0.0)).unwrap().0;
    assert!(
        (w_shell / w_plate - 1.0).abs() < 1e-5,
        "{v}: shell {w_shell:e} vs plate {w_plate:e}"
    );
    // And both near the Timoshenko slope w/h = 0.020245 q̄: measured 0.92186 of it on this
    // 6×6×2 quarter (−7.81 %, the coarse-mesh stiffness of the basis study; 16×16 full plate:
    // −3.9 %). Bound: that ratio within 0.5 %.
    let slope = w_plate / qbar / 0.020245;
    println!("slope / Timoshenko = {slope:.5}");
    assert!(
        (slope / 0.92186 - 1.0).abs() < 5e-3,
        "w/h per q̄ = {}",
        w_plate / qbar
    );
}

#[test]
fn large_deflection_stiffens_below_the_linear_line() {
    let s = setup(6, "cells-deg4");
    let f = s.model.dead_load([0.0, 0.0, 1.0 / QBAR_PER_Q]);
    let mut sys = ShellStatic::new(&s.model, &s.rows, f).unwrap();
    let stepping = LoadStepping {
        lambda_end: 375.0,
        initial_increment: 25.0,
        max_increment: 100.0,
        ..Default::default()
    };
    let mut pts = Vec::new();
    let path = stepping.run(&mut sys, &NewtonParams::default(), |p| {
        pts.push((p.lambda, p.u.clone()));
        std::ops::ControlFlow::Continue(())
    });
    path.map_err(|e| e.reason.clone()).unwrap();
    let mut last = 0.0;
    for (qbar, u) in &pts {
        if *qbar <= 0.0 {
            continue;
        }
        let w = centre_w(&s, &sys, u);
        assert!(
            w < 0.020245 * qbar * 1.05 && w > last,
            "q̄ = {qbar}: w/h = {w}"
        );
        last = w;
    }
    // Reference 2.2507 (ABAQUS 1600 S4R, paper Fig. 18); a 6×6 quarter (dead load, svk,
    // cells-deg4) is coarse: measured 2.1543 (−4.28 %). Bound: that value within 0.5 %.
    assert!((last / 2.1543 - 1.0).abs() < 5e-3, "w/h at q̄ = 375: {last}");
    eprintln!("w/h at q̄ = 375 on a 6×6×2 quarter: {last:.4} (reference 2.2507)");
}

#[test]
fn follower_pressure_deflects_more_than_dead_load() {
    use rkdms::cases::clamped_plate::ClampedPlate;
    let plate = ClampedPlate::new(
        4,
        &KnotParams::default(),
        &Rule::default(),
        rkdms::shell::MembraneLaw::default(),
    )
    .unwrap();
    let (dead, _) = plate.run(300.0, 100.0, false).unwrap();
    let (follow, _) = plate.run(300.0, 100.0, true).unwrap();
    let (wd, wf) = (dead.last().unwrap().1, follow.last().unwrap().1);
    // At small load (q̄ = 100) both nearly agree (the normal is still nearly vertical):
    // measured dead/follower − 1 = −3.73e-3; bound −3.73e-3 ± 5e-4 ...
    assert_eq!((dead[1].0, follow[1].0), (100.0, 100.0));
    let small = dead[1].1 / follow[1].1 - 1.0;
    // ... at large deflection (q̄ = 300) the follower load, tilted outwards, deflects the centre
    // more: measured follower/dead − 1 = 9.29e-3; bound 9.29e-3 ± 5e-4.
    let large = wf / wd - 1.0;
    println!("q̄ = 100: dead/follower − 1 = {small:.3e}; q̄ = 300: follower/dead − 1 = {large:.3e}");
    assert!(
        (small + 3.73e-3).abs() < 5e-4,
        "{} vs {}",
        dead[1].1,
        follow[1].1
    );
    assert!((large - 9.29e-3).abs() < 5e-4, "dead {wd}, follower {wf}");
}

/// The membrane law matters only once the membrane strain is finite: at small load the three
/// laws give the same deflection (they agree to first order in ε), at q̄ = 375 (centre membrane
/// strain ≈ 3 %) the softer the law in tension the larger the deflection: svk (S ≈ E(e + e²/2))
/// < biot (E(e − e²)) < hencky (E(e − 5e²/2)), with gaps of the size the expansions predict.
#[test]
fn membrane_laws_agree_at_small_load_and_order_by_tension_softness() {
    use rkdms::cases::clamped_plate::ClampedPlate;
    use rkdms::shell::MembraneLaw;
    let run = |law| {
        let plate = ClampedPlate::new(4, &KnotParams::default(), &Rule::default(), law).unwrap();
        let (small, _) = plate.run(5.0, 5.0, true).unwrap();
        let (path, _) = plate.run(375.0, 25.0, true).unwrap();
        (small.last().unwrap().1, path.last().unwrap().1)
    };
    let (s_svk, w_svk) = run(MembraneLaw::SaintVenantKirchhoff);
    let (s_biot, w_biot) = run(MembraneLaw::Biot);
    let (s_hen, w_hen) = run(MembraneLaw::Hencky);
    for s in [s_biot, s_hen] {
        assert!((s / s_svk - 1.0).abs() < 2e-3, "q̄ = 5: {s} vs {s_svk}");
    }
    assert!(w_svk < w_biot && w_biot < w_hen, "{w_svk} {w_biot} {w_hen}");
    // Relative membrane softness biot : hencky = 1.5 : 3 against svk, so the deflection gaps
    // should be in about that ratio (1:2).
    // Measured 2.06 on 4×4×2; bound 2.06 ± 0.05.
    let ratio = (w_hen - w_svk) / (w_biot - w_svk);
    assert!((2.01..2.11).contains(&ratio), "gap ratio {ratio}");
    eprintln!(
        "w/h at q̄ = 375, 4×4×2: svk {w_svk:.4}, biot {w_biot:.4}, hencky {w_hen:.4}; gap ratio {ratio:.2}"
    );
}

#[test]
fn follower_load_stiffness_is_the_symmetric_part_of_the_pressure_derivative() {
    use rkdms::linalg::{Assembler, sparse_to_dense};
    let s = setup(2, "cells-deg2");
    let m = &s.model;
    // A curved current configuration.
    let x: Vec<[f64; 3]> =
        m.x0.iter()
            .map(|p| {
                [
                    p[0] * (1.0 + 0.01 * p[1]),
                    p[1],
                    0.02 * p[0] * p[1] + 0.01 * p[0] * p[0],
                ]
            })
            .collect();
    let p = 0.7;
    let n = m.num_dofs();
    let mut f = vec![0.0; n];
    let mut a0 = Assembler::new(m.pattern().clone());
    let mut a1 = Assembler::new(m.pattern().clone());
    m.tangent(&x, &mut a0, &mut f).unwrap();
    m.tangent_with_pressure(&x, p, &mut a1, &mut f).unwrap();
    let kl = sparse_to_dense(a1.matrix()) - sparse_to_dense(a0.matrix());
    let h = 1e-6;
    let mut jac = nalgebra::DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j / 3][j % 3] += h;
        xm[j / 3][j % 3] -= h;
        let (fp, fm) = (m.follower_pressure(&xp, p), m.follower_pressure(&xm, p));
        for i in 0..n {
            jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let expected = -0.5 * (&jac + jac.transpose());
    let err = (&kl - &expected).norm() / expected.norm();
    assert!(err < 1e-7, "load stiffness vs FD: {err:e}");
}
