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

use super::element::skew;
use super::model::ShellModel;
use crate::basis::{Basis, BasisPoint};
use crate::constraints::edge_pieces;
use crate::constraints::shell::{RefFrame, eval_at_point};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use nalgebra::{Matrix3, Vector3};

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
        let mu = moment_at(moment, q)?;
        let fr = &q.frame;
        let n = fr.n;
        let c = outward_conormal(mesh, q)?;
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

/// The moment per unit length at an edge point; an error naming the point if not finite.
fn moment_at(moment: &dyn Fn(&Vec2, &V3) -> f64, q: &EdgeQp) -> Result<f64> {
    let mu = moment(&q.p, &q.frame.x);
    if !mu.is_finite() {
        return Err(Error::Input(format!(
            "edge moment {mu} at ({}, {}) is not finite",
            q.p.x, q.p.y
        )));
    }
    Ok(mu)
}

/// The outward unit conormal c at an edge point: in the reference tangent plane, ⊥ to the edge,
/// pointing out of the domain.
fn outward_conormal(mesh: &crate::mesh::Mesh, q: &EdgeQp) -> Result<V3> {
    let fr = &q.frame;
    let t = Vector3::from(fr.along(&q.tangent));
    let mut c = t.cross(&Vector3::from(fr.n)).normalize();
    // Orientation: compare with the image of an inward parametric step.
    let tri = mesh.locate_closed(&q.p)?;
    let [pa, pb, pc] = mesh.triangle_points(tri);
    let inward = Vector3::from(fr.along(&((pa + pb + pc) / 3.0 - q.p)));
    if c.dot(&inward) > 0.0 {
        c = -c;
    }
    Ok(c.into())
}

/// One quadrature point of a [`LargeRotationEdgeMoment`].
#[derive(Clone, Debug)]
struct MomentPoint {
    nodes: Vec<u32>,
    grad: Vec<[f64; 2]>,
    /// μ dS (moment times the reference length weight).
    weight: f64,
    /// Reference unit normal N and outward conormal c (the rotation axis is T = N × c).
    n0: Vector3<f64>,
    c0: Vector3<f64>,
    /// Angle of the last evaluation (branch of atan2 to stay on).
    theta: f64,
}

/// An edge moment μ per unit reference length that stays a moment at large rotation: the load
/// potential is −∫ μ θ dS, θ the rotation angle of the current normal n about the reference edge
/// tangent T, θ = atan2(n·c, n·N) (c the reference outward conormal, N the reference normal; the
/// same sign as [`add_edge_moment`], to which it reduces at small rotation). The load is
/// conservative; its force is μ ∂θ/∂x and its load stiffness μ ∂²θ/∂x² (symmetric, exact).
/// θ is continued past ±π by choosing, at every evaluation, the branch nearest the previous one
/// (so a cantilever can roll up into a full circle, θ = 2π at its tip), which assumes that one
/// Newton correction rotates the normal by less than π.
#[derive(Clone, Debug)]
pub struct LargeRotationEdgeMoment {
    points: Vec<MomentPoint>,
}

/// Derivatives of θ at one point: ∂ã3/∂x_a = s_a per function, the gradient w and, when asked
/// for, the Hessian h with respect to ã3 = a1 × a2.
struct MomentKinematics {
    s: Vec<Matrix3<f64>>,
    /// w = (P/J) ∂θ/∂n, ∂θ/∂x_a = s_aᵀ w.
    w: Vector3<f64>,
    /// ∂²θ/∂ã3² (ã3 = a1 × a2).
    h: Matrix3<f64>,
}

impl LargeRotationEdgeMoment {
    /// Quadrature points (`points` Gauss points per polynomial piece) on the edges with `tags`,
    /// moment `moment(p, X)` per unit reference length.
    pub fn new(
        basis: &dyn Basis,
        x0: &[[f64; 3]],
        tags: &[u32],
        moment: &dyn Fn(&Vec2, &V3) -> f64,
        points: usize,
    ) -> Result<LargeRotationEdgeMoment> {
        let mesh = basis.mesh();
        let mut out = Vec::new();
        for_each_edge_qp(basis, x0, tags, points, &mut |q| {
            let mu = moment_at(moment, q)?;
            let c = outward_conormal(mesh, q)?;
            out.push(MomentPoint {
                nodes: q.bp.nodes.clone(),
                grad: q.bp.grad.clone(),
                weight: mu * q.ds,
                n0: Vector3::from(q.frame.n),
                c0: Vector3::from(c),
                theta: 0.0,
            });
            Ok(())
        })?;
        Ok(LargeRotationEdgeMoment { points: out })
    }

    /// Adds the points of `other` (moments on further edges).
    pub fn extend(&mut self, other: LargeRotationEdgeMoment) {
        self.points.extend(other.points);
    }

    /// Number of quadrature points.
    pub fn num_points(&self) -> usize {
        self.points.len()
    }

    /// θ at one point for control points `x` (on the branch nearest the point's last θ) and its
    /// derivatives; does not change the stored branch.
    fn kinematics(
        mp: &MomentPoint,
        x: &[[f64; 3]],
        hessian: bool,
    ) -> Result<(f64, MomentKinematics)> {
        let (mut a1, mut a2) = (Vector3::zeros(), Vector3::zeros());
        for (i, &a) in mp.nodes.iter().enumerate() {
            let p = Vector3::from(x[a as usize]);
            a1 += mp.grad[i][0] * p;
            a2 += mp.grad[i][1] * p;
        }
        let a3 = a1.cross(&a2);
        let jac = a3.norm();
        if !(jac.is_finite() && jac > 0.0) {
            return Err(Error::Input(
                "edge moment: the surface has collapsed at an edge point".into(),
            ));
        }
        let n = a3 / jac;
        let (y, z) = (n.dot(&mp.c0), n.dot(&mp.n0));
        let r2 = y * y + z * z;
        if r2 < 1e-24 {
            return Err(Error::Input(
                "edge moment: the normal has turned onto the rotation axis".into(),
            ));
        }
        let mut theta = y.atan2(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        theta += two_pi * ((mp.theta - theta) / two_pi).round();
        // ∂θ/∂n and ∂²θ/∂n².
        let g = (z * mp.c0 - y * mp.n0) / r2;
        let pj = (Matrix3::identity() - n * n.transpose()) / jac;
        let w = pj * g;
        let s: Vec<Matrix3<f64>> = mp
            .grad
            .iter()
            .map(|gr| gr[1] * skew(&a1) - gr[0] * skew(&a2))
            .collect();
        let h = if hessian {
            let gn = (mp.c0 * mp.n0.transpose() - mp.n0 * mp.c0.transpose()) / r2
                - 2.0 * (z * mp.c0 - y * mp.n0) * (y * mp.c0 + z * mp.n0).transpose() / (r2 * r2);
            // Hessian of g·n(ã3) for fixed g (as in the element kernel), plus the chain term.
            let gdn = g.dot(&n);
            let hg = -(g * n.transpose()
                + n * g.transpose()
                + gdn * (Matrix3::identity() - 3.0 * n * n.transpose()))
                / (jac * jac);
            pj * gn * pj + hg
        } else {
            Matrix3::zeros()
        };
        Ok((theta, MomentKinematics { s, w, h }))
    }

    /// Rotation angle θ at every point (for output and tests).
    pub fn angles(&self, x: &[[f64; 3]]) -> Result<Vec<f64>> {
        self.points
            .iter()
            .map(|mp| Ok(Self::kinematics(mp, x, false)?.0))
            .collect()
    }

    /// Load potential −Σ μ θ dS at `x` (continues the branch of θ).
    pub fn potential(&mut self, x: &[[f64; 3]]) -> Result<f64> {
        let mut v = 0.0;
        for mp in &mut self.points {
            let (theta, _) = Self::kinematics(mp, x, false)?;
            mp.theta = theta;
            v -= mp.weight * theta;
        }
        Ok(v)
    }

    /// `f += scale · μ ∂θ/∂x` (the external force; continues the branch of θ).
    pub fn add_force(&mut self, x: &[[f64; 3]], scale: f64, f: &mut [f64]) -> Result<()> {
        for mp in &mut self.points {
            let (theta, k) = Self::kinematics(mp, x, false)?;
            mp.theta = theta;
            for (i, &a) in mp.nodes.iter().enumerate() {
                let fa = k.s[i].tr_mul(&k.w) * (scale * mp.weight);
                for j in 0..3 {
                    f[3 * a as usize + j] += fa[j];
                }
            }
        }
        Ok(())
    }

    /// Calls `add(row, col, v)` with `scale · μ ∂²θ/∂x²` (full DOF indices, both triangles).
    pub fn add_stiffness(
        &self,
        x: &[[f64; 3]],
        scale: f64,
        add: &mut dyn FnMut(usize, usize, f64) -> Result<()>,
    ) -> Result<()> {
        for mp in &self.points {
            let (_, k) = Self::kinematics(mp, x, true)?;
            let wx = skew(&k.w).transpose();
            let sc = scale * mp.weight;
            for (ia, &a) in mp.nodes.iter().enumerate() {
                let hs = k.h * k.s[ia];
                for (ib, &b) in mp.nodes.iter().enumerate() {
                    let (ga, gb) = (mp.grad[ia], mp.grad[ib]);
                    let gam = ga[0] * gb[1] - ga[1] * gb[0];
                    let kab = (k.s[ib].tr_mul(&hs)).transpose() + gam * wx;
                    for i in 0..3 {
                        for j in 0..3 {
                            add(3 * a as usize + i, 3 * b as usize + j, sc * kab[(i, j)])?;
                        }
                    }
                }
            }
        }
        Ok(())
    }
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
    let s = density * model.material().thickness();
    surface_load(model, [s * g[0], s * g[1], s * g[2]])
}
