//! Sparse linear algebra for the FEM layers.
//!
//! The design follows the usual "analyse once, assemble and factorize many times" pattern:
//!
//! * [`pattern`]: the sparsity pattern of the global matrix is built once at node level from
//!   the element node lists ([`DofPattern`]), together with per-element scatter maps into the
//!   CSC value array.
//! * [`assembly`]: [`Assembler`] adds dense element matrices through the scatter maps,
//!   serially or in parallel (bitwise identical results).
//! * [`constraints`]: exact elimination of linear constraints `C u = g` by a null-space basis,
//!   `u = T ũ + u_p` ([`ConstraintElimination`]), and the saddle-point alternative [`kkt`].
//! * [`solve`]: sparse Cholesky with one symbolic analysis and repeated numeric
//!   factorizations ([`SpdSolver`]), and a sparse LU fallback [`solve_lu`].
//! * [`eigen`]: dense generalized symmetric eigenproblems for small systems.
//!
//! All global matrices use `faer` CSC storage with `usize` indices and sorted row indices;
//! DOF numbering is `dof = node * dofs_per_node + component` everywhere.

pub mod assembly;
pub mod constraints;
pub mod eigen;
pub mod pattern;
pub mod solve;

pub use assembly::Assembler;
pub use constraints::{
    ConstraintElimination, ConstraintRow, EliminationStats, FillStats, constraint_violation, kkt,
};
pub use eigen::{generalized_eigen_dense, generalized_eigenvalues_dense, sparse_to_dense};
pub use pattern::DofPattern;
pub use solve::{SpdSolver, solve_lu};

use faer::sparse::SparseColMatRef;

/// `y = A x` for a CSC matrix (overwrites `y`).
///
/// # Panics
/// If the lengths of `x` or `y` do not match the matrix shape.
pub fn sparse_matvec(a: SparseColMatRef<'_, usize, f64>, x: &[f64], y: &mut [f64]) {
    assert_eq!(x.len(), a.ncols(), "sparse_matvec: x has the wrong length");
    assert_eq!(y.len(), a.nrows(), "sparse_matvec: y has the wrong length");
    y.iter_mut().for_each(|v| *v = 0.0);
    for (j, &xj) in x.iter().enumerate() {
        if xj == 0.0 {
            continue;
        }
        let rows = a.symbolic().row_idx_of_col_raw(j);
        let vals = a.val_of_col(j);
        for (&i, &v) in rows.iter().zip(vals) {
            y[i] += v * xj;
        }
    }
}
