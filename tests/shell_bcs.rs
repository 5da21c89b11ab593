//! Shell boundary conditions and loads on problems with known answers.
use rkdms::cases::common::{Body, Geometry};
use rkdms::cases::rollup;
use rkdms::constraints::EdgePoints;
use rkdms::constraints::shell::*;
use rkdms::geom::Vec2;
use rkdms::linalg::ConstraintRow;
use rkdms::mesh::Mesh;
use rkdms::mesh::generate::{Diagonal, rectangle};
use rkdms::plate::exact::navier_uniform;
use rkdms::shell::ShellMaterial;
use rkdms::shell::assumed::MembraneStrain;
use rkdms::shell::geometry::{Cylinder, Plane, SurfaceMap};
use rkdms::shell::loads::*;
use rkdms::shell::statics::ShellStatic;
use rkdms::solver::{LoadStepping, NewtonParams};
use rkdms::study::basis::{BasisKind, Config};

fn dms() -> Config {
    Config::new(BasisKind::Dms, 0.4, "cells-deg2")
}

fn plane() -> Plane {
    Plane {
        origin: [0.0; 3],
        scale: 1.0,
    }
}

fn tag(m: &Mesh, s: &str) -> u32 {
    m.tag_id(s).unwrap()
}

/// Solves to λ = 1 and returns the current control points.
fn solve(body: &Body, rows: &[ConstraintRow], f: Vec<f64>, steps: usize) -> Vec<[f64; 3]> {
    let mut sys = ShellStatic::new(&body.model, rows, f).unwrap();
    let inc = 1.0 / steps as f64;
    let stepping = LoadStepping {
        initial_increment: inc,
        max_increment: inc,
        ..Default::default()
    };
    let pts = stepping
        .run(&mut sys, &NewtonParams::default(), |_| {
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
    let last = pts.last().unwrap();
    assert!((last.lambda - 1.0).abs() < 1e-12);
    sys.positions(&last.u)
}

fn body(mesh: Mesh, map: &dyn SurfaceMap, e: f64, nu: f64, h: f64) -> Body {
    Body::new(
        &dms(),
        mesh,
        map,
        Geometry::Qi,
        ShellMaterial::new(e, nu, h).unwrap(),
    )
    .unwrap()
}

/// Uniaxial tension of a strip by an edge traction, large strain: the homogeneous St. Venant-
/// Kirchhoff solution (Green strain E₁₁ with t = h λ₁ E E₁₁, E₂₂ = −ν E₁₁) is in the spline space.
/// Rigid motions removed by a fixed component along the left edge and fixed points only.
#[test]
fn edge_traction_and_fixed_points_give_the_exact_large_strain_uniaxial_state() {
    let (l, b) = (2.0, 1.0);
    let mesh = rectangle(4, 2, 0.0, 0.0, l, b, Diagonal::Slash).unwrap();
    let (e, nu, h) = (1000.0, 0.3, 0.05);
    let body = body(mesh, &plane(), e, nu, h);
    let basis = body.basis();
    let m = basis.mesh();
    let pts = EdgePoints::for_basis(basis);
    let x0 = &body.model.x0;
    let mut rows = edge_fixed_rows(basis, x0, &[tag(m, "left")], &[0], &pts).unwrap();
    rows.extend(point_fixed_rows(basis, &Vec2::new(0.0, 0.0), &[1, 2]).unwrap());
    rows.extend(point_fixed_rows(basis, &Vec2::new(0.0, b), &[2]).unwrap());
    rows.extend(point_fixed_rows(basis, &Vec2::new(l, 0.0), &[2]).unwrap());
    let e11: f64 = 0.1;
    let lam1 = (1.0 + 2.0 * e11).sqrt();
    let t = h * lam1 * e * e11;
    let mut f = vec![0.0; body.model.num_dofs()];
    add_edge_traction(
        basis,
        x0,
        &[tag(m, "right")],
        &|_, _| [t, 0.0, 0.0],
        5,
        &mut f,
    )
    .unwrap();
    // Total force equals traction × edge length.
    let fx: f64 = (0..body.model.num_nodes()).map(|a| f[3 * a]).sum();
    assert!(
        (fx - t * b).abs() < 1e-12 * t * b,
        "total {fx} vs {}",
        t * b
    );
    let x = solve(&body, &rows, f, 4);
    let lam2 = (1.0 - 2.0 * nu * e11).sqrt();
    for p in [
        Vec2::new(l, 0.5 * b),
        Vec2::new(0.7, b),
        Vec2::new(1.3, 0.2),
    ] {
        let u = body.displacement(&x, &p).unwrap();
        let ex = [(lam1 - 1.0) * p.x, (lam2 - 1.0) * p.y, 0.0];
        for k in 0..3 {
            assert!(
                (u[k] - ex[k]).abs() < 1e-8,
                "u({p:?})[{k}] = {} vs exact {}",
                u[k],
                ex[k]
            );
        }
    }
}

/// Cantilever strip (ν = 0, free long sides) clamped at x = 0 under an end moment μ per unit
/// width: w = −μ x²/(2D), a quadratic, reproduced exactly (small load: rotation 1e-4 rad).
#[test]
fn clamped_edge_and_edge_moment_give_the_exact_pure_bending_state() {
    let (l, b) = (4.0, 1.0);
    let mesh = rectangle(4, 1, 0.0, 0.0, l, b, Diagonal::Slash).unwrap();
    let (e, h) = (1.2e4, 0.1);
    let body = body(mesh, &plane(), e, 0.0, h);
    let d = e * h * h * h / 12.0;
    let basis = body.basis();
    let m = basis.mesh();
    let pts = EdgePoints::for_basis(basis);
    let x0 = &body.model.x0;
    let rows = edge_clamped_rows(basis, x0, &[tag(m, "left")], &pts).unwrap();
    let mu = 1e-4 * d / l;
    let mut f = vec![0.0; body.model.num_dofs()];
    add_edge_moment(basis, x0, &[tag(m, "right")], &|_, _| mu, 4, &mut f).unwrap();
    let x = solve(&body, &rows, f, 1);
    for p in [Vec2::new(l, 0.0), Vec2::new(l, b), Vec2::new(2.5, 0.3)] {
        let u = body.displacement(&x, &p).unwrap();
        let w = -mu * p.x * p.x / (2.0 * d);
        assert!(
            (u[2] - w).abs() < 1e-6 * w.abs(),
            "w({p:?}) = {} vs exact {w}",
            u[2]
        );
    }
    // Rotation at the clamped edge is zero and the clamped edge does not move.
    let u0 = body.displacement(&x, &Vec2::new(0.0, 0.5)).unwrap();
    assert!(u0.iter().all(|v| v.abs() < 1e-14), "{u0:?}");
}

/// Simply supported square (u = 0 on the edges, rotation free) under self-weight: the small-load
/// limit is the Navier series; quarter model with symmetry planes x = a/2, y = a/2 agrees too.
#[test]
fn simply_supported_and_symmetry_under_self_weight_match_navier() {
    let a = 1.0;
    let (e, nu, h, rho, g): (f64, f64, f64, f64, f64) = (1e6, 0.3, 0.01, 1e-3, 9.81);
    let d = e * h.powi(3) / (12.0 * (1.0 - nu * nu));
    let q = rho * h * g;
    let exact = -navier_uniform(&Vec2::new(0.5 * a, 0.5 * a), a, a, q / d);
    // Full plate, 16 × 16.
    let full = body(
        rectangle(16, 16, 0.0, 0.0, a, a, Diagonal::Slash).unwrap(),
        &plane(),
        e,
        nu,
        h,
    );
    let bf = full.basis();
    let pts = EdgePoints::for_basis(bf);
    let all: Vec<u32> = (0..4).collect();
    let rows = edge_simply_supported_rows(bf, &full.model.x0, &all, &pts).unwrap();
    let f = self_weight(&full.model, rho, [0.0, 0.0, -g]).unwrap();
    let fz: f64 = (0..full.model.num_nodes()).map(|i| f[3 * i + 2]).sum();
    assert!((fz + q * a * a).abs() < 1e-12 * q, "total weight {fz}");
    let x = solve(&full, &rows, f, 1);
    let wf = full.displacement(&x, &Vec2::new(0.5, 0.5)).unwrap()[2];
    // Quarter [0, a/2]², 4 × 4: supports on bottom/left, symmetry on right (x = a/2), top.
    let quarter = body(
        rectangle(8, 8, 0.0, 0.0, 0.5 * a, 0.5 * a, Diagonal::Slash).unwrap(),
        &plane(),
        e,
        nu,
        h,
    );
    let bq = quarter.basis();
    let m = bq.mesh();
    let x0 = &quarter.model.x0;
    let mut rows =
        edge_simply_supported_rows(bq, x0, &[tag(m, "bottom"), tag(m, "left")], &pts).unwrap();
    rows.extend(
        edge_symmetry_rows(bq, x0, &[tag(m, "right")], [1.0, 0.0, 0.0], None, &pts).unwrap(),
    );
    rows.extend(edge_symmetry_rows(bq, x0, &[tag(m, "top")], [0.0, 1.0, 0.0], None, &pts).unwrap());
    let f = self_weight(&quarter.model, rho, [0.0, 0.0, -g]).unwrap();
    let xq = solve(&quarter, &rows, f, 1);
    let wq = quarter.displacement(&xq, &Vec2::new(0.5, 0.5)).unwrap()[2];
    assert!(exact < 0.0 && (exact / h).abs() < 1e-3);
    // Plain DMS on 8 × 8 (study: SS plate error ~1e-3 at n = 8; measured here 0.05 %).
    // Plain DMS, h = 1/16: the basis study measured 1.36 % for the SS plate (linear Kirchhoff,
    // n = 16); here full −1.36 %, quarter −2.25 % (its symmetry edges carry boundary knot clouds).
    assert!(
        (wf / exact - 1.0).abs() < 2e-2,
        "full {wf} vs Navier {exact}"
    );
    assert!(
        (wq / exact - 1.0).abs() < 3e-2,
        "quarter {wq} vs Navier {exact}"
    );
}

/// Symmetry planes on curved edges: a cylindrical panel with all edges
/// simply supported under a uniform vertical dead load, full model against the quarter model with
/// the symmetry planes x = 0 (straight generator) and y = 0 (a curved edge).
#[test]
fn symmetry_on_curved_edges_quarter_model_matches_full_model() {
    let r = 10.0;
    let (sx, sy) = (4.0, 4.0);
    let map = Cylinder { radius: r };
    let (e, nu, h) = (1e4, 0.3, 0.1);
    let q = [0.0, 0.0, -0.15];
    let run_full = |n: usize| {
        let b = body(
            rectangle(2 * n, 2 * n, -sx, -sy, 2.0 * sx, 2.0 * sy, Diagonal::Slash).unwrap(),
            &map,
            e,
            nu,
            h,
        );
        let basis = b.basis();
        let pts = EdgePoints::for_basis(basis);
        let all: Vec<u32> = (0..4).collect();
        let rows = edge_simply_supported_rows(basis, &b.model.x0, &all, &pts).unwrap();
        let f = surface_load(&b.model, q).unwrap();
        let x = solve(&b, &rows, f, 4);
        b.displacement(&x, &Vec2::new(0.0, 0.0)).unwrap()[2]
    };
    let run_quarter = |n: usize| {
        let b = body(
            rectangle(n, n, 0.0, 0.0, sx, sy, Diagonal::Slash).unwrap(),
            &map,
            e,
            nu,
            h,
        );
        let basis = b.basis();
        let m = basis.mesh();
        let pts = EdgePoints::for_basis(basis);
        let x0 = &b.model.x0;
        let mut rows =
            edge_simply_supported_rows(basis, x0, &[tag(m, "right"), tag(m, "top")], &pts).unwrap();
        {
            rows.extend(
                edge_symmetry_rows(basis, x0, &[tag(m, "left")], [1.0, 0.0, 0.0], None, &pts)
                    .unwrap(),
            );
            rows.extend(
                edge_symmetry_rows(basis, x0, &[tag(m, "bottom")], [0.0, 1.0, 0.0], None, &pts)
                    .unwrap(),
            );
        }
        let f = surface_load(&b.model, q).unwrap();
        let x = solve(&b, &rows, f, 4);
        b.displacement(&x, &Vec2::new(0.0, 0.0)).unwrap()[2]
    };
    // Same element size; the full mesh is not mirror symmetric (diagonals, knot clouds), so the
    // discretisations differ: measured 2.3 % at n = 4 and 0.4 % at n = 8 (centre deflection
    // 0.028 = 0.28 h).
    let wf = run_full(4);
    let wq = run_quarter(4);
    assert!(wf < -0.2 * h, "centre deflection {wf}");
    assert!((wq / wf - 1.0).abs() < 3e-2, "quarter {wq} vs full {wf}");
}

#[test]
fn bad_boundary_input_is_a_clear_error() {
    let body = body(
        rectangle(2, 2, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap(),
        &plane(),
        1.0,
        0.3,
        0.1,
    );
    let basis = body.basis();
    let pts = EdgePoints::for_basis(basis);
    let x0 = &body.model.x0;
    let mut f = vec![0.0; body.model.num_dofs()];
    let e = add_point_force(basis, &Vec2::new(1.5, 0.5), [0.0, 0.0, 1.0], &mut f).unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    let e = point_fixed_rows(basis, &Vec2::new(-0.1, 0.5), &[0]).unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    let e = edge_fixed_rows(basis, x0, &[17], &[0], &pts).unwrap_err();
    assert!(e.to_string().contains("no boundary edge"), "{e}");
    let e = edge_fixed_rows(basis, x0, &[0], &[3], &pts).unwrap_err();
    assert!(e.to_string().contains("component 3"), "{e}");
    // A symmetry plane the flat plate is not symmetric to.
    let e = edge_symmetry_rows(basis, x0, &[0], [0.0, 0.0, 1.0], None, &pts).unwrap_err();
    assert!(e.to_string().contains("not symmetric"), "{e}");
}

/// A clamped cantilever strip (ν = 0, L = 4, width `b`, thickness `h`, `nx` × 1 elements) and
/// the large-rotation end moment μ = 2π D / L, which rolls it into one full circle (R = D/μ).
fn rollup_strip(
    nx: usize,
    b: f64,
    h: f64,
) -> (Body, Vec<ConstraintRow>, LargeRotationEdgeMoment, f64, f64) {
    rollup_strip_with(nx, b, h, MembraneStrain::Exact)
}

fn rollup_strip_with(
    nx: usize,
    b: f64,
    h: f64,
    membrane: MembraneStrain,
) -> (Body, Vec<ConstraintRow>, LargeRotationEdgeMoment, f64, f64) {
    let (body, rows, em) = rollup::strip(&Config { membrane, ..dms() }, nx, b, h).unwrap();
    (body, rows, em, rollup::L, rollup::full_circle_moment(h))
}

/// Force = −∇ of the load potential and stiffness = ∇ of the force (central differences), at a
/// strongly rotated configuration; at the reference it is the linearised moment.
#[test]
fn large_rotation_edge_moment_is_conservative_with_exact_stiffness() {
    let (body, _, mut em, l, mu) = rollup_strip(3, 0.5, 0.05);
    let n = body.model.num_dofs();
    // Bend the strip into an arc of 1.3 rad plus a small twist: x ↦ (R sin(x/R), y, R cos(x/R) − R).
    let r = l / 1.3;
    let x: Vec<[f64; 3]> = body
        .model
        .x0
        .iter()
        .map(|p| {
            let t = p[0] / r;
            [r * t.sin(), p[1], r * (t.cos() - 1.0) + 0.05 * p[0] * p[1]]
        })
        .collect();
    let theta = em.angles(&x).unwrap();
    assert!(theta.iter().all(|t| (*t - 1.3).abs() < 0.2), "{theta:?}");
    let mut f = vec![0.0; n];
    em.add_force(&x, 1.0, &mut f).unwrap();
    let mut k = vec![0.0; n * n];
    em.add_stiffness(&x, 1.0, &mut |i, j, v| {
        k[i * n + j] += v;
        Ok(())
    })
    .unwrap();
    let step = 1e-6;
    let (mut ef, mut ek, mut fmax, mut kmax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for j in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j / 3][j % 3] += step;
        xm[j / 3][j % 3] -= step;
        let dv = (em.potential(&xp).unwrap() - em.potential(&xm).unwrap()) / (2.0 * step);
        ef = ef.max((f[j] + dv).abs());
        fmax = fmax.max(f[j].abs());
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        em.add_force(&xp, 1.0, &mut fp).unwrap();
        em.add_force(&xm, 1.0, &mut fm).unwrap();
        for i in 0..n {
            let d = (fp[i] - fm[i]) / (2.0 * step);
            ek = ek.max((k[i * n + j] - d).abs());
            kmax = kmax.max(d.abs());
        }
    }
    assert!(
        ef <= 1e-7 * fmax,
        "force vs FD of potential: {ef:e} (max {fmax:e})"
    );
    assert!(
        ek <= 1e-6 * kmax,
        "stiffness vs FD of force: {ek:e} (max {kmax:e})"
    );
    for i in 0..n {
        for j in 0..i {
            assert!((k[i * n + j] - k[j * n + i]).abs() <= 1e-12 * kmax);
        }
    }
    // Small rotation: the linearised moment.
    let basis = body.basis();
    assert!(
        em.angles(&body.model.x0)
            .unwrap()
            .iter()
            .all(|t| t.abs() < 1e-14)
    );
    let mut lin = vec![0.0; n];
    let right = tag(basis.mesh(), "right");
    add_edge_moment(basis, &body.model.x0, &[right], &|_, _| mu, 4, &mut lin).unwrap();
    let mut f0 = vec![0.0; n];
    em.add_force(&body.model.x0, 1.0, &mut f0).unwrap();
    let lmax = lin.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..n {
        assert!(
            (f0[i] - lin[i]).abs() <= 1e-12 * lmax,
            "{i}: {} vs {}",
            f0[i],
            lin[i]
        );
    }
}

/// Max position error / L of the rolled strip against the circle x = R sin(s/R),
/// z = −R (1 − cos(s/R)), R = L / (2π λ), at the load levels `targets`.
fn rollup_errors(nx: usize, targets: &[f64]) -> Vec<f64> {
    targets.iter().map(|&t| rollup_error(nx, t)).collect()
}

/// Max position error / L of the rolled strip at the load level `target` (path 0 → target).
fn rollup_error(nx: usize, target: f64) -> f64 {
    rollup_error_with(nx, target, 0.05, MembraneStrain::Exact)
}

fn rollup_error_with(nx: usize, target: f64, h: f64, membrane: MembraneStrain) -> f64 {
    try_rollup_error(nx, target, h, membrane).unwrap()
}

fn try_rollup_error(
    nx: usize,
    target: f64,
    h: f64,
    membrane: MembraneStrain,
) -> Result<f64, String> {
    rollup::error(&Config { membrane, ..dms() }, nx, h, target)
        .unwrap()
        .1
}

/// The classic roll-up: the end moment μ = 2π D/L bends a clamped strip into a circle of radius
/// R = D/μ (pure bending, ν = 0); half the moment gives a half circle. The discrete answer
/// converges to the circle, slowly: quadratic rotation-free elements lock in membrane on
/// inextensible large bending (the error grows as h/L falls; see docs/paper/README.md).
#[test]
fn cantilever_rolls_up_into_a_circle_under_a_large_rotation_end_moment() {
    let e8 = rollup_errors(8, &[0.5]);
    let e16 = rollup_errors(16, &[0.5, 1.0]);
    eprintln!(
        "roll-up, position error / L: half circle {:.2e} (8 elements), {:.2e} (16); full circle {:.2e} (16)",
        e8[0], e16[0], e16[1]
    );
    assert!(e16[0] < e8[0] / 2.5, "no convergence: {e8:?} {e16:?}");
    assert!(e16[0] < 0.025 && e16[1] < 0.06, "{e16:?}");
}

/// Membrane locking in the roll-up: the half-circle error for h/L = 0.05 and 0.0125, exact
/// strain against the Regge interpolant. Measured (16 elements): exact 4.7e-3 → 1.9e-2 (locks,
/// 4x worse on the thinner strip), Regge 4.2e-3 → 3.1e-4; Regge converges from 9.3e-4 at 8
/// elements on the thin strip (exact 1.1e-1). At h/L = 0.2 Regge stops with an indefinite
/// tangent at λ ≈ 0.31–0.38 while the exact strain passes (README, membrane strain).
#[test]
fn rollup_error_against_thickness_exact_and_regge() {
    let e = |n, h, m| {
        let r = rollup_error_with(n, 0.5, h, m);
        eprintln!(
            "roll-up half circle, {m}, h/L = {}, {n} elements: error / L {r:.2e}",
            h / 4.0
        );
        r
    };
    let (ex_thick, ex_thin) = (
        e(16, 0.2, MembraneStrain::Exact),
        e(16, 0.05, MembraneStrain::Exact),
    );
    let (rg_thick, rg_thin) = (
        e(16, 0.2, MembraneStrain::Regge1),
        e(16, 0.05, MembraneStrain::Regge1),
    );
    let rg_thin8 = e(8, 0.05, MembraneStrain::Regge1);
    assert!(ex_thin > 3.0 * ex_thick, "exact: expected locking");
    assert!(
        rg_thin < 1.5 * rg_thick,
        "regge1 locks: {rg_thick:e} -> {rg_thin:e}"
    );
    assert!(rg_thin < rg_thin8, "regge1: no convergence");
    assert!(rg_thin < ex_thin / 10.0, "{rg_thin:e} against {ex_thin:e}");
}

/// Diagnostic (ignored: about 10 s): why a narrow strip (b = 0.5) stops short of the full circle.
/// At 84 % of the full-circle moment the softest mode of the tangent is out of plane (along y)
/// and the moment's load stiffness has pushed it far below the internal stiffness alone: the
/// strip is close to a lateral bifurcation. Run with
/// `cargo test --release --test shell_bcs -- --ignored --nocapture narrow_strip`.
#[test]
#[ignore]
fn narrow_strip_rollup_approaches_an_out_of_plane_bifurcation() {
    use rkdms::linalg::{Assembler, sparse_to_dense};
    let (body, rows, em, _, _) = rollup_strip(16, 0.5, 0.05);
    let mut sys = ShellStatic::new(&body.model, &rows, vec![0.0; body.model.num_dofs()]).unwrap();
    sys.edge_moment = Some(em);
    let t = sparse_to_dense(sys.elim.t());
    let n = body.model.num_dofs();
    let mut lambda = 0.0;
    let mut out = Vec::new();
    for target in [0.5, 0.8, 0.84] {
        let stepping = LoadStepping {
            initial_increment: 0.02,
            max_increment: 0.02,
            lambda_end: target,
            ..Default::default()
        };
        // Each target runs the path from λ = 0 (cheap at this size).
        let pts = stepping
            .run(&mut sys, &NewtonParams::default(), |_| {
                std::ops::ControlFlow::Continue(())
            })
            .map_err(|e| e.reason.to_string())
            .unwrap();
        let p = pts.last().unwrap();
        lambda = p.lambda;
        let x = sys.positions(&p.u);
        let mut asm = Assembler::new(body.model.pattern().clone());
        let mut f = vec![0.0; n];
        body.model.tangent(&x, &mut asm, &mut f).unwrap();
        let kint = sparse_to_dense(asm.matrix());
        let mut k = kint.clone();
        sys.edge_moment
            .as_ref()
            .unwrap()
            .add_stiffness(&x, -p.lambda, &mut |i, j, v| {
                k[(i, j)] += v;
                Ok(())
            })
            .unwrap();
        let softest = |kk: &nalgebra::DMatrix<f64>| {
            let eig = nalgebra::SymmetricEigen::new(t.transpose() * kk * &t);
            let (imin, lmin) =
                eig.eigenvalues
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |a, (i, &v)| if v < a.1 { (i, v) } else { a },
                    );
            let v = &t * eig.eigenvectors.column(imin);
            let mut share = [0.0; 3];
            for a in 0..n / 3 {
                for i in 0..3 {
                    share[i] += v[3 * a + i] * v[3 * a + i];
                }
            }
            (lmin, share)
        };
        let (l_tot, share) = softest(&k);
        let (l_int, _) = softest(&kint);
        eprintln!(
            "λ = {lambda:.2}: softest eigenvalue {l_tot:.3e} (internal tangent alone {l_int:.3e}), mode share x/y/z {:.3}/{:.3}/{:.3}",
            share[0], share[1], share[2]
        );
        out.push((l_tot, l_int, share));
    }
    assert!((lambda - 0.84).abs() < 1e-9);
    let (l_tot, l_int, share) = out[2];
    assert!(share[1] > 0.9, "softest mode not out of plane: {share:?}");
    assert!(l_tot < 0.5 * l_int && l_tot < 0.5 * out[1].0, "{out:?}");
}
