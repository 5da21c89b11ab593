//! Exact elimination of linear constraints `C u = g` by a null-space basis.
//!
//! Every solution of `C u = g` is written `u = T ũ + u_p`, where the columns of `T` span the
//! null space of `C` and `u_p` is a particular solution. For an SPD stiffness `K` the reduced
//! system `Tᵀ K T ũ = Tᵀ (f − K u_p)` is SPD again (`T` has full column rank).
//!
//! Construction: constraint rows are grouped into connected components (rows sharing DOFs).
//! For a component with DOF set `S`, the dense row-normalized matrix `C_S` is decomposed by a
//! singular value decomposition: its numerical rank (relative tolerance [`RANK_TOL`]) gives
//! the number of independent rows, the minimum-norm least-squares solution gives the
//! particular solution on `S`, and the right singular vectors of the zero singular values give
//! an orthonormal basis `Z_S` (`|S| × (|S| − rank)`). DOFs in no constraint map to themselves.
//! Redundant rows are accepted and reported; rows the least-squares solution cannot satisfy
//! (residual above [`CONSISTENCY_TOL`] times the row scale) are an error naming the rows.
//!
//! `Z_S` is generally dense, so each component contributes a dense `(|S| − rank)²` block to
//! `Tᵀ K T`; [`EliminationStats::dense_block_entries`] and [`FillStats`] report that fill.
//! The cost per component is one dense SVD of size `max(rows, |S|) × |S|`.

use super::sparse_matvec;
use crate::{Error, Result};
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// One constraint row `Σ c · u[dof] = g`, given as `(vec![(dof, c), ...], g)`. Repeated DOFs in
/// a row are summed.
pub type ConstraintRow = (Vec<(usize, f64)>, f64);

/// Relative singular-value tolerance of the rank decision (rows are normalized to unit length).
pub const RANK_TOL: f64 = 1e-10;
/// Relative residual above which a constraint row counts as inconsistent.
pub const CONSISTENCY_TOL: f64 = 1e-9;
/// Entries of the (orthonormal) null-space basis vectors below this are dropped from `T`.
const DROP_TOL: f64 = 1e-15;
/// Columns per parallel block of the triple product.
const PRODUCT_BLOCK: usize = 256;

/// Static statistics of a [`ConstraintElimination`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EliminationStats {
    /// Number of DOFs of the full system.
    pub num_dofs: usize,
    /// Number of constraint rows given.
    pub num_rows: usize,
    /// Rank of `C` (number of independent rows).
    pub rank: usize,
    /// `num_rows − rank`: rows that are linear combinations of others (including zero rows).
    pub num_redundant: usize,
    /// Number of connected constraint components.
    pub num_components: usize,
    /// Largest DOF set of a component.
    pub largest_component_dofs: usize,
    /// DOFs appearing in at least one constraint.
    pub num_constrained_dofs: usize,
    /// Columns of `T` (size of the reduced system).
    pub num_reduced: usize,
    /// Stored entries of `T`.
    pub t_nnz: usize,
    /// `Σ (|S| − rank_S)²` over components: the dense blocks the null-space bases create.
    pub dense_block_entries: usize,
}

/// Fill of one reduction `K ↦ Tᵀ K T`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FillStats {
    /// Stored entries of `K`.
    pub nnz_before: usize,
    /// Stored entries of `Tᵀ K T`.
    pub nnz_after: usize,
    /// Dimension of `K`.
    pub dim_before: usize,
    /// Dimension of `Tᵀ K T`.
    pub dim_after: usize,
}

/// The map `u = T ũ + u_p` parametrizing all solutions of `C u = g`.
#[derive(Debug, Clone)]
pub struct ConstraintElimination {
    n: usize,
    /// `n × num_reduced`.
    t: SparseColMat<usize, f64>,
    /// `Tᵀ` in CSC form (row access to `T`).
    tt: SparseColMat<usize, f64>,
    u_p: Vec<f64>,
    /// Cleaned rows (duplicates merged, zeros dropped) for violation checks.
    rows: Vec<ConstraintRow>,
    /// Reduced index of each free (unconstrained) DOF, `usize::MAX` for constrained ones.
    free_index: Vec<usize>,
    stats: EliminationStats,
    /// Empty rows with g = 0, and the (rows, DOFs) of the components with redundant rows: enough
    /// for [`ConstraintElimination::redundant_rows`] to name them on demand (the scan costs
    /// |rows| · rank · |DOFs|, more than the SVD, and only reports need it).
    empty_rows: Vec<usize>,
    deferred: Vec<(Vec<usize>, Vec<usize>)>,
}

struct Component {
    dofs: Vec<usize>,
    rank: usize,
    /// `|S| × (|S| − rank)`, orthonormal columns.
    null: DMatrix<f64>,
    /// Particular solution on `dofs`.
    u_s: Vec<f64>,
    inconsistent: Vec<(usize, f64)>,
}

impl ConstraintElimination {
    /// Eliminates the constraint `rows` on a system of `num_dofs` DOFs.
    pub fn new(num_dofs: usize, rows: &[ConstraintRow]) -> Result<Self> {
        let n = num_dofs;
        let cleaned = clean_rows(n, rows)?;

        // Empty rows: redundant if g == 0, inconsistent otherwise.
        let mut inconsistent: Vec<(usize, f64)> = Vec::new();
        let mut redundant_rows = Vec::new();
        for (i, (c, g)) in cleaned.iter().enumerate() {
            if c.is_empty() {
                if *g != 0.0 {
                    inconsistent.push((i, g.abs()));
                } else {
                    redundant_rows.push(i);
                }
            }
        }

        // Connected components of rows sharing DOFs (union-find on DOFs).
        let mut parent: Vec<usize> = (0..n).collect();
        for (c, _) in &cleaned {
            if let Some(&(d0, _)) = c.first() {
                for &(d, _) in &c[1..] {
                    union(&mut parent, d0, d);
                }
            }
        }
        let mut comp_of_root = vec![usize::MAX; n];
        let mut comp_rows: Vec<Vec<usize>> = Vec::new();
        for (i, (c, _)) in cleaned.iter().enumerate() {
            if let Some(&(d0, _)) = c.first() {
                let r = find(&mut parent, d0);
                if comp_of_root[r] == usize::MAX {
                    comp_of_root[r] = comp_rows.len();
                    comp_rows.push(Vec::new());
                }
                comp_rows[comp_of_root[r]].push(i);
            }
        }
        let mut comp_dofs: Vec<Vec<usize>> = vec![Vec::new(); comp_rows.len()];
        let mut dof_comp = vec![usize::MAX; n];
        for (ci, rs) in comp_rows.iter().enumerate() {
            for &i in rs {
                for &(d, _) in &cleaned[i].0 {
                    if dof_comp[d] == usize::MAX {
                        dof_comp[d] = ci;
                        comp_dofs[ci].push(d);
                    }
                }
            }
            comp_dofs[ci].sort_unstable();
        }

        // Dense rank-revealing decomposition per component.
        let comps: Vec<Result<Component>> = comp_rows
            .par_iter()
            .zip(comp_dofs.into_par_iter())
            .map(|(rs, dofs)| component(&cleaned, rs, dofs))
            .collect();
        let mut comps_ok = Vec::with_capacity(comps.len());
        let mut deferred = Vec::new();
        for (c, rs) in comps.into_iter().zip(&comp_rows) {
            let c = c?;
            inconsistent.extend_from_slice(&c.inconsistent);
            if rs.len() > c.rank {
                deferred.push((rs.clone(), c.dofs.clone()));
            }
            comps_ok.push(c);
        }
        let comps = comps_ok;

        if !inconsistent.is_empty() {
            inconsistent.sort_by_key(|&(i, _)| i);
            let worst = inconsistent.iter().map(|&(_, r)| r).fold(0.0, f64::max);
            let listed: Vec<String> = inconsistent
                .iter()
                .take(20)
                .map(|(i, _)| i.to_string())
                .collect();
            let more = if inconsistent.len() > 20 {
                format!(" and {} more", inconsistent.len() - 20)
            } else {
                String::new()
            };
            return Err(Error::Linalg(format!(
                "inconsistent linear constraints: rows [{}]{more} cannot be satisfied together \
                 (largest residual of the least-squares solution {worst:e}, tolerance \
                 {CONSISTENCY_TOL:e} relative to the row scale)",
                listed.join(", ")
            )));
        }

        // Reduced numbering: walk the DOFs; a free DOF gets one column, the smallest DOF of a
        // component gets the component's null-space columns.
        let mut col_ptr = vec![0usize];
        let mut row_idx = Vec::new();
        let mut vals = Vec::new();
        let mut free_index = vec![usize::MAX; n];
        let mut u_p = vec![0.0; n];
        let mut dense_block_entries = 0;
        for d in 0..n {
            let ci = dof_comp[d];
            if ci == usize::MAX {
                free_index[d] = col_ptr.len() - 1;
                row_idx.push(d);
                vals.push(1.0);
                col_ptr.push(row_idx.len());
            } else if comps[ci].dofs[0] == d {
                let c = &comps[ci];
                let nullity = c.null.ncols();
                dense_block_entries += nullity * nullity;
                for k in 0..nullity {
                    for (s, &dof) in c.dofs.iter().enumerate() {
                        let z = c.null[(s, k)];
                        if z.abs() > DROP_TOL {
                            row_idx.push(dof);
                            vals.push(z);
                        }
                    }
                    col_ptr.push(row_idx.len());
                }
                for (s, &dof) in c.dofs.iter().enumerate() {
                    u_p[dof] = c.u_s[s];
                }
            }
        }
        let nr = col_ptr.len() - 1;
        let t_nnz = row_idx.len();
        let t = SparseColMat::new(
            SymbolicSparseColMat::new_checked(n, nr, col_ptr, None, row_idx),
            vals,
        );
        let tt = transpose(t.as_ref());

        let rank: usize = comps.iter().map(|c| c.rank).sum();
        let stats = EliminationStats {
            num_dofs: n,
            num_rows: rows.len(),
            rank,
            num_redundant: rows.len() - rank,
            num_components: comps.len(),
            largest_component_dofs: comps.iter().map(|c| c.dofs.len()).max().unwrap_or(0),
            num_constrained_dofs: comps.iter().map(|c| c.dofs.len()).sum(),
            num_reduced: nr,
            t_nnz,
            dense_block_entries,
        };
        Ok(Self {
            n,
            t,
            tt,
            u_p,
            rows: cleaned,
            free_index,
            stats,
            empty_rows: redundant_rows,
            deferred,
        })
    }

    /// Rows that depend on earlier rows of their component (greedy Gram–Schmidt in row order),
    /// and empty rows with g = 0; normally `num_redundant` entries, sorted. Computed on each call.
    pub fn redundant_rows(&self) -> Vec<usize> {
        let mut out = self.empty_rows.clone();
        for (rs, dofs) in &self.deferred {
            let (c, _) = normalized_rows(&self.rows, rs, dofs, rs.len());
            let mut basis: Vec<DVector<f64>> = Vec::new();
            for (li, &ri) in rs.iter().enumerate() {
                let mut w = c.row(li).transpose();
                for _ in 0..2 {
                    for q in &basis {
                        let d = q.dot(&w);
                        w.axpy(-d, q, 1.0);
                    }
                }
                let nw = w.norm();
                if nw <= RANK_TOL {
                    out.push(ri);
                } else {
                    basis.push(w / nw);
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// DOFs of the full system.
    pub fn num_dofs(&self) -> usize {
        self.n
    }

    /// Size of the reduced system (columns of `T`).
    pub fn num_reduced(&self) -> usize {
        self.stats.num_reduced
    }

    /// Number of constraint rows.
    pub fn num_rows(&self) -> usize {
        self.stats.num_rows
    }

    /// Rank of the constraint matrix.
    pub fn rank(&self) -> usize {
        self.stats.rank
    }

    /// Number of redundant rows (`num_rows − rank`).
    pub fn num_redundant(&self) -> usize {
        self.stats.num_redundant
    }

    /// All statistics.
    pub fn stats(&self) -> &EliminationStats {
        &self.stats
    }

    /// The basis `T` (`num_dofs × num_reduced`, orthonormal columns).
    pub fn t(&self) -> SparseColMatRef<'_, usize, f64> {
        self.t.as_ref()
    }

    /// The particular solution `u_p` (minimum norm on each component, zero on free DOFs).
    pub fn particular(&self) -> &[f64] {
        &self.u_p
    }

    /// Reduced index of an unconstrained DOF (`None` if the DOF is in a constraint).
    pub fn free_dof_index(&self, dof: usize) -> Option<usize> {
        self.free_index
            .get(dof)
            .copied()
            .filter(|&i| i != usize::MAX)
    }

    /// `(Tᵀ K T, Tᵀ (f − K u_p))`.
    pub fn reduce(
        &self,
        k: SparseColMatRef<'_, usize, f64>,
        f: &[f64],
    ) -> Result<(SparseColMat<usize, f64>, Vec<f64>)> {
        let (a, b, _) = self.reduce_with_stats(k, f)?;
        Ok((a, b))
    }

    /// As [`ConstraintElimination::reduce`], plus the fill statistics.
    ///
    /// The pattern of `Tᵀ K T` depends only on the patterns of `K` and `T` (no numerical
    /// cancellation is dropped), so repeated reductions of matrices with one pattern give one
    /// reduced pattern and an [`super::SpdSolver`] analysis can be reused. For symmetric `K`
    /// the result is symmetric up to rounding.
    pub fn reduce_with_stats(
        &self,
        k: SparseColMatRef<'_, usize, f64>,
        f: &[f64],
    ) -> Result<(SparseColMat<usize, f64>, Vec<f64>, FillStats)> {
        if f.len() != self.n {
            return Err(Error::Linalg(format!(
                "ConstraintElimination::reduce: f has length {}, expected {}",
                f.len(),
                self.n
            )));
        }
        let a = self.reduce_matrix(k)?;
        let mut ku = vec![0.0; self.n];
        sparse_matvec(k, &self.u_p, &mut ku);
        let r: Vec<f64> = f.iter().zip(&ku).map(|(a, b)| a - b).collect();
        let b = self.reduce_vector(&r);
        let stats = FillStats {
            nnz_before: k.symbolic().compute_nnz(),
            nnz_after: a.symbolic().compute_nnz(),
            dim_before: self.n,
            dim_after: self.num_reduced(),
        };
        Ok((a, b, stats))
    }

    /// `Tᵀ K T` (e.g. for a mass matrix, where `u_p` plays no role).
    pub fn reduce_matrix(
        &self,
        k: SparseColMatRef<'_, usize, f64>,
    ) -> Result<SparseColMat<usize, f64>> {
        if k.nrows() != self.n || k.ncols() != self.n {
            return Err(Error::Linalg(format!(
                "ConstraintElimination::reduce: K is {}x{}, expected {n}x{n}",
                k.nrows(),
                k.ncols(),
                n = self.n
            )));
        }
        Ok(triple_product(self.t.as_ref(), self.tt.as_ref(), k))
    }

    /// `Tᵀ f`.
    pub fn reduce_vector(&self, f: &[f64]) -> Vec<f64> {
        assert_eq!(f.len(), self.n, "reduce_vector: wrong length");
        (0..self.num_reduced())
            .map(|j| {
                let rows = self.t.symbolic().row_idx_of_col_raw(j);
                rows.iter()
                    .zip(self.t.val_of_col(j))
                    .map(|(&i, &t)| t * f[i])
                    .sum()
            })
            .collect()
    }

    /// `u = T ũ + u_p`.
    pub fn expand(&self, u_reduced: &[f64]) -> Vec<f64> {
        let mut u = self.expand_homogeneous(u_reduced);
        u.iter_mut().zip(&self.u_p).for_each(|(a, b)| *a += b);
        u
    }

    /// `T ũ` (velocities, accelerations, increments: no particular part).
    pub fn expand_homogeneous(&self, u_reduced: &[f64]) -> Vec<f64> {
        let mut u = vec![0.0; self.n];
        sparse_matvec(self.t.as_ref(), u_reduced, &mut u);
        u
    }

    /// `max_i |C_i u − g_i|`.
    pub fn max_violation(&self, u: &[f64]) -> f64 {
        constraint_violation(&self.rows, u)
    }
}

/// `max_i |C_i u − g_i|` for constraint rows (DOFs must be in range of `u`).
pub fn constraint_violation(rows: &[ConstraintRow], u: &[f64]) -> f64 {
    rows.iter()
        .map(|(c, g)| (c.iter().map(|&(d, v)| v * u[d]).sum::<f64>() - g).abs())
        .fold(0.0, f64::max)
}

/// The symmetric saddle-point system `[K Cᵀ; C 0] [u; λ] = [f; g]` (dimension `n + rows`).
/// Redundant rows make it singular; use [`ConstraintElimination`] for those.
pub fn kkt(
    k: SparseColMatRef<'_, usize, f64>,
    f: &[f64],
    rows: &[ConstraintRow],
) -> Result<(SparseColMat<usize, f64>, Vec<f64>)> {
    let n = k.nrows();
    if k.ncols() != n || f.len() != n {
        return Err(Error::Linalg(format!(
            "kkt: K is {}x{} and f has length {}; need a square K matching f",
            k.nrows(),
            k.ncols(),
            f.len()
        )));
    }
    let rows = clean_rows(n, rows)?;
    if let Some(i) = rows.iter().position(|(c, _)| c.is_empty()) {
        return Err(Error::Linalg(format!(
            "kkt: constraint row {i} has no nonzero coefficient"
        )));
    }
    let m = rows.len();
    // Constraint entries per DOF (column of Cᵀ's transpose), in row order.
    let mut per_dof: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (i, (c, _)) in rows.iter().enumerate() {
        for &(d, v) in c {
            per_dof[d].push((n + i, v));
        }
    }
    let mut col_ptr = vec![0usize];
    let mut row_idx = Vec::new();
    let mut vals = Vec::new();
    let mut col: Vec<(usize, f64)> = Vec::new();
    for (j, extra) in per_dof.iter().enumerate() {
        col.clear();
        let r = k.symbolic().row_idx_of_col_raw(j);
        col.extend(r.iter().copied().zip(k.val_of_col(j).iter().copied()));
        col.sort_by_key(|&(i, _)| i);
        col.extend_from_slice(extra);
        for &(i, v) in &col {
            row_idx.push(i);
            vals.push(v);
        }
        col_ptr.push(row_idx.len());
    }
    for (c, _) in &rows {
        for &(d, v) in c {
            row_idx.push(d);
            vals.push(v);
        }
        col_ptr.push(row_idx.len());
    }
    let mat = SparseColMat::new(
        SymbolicSparseColMat::new_checked(n + m, n + m, col_ptr, None, row_idx),
        vals,
    );
    let mut rhs = f.to_vec();
    rhs.extend(rows.iter().map(|(_, g)| *g));
    Ok((mat, rhs))
}

/// Validates rows, merges repeated DOFs (sorted by DOF) and drops zero coefficients.
fn clean_rows(n: usize, rows: &[ConstraintRow]) -> Result<Vec<ConstraintRow>> {
    rows.iter()
        .enumerate()
        .map(|(i, (c, g))| {
            if !g.is_finite() {
                return Err(Error::Linalg(format!(
                    "constraint row {i}: right-hand side {g} is not finite"
                )));
            }
            let mut c = c.clone();
            for &(d, v) in &c {
                if d >= n {
                    return Err(Error::Linalg(format!(
                        "constraint row {i}: DOF {d} out of range (system has {n} DOFs)"
                    )));
                }
                if !v.is_finite() {
                    return Err(Error::Linalg(format!(
                        "constraint row {i}: coefficient {v} of DOF {d} is not finite"
                    )));
                }
            }
            c.sort_by_key(|&(d, _)| d);
            let mut merged: Vec<(usize, f64)> = Vec::with_capacity(c.len());
            for (d, v) in c {
                match merged.last_mut() {
                    Some(last) if last.0 == d => last.1 += v,
                    _ => merged.push((d, v)),
                }
            }
            merged.retain(|&(_, v)| v != 0.0);
            Ok((merged, *g))
        })
        .collect()
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // Smaller index as root keeps the structure deterministic.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi] = lo;
    }
}

/// Rank, particular solution, null-space basis and consistency of one component.
fn component(rows: &[ConstraintRow], comp_rows: &[usize], dofs: Vec<usize>) -> Result<Component> {
    let m = comp_rows.len();
    let ns = dofs.len();
    let local = |d: usize| dofs.binary_search(&d).expect("component DOF");
    let (c, g) = normalized_rows(rows, comp_rows, &dofs, m);
    // Homogeneous rows (symmetry, clamping) need no particular solution, so no U: it is most of
    // the cost of a tall component, and V and σ do not depend on it.
    let homogeneous = g.iter().all(|&x| x == 0.0);
    let svd = dense_svd(&c, !homogeneous).ok_or_else(|| {
        Error::Linalg(format!(
            "constraint elimination: SVD did not converge for the component of rows starting at {}",
            comp_rows[0]
        ))
    })?;
    // σ (non-increasing, min(m, ns) of them; the missing ones are zero), the full V (ns × ns).
    let (sigma, v) = (&svd.s, &svd.v);
    let smax = sigma.first().copied().unwrap_or(0.0);
    let tol = RANK_TOL * smax;
    let rank = sigma.iter().take_while(|&&x| x > tol).count();
    let mut u_s = DVector::<f64>::zeros(ns);
    if let Some(u) = &svd.u {
        for i in 0..rank {
            let coef: f64 = (0..m).map(|r| u[(r, i)] * g[r]).sum::<f64>() / sigma[i];
            for k in 0..ns {
                u_s[k] += v[(k, i)] * coef;
            }
        }
    }
    let mut null = DMatrix::<f64>::zeros(ns, ns - rank);
    for (k, i) in (rank..ns).enumerate() {
        for r in 0..ns {
            null[(r, k)] = v[(r, i)];
        }
    }

    // Consistency on the original rows.
    let umax = u_s.amax();
    let mut inconsistent = Vec::new();
    for &ri in comp_rows {
        let (coef, gi) = &rows[ri];
        let cu: f64 = coef.iter().map(|&(d, v)| v * u_s[local(d)]).sum();
        let l1: f64 = coef.iter().map(|(_, v)| v.abs()).sum();
        let scale = gi.abs().max(l1 * umax);
        let r = (cu - gi).abs();
        if r > CONSISTENCY_TOL * scale {
            inconsistent.push((ri, r));
        }
    }

    Ok(Component {
        dofs,
        rank,
        null,
        u_s: u_s.iter().copied().collect(),
        inconsistent,
    })
}

/// σ, V and (if asked) the thin U of a dense matrix, by faer's SVD (blocked, several times faster
/// than nalgebra's on the components of a long clamped or symmetric edge).
struct DenseSvd {
    /// Singular values, non-increasing, min(rows, cols) of them.
    s: Vec<f64>,
    /// cols × cols: right singular vectors as columns, beyond min(rows, cols) a basis of the rest.
    v: faer::Mat<f64>,
    u: Option<faer::Mat<f64>>,
}

fn dense_svd(c: &DMatrix<f64>, want_u: bool) -> Option<DenseSvd> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::svd::{self, ComputeSvdVectors};
    let (m, n) = c.shape();
    let a = faer::MatRef::from_column_major_slice(c.as_slice(), m, n);
    let k = m.min(n);
    let mut s = faer::diag::Diag::<f64>::zeros(k);
    let mut v = faer::Mat::<f64>::zeros(n, n);
    let mut u = want_u.then(|| faer::Mat::<f64>::zeros(m, k));
    let cu = if want_u {
        ComputeSvdVectors::Thin
    } else {
        ComputeSvdVectors::No
    };
    let par = faer::Par::Seq;
    let req = svd::svd_scratch::<f64>(m, n, cu, ComputeSvdVectors::Full, par, Default::default());
    let mut buf = MemBuffer::new(req);
    svd::svd(
        a,
        s.as_mut(),
        u.as_mut().map(|u| u.as_mut()),
        Some(v.as_mut()),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    Some(DenseSvd {
        s: (0..k).map(|i| s[i]).collect(),
        v,
        u,
    })
}

/// The component's rows divided by their norms (`nrows` ≥ |rows| rows, zero-padded) on the
/// local numbering of `dofs`, and the right-hand side scaled alike.
fn normalized_rows(
    rows: &[ConstraintRow],
    comp_rows: &[usize],
    dofs: &[usize],
    nrows: usize,
) -> (DMatrix<f64>, DVector<f64>) {
    let local = |d: usize| dofs.binary_search(&d).expect("component DOF");
    let mut c = DMatrix::<f64>::zeros(nrows, dofs.len());
    let mut g = DVector::<f64>::zeros(nrows);
    for (li, &ri) in comp_rows.iter().enumerate() {
        let (coef, gi) = &rows[ri];
        let amax = coef.iter().map(|(_, v)| v.abs()).fold(0.0, f64::max);
        let norm = amax
            * coef
                .iter()
                .map(|(_, v)| (v / amax).powi(2))
                .sum::<f64>()
                .sqrt();
        for &(d, v) in coef {
            c[(li, local(d))] = v / norm;
        }
        g[li] = gi / norm;
    }
    (c, g)
}

/// CSC transpose.
fn transpose(a: SparseColMatRef<'_, usize, f64>) -> SparseColMat<usize, f64> {
    let (m, n) = (a.nrows(), a.ncols());
    let mut cnt = vec![0usize; m + 1];
    for j in 0..n {
        for &i in a.symbolic().row_idx_of_col_raw(j) {
            cnt[i + 1] += 1;
        }
    }
    for i in 0..m {
        cnt[i + 1] += cnt[i];
    }
    let nnz = cnt[m];
    let mut row_idx = vec![0usize; nnz];
    let mut vals = vec![0.0; nnz];
    let mut fill = cnt.clone();
    for j in 0..n {
        let rows = a.symbolic().row_idx_of_col_raw(j);
        for (&i, &v) in rows.iter().zip(a.val_of_col(j)) {
            row_idx[fill[i]] = j;
            vals[fill[i]] = v;
            fill[i] += 1;
        }
    }
    SparseColMat::new(
        SymbolicSparseColMat::new_checked(n, m, cnt, None, row_idx),
        vals,
    )
}

/// Scratch of the triple product.
struct ProductScratch {
    w: Vec<f64>,
    w_mark: Vec<usize>,
    w_list: Vec<usize>,
    acc: Vec<f64>,
    acc_mark: Vec<usize>,
    acc_list: Vec<usize>,
}

/// `Tᵀ K T` column by column (Gustavson), parallel over fixed column blocks; the result is
/// independent of the thread count and has sorted row indices.
fn triple_product(
    t: SparseColMatRef<'_, usize, f64>,
    tt: SparseColMatRef<'_, usize, f64>,
    k: SparseColMatRef<'_, usize, f64>,
) -> SparseColMat<usize, f64> {
    let n = t.nrows();
    let nr = t.ncols();
    let nblocks = nr.div_ceil(PRODUCT_BLOCK);
    type Block = (Vec<usize>, Vec<usize>, Vec<f64>);
    let blocks: Vec<Block> = (0..nblocks)
        .into_par_iter()
        .map_init(
            || ProductScratch {
                w: vec![0.0; n],
                w_mark: vec![usize::MAX; n],
                w_list: Vec::new(),
                acc: vec![0.0; nr],
                acc_mark: vec![usize::MAX; nr],
                acc_list: Vec::new(),
            },
            |s, b| {
                let (j0, j1) = (b * PRODUCT_BLOCK, ((b + 1) * PRODUCT_BLOCK).min(nr));
                let mut counts = Vec::with_capacity(j1 - j0);
                let mut rows = Vec::new();
                let mut vals = Vec::new();
                for j in j0..j1 {
                    // w = K T[:, j]
                    s.w_list.clear();
                    let tr = t.symbolic().row_idx_of_col_raw(j);
                    for (&r, &trj) in tr.iter().zip(t.val_of_col(j)) {
                        let kr = k.symbolic().row_idx_of_col_raw(r);
                        for (&i, &kir) in kr.iter().zip(k.val_of_col(r)) {
                            if s.w_mark[i] != j {
                                s.w_mark[i] = j;
                                s.w[i] = 0.0;
                                s.w_list.push(i);
                            }
                            s.w[i] += kir * trj;
                        }
                    }
                    // acc = Tᵀ w
                    s.acc_list.clear();
                    for &i in &s.w_list {
                        let wi = s.w[i];
                        let ti = tt.symbolic().row_idx_of_col_raw(i);
                        for (&jj, &tij) in ti.iter().zip(tt.val_of_col(i)) {
                            if s.acc_mark[jj] != j {
                                s.acc_mark[jj] = j;
                                s.acc[jj] = 0.0;
                                s.acc_list.push(jj);
                            }
                            s.acc[jj] += tij * wi;
                        }
                    }
                    s.acc_list.sort_unstable();
                    counts.push(s.acc_list.len());
                    for &jj in &s.acc_list {
                        rows.push(jj);
                        vals.push(s.acc[jj]);
                    }
                }
                (counts, rows, vals)
            },
        )
        .collect();
    let total: usize = blocks.iter().map(|b| b.1.len()).sum();
    let mut col_ptr = Vec::with_capacity(nr + 1);
    col_ptr.push(0usize);
    let mut row_idx = Vec::with_capacity(total);
    let mut vals = Vec::with_capacity(total);
    for (counts, r, v) in blocks {
        for c in counts {
            col_ptr.push(col_ptr.last().unwrap() + c);
        }
        row_idx.extend(r);
        vals.extend(v);
    }
    SparseColMat::new(
        SymbolicSparseColMat::new_checked(nr, nr, col_ptr, None, row_idx),
        vals,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::assembly::Assembler;
    use crate::linalg::eigen::sparse_to_dense;
    use crate::linalg::pattern::DofPattern;
    use crate::linalg::solve::{SpdSolver, solve_lu};
    use faer::sparse::Triplet;
    use std::sync::Arc;

    fn dense_to_sparse(a: &DMatrix<f64>) -> SparseColMat<usize, f64> {
        let mut t = Vec::new();
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                if a[(i, j)] != 0.0 {
                    t.push(Triplet::new(i, j, a[(i, j)]));
                }
            }
        }
        SparseColMat::try_new_from_triplets(a.nrows(), a.ncols(), &t).unwrap()
    }

    /// A banded SPD matrix and a load vector.
    fn small_system(n: usize) -> (SparseColMat<usize, f64>, Vec<f64>) {
        let mut a = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            a[(i, i)] = 4.0 + 0.1 * i as f64;
            for (off, v) in [(1, -1.0), (2, 0.3)] {
                if i + off < n {
                    a[(i, i + off)] = v;
                    a[(i + off, i)] = v;
                }
            }
        }
        let f = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        (dense_to_sparse(&a), f)
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    fn solve_eliminated(
        k: &SparseColMat<usize, f64>,
        f: &[f64],
        rows: &[ConstraintRow],
    ) -> Result<(Vec<f64>, ConstraintElimination)> {
        let el = ConstraintElimination::new(k.nrows(), rows)?;
        let (kr, fr) = el.reduce(k.as_ref(), f)?;
        let solver = SpdSolver::from_matrix(kr.as_ref())?;
        let ur = solver.solve(&fr)?;
        Ok((el.expand(&ur), el))
    }

    fn solve_kkt(k: &SparseColMat<usize, f64>, f: &[f64], rows: &[ConstraintRow]) -> Vec<f64> {
        let (a, mut b) = kkt(k.as_ref(), f, rows).unwrap();
        solve_lu(a.as_ref(), &mut b).unwrap();
        b.truncate(k.nrows());
        b
    }

    fn independent_rows() -> Vec<ConstraintRow> {
        vec![
            (vec![(0, 1.0), (1, 1.0)], 1.0),
            (vec![(2, 1.0), (3, -2.0), (4, 1.0)], 0.5),
            (vec![(5, 1.0)], -1.0),
            (vec![(6, 1.0), (7, -1.0)], 0.2),
            (vec![(1, 1.0), (6, 1.0), (1, 0.5)], 0.3), // repeated DOF 1: coefficient 1.5
            (vec![(9, 2.0), (10, 1.0), (11, 1.0)], 0.0),
        ]
    }

    #[test]
    fn independent_constraints_match_kkt() {
        let (k, f) = small_system(14);
        let rows = independent_rows();
        let (u, el) = solve_eliminated(&k, &f, &rows).unwrap();
        let u_kkt = solve_kkt(&k, &f, &rows);
        assert!(max_diff(&u, &u_kkt) < 1e-10, "{}", max_diff(&u, &u_kkt));
        assert!(el.max_violation(&u) < 1e-12);
        assert!(constraint_violation(&rows, &u) < 1e-12);
        let s = el.stats();
        assert_eq!(s.rank, 6);
        assert_eq!(s.num_redundant, 0);
        assert!(el.redundant_rows().is_empty());
        assert_eq!(s.num_components, 4); // {0,1,6,7}, {2,3,4}, {5}, {9,10,11}
        assert_eq!(s.largest_component_dofs, 4);
        assert_eq!(el.num_reduced(), 14 - 6);
        // Free DOFs map to themselves; T has orthonormal columns.
        assert!(el.free_dof_index(8).is_some() && el.free_dof_index(5).is_none());
        let t = sparse_to_dense(el.t());
        let gram = t.transpose() * &t - DMatrix::identity(el.num_reduced(), el.num_reduced());
        assert!(gram.amax() < 1e-12);
        let (_, _, fill) = el.reduce_with_stats(k.as_ref(), &f).unwrap();
        assert_eq!(fill.dim_after, 8);
        assert!(fill.nnz_after <= fill.nnz_before);
    }

    #[test]
    fn redundant_rows_are_accepted_and_reported() {
        let (k, f) = small_system(14);
        let mut rows = independent_rows();
        rows.push(rows[1].clone()); // row 6: duplicate of row 1
        rows.push((vec![(0, 3.0), (1, 3.0)], 3.0)); // row 7: 3 × row 0
        rows.push((vec![], 0.0)); // row 8: empty, trivially satisfied
        let (u, el) = solve_eliminated(&k, &f, &rows).unwrap();
        let u_ref = solve_kkt(&k, &f, &independent_rows());
        assert!(max_diff(&u, &u_ref) < 1e-10, "{}", max_diff(&u, &u_ref));
        assert!(el.max_violation(&u) < 1e-12);
        let s = el.stats();
        assert_eq!(s.num_rows, 9);
        assert_eq!(s.rank, 6);
        assert_eq!(s.num_redundant, 3);
        assert_eq!(el.redundant_rows(), vec![6, 7, 8]);
    }

    /// Homogeneous components skip U in the SVD; the null-space basis must be bitwise the one
    /// of the same rows with a (consistent) nonzero right-hand side, which computes U.
    #[test]
    fn homogeneous_rows_give_the_same_basis_as_inhomogeneous_ones() {
        let coefs: Vec<Vec<(usize, f64)>> = vec![
            vec![(0, 1.0), (1, 2.0), (4, -0.5)],
            vec![(1, 1.0), (2, -1.0)],
            vec![(0, 2.0), (1, 4.0), (4, -1.0)], // 2 × row 0
            vec![(2, 0.3), (4, 1.0), (5, 0.7)],
        ];
        let g = [1.0, -0.5, 2.0, 0.25];
        let hom: Vec<ConstraintRow> = coefs.iter().map(|c| (c.clone(), 0.0)).collect();
        let inh: Vec<ConstraintRow> = coefs.iter().cloned().zip(g).collect();
        let (a, b) = (
            ConstraintElimination::new(8, &hom).unwrap(),
            ConstraintElimination::new(8, &inh).unwrap(),
        );
        let (ta, tb) = (a.t(), b.t());
        assert_eq!(ta.symbolic().col_ptr(), tb.symbolic().col_ptr());
        assert_eq!(ta.symbolic().row_idx(), tb.symbolic().row_idx());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(ta.val()), bits(tb.val()));
        assert_eq!(a.redundant_rows(), vec![2]);
        assert_eq!(b.redundant_rows(), vec![2]);
        let u = b.expand(&vec![0.0; b.num_reduced()]);
        assert!(b.max_violation(&u) < 1e-12);
    }

    #[test]
    fn inconsistent_rows_are_an_error_naming_them() {
        let (k, _) = small_system(14);
        let mut rows = independent_rows();
        rows.push((vec![(5, 2.0)], 4.0)); // row 6: u5 = 2, row 2 says u5 = -1
        let err = ConstraintElimination::new(k.nrows(), &rows).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("inconsistent") && msg.contains("rows [2, 6]"),
            "{msg}"
        );
        // A chain that closes inconsistently: u0 - u1 = 1, u1 - u2 = 1, u0 - u2 = 1.
        let rows = vec![
            (vec![(0, 1.0), (1, -1.0)], 1.0),
            (vec![(1, 1.0), (2, -1.0)], 1.0),
            (vec![(0, 1.0), (2, -1.0)], 1.0),
        ];
        let msg = ConstraintElimination::new(5, &rows)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("rows [0, 1, 2]"), "{msg}");
        // Empty row with nonzero right-hand side, and bad DOF index.
        let msg = ConstraintElimination::new(5, &[(vec![(1, 0.0)], 1.0)])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("rows [0]"), "{msg}");
        assert!(ConstraintElimination::new(5, &[(vec![(7, 1.0)], 1.0)]).is_err());
    }

    /// Dirichlet P1 Poisson by elimination: u = x² − y² on the boundary is reproduced exactly
    /// (the P1 stiffness on this mesh is the 5-point stencil, exact for harmonic quadratics).
    /// A second reduction with changed values keeps the reduced pattern, so the solver's
    /// symbolic analysis is reused.
    #[test]
    fn dirichlet_poisson_by_elimination() {
        use crate::linalg::assembly::tests::{grid_triangles, p1_stiffness};
        let m = 12;
        let (xy, tris) = grid_triangles(m);
        let n = xy.len();
        let pat = Arc::new(DofPattern::new(n, 1, &tris).unwrap());
        let mut asm = Assembler::new(Arc::clone(&pat));
        asm.assemble_par(|e, ke| p1_stiffness(&xy, &tris[e], ke));
        let g = |p: [f64; 2]| p[0] * p[0] - p[1] * p[1];
        let on_boundary = |p: [f64; 2]| p[0].min(p[1]) < 1e-12 || p[0].max(p[1]) > 1.0 - 1e-12;
        let rows: Vec<ConstraintRow> = xy
            .iter()
            .enumerate()
            .filter(|(_, p)| on_boundary(**p))
            .map(|(i, p)| (vec![(i, 1.0)], g(*p)))
            .collect();
        let el = ConstraintElimination::new(n, &rows).unwrap();
        assert_eq!(el.num_reduced(), (m - 1) * (m - 1));
        let f = vec![0.0; n];
        let (kr, fr, fill) = el.reduce_with_stats(asm.matrix(), &f).unwrap();
        assert!(fill.nnz_after < fill.nnz_before);
        let mut solver = SpdSolver::new(kr.symbolic()).unwrap();
        solver.factorize(kr.as_ref()).unwrap();
        let u = el.expand(&solver.solve(&fr).unwrap());
        let err = xy
            .iter()
            .zip(&u)
            .map(|(p, v)| (v - g(*p)).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "nodal error {err}");
        assert!(el.max_violation(&u) < 1e-14);

        // Doubled stiffness: same reduced pattern, same solution.
        asm.assemble_par(|e, ke| p1_stiffness(&xy, &tris[e], ke));
        let (kr2, fr2) = el.reduce(asm.matrix(), &f).unwrap();
        solver.factorize(kr2.as_ref()).unwrap();
        assert_eq!(solver.num_factorizations(), 2);
        let u2 = el.expand(&solver.solve(&fr2).unwrap());
        assert!(max_diff(&u, &u2) < 1e-12);
    }

    /// Tᵀ K T matches the dense product, including a component with a dense null space.
    #[test]
    fn triple_product_matches_dense() {
        let (k, f) = small_system(20);
        let rows: Vec<ConstraintRow> = vec![
            (vec![(3, 1.0), (4, 1.0), (5, 1.0), (6, 1.0), (7, 1.0)], 1.0),
            (vec![(7, 1.0), (8, -1.0), (9, 2.0)], 0.0),
            (vec![(15, 1.0)], 2.0),
        ];
        let el = ConstraintElimination::new(20, &rows).unwrap();
        let (kr, fr) = el.reduce(k.as_ref(), &f).unwrap();
        let t = sparse_to_dense(el.t());
        let kd = sparse_to_dense(k.as_ref());
        let expect = t.transpose() * &kd * &t;
        assert!((sparse_to_dense(kr.as_ref()) - &expect).amax() < 1e-12);
        let up = DVector::from_column_slice(el.particular());
        let fexp = t.transpose() * (DVector::from_column_slice(&f) - &kd * up);
        assert!(max_diff(&fr, fexp.as_slice()) < 1e-12);
        // The 7-DOF component of rank 2 has a 5×5 dense block.
        assert_eq!(el.stats().dense_block_entries, 25);
        let u = el.expand(
            &SpdSolver::from_matrix(kr.as_ref())
                .unwrap()
                .solve(&fr)
                .unwrap(),
        );
        assert!(max_diff(&u, &solve_kkt(&k, &f, &rows)) < 1e-10);
        assert!(el.max_violation(&u) < 1e-12);
    }
}
