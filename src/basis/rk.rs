//! Reproducing-kernel correction of the merged DMS basis (RKDMS, paper Eq. 7–12, dms.md §3).
//!
//! `Φ_a(x) = b(x)ᵀ H(z_a) Ñ_a(x)` with `z_a = (x − x_a)/h`, `H(z) = [1, z1, z2, z1², z1 z2, z2²]`,
//! `D(x) = Σ_a Ñ_a H(z_a) H(z_a)ᵀ`, `D b = e1`. `x_a` is the node (vertex or edge midpoint) and `h`
//! the shortest edge of the containing triangle: the scaling leaves Φ unchanged and only improves
//! the conditioning of D. First and second derivatives follow dms.md §3.2.
//!
//! D is singular on every mesh edge and vertex (at most 5 node functions are nonzero there), so
//! RKDMS can only be evaluated strictly inside triangles; an evaluation where cond(D) exceeds
//! [`Rk::cond_limit`] is a hard error. RKDMS is a near-interpolant: its coefficients are (close to)
//! nodal values, and the quasi-interpolant is plain nodal interpolation.

use super::dms::Dms;
use super::{Basis, BasisPoint, Jet};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::mesh::Mesh;
use nalgebra::{Matrix6, SymmetricEigen, Vector6};

#[derive(Clone, Debug)]
pub struct Rk {
    dms: Dms,
    /// Local length per triangle (its shortest edge).
    hloc: Vec<f64>,
    /// Largest admissible cond(D) (2-norm); beyond it evaluation fails.
    pub cond_limit: f64,
}

fn h_vec(z: &Vec2) -> [Vector6<f64>; 6] {
    // H, H_1, H_2, H_11, H_12, H_22 (derivatives with respect to z).
    [
        Vector6::new(1.0, z.x, z.y, z.x * z.x, z.x * z.y, z.y * z.y),
        Vector6::new(0.0, 1.0, 0.0, 2.0 * z.x, z.y, 0.0),
        Vector6::new(0.0, 0.0, 1.0, 0.0, z.x, 2.0 * z.y),
        Vector6::new(0.0, 0.0, 0.0, 2.0, 0.0, 0.0),
        Vector6::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
        Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 2.0),
    ]
}

impl Rk {
    pub fn new(dms: Dms) -> Rk {
        let m = dms.mesh();
        let hloc = (0..m.num_triangles())
            .map(|t| {
                let [a, b, c] = m.triangle_points(t);
                (b - a).norm().min((c - b).norm()).min((a - c).norm())
            })
            .collect();
        Rk {
            dms,
            hloc,
            cond_limit: 1e12,
        }
    }

    pub fn dms(&self) -> &Dms {
        &self.dms
    }

    /// Evaluates and returns cond(D) (scaled basis, 2-norm).
    pub fn eval_with_cond(&self, t: usize, p: &Vec2, out: &mut BasisPoint) -> Result<f64> {
        let mut n = BasisPoint::default();
        self.dms.eval(t, p, &mut n)?;
        let mesh = self.dms.mesh();
        let h = self.hloc[t];
        let k = n.len();
        let mut hs = Vec::with_capacity(k);
        let mut d = Matrix6::<f64>::zeros();
        let mut dd = [Matrix6::<f64>::zeros(); 2];
        let mut ddd = [Matrix6::<f64>::zeros(); 3]; // 11, 12, 22
        for i in 0..k {
            let xa = mesh.node_position(n.nodes[i] as usize);
            let z = (p - xa) / h;
            let hv = h_vec(&z);
            // Derivatives with respect to x: ∂_k H = H_{,k}/h, ∂_kl H = H_{,kl}/h².
            let hk = [hv[1] / h, hv[2] / h];
            let hkl = [hv[3] / (h * h), hv[4] / (h * h), hv[5] / (h * h)];
            let nv = n.value[i];
            let ng = n.grad[i];
            let nh = n.hess[i];
            let hh = hv[0] * hv[0].transpose();
            d += nv * hh;
            let sym = |a: &Vector6<f64>, b: &Vector6<f64>| a * b.transpose() + b * a.transpose();
            for c in 0..2 {
                dd[c] += ng[c] * hh + nv * sym(&hk[c], &hv[0]);
            }
            for (c, (a, b)) in [(0usize, 0usize), (0, 1), (1, 1)].iter().enumerate() {
                ddd[c] += nh[c] * hh
                    + ng[*a] * sym(&hk[*b], &hv[0])
                    + ng[*b] * sym(&hk[*a], &hv[0])
                    + nv * (sym(&hkl[c], &hv[0]) + sym(&hk[*a], &hk[*b]));
            }
            hs.push((hv[0], hk, hkl));
        }
        let eig = SymmetricEigen::new(d);
        let lmax = eig.eigenvalues.max();
        let lmin = eig.eigenvalues.min();
        let cond = if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        };
        if cond.is_nan() || cond > self.cond_limit {
            return Err(Error::Basis(format!(
                "RKDMS moment matrix is rank-deficient at ({}, {}) in triangle {t} (cond(D) = {cond:e}, \
                 {k} nonzero DMS functions): RKDMS cannot be evaluated on or near mesh edges and vertices",
                p.x, p.y
            )));
        }
        let inv = |r: &Vector6<f64>| -> Vector6<f64> {
            let y = eig.eigenvectors.transpose() * r;
            eig.eigenvectors * y.component_div(&eig.eigenvalues)
        };
        let e1 = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let b = inv(&e1);
        let bk = [-inv(&(dd[0] * b)), -inv(&(dd[1] * b))];
        let bkl = [
            -inv(&(ddd[0] * b + dd[0] * bk[0] + dd[0] * bk[0])),
            -inv(&(ddd[1] * b + dd[0] * bk[1] + dd[1] * bk[0])),
            -inv(&(ddd[2] * b + dd[1] * bk[1] + dd[1] * bk[1])),
        ];
        out.clear();
        for i in 0..k {
            let (hv, hk, hkl) = &hs[i];
            let nv = n.value[i];
            let ng = n.grad[i];
            let nh = n.hess[i];
            let c0 = b.dot(hv);
            let ck = [bk[0].dot(hv) + b.dot(&hk[0]), bk[1].dot(hv) + b.dot(&hk[1])];
            let val = c0 * nv;
            let grad = [ck[0] * nv + c0 * ng[0], ck[1] * nv + c0 * ng[1]];
            let mut hess = [0.0; 3];
            for (c, (a, bb)) in [(0usize, 0usize), (0, 1), (1, 1)].iter().enumerate() {
                let ckl =
                    bkl[c].dot(hv) + bk[*a].dot(&hk[*bb]) + bk[*bb].dot(&hk[*a]) + b.dot(&hkl[c]);
                hess[c] = ckl * nv + ck[*a] * ng[*bb] + ck[*bb] * ng[*a] + c0 * nh[c];
            }
            out.push(n.nodes[i], val, grad, hess);
        }
        Ok(cond)
    }
}

impl Basis for Rk {
    fn name(&self) -> &'static str {
        "rkdms"
    }
    fn mesh(&self) -> &Mesh {
        self.dms.mesh()
    }
    fn eval(&self, t: usize, p: &Vec2, out: &mut BasisPoint) -> Result<()> {
        self.eval_with_cond(t, p, out).map(|_| ())
    }
    /// Nodal interpolation `q_a = f(x_a)`: exact on P2 by the reproducing conditions.
    fn quasi_interpolate(&self, f: &dyn Fn(&Vec2) -> Jet) -> Vec<f64> {
        let m = self.dms.mesh();
        (0..m.num_nodes())
            .map(|a| f(&m.node_position(a)).0)
            .collect()
    }
    fn break_segments(&self, t: usize) -> Vec<[Vec2; 2]> {
        self.dms.break_segments(t)
    }
    fn evaluable_on_edges(&self) -> bool {
        false
    }
}
