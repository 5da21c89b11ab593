//! Boundary conditions as linear constraints on the basis coefficients.
//!
//! On a non-interpolatory basis (DMS) interior functions reach the boundary, so fixing boundary
//! coefficients is not enough (dms.md §7). A condition along a boundary edge (a value or the normal
//! slope of one field component) is imposed exactly along the whole edge: the trace is a polynomial
//! on each piece between the points where knot segments cross the edge, so `points_per_piece`
//! Gauss points per piece (3 for quadratic traces) make the constraint exact. Redundant rows are
//! expected and removed by the elimination ([`crate::linalg`]).
//!
//! RKDMS cannot be evaluated on edges; its rows are placed `inward_offset × h` inside the element
//! (an approximation whose size the tests report).

use crate::basis::{Basis, BasisPoint};
use crate::error::{Error, Result};
use crate::geom::{Vec2, d};
use crate::mesh::Mesh;

/// One sparse constraint row `(Σ coef · u[dof], rhs)`, the form [`crate::linalg`] eliminates.
pub use crate::linalg::ConstraintRow as Row;

/// What is prescribed along an edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EdgeQuantity {
    /// The value of field component `component`.
    Value,
    /// The derivative of field component `component` along the outward normal (parametric).
    NormalSlope,
}

/// Placement of constraint points along an edge.
#[derive(Clone, Copy, Debug)]
pub struct EdgePoints {
    pub points_per_piece: usize,
    /// Offset inside the element as a fraction of its shortest edge (0 for bases defined on edges).
    pub inward_offset: f64,
}

impl EdgePoints {
    pub fn for_basis(basis: &dyn Basis) -> EdgePoints {
        EdgePoints {
            points_per_piece: 3,
            inward_offset: if basis.evaluable_on_edges() {
                0.0
            } else {
                1e-3
            },
        }
    }
}

fn gauss_legendre_01(n: usize) -> Vec<f64> {
    match n {
        1 => vec![0.5],
        2 => {
            let a = 0.5 / 3f64.sqrt();
            vec![0.5 - a, 0.5 + a]
        }
        3 => {
            let a = 0.5 * (0.6f64).sqrt();
            vec![0.5 - a, 0.5, 0.5 + a]
        }
        _ => (0..n).map(|i| (i as f64 + 0.5) / n as f64).collect(),
    }
}

/// A boundary edge cut into the pieces on which the trace of the basis is polynomial.
#[derive(Clone, Debug)]
pub struct EdgePieces {
    /// The triangle owning the edge.
    pub triangle: usize,
    /// First and second vertex of the edge.
    pub a: Vec2,
    pub b: Vec2,
    /// Outward unit normal (parametric).
    pub normal: Vec2,
    /// Breakpoints in [0, 1] along a→b, sorted, starting at 0 and ending at 1.
    pub breaks: Vec<f64>,
    /// Shortest edge of the owning triangle.
    pub hmin: f64,
}

/// The pieces of boundary edge `e`: breakpoints where knot segments cross it.
pub fn edge_pieces(basis: &dyn Basis, e: usize) -> Result<EdgePieces> {
    let mesh = basis.mesh();
    let t = mesh.edge_tris[e][0] as usize;
    if mesh.edge_tris[e][1] != crate::mesh::NONE {
        return Err(Error::Input(format!("edge {e} is not a boundary edge")));
    }
    let [a, b] = mesh.edges[e].map(|v| mesh.vertices[v as usize]);
    let tri = mesh.triangle_points(t);
    let centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
    let tan = b - a;
    let mut n = Vec2::new(tan.y, -tan.x).normalize();
    if n.dot(&(centroid - a)) > 0.0 {
        n = -n;
    }
    let mut s = vec![0.0, 1.0];
    for seg in basis.break_segments(t) {
        let (p, q) = (seg[0], seg[1]);
        let d1 = d(&a, &b, &p);
        let d2 = d(&a, &b, &q);
        if (d1 > 0.0 && d2 > 0.0) || (d1 < 0.0 && d2 < 0.0) || (d1 == 0.0 && d2 == 0.0) {
            continue;
        }
        let x = p + (d1 / (d1 - d2)) * (q - p);
        let sp = (x - a).dot(&tan) / tan.norm_squared();
        if sp > 1e-12 && sp < 1.0 - 1e-12 {
            s.push(sp);
        }
    }
    s.sort_by(f64::total_cmp);
    s.dedup_by(|x, y| (*x - *y).abs() < 1e-12);
    let hmin = (tri[1] - tri[0])
        .norm()
        .min((tri[2] - tri[1]).norm())
        .min((tri[0] - tri[2]).norm());
    Ok(EdgePieces {
        triangle: t,
        a,
        b,
        normal: n,
        breaks: s,
        hmin,
    })
}

/// Points along boundary edge `e` at which constraint rows are placed (Gauss points of every
/// piece, moved `inward_offset × h` inside), with the owning triangle and the outward normal.
pub fn edge_sample_points(
    basis: &dyn Basis,
    e: usize,
    pts: &EdgePoints,
) -> Result<(usize, Vec2, Vec<Vec2>)> {
    let ep = edge_pieces(basis, e)?;
    let gl = gauss_legendre_01(pts.points_per_piece);
    let mut out = Vec::new();
    for w in ep.breaks.windows(2) {
        for g in &gl {
            let sp = w[0] + g * (w[1] - w[0]);
            out.push(ep.a + sp * (ep.b - ep.a) - pts.inward_offset * ep.hmin * ep.normal);
        }
    }
    Ok((ep.triangle, ep.normal, out))
}

/// Constraint rows prescribing `quantity` of field component `component` (of `ncomp` components
/// per node) to `value(x)` along every boundary edge carrying one of `tags`.
pub fn edge_rows(
    basis: &dyn Basis,
    tags: &[u32],
    quantity: EdgeQuantity,
    component: usize,
    ncomp: usize,
    value: &dyn Fn(&Vec2) -> f64,
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    let mesh = basis.mesh();
    let mut rows = Vec::new();
    let mut bp = BasisPoint::default();
    for e in mesh.boundary_edges() {
        if !tags.contains(&mesh.edge_tag[e]) {
            continue;
        }
        let (t, n, xs) = edge_sample_points(basis, e, pts)?;
        for x in xs {
            basis.eval(t, &x, &mut bp)?;
            let entries = (0..bp.len())
                .map(|i| {
                    let c = match quantity {
                        EdgeQuantity::Value => bp.value[i],
                        EdgeQuantity::NormalSlope => bp.grad[i][0] * n.x + bp.grad[i][1] * n.y,
                    };
                    (bp.nodes[i] as usize * ncomp + component, c)
                })
                .filter(|(_, c)| *c != 0.0)
                .collect();
            rows.push((entries, value(&x)));
        }
    }
    Ok(rows)
}

/// Rows fixing the coefficients of all nodes on edges with `tags` (the nodal method: exact only
/// for interpolatory bases such as Bézier for values, approximate for RKDMS).
pub fn nodal_rows(
    mesh: &Mesh,
    tags: &[u32],
    component: usize,
    ncomp: usize,
    value: &dyn Fn(&Vec2) -> f64,
) -> Vec<Row> {
    let nv = mesh.num_vertices();
    let mut nodes = Vec::new();
    for e in mesh.boundary_edges() {
        if tags.contains(&mesh.edge_tag[e]) {
            let [a, b] = mesh.edges[e];
            nodes.extend([a as usize, b as usize, nv + e]);
        }
    }
    nodes.sort_unstable();
    nodes.dedup();
    nodes
        .into_iter()
        .map(|a| {
            (
                vec![(a * ncomp + component, 1.0)],
                value(&mesh.node_position(a)),
            )
        })
        .collect()
}

pub mod shell;
