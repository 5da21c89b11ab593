//! Bases on a planar triangulation, behind one interface.
//!
//! * [`simplex`]: bivariate simplex splines of degree 0–2 (paper Eq. 1–3) with exact derivatives.
//! * [`knots`]: knot clouds per vertex and their admissibility checks (dms.md §2.2, §2.4).
//! * [`dms`]: quadratic DMS-splines merged to one function per node (V + E functions, C¹).
//! * [`rk`]: the reproducing-kernel correction of DMS (RKDMS, paper Eq. 7–12).
//! * [`bezier`]: quadratic Bézier (Bernstein) triangles, C⁰, the baseline.
//!
//! All evaluate "the nonzero node functions at a point of a triangle" into a caller buffer
//! ([`BasisPoint`]): values, gradients and Hessians with respect to the parametric coordinates (ξ, η).

pub mod bezier;
pub mod dms;
pub mod knots;
pub mod rk;
pub mod simplex;
pub mod table;

use crate::error::Result;
use crate::geom::Vec2;
use crate::mesh::Mesh;

/// Nonzero node functions at one point. Hessians are stored as (ξξ, ξη, ηη).
#[derive(Clone, Debug, Default)]
pub struct BasisPoint {
    pub nodes: Vec<u32>,
    pub value: Vec<f64>,
    pub grad: Vec<[f64; 2]>,
    pub hess: Vec<[f64; 3]>,
}

impl BasisPoint {
    pub fn clear(&mut self) {
        self.nodes.clear();
        self.value.clear();
        self.grad.clear();
        self.hess.clear();
    }
    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
    pub fn push(&mut self, node: u32, value: f64, grad: [f64; 2], hess: [f64; 3]) {
        self.nodes.push(node);
        self.value.push(value);
        self.grad.push(grad);
        self.hess.push(hess);
    }
    /// Interpolates coefficients `c` (one per node): value, gradient, Hessian.
    pub fn interpolate(&self, c: &[f64]) -> (f64, [f64; 2], [f64; 3]) {
        let mut v = 0.0;
        let mut g = [0.0; 2];
        let mut h = [0.0; 3];
        for i in 0..self.nodes.len() {
            let ci = c[self.nodes[i] as usize];
            v += ci * self.value[i];
            g[0] += ci * self.grad[i][0];
            g[1] += ci * self.grad[i][1];
            h[0] += ci * self.hess[i][0];
            h[1] += ci * self.hess[i][1];
            h[2] += ci * self.hess[i][2];
        }
        (v, g, h)
    }
}

/// A smooth scalar function with its gradient and Hessian, for quasi-interpolation.
pub type Jet = (f64, [f64; 2], [f64; 3]);

/// Edge coefficient of a quadratic quasi-interpolant from the jet at the edge midpoint:
/// `c_e = f(m) − ⅛ (b − a)ᵀ ∇²f(m) (b − a)`, exact on P2 for Bézier and DMS alike (dms.md §2.3).
pub fn edge_coefficient(f: &dyn Fn(&Vec2) -> Jet, a: &Vec2, b: &Vec2) -> f64 {
    let (val, _, h) = f(&(0.5 * (a + b)));
    let t = b - a;
    val - 0.125 * (h[0] * t.x * t.x + 2.0 * h[1] * t.x * t.y + h[2] * t.y * t.y)
}

/// The argument checks every [`Basis::eval`] starts with: the triangle exists and the point is finite.
pub fn check_eval_args(mesh: &Mesh, t: usize, p: &Vec2) -> Result<()> {
    if t >= mesh.num_triangles() {
        return Err(crate::Error::Basis(format!(
            "triangle {t} does not exist (the mesh has {})",
            mesh.num_triangles()
        )));
    }
    if !(p.x.is_finite() && p.y.is_finite()) {
        return Err(crate::Error::Basis(format!(
            "non-finite evaluation point ({}, {})",
            p.x, p.y
        )));
    }
    Ok(())
}

/// The common interface of every basis.
pub trait Basis: Sync + Send {
    /// Short name used in tables and scene files ("dms", "rkdms", "bezier").
    fn name(&self) -> &'static str;
    fn mesh(&self) -> &Mesh;
    /// Number of basis functions (= nodes, V + E).
    fn num_functions(&self) -> usize {
        self.mesh().num_nodes()
    }
    /// Evaluates the nonzero functions at `p`, which lies in the closed triangle `t`
    /// (the triangle decides one-sided second derivatives on cell boundaries and, for C⁰ bases,
    /// which element's functions are used). Clears `out` first.
    fn eval(&self, t: usize, p: &Vec2, out: &mut BasisPoint) -> Result<()>;
    /// Coefficients of the quasi-interpolant of `f`, exact for every quadratic polynomial.
    /// `f` returns value, gradient and Hessian at a point.
    fn quasi_interpolate(&self, f: &dyn Fn(&Vec2) -> Jet) -> Vec<f64>;
    /// Segments (in parametric coordinates) across which the functions nonzero on triangle `t`
    /// may change polynomial piece inside `t`. Empty for bases that are polynomial on each triangle.
    fn break_segments(&self, t: usize) -> Vec<[Vec2; 2]> {
        let _ = t;
        Vec::new()
    }
    /// Evaluates the functions at the points of `rule` on triangle `t` (cut by `segments`, the
    /// [`Basis::break_segments`] of `t` for cell rules), the points of
    /// [`crate::quadrature::points`] in their order written to `qps`, and calls `f` with each
    /// point and the functions there. Bases whose pieces are constant on knot cells resolve them
    /// once per cell; the values are those of [`Basis::eval`] bit for bit.
    fn eval_points(
        &self,
        t: usize,
        rule: &crate::quadrature::Rule,
        segments: &[[Vec2; 2]],
        qps: &mut Vec<crate::quadrature::QuadPoint>,
        bp: &mut BasisPoint,
        f: &mut PointVisitor,
    ) -> Result<()> {
        eval_points_pointwise(self, t, rule, segments, qps, bp, f)
    }
    /// False for bases that cannot be evaluated on mesh edges (RKDMS: singular moment matrix);
    /// boundary conditions are then imposed slightly inside the boundary elements.
    fn evaluable_on_edges(&self) -> bool {
        true
    }
}

/// What [`Basis::eval_points`] calls at each point: the point and the functions nonzero there.
pub type PointVisitor<'a> =
    dyn FnMut(&crate::quadrature::QuadPoint, &BasisPoint) -> Result<()> + 'a;

/// [`Basis::eval_points`] by [`Basis::eval`] at every point.
pub fn eval_points_pointwise<B: Basis + ?Sized>(
    basis: &B,
    t: usize,
    rule: &crate::quadrature::Rule,
    segments: &[[Vec2; 2]],
    qps: &mut Vec<crate::quadrature::QuadPoint>,
    bp: &mut BasisPoint,
    f: &mut PointVisitor,
) -> Result<()> {
    if t >= basis.mesh().num_triangles() {
        return check_eval_args(basis.mesh(), t, &Vec2::zeros());
    }
    let tri = basis.mesh().triangle_points(t);
    crate::quadrature::points(rule, &tri, segments, qps)?;
    for q in qps.iter() {
        basis.eval(t, &q.p, bp)?;
        f(q, bp)?;
    }
    Ok(())
}

/// Value, gradient and Hessian of the field with coefficients `c` (one per node) at `p`.
/// For bases that cannot be evaluated on edges (RKDMS) the point is moved `1e-4 h` towards the
/// centroid of its triangle: the from-inside limit of dms.md §3.3.
pub fn evaluate(basis: &dyn Basis, c: &[f64], p: &Vec2) -> Result<(f64, [f64; 2], [f64; 3])> {
    let mesh = basis.mesh();
    let t = mesh.locate_closed(p)?;
    let mut x = *p;
    if !basis.evaluable_on_edges() {
        let [a, b, cc] = mesh.triangle_points(t);
        let g = (a + b + cc) / 3.0;
        x = p + 1e-4 * (g - p);
    }
    let mut bp = BasisPoint::default();
    basis.eval(t, &x, &mut bp)?;
    Ok(bp.interpolate(c))
}
