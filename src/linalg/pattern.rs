//! Node-level sparsity pattern of a global FEM matrix and per-element scatter maps.
//!
//! The pattern is built from the node adjacency graph (two nodes are adjacent when they share
//! an element or are explicitly coupled), then expanded by `dofs_per_node`. It is never built
//! from dense element triplets. The full matrix (both triangles) is stored in CSC form with
//! sorted row indices, so it can be handed to `faer` directly.

use crate::{Error, Result};
use faer::sparse::{SymbolicSparseColMat, SymbolicSparseColMatRef};
use rayon::prelude::*;

/// Sparsity pattern of a global matrix with `dofs_per_node` DOFs per node
/// (`dof = node * dofs_per_node + component`) and the element scatter maps.
///
/// Local DOF numbering inside an element follows the same rule: local DOF
/// `i * dofs_per_node + a` is component `a` of the element's `i`-th node. An element matrix
/// is a dense row-major `(k·dpn) × (k·dpn)` array; entry `(r, c)` is added to value position
/// `scatter_map(elem)[r * (k·dpn) + c]`. Internally only node-level maps are stored
/// ([`DofPattern::node_scatter`]).
#[derive(Debug, Clone)]
pub struct DofPattern {
    num_nodes: usize,
    dpn: usize,
    /// Node adjacency (CSR, sorted, includes the node itself).
    adj_ptr: Vec<usize>,
    adj: Vec<u32>,
    /// Element node lists, flattened.
    elem_ptr: Vec<usize>,
    elem_nodes: Vec<u32>,
    /// Node-level element scatter maps (`k²` per element), flattened; element `e` occupies
    /// `scatter_ptr[e]..scatter_ptr[e+1]`.
    scatter_ptr: Vec<usize>,
    scatter: Vec<u32>,
    symbolic: SymbolicSparseColMat<usize>,
}

impl DofPattern {
    /// Builds the pattern for `num_nodes` nodes, `dofs_per_node` ∈ {1, 2, 3} DOFs per node and
    /// the given element node lists (any length ≥ 1; a node may appear in no element, it then
    /// only couples to itself).
    pub fn new<E: AsRef<[u32]>>(
        num_nodes: usize,
        dofs_per_node: usize,
        elements: &[E],
    ) -> Result<Self> {
        Self::with_couplings(num_nodes, dofs_per_node, elements, &[])
    }

    /// As [`DofPattern::new`], plus extra node couplings `(a, b)` (e.g. nodes tied by
    /// constraints or penalty terms). Every DOF of `a` couples to every DOF of `b`, both ways.
    pub fn with_couplings<E: AsRef<[u32]>>(
        num_nodes: usize,
        dofs_per_node: usize,
        elements: &[E],
        couplings: &[(u32, u32)],
    ) -> Result<Self> {
        if !(1..=3).contains(&dofs_per_node) {
            return Err(Error::Linalg(format!(
                "DofPattern: dofs_per_node must be 1, 2 or 3, got {dofs_per_node}"
            )));
        }
        if num_nodes >= u32::MAX as usize {
            return Err(Error::Linalg(format!(
                "DofPattern: {num_nodes} nodes do not fit u32 node indices"
            )));
        }
        let dpn = dofs_per_node;

        // Flatten element node lists and validate.
        let mut elem_ptr = Vec::with_capacity(elements.len() + 1);
        elem_ptr.push(0usize);
        let mut elem_nodes = Vec::new();
        for (e, el) in elements.iter().enumerate() {
            let nodes = el.as_ref();
            if nodes.is_empty() {
                return Err(Error::Linalg(format!(
                    "DofPattern: element {e} has no nodes"
                )));
            }
            if let Some(&bad) = nodes.iter().find(|&&n| n as usize >= num_nodes) {
                return Err(Error::Linalg(format!(
                    "DofPattern: element {e} references node {bad}, but there are only {num_nodes} nodes"
                )));
            }
            elem_nodes.extend_from_slice(nodes);
            elem_ptr.push(elem_nodes.len());
        }
        for (i, &(a, b)) in couplings.iter().enumerate() {
            if a as usize >= num_nodes || b as usize >= num_nodes {
                return Err(Error::Linalg(format!(
                    "DofPattern: coupling {i} = ({a}, {b}) references a node >= {num_nodes}"
                )));
            }
        }

        // Node -> elements (CSR).
        let node_elems = invert(num_nodes, &elem_ptr, &elem_nodes);
        // Node -> coupled partners (CSR, both directions).
        let mut pair_ptr = vec![0usize; num_nodes + 1];
        for &(a, b) in couplings {
            pair_ptr[a as usize + 1] += 1;
            pair_ptr[b as usize + 1] += 1;
        }
        for i in 0..num_nodes {
            pair_ptr[i + 1] += pair_ptr[i];
        }
        let mut pairs = vec![0u32; pair_ptr[num_nodes]];
        let mut fill = pair_ptr.clone();
        for &(a, b) in couplings {
            pairs[fill[a as usize]] = b;
            fill[a as usize] += 1;
            pairs[fill[b as usize]] = a;
            fill[b as usize] += 1;
        }

        // Node adjacency: sorted, deduplicated, including the node itself.
        let (ne_ptr, ne) = &node_elems;
        let lists: Vec<Vec<u32>> = (0..num_nodes)
            .into_par_iter()
            .map(|n| {
                let mut v = Vec::new();
                v.push(n as u32);
                for &e in &ne[ne_ptr[n]..ne_ptr[n + 1]] {
                    let e = e as usize;
                    v.extend_from_slice(&elem_nodes[elem_ptr[e]..elem_ptr[e + 1]]);
                }
                v.extend_from_slice(&pairs[pair_ptr[n]..pair_ptr[n + 1]]);
                v.sort_unstable();
                v.dedup();
                v
            })
            .collect();
        let mut adj_ptr = Vec::with_capacity(num_nodes + 1);
        adj_ptr.push(0usize);
        let mut adj = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for l in &lists {
            adj.extend_from_slice(l);
            adj_ptr.push(adj.len());
        }
        drop(lists);

        // Expand to DOF level: column (c, b) holds rows (r, a) for r in adj(c), a in 0..dpn.
        let nnz = adj.len() * dpn * dpn;
        if nnz > u32::MAX as usize {
            return Err(Error::Linalg(format!(
                "DofPattern: {nnz} nonzeros exceed the u32 range of the scatter maps"
            )));
        }
        let ndof = num_nodes * dpn;
        let mut col_ptr = Vec::with_capacity(ndof + 1);
        col_ptr.push(0usize);
        let mut row_idx = Vec::with_capacity(nnz);
        for c in 0..num_nodes {
            let nb = &adj[adj_ptr[c]..adj_ptr[c + 1]];
            for _b in 0..dpn {
                for &r in nb {
                    for a in 0..dpn {
                        row_idx.push(r as usize * dpn + a);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let symbolic = SymbolicSparseColMat::new_checked(ndof, ndof, col_ptr, None, row_idx);

        // Node-level scatter maps: entry (i, j) of element e is the value position of
        // (row (n_i, 0), col (n_j, 0)).
        let mut scatter_ptr = Vec::with_capacity(elements.len() + 1);
        scatter_ptr.push(0usize);
        for e in 0..elements.len() {
            let k = elem_ptr[e + 1] - elem_ptr[e];
            scatter_ptr.push(scatter_ptr[e] + k * k);
        }
        let mut scatter = vec![0u32; scatter_ptr[elements.len()]];
        {
            let mut chunks: Vec<&mut [u32]> = Vec::with_capacity(elements.len());
            let mut rest: &mut [u32] = &mut scatter;
            for e in 0..elements.len() {
                let (head, tail) = rest.split_at_mut(scatter_ptr[e + 1] - scatter_ptr[e]);
                chunks.push(head);
                rest = tail;
            }
            let col_ptr = symbolic.col_ptr();
            let (adj_ptr, adj) = (&adj_ptr, &adj);
            chunks.into_par_iter().enumerate().for_each(|(e, map)| {
                let nodes = &elem_nodes[elem_ptr[e]..elem_ptr[e + 1]];
                let k = nodes.len();
                for (j, &cn) in nodes.iter().enumerate() {
                    let nb = &adj[adj_ptr[cn as usize]..adj_ptr[cn as usize + 1]];
                    let base = col_ptr[cn as usize * dpn];
                    for (i, &rn) in nodes.iter().enumerate() {
                        // Every node pair of an element is adjacent by construction.
                        let p = nb
                            .binary_search(&rn)
                            .expect("element node pair missing from adjacency");
                        map[i * k + j] = (base + p * dpn) as u32;
                    }
                }
            });
        }

        Ok(Self {
            num_nodes,
            dpn,
            adj_ptr,
            adj,
            elem_ptr,
            elem_nodes,
            scatter_ptr,
            scatter,
            symbolic,
        })
    }

    /// Number of nodes.
    pub fn num_nodes(&self) -> usize {
        self.num_nodes
    }

    /// DOFs per node.
    pub fn dofs_per_node(&self) -> usize {
        self.dpn
    }

    /// Number of global DOFs (`num_nodes * dofs_per_node`).
    pub fn num_dofs(&self) -> usize {
        self.num_nodes * self.dpn
    }

    /// Number of elements.
    pub fn num_elements(&self) -> usize {
        self.elem_ptr.len() - 1
    }

    /// Number of stored entries of the global matrix (both triangles).
    pub fn nnz(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    /// Bytes used by the node-level scatter maps (for memory reports).
    pub fn scatter_bytes(&self) -> usize {
        self.scatter.len() * std::mem::size_of::<u32>()
    }

    /// Values stored per DOF column of `node` (`dofs_per_node · degree`): the distance in the
    /// value array between the columns of two consecutive components of the node.
    #[inline]
    pub fn column_stride(&self, node: usize) -> usize {
        self.dpn * (self.adj_ptr[node + 1] - self.adj_ptr[node])
    }

    /// The CSC pattern of the global matrix (sorted row indices, full symmetric structure).
    pub fn symbolic(&self) -> SymbolicSparseColMatRef<'_, usize> {
        self.symbolic.as_ref()
    }

    /// Node list of element `elem`.
    pub fn element_nodes(&self, elem: usize) -> &[u32] {
        &self.elem_nodes[self.elem_ptr[elem]..self.elem_ptr[elem + 1]]
    }

    /// Number of DOFs of element `elem` (`k · dofs_per_node`).
    pub fn element_num_dofs(&self, elem: usize) -> usize {
        (self.elem_ptr[elem + 1] - self.elem_ptr[elem]) * self.dpn
    }

    /// Global DOF indices of element `elem`, in local DOF order.
    pub fn element_dofs(&self, elem: usize) -> impl Iterator<Item = usize> + '_ {
        let dpn = self.dpn;
        self.element_nodes(elem)
            .iter()
            .flat_map(move |&n| (0..dpn).map(move |a| n as usize * dpn + a))
    }

    /// Node-level scatter map of element `elem` (`k × k`, row-major): entry `i * k + j` is the
    /// value position of (row `(n_i, 0)`, column `(n_j, 0)`). Component `(a, b)` of that node
    /// block sits at `+ b * column_stride(n_j) + a`. This is `dpn²` times smaller than the
    /// DOF-level map, which [`DofPattern::scatter_map`] expands on demand.
    pub fn node_scatter(&self, elem: usize) -> &[u32] {
        &self.scatter[self.scatter_ptr[elem]..self.scatter_ptr[elem + 1]]
    }

    /// DOF-level scatter map of element `elem`: for each entry `(r, c)` of the row-major dense
    /// `(k·dpn) × (k·dpn)` element matrix, its position in the CSC value array (index
    /// `r * (k·dpn) + c`).
    pub fn scatter_map(&self, elem: usize) -> Vec<u32> {
        let mut out = vec![0u32; self.element_num_dofs(elem).pow(2)];
        self.fill_scatter_map(elem, &mut out);
        out
    }

    /// As [`DofPattern::scatter_map`], into `out` (length `(k·dpn)²`).
    pub fn fill_scatter_map(&self, elem: usize, out: &mut [u32]) {
        let dpn = self.dpn;
        let nodes = self.element_nodes(elem);
        let k = nodes.len();
        let nd = k * dpn;
        assert_eq!(out.len(), nd * nd, "fill_scatter_map: wrong output length");
        let map = self.node_scatter(elem);
        for (j, &nj) in nodes.iter().enumerate() {
            let stride = self.column_stride(nj as usize);
            for i in 0..k {
                let q = map[i * k + j] as usize;
                for b in 0..dpn {
                    for a in 0..dpn {
                        out[(i * dpn + a) * nd + j * dpn + b] = (q + b * stride + a) as u32;
                    }
                }
            }
        }
    }

    /// Adds the dense row-major element matrix `ke` of element `elem` into the CSC value
    /// array `values` (length [`DofPattern::nnz`]).
    ///
    /// # Panics
    /// If `ke.len() != (k·dpn)²` or `values.len() != nnz`.
    pub fn add_element_matrix(&self, elem: usize, ke: &[f64], values: &mut [f64]) {
        assert_eq!(
            ke.len(),
            self.element_num_dofs(elem).pow(2),
            "element {elem}: element matrix has {} entries, expected {}",
            ke.len(),
            self.element_num_dofs(elem).pow(2)
        );
        assert_eq!(values.len(), self.nnz(), "value array has the wrong length");
        match self.dpn {
            1 => self.add_impl::<1>(elem, ke, values),
            2 => self.add_impl::<2>(elem, ke, values),
            _ => self.add_impl::<3>(elem, ke, values),
        }
    }

    #[inline]
    fn add_impl<const D: usize>(&self, elem: usize, ke: &[f64], values: &mut [f64]) {
        let nodes = self.element_nodes(elem);
        let k = nodes.len();
        let nd = k * D;
        let map = self.node_scatter(elem);
        for (j, &nj) in nodes.iter().enumerate() {
            let stride = self.column_stride(nj as usize);
            for i in 0..k {
                let q = map[i * k + j] as usize;
                for b in 0..D {
                    let col = j * D + b;
                    let dst = &mut values[q + b * stride..q + b * stride + D];
                    for (a, v) in dst.iter_mut().enumerate() {
                        *v += ke[(i * D + a) * nd + col];
                    }
                }
            }
        }
    }

    /// Sorted nodes adjacent to `node` (including itself).
    pub fn node_adjacency(&self, node: usize) -> &[u32] {
        &self.adj[self.adj_ptr[node]..self.adj_ptr[node + 1]]
    }

    /// Position of entry `(row_dof, col_dof)` in the CSC value array, if it is in the pattern.
    pub fn position(&self, row_dof: usize, col_dof: usize) -> Option<usize> {
        let ndof = self.num_dofs();
        if row_dof >= ndof || col_dof >= ndof {
            return None;
        }
        let (rn, a) = (row_dof / self.dpn, row_dof % self.dpn);
        let cn = col_dof / self.dpn;
        let k = self.node_adjacency(cn).binary_search(&(rn as u32)).ok()?;
        Some(self.symbolic.col_ptr()[col_dof] + k * self.dpn + a)
    }
}

/// Inverts element -> nodes into node -> elements (CSR). A node listed twice in one element
/// gets that element twice, which is harmless for adjacency.
fn invert(num_nodes: usize, elem_ptr: &[usize], elem_nodes: &[u32]) -> (Vec<usize>, Vec<u32>) {
    let mut ptr = vec![0usize; num_nodes + 1];
    for &n in elem_nodes {
        ptr[n as usize + 1] += 1;
    }
    for i in 0..num_nodes {
        ptr[i + 1] += ptr[i];
    }
    let mut out = vec![0u32; elem_nodes.len()];
    let mut fill = ptr.clone();
    for e in 0..elem_ptr.len() - 1 {
        for &n in &elem_nodes[elem_ptr[e]..elem_ptr[e + 1]] {
            out[fill[n as usize]] = e as u32;
            fill[n as usize] += 1;
        }
    }
    (ptr, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_of_two_triangles() {
        // Square split into two triangles sharing the diagonal 0-2; node 4 is isolated.
        let elems = vec![vec![0u32, 1, 2], vec![0, 2, 3]];
        let p = DofPattern::new(5, 2, &elems).unwrap();
        assert_eq!(p.num_dofs(), 10);
        assert_eq!(p.node_adjacency(0), &[0, 1, 2, 3]);
        assert_eq!(p.node_adjacency(1), &[0, 1, 2]);
        assert_eq!(p.node_adjacency(4), &[4]);
        // nnz = dpn^2 * sum(deg) = 4 * (4 + 3 + 4 + 3 + 1)
        assert_eq!(p.nnz(), 4 * 15);
        // Nodes 1 and 3 are not coupled.
        assert!(p.position(2, 6).is_none());
        assert!(p.position(7, 1).is_some());
        // Scatter map entries point at the right (row, col).
        let s = p.symbolic();
        for e in 0..2 {
            let dofs: Vec<usize> = p.element_dofs(e).collect();
            let map = p.scatter_map(e);
            let nd = dofs.len();
            for r in 0..nd {
                for c in 0..nd {
                    let pos = map[r * nd + c] as usize;
                    let col = dofs[c];
                    let start = s.col_ptr()[col];
                    assert!(pos >= start && pos < s.col_ptr()[col + 1]);
                    assert_eq!(s.row_idx()[pos], dofs[r]);
                    assert_eq!(p.position(dofs[r], col), Some(pos));
                }
            }
        }
    }

    #[test]
    fn couplings_and_errors() {
        let elems = vec![vec![0u32, 1], vec![2, 3]];
        let p = DofPattern::with_couplings(4, 1, &elems, &[(1, 2)]).unwrap();
        assert_eq!(p.node_adjacency(1), &[0, 1, 2]);
        assert_eq!(p.node_adjacency(2), &[1, 2, 3]);
        assert!(p.position(0, 2).is_none());
        assert!(DofPattern::new(3, 1, &elems).is_err());
        assert!(DofPattern::new(4, 4, &elems).is_err());
        assert!(DofPattern::with_couplings(4, 1, &elems, &[(0, 9)]).is_err());
    }
}
