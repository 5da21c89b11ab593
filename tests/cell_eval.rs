//! `Basis::eval_points` resolves the DMS spline pieces once per knot cell: the jets must be
//! those of `Basis::eval` at every point, bit for bit, on structured, perturbed, curved and
//! far-from-origin meshes.
use rkdms::basis::dms::Dms;
use rkdms::basis::knots::KnotParams;
use rkdms::basis::{Basis, BasisPoint};
use rkdms::mesh::Mesh;
use rkdms::mesh::generate::{
    Diagonal, TriangleSplit, perturb_interior, plate_with_hole_unstructured, rectangle,
    triangle_domain,
};
use rkdms::quadrature::{QuadPoint, Rule, points};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Compares every point of every element; returns the number of points checked.
fn check(mesh: Mesh, params: &KnotParams, rules: &[&str]) -> usize {
    let dms = Dms::new(mesh, params).unwrap();
    let mut checked = 0;
    let mut bp = BasisPoint::default();
    let mut want = BasisPoint::default();
    for rule in rules {
        let rule: Rule = rule.parse().unwrap();
        for t in 0..dms.mesh().num_triangles() {
            let segs = dms.break_segments(t);
            let mut reference = Vec::new();
            points(&rule, &dms.mesh().triangle_points(t), &segs, &mut reference).unwrap();
            let mut qps = Vec::new();
            let mut k = 0;
            dms.eval_points(
                t,
                &rule,
                &segs,
                &mut qps,
                &mut bp,
                &mut |q: &QuadPoint, got| {
                    assert_eq!(*q, reference[k], "{rule} t {t}: point {k}");
                    dms.eval(t, &q.p, &mut want).unwrap();
                    assert_eq!(got.nodes, want.nodes, "{rule} t {t} point {k}");
                    assert_eq!(
                        bits(&got.value),
                        bits(&want.value),
                        "{rule} t {t} point {k}"
                    );
                    assert_eq!(
                        bits(got.grad.as_flattened()),
                        bits(want.grad.as_flattened()),
                        "{rule} t {t} point {k}"
                    );
                    assert_eq!(
                        bits(got.hess.as_flattened()),
                        bits(want.hess.as_flattened()),
                        "{rule} t {t} point {k}"
                    );
                    k += 1;
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(k, reference.len());
            assert_eq!(qps, reference);
            checked += k;
        }
    }
    checked
}

#[test]
fn cell_evaluation_is_bitwise_pointwise_on_structured_meshes() {
    let rules = ["cells-deg2", "cells-deg4", "cells-deg1", "gauss-deg2"];
    let p = KnotParams::default();
    for diag in [Diagonal::Slash, Diagonal::Alternating] {
        let m = rectangle(6, 5, 0.0, 0.0, 1.0, 0.9, diag).unwrap();
        assert!(check(m, &p, &rules) > 0);
    }
    // The paper's small offset gives thin knot cells.
    let m = rectangle(5, 5, 0.0, 0.0, 1.0, 1.0, Diagonal::Backslash).unwrap();
    assert!(check(m, &KnotParams::paper(), &rules) > 0);
    let m = triangle_domain(3, 1.0, TriangleSplit::SixTriangles).unwrap();
    assert!(check(m, &p, &rules[..2]) > 0);
}

#[test]
fn cell_evaluation_is_bitwise_pointwise_on_perturbed_curved_and_far_meshes() {
    let p = KnotParams::default();
    let rules = ["cells-deg2", "cells-deg4"];
    let m = rectangle(6, 6, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let m = perturb_interior(&m, 0.2, 7).unwrap();
    assert!(check(m, &p, &rules) > 0);
    let (m, _) = plate_with_hole_unstructured(0.3, 1.0, 0.25).unwrap();
    assert!(check(m, &p, &rules) > 0);
    // Far from the origin: the margins scale with the coordinates.
    let m = rectangle(4, 4, 1.0e4, -3.0e3, 0.5, 0.5, Diagonal::Slash).unwrap();
    assert!(check(m, &p, &rules) > 0);
}

#[test]
fn cell_evaluation_rejects_a_missing_triangle() {
    let m = rectangle(2, 2, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
    let dms = Dms::new(m, &KnotParams::default()).unwrap();
    let mut qps = Vec::new();
    let mut bp = BasisPoint::default();
    let rule: Rule = "cells-deg2".parse().unwrap();
    let r = dms.eval_points(99, &rule, &[], &mut qps, &mut bp, &mut |_, _| Ok(()));
    assert!(r.is_err());
}
