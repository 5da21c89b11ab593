//! Sparse direct solvers on faer: Cholesky with one symbolic analysis reused by every numeric
//! refactorization, and an LU fallback for indefinite systems.

use crate::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::LltError;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{MatMut, Side};

/// Sparse Cholesky `A = L Lᵀ` for symmetric positive definite matrices of one fixed pattern.
///
/// The symbolic analysis (fill-reducing ordering, elimination tree, supernodes) is done once in
/// [`SpdSolver::new`]; [`SpdSolver::factorize`] only does the numeric work. Only the lower
/// triangle of the matrix is read.
#[derive(Debug, Clone)]
pub struct SpdSolver {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLlt<usize>,
    numeric: Option<Llt<usize, f64>>,
    factorizations: usize,
}

impl SpdSolver {
    /// Symbolic analysis of a square pattern (full or lower-triangular storage).
    pub fn new(pattern: SymbolicSparseColMatRef<'_, usize>) -> Result<Self> {
        if pattern.nrows() != pattern.ncols() {
            return Err(Error::Linalg(format!(
                "SpdSolver: matrix must be square, got {}x{}",
                pattern.nrows(),
                pattern.ncols()
            )));
        }
        let symbolic = SymbolicLlt::try_new(pattern, Side::Lower).map_err(|e| {
            Error::Linalg(format!(
                "SpdSolver: symbolic Cholesky analysis failed: {e:?}"
            ))
        })?;
        let pattern = pattern
            .to_owned()
            .map_err(|e| Error::Linalg(format!("SpdSolver: copying the pattern failed: {e:?}")))?;
        Ok(Self {
            pattern,
            symbolic,
            numeric: None,
            factorizations: 0,
        })
    }

    /// Symbolic analysis and numeric factorization of `a`.
    pub fn from_matrix(a: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let mut s = Self::new(a.symbolic())?;
        s.factorize(a)?;
        Ok(s)
    }

    /// Dimension of the matrix.
    pub fn dim(&self) -> usize {
        self.pattern.nrows()
    }

    /// Number of successful numeric factorizations with this symbolic analysis.
    pub fn num_factorizations(&self) -> usize {
        self.factorizations
    }

    /// Whether a numeric factorization is available.
    pub fn is_factorized(&self) -> bool {
        self.numeric.is_some()
    }

    /// Numeric factorization of `a`, which must have exactly the analysed pattern.
    ///
    /// A matrix that is not (numerically) positive definite is an error; the previous
    /// factorization is discarded in that case.
    pub fn factorize(&mut self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        self.numeric = None;
        self.check_pattern(a.symbolic())?;
        for j in 0..a.ncols() {
            let rows = a.symbolic().row_idx_of_col_raw(j);
            if let Some((&i, v)) = rows
                .iter()
                .zip(a.val_of_col(j))
                .find(|(_, v)| !v.is_finite())
            {
                return Err(Error::Linalg(format!(
                    "SpdSolver: matrix entry ({i}, {j}) is not finite ({v})"
                )));
            }
        }
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), a, Side::Lower).map_err(
            |e| match e {
                LltError::Numeric(num) => Error::Linalg(format!(
                    "SpdSolver: matrix is not positive definite (Cholesky {num:?}, index in the \
                     fill-reducing order)"
                )),
                LltError::Generic(g) => {
                    Error::Linalg(format!("SpdSolver: numeric Cholesky failed: {g:?}"))
                }
            },
        )?;
        self.numeric = Some(llt);
        self.factorizations += 1;
        Ok(())
    }

    /// Solves `A x = rhs` in place with the current factorization.
    pub fn solve_in_place(&self, rhs: &mut [f64]) -> Result<()> {
        let n = self.dim();
        let llt = self.numeric.as_ref().ok_or_else(|| {
            Error::Linalg("SpdSolver::solve_in_place: no numeric factorization available".into())
        })?;
        if rhs.len() != n {
            return Err(Error::Linalg(format!(
                "SpdSolver::solve_in_place: rhs has length {}, matrix dimension is {n}",
                rhs.len()
            )));
        }
        llt.solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, 1));
        Ok(())
    }

    /// Solves `A X = B` in place for `k` right-hand sides stored column by column in `rhs`
    /// (length `k · dim`): one pass over the factor for all of them.
    pub fn solve_many_in_place(&self, rhs: &mut [f64], k: usize) -> Result<()> {
        let n = self.dim();
        let llt = self.numeric.as_ref().ok_or_else(|| {
            Error::Linalg(
                "SpdSolver::solve_many_in_place: no numeric factorization available".into(),
            )
        })?;
        if rhs.len() != n * k {
            return Err(Error::Linalg(format!(
                "SpdSolver::solve_many_in_place: rhs has length {}, expected {k} x {n}",
                rhs.len()
            )));
        }
        if k > 0 {
            llt.solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, k));
        }
        Ok(())
    }

    /// Solves `A x = rhs` and returns `x`.
    pub fn solve(&self, rhs: &[f64]) -> Result<Vec<f64>> {
        let mut x = rhs.to_vec();
        self.solve_in_place(&mut x)?;
        Ok(x)
    }

    fn check_pattern(&self, s: SymbolicSparseColMatRef<'_, usize>) -> Result<()> {
        let p = self.pattern.as_ref();
        if s.nrows() != p.nrows() || s.ncols() != p.ncols() {
            return Err(Error::Linalg(format!(
                "SpdSolver::factorize: matrix is {}x{}, the analysed pattern is {}x{}",
                s.nrows(),
                s.ncols(),
                p.nrows(),
                p.ncols()
            )));
        }
        for j in 0..p.ncols() {
            if s.row_idx_of_col_raw(j) != p.row_idx_of_col_raw(j) {
                return Err(Error::Linalg(format!(
                    "SpdSolver::factorize: sparsity pattern of column {j} differs from the \
                     analysed pattern (create a new SpdSolver)"
                )));
            }
        }
        Ok(())
    }
}

/// Solves a general square sparse system `A x = rhs` by sparse LU with partial pivoting
/// (for indefinite matrices such as saddle-point systems). `rhs` is overwritten by `x`.
pub fn solve_lu(a: SparseColMatRef<'_, usize, f64>, rhs: &mut [f64]) -> Result<()> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(Error::Linalg(format!(
            "solve_lu: matrix must be square, got {}x{}",
            n,
            a.ncols()
        )));
    }
    if rhs.len() != n {
        return Err(Error::Linalg(format!(
            "solve_lu: rhs has length {}, matrix dimension is {n}",
            rhs.len()
        )));
    }
    let lu = a
        .sp_lu()
        .map_err(|e| Error::Linalg(format!("solve_lu: sparse LU factorization failed: {e:?}")))?;
    lu.solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, 1));
    if let Some(i) = rhs.iter().position(|v| !v.is_finite()) {
        return Err(Error::Linalg(format!(
            "solve_lu: solution component {i} is not finite (matrix numerically singular)"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::sparse_matvec;
    use faer::sparse::{SparseColMat, Triplet};

    /// 5-point Laplacian on the interior nodes of an (m+1)×(m+1) grid of the unit square,
    /// scaled by 1/h², with a diagonal shift; returns also the node coordinates.
    fn poisson_5pt(m: usize, shift: f64) -> (SparseColMat<usize, f64>, Vec<[f64; 2]>) {
        let h = 1.0 / m as f64;
        let ni = m - 1;
        let id = |i: usize, j: usize| (j - 1) * ni + (i - 1);
        let mut t = Vec::new();
        let mut xy = Vec::new();
        for j in 1..m {
            for i in 1..m {
                xy.push([i as f64 * h, j as f64 * h]);
                let r = id(i, j);
                t.push(Triplet::new(r, r, 4.0 / (h * h) + shift));
                for (ii, jj) in [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)] {
                    if ii >= 1 && ii < m && jj >= 1 && jj < m {
                        t.push(Triplet::new(r, id(ii, jj), -1.0 / (h * h)));
                    }
                }
            }
        }
        (
            SparseColMat::try_new_from_triplets(ni * ni, ni * ni, &t).unwrap(),
            xy,
        )
    }

    #[test]
    fn poisson_exact_discrete_solution_and_refactorization() {
        // u = x² − y² is harmonic and the 5-point stencil is exact on quadratics, so the
        // discrete Dirichlet solution equals u at the nodes.
        let m = 24;
        let h = 1.0 / m as f64;
        let (a, xy) = poisson_5pt(m, 0.0);
        let g = |x: f64, y: f64| x * x - y * y;
        let mut rhs = vec![0.0; xy.len()];
        for (r, p) in xy.iter().enumerate() {
            let (i, j) = ((p[0] / h).round() as usize, (p[1] / h).round() as usize);
            for (ii, jj) in [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)] {
                if ii == 0 || ii == m || jj == 0 || jj == m {
                    rhs[r] += g(ii as f64 * h, jj as f64 * h) / (h * h);
                }
            }
        }
        let mut solver = SpdSolver::new(a.symbolic()).unwrap();
        solver.factorize(a.as_ref()).unwrap();
        let mut x = rhs.clone();
        solver.solve_in_place(&mut x).unwrap();
        let err = xy
            .iter()
            .zip(&x)
            .map(|(p, v)| (v - g(p[0], p[1])).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-11, "max nodal error {err}");

        // Same pattern, changed values (shift and scale): reuses the symbolic analysis.
        let (a2, _) = poisson_5pt(m, 3.0);
        let vals: Vec<f64> = a2.val().iter().map(|v| 2.0 * v).collect();
        let a2 = SparseColMat::new(a2.symbolic().to_owned().unwrap(), vals);
        let exact: Vec<f64> = xy.iter().map(|p| (3.0 * p[0]).sin() + p[1]).collect();
        let mut b = vec![0.0; exact.len()];
        sparse_matvec(a2.as_ref(), &exact, &mut b);
        solver.factorize(a2.as_ref()).unwrap();
        assert_eq!(solver.num_factorizations(), 2);
        let x2 = solver.solve(&b).unwrap();
        let err2 = x2
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err2 < 1e-11, "refactorized error {err2}");

        // LU agrees.
        let mut x3 = b.clone();
        solve_lu(a2.as_ref(), &mut x3).unwrap();
        let err3 = x3
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err3 < 1e-11, "LU error {err3}");
    }

    #[test]
    fn indefinite_and_pattern_mismatch_are_errors() {
        let (a, _) = poisson_5pt(6, 0.0);
        let mut solver = SpdSolver::new(a.symbolic()).unwrap();
        assert!(solver.solve(&vec![0.0; a.nrows()]).is_err());
        // Shift far below the smallest eigenvalue: indefinite.
        let vals: Vec<f64> = a.val().to_vec();
        let mut neg = SparseColMat::new(a.symbolic().to_owned().unwrap(), vals);
        for j in 0..neg.ncols() {
            let rows: Vec<usize> = neg.symbolic().row_idx_of_col_raw(j).to_vec();
            let col = neg.val_of_col_mut(j);
            for (k, &i) in rows.iter().enumerate() {
                if i == j {
                    col[k] -= 1e4;
                }
            }
        }
        let err = solver.factorize(neg.as_ref()).unwrap_err();
        assert!(err.to_string().contains("not positive definite"), "{err}");
        assert!(!solver.is_factorized());
        let (other, _) = poisson_5pt(7, 0.0);
        assert!(solver.factorize(other.as_ref()).is_err());
        // LU handles the indefinite matrix.
        let n = neg.nrows();
        let exact: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
        let mut b = vec![0.0; n];
        sparse_matvec(neg.as_ref(), &exact, &mut b);
        solve_lu(neg.as_ref(), &mut b).unwrap();
        let err = b
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "{err}");
    }
}
