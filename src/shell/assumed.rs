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

/// Which membrane strain the energy uses (scene key `basis.membrane_strain`). The default,
/// `regge1-stab`, is the choice of the membrane study (docs/study/membrane/proj1/membrane.json,
/// tied by `tests/membrane_strain.rs`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MembraneStrain {
    /// The exact Green–Lagrange strain at every quadrature point.
    #[serde(rename = "exact")]
    Exact,
    #[serde(rename = "regge1")]
    Regge1,
    #[serde(rename = "l2-p1")]
    L2P1,
    #[serde(rename = "l2-p0")]
    L2P0,
    /// `regge1` with the deviation from its element mean scaled down on thin, coarse elements
    /// ([`AssumedMembrane::stabilize`], α = [`STABILIZATION_ALPHA`]).
    #[default]
    #[serde(rename = "regge1-stab")]
    Regge1Stab,
}

/// α of `regge1-stab`: s² = 1 / (1 + α (h² κ / t)²) ([`AssumedMembrane::stabilize`]). Chosen
/// by the hemisphere sweep of docs/study/membrane_stabilization.md: at 16×16×2 α = 100 gives
/// −0.94 % / −0.26 % against Sze; 300 overshoots uB by 18 % at 8×8×2; 1000 does not converge
/// at 8×8×2.
pub const STABILIZATION_ALPHA: f64 = 100.0;

impl MembraneStrain {
    pub const ALL: [MembraneStrain; 5] = [
        MembraneStrain::Exact,
        MembraneStrain::Regge1,
        MembraneStrain::L2P1,
        MembraneStrain::L2P0,
        MembraneStrain::Regge1Stab,
    ];
    pub fn name(&self) -> &'static str {
        match self {
            MembraneStrain::Exact => "exact",
            MembraneStrain::Regge1 => "regge1",
            MembraneStrain::L2P1 => "l2-p1",
            MembraneStrain::L2P0 => "l2-p0",
            MembraneStrain::Regge1Stab => "regge1-stab",
        }
    }
    /// The Regge edge moments define R (`regge1`, `regge1-stab`).
    fn regge(&self) -> bool {
        matches!(self, MembraneStrain::Regge1 | MembraneStrain::Regge1Stab)
    }
    /// The quadrature a body with this strain gets when its scene names none: the basis study's
    /// cell rule for `exact` (three points under-integrate its membrane energy: the membrane
    /// patch test fails), the projected curvature `proj1-deg2` for the assumed strains, whose
    /// moments are exact quadratic forms (docs/study/membrane.md, third session).
    pub fn default_rule(&self) -> crate::quadrature::Rule {
        match self {
            MembraneStrain::Exact => crate::quadrature::Rule::default(),
            _ => crate::quadrature::Rule::Projected {
                order: 1,
                degree: 2,
            },
        }
    }
    /// The stabilization α the variant uses unless told otherwise.
    pub fn default_stabilization(&self) -> Option<f64> {
        match self {
            MembraneStrain::Regge1Stab => Some(STABILIZATION_ALPHA),
            _ => None,
        }
    }
    /// Number of moments (= coefficients of R) per triangle.
    fn moments(&self) -> usize {
        match self {
            MembraneStrain::Exact => 0,
            MembraneStrain::Regge1 | MembraneStrain::Regge1Stab | MembraneStrain::L2P1 => 9,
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
                    "membrane_strain = \"{s}\": expected one of {}",
                    MembraneStrain::ALL.map(|m| m.name()).join(", ")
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
/// Slots per pair of functions in the interleaved moment storage (the most moments a variant has).
pub const NM: usize = 9;

/// Precomputed data of the assumed membrane strain for every element of a basis table.
///
/// Every moment is a quadratic form of the element's control points, because E is:
/// m_r(x) = ½ Σ_ab M^r_ab (x̃_a·x̃_b − X̃_a·X̃_b) with x̃ = x − x_first (rows of M^r sum to zero,
/// so the shift changes nothing but keeps the sums small far from the origin). The matrices
/// M^r are integrated once, with an exact cell rule when the basis can be evaluated on the
/// cells' boundaries, so at run time the moments, their Jacobian J_r = M^r x̃ and the
/// geometric tangent Σ μ_r M^r cost O(nm · nloc²) per element and no basis evaluations; only
/// the energy ∫ ψ(R) needs the points of the element's rule, and R is linear there.
#[derive(Clone, Debug)]
pub struct AssumedMembrane {
    pub variant: MembraneStrain,
    nm: usize,
    /// G⁻¹ per element (nm × nm, row-major).
    ginv: Vec<[f64; NM * NM]>,
    /// λ(ξ) = L ξ + l per element: rows [L_k0, L_k1, l_k].
    bary: Vec<[[f64; 3]; 3]>,
    /// M^r of element t from `mom_off[t]`, interleaved: for each pair a ≤ b of the packed
    /// upper triangle (row by row) the NM values M^r_ab, r = 0..NM (zero for r ≥ nm), so that
    /// every kernel below reads one contiguous run of NM per pair and keeps NM independent
    /// accumulators (the per-moment dot products were latency-bound).
    mom_off: Vec<usize>,
    mom: Vec<f64>,
    /// X̃ = X − X_first of element t's functions, `xref[xref_off[t]..xref_off[t + 1]]` (the
    /// reference, so that the moments are formed from ũ = x̃ − X̃ without cancellation).
    xref_off: Vec<usize>,
    xref: Vec<f64>,
    /// Edge points used to integrate the edge moments (for reports).
    edge_points: usize,
    /// Elements whose interior moments were integrated with the exact cell rule (the others
    /// use the table's points: RKDMS, or a rule that misses functions active on the triangle).
    exact_moments: usize,
    /// For St. Venant-Kirchhoff the membrane energy is ½ mᵀ D m with a constant D per element
    /// (nm × nm): precomputed by [`AssumedMembrane::precompute_linear`] for one material.
    linear: Option<LinearMembrane>,
    /// α of [`AssumedMembrane::stabilize`] once applied.
    stabilization: Option<f64>,
}

/// D = G⁻ᵀ (Σ_q w_q dA Lᵀ Qᵀ h C Q L) G⁻¹ per element, valid for `material` only.
#[derive(Clone, Debug)]
struct LinearMembrane {
    material: ShellMaterial,
    d: Vec<[f64; NM * NM]>,
}

/// The rule that integrates the moment matrices: exact for the piecewise-quadratic products
/// ∇N_a ∇N_b of the quadratic splines on every knot cell.
const MOMENT_RULE: crate::quadrature::Rule = crate::quadrature::Rule::Cells { degree: 2 };

#[inline]
fn packed(n: usize, a: usize, b: usize) -> usize {
    // a ≤ b
    a * (2 * n - a + 1) / 2 + (b - a)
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
        MembraneStrain::Regge1 | MembraneStrain::Regge1Stab => {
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
    mom: Vec<f64>,
    xref: Vec<f64>,
    edge_points: usize,
    exact: bool,
}

/// Adds `w · gᵢ gⱼ` (symmetrised) into the packed matrix of moment `r`.
fn add_outer(
    mom: &mut [f64],
    n: usize,
    r: usize,
    w: f64,
    ga: &[(usize, f64)],
    gb: &[(usize, f64)],
) {
    let base = r * n * (n + 1) / 2;
    for &(a, va) in ga {
        for &(b, vb) in gb {
            // An off-diagonal entry is reached from (a, b) and from (b, a): half each time.
            let (i, j, v) = match a.cmp(&b) {
                std::cmp::Ordering::Less => (a, b, 0.5 * w * va * vb),
                std::cmp::Ordering::Greater => (b, a, 0.5 * w * va * vb),
                std::cmp::Ordering::Equal => (a, a, w * va * vb),
            };
            mom[base + packed(n, i, j)] += v;
        }
    }
}

/// The reference X̃ = X − X_first of a built element.
fn finish(mut eb: ElemBuild, nodes: &[u32], x0: &[[f64; 3]]) -> ElemBuild {
    let o = x0[nodes[0] as usize];
    eb.xref = nodes
        .iter()
        .flat_map(|&a| (0..3).map(move |c| x0[a as usize][c] - o[c]))
        .collect();
    eb
}

impl AssumedMembrane {
    /// Precomputes G⁻¹ and the moment matrices for every element of `table` (built on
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
            .map_init(
                || (BasisPoint::default(), Vec::new(), Vec::new(), Vec::new()),
                |(bp, qps, g1, g2), t| {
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
                    let nodes = &table.elem_nodes[t];
                    let n = nodes.len();
                    let len_scale = (tri[1] - tri[0]).norm().max((tri[2] - tri[0]).norm());
                    let mut eb = ElemBuild {
                        ginv,
                        bary: barycentric_map(&tri)?,
                        mom: vec![0.0; nm * n * (n + 1) / 2],
                        xref: Vec::new(),
                        edge_points: 0,
                        exact: false,
                    };
                    // Local gradients of the functions at a point; a function outside the
                    // element's table support must not contribute.
                    let local = |bp: &BasisPoint,
                                 dir: Option<Vec2>,
                                 out1: &mut Vec<(usize, f64)>,
                                 out2: &mut Vec<(usize, f64)>,
                                 where_: &str|
                     -> Result<()> {
                        out1.clear();
                        out2.clear();
                        for (i, &node) in bp.nodes.iter().enumerate() {
                            let gr = bp.grad[i];
                            let (v1, v2) = match dir {
                                Some(d) => (gr[0] * d.x + gr[1] * d.y, 0.0),
                                None => (gr[0], gr[1]),
                            };
                            match nodes.binary_search(&node) {
                                Ok(li) => {
                                    out1.push((li, v1));
                                    out2.push((li, v2));
                                }
                                Err(_) if v1.abs().max(v2.abs()) <= 1e-9 * (1.0 + 1.0 / len_scale) => {}
                                Err(_) => {
                                    return Err(Error::Mesh(format!(
                                        "assumed membrane strain: function {node} is active {where_} of triangle {t} but none of the quadrature points of the element sees it (gradient {v1:e}, {v2:e}); use a rule on the knot cells (cells-centroid, cells-deg1, ...)"
                                    )));
                                }
                            }
                        }
                        Ok(())
                    };
                    // Interior moments: exact cell rule when the basis allows, else the table's.
                    let mut iw = [(0usize, 0usize, 0.0f64); NM];
                    let mut add_interior = |bp: &BasisPoint,
                                            pos: Vec2,
                                            w: f64,
                                            eb: &mut ElemBuild,
                                            g1: &mut Vec<(usize, f64)>,
                                            g2: &mut Vec<(usize, f64)>|
                     -> Result<()> {
                        local(bp, None, g1, g2, "inside")?;
                        let lam = barycentric_eval(&eb.bary, pos);
                        let k = interior_weights_of(variant, &lam, w, &mut iw);
                        for &(r, c, wr) in &iw[..k] {
                            match c {
                                0 => add_outer(&mut eb.mom, n, r, wr, g1, g1),
                                1 => add_outer(&mut eb.mom, n, r, wr, g2, g2),
                                _ => {
                                    add_outer(&mut eb.mom, n, r, 0.5 * wr, g1, g2);
                                    add_outer(&mut eb.mom, n, r, 0.5 * wr, g2, g1);
                                }
                            }
                        }
                        Ok(())
                    };
                    // The exact rule needs every function active on the triangle in the
                    // element; a rule that misses some (the paper's) keeps its own points.
                    let mut exact = on_edges;
                    // One list of knot segments for the interior and the edge moments.
                    let segs = if exact || variant.regge() {
                        basis.break_segments(t)
                    } else {
                        Vec::new()
                    };
                    if exact {
                        // Spline pieces resolved once per knot cell; a point the element
                        // misses stops the pass (`missed`) and the table's points take over.
                        let mut missed = false;
                        let res = basis.eval_points(t, &MOMENT_RULE, &segs, qps, bp, &mut |q, bp| {
                            if add_interior(bp, q.p, q.w, &mut eb, g1, g2).is_err() {
                                missed = true;
                                return Err(Error::Mesh(String::new()));
                            }
                            Ok(())
                        });
                        if missed {
                            exact = false;
                            eb.mom.iter_mut().for_each(|v| *v = 0.0);
                        } else {
                            res?;
                        }
                    }
                    eb.exact = exact;
                    if !exact {
                        for q in table.points_of(t) {
                            let fr = table.functions_at(q);
                            bp.nodes.clear();
                            bp.grad.clear();
                            bp.nodes.extend_from_slice(&table.node[fr.clone()]);
                            bp.grad.extend_from_slice(&table.grad[fr]);
                            add_interior(bp, table.qp_pos[q], table.qp_w[q], &mut eb, g1, g2)?;
                        }
                    }
                    if !variant.regge() {
                        return Ok(finish(eb, nodes, x0));
                    }
                    // Edge moments ∫_e ε_tt λ ds, split where knot lines cross the edge.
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
                                local(bp, Some(tv), g1, g2, &format!("on edge {e}"))?;
                                add_outer(&mut eb.mom, n, 2 * e, ds * (1.0 - tau), g1, g1);
                                add_outer(&mut eb.mom, n, 2 * e + 1, ds * tau, g1, g1);
                                eb.edge_points += 1;
                            }
                        }
                    }
                    Ok(finish(eb, nodes, x0))
                },
            )
            .collect();
        let mut am = AssumedMembrane {
            variant,
            nm,
            ginv: Vec::with_capacity(elems.len()),
            bary: Vec::with_capacity(elems.len()),
            mom_off: Vec::with_capacity(elems.len() + 1),
            mom: Vec::new(),
            xref_off: vec![0],
            xref: Vec::new(),
            edge_points: 0,
            exact_moments: 0,
            linear: None,
            stabilization: None,
        };
        am.mom_off.push(0);
        for e in elems {
            let e = e?;
            am.ginv.push(e.ginv);
            am.bary.push(e.bary);
            let np = e.mom.len() / nm.max(1);
            am.mom.reserve(np * NM);
            for idx in 0..np {
                am.mom
                    .extend((0..NM).map(|r| if r < nm { e.mom[r * np + idx] } else { 0.0 }));
            }
            am.xref.extend_from_slice(&e.xref);
            am.xref_off.push(am.xref.len());
            am.mom_off.push(am.mom.len());
            am.edge_points += e.edge_points;
            am.exact_moments += e.exact as usize;
        }
        Ok(Some(am))
    }

    /// Scales the deviation of R from its element mean: R̃ = R̄ + s (R − R̄) with
    /// s² = 1 / (1 + α γ²), γ = h² κ / t the membrane-locking parameter of a curved element
    /// (t the thickness, κ the largest principal curvature of the reference, h the smallest
    /// altitude of the element in the reference metric: the parametric altitude scaled by
    /// √(physical / parametric area)).
    ///
    /// Why: inextensional bending of a curved element of size h forces membrane strains whose
    /// energy exceeds the bending energy by about γ²; that excess is the locking. The element
    /// mean R̄ (three constraints per element, the count of `l2-p0`) keeps its full stiffness;
    /// the linear part, whose extra constraints lock, is scaled by s² ≈ 1 / (α γ²), that is
    /// like a bending term. Flat elements keep `regge1` (s = 1: no membrane locking in a flat
    /// reference, and the in-plane bending of coarse strips stays stiff), constant strains are
    /// reproduced (patch test), s > 0 keeps the rank of `regge1` (six zero-energy modes), and
    /// s → 1 as h → 0, so the element converges to `regge1`. Energy, force and tangent all
    /// see it through G⁻¹, which becomes S G⁻¹.
    pub fn stabilize(
        &mut self,
        basis: &dyn Basis,
        table: &BasisTable,
        refs: &[RefPoint],
        thickness: f64,
        alpha: f64,
    ) -> Result<()> {
        if !(alpha.is_finite() && alpha > 0.0) {
            return Err(Error::Input(format!(
                "membrane stabilization alpha = {alpha}: must be finite and > 0"
            )));
        }
        if !self.variant.linear() {
            return Err(Error::Input(format!(
                "membrane stabilization needs a linear assumed strain, not {}",
                self.variant
            )));
        }
        let mesh = basis.mesh();
        let nm = self.nm;
        for t in 0..self.ginv.len() {
            let tri = mesh.triangle_points(t);
            let a_par = mesh.triangle_area(t).abs();
            let a_phys: f64 = table
                .points_of(t)
                .map(|q| table.qp_w[q] * refs[q].da())
                .sum();
            let l_max = (0..3)
                .map(|e| (tri[(e + 1) % 3] - tri[e]).norm())
                .fold(0.0, f64::max);
            let h2 = 4.0 * a_par * a_par / (l_max * l_max) * (a_phys / a_par);
            // Largest principal curvature |κ|, area-weighted mean over the element's points.
            let mut kappa = 0.0;
            for q in table.points_of(t) {
                let r = &refs[q];
                let shape = r.metric().try_inverse().ok_or_else(|| {
                    Error::Input(format!(
                        "membrane stabilization: singular reference metric in triangle {t}"
                    ))
                })? * r.curvature();
                let (hm, k) = (0.5 * shape.trace(), shape.determinant());
                kappa += table.qp_w[q] * r.da() * (hm.abs() + (hm * hm - k).max(0.0).sqrt());
            }
            kappa /= a_phys;
            let gamma = h2 * kappa / thickness;
            let s = (1.0 / (1.0 + alpha * gamma * gamma)).sqrt();
            let gi = self.ginv[t];
            let mut out = [0.0; NM * NM];
            // Rows 3k + c of G⁻¹ give the coefficient of component c at vertex k.
            for k in 0..3 {
                for c in 0..3 {
                    for j in 0..3 {
                        let w = (1.0 - s) / 3.0 + if j == k { s } else { 0.0 };
                        for col in 0..nm {
                            out[(3 * k + c) * nm + col] += w * gi[(3 * j + c) * nm + col];
                        }
                    }
                }
            }
            self.ginv[t] = out;
        }
        self.stabilization = Some(alpha);
        Ok(())
    }

    /// The α of [`AssumedMembrane::stabilize`], if applied.
    pub fn stabilization(&self) -> Option<f64> {
        self.stabilization
    }

    fn lambda(&self, t: usize, p: Vec2) -> [f64; 3] {
        barycentric_eval(&self.bary[t], p)
    }

    /// Precomputes the constant membrane stiffness D of every element for a St. Venant-
    /// Kirchhoff `mat` (other laws keep the point loop). [`AssumedMembrane::element`] uses it
    /// only when called with the same material.
    pub fn precompute_linear(
        &mut self,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
    ) {
        if mat.membrane_law() != super::material::MembraneLaw::SaintVenantKirchhoff {
            self.linear = None;
            return;
        }
        let nm = self.nm;
        let d = (0..self.ginv.len())
            .into_par_iter()
            .map(|t| {
                let mut dc = [0.0; NM * NM];
                let mut lm = [0.0; 3 * NM];
                for q in table.points_of(t) {
                    let rp = &refs[q];
                    self.lambda_matrix(&self.lambda(t, table.qp_pos[q]), &mut lm);
                    let qv = rp.voigt_transform();
                    let ct: Matrix3<f64> =
                        (table.qp_w[q] * rp.da()) * qv.transpose() * mat.membrane_stiffness() * qv;
                    add_congruence(&lm, &ct, nm, &mut dc);
                }
                g_congruence(&self.ginv[t], &dc, nm)
            })
            .collect();
        self.linear = Some(LinearMembrane { material: *mat, d });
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
    /// `scratch` is reused between calls (no allocation once it has grown).
    #[allow(clippy::too_many_arguments)]
    pub fn element(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        fe: Option<&mut [f64]>,
        ke: Option<&mut [f64]>,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        self.dispatch(t, table, refs, mat, x, None, fe, ke, scratch)
    }

    /// The AVX2 build of [`Self::element_impl`] where the CPU has it, else the baseline.
    #[allow(clippy::too_many_arguments)]
    fn dispatch(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        m_state: Option<&[f64; NM]>,
        fe: Option<&mut [f64]>,
        ke: Option<&mut [f64]>,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if super::jet_kernel::avx2() {
            // SAFETY: the CPU has AVX2 (checked). Same operations in the same order as the
            // baseline build (no FMA), so the same bits, 4-wide.
            return unsafe { self.element_avx2(t, table, refs, mat, x, m_state, fe, ke, scratch) };
        }
        self.element_impl(t, table, refs, mat, x, m_state, fe, ke, scratch)
    }

    /// The tangent of element `t` with the membrane state taken from the strain moments
    /// `m_state` instead of those of `x` (the mixed-integration-point Newton of Magisano,
    /// Leonetti & Garcea, CMAME 313 (2017): the stress that enters the geometric stiffness is
    /// the linearised prediction of the last correction, not the strain of the new iterate,
    /// whose quadratic part a large-rotation correction inflates). `x` still gives the
    /// kinematics J = ∂m/∂x. Adds into `ke` only; returns the energy at `m_state`.
    #[allow(clippy::too_many_arguments)]
    pub fn element_tangent_at(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        m_state: &[f64; NM],
        ke: &mut [f64],
        scratch: &mut Vec<f64>,
    ) -> f64 {
        self.dispatch(
            t,
            table,
            refs,
            mat,
            x,
            Some(m_state),
            None,
            Some(ke),
            scratch,
        )
    }

    /// Strain moments of element `t` at `x`, linearised along `dx`: `m(x) + ∂m/∂x · dx` (m is
    /// quadratic in x, so this is m(x + dx) without its term quadratic in dx).
    pub fn linearised_moments(
        &self,
        t: usize,
        table: &BasisTable,
        x: &[[f64; 3]],
        dx: &[[f64; 3]],
    ) -> [f64; NM] {
        let nodes = &table.elem_nodes[t];
        let n = nodes.len();
        let mom = &self.mom[self.mom_off[t]..self.mom_off[t + 1]];
        let xr = &self.xref[self.xref_off[t]..self.xref_off[t + 1]];
        let o = x[nodes[0] as usize];
        let d0 = dx[nodes[0] as usize];
        let mut xt = vec![0.0; 3 * n];
        let mut dt = vec![0.0; 3 * n];
        for (a, &node) in nodes.iter().enumerate() {
            for c in 0..3 {
                xt[3 * a + c] = x[node as usize][c] - o[c];
                dt[3 * a + c] = dx[node as usize][c] - d0[c];
            }
        }
        let mut lin = gram_moments(mom, n, &xt, xr);
        for (idx, (a, b)) in PackedPairs::new(n).enumerate() {
            let mut g = 0.0;
            for c in 0..3 {
                g += xt[3 * a + c] * dt[3 * b + c] + dt[3 * a + c] * xt[3 * b + c];
            }
            let g = if a == b { 0.5 * g } else { g };
            let mr = &mom[idx * NM..idx * NM + NM];
            for r in 0..NM {
                lin[r] += mr[r] * g;
            }
        }
        lin
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn element_avx2(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        m_state: Option<&[f64; NM]>,
        fe: Option<&mut [f64]>,
        ke: Option<&mut [f64]>,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        self.element_impl(t, table, refs, mat, x, m_state, fe, ke, scratch)
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn element_impl(
        &self,
        t: usize,
        table: &BasisTable,
        refs: &[RefPoint],
        mat: &ShellMaterial,
        x: &[[f64; 3]],
        m_state: Option<&[f64; NM]>,
        fe: Option<&mut [f64]>,
        ke: Option<&mut [f64]>,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        let nm = self.nm;
        let nodes = &table.elem_nodes[t];
        let n = nodes.len();
        let ndof = 3 * n;
        let np = n * (n + 1) / 2;
        let mom = &self.mom[self.mom_off[t]..self.mom_off[t + 1]];
        let gi = &self.ginv[t];
        // scratch: x̃ (ndof), then Jᵀ (ndof × NM, J_r = M^r x̃) and D J (ndof × NM).
        scratch.resize(ndof + 2 * NM * ndof, 0.0);
        let (xt, rest) = scratch.split_at_mut(ndof);
        let (jt, djt) = rest.split_at_mut(NM * ndof);
        let o = x[nodes[0] as usize];
        for (a, &node) in nodes.iter().enumerate() {
            for c in 0..3 {
                xt[3 * a + c] = x[node as usize][c] - o[c];
            }
        }
        debug_assert_eq!(mom.len(), np * NM);
        // Moments m_r = ½ x̃ᵀ M^r x̃ − ½ X̃ᵀ M^r X̃, formed from ũ = x̃ − X̃ (exactly zero at the
        // reference, no cancellation at small loads). J_r = M^r x̃ only when the tangent needs
        // it: the force alone is (Σ_r μ_r M^r) x̃, cheaper than Jᵀ μ.
        let want_k = ke.is_some();
        let xr = &self.xref[self.xref_off[t]..self.xref_off[t + 1]];
        let m = match m_state {
            Some(ms) => *ms,
            None => gram_moments(mom, n, xt, xr),
        };
        if want_k {
            moment_jacobian(mom, n, xt, jt);
        }
        // Coefficients c = G⁻¹ m.
        let mut coef = [0.0; NM];
        for r in 0..nm {
            coef[r] = (0..nm).map(|s| gi[r * nm + s] * m[s]).sum();
        }
        // D (nm × nm): ½ mᵀ D m is the energy for St. Venant-Kirchhoff; otherwise the Hessian
        // of the energy in m at this state.
        let mut d = [0.0; NM * NM];
        let mut mu = [0.0; NM];
        let energy;
        if let Some(lin) = self.linear.as_ref().filter(|l| l.material == *mat) {
            d = lin.d[t];
            for r in 0..nm {
                mu[r] = (0..nm).map(|k| d[r * nm + k] * m[k]).sum();
            }
            energy = 0.5 * (0..nm).map(|r| m[r] * mu[r]).sum::<f64>();
            if fe.is_none() && !want_k {
                return energy;
            }
        } else {
            // Energy, dW/dc and d²W/dc² over the points of the element's rule (R is linear).
            let mut w = 0.0;
            let mut gc = [0.0; NM];
            let mut dc = [0.0; NM * NM];
            let mut lm = [0.0; 3 * NM];
            for q in table.points_of(t) {
                let rp = &refs[q];
                let lam = self.lambda(t, table.qp_pos[q]);
                self.lambda_matrix(&lam, &mut lm);
                let mut rq = V3::zeros();
                for c in 0..3 {
                    rq[c] = (0..nm).map(|j| lm[c * nm + j] * coef[j]).sum();
                }
                let qv = rp.voigt_transform();
                let (wm, nn, dn) = mat.membrane_response(&(qv * rq));
                let wda = table.qp_w[q] * rp.da();
                w += wda * wm;
                let s = wda * qv.tr_mul(&nn);
                for j in 0..nm {
                    gc[j] += (0..3).map(|c| lm[c * nm + j] * s[c]).sum::<f64>();
                }
                if want_k {
                    let ct: Matrix3<f64> = wda * qv.transpose() * dn * qv;
                    add_congruence(&lm, &ct, nm, &mut dc);
                }
            }
            energy = w;
            if fe.is_none() && !want_k {
                return energy;
            }
            // μ = G⁻ᵀ gc: f = Jᵀ μ.
            for r in 0..nm {
                mu[r] = (0..nm).map(|j| gi[j * nm + r] * gc[j]).sum();
            }
            if want_k {
                d = g_congruence(gi, &dc, nm);
            }
        }
        let Some(ke) = ke else {
            if let Some(fe) = fe {
                // f = M̄ x̃ with M̄ = Σ_r μ_r M^r.
                weighted_moment_matvec(mom, n, &mu, xt, fe);
            }
            return energy;
        };
        if let Some(fe) = fe {
            for (f, jc) in fe.iter_mut().zip(jt.chunks_exact(NM)) {
                *f += dot_nm(&mu, jc);
            }
        }
        // Geometric part Σ_r μ_r M^r ⊗ I₃.
        for (idx, (a, b)) in PackedPairs::new(n).enumerate() {
            let v = dot_nm(&mu, &mom[idx * NM..idx * NM + NM]);
            if v == 0.0 {
                continue;
            }
            for c in 0..3 {
                ke[(3 * a + c) * ndof + 3 * b + c] += v;
                if a != b {
                    ke[(3 * b + c) * ndof + 3 * a + c] += v;
                }
            }
        }
        // Material part Jᵀ D J (symmetric: the upper triangle, then mirrored). D at stride NM,
        // zero beyond nm, so every product is a fixed-length NM dot product.
        let mut dd = [0.0; NM * NM];
        for r in 0..nm {
            for k in 0..nm {
                dd[r * NM + k] = d[r * nm + k];
            }
        }
        for (jc, dc) in jt.chunks_exact(NM).zip(djt.chunks_exact_mut(NM)) {
            for r in 0..NM {
                dc[r] = dot_nm(&dd[r * NM..r * NM + NM], jc);
            }
        }
        for a in 0..ndof {
            let ja = &jt[a * NM..a * NM + NM];
            for col in a..ndof {
                let v = dot_nm(ja, &djt[col * NM..col * NM + NM]);
                ke[a * ndof + col] += v;
                if col != a {
                    ke[col * ndof + a] += v;
                }
            }
        }
        energy
    }

    /// Fraction of the elements whose interior moments came from the exact cell rule (the
    /// others use the table's points: RKDMS cannot be evaluated on the cells' boundaries, and
    /// the paper's rule misses functions active on small cells of a triangle).
    pub fn exact_moment_fraction(&self) -> f64 {
        self.exact_moments as f64 / self.ginv.len().max(1) as f64
    }

    /// Number of edge points per element (mean), for reports.
    pub fn edge_points_per_element(&self) -> f64 {
        self.edge_points as f64 / self.ginv.len().max(1) as f64
    }
}

/// Σ_r a_r b_r over the NM slots (fixed length: unrolled, independent lanes).
#[inline(always)]
fn dot_nm(a: &[f64], b: &[f64]) -> f64 {
    let (a, b) = (&a[..NM], &b[..NM]);
    let mut s = 0.0;
    for r in 0..NM {
        s += a[r] * b[r];
    }
    s
}

/// The pairs (a, b), a ≤ b, of the packed upper triangle of an n × n matrix, row by row.
struct PackedPairs {
    n: usize,
    a: usize,
    b: usize,
}

impl PackedPairs {
    fn new(n: usize) -> Self {
        PackedPairs { n, a: 0, b: 0 }
    }
}

impl Iterator for PackedPairs {
    type Item = (usize, usize);
    #[inline]
    fn next(&mut self) -> Option<(usize, usize)> {
        if self.a >= self.n {
            return None;
        }
        let item = (self.a, self.b);
        self.b += 1;
        if self.b == self.n {
            self.a += 1;
            self.b = self.a;
        }
        Some(item)
    }
}

/// m_r = ½ (x̃ᵀ M^r x̃ − X̃ᵀ M^r X̃) for interleaved M^r from the change of the Gram matrix,
/// x̃_a·x̃_b − X̃_a·X̃_b = ũ_a·X̃_b + X̃_a·ũ_b + ũ_a·ũ_b with ũ = x̃ − X̃ (off-diagonal pairs
/// count twice).
#[inline(always)]
fn gram_moments(mom: &[f64], n: usize, xt: &[f64], xr: &[f64]) -> [f64; NM] {
    let mut m = [0.0; NM];
    for (idx, (a, b)) in PackedPairs::new(n).enumerate() {
        let (xa, ra) = (&xt[3 * a..3 * a + 3], &xr[3 * a..3 * a + 3]);
        let (xb, rb) = (&xt[3 * b..3 * b + 3], &xr[3 * b..3 * b + 3]);
        let mut g = 0.0;
        for c in 0..3 {
            let (ua, ub) = (xa[c] - ra[c], xb[c] - rb[c]);
            g += ua * rb[c] + ra[c] * ub + ua * ub;
        }
        let g = if a == b { 0.5 * g } else { g };
        let mr = &mom[idx * NM..idx * NM + NM];
        for r in 0..NM {
            m[r] += mr[r] * g;
        }
    }
    m
}

/// out += (Σ_r μ_r M^r ⊗ I₃) x for interleaved M^r.
#[inline(always)]
fn weighted_moment_matvec(mom: &[f64], n: usize, mu: &[f64; NM], x: &[f64], out: &mut [f64]) {
    let mut idx = 0;
    for a in 0..n {
        let mut acc = [0.0; 3];
        let d = dot_nm(mu, &mom[idx * NM..idx * NM + NM]);
        idx += 1;
        for c in 0..3 {
            acc[c] += d * x[3 * a + c];
        }
        for b in a + 1..n {
            let v = dot_nm(mu, &mom[idx * NM..idx * NM + NM]);
            idx += 1;
            for c in 0..3 {
                acc[c] += v * x[3 * b + c];
                out[3 * b + c] += v * x[3 * a + c];
            }
        }
        for c in 0..3 {
            out[3 * a + c] += acc[c];
        }
    }
}

/// Jᵀ (`jt`, 3n × NM, overwritten): J_r = M^r x̃ for interleaved M^r.
#[inline(always)]
fn moment_jacobian(mom: &[f64], n: usize, xt: &[f64], jt: &mut [f64]) {
    jt[..3 * n * NM].iter_mut().for_each(|v| *v = 0.0);
    for (idx, (a, b)) in PackedPairs::new(n).enumerate() {
        let mr = &mom[idx * NM..idx * NM + NM];
        for c in 0..3 {
            let (xa, xb) = (xt[3 * a + c], xt[3 * b + c]);
            let ra = &mut jt[(3 * a + c) * NM..(3 * a + c) * NM + NM];
            for r in 0..NM {
                ra[r] += mr[r] * xb;
            }
            if a != b {
                let rb = &mut jt[(3 * b + c) * NM..(3 * b + c) * NM + NM];
                for r in 0..NM {
                    rb[r] += mr[r] * xa;
                }
            }
        }
    }
}

/// dc += Lᵀ C L for L = `lm` (3 × nm, row-major) and a symmetric C.
fn add_congruence(lm: &[f64; 3 * NM], ct: &Matrix3<f64>, nm: usize, dc: &mut [f64; NM * NM]) {
    let mut cl = [0.0; 3 * NM];
    for a in 0..3 {
        for j in 0..nm {
            cl[a * nm + j] = (0..3).map(|b| ct[(a, b)] * lm[b * nm + j]).sum();
        }
    }
    for i in 0..nm {
        for j in 0..nm {
            dc[i * nm + j] += (0..3).map(|a| lm[a * nm + i] * cl[a * nm + j]).sum::<f64>();
        }
    }
}

/// G⁻ᵀ dc G⁻¹ (nm × nm, row-major).
fn g_congruence(gi: &[f64; NM * NM], dc: &[f64; NM * NM], nm: usize) -> [f64; NM * NM] {
    let mut tmp = [0.0; NM * NM];
    for i in 0..nm {
        for k in 0..nm {
            tmp[i * nm + k] = (0..nm).map(|l| dc[i * nm + l] * gi[l * nm + k]).sum();
        }
    }
    let mut d = [0.0; NM * NM];
    for r in 0..nm {
        for k in 0..nm {
            d[r * nm + k] = (0..nm).map(|i| gi[i * nm + r] * tmp[i * nm + k]).sum();
        }
    }
    d
}

/// λ(ξ) of an affine barycentric map.
fn barycentric_eval(b: &[[f64; 3]; 3], p: Vec2) -> [f64; 3] {
    [0, 1, 2].map(|k| b[k][0] * p.x + b[k][1] * p.y + b[k][2])
}

/// Weights of the interior moments at a point: `out[i] = (moment r, component c, weight)`;
/// returns how many.
fn interior_weights_of(
    variant: MembraneStrain,
    lam: &[f64; 3],
    wq: f64,
    out: &mut [(usize, usize, f64); NM],
) -> usize {
    match variant {
        MembraneStrain::Regge1 | MembraneStrain::Regge1Stab => {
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
