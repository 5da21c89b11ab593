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

impl BasisTable {
    /// Evaluates `basis` at the points of `rule` on every element (in parallel).
    /// `rk` is the same basis when it is RKDMS, to record cond(D).
    pub fn build(basis: &dyn Basis, rk: Option<&Rk>, rule: &Rule) -> Result<BasisTable> {
        let mesh = basis.mesh();
        let element = |bp: &mut BasisPoint, t: usize| -> Result<ElemData> {
            let tri = mesh.triangle_points(t);
            let segs = if rule.uses_cells() {
                basis.break_segments(t)
            } else {
                Vec::new()
            };
            let mut d = ElemData::default();
            points(rule, &tri, &segs, &mut d.qps)?;
            for q in &d.qps {
                match rk {
                    Some(rk) => d.conds.push(rk.eval_with_cond(t, &q.p, bp)?),
                    None => basis.eval(t, &q.p, bp)?,
                }
                d.node.extend_from_slice(&bp.nodes);
                d.value.extend_from_slice(&bp.value);
                d.grad.extend_from_slice(&bp.grad);
                d.hess.extend_from_slice(&bp.hess);
                d.fn_end.push(d.node.len() as u32);
            }
            d.nodes = d.node.clone();
            d.nodes.sort_unstable();
            d.nodes.dedup();
            Ok(d)
        };
        let mut tab = BasisTable {
            elem_qp: vec![0],
            qp_fn: vec![0],
            max_cond: 1.0,
            median_cond: 1.0,
            ..Default::default()
        };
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
}
