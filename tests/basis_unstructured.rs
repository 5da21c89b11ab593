//! The bases on unstructured (spade) meshes: domains with a curved hole and a reflex corner.
mod common;
use common::Rng;
use rkdms::basis::dms::Dms;
use rkdms::basis::knots::KnotParams;
use rkdms::basis::{Basis, BasisPoint};
use rkdms::geom::Vec2;
use rkdms::mesh::Mesh;
use rkdms::mesh::generate::{plate_with_hole_unstructured, polygon_unstructured};

fn pu_and_reproduction(dms: &Dms) -> (f64, f64) {
    let mesh = dms.mesh();
    let f = |p: &Vec2| {
        (
            1.0 + p.x - 2.0 * p.y + 0.5 * p.x * p.x + p.x * p.y - 0.3 * p.y * p.y,
            [1.0 + p.x + p.y, -2.0 + p.x - 0.6 * p.y],
            [1.0, 1.0, -0.6],
        )
    };
    let c = dms.quasi_interpolate(&f);
    let ones = vec![1.0; mesh.num_nodes()];
    let mut bp = BasisPoint::default();
    let mut rng = Rng(3);
    let (mut pu, mut rep) = (0.0f64, 0.0f64);
    for t in 0..mesh.num_triangles() {
        let [a, b, cc] = mesh.triangle_points(t);
        let mut pts = vec![a, b, cc, 0.5 * (a + b), 0.5 * (b + cc), 0.5 * (cc + a)];
        for _ in 0..4 {
            let (u, v) = (rng.next(), rng.next());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            pts.push(a + u * (b - a) + v * (cc - a));
        }
        for p in pts {
            dms.eval(t, &p, &mut bp).unwrap();
            pu = pu.max((bp.interpolate(&ones).0 - 1.0).abs());
            let (v, g, h) = bp.interpolate(&c);
            let (fv, fg, fh) = f(&p);
            let e = [
                (v - fv).abs(),
                (g[0] - fg[0]).abs() + (g[1] - fg[1]).abs(),
                1e-3 * ((h[0] - fh[0]).abs() + (h[1] - fh[1]).abs() + (h[2] - fh[2]).abs()),
            ];
            rep = rep.max(e[0]).max(e[1]).max(e[2]);
        }
    }
    (pu, rep)
}

#[test]
fn dms_on_the_unstructured_plate_with_hole() {
    let (mesh, _map) = plate_with_hole_unstructured(0.5, 2.0, 0.3).unwrap();
    for offset in [0.08, 0.4] {
        let dms = Dms::new(
            mesh.clone(),
            &KnotParams {
                offset,
                ..Default::default()
            },
        )
        .unwrap();
        let (pu, rep) = pu_and_reproduction(&dms);
        assert!(
            pu < 1e-12 && rep < 1e-9,
            "ρ={offset}: PU {pu:e}, P2 reproduction {rep:e}"
        );
    }
}

#[test]
fn dms_at_a_reflex_boundary_corner() {
    // L-shaped domain: the vertex (1, 1) is a reflex (270°) boundary corner.
    let outer = [
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 1.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.0, 2.0),
    ]
    .map(|(x, y)| Vec2::new(x, y));
    let mesh: Mesh = polygon_unstructured(&outer, &[], 0.25, vec![], |_, _| None).unwrap();
    let dms = Dms::new(mesh.clone(), &KnotParams::default()).unwrap();
    let (pu, rep) = pu_and_reproduction(&dms);
    assert!(
        pu < 1e-12 && rep < 1e-9,
        "L-shape: PU {pu:e}, P2 reproduction {rep:e}"
    );
}
