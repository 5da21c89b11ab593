//! Properties of the bases against independent truth: partition of unity, polynomial reproduction,
//! C¹ continuity, finite-difference derivatives, and clear errors on bad input.
mod common;
use common::*;
use rkdms::basis::bezier::Bezier;
use rkdms::basis::dms::Dms;
use rkdms::basis::knots::{BoundaryRule, KnotParams};
use rkdms::basis::rk::Rk;
use rkdms::basis::{Basis, BasisPoint, Jet};
use rkdms::geom::Vec2;
use rkdms::mesh::Mesh;

/// Sample points of triangle t: random interior, vertices, edge points, points on knot segments.
fn samples(basis: &dyn Basis, t: usize, rng: &mut Rng, with_lines: bool) -> Vec<Vec2> {
    let mesh = basis.mesh();
    let [a, b, c] = mesh.triangle_points(t);
    let mut pts = vec![a, b, c, 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)];
    for _ in 0..8 {
        pts.push(random_point_in(mesh, t, rng, 0.0));
        let s = rng.next();
        pts.push(a + s * (b - a));
    }
    if with_lines {
        for seg in basis.break_segments(t).iter().take(40) {
            let p = seg[0] + rng.next() * (seg[1] - seg[0]);
            let (l, _) = rkdms::geom::barycentric(&p, &[a, b, c]);
            if l.iter().all(|&x| x >= 0.0) {
                pts.push(p);
            }
        }
    }
    pts
}

fn check_pu(basis: &dyn Basis, rng: &mut Rng) -> (f64, f64, f64) {
    let mesh = basis.mesh();
    let h = mesh.max_edge_length();
    let mut bp = BasisPoint::default();
    let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
    for t in 0..mesh.num_triangles() {
        for p in samples(basis, t, rng, true) {
            basis.eval(t, &p, &mut bp).unwrap();
            let (v, g, hh) = bp.interpolate(&vec![1.0; mesh.num_nodes()]);
            e0 = e0.max((v - 1.0).abs());
            e1 = e1.max(h * (g[0].abs() + g[1].abs()));
            e2 = e2.max(h * h * (hh[0].abs() + hh[1].abs() + hh[2].abs()));
        }
    }
    (e0, e1, e2)
}

fn quadratic(c: [f64; 6]) -> impl Fn(&Vec2) -> Jet {
    move |p: &Vec2| {
        let (x, y) = (p.x, p.y);
        (
            c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y,
            [
                c[1] + 2.0 * c[3] * x + c[4] * y,
                c[2] + c[4] * x + 2.0 * c[5] * y,
            ],
            [2.0 * c[3], c[4], 2.0 * c[5]],
        )
    }
}

fn meshes() -> Vec<(&'static str, Mesh)> {
    vec![
        ("structured 6x6", unit_square(6)),
        ("perturbed 6x6", perturbed_square(6, 0.2, 7)),
    ]
}

#[test]
fn dms_partition_of_unity_on_knot_lines_vertices_and_boundary() {
    let mut rng = Rng(11);
    for (name, mesh) in meshes() {
        for offset in [0.02, 0.08, 0.25, 0.4] {
            let dms = Dms::new(
                mesh.clone(),
                &KnotParams {
                    offset,
                    ..Default::default()
                },
            )
            .unwrap();
            let (e0, e1, e2) = check_pu(&dms, &mut rng);
            assert!(
                e0 < 1e-13 && e1 < 1e-11 && e2 < 1e-8,
                "{name} ρ={offset}: PU {e0:e} {e1:e} {e2:e}"
            );
        }
    }
}

#[test]
fn dms_with_inside_boundary_clouds_loses_partition_of_unity_at_the_boundary() {
    let mesh = unit_square(4);
    let p = KnotParams {
        boundary: BoundaryRule::In,
        ..Default::default()
    };
    let dms = Dms::new(mesh.clone(), &p).unwrap();
    let mut bp = BasisPoint::default();
    // A point on the bottom edge: the sum drops well below 1 (dms.md §2.4 table: error 1.0).
    let p0 = Vec2::new(0.3, 0.0);
    let t = mesh.locate_closed(&p0).unwrap();
    dms.eval(t, &p0, &mut bp).unwrap();
    let s: f64 = bp.value.iter().sum();
    assert!(s < 0.5, "sum on the boundary with inside clouds = {s}");
    // ... while the interior is still exact.
    let p1 = Vec2::new(0.5, 0.5 + 1e-3);
    let t = mesh.locate_closed(&p1).unwrap();
    dms.eval(t, &p1, &mut bp).unwrap();
    let s: f64 = bp.value.iter().sum();
    assert!((s - 1.0).abs() < 1e-13);
}

fn check_reproduction(basis: &dyn Basis, rng: &mut Rng, margin: f64) -> (f64, f64, f64) {
    let mesh = basis.mesh();
    let h = mesh.max_edge_length();
    let mut bp = BasisPoint::default();
    let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
    for trial in 0..3 {
        let c = [
            rng.next(),
            rng.next() - 0.5,
            rng.next(),
            2.0 * rng.next() - 1.0,
            rng.next(),
            rng.next() - 0.5,
        ];
        let f = quadratic(c);
        let coef = basis.quasi_interpolate(&f);
        for t in 0..mesh.num_triangles() {
            let pts: Vec<Vec2> = if margin > 0.0 {
                (0..6)
                    .map(|_| random_point_in(mesh, t, rng, margin))
                    .collect()
            } else {
                samples(basis, t, rng, trial == 0)
            };
            for p in pts {
                basis.eval(t, &p, &mut bp).unwrap();
                let (v, g, hh) = bp.interpolate(&coef);
                let (fv, fg, fh) = f(&p);
                e0 = e0.max((v - fv).abs());
                e1 = e1.max(h * ((g[0] - fg[0]).abs() + (g[1] - fg[1]).abs()));
                e2 = e2.max(h * h * (0..3).map(|k| (hh[k] - fh[k]).abs()).sum::<f64>());
            }
        }
    }
    (e0, e1, e2)
}

#[test]
fn dms_reproduces_quadratics_with_blossom_coefficients() {
    let mut rng = Rng(5);
    for (name, mesh) in meshes() {
        for offset in [0.08, 0.25] {
            let dms = Dms::new(
                mesh.clone(),
                &KnotParams {
                    offset,
                    ..Default::default()
                },
            )
            .unwrap();
            let (e0, e1, e2) = check_reproduction(&dms, &mut rng, 0.0);
            assert!(
                e0 < 1e-12 && e1 < 1e-10 && e2 < 1e-7,
                "{name} ρ={offset}: {e0:e} {e1:e} {e2:e}"
            );
        }
    }
}

#[test]
fn rkdms_reproduces_quadratics_with_nodal_values() {
    let mut rng = Rng(6);
    for (name, mesh) in meshes() {
        let rk = Rk::new(Dms::new(mesh.clone(), &KnotParams::paper()).unwrap());
        let (e0, e1, e2) = check_reproduction(&rk, &mut rng, 0.05);
        // Tolerances scaled by cond(D) ≈ 1e4 (dms.md §3.2).
        assert!(
            e0 < 1e-10 && e1 < 1e-8 && e2 < 1e-5,
            "{name}: {e0:e} {e1:e} {e2:e}"
        );
    }
}

#[test]
fn bezier_partition_of_unity_and_reproduction() {
    let mut rng = Rng(8);
    for (name, mesh) in meshes() {
        let bz = Bezier::new(mesh);
        let (e0, e1, e2) = check_pu(&bz, &mut rng);
        assert!(
            e0 < 1e-14 && e1 < 1e-12 && e2 < 1e-11,
            "{name}: {e0:e} {e1:e} {e2:e}"
        );
        let (e0, e1, e2) = check_reproduction(&bz, &mut rng, 0.0);
        assert!(
            e0 < 1e-13 && e1 < 1e-12 && e2 < 1e-11,
            "{name}: {e0:e} {e1:e} {e2:e}"
        );
    }
}

/// Gradient jump of the function with coefficients `c` across interior edges, scaled by h, sampled
/// at distance ε on both sides.
fn max_slope_jump(basis: &dyn Basis, c: &[f64], eps: f64, rng: &mut Rng) -> f64 {
    let mesh = basis.mesh();
    let h = mesh.max_edge_length();
    let mut bp = BasisPoint::default();
    let mut worst = 0.0f64;
    for e in 0..mesh.num_edges() {
        let [t1, t2] = mesh.edge_tris[e];
        if t2 == rkdms::mesh::NONE {
            continue;
        }
        let [a, b] = mesh.edges[e].map(|v| mesh.vertices[v as usize]);
        let tan = (b - a).normalize();
        let n = Vec2::new(-tan.y, tan.x);
        for _ in 0..3 {
            let s = 0.15 + 0.7 * rng.next();
            let x = a + s * (b - a);
            let mut g = [[0.0; 2]; 2];
            for (k, (t, sign)) in [(t1, 1.0), (t2, -1.0)].iter().enumerate() {
                // Pick the side of n that lies in triangle t.
                let mut p = x + *sign * eps * h * n;
                let (l, _) = rkdms::geom::barycentric(&p, &mesh.triangle_points(*t as usize));
                if l.iter().any(|&v| v < 0.0) {
                    p = x - *sign * eps * h * n;
                }
                basis.eval(*t as usize, &p, &mut bp).unwrap();
                g[k] = bp.interpolate(c).1;
            }
            worst =
                worst.max(h * ((g[0][0] - g[1][0]).powi(2) + (g[0][1] - g[1][1]).powi(2)).sqrt());
        }
    }
    worst
}

#[test]
fn dms_is_c1_across_mesh_edges_and_rkdms_is_not() {
    let mesh = perturbed_square(4, 0.2, 3);
    let mut rng = Rng(2);
    let dms = Dms::new(mesh.clone(), &KnotParams::paper()).unwrap();
    // Each basis function on its own: use random coefficients (all functions at once).
    let c: Vec<f64> = (0..mesh.num_nodes()).map(|_| rng.next() - 0.5).collect();
    let j7 = max_slope_jump(&dms, &c, 1e-7, &mut Rng(4));
    let j9 = max_slope_jump(&dms, &c, 1e-9, &mut Rng(4));
    assert!(
        j9 < j7 / 30.0 && j9 < 1e-3,
        "DMS slope jump does not shrink with ε: {j7:e} -> {j9:e}"
    );
    let rk = Rk::new(dms);
    let r4 = max_slope_jump(&rk, &c, 1e-3, &mut Rng(4));
    let r5 = max_slope_jump(&rk, &c, 1e-4, &mut Rng(4));
    // RKDMS is only C⁰: the jump stays O(1) as ε shrinks (dms.md §3.3 measured 2.71).
    assert!(
        r5 > 0.05 && r5 > 0.5 * r4,
        "RKDMS slope jump {r4:e} -> {r5:e}"
    );
}

fn fd_check(basis: &dyn Basis, rng: &mut Rng, margin: f64) -> (f64, f64) {
    let mesh = basis.mesh();
    let c: Vec<f64> = (0..mesh.num_nodes()).map(|_| rng.next() - 0.5).collect();
    let mut bp = BasisPoint::default();
    let h = mesh.max_edge_length();
    let dx = 1e-6 * h;
    let mut errs = Vec::new();
    let mut herrs = Vec::new();
    for t in 0..mesh.num_triangles() {
        for _ in 0..5 {
            let p = random_point_in(mesh, t, rng, margin);
            basis.eval(t, &p, &mut bp).unwrap();
            let (_, g, hs) = bp.interpolate(&c);
            let mut gfd = [0.0; 2];
            let mut hfd = [[0.0; 2]; 2];
            for k in 0..2 {
                let mut e = Vec2::zeros();
                e[k] = dx;
                basis.eval(t, &(p + e), &mut bp).unwrap();
                let (vp, gp, _) = bp.interpolate(&c);
                basis.eval(t, &(p - e), &mut bp).unwrap();
                let (vm, gm, _) = bp.interpolate(&c);
                gfd[k] = (vp - vm) / (2.0 * dx);
                hfd[k] = [(gp[0] - gm[0]) / (2.0 * dx), (gp[1] - gm[1]) / (2.0 * dx)];
            }
            let gs = g[0].abs() + g[1].abs() + 1.0 / h;
            errs.push(((gfd[0] - g[0]).abs() + (gfd[1] - g[1]).abs()) / gs);
            let hsc = hs[0].abs() + hs[1].abs() + hs[2].abs() + 1.0 / (h * h);
            herrs.push(
                ((hfd[0][0] - hs[0]).abs() + (hfd[1][1] - hs[2]).abs() + (hfd[0][1] - hs[1]).abs())
                    / hsc,
            );
        }
    }
    // Median-robust: second derivatives jump across knot lines, so a few samples straddle them.
    errs.sort_by(f64::total_cmp);
    herrs.sort_by(f64::total_cmp);
    (errs[errs.len() * 95 / 100], herrs[herrs.len() * 90 / 100])
}

#[test]
fn derivatives_match_finite_differences() {
    let mesh = perturbed_square(4, 0.2, 9);
    let dms = Dms::new(mesh.clone(), &KnotParams::paper()).unwrap();
    let (g, h) = fd_check(&dms, &mut Rng(1), 0.0);
    assert!(g < 1e-7 && h < 1e-6, "DMS FD errors {g:e} {h:e}");
    let rk = Rk::new(dms);
    let (g, h) = fd_check(&rk, &mut Rng(1), 0.05);
    assert!(g < 1e-7 && h < 1e-6, "RKDMS FD errors {g:e} {h:e}");
    let bz = Bezier::new(mesh);
    let (g, h) = fd_check(&bz, &mut Rng(1), 0.0);
    assert!(g < 1e-8 && h < 1e-7, "Bezier FD errors {g:e} {h:e}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let mesh = unit_square(3);
    for off in [0.0, -0.1, 0.7, f64::NAN] {
        let e = Dms::new(
            mesh.clone(),
            &KnotParams {
                offset: off,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("knot offset"), "{e}");
    }
    // Knots along the mesh lines: directions 0° and 45° without search put three knots on a line.
    let p = KnotParams {
        interior_angles: [0.0, 45.0],
        search: false,
        ..Default::default()
    };
    let e = Dms::new(mesh.clone(), &p).unwrap_err().to_string();
    assert!(e.contains("triangle") && e.contains("collinear"), "{e}");
    let dms = Dms::new(mesh.clone(), &KnotParams::default()).unwrap();
    let mut bp = BasisPoint::default();
    let e = dms
        .eval(0, &Vec2::new(f64::NAN, 0.1), &mut bp)
        .unwrap_err()
        .to_string();
    assert!(e.contains("non-finite"), "{e}");
    assert!(dms.eval(999, &Vec2::new(0.1, 0.1), &mut bp).is_err());
    // RKDMS on a mesh edge: D is singular there (dms.md §3.3) -> hard error, not NaN.
    let rk = Rk::new(dms);
    let [a, b] = mesh.edges[mesh.edges.iter().position(|_| true).unwrap()];
    let _ = (a, b);
    let x = Vec2::new(0.5, 0.5); // a vertex-free point on the diagonal of the middle square
    let t = mesh.locate_closed(&x).unwrap();
    let e = rk.eval(t, &x, &mut bp).unwrap_err().to_string();
    assert!(e.contains("rank-deficient"), "{e}");
    assert!(
        mesh.locate_closed(&Vec2::new(1.5, 0.5))
            .unwrap_err()
            .to_string()
            .contains("outside")
    );
}
