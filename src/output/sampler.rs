//! Display triangulation of a spline surface: each parametric triangle is split into `4^level`
//! sub-triangles and the surface `x(ξ) = Σ N_a(ξ) x_a` is evaluated at their corners.
//! Basis values are computed once; mapping a new set of control points is a gather.

use crate::basis::{Basis, BasisPoint};
use crate::error::Result;
use crate::geom::Vec2;

pub struct SurfaceSampler {
    /// Parametric position of every display point.
    pub param: Vec<Vec2>,
    /// Display triangles (indices into `param`); points are not shared between elements,
    /// so C⁰ bases display their kinks faithfully.
    pub triangles: Vec<[u32; 3]>,
    offsets: Vec<usize>,
    nodes: Vec<u32>,
    values: Vec<f64>,
}

impl SurfaceSampler {
    /// `level` = number of uniform refinements per triangle (0: the parametric triangles).
    pub fn new(basis: &dyn Basis, level: u32) -> Result<SurfaceSampler> {
        let mesh = basis.mesh();
        let k = 1usize << level;
        // Bases not evaluable on edges (RKDMS) are sampled a hair inside each triangle.
        let shrink = if basis.evaluable_on_edges() {
            0.0
        } else {
            1e-6
        };
        let mut s = SurfaceSampler {
            param: Vec::new(),
            triangles: Vec::new(),
            offsets: vec![0],
            nodes: Vec::new(),
            values: Vec::new(),
        };
        let mut bp = BasisPoint::default();
        for t in 0..mesh.num_triangles() {
            let [a, b, c] = mesh.triangle_points(t);
            let g = (a + b + c) / 3.0;
            let mut index = vec![vec![0u32; k + 1]; k + 1];
            for i in 0..=k {
                for j in 0..=(k - i) {
                    let (u, v) = (i as f64 / k as f64, j as f64 / k as f64);
                    let p = a + u * (b - a) + v * (c - a);
                    let p = p + shrink * (g - p);
                    basis.eval(t, &p, &mut bp)?;
                    index[i][j] = s.param.len() as u32;
                    s.param.push(p);
                    s.nodes.extend_from_slice(&bp.nodes);
                    s.values.extend_from_slice(&bp.value);
                    s.offsets.push(s.nodes.len());
                }
            }
            for i in 0..k {
                for j in 0..(k - i) {
                    s.triangles
                        .push([index[i][j], index[i + 1][j], index[i][j + 1]]);
                    if j + i + 1 < k {
                        s.triangles
                            .push([index[i + 1][j], index[i + 1][j + 1], index[i][j + 1]]);
                    }
                }
            }
        }
        Ok(s)
    }

    pub fn num_points(&self) -> usize {
        self.param.len()
    }

    /// Interpolates per-node 3-vectors (control points, displacements, velocities).
    pub fn map(&self, x: &[[f64; 3]]) -> Vec<[f64; 3]> {
        (0..self.param.len())
            .map(|p| {
                let mut y = [0.0; 3];
                for i in self.offsets[p]..self.offsets[p + 1] {
                    let xa = x[self.nodes[i] as usize];
                    let w = self.values[i];
                    y[0] += w * xa[0];
                    y[1] += w * xa[1];
                    y[2] += w * xa[2];
                }
                y
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::dms::Dms;
    use crate::basis::knots::KnotParams;
    use crate::mesh::generate::{Diagonal, rectangle};

    #[test]
    fn sampler_reproduces_a_quadratic_surface_and_covers_the_area() {
        let mesh = rectangle(3, 2, 0.0, 0.0, 1.0, 1.0, Diagonal::Slash).unwrap();
        let basis = Dms::new(mesh, &KnotParams::default()).unwrap();
        let f = |p: &Vec2| p.x * p.x - 2.0 * p.x * p.y + 0.5 * p.y;
        let jet = |p: &Vec2| {
            (
                f(p),
                [2.0 * p.x - 2.0 * p.y, -2.0 * p.x + 0.5],
                [2.0, -2.0, 0.0],
            )
        };
        let c = basis.quasi_interpolate(&jet);
        let cx = basis.quasi_interpolate(&|p: &Vec2| (p.x, [1.0, 0.0], [0.0; 3]));
        let cy = basis.quasi_interpolate(&|p: &Vec2| (p.y, [0.0, 1.0], [0.0; 3]));
        let ctrl: Vec<[f64; 3]> = (0..c.len()).map(|a| [cx[a], cy[a], c[a]]).collect();
        let s = SurfaceSampler::new(&basis, 2).unwrap();
        assert_eq!(s.triangles.len(), 12 * 16);
        let y = s.map(&ctrl);
        let mut area = 0.0;
        for (p, q) in s.param.iter().zip(&y) {
            assert!((q[0] - p.x).abs() < 1e-12 && (q[1] - p.y).abs() < 1e-12);
            assert!((q[2] - f(p)).abs() < 1e-12, "{} vs {}", q[2], f(p));
        }
        for t in &s.triangles {
            let [a, b, c] = t.map(|i| s.param[i as usize]);
            area += 0.5 * crate::geom::d(&a, &b, &c);
        }
        assert!((area - 1.0).abs() < 1e-12, "area {area}");
    }
}
