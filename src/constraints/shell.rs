//! Boundary conditions of a shell (3 displacement components per node, DOF = 3a + i) as linear
//! constraint rows on the displacement coefficients `u_a = x_a − X_a`, on curved edges in 3D.
//!
//! Every condition is imposed at the Gauss points of each polynomial piece of the edge
//! ([`super::edge_sample_points`]; moved `inward_offset × h` inside for RKDMS, which cannot be
//! evaluated on edges). Directions (normals, tangents) come from the discrete reference surface
//! `X(ξ) = Σ N_a X_a` at the point, so the rows hold for the geometry the shell actually sees.
//!
//! Conditions and why they are exact for large deformation:
//!
//! * **fixed component** `d(X)·u = g` (d may vary along the edge, e.g. radial): linear as stated.
//! * **simply supported**: `u = 0` (all three components), rotation free.
//! * **clamped**: `u = 0` and `N·∂u/∂ν = 0` (N the reference unit normal, ν the outward
//!   parametric edge normal). With the edge fixed, a₁ along the edge is fixed; the normal stays
//!   N iff a_ν stays in the reference tangent plane, i.e. N·a_ν = N·A_ν = 0. The tangential part
//!   of ∂u/∂ν stays free (no artificial membrane constraint at the edge).
//! * **symmetry plane** with unit normal m: `m·u = 0` and `P_m ∂u/∂d = 0` (two rows, along two
//!   constant unit vectors ⊥ m), where d is the parametric direction that the parametric mirror
//!   reverses, so that ∂X/∂d ∥ m for geometry symmetric about the plane. The rows keep
//!   ∂x/∂d ∥ m, so the mirrored surface joins with a continuous tangent plane (n ⊥ m) at any
//!   deformation. (The literal "m·∂x/∂ν = 0" is not satisfied by the reference geometry itself:
//!   ∂X/∂ν is ∥ m there.) On rectangular maps d is the edge normal; on the octant's edges η = 0
//!   and η = ξ it is the η direction (the mirror is η ↦ −η, resp. η ↦ 2ξ − η).
//! * **fixed point**: `d·u(p) = g` at a parametric point (moved 1e-4 h towards the centroid of its
//!   triangle for RKDMS, the from-inside limit of [`crate::basis::evaluate`]).

use super::{EdgePoints, Row, edge_sample_points};
use crate::basis::{Basis, BasisPoint};
use crate::error::{Error, Result};
use crate::geom::Vec2;

type V3 = [f64; 3];

fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn unit(a: V3) -> Result<V3> {
    let n = dot(&a, &a).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return Err(Error::Mesh(format!(
            "degenerate reference geometry (zero tangent or normal vector {a:?})"
        )));
    }
    Ok([a[0] / n, a[1] / n, a[2] / n])
}

/// The reference surface at one evaluated point: position, tangent vectors A₁, A₂, unit normal.
#[derive(Clone, Copy, Debug)]
pub struct RefFrame {
    pub x: V3,
    pub a1: V3,
    pub a2: V3,
    pub n: V3,
}

impl RefFrame {
    /// From the basis values at a point and the reference control points `x0`.
    pub fn new(bp: &BasisPoint, x0: &[[f64; 3]]) -> Result<RefFrame> {
        let (mut x, mut a1, mut a2) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for i in 0..bp.len() {
            let c = x0[bp.nodes[i] as usize];
            for k in 0..3 {
                x[k] += bp.value[i] * c[k];
                a1[k] += bp.grad[i][0] * c[k];
                a2[k] += bp.grad[i][1] * c[k];
            }
        }
        let n = unit(cross(&a1, &a2))?;
        Ok(RefFrame { x, a1, a2, n })
    }
    /// ∂X/∂d for a parametric direction d.
    pub fn along(&self, d: &Vec2) -> V3 {
        [
            self.a1[0] * d.x + self.a2[0] * d.y,
            self.a1[1] * d.x + self.a2[1] * d.y,
            self.a1[2] * d.x + self.a2[2] * d.y,
        ]
    }
}

/// One constraint point on an edge: basis values, reference frame, parametric point, outward
/// parametric normal and parametric tangent (unit).
pub struct EdgeSample {
    pub p: Vec2,
    pub normal: Vec2,
    pub tangent: Vec2,
    pub bp: BasisPoint,
    pub frame: RefFrame,
}

/// Calls `f` at every constraint point of the boundary edges carrying one of `tags`.
/// Errors if no edge carries any of the tags (a misspelt tag would otherwise constrain nothing).
pub fn for_each_edge_sample(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    pts: &EdgePoints,
    f: &mut dyn FnMut(&EdgeSample) -> Result<()>,
) -> Result<()> {
    let mesh = basis.mesh();
    if x0.len() != basis.num_functions() {
        return Err(Error::Input(format!(
            "{} reference control points for {} basis functions",
            x0.len(),
            basis.num_functions()
        )));
    }
    let mut count = 0;
    for e in mesh.boundary_edges() {
        if !tags.contains(&mesh.edge_tag[e]) {
            continue;
        }
        count += 1;
        let (t, normal, xs) = edge_sample_points(basis, e, pts)?;
        let tangent = Vec2::new(-normal.y, normal.x);
        for p in xs {
            let mut bp = BasisPoint::default();
            basis.eval(t, &p, &mut bp)?;
            let frame = RefFrame::new(&bp, x0)
                .map_err(|e| Error::Mesh(format!("boundary point ({}, {}): {e}", p.x, p.y)))?;
            f(&EdgeSample {
                p,
                normal,
                tangent,
                bp,
                frame,
            })?;
        }
    }
    if count == 0 {
        let names: Vec<String> = tags
            .iter()
            .map(|&t| {
                mesh.tag_names
                    .get(t as usize)
                    .cloned()
                    .unwrap_or_else(|| format!("#{t}"))
            })
            .collect();
        return Err(Error::Input(format!(
            "no boundary edge carries the tag(s) {names:?}"
        )));
    }
    Ok(())
}

/// Row `Σ_a c_a (d · u_a) = rhs` from per-function coefficients `c` (value or derivative).
fn vector_row(bp: &BasisPoint, coef: &dyn Fn(usize) -> f64, d: &V3, rhs: f64) -> Row {
    let mut entries = Vec::with_capacity(3 * bp.len());
    for i in 0..bp.len() {
        let c = coef(i);
        if c == 0.0 {
            continue;
        }
        let a = bp.nodes[i] as usize;
        for k in 0..3 {
            if d[k] != 0.0 {
                entries.push((3 * a + k, c * d[k]));
            }
        }
    }
    (entries, rhs)
}

/// `d(p, X) · u = value(p, X)` along the edges with `tags` (p parametric, X the reference point).
pub fn edge_component_rows(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    direction: &dyn Fn(&Vec2, &V3) -> V3,
    value: &dyn Fn(&Vec2, &V3) -> f64,
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for_each_edge_sample(basis, x0, tags, pts, &mut |s| {
        let d = direction(&s.p, &s.frame.x);
        rows.push(vector_row(
            &s.bp,
            &|i| s.bp.value[i],
            &d,
            value(&s.p, &s.frame.x),
        ));
        Ok(())
    })?;
    Ok(rows)
}

/// Cartesian components `components` (0 = x, 1 = y, 2 = z) of u fixed to zero along the edges.
pub fn edge_fixed_rows(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    components: &[usize],
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &c in components {
        if c > 2 {
            return Err(Error::Input(format!(
                "displacement component {c} does not exist (0 = x, 1 = y, 2 = z)"
            )));
        }
        let mut d = [0.0; 3];
        d[c] = 1.0;
        rows.extend(edge_component_rows(
            basis,
            x0,
            tags,
            &|_, _| d,
            &|_, _| 0.0,
            pts,
        )?);
    }
    Ok(rows)
}

/// Simply supported edge: position fixed (u = 0), rotation free.
pub fn edge_simply_supported_rows(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    edge_fixed_rows(basis, x0, tags, &[0, 1, 2], pts)
}

/// Clamped edge: u = 0 and N·∂u/∂ν = 0 (the normal stays the reference normal).
pub fn edge_clamped_rows(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    let mut rows = edge_fixed_rows(basis, x0, tags, &[0, 1, 2], pts)?;
    for_each_edge_sample(basis, x0, tags, pts, &mut |s| {
        let nu = s.normal;
        rows.push(vector_row(
            &s.bp,
            &|i| s.bp.grad[i][0] * nu.x + s.bp.grad[i][1] * nu.y,
            &s.frame.n,
            0.0,
        ));
        Ok(())
    })?;
    Ok(rows)
}

/// Symmetry plane with unit normal `m`: m·u = 0 and the two components of ∂u/∂d in the plane
/// zero, d the parametric direction whose image is ∥ m in the reference (`d = None`: the outward
/// parametric edge normal, right for rectangular maps; the octant's edges need `(0, 1)`).
/// The in-plane components are taken along two constant unit vectors ⊥ m (not along the
/// pointwise tangent and normal of the discrete geometry, whose small variation would turn
/// redundant rows into spurious constraints). Errors if the reference geometry is not symmetric
/// about the plane at a constraint point (|m·N| above 0.25: a wrong plane, not the error of the
/// discrete geometry).
pub fn edge_symmetry_rows(
    basis: &dyn Basis,
    x0: &[[f64; 3]],
    tags: &[u32],
    m: [f64; 3],
    d: Option<Vec2>,
    pts: &EdgePoints,
) -> Result<Vec<Row>> {
    let m = unit(m)?;
    // Two constant unit vectors spanning the plane.
    let helper = if m[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let e1 = unit(cross(&m, &helper))?;
    let e2 = cross(&m, &e1);
    let d = match d {
        Some(d) if d.norm() > 0.0 && d.x.is_finite() && d.y.is_finite() => Some(d.normalize()),
        Some(d) => {
            return Err(Error::Input(format!(
                "symmetry direction ({}, {}) must be a finite non-zero parametric vector",
                d.x, d.y
            )));
        }
        None => None,
    };
    let mut rows = Vec::new();
    for_each_edge_sample(basis, x0, tags, pts, &mut |s| {
        let f = &s.frame;
        let d = d.unwrap_or(s.normal);
        let ad = f.along(&d);
        let ad_n = dot(&ad, &ad).sqrt();
        let off = (dot(&ad, &e1).powi(2) + dot(&ad, &e2).powi(2)).sqrt() / ad_n;
        // ∂X/∂d is reported but not checked: next to a singular vertex of the map (the octant's
        // pole) the discrete geometry's ∂X/∂d is poor while the surface still meets the plane.
        if dot(&m, &f.n).abs() > 0.25 {
            return Err(Error::Input(format!(
                "symmetry plane with normal {m:?}: the reference surface at parametric point ({}, {}) \
                 is not symmetric about it (normal {:?}, |m·N| = {:.3e}; ∂X/∂d off the plane normal by {off:.3e})",
                s.p.x,
                s.p.y,
                f.n,
                dot(&m, &f.n).abs()
            )));
        }
        rows.push(vector_row(&s.bp, &|i| s.bp.value[i], &m, 0.0));
        for dir in [e1, e2] {
            rows.push(vector_row(
                &s.bp,
                &|i| s.bp.grad[i][0] * d.x + s.bp.grad[i][1] * d.y,
                &dir,
                0.0,
            ));
        }
        Ok(())
    })?;
    Ok(rows)
}

/// The basis at a parametric point of the closed domain (error naming the point if outside),
/// moved 1e-4 h towards the centroid for bases not evaluable on edges.
pub fn eval_at_point(basis: &dyn Basis, p: &Vec2) -> Result<BasisPoint> {
    let mesh = basis.mesh();
    let t = mesh.locate_closed(p)?;
    let mut x = *p;
    if !basis.evaluable_on_edges() {
        let [a, b, c] = mesh.triangle_points(t);
        x = p + 1e-4 * ((a + b + c) / 3.0 - p);
    }
    let mut bp = BasisPoint::default();
    basis.eval(t, &x, &mut bp)?;
    Ok(bp)
}

/// Fixed point: `d · u(p) = value` at the parametric point `p`.
pub fn point_rows(basis: &dyn Basis, p: &Vec2, d: [f64; 3], value: f64) -> Result<Vec<Row>> {
    let bp = eval_at_point(basis, p)?;
    Ok(vec![vector_row(&bp, &|i| bp.value[i], &d, value)])
}

/// Fixed point: Cartesian components `components` of u(p) zero.
pub fn point_fixed_rows(basis: &dyn Basis, p: &Vec2, components: &[usize]) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    for &c in components {
        if c > 2 {
            return Err(Error::Input(format!(
                "displacement component {c} does not exist (0 = x, 1 = y, 2 = z)"
            )));
        }
        let mut d = [0.0; 3];
        d[c] = 1.0;
        rows.extend(point_rows(basis, p, d, 0.0)?);
    }
    Ok(rows)
}
