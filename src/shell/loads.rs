//! External loads of a shell as load vectors in the full DOF space (3 per node, DOF = 3a + i),
//! work-conjugate to the displacement coefficients: `f_a = ∫ N_a t`. All are dead loads (fixed in
//! space; scale them by the load factor λ of the path solver).
//!
//! * [`add_point_force`]: a force F at a parametric point (error if the point is outside the
//!   domain): `f_a += N_a(p) F`.
//! * [`add_edge_traction`]: a force per unit **reference** length t(p, X) on tagged edges,
//!   `f_a += ∫ N_a t dS`, dS = |∂X/∂s| ds along the mapped edge; Gauss–Legendre with `points`
//!   points on every polynomial piece of the edge (exact tractions such as Kirsch's vary).
//! * [`add_edge_moment`]: a moment per unit reference length μ about the edge tangent T (right
//!   hand, T oriented so that c = T × N is the outward conormal). Work μ δθ with the rotation
//!   δθ = −N·∂δu/∂c of the normal towards c, so `f_a,i += −∫ μ N_i ∂N_a/∂c dS`. This is the
//!   linearised (small rotation) moment: at large rotation a dead force system does not stay a
//!   pure couple.
//! * [`surface_load`], [`self_weight`]: a force per unit reference area, and ρ h g.
//!
//! Units: the caller's, consistent (forces N, lengths m in SI). For bases that cannot be
//! evaluated on edges (RKDMS) the edge points are moved `1e-3 h` inside, as for the constraints.

use super::model::ShellModel;
use crate::basis::{Basis, BasisPoint};
use crate::constraints::edge_pieces;
use crate::constraints::shell::{RefFrame, eval_at_point};
use crate::error::{Error, Result};
use crate::geom::Vec2;

type V3 = [f64; 3];

fn check_len(basis: &dyn Basis, f: &[f64]) -> Result<()> {
    if f.len() != 3 * basis.num_functions() {
        return Err(Error::Input(format!(
            "load vector of length {} for {} basis functions (3 DOFs each)",
            f.len(),
            basis.num_functions()
        )));
    }
    Ok(())
}

/// `f_a += N_a(p) F` for a point force `force` at the parametric point `p`.
pub fn add_point_force(basis: &dyn Basis, p: &Vec2, force: V3, f: &mut [f64]) -> Result<()> {
    check_len(basis, f)?;
    if !force.iter().all(|v| v.is_finite()) {
        return Err(Error::Input(format!(
            "point force {force:?} at ({}, {}) is not finite",
            p.x, p.y
        )));
    }
    let bp = eval_at_point(basis, p)
        .map_err(|e| Error::Input(format!("point force at ({}, {}): {e}", p.x, p.y)))?;
    for i in 0..bp.len() {
        let a = bp.nodes[i] as usize;
        for k in 0..3 {
            f[3 * a + k] += bp.value[i] * force[k];
        }
    }
    Ok(())
}

/// A quadrature point on a boundary edge: basis values there, reference frame, parametric point,
/// outward parametric normal, parametric unit tangent and the weight dS (reference length).
struct EdgeQp<'a> {
    p: Vec2,
    tangent: Vec2,
    bp: &'a BasisPoint,
    frame: RefFrame,
    ds: f64,
}

fn for_each_edge_qp(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    points: usize,
    f: &mut dyn FnMut(&EdgeQp) -> Result<()>,
) -> Result<()> {
    let mesh = basis.mesh();
    if x0.len() != basis.num_functions() {
        return Err(Error::Input(format!(
            "{} reference control points for {} basis functions",
            x0.len(),
            basis.num_functions()
        )));
    }
    let (gx, gw) = crate::quadrature::gauss_legendre(points)?;
    let mut bp = BasisPoint::default();
    let mut count = 0;
    for e in mesh.boundary_edges() {
        if !tags.contains(&mesh.edge_tag[e]) {
            continue;
        }
        count += 1;
        let ep = edge_pieces(basis, e)?;
        let tan = ep.b - ep.a;
        let len = tan.norm();
        let tangent = tan / len;
        let inward = if basis.evaluable_on_edges() {
            0.0
        } else {
            1e-3 * ep.hmin
        };
        for w in ep.breaks.windows(2) {
            for (xg, wg) in gx.iter().zip(&gw) {
                let sp = w[0] + 0.5 * (xg + 1.0) * (w[1] - w[0]);
                let p = ep.a + sp * tan - inward * ep.normal;
                basis.eval(ep.triangle, &p, &mut bp)?;
                let frame = RefFrame::new(&bp, x0)
                    .map_err(|e| Error::Mesh(format!("edge point ({}, {}): {e}", p.x, p.y)))?;
                let jt = frame.along(&tangent);
                let ds = 0.5
                    * wg
                    * (w[1] - w[0])
                    * len
                    * (jt[0] * jt[0] + jt[1] * jt[1] + jt[2] * jt[2]).sqrt();
                f(&EdgeQp {
                    p,
                    tangent,
                    bp: &bp,
                    frame,
                    ds,
                })?;
            }
        }
    }
    if count == 0 {
        return Err(Error::Input(format!(
            "no boundary edge carries the load tag(s) {tags:?}"
        )));
    }
    Ok(())
}

/// `f_a += ∫ N_a t(p, X) dS` over the edges with `tags`; `t` is force per unit reference length,
/// a function of the parametric point p and the reference point X.
pub fn add_edge_traction(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    traction: &dyn Fn(&Vec2, &V3) -> V3,
    points: usize,
    f: &mut [f64],
) -> Result<()> {
    check_len(basis, f)?;
    for_each_edge_qp(basis, x0, tags, points, &mut |q| {
        let t = traction(&q.p, &q.frame.x);
        if !t.iter().all(|v| v.is_finite()) {
            return Err(Error::Input(format!(
                "edge traction {t:?} at ({}, {}) is not finite",
                q.p.x, q.p.y
            )));
        }
        for i in 0..q.bp.len() {
            let a = q.bp.nodes[i] as usize;
            for k in 0..3 {
                f[3 * a + k] += q.ds * q.bp.value[i] * t[k];
            }
        }
        Ok(())
    })
}

/// Linearised edge moment μ(p, X) per unit reference length about the edge tangent (see the
/// module docs for the sign): `f_a,i += −∫ μ N_i ∂N_a/∂c dS`, c the outward unit conormal.
pub fn add_edge_moment(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    moment: &dyn Fn(&Vec2, &V3) -> f64,
    points: usize,
    f: &mut [f64],
) -> Result<()> {
    check_len(basis, f)?;
    let mesh = basis.mesh();
    for_each_edge_qp(basis, x0, tags, points, &mut |q| {
        let mu = moment(&q.p, &q.frame.x);
        if !mu.is_finite() {
            return Err(Error::Input(format!(
                "edge moment {mu} at ({}, {}) is not finite",
                q.p.x, q.p.y
            )));
        }
        let fr = &q.frame;
        // Outward conormal c: in the tangent plane, ⊥ to the edge, pointing out of the domain.
        let t = fr.along(&q.tangent);
        let n = fr.n;
        let mut c = [
            t[1] * n[2] - t[2] * n[1],
            t[2] * n[0] - t[0] * n[2],
            t[0] * n[1] - t[1] * n[0],
        ];
        // Orientation: compare with the image of an inward parametric step.
        let tri = mesh.locate_closed(&q.p)?;
        let [pa, pb, pc] = mesh.triangle_points(tri);
        let inward = fr.along(&((pa + pb + pc) / 3.0 - q.p));
        if c[0] * inward[0] + c[1] * inward[1] + c[2] * inward[2] > 0.0 {
            c = [-c[0], -c[1], -c[2]];
        }
        let cn = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        let c = [c[0] / cn, c[1] / cn, c[2] / cn];
        // ∂/∂c = (A^α · c) ∂/∂ξ^α with the contravariant basis A^α = G^{αβ} A_β.
        let g11 = fr.a1.iter().map(|v| v * v).sum::<f64>();
        let g22 = fr.a2.iter().map(|v| v * v).sum::<f64>();
        let g12 = fr.a1.iter().zip(&fr.a2).map(|(a, b)| a * b).sum::<f64>();
        let det = g11 * g22 - g12 * g12;
        let c1 = fr.a1.iter().zip(&c).map(|(a, b)| a * b).sum::<f64>();
        let c2 = fr.a2.iter().zip(&c).map(|(a, b)| a * b).sum::<f64>();
        let (k1, k2) = ((g22 * c1 - g12 * c2) / det, (g11 * c2 - g12 * c1) / det);
        for i in 0..q.bp.len() {
            let a = q.bp.nodes[i] as usize;
            let dc = q.bp.grad[i][0] * k1 + q.bp.grad[i][1] * k2;
            for k in 0..3 {
                f[3 * a + k] -= q.ds * mu * n[k] * dc;
            }
        }
        Ok(())
    })
}

/// A force `p` per unit reference area (N/m²), fixed in space: `f_a = ∫ N_a p dA₀`.
pub fn surface_load(model: &ShellModel, p: V3) -> Result<Vec<f64>> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(Error::Input(format!("surface load {p:?} is not finite")));
    }
    Ok(model.dead_load(p))
}

/// Self-weight: density ρ (kg/m³) times thickness h times gravity g (m/s², a vector, e.g.
/// [0, 0, −9.81]) per unit reference area.
pub fn self_weight(model: &ShellModel, density: f64, g: V3) -> Result<Vec<f64>> {
    if !(density.is_finite() && density >= 0.0) {
        return Err(Error::Input(format!(
            "density must be finite and non-negative, got {density}"
        )));
    }
    let s = density * model.material.thickness();
    surface_load(model, [s * g[0], s * g[1], s * g[2]])
}
