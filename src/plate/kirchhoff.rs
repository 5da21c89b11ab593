//! Linear Kirchhoff plate: `D ∇⁴w = q` on the parametric domain (flat, identity map).
//!
//! Bilinear form `a(w, v) = ∫ D [(1 − ν)(w,xx v,xx + 2 w,xy v,xy + w,yy v,yy) + ν Δw Δv] dA`;
//! load `∫ q v dA`. Supports per boundary tag: clamped (w = 0 and ∂w/∂n = 0), simply supported
//! (w = 0; the moment condition is natural), free (natural).

use super::{SolveStats, assemble_blocks, load_vector, pattern, solve_constrained};
use crate::basis::Basis;
use crate::basis::table::BasisTable;
use crate::constraints::{EdgePoints, EdgeQuantity, Row, edge_rows, nodal_rows};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::Assembler;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support {
    Clamped,
    SimplySupported,
    /// Symmetry plane: ∂w/∂n = 0, w free.
    Symmetry,
    Free,
}

/// How displacement conditions are imposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BcMethod {
    /// Exactly along the whole edge (rows at Gauss points of every polynomial piece of the trace).
    Trace,
    /// Fix the coefficients of the boundary nodes (exact for Bézier values, approximate for
    /// RKDMS, wrong for DMS); slopes still use trace rows.
    Nodal,
}

/// Bending stiffness matrix.
pub fn bending_matrix(table: &BasisTable, num_nodes: usize, d: f64, nu: f64) -> Result<Assembler> {
    let pat = pattern(table, num_nodes, 1)?;
    Ok(assemble_blocks(table, &pat, 1, |_q, i, j, out| {
        let (a, b) = (table.hess[i], table.hess[j]);
        let colon = a[0] * b[0] + 2.0 * a[1] * b[1] + a[2] * b[2];
        let lap = (a[0] + a[2]) * (b[0] + b[2]);
        out[0] = d * ((1.0 - nu) * colon + nu * lap);
    }))
}

/// Consistent mass (Gram) matrix `∫ N_i N_j dA`.
pub fn mass_matrix(table: &BasisTable, num_nodes: usize) -> Result<Assembler> {
    let pat = pattern(table, num_nodes, 1)?;
    Ok(assemble_blocks(table, &pat, 1, |_q, i, j, out| {
        out[0] = table.value[i] * table.value[j];
    }))
}

/// Constraint rows for the given supports (tags by id).
pub fn support_rows(
    basis: &dyn Basis,
    supports: &[(u32, Support)],
    method: BcMethod,
) -> Result<Vec<Row>> {
    let pts = EdgePoints::for_basis(basis);
    let mut rows = Vec::new();
    let zero = |_: &Vec2| 0.0;
    let fixed: Vec<u32> = supports
        .iter()
        .filter(|(_, s)| matches!(s, Support::Clamped | Support::SimplySupported))
        .map(|(t, _)| *t)
        .collect();
    let clamped: Vec<u32> = supports
        .iter()
        .filter(|(_, s)| matches!(s, Support::Clamped | Support::Symmetry))
        .map(|(t, _)| *t)
        .collect();
    match method {
        BcMethod::Trace => rows.extend(edge_rows(
            basis,
            &fixed,
            EdgeQuantity::Value,
            0,
            1,
            &zero,
            &pts,
        )?),
        BcMethod::Nodal => rows.extend(nodal_rows(basis.mesh(), &fixed, 0, 1, &zero)),
    }
    rows.extend(edge_rows(
        basis,
        &clamped,
        EdgeQuantity::NormalSlope,
        0,
        1,
        &zero,
        &pts,
    )?);
    Ok(rows)
}

/// Solves the plate with load `q(x)` (per unit area) and returns the coefficients.
pub fn solve(
    basis: &dyn Basis,
    table: &BasisTable,
    d: f64,
    nu: f64,
    supports: &[(u32, Support)],
    method: BcMethod,
    q: &dyn Fn(&Vec2) -> f64,
) -> Result<(Vec<f64>, SolveStats)> {
    if !(d > 0.0 && d.is_finite()) {
        return Err(Error::Input(format!(
            "plate rigidity D = {d} must be positive"
        )));
    }
    if !(nu > -1.0 && nu < 0.5) {
        return Err(Error::Input(format!(
            "Poisson ratio ν = {nu} must lie in (-1, 0.5)"
        )));
    }
    let n = basis.num_functions();
    let k = bending_matrix(table, n, d, nu)?;
    let f = load_vector(table, n, 1, |qp, out| out[0] = q(&table.qp_pos[qp]));
    let rows = support_rows(basis, supports, method)?;
    solve_constrained(&k, &f, &rows)
}
