//! Dense generalized symmetric eigenproblems `K φ = λ M φ` for small systems, and conversion
//! of faer sparse matrices to nalgebra dense matrices.

use crate::{Error, Result};
use faer::sparse::SparseColMatRef;
use nalgebra::{DMatrix, SymmetricEigen};

/// Dense copy of a sparse CSC matrix (duplicate entries are summed).
pub fn sparse_to_dense(a: SparseColMatRef<'_, usize, f64>) -> DMatrix<f64> {
    let mut d = DMatrix::zeros(a.nrows(), a.ncols());
    for j in 0..a.ncols() {
        let rows = a.symbolic().row_idx_of_col_raw(j);
        for (&i, &v) in rows.iter().zip(a.val_of_col(j)) {
            d[(i, j)] += v;
        }
    }
    d
}

/// Eigenvalues of the symmetric pencil `(K, M)` with `M` symmetric positive definite,
/// sorted ascending.
pub fn generalized_eigenvalues_dense(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Result<Vec<f64>> {
    Ok(generalized_eigen_dense(k, m)?.0)
}

/// Eigenvalues (ascending) and `M`-orthonormal eigenvectors (columns, `Φᵀ M Φ = I`) of the
/// symmetric pencil `(K, M)`, `M` symmetric positive definite.
///
/// Method: `M = L Lᵀ`, symmetric eigen-decomposition of `A = L⁻¹ K L⁻ᵀ`, `Φ = L⁻ᵀ Y`.
pub fn generalized_eigen_dense(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>)> {
    let n = k.nrows();
    if k.ncols() != n || m.nrows() != n || m.ncols() != n {
        return Err(Error::Linalg(format!(
            "generalized eigenproblem: K is {}x{}, M is {}x{}; both must be square and equal",
            k.nrows(),
            k.ncols(),
            m.nrows(),
            m.ncols()
        )));
    }
    if let Some(bad) = k.iter().chain(m.iter()).find(|v| !v.is_finite()) {
        return Err(Error::Linalg(format!(
            "generalized eigenproblem: non-finite entry {bad} in K or M"
        )));
    }
    for (name, a) in [("K", k), ("M", m)] {
        let scale = a.amax().max(f64::MIN_POSITIVE);
        let asym = (a - a.transpose()).amax();
        if asym > 1e-10 * scale {
            return Err(Error::Linalg(format!(
                "generalized eigenproblem: {name} is not symmetric (max |a_ij - a_ji| = {asym:e}, max |a_ij| = {scale:e})"
            )));
        }
    }
    let ms = (m + m.transpose()) * 0.5;
    let chol = ms.cholesky().ok_or_else(|| {
        Error::Linalg(
            "generalized eigenproblem: M is not positive definite (Cholesky failed)".into(),
        )
    })?;
    let l = chol.l();
    let ks = (k + k.transpose()) * 0.5;
    // X = L⁻¹ K, A = L⁻¹ Xᵀ = L⁻¹ K L⁻ᵀ.
    let x = l.solve_lower_triangular(&ks).ok_or_else(|| {
        Error::Linalg("generalized eigenproblem: singular Cholesky factor".into())
    })?;
    let a = l.solve_lower_triangular(&x.transpose()).ok_or_else(|| {
        Error::Linalg("generalized eigenproblem: singular Cholesky factor".into())
    })?;
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::try_new(a, f64::EPSILON, 0).ok_or_else(|| {
        Error::Linalg("generalized eigenproblem: symmetric eigensolver did not converge".into())
    })?;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values: Vec<f64> = order.iter().map(|&i| eig.eigenvalues[i]).collect();
    let mut y = DMatrix::zeros(n, n);
    for (c, &i) in order.iter().enumerate() {
        y.set_column(c, &eig.eigenvectors.column(i));
    }
    let phi = l.transpose().solve_upper_triangular(&y).ok_or_else(|| {
        Error::Linalg("generalized eigenproblem: singular Cholesky factor".into())
    })?;
    Ok((values, phi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_pencil() {
        let k = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![12.0, 2.0, 6.0]));
        let m = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![3.0, 1.0, 2.0]));
        let ev = generalized_eigenvalues_dense(&k, &m).unwrap();
        for (a, b) in ev.iter().zip([2.0, 3.0, 4.0]) {
            assert!((a - b).abs() < 1e-12, "{ev:?}");
        }
    }

    #[test]
    fn spring_chain_and_full_pencil() {
        // K = tridiag(-1, 2, -1), M = I: λ_j = 2 - 2 cos(jπ/(n+1)).
        let n = 8;
        let mut k = DMatrix::zeros(n, n);
        for i in 0..n {
            k[(i, i)] = 2.0;
            if i + 1 < n {
                k[(i, i + 1)] = -1.0;
                k[(i + 1, i)] = -1.0;
            }
        }
        let ev = generalized_eigenvalues_dense(&k, &DMatrix::identity(n, n)).unwrap();
        for (j, &l) in ev.iter().enumerate() {
            let exact = 2.0 - 2.0 * ((j + 1) as f64 * std::f64::consts::PI / (n + 1) as f64).cos();
            assert!((l - exact).abs() < 1e-12);
        }
        // Full M: K = L Q Λ Qᵀ Lᵀ with M = L Lᵀ has eigenvalues Λ.
        let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1);
        let m = &b * b.transpose() + DMatrix::identity(n, n);
        let l = m.clone().cholesky().unwrap().l();
        let q = DMatrix::from_fn(n, n, |i, j| ((i * i + 3 * j) % 7) as f64 - 3.0)
            .qr()
            .q();
        let lam: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let kk = &l
            * &q
            * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(lam.clone()))
            * q.transpose()
            * l.transpose();
        let kk = (&kk + kk.transpose()) * 0.5;
        let (ev, phi) = generalized_eigen_dense(&kk, &m).unwrap();
        for (a, b) in ev.iter().zip(&lam) {
            assert!((a - b).abs() < 1e-10, "{ev:?}");
        }
        let ortho = phi.transpose() * &m * &phi - DMatrix::identity(n, n);
        assert!(ortho.amax() < 1e-10);
        let resid =
            &kk * &phi - &m * &phi * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(ev));
        assert!(resid.amax() < 1e-9);
        // Indefinite M is rejected.
        let mut bad = DMatrix::identity(n, n);
        bad[(3, 3)] = -1.0;
        let err = generalized_eigenvalues_dense(&kk, &bad).unwrap_err();
        assert!(err.to_string().contains("not positive definite"));
    }
}
