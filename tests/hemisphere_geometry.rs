//! Geometric error of the fitted hemisphere (issue 12, docs/study/hemisphere_error.md): the
//! quarter with the 18° hole is represented by quadratic DMS control points fitted to the exact
//! sphere map. Sampled inside every triangle: the radius deviation |X| − R and the umbilic defect
//! of the second fundamental form, R·‖a⁻¹b − I/R‖ (0 on the exact sphere).

use rkdms::basis::BasisPoint;
use rkdms::cases::common::{Body, Geometry, case_configs};
use rkdms::cases::hemisphere::{E, NU, RADIUS, THICKNESS};
use rkdms::mesh::generate::{Diagonal, rectangle};
use rkdms::shell::ShellMaterial;
use rkdms::shell::geometry::{SphereRect, SurfaceMap};
use rkdms::shell::kinematics::RefPoint;

/// (max |X| − R relative, RMS of it, max umbilic defect) over 12 interior points per triangle.
fn geometric_error(n: usize, geometry: Geometry) -> (f64, f64, f64) {
    let mut cfg = case_configs(Some("cells-centroid".parse().unwrap()))
        .pop()
        .unwrap();
    cfg.membrane = rkdms::shell::assumed::MembraneStrain::Regge1;
    let map = SphereRect::hemisphere_quarter(RADIUS);
    let (x0, y0, lx, ly) = map.domain();
    let mesh = rectangle(n, n, x0, y0, lx, ly, Diagonal::Slash).unwrap();
    let mat = ShellMaterial::new(E, NU, THICKNESS).unwrap();
    let body = Body::new(&cfg, mesh, &map as &dyn SurfaceMap, geometry, mat).unwrap();
    let basis = body.basis();
    let m = basis.mesh();
    let x = &body.model.x0;
    let (mut worst, mut sum2, mut count, mut umb) = (0.0f64, 0.0, 0usize, 0.0f64);
    let mut bp = BasisPoint::default();
    // Barycentric points off the edges and off the triangle's medians (knot lines).
    let bary = [
        [0.6, 0.25, 0.15],
        [0.15, 0.6, 0.25],
        [0.25, 0.15, 0.6],
        [0.4, 0.33, 0.27],
        [0.33, 0.27, 0.4],
        [0.27, 0.4, 0.33],
        [0.8, 0.13, 0.07],
        [0.07, 0.8, 0.13],
        [0.13, 0.07, 0.8],
        [0.45, 0.48, 0.07],
        [0.07, 0.45, 0.48],
        [0.48, 0.07, 0.45],
    ];
    for t in 0..m.num_triangles() {
        let [a, b, c] = m.triangle_points(t);
        for l in &bary {
            let p = a * l[0] + b * l[1] + c * l[2];
            basis.eval(t, &p, &mut bp).unwrap();
            let (mut r, mut d, mut h) = ([0.0; 3], [[0.0; 3]; 2], [[0.0; 3]; 3]);
            for i in 0..bp.len() {
                let xa = x[bp.nodes[i] as usize];
                for k in 0..3 {
                    r[k] += bp.value[i] * xa[k];
                    d[0][k] += bp.grad[i][0] * xa[k];
                    d[1][k] += bp.grad[i][1] * xa[k];
                    for (hj, bj) in h.iter_mut().zip(bp.hess[i]) {
                        hj[k] += bj * xa[k];
                    }
                }
            }
            let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            let e = dot(r, r).sqrt() / RADIUS - 1.0;
            worst = worst.max(e.abs());
            sum2 += e * e;
            count += 1;
            let nrm = [
                d[0][1] * d[1][2] - d[0][2] * d[1][1],
                d[0][2] * d[1][0] - d[0][0] * d[1][2],
                d[0][0] * d[1][1] - d[0][1] * d[1][0],
            ];
            let nl = dot(nrm, nrm).sqrt();
            let nv = [nrm[0] / nl, nrm[1] / nl, nrm[2] / nl];
            let (a11, a12, a22) = (dot(d[0], d[0]), dot(d[0], d[1]), dot(d[1], d[1]));
            let (b11, b12, b22) = (dot(h[0], nv), dot(h[1], nv), dot(h[2], nv));
            let det = a11 * a22 - a12 * a12;
            // Shape operator a⁻¹b; on the sphere with the outward normal it is −I/R.
            let s11 = (a22 * b11 - a12 * b12) / det;
            let s12 = (a22 * b12 - a12 * b22) / det;
            let s21 = (a11 * b12 - a12 * b11) / det;
            let s22 = (a11 * b22 - a12 * b12) / det;
            let inv = 1.0 / RADIUS;
            let defect =
                RADIUS * ((s11 + inv).powi(2) + s12 * s12 + s21 * s21 + (s22 + inv).powi(2)).sqrt();
            umb = umb.max(defect);
        }
    }
    (worst, (sum2 / count as f64).sqrt(), umb)
}

/// Shape operators a⁻¹b and area weights at the model's own quadrature points, i.e. the
/// reference curvature the bending term uses (projected Hessians for `proj1-deg2`).
fn model_shape_operators(n: usize, rule: &str, g: Geometry) -> Vec<(nalgebra::Matrix2<f64>, f64)> {
    let mut cfg = case_configs(Some(rule.parse().unwrap())).pop().unwrap();
    cfg.membrane = rkdms::shell::assumed::MembraneStrain::Regge1;
    let map = SphereRect::hemisphere_quarter(RADIUS);
    let (x0, y0, lx, ly) = map.domain();
    let mesh = rectangle(n, n, x0, y0, lx, ly, Diagonal::Slash).unwrap();
    let mat = ShellMaterial::new(E, NU, THICKNESS).unwrap();
    let body = Body::new(&cfg, mesh, &map as &dyn SurfaceMap, g, mat).unwrap();
    let tab = &body.model.table;
    (0..tab.num_points())
        .map(|q| {
            let fr = tab.functions_at(q);
            let x: Vec<[f64; 3]> = tab.node[fr.clone()]
                .iter()
                .map(|&a| body.model.x0[a as usize])
                .collect();
            let rp = RefPoint::new(&tab.grad[fr.clone()], &tab.hess[fr], &x).unwrap();
            let sh = rp.metric().try_inverse().unwrap() * rp.curvature();
            (sh, tab.qp_w[q] * rp.da())
        })
        .collect()
}

/// Area-weighted RMS of R·‖S − T‖ over paired points.
fn rms_distance(s: &[(nalgebra::Matrix2<f64>, f64)], t: &[nalgebra::Matrix2<f64>]) -> f64 {
    let (mut a, mut w) = (0.0, 0.0);
    for ((x, da), y) in s.iter().zip(t) {
        a += da * (RADIUS * (x - y).norm()).powi(2);
        w += da;
    }
    (a / w).sqrt()
}

/// The fitted sphere is within 1e-4 R in radius on 16×16×2, and both errors fall with
/// refinement (radius at least ~h³: factor 6 per halving; pointwise curvature by 1.5 per halving). Printed values are
/// in docs/study/hemisphere_error.md (`cargo test --release --test hemisphere_geometry -- --nocapture`).
#[test]
fn fitted_hemisphere_is_close_to_the_sphere_and_converges() {
    let mut prev: Option<(f64, f64, f64)> = None;
    for n in [8, 16] {
        for (name, g) in [("qi", Geometry::Qi), ("l2", Geometry::L2)] {
            let e = geometric_error(n, g);
            println!(
                "{n}x{n}x2 {name}: max | |X|/R - 1 | = {:.3e}, rms {:.3e}, max R |a^-1 b + I/R| = {:.3e}",
                e.0, e.1, e.2
            );
            if n == 16 {
                assert!(e.0 < 1e-4, "{name} 16x16x2: {e:?}");
            }
            if g == Geometry::Qi {
                if let Some(p) = prev {
                    assert!(
                        e.0 < p.0 / 6.0 && e.2 < p.2 / 1.5,
                        "{name} {n}: {e:?} vs {p:?}"
                    );
                }
                prev = Some(e);
            }
        }
        for rule in ["cells-centroid", "proj1-deg2"] {
            let qi = model_shape_operators(n, rule, Geometry::Qi);
            let l2 = model_shape_operators(n, rule, Geometry::L2);
            let exact = vec![-nalgebra::Matrix2::identity() / RADIUS; qi.len()];
            let l2s: Vec<_> = l2.iter().map(|p| p.0).collect();
            let (dq, dl, dd) = (
                rms_distance(&qi, &exact),
                rms_distance(&l2, &exact),
                rms_distance(&qi, &l2s),
            );
            println!(
                "{n}x{n}x2 {rule}: RMS over the model's points of R |a^-1 b + I/R|: qi {dq:.3e}, l2 {dl:.3e}; of R |S_qi - S_l2| {dd:.3e}"
            );
            // The curvature error falls with the mesh (first order).
            assert!(dq < 0.15 * 8.0 / n as f64, "{rule} {n}: {dq:e}");
        }
    }
}
