//! Assumed membrane strain: the membrane energy is evaluated on a projection R(E) of the exact
//! covariant Green–Lagrange membrane strain E = ½ (a_αβ − A_αβ) onto linear symmetric tensors
//! per triangle, the cure for membrane locking of the quadratic C¹ discretisation
//! (`shared/notes/locking.md`). Bending is untouched.
//!
//! The variants differ in the moments that define R on each triangle T (λ_k barycentric,
//! t_e = v_j − v_i the parametric edge vector, packed components [11, 22, 12] in the
//! parametric coordinates ξ, so tᵀ E t = t₁² E₁₁ + t₂² E₂₂ + 2 t₁ t₂ E₁₂):
//!
//! | variant | space of R | moments (all equal for R and E) | per triangle |
//! |---|---|---|---|
//! | `regge1` | P1(T, Sym) | ∫_e tᵀE t λ_i ds, ∫_e tᵀE t λ_j ds on each edge; ∫_T E | 6 + 3 |
//! | `l2-p1` | P1(T, Sym) | ∫_T λ_k E (L² projection, discontinuous) | 9 |
//! | `l2-p0` | constants | ∫_T E | 3 |
//!
//! * Patch test: every variant reproduces ∫_T R : S = ∫_T E : S for constant S (the interior
//!   moments ∫_T E are among the conditions or implied), so a constant-stress state is in
//!   equilibrium when the interior moments are exact: the basis table's cell rule makes them so.
//! * Regge (Neunteufel & Schöberl 2021): the edge moments need only the tangential derivative
//!   along the edge, which is single-valued for any C⁰ basis, so R is tangential–tangential
//!   continuous across edges on DMS and on Bézier. The edge integrals are split where knot
//!   lines cross the edge (Gauss–Legendre, 2 points a piece: exact for the cubic integrand).
//!   RKDMS cannot be evaluated on mesh edges (singular moment matrix): its edge points are moved
//!   inside each triangle by 1e-7 of the edge, so continuity holds only to that offset.
//! * Counting (locking.md): `regge1` has ≈ 12 V membrane constraints for ≈ 12 V DOFs, `l2-p1`
//!   18 V (stiffer), `l2-p0` 6 V (risk of spurious modes).
//!
//! Energy W_m = Σ_q w_q dA_q ψ(Q_q R(ξ_q)) with the element's quadrature; force and tangent are
//! its exact derivatives: with the moments m(x) (linear in E), R = Λ(ξ) G⁻¹ m,
//! f = J(x)ᵀ μ, K = Jᵀ D J + Σ μ_r ∂²m_r/∂x², μ = G⁻ᵀ Σ_q Λ_qᵀ S_q, D = G⁻ᵀ (Σ_q Λ_qᵀ C̃_q Λ_q) G⁻¹.

use super::kinematics::RefPoint;
use super::material::ShellMaterial;
use crate::basis::table::BasisTable;
use crate::basis::{Basis, BasisPoint};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use nalgebra::{DMatrix, Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

type V3 = Vector3<f64>;

/// Which membrane strain the energy uses (scene key `basis.membrane_strain`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MembraneStrain {
    /// The exact Green–Lagrange strain at every quadrature point.
    #[default]
    #[serde(rename = "exact")]
    Exact,
    #[serde(rename = "regge1")]
    Regge1,
    #[serde(rename = "l2-p1")]
    L2P1,
    #[serde(rename = "l2-p0")]
    L2P0,
}

impl MembraneStrain {
    pub const ALL: [MembraneStrain; 4] = [
        MembraneStrain::Exact,
        MembraneStrain::Regge1,
        MembraneStrain::L2P1,
        MembraneStrain::L2P0,
    ];
    pub fn name(&self) -> &'static str {
        match self {
            MembraneStrain::Exact => "exact",
            MembraneStrain::Regge1 => "regge1",
            MembraneStrain::L2P1 => "l2-p1",
            MembraneStrain::L2P0 => "l2-p0",
        }
    }
    /// Number of moments (= coefficients of R) per triangle.
    fn moments(&self) -> usize {
        match self {
            MembraneStrain::Exact => 0,
            MembraneStrain::Regge1 | MembraneStrain::L2P1 => 9,
            MembraneStrain::L2P0 => 3,
        }
    }
    /// P1 coefficients (3 per vertex) or constants.
    fn linear(&self) -> bool {
        !matches!(self, MembraneStrain::L2P0)
    }
}

impl std::str::FromStr for MembraneStrain {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        MembraneStrain::ALL
            .iter()
            .find(|m| m.name() == s)
            .copied()
            .ok_or_else(|| {
                Error::Input(format!(
                    "membrane_strain = \"{s}\": expected one of exact, regge1, l2-p1, l2-p0"
                ))
            })
    }
}

impl std::fmt::Display for MembraneStrain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Maximum number of moments.
const NM: usize = 9;

/// Precomputed data of the assumed membrane strain for every element of a basis table.
#[derive(Clone, Debug)]
pub struct AssumedMembrane {
    pub variant: MembraneStrain,
    nm: usize,
    /// G⁻¹ per element (nm × nm, row-major).
    ginv: Vec<[f64; NM * NM]>,
    /// λ(ξ) = L ξ + l per element: rows [L_k0, L_k1, l_k].
    bary: Vec<[[f64; 3]; 3]>,
    /// Edge points of element t: `edge_pts[t]..edge_pts[t + 1]`.
    edge_pts: Vec<u32>,
    ep_edge: Vec<u8>,
    /// Parametric weight (ds) times the two edge test functions (λ_i, λ_j).
    ep_wq: Vec<[f64; 2]>,
    /// |R_,t|² in the reference configuration.
    ep_rt0: Vec<f64>,
    /// Functions of edge point p: `ep_fn[p]..ep_fn[p + 1]` into `fn_local`, `fn_gt`.
    ep_fn: Vec<u32>,
    fn_local: Vec<u16>,
    /// ∂N_a/∂τ = ∇N_a · t_e.
    fn_gt: Vec<f64>,
}

fn gauss2() -> [(f64, f64); 2] {
    let a = 0.5 / 3f64.sqrt();
    [(0.5 - a, 0.5), (0.5 + a, 0.5)]
}

/// Parameters τ ∈ (0, 1) along the edge p0 → p1 where the segments cross it.
fn crossings(p0: Vec2, p1: Vec2, segs: &[[Vec2; 2]]) -> Vec<f64> {
    let d = p1 - p0;
    let len = d.norm();
    let mut out = Vec::new();
    for s in segs {
        let e = s[1] - s[0];
        let den = d.x * e.y - d.y * e.x;
        let r = s[0] - p0;
        if den.abs() <= 1e-14 * len * e.norm() {
            continue; // parallel (a segment along the edge does not split it)
        }
        let tau = (r.x * e.y - r.y * e.x) / den;
        let sig = (r.x * d.y - r.y * d.x) / den;
        if tau > 1e-9 && tau < 1.0 - 1e-9 && (-1e-9..=1.0 + 1e-9).contains(&sig) {
            out.push(tau);
        }
    }
    out.sort_by(f64::total_cmp);
    out.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    out
}

/// Moment matrix G (nm × nm): moment r of the basis tensor j of R.
fn moment_matrix(v: MembraneStrain, tri: &[Vec2; 3], area: f64) -> DMatrix<f64> {
    let nm = v.moments();
    let mut g = DMatrix::zeros(nm, nm);
    match v {
        MembraneStrain::L2P0 => {
            for c in 0..3 {
                g[(c, c)] = area;
            }
        }
        MembraneStrain::L2P1 => {
            for a in 0..3 {
                for k in 0..3 {
                    let m = area / 12.0 * if a == k { 2.0 } else { 1.0 };
                    for c in 0..3 {
                        g[(3 * a + c, 3 * k + c)] = m;
                    }
                }
            }
        }
        MembraneStrain::Regge1 => {
            for e in 0..3 {
                let (i, j) = (e, (e + 1) % 3);
                let t = tri[j] - tri[i];
                let len = t.norm();
                let tau = [t.x * t.x, t.y * t.y, 2.0 * t.x * t.y];
                for (kappa, vk) in [(0, i), (1, j)] {
                    for (k, vert) in [(i, i), (j, j)] {
                        let m = len / 6.0 * if vk == vert { 2.0 } else { 1.0 };
                        for c in 0..3 {
                            g[(2 * e + kappa, 3 * k + c)] = m * tau[c];
                        }
                    }
                }
            }
            for k in 0..3 {
                for c in 0..3 {
                    g[(6 + c, 3 * k + c)] = area / 3.0;
                }
            }
        }
        MembraneStrain::Exact => {}
    }
    g
}

/// Affine map ξ ↦ λ(ξ) of a triangle.
fn barycentric_map(tri: &[Vec2; 3]) -> Result<[[f64; 3]; 3]> {
    let m = nalgebra::Matrix3::new(
        tri[0].x, tri[1].x, tri[2].x, tri[0].y, tri[1].y, tri[2].y, 1.0, 1.0, 1.0,
    );
    let inv = m
        .try_inverse()
        .ok_or_else(|| Error::Mesh("assumed membrane strain: degenerate triangle".into()))?;
    Ok([0, 1, 2].map(|k| [inv[(k, 0)], inv[(k, 1)], inv[(k, 2)]]))
}

struct ElemBuild {
    ginv: [f64; NM * NM],
    bary: [[f64; 3]; 3],
    edge: Vec<u8>,
    wq: Vec<[f64; 2]>,
    rt0: Vec<f64>,
    nfn: Vec<u32>,
    local: Vec<u16>,
    gt: Vec<f64>,
}

impl AssumedMembrane {
    /// Precomputes moments, edge points and G⁻¹ for every element of `table` (built on
    /// `basis`); `x0` are the reference control points. None for [`MembraneStrain::Exact`].
    pub fn build(
        variant: MembraneStrain,
        basis: &dyn Basis,
        table: &BasisTable,
        x0: &[[f64; 3]],
    ) -> Result<Option<AssumedMembrane>> {
        if variant == MembraneStrain::Exact {
            return Ok(None);
        }
        let mesh = basis.mesh();
        if mesh.num_triangles() != table.num_elements() {
            return Err(Error::Input(format!(
                "assumed membrane strain: {} triangles but {} table elements",
                mesh.num_triangles(),
                table.num_elements()
            )));
        }
        let nm = variant.moments();
        let on_edges = basis.evaluable_on_edges();
        let elems: Vec<Result<ElemBuild>> = (0..mesh.num_triangles())
            .into_par_iter()
            .map_init(BasisPoint::default, |bp, t| {
                let tri = mesh.triangle_points(t);
                let area = mesh.triangle_area(t).abs();
                let g = moment_matrix(variant, &tri, area);
                let gi = g.clone().try_inverse().ok_or_else(|| {
                    Error::Mesh(format!(
                        "assumed membrane strain: singular moment matrix on triangle {t}"
                    ))
                })?;
                let mut ginv = [0.0; NM * NM];
                for r in 0..nm {
                    for c in 0..nm {
                        ginv[r * nm + c] = gi[(r, c)];
                    }
                }
                let mut eb = ElemBuild {
                    ginv,
                    bary: barycentric_map(&tri)?,
                    edge: Vec::new(),
                    wq: Vec::new(),
                    rt0: Vec::new(),
                    nfn: Vec::new(),
                    local: Vec::new(),
                    gt: Vec::new(),
                };
                if variant != MembraneStrain::Regge1 {
                    return Ok(eb);
                }
                let segs = basis.break_segments(t);
                let nodes = &table.elem_nodes[t];
                let centroid = (tri[0] + tri[1] + tri[2]) * (1.0 / 3.0);
                for e in 0..3 {
                    let (p0, p1) = (tri[e], tri[(e + 1) % 3]);
                    let tv = p1 - p0;
                    let len = tv.norm();
                    let mut cuts = vec![0.0];
                    cuts.extend(crossings(p0, p1, &segs));
                    cuts.push(1.0);
                    for w in cuts.windows(2) {
                        let (a, b) = (w[0], w[1]);
                        for (s, gw) in gauss2() {
                            let tau = a + s * (b - a);
                            let mut p = p0 + tv * tau;
                            if !on_edges {
                                p = p + (centroid - p) * 1e-7;
                            }
                            basis.eval(t, &p, bp)?;
                            let ds = len * (b - a) * gw;
                            eb.edge.push(e as u8);
                            eb.wq.push([ds * (1.0 - tau), ds * tau]);
                            let mut rt = [0.0; 3];
                            let mut count = 0;
                            for (i, &node) in bp.nodes.iter().enumerate() {
                                let gt = bp.grad[i][0] * tv.x + bp.grad[i][1] * tv.y;
                                match nodes.binary_search(&node) {
                                    Ok(li) => {
                                        eb.local.push(li as u16);
                                        eb.gt.push(gt);
                                        count += 1;
                                        for c in 0..3 {
                                            rt[c] += gt * x0[node as usize][c];
                                        }
                                    }
                                    Err(_) if gt.abs() <= 1e-9 * (1.0 + len) => {}
                                    Err(_) => {
                                        return Err(Error::Mesh(format!(
                                            "assumed membrane strain: function {node} is active on edge {e} of triangle {t} but not in the element (dN/dtau = {gt:e})"
                                        )));
                                    }
                                }
                            }
                            eb.nfn.push(count);
                            eb.rt0.push(rt.iter().map(|v| v * v).sum());
                        }
                    }
                }
                Ok(eb)
            })
            .collect();
        let mut am = AssumedMembrane {
            variant,
            nm,
            ginv: Vec::with_capacity(elems.len()),
            bary: Vec::with_capacity(elems.len()),
            edge_pts: vec![0],
            ep_edge: Vec::new(),
            ep_wq: Vec::new(),
            ep_rt0: Vec::new(),
            ep_fn: vec![0],
            fn_local: Vec::new(),
            fn_gt: Vec::new(),
        };
        for e in elems {
            let e = e?;
            am.ginv.push(e.ginv);
            am.bary.push(e.bary);
            am.ep_edge.extend_from_slice(&e.edge);
            am.ep_wq.extend_from_slice(&e.wq);
            am.ep_rt0.extend_from_slice(&e.rt0);
            for n in &e.nfn {
                let last = *am.ep_fn.last().unwrap();
                am.ep_fn.push(last + n);
            }
            am.fn_local.extend_from_slice(&e.local);
            am.fn_gt.extend_from_slice(&e.gt);
            am.edge_pts.push(am.ep_edge.len() as u32);
        }
        Ok(Some(am))
    }

    fn lambda(&self, t: usize, p: Vec2) -> [f64; 3] {
        let b = &self.bary[t];
        [0, 1, 2].map(|k| b[k][0] * p.x + b[k][1] * p.y + b[k][2])
    }

    /// Weights of the interior moments at a point: `w[r]` multiplies component `c(r)` of E.
    /// Returns (rows, comps, weights) as a fixed list.
    fn interior_weights(
        &self,
        lam: &[f64; 3],
        wq: f64,
        out: &mut [(usize, usize, f64); NM],
    ) -> usize {
        match self.variant {
            MembraneStrain::Regge1 => {
                for c in 0..3 {
                    out[c] = (6 + c, c, wq);
                }
                3
            }
            MembraneStrain::L2P1 => {
                for a in 0..3 {
                    for c in 0..3 {
                        out[3 * a + c] = (3 * a + c, c, wq * lam[a]);
                    }
                }
                9
            }
            MembraneStrain::L2P0 => {
                for c in 0..3 {
                    out[c] = (c, c, wq);
                }
                3
            }
            MembraneStrain::Exact => 0,
        }
    }

    /// Λ(ξ): packed R at a point from the coefficients (3 × nm, row-major in `out`).
    fn lambda_matrix(&self, lam: &[f64; 3], out: &mut [f64; 3 * NM]) {
        let nm = self.nm;
        out.iter_mut().for_each(|v| *v = 0.0);
        if self.variant.linear() {
            for k in 0..3 {
                for c in 0..3 {
                    out[c * nm + 3 * k + c] = lam[k];
                }
            }
        } else {
            for c in 0..3 {
                out[c * nm + c] = 1.0;
            }
        }
    }

    /// Membrane energy of element `t` at the current control points `x` (global), and, when
    /// asked, its force into `fe` (3 · nloc, accumulated) and tangent into `ke` ((3 nloc)²,
    /// row-major, accumulated), in the element's local numbering (`table.elem_nodes[t]`).
    #[allow(clippy::too_many_arguments)]
    pub fn element(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        mut fe: Option<&mut [f64]>,
        ke: Option<&mut [f64]>,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        let nm = self.nm;
        let nloc = table.elem_nodes[t].len();
        let ndof = 3 * nloc;
        let gi = &self.ginv[t];
        let want_k = ke.is_some();
        // Current a1, a2 at the interior points are needed twice: compute once.
        let pts = table.points_of(t);
        let np = pts.len();
        // Moments of E.
        let mut m = [0.0; NM];
        let mut iw = [(0usize, 0usize, 0.0f64); NM];
        let mut cur: Vec<(V3, V3)> = Vec::with_capacity(np);
        for q in pts.clone() {
            let (mut a1, mut a2) = (V3::zeros(), V3::zeros());
            for e in table.functions_at(q) {
                let xa = &x[table.node[e] as usize];
                let g = table.grad[e];
                for c in 0..3 {
                    a1[c] += g[0] * xa[c];
                    a2[c] += g[1] * xa[c];
                }
            }
            let big_a = refs[q].surface().metric_packed();
            let em = 0.5 * (V3::new(a1.dot(&a1), a2.dot(&a2), a1.dot(&a2)) - big_a);
            let lam = self.lambda(t, table.qp_pos[q]);
            let n = self.interior_weights(&lam, table.qp_w[q], &mut iw);
            for &(r, c, w) in &iw[..n] {
                m[r] += w * em[c];
            }
            cur.push((a1, a2));
        }
        let eps_range = self.edge_pts[t] as usize..self.edge_pts[t + 1] as usize;
        let mut rts: Vec<V3> = Vec::with_capacity(eps_range.len());
        for p in eps_range.clone() {
            let mut rt = V3::zeros();
            for f in self.ep_fn[p] as usize..self.ep_fn[p + 1] as usize {
                let a = table.elem_nodes[t][self.fn_local[f] as usize] as usize;
                for c in 0..3 {
                    rt[c] += self.fn_gt[f] * x[a][c];
                }
            }
            let ett = 0.5 * (rt.dot(&rt) - self.ep_rt0[p]);
            let e = self.ep_edge[p] as usize;
            m[2 * e] += self.ep_wq[p][0] * ett;
            m[2 * e + 1] += self.ep_wq[p][1] * ett;
            rts.push(rt);
        }
        // Coefficients c = G⁻¹ m.
        let mut coef = [0.0; NM];
        for r in 0..nm {
            coef[r] = (0..nm).map(|s| gi[r * nm + s] * m[s]).sum();
        }
        // Energy, dW/dc and d²W/dc² over the points.
        let mut energy = 0.0;
        let mut gc = [0.0; NM];
        let mut dc = [0.0; NM * NM];
        let mut lm = [0.0; 3 * NM];
        for q in pts.clone() {
            let rp = &refs[q];
            let lam = self.lambda(t, table.qp_pos[q]);
            self.lambda_matrix(&lam, &mut lm);
            let mut rq = V3::zeros();
            for c in 0..3 {
                rq[c] = (0..nm).map(|j| lm[c * nm + j] * coef[j]).sum();
            }
            let qv = rp.voigt_transform();
            let (wm, n, dn) = mat.membrane_response(&(qv * rq));
            let wda = table.qp_w[q] * rp.da();
            energy += wda * wm;
            let s = wda * qv.tr_mul(&n);
            for j in 0..nm {
                gc[j] += (0..3).map(|c| lm[c * nm + j] * s[c]).sum::<f64>();
            }
            if want_k {
                let ct: Matrix3<f64> = wda * qv.transpose() * dn * qv;
                for i in 0..nm {
                    for j in 0..nm {
                        let mut v = 0.0;
                        for a in 0..3 {
                            let la = lm[a * nm + i];
                            if la == 0.0 {
                                continue;
                            }
                            for b in 0..3 {
                                v += la * ct[(a, b)] * lm[b * nm + j];
                            }
                        }
                        dc[i * nm + j] += v;
                    }
                }
            }
        }
        if fe.is_none() && !want_k {
            return energy;
        }
        // μ = G⁻ᵀ gc; D = G⁻ᵀ dc G⁻¹.
        let mut mu = [0.0; NM];
        for r in 0..nm {
            mu[r] = (0..nm).map(|j| gi[j * nm + r] * gc[j]).sum();
        }
        // J = ∂m/∂x (nm × ndof), only when the tangent is wanted.
        let mut jac = if want_k {
            scratch.clear();
            scratch.resize(nm * ndof, 0.0);
            Some(&mut scratch[..])
        } else {
            None
        };
        let mut ke_ref = ke;
        // Interior points.
        for (iq, q) in pts.clone().enumerate() {
            let (a1, a2) = cur[iq];
            let lam = self.lambda(t, table.qp_pos[q]);
            let n = self.interior_weights(&lam, table.qp_w[q], &mut iw);
            let mut sig = V3::zeros();
            for &(r, c, w) in &iw[..n] {
                sig[c] += w * mu[r];
            }
            let fr = table.functions_at(q);
            for e in fr.clone() {
                let la = table.local[e] as usize;
                let g = table.grad[e];
                let bm = Matrix3::from_rows(&[
                    (g[0] * a1).transpose(),
                    (g[1] * a2).transpose(),
                    (0.5 * (g[0] * a2 + g[1] * a1)).transpose(),
                ]);
                if let Some(fe) = fe.as_deref_mut() {
                    let fa = bm.tr_mul(&sig);
                    for i in 0..3 {
                        fe[3 * la + i] += fa[i];
                    }
                }
                if let Some(j) = jac.as_deref_mut() {
                    for &(r, c, w) in &iw[..n] {
                        for i in 0..3 {
                            j[r * ndof + 3 * la + i] += w * bm[(c, i)];
                        }
                    }
                }
            }
            if let Some(ke) = ke_ref.as_deref_mut() {
                for ea in fr.clone() {
                    let (la, ga) = (table.local[ea] as usize, table.grad[ea]);
                    for eb in fr.clone() {
                        let (lb, gb) = (table.local[eb] as usize, table.grad[eb]);
                        let geo = sig[0] * ga[0] * gb[0]
                            + sig[1] * ga[1] * gb[1]
                            + 0.5 * sig[2] * (ga[0] * gb[1] + ga[1] * gb[0]);
                        for i in 0..3 {
                            ke[(3 * la + i) * ndof + 3 * lb + i] += geo;
                        }
                    }
                }
            }
        }
        // Edge points.
        for (ip, p) in eps_range.enumerate() {
            let e = self.ep_edge[p] as usize;
            let wq = self.ep_wq[p];
            let s = wq[0] * mu[2 * e] + wq[1] * mu[2 * e + 1];
            let rt = rts[ip];
            let fr = self.ep_fn[p] as usize..self.ep_fn[p + 1] as usize;
            for f in fr.clone() {
                let (la, gt) = (self.fn_local[f] as usize, self.fn_gt[f]);
                if let Some(fe) = fe.as_deref_mut() {
                    for i in 0..3 {
                        fe[3 * la + i] += s * gt * rt[i];
                    }
                }
                if let Some(j) = jac.as_deref_mut() {
                    for (kappa, w) in wq.iter().enumerate() {
                        for i in 0..3 {
                            j[(2 * e + kappa) * ndof + 3 * la + i] += w * gt * rt[i];
                        }
                    }
                }
            }
            if let Some(ke) = ke_ref.as_deref_mut() {
                for fa in fr.clone() {
                    let (la, ga) = (self.fn_local[fa] as usize, self.fn_gt[fa]);
                    for fb in fr.clone() {
                        let (lb, gb) = (self.fn_local[fb] as usize, self.fn_gt[fb]);
                        let geo = s * ga * gb;
                        for i in 0..3 {
                            ke[(3 * la + i) * ndof + 3 * lb + i] += geo;
                        }
                    }
                }
            }
        }
        // Material part Jᵀ D J.
        if let (Some(ke), Some(j)) = (ke_ref, jac) {
            let mut d = [0.0; NM * NM];
            // D = G⁻ᵀ dc G⁻¹.
            let mut tmp = [0.0; NM * NM];
            for i in 0..nm {
                for k in 0..nm {
                    tmp[i * nm + k] = (0..nm).map(|l| dc[i * nm + l] * gi[l * nm + k]).sum();
                }
            }
            for r in 0..nm {
                for k in 0..nm {
                    d[r * nm + k] = (0..nm).map(|i| gi[i * nm + r] * tmp[i * nm + k]).sum();
                }
            }
            // DJ (nm × ndof), then Jᵀ (DJ).
            let mut dj = vec![0.0; nm * ndof];
            for r in 0..nm {
                for k in 0..nm {
                    let dv = d[r * nm + k];
                    if dv == 0.0 {
                        continue;
                    }
                    for c in 0..ndof {
                        dj[r * ndof + c] += dv * j[k * ndof + c];
                    }
                }
            }
            for a in 0..ndof {
                for r in 0..nm {
                    let ja = j[r * ndof + a];
                    if ja == 0.0 {
                        continue;
                    }
                    let row = &mut ke[a * ndof..(a + 1) * ndof];
                    for (kv, djv) in row.iter_mut().zip(&dj[r * ndof..(r + 1) * ndof]) {
                        *kv += ja * djv;
                    }
                }
            }
        }
        energy
    }

    /// Number of edge points per element (mean), for reports.
    pub fn edge_points_per_element(&self) -> f64 {
        self.ep_edge.len() as f64 / self.ginv.len().max(1) as f64
    }
}
