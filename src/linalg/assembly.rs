//! Sparse assembly through precomputed scatter maps.
//!
//! [`Assembler`] owns the CSC value array of one global matrix on a shared [`DofPattern`].
//! All `add_*`/`assemble*` functions add into the current values; call [`Assembler::zero`]
//! first for a fresh assembly.
//!
//! The parallel assembly computes element matrices with rayon in fixed-size batches and
//! scatters each batch in element order (overlapped with the computation of the next batch),
//! so its result is bitwise identical to the serial assembly for any thread count.

use super::pattern::DofPattern;
use crate::{Error, Result};
use faer::sparse::{SparseColMat, SparseColMatRef};
use rayon::prelude::*;
use std::sync::Arc;

/// Elements per batch of the parallel assembly (independent of the thread count).
const BATCH: usize = 256;

/// Global matrix values on a fixed [`DofPattern`].
#[derive(Debug, Clone)]
pub struct Assembler {
    pattern: Arc<DofPattern>,
    values: Vec<f64>,
}

impl Assembler {
    /// A zero matrix on `pattern`.
    pub fn new(pattern: Arc<DofPattern>) -> Self {
        let values = vec![0.0; pattern.nnz()];
        Self { pattern, values }
    }

    /// The pattern.
    pub fn pattern(&self) -> &Arc<DofPattern> {
        &self.pattern
    }

    /// Sets all values to zero (keeps the pattern).
    pub fn zero(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
    }

    /// The CSC value array.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Mutable CSC value array.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Adds the dense row-major element matrix `ke` of element `elem`.
    ///
    /// # Panics
    /// If `ke.len()` is not `(k·dpn)²` for the element.
    pub fn add_element(&mut self, elem: usize, ke: &[f64]) {
        self.pattern.add_element_matrix(elem, ke, &mut self.values);
    }

    /// Adds the element vector `fe` (local DOF order) of element `elem` into `global`.
    ///
    /// # Panics
    /// If `fe.len()` is not `k·dpn` or `global.len()` is not the number of DOFs.
    pub fn add_element_vector(&self, elem: usize, fe: &[f64], global: &mut [f64]) {
        add_vector(&self.pattern, elem, fe, global);
    }

    /// Adds `v` to entry `(row, col)`; an error if the entry is not in the pattern.
    pub fn add_entry(&mut self, row: usize, col: usize, v: f64) -> Result<()> {
        let p = self.pattern.position(row, col).ok_or_else(|| {
            Error::Linalg(format!(
                "Assembler::add_entry: entry ({row}, {col}) is not in the sparsity pattern"
            ))
        })?;
        self.values[p] += v;
        Ok(())
    }

    /// A view of the assembled matrix (no copy).
    pub fn matrix(&self) -> SparseColMatRef<'_, usize, f64> {
        SparseColMatRef::new(self.pattern.symbolic(), &self.values)
    }

    /// An owned copy of the assembled matrix.
    pub fn to_matrix(&self) -> SparseColMat<usize, f64> {
        SparseColMat::new(
            self.pattern.symbolic().to_owned().unwrap(),
            self.values.clone(),
        )
    }

    /// Serial assembly: `element(e, ke)` fills the zeroed row-major element matrix of every
    /// element `e`, which is then added. Reference for the parallel variant.
    pub fn assemble<F: FnMut(usize, &mut [f64])>(&mut self, mut element: F) {
        let mut ke = Vec::new();
        for e in 0..self.pattern.num_elements() {
            let nd = self.pattern.element_num_dofs(e);
            ke.clear();
            ke.resize(nd * nd, 0.0);
            element(e, &mut ke);
            self.pattern.add_element_matrix(e, &ke, &mut self.values);
        }
    }

    /// Parallel assembly of element matrices computed by `element(e, ke)` (zeroed `ke`,
    /// row-major). Bitwise identical to [`Assembler::assemble`].
    pub fn assemble_par<F: Fn(usize, &mut [f64]) + Sync>(&mut self, element: F) {
        self.try_assemble_par(
            |e, ke, _fe| {
                element(e, ke);
                Ok(())
            },
            None,
        )
        .expect("infallible element routine");
    }

    /// Parallel assembly of element matrices and (optionally) element vectors:
    /// `element(e, ke, fe)` fills the zeroed element matrix `ke` and vector `fe`; the matrix is
    /// added to the values, the vector to `rhs` if given (otherwise `fe` is ignored).
    ///
    /// The first failing element (in element order) aborts the assembly with its error; the
    /// values are then partially assembled.
    pub fn try_assemble_par<F>(&mut self, element: F, mut rhs: Option<&mut [f64]>) -> Result<()>
    where
        F: Fn(usize, &mut [f64], &mut [f64]) -> Result<()> + Sync,
    {
        if let Some(r) = rhs.as_deref()
            && r.len() != self.pattern.num_dofs()
        {
            return Err(Error::Linalg(format!(
                "Assembler::try_assemble_par: rhs has length {}, expected {}",
                r.len(),
                self.pattern.num_dofs()
            )));
        }
        let ne = self.pattern.num_elements();
        let pattern = Arc::clone(&self.pattern);
        let mut cur = Batch::default();
        let mut next = Batch::default();
        if ne == 0 {
            return Ok(());
        }
        cur.compute(&pattern, 0, BATCH.min(ne), &element)?;
        let mut start = 0;
        while start < ne {
            let end = (start + BATCH).min(ne);
            let next_end = (end + BATCH).min(ne);
            let values = &mut self.values;
            let rhs_ref = rhs.as_deref_mut();
            let (_, res) = rayon::join(
                || cur.scatter(&pattern, start, values, rhs_ref),
                || {
                    if end < ne {
                        next.compute(&pattern, end, next_end, &element)
                    } else {
                        Ok(())
                    }
                },
            );
            res?;
            std::mem::swap(&mut cur, &mut next);
            start = end;
        }
        Ok(())
    }
}

/// Element matrices and vectors of one batch of consecutive elements.
#[derive(Default)]
struct Batch {
    ke: Vec<f64>,
    fe: Vec<f64>,
    ke_ptr: Vec<usize>,
    fe_ptr: Vec<usize>,
}

impl Batch {
    fn compute<F>(&mut self, p: &DofPattern, start: usize, end: usize, element: &F) -> Result<()>
    where
        F: Fn(usize, &mut [f64], &mut [f64]) -> Result<()> + Sync,
    {
        self.ke_ptr.clear();
        self.fe_ptr.clear();
        self.ke_ptr.push(0);
        self.fe_ptr.push(0);
        for e in start..end {
            let nd = p.element_num_dofs(e);
            self.ke_ptr.push(self.ke_ptr.last().unwrap() + nd * nd);
            self.fe_ptr.push(self.fe_ptr.last().unwrap() + nd);
        }
        self.ke.clear();
        self.ke.resize(*self.ke_ptr.last().unwrap(), 0.0);
        self.fe.clear();
        self.fe.resize(*self.fe_ptr.last().unwrap(), 0.0);
        let mut slots: Vec<(usize, &mut [f64], &mut [f64])> = Vec::with_capacity(end - start);
        let (mut kr, mut fr) = (&mut self.ke[..], &mut self.fe[..]);
        for (i, e) in (start..end).enumerate() {
            let (kh, kt) = kr.split_at_mut(self.ke_ptr[i + 1] - self.ke_ptr[i]);
            let (fh, ft) = fr.split_at_mut(self.fe_ptr[i + 1] - self.fe_ptr[i]);
            slots.push((e, kh, fh));
            kr = kt;
            fr = ft;
        }
        let results: Vec<Result<()>> = slots
            .into_par_iter()
            .map(|(e, ke, fe)| element(e, ke, fe))
            .collect();
        results.into_iter().collect()
    }

    fn scatter(&self, p: &DofPattern, start: usize, values: &mut [f64], rhs: Option<&mut [f64]>) {
        let n = self.ke_ptr.len() - 1;
        for i in 0..n {
            let e = start + i;
            let ke = &self.ke[self.ke_ptr[i]..self.ke_ptr[i + 1]];
            p.add_element_matrix(e, ke, values);
        }
        if let Some(rhs) = rhs {
            for i in 0..n {
                let fe = &self.fe[self.fe_ptr[i]..self.fe_ptr[i + 1]];
                add_vector(p, start + i, fe, rhs);
            }
        }
    }
}

fn add_vector(p: &DofPattern, elem: usize, fe: &[f64], global: &mut [f64]) {
    assert_eq!(
        fe.len(),
        p.element_num_dofs(elem),
        "element {elem}: element vector has the wrong length"
    );
    assert_eq!(
        global.len(),
        p.num_dofs(),
        "global vector has the wrong length"
    );
    for (d, &v) in p.element_dofs(elem).zip(fe) {
        global[d] += v;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::linalg::eigen::sparse_to_dense;
    use nalgebra::DMatrix;

    /// Deterministic pseudo-random numbers in [-1, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
        fn below(&mut self, n: usize) -> usize {
            (((self.next() + 1.0) * 0.5) * n as f64) as usize % n
        }
    }

    #[test]
    fn laplacian_1d_matches_direct() {
        let n = 11;
        let h = 0.1;
        let elems: Vec<Vec<u32>> = (0..n as u32 - 1).map(|i| vec![i, i + 1]).collect();
        let mut asm = Assembler::new(Arc::new(DofPattern::new(n, 1, &elems).unwrap()));
        let ke = [1.0 / h, -1.0 / h, -1.0 / h, 1.0 / h];
        for e in 0..elems.len() {
            asm.add_element(e, &ke);
        }
        let a = sparse_to_dense(asm.matrix());
        let mut d = DMatrix::zeros(n, n);
        for i in 0..n {
            d[(i, i)] = if i == 0 || i == n - 1 {
                1.0 / h
            } else {
                2.0 / h
            };
            if i + 1 < n {
                d[(i, i + 1)] = -1.0 / h;
                d[(i + 1, i)] = -1.0 / h;
            }
        }
        assert!((a - d).abs().max() < 1e-12);
        // nnz of a tridiagonal matrix
        assert_eq!(asm.pattern().nnz(), 3 * n - 2);
    }

    /// P1 triangles on an (m+1)×(m+1) grid of the unit square.
    pub(crate) fn grid_triangles(m: usize) -> (Vec<[f64; 2]>, Vec<Vec<u32>>) {
        let h = 1.0 / m as f64;
        let mut xy = Vec::new();
        for j in 0..=m {
            for i in 0..=m {
                xy.push([i as f64 * h, j as f64 * h]);
            }
        }
        let id = |i: usize, j: usize| (j * (m + 1) + i) as u32;
        let mut tris = Vec::new();
        for j in 0..m {
            for i in 0..m {
                tris.push(vec![id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push(vec![id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (xy, tris)
    }

    /// P1 Laplacian element stiffness.
    pub(crate) fn p1_stiffness(xy: &[[f64; 2]], tri: &[u32], ke: &mut [f64]) {
        let p: Vec<[f64; 2]> = tri.iter().map(|&n| xy[n as usize]).collect();
        let area2 =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        // gradients of barycentric coordinates times 2*area
        let g: Vec<[f64; 2]> = (0..3)
            .map(|i| {
                let (a, b) = (p[(i + 1) % 3], p[(i + 2) % 3]);
                [a[1] - b[1], b[0] - a[0]]
            })
            .collect();
        for i in 0..3 {
            for j in 0..3 {
                ke[i * 3 + j] = (g[i][0] * g[j][0] + g[i][1] * g[j][1]) / (2.0 * area2);
            }
        }
    }

    #[test]
    fn laplacian_2d_p1_matches_five_point_stencil() {
        let m = 6;
        let (xy, tris) = grid_triangles(m);
        let n = xy.len();
        let mut asm = Assembler::new(Arc::new(DofPattern::new(n, 1, &tris).unwrap()));
        let mut ke = [0.0; 9];
        for (e, t) in tris.iter().enumerate() {
            p1_stiffness(&xy, t, &mut ke);
            asm.add_element(e, &ke);
        }
        let a = sparse_to_dense(asm.matrix());
        // On this mesh the P1 stiffness equals the 5-point stencil at interior nodes.
        let id = |i: usize, j: usize| j * (m + 1) + i;
        for j in 1..m {
            for i in 1..m {
                let r = id(i, j);
                let mut expect = DMatrix::<f64>::zeros(1, n);
                expect[(0, r)] = 4.0;
                for q in [id(i - 1, j), id(i + 1, j), id(i, j - 1), id(i, j + 1)] {
                    expect[(0, q)] = -1.0;
                }
                assert!((a.row(r) - expect.row(0)).abs().max() < 1e-12, "row {r}");
            }
        }
        // Symmetric, rows sum to zero (constants in the kernel).
        assert!((&a - a.transpose()).abs().max() < 1e-12);
        for r in 0..n {
            assert!(a.row(r).sum().abs() < 1e-12);
        }
    }

    /// Random elements with 6..=15 nodes, random element matrices, dpn 1..=3: the sparse
    /// assembly equals a dense reference assembly; parallel equals serial bitwise.
    #[test]
    fn random_elements_dense_reference_and_parallel() {
        let mut rng = Lcg(7);
        for dpn in 1..=3 {
            let nn = 60;
            let mut elems = Vec::new();
            for _ in 0..(3 * BATCH / 2) {
                let k = 6 + rng.below(10);
                let mut nodes: Vec<u32> = Vec::new();
                while nodes.len() < k {
                    let c = rng.below(nn) as u32;
                    if !nodes.contains(&c) {
                        nodes.push(c);
                    }
                }
                elems.push(nodes);
            }
            let pat = Arc::new(DofPattern::new(nn, dpn, &elems).unwrap());
            let elem_mat = |e: usize, ke: &mut [f64]| {
                let mut r = Lcg(1000 + e as u64);
                ke.iter_mut().for_each(|v| *v = r.next());
            };
            let mut serial = Assembler::new(Arc::clone(&pat));
            serial.assemble(elem_mat);
            let mut dense = DMatrix::<f64>::zeros(nn * dpn, nn * dpn);
            for e in 0..elems.len() {
                let dofs: Vec<usize> = pat.element_dofs(e).collect();
                let nd = dofs.len();
                let mut ke = vec![0.0; nd * nd];
                elem_mat(e, &mut ke);
                for r in 0..nd {
                    for c in 0..nd {
                        dense[(dofs[r], dofs[c])] += ke[r * nd + c];
                    }
                }
            }
            let diff = (sparse_to_dense(serial.matrix()) - &dense).abs().max();
            assert!(diff < 1e-12, "dpn {dpn}: diff {diff}");

            let mut par = Assembler::new(Arc::clone(&pat));
            par.assemble_par(elem_mat);
            assert_eq!(
                par.values(),
                serial.values(),
                "dpn {dpn}: parallel != serial"
            );

            // Vector assembly through the fallible variant.
            let mut rhs = vec![0.0; nn * dpn];
            let mut par2 = Assembler::new(Arc::clone(&pat));
            par2.try_assemble_par(
                |e, ke, fe| {
                    elem_mat(e, ke);
                    fe.iter_mut().for_each(|v| *v = 1.0);
                    Ok(())
                },
                Some(&mut rhs),
            )
            .unwrap();
            assert_eq!(par2.values(), serial.values());
            let mut rhs_ref = vec![0.0; nn * dpn];
            for e in 0..elems.len() {
                let fe = vec![1.0; pat.element_num_dofs(e)];
                serial.add_element_vector(e, &fe, &mut rhs_ref);
            }
            assert_eq!(rhs, rhs_ref);
        }
    }

    #[test]
    fn parallel_assembly_reports_first_failing_element() {
        let elems: Vec<Vec<u32>> = (0..1000u32).map(|i| vec![i, i + 1]).collect();
        let pat = Arc::new(DofPattern::new(1001, 1, &elems).unwrap());
        let mut asm = Assembler::new(pat);
        let err = asm
            .try_assemble_par(
                |e, _ke, _fe| {
                    if e == 700 || e == 900 {
                        Err(Error::Linalg(format!("element {e} failed")))
                    } else {
                        Ok(())
                    }
                },
                None,
            )
            .unwrap_err();
        assert!(err.to_string().contains("element 700"), "{err}");
        assert!(asm.add_entry(0, 5, 1.0).is_err());
        assert!(asm.add_entry(5, 4, 1.0).is_ok());
    }
}
