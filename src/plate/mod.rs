//! Linear acid tests of the bases, before any shell: the Kirchhoff plate (biharmonic) and
//! plane-stress membranes, assembled from a [`BasisTable`] into faer sparse matrices.
//!
//! Units are whatever the caller uses consistently (the benchmarks are dimensionless).
//! Boundary conditions are linear constraints eliminated exactly ([`crate::linalg`]), so the
//! reduced systems stay symmetric positive definite.

pub mod exact;
pub mod kirchhoff;
pub mod membrane;

use crate::basis::table::BasisTable;
use crate::error::Result;
use crate::linalg::{Assembler, ConstraintElimination, ConstraintRow, DofPattern, SpdSolver};
use std::sync::Arc;

/// Sparsity pattern of a field with `dpn` components per node on the table's elements.
pub fn pattern(table: &BasisTable, num_nodes: usize, dpn: usize) -> Result<Arc<DofPattern>> {
    Ok(Arc::new(DofPattern::new(
        num_nodes,
        dpn,
        &table.elem_nodes,
    )?))
}

/// Assembles `Σ_q w_q k(q, i, j)` over the function entries `i, j` of each point into a global
/// matrix, where `k` returns the `dpn × dpn` block (row-major) coupling entry `i` with entry `j`.
pub fn assemble_blocks<K>(table: &BasisTable, pat: &Arc<DofPattern>, dpn: usize, k: K) -> Assembler
where
    K: Fn(usize, usize, usize, &mut [f64]) + Sync,
{
    let mut asm = Assembler::new(pat.clone());
    asm.assemble_par(|t, ke| {
        let nloc = table.elem_nodes[t].len();
        let ndof = nloc * dpn;
        let mut blk = vec![0.0; dpn * dpn];
        for q in table.points_of(t) {
            let w = table.qp_w[q];
            let fr = table.functions_at(q);
            for i in fr.clone() {
                let li = table.local[i] as usize;
                for j in fr.clone() {
                    let lj = table.local[j] as usize;
                    blk.iter_mut().for_each(|x| *x = 0.0);
                    k(q, i, j, &mut blk);
                    for r in 0..dpn {
                        for c in 0..dpn {
                            ke[(li * dpn + r) * ndof + lj * dpn + c] += w * blk[r * dpn + c];
                        }
                    }
                }
            }
        }
    });
    asm
}

/// `Σ_q w_q N_i(x_q) f(q)` for each component (`f` writes `dpn` values per point).
pub fn load_vector<F>(table: &BasisTable, num_nodes: usize, dpn: usize, f: F) -> Vec<f64>
where
    F: Fn(usize, &mut [f64]),
{
    let mut out = vec![0.0; num_nodes * dpn];
    let mut v = vec![0.0; dpn];
    for q in 0..table.num_points() {
        v.iter_mut().for_each(|x| *x = 0.0);
        f(q, &mut v);
        let w = table.qp_w[q];
        for i in table.functions_at(q) {
            let a = table.node[i] as usize;
            for c in 0..dpn {
                out[a * dpn + c] += w * table.value[i] * v[c];
            }
        }
    }
    out
}

/// Statistics of one constrained linear solve.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolveStats {
    pub dofs: usize,
    pub reduced_dofs: usize,
    pub constraint_rows: usize,
    pub constraint_rank: usize,
    pub max_constraint_violation: f64,
    pub nnz: usize,
    pub nnz_reduced: usize,
}

/// Solves `K u = f` subject to the constraint rows, by exact elimination and sparse Cholesky.
pub fn solve_constrained(
    asm: &Assembler,
    f: &[f64],
    rows: &[ConstraintRow],
) -> Result<(Vec<f64>, SolveStats)> {
    let n = f.len();
    let elim = ConstraintElimination::new(n, rows)?;
    let (kr, fr, fill) = elim.reduce_with_stats(asm.matrix(), f)?;
    let solver = SpdSolver::from_matrix(kr.as_ref())?;
    let ur = solver.solve(&fr)?;
    let u = elim.expand(&ur);
    let stats = SolveStats {
        dofs: n,
        reduced_dofs: elim.num_reduced(),
        constraint_rows: elim.num_rows(),
        constraint_rank: elim.rank(),
        max_constraint_violation: elim.max_violation(&u),
        nnz: fill.nnz_before,
        nnz_reduced: fill.nnz_after,
    };
    Ok((u, stats))
}
