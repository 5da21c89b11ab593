//! Basis values precomputed at the quadrature points of every element.
//!
//! The reference configuration never changes, so splines, knot sets and RK moment matrices are
//! evaluated once; assembly loops only read this table (struct of arrays, contiguous per element).

use super::rk::Rk;
use super::{Basis, BasisPoint};
use crate::error::Result;
use crate::geom::Vec2;
use crate::quadrature::{QuadPoint, Rule, points};
use rayon::prelude::*;

/// Quadrature points of all elements with the nonzero basis functions at each point.
#[derive(Clone, Debug, Default)]
pub struct BasisTable {
    /// `elem_qp[t]..elem_qp[t+1]`: quadrature points of element `t`.
    pub elem_qp: Vec<u32>,
    pub qp_pos: Vec<Vec2>,
    /// Weights in the parametric domain (they sum to the triangle areas).
    pub qp_w: Vec<f64>,
    /// `qp_fn[q]..qp_fn[q+1]`: function entries at point `q`.
    pub qp_fn: Vec<u32>,
    pub node: Vec<u32>,
    /// Index of `node` in `elem_nodes[t]` of the owning element (for element matrices).
    pub local: Vec<u16>,
    pub value: Vec<f64>,
    pub grad: Vec<[f64; 2]>,
    pub hess: Vec<[f64; 3]>,
    /// Sorted union of the nodes active at any point of element `t`.
    pub elem_nodes: Vec<Vec<u32>>,
    /// Largest cond(D) over all points (RKDMS only; 1 otherwise).
    pub max_cond: f64,
    /// Median cond(D) (RKDMS only).
    pub median_cond: f64,
}

/// Elements evaluated together by [`BasisTable::build`].
const BATCH: usize = 256;

/// The table rows of one element, built in parallel and concatenated in element order.
#[derive(Default)]
struct ElemData {
    qps: Vec<QuadPoint>,
    nodes: Vec<u32>,
    /// Function entries of point k: `fn_end[k-1]..fn_end[k]`.
    fn_end: Vec<u32>,
    node: Vec<u32>,
    value: Vec<f64>,
    grad: Vec<[f64; 2]>,
    hess: Vec<[f64; 3]>,
    conds: Vec<f64>,
}

/// Evaluates the basis at a point of the current triangle into the `BasisPoint`, pushing
/// cond(D) for RKDMS.
type PointEval<'a> = dyn Fn(&mut BasisPoint, &Vec2, &mut Vec<f64>) -> Result<()> + 'a;

/// Dimension of the polynomials of degree `order` ≤ 2 on a triangle.
fn projection_dim(order: usize) -> usize {
    (order + 1) * (order + 2) / 2
}

/// A basis of the polynomials of degree `order` ≤ 2 in barycentric coordinates `l`: 1; L_k;
/// L_k² and L_k L_(k+1).
fn projection_basis(order: usize, l: [f64; 3]) -> [f64; 6] {
    match order {
        0 => [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        1 => [l[0], l[1], l[2], 0.0, 0.0, 0.0],
        _ => [
            l[0] * l[0],
            l[1] * l[1],
            l[2] * l[2],
            l[0] * l[1],
            l[1] * l[2],
            l[2] * l[0],
        ],
    }
}

/// The rows of element `t` for [`Rule::Projected`]: at the points of the rule, the exact values
/// and first derivatives of every function nonzero on the triangle, and in place of the second
/// derivatives their L² projection Π N_a,αβ onto polynomials of degree `order` (0, 1 or 2) on the triangle
/// (parametric measure), integrated exactly with `cells-deg2` (the Hessians of quadratic
/// splines are constant on each knot cell).
///
/// Why: a constant Hessian is reproduced (the bending patch test passes), and ∫ L Π N_a,αβ =
/// ∫ L N_a,αβ for every L of the projection space, so a few points per triangle integrate the
/// bending terms that a cell rule needs tens of points for.
#[allow(clippy::too_many_arguments)]
fn projected_element(
    bp: &mut BasisPoint,
    t: usize,
    tri: &[Vec2; 3],
    order: usize,
    rule: &Rule,
    eval: &PointEval,
    segs: &[[Vec2; 2]],
    cell_basis: Option<&dyn Basis>,
) -> Result<ElemData> {
    let mut d = ElemData::default();
    let mut exact = Vec::new();
    let exact_rule = Rule::Cells { degree: 2 };
    let bary = |p: &Vec2| crate::geom::barycentric(p, tri).0;
    let nk = projection_dim(order);
    // ∫ φ_k N_a,αβ per function a (sorted by node): exact, φ_k has degree ≤ 2 and N_a,αβ is
    // constant on each knot cell.
    let mut rhs: Vec<(u32, [[f64; 3]; 6])> = Vec::new();
    let mut add = |q: &QuadPoint, bp: &BasisPoint| -> Result<()> {
        let phi = projection_basis(order, bary(&q.p));
        for (i, &a) in bp.nodes.iter().enumerate() {
            let k = match rhs.binary_search_by_key(&a, |e| e.0) {
                Ok(k) => k,
                Err(k) => {
                    rhs.insert(k, (a, [[0.0; 3]; 6]));
                    k
                }
            };
            for m in 0..nk {
                for c in 0..3 {
                    rhs[k].1[m][c] += q.w * phi[m] * bp.hess[i][c];
                }
            }
        }
        Ok(())
    };
    match cell_basis {
        // Leaf indicators resolved once per knot cell (the same values as `eval`).
        Some(b) => b.eval_points(t, &exact_rule, segs, &mut exact, bp, &mut add)?,
        None => {
            points(&exact_rule, tri, segs, &mut exact)?;
            let mut ignored = Vec::new();
            for q in &exact {
                eval(bp, &q.p, &mut ignored)?;
                add(q, bp)?;
            }
        }
    }
    // Gram matrix G_kl = ∫ φ_k φ_l (polynomial of degree 2 order: one Gauss rule is exact).
    let mut gauss = Vec::new();
    points(
        &Rule::Gauss {
            degree: (2 * order).max(1),
        },
        tri,
        &[],
        &mut gauss,
    )?;
    let mut g = nalgebra::DMatrix::<f64>::zeros(nk, nk);
    for q in &gauss {
        let phi = projection_basis(order, bary(&q.p));
        for k in 0..nk {
            for l in 0..nk {
                g[(k, l)] += q.w * phi[k] * phi[l];
            }
        }
    }
    let chol = g.cholesky().ok_or_else(|| {
        crate::error::Error::Quadrature(format!(
            "projected rule {rule}: singular projection on triangle {t}"
        ))
    })?;
    // Coefficients of Π N_a,αβ in the basis φ_k: G⁻¹ rhs.
    let coef: Vec<[[f64; 3]; 6]> = rhs
        .iter()
        .map(|(_, r)| {
            let mut c = [[0.0; 3]; 6];
            for j in 0..3 {
                let col = chol.solve(&nalgebra::DVector::from_fn(nk, |k, _| r[k][j]));
                for k in 0..nk {
                    c[k][j] = col[k];
                }
            }
            c
        })
        .collect();
    points(rule, tri, segs, &mut d.qps)?;
    for q in &d.qps {
        eval(bp, &q.p, &mut d.conds)?;
        let phi = projection_basis(order, bary(&q.p));
        for (k, (a, _)) in rhs.iter().enumerate() {
            let (v, g) = match bp.nodes.iter().position(|n| n == a) {
                Some(i) => (bp.value[i], bp.grad[i]),
                None => (0.0, [0.0; 2]),
            };
            let mut h = [0.0; 3];
            for m in 0..nk {
                for j in 0..3 {
                    h[j] += phi[m] * coef[k][m][j];
                }
            }
            d.node.push(*a);
            d.value.push(v);
            d.grad.push(g);
            d.hess.push(h);
        }
        if let Some(a) = bp
            .nodes
            .iter()
            .find(|&&a| rhs.binary_search_by_key(&a, |e| e.0).is_err())
        {
            return Err(crate::error::Error::Quadrature(format!(
                "projected rule {rule}: function {a} is nonzero at ({}, {}) in triangle {t} but \
                 not on any of its knot cells",
                q.p.x, q.p.y
            )));
        }
        d.fn_end.push(d.node.len() as u32);
    }
    d.nodes = rhs.iter().map(|e| e.0).collect();
    Ok(d)
}

impl BasisTable {
    /// The rows of element `t` at `rule` (`rk`: the same basis when it is RKDMS, to record
    /// cond(D)).
    fn element_data(
        basis: &dyn Basis,
        rk: Option<&Rk>,
        rule: &Rule,
        bp: &mut BasisPoint,
        t: usize,
    ) -> Result<ElemData> {
        let eval = |bp: &mut BasisPoint, p: &Vec2, conds: &mut Vec<f64>| -> Result<()> {
            match rk {
                Some(rk) => conds.push(rk.eval_with_cond(t, p, bp)?),
                None => basis.eval(t, p, bp)?,
            }
            Ok(())
        };
        let tri = basis.mesh().triangle_points(t);
        if let Some(order) = rule.hessian_projection() {
            let cell_basis = if rk.is_none() { Some(basis) } else { None };
            return projected_element(
                bp,
                t,
                &tri,
                order,
                rule,
                &eval,
                &basis.break_segments(t),
                cell_basis,
            );
        }
        let segs = if rule.uses_cells() {
            basis.break_segments(t)
        } else {
            Vec::new()
        };
        let mut d = ElemData::default();
        let row = |bp: &BasisPoint, d: &mut ElemData| {
            d.node.extend_from_slice(&bp.nodes);
            d.value.extend_from_slice(&bp.value);
            d.grad.extend_from_slice(&bp.grad);
            d.hess.extend_from_slice(&bp.hess);
            d.fn_end.push(d.node.len() as u32);
        };
        if rk.is_none() {
            let mut qps = Vec::new();
            basis.eval_points(t, rule, &segs, &mut qps, bp, &mut |_, bp| {
                row(bp, &mut d);
                Ok(())
            })?;
            d.qps = qps;
        } else {
            let mut qps = Vec::new();
            points(rule, &tri, &segs, &mut qps)?;
            for q in &qps {
                eval(bp, &q.p, &mut d.conds)?;
                row(bp, &mut d);
            }
            d.qps = qps;
        }
        d.nodes = d.node.clone();
        d.nodes.sort_unstable();
        d.nodes.dedup();
        Ok(d)
    }

    /// Evaluates `basis` at the points of `rule` on every element (in parallel).
    /// `rk` is the same basis when it is RKDMS, to record cond(D).
    pub fn build(basis: &dyn Basis, rk: Option<&Rk>, rule: &Rule) -> Result<BasisTable> {
        let mesh = basis.mesh();
        let element = |bp: &mut BasisPoint, t: usize| Self::element_data(basis, rk, rule, bp, t);
        let mut tab = BasisTable::empty();
        let mut conds = Vec::new();
        let ne = mesh.num_triangles();
        // Batches of elements in parallel, appended in element order: the per-element rows
        // never exist for all elements at once (that doubled the peak of the table).
        for start in (0..ne).step_by(BATCH) {
            let data: Vec<Result<ElemData>> = (start..(start + BATCH).min(ne))
                .into_par_iter()
                .map_init(BasisPoint::default, element)
                .collect();
            for d in data {
                let d = d?;
                tab.append(&d);
                conds.extend(d.conds);
            }
        }
        tab.shrink_to_fit();
        if !conds.is_empty() {
            conds.sort_by(f64::total_cmp);
            tab.max_cond = *conds.last().unwrap();
            tab.median_cond = conds[conds.len() / 2];
        }
        Ok(tab)
    }

    fn empty() -> BasisTable {
        BasisTable {
            elem_qp: vec![0],
            qp_fn: vec![0],
            max_cond: 1.0,
            median_cond: 1.0,
            ..Default::default()
        }
    }

    /// Streams the table of `basis` at `rule` in batches of consecutive elements: `f(start,
    /// batch)` sees a table of elements `start..start + batch.num_elements()` (numbered from 0
    /// in the batch), which is dropped afterwards. For integrals needed once (the mass matrix
    /// at `cells-deg4`, hundreds of points per element) without holding the whole table.
    pub fn for_each_batch(
        basis: &dyn Basis,
        rule: &Rule,
        mut f: impl FnMut(usize, &BasisTable) -> Result<()>,
    ) -> Result<()> {
        let ne = basis.mesh().num_triangles();
        for start in (0..ne).step_by(BATCH) {
            let end = (start + BATCH).min(ne);
            let data: Vec<Result<ElemData>> = (start..end)
                .into_par_iter()
                .map_init(BasisPoint::default, |bp, t| {
                    Self::element_data(basis, None, rule, bp, t)
                })
                .collect();
            let mut tab = BasisTable::empty();
            for d in data {
                tab.append(&d?);
            }
            f(start, &tab)?;
        }
        Ok(())
    }

    fn append(&mut self, d: &ElemData) {
        let base = self.node.len() as u32;
        for q in &d.qps {
            self.qp_pos.push(q.p);
            self.qp_w.push(q.w);
        }
        self.qp_fn.extend(d.fn_end.iter().map(|e| base + e));
        self.local.extend(
            d.node
                .iter()
                .map(|n| d.nodes.binary_search(n).unwrap_or(0) as u16),
        );
        self.node.extend_from_slice(&d.node);
        self.value.extend_from_slice(&d.value);
        self.grad.extend_from_slice(&d.grad);
        self.hess.extend_from_slice(&d.hess);
        self.elem_nodes.push(d.nodes.clone());
        self.elem_qp.push(self.qp_pos.len() as u32);
    }

    /// Returns the growth slack of the arrays (large ones are given back to the OS).
    fn shrink_to_fit(&mut self) {
        self.elem_qp.shrink_to_fit();
        self.qp_pos.shrink_to_fit();
        self.qp_w.shrink_to_fit();
        self.qp_fn.shrink_to_fit();
        self.node.shrink_to_fit();
        self.local.shrink_to_fit();
        self.value.shrink_to_fit();
        self.grad.shrink_to_fit();
        self.hess.shrink_to_fit();
        self.elem_nodes.shrink_to_fit();
    }

    /// Bytes held by the table's arrays (lengths, not capacities).
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.elem_qp.len() * 4
            + self.qp_pos.len() * size_of::<Vec2>()
            + self.qp_w.len() * 8
            + self.qp_fn.len() * 4
            + self.node.len() * (4 + 2 + 8 + 16 + 24)
            + self
                .elem_nodes
                .iter()
                .map(|v| v.len() * 4 + size_of::<Vec<u32>>())
                .sum::<usize>()
    }

    pub fn num_elements(&self) -> usize {
        self.elem_nodes.len()
    }
    pub fn num_points(&self) -> usize {
        self.qp_pos.len()
    }
    /// Quadrature point range of element `t`.
    pub fn points_of(&self, t: usize) -> std::ops::Range<usize> {
        self.elem_qp[t] as usize..self.elem_qp[t + 1] as usize
    }
    /// Function-entry range of point `q`.
    pub fn functions_at(&self, q: usize) -> std::ops::Range<usize> {
        self.qp_fn[q] as usize..self.qp_fn[q + 1] as usize
    }
    /// Mean number of nonzero functions per point.
    pub fn mean_support(&self) -> f64 {
        self.node.len() as f64 / self.qp_pos.len().max(1) as f64
    }
    pub fn max_support(&self) -> usize {
        (0..self.num_points())
            .map(|q| self.functions_at(q).len())
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::dms::Dms;
    use crate::basis::knots::KnotParams;
    use crate::mesh::generate::{Diagonal, rectangle};

    /// More elements than one batch: every row is the basis evaluated at its point (bitwise),
    /// in element order, and the element node lists are the sorted unions.
    #[test]
    fn batched_build_matches_pointwise_evaluation() {
        let mesh = rectangle(12, 11, 0.0, 0.0, 1.0, 0.9, Diagonal::Slash).unwrap();
        assert!(mesh.num_triangles() > BATCH);
        let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
        let tab = BasisTable::build(&dms, None, &"gauss-deg2".parse().unwrap()).unwrap();
        assert_eq!(tab.num_elements(), dms.mesh().num_triangles());
        let mut bp = BasisPoint::default();
        for t in 0..tab.num_elements() {
            let mut nodes = Vec::new();
            for q in tab.points_of(t) {
                dms.eval(t, &tab.qp_pos[q], &mut bp).unwrap();
                let r = tab.functions_at(q);
                assert_eq!(&tab.node[r.clone()], &bp.nodes[..]);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&tab.value[r.clone()]), bits(&bp.value));
                assert_eq!(
                    bits(tab.grad[r.clone()].as_flattened()),
                    bits(bp.grad.as_flattened())
                );
                assert_eq!(
                    bits(tab.hess[r.clone()].as_flattened()),
                    bits(bp.hess.as_flattened())
                );
                for i in r {
                    assert_eq!(tab.elem_nodes[t][tab.local[i] as usize], tab.node[i]);
                }
                nodes.extend_from_slice(&bp.nodes);
            }
            nodes.sort_unstable();
            nodes.dedup();
            assert_eq!(tab.elem_nodes[t], nodes);
        }
        assert!(tab.bytes() > tab.node.len() * 54);
    }

    /// The projected second derivatives of `proj0-deg2`, `proj1-deg2` and `proj2-deg4`: values
    /// and gradients are the basis' own at the points; a quadratic polynomial (reproduced by the
    /// splines) has its constant Hessian back; and ∫ φ Π N_a,αβ = ∫ φ N_a,αβ for every φ of the
    /// projection space, integrated with the table's own points (exact for the polynomial
    /// product) against the exact cell rule.
    #[test]
    fn projected_hessians_reproduce_constants_and_keep_the_moments() {
        let mesh = rectangle(3, 2, 0.0, 0.0, 1.0, 0.7, Diagonal::Slash).unwrap();
        let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
        let exact = BasisTable::build(&dms, None, &Rule::Cells { degree: 2 }).unwrap();
        let poly = |p: &Vec2| {
            (
                0.3 + p.x - 0.5 * p.y + 1.5 * p.x * p.x - 0.8 * p.x * p.y + 0.6 * p.y * p.y,
                [1.0 + 3.0 * p.x - 0.8 * p.y, -0.5 - 0.8 * p.x + 1.2 * p.y],
                [3.0, -0.8, 1.2],
            )
        };
        let c = dms.quasi_interpolate(&poly);
        let mut bp = BasisPoint::default();
        for (order, degree) in [(0, 2), (1, 2), (2, 4)] {
            let rule = Rule::Projected { order, degree };
            let tab = BasisTable::build(&dms, None, &rule).unwrap();
            assert_eq!(tab.elem_nodes, exact.elem_nodes);
            for t in 0..tab.num_elements() {
                let tri = dms.mesh().triangle_points(t);
                // The moments ∫ L_k Π N_a,αβ with the table's own 3 points against the exact
                // ∫ L_k N_a,αβ (cells-deg2).
                let mut m_proj = vec![[[0.0; 3]; 6]; tab.elem_nodes[t].len()];
                let mut m_exact = m_proj.clone();
                for (tb, m) in [(&tab, &mut m_proj), (&exact, &mut m_exact)] {
                    for q in tb.points_of(t) {
                        let l = crate::geom::barycentric(&tb.qp_pos[q], &tri).0;
                        let l = projection_basis(order, l);
                        for i in tb.functions_at(q) {
                            let a = tb.local[i] as usize;
                            for (k, lk) in l.iter().enumerate() {
                                for j in 0..3 {
                                    m[a][k][j] += tb.qp_w[q] * lk * tb.hess[i][j];
                                }
                            }
                        }
                    }
                }
                let scale = m_exact
                    .iter()
                    .flatten()
                    .flatten()
                    .fold(0.0f64, |a, v| a.max(v.abs()));
                for (p, e) in m_proj
                    .iter()
                    .flatten()
                    .flatten()
                    .zip(m_exact.iter().flatten().flatten())
                {
                    assert!((p - e).abs() <= 1e-12 * scale, "{rule} t {t}: {p} vs {e}");
                }
                for q in tab.points_of(t) {
                    dms.eval(t, &tab.qp_pos[q], &mut bp).unwrap();
                    let mut h = [0.0; 3];
                    for i in tab.functions_at(q) {
                        let a = tab.node[i];
                        match bp.nodes.iter().position(|&n| n == a) {
                            Some(k) => {
                                assert_eq!(tab.value[i], bp.value[k]);
                                assert_eq!(tab.grad[i], bp.grad[k]);
                            }
                            None => assert!(tab.value[i] == 0.0 && tab.grad[i] == [0.0; 2]),
                        }
                        for j in 0..3 {
                            h[j] += c[a as usize] * tab.hess[i][j];
                        }
                    }
                    let want = poly(&tab.qp_pos[q]).2;
                    for j in 0..3 {
                        assert!((h[j] - want[j]).abs() < 1e-11, "{rule}: {h:?} vs {want:?}");
                    }
                }
            }
        }
        assert_eq!(
            "proj1-deg2".parse::<Rule>().unwrap(),
            Rule::Projected {
                order: 1,
                degree: 2
            }
        );
        assert_eq!(
            Rule::Projected {
                order: 0,
                degree: 3
            }
            .to_string(),
            "proj0-deg3"
        );
        assert!("proj3-deg2".parse::<Rule>().is_err());
    }
}
