//! Quadratic Bézier (Bernstein) triangles: the C⁰ baseline of the paper (6 nodes per triangle).
//!
//! On triangle `t` with barycentric coordinates λ: `B_200 = λ0²`, `B_110 = 2 λ0 λ1`, … The vertex
//! coefficients are nodal values; the edge coefficients are control points (not on the surface).
//! Bézier is what DMS becomes as the knot offset tends to 0.

use super::{Basis, BasisPoint, Jet};
use crate::error::Result;
use crate::geom::{Vec2, barycentric};
use crate::mesh::Mesh;

#[derive(Clone, Debug)]
pub struct Bezier {
    mesh: Mesh,
}

impl Bezier {
    pub fn new(mesh: Mesh) -> Bezier {
        Bezier { mesh }
    }
}

/// Pairs (i, j) of barycentric indices of the six Bernstein polynomials, in
/// [`Mesh::triangle_nodes`] order: vertices 0, 1, 2, then edges (0,1), (1,2), (2,0).
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0)];

impl Basis for Bezier {
    fn name(&self) -> &'static str {
        "bezier"
    }
    fn mesh(&self) -> &Mesh {
        &self.mesh
    }
    fn eval(&self, t: usize, p: &Vec2, out: &mut BasisPoint) -> Result<()> {
        super::check_eval_args(&self.mesh, t, p)?;
        let w = self.mesh.triangle_points(t);
        let (l, g) = barycentric(p, &w);
        out.clear();
        let nodes = self.mesh.triangle_nodes(t);
        for (k, &(i, j)) in PAIRS.iter().enumerate() {
            let c = if i == j { 1.0 } else { 2.0 };
            let val = c * l[i] * l[j];
            let grad = c * (g[i] * l[j] + g[j] * l[i]);
            let hxx = c * 2.0 * g[i].x * g[j].x;
            let hxy = c * (g[i].x * g[j].y + g[j].x * g[i].y);
            let hyy = c * 2.0 * g[i].y * g[j].y;
            out.push(nodes[k], val, [grad.x, grad.y], [hxx, hxy, hyy]);
        }
        Ok(())
    }
    /// Vertex values and edge control points `c_e = f(m) − ⅛ (b − a)ᵀ ∇²f(m) (b − a)`: exact on P2.
    fn quasi_interpolate(&self, f: &dyn Fn(&Vec2) -> Jet) -> Vec<f64> {
        let m = &self.mesh;
        let nv = m.num_vertices();
        let mut c = vec![0.0; m.num_nodes()];
        for v in 0..nv {
            c[v] = f(&m.vertices[v]).0;
        }
        for (e, [a, b]) in m.edges.iter().enumerate() {
            c[nv + e] =
                super::edge_coefficient(f, &m.vertices[*a as usize], &m.vertices[*b as usize]);
        }
        c
    }
}
