//! Bivariate simplex splines of degree 0–2 (paper Eq. 1–3, dms.md §1) with exact first and
//! second derivatives.
//!
//! Conventions (dms.md §1): `d` is twice the signed area; a degree-0 spline is
//! `χ_[V)(x) / |d(V)|`, so `∫ M = 1/((n+1)(n+2))`; the recurrence coefficient is 1 and the derivative
//! factor is the degree of the spline being differentiated. `W` is the triple of largest `|d|`
//! (deterministic per knot subset; the value does not depend on it). Collinear triples (as `W` or as
//! a degree-0 leaf) are line distributions and evaluate to 0.
//!
//! Half-open rule (dms.md §1.3): `p ∈ [T)` iff `p + ε r` lies in the open triangle for all small
//! `ε > 0`, with `r = (1, 0⁺)`. Orientation tests are computed with a canonical edge direction so
//! that two triangles sharing an edge always see the same sign: the half-open triangles of a
//! triangulation tile the plane exactly, and partition-of-unity sums are exactly 1 on edges and
//! vertices.

use crate::geom::{Vec2, barycentric, d};
use nalgebra::Matrix2;

/// Value, gradient and Hessian of a scalar function at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet2 {
    pub value: f64,
    pub grad: Vec2,
    pub hess: Matrix2<f64>,
}

impl Jet2 {
    pub const ZERO: Jet2 = Jet2 {
        value: 0.0,
        grad: Vec2::new(0.0, 0.0),
        hess: Matrix2::new(0.0, 0.0, 0.0, 0.0),
    };
    /// Hessian as (ξξ, ξη, ηη).
    pub fn hess3(&self) -> [f64; 3] {
        [
            self.hess[(0, 0)],
            0.5 * (self.hess[(0, 1)] + self.hess[(1, 0)]),
            self.hess[(1, 1)],
        ]
    }
}

/// `d(p, a, b)` computed with a canonical order of (a, b), so that the sign for the edge {a, b}
/// is the same in every triangle that contains it (exact antisymmetry in floating point).
#[inline]
fn orient_canonical(p: &Vec2, a: &Vec2, b: &Vec2) -> f64 {
    if (a.x, a.y) <= (b.x, b.y) {
        d(p, a, b)
    } else {
        -d(p, b, a)
    }
}

/// A point whose orientation determinant with an edge is below this (relative to the product of
/// its distances to the edge's ends) counts as lying on the edge line, and the perturbation
/// direction decides. Points computed on a line (edge midpoints, boundary points) are rarely
/// exactly on it in floating point; without the tolerance a boundary point could be classified
/// as outside the domain and take one-sided Hessians from there.
pub const ON_LINE_TOL: f64 = 1e-13;

#[inline]
fn linf(v: &Vec2) -> f64 {
    v.x.abs().max(v.y.abs())
}

/// Half-open membership `p ∈ [T)` for a non-degenerate triangle (either orientation), with the
/// standard direction `r = (1, 0⁺)`.
pub fn in_half_open(p: &Vec2, t: &[Vec2; 3]) -> bool {
    in_half_open_dir(p, t, &Vec2::new(1.0, 0.0))
}

/// Half-open membership with respect to direction `r`: `p + ε r + ε² r⊥` lies in the open triangle
/// for all small `ε > 0` (`r⊥` = `r` turned by +90°). Choosing `r` towards the inside of an element
/// gives one-sided second derivatives from that element, also on the domain boundary.
pub fn in_half_open_dir(p: &Vec2, t: &[Vec2; 3], r: &Vec2) -> bool {
    let s = d(&t[0], &t[1], &t[2]);
    if s == 0.0 {
        return false;
    }
    let sign = s.signum();
    for i in 0..3 {
        let (a, b) = (&t[(i + 1) % 3], &t[(i + 2) % 3]);
        // λ_i ∝ d(p, a, b) / d(T); its gradient direction is the inward normal of edge (a, b).
        let num = sign * orient_canonical(p, a, b);
        let tol = ON_LINE_TOL * linf(&(a - p)) * linf(&(b - p));
        if num > tol {
            continue;
        }
        if num < -tol {
            return false;
        }
        // On the edge line: decide by the perturbation direction.
        let g = Vec2::new(sign * (a.y - b.y), sign * (b.x - a.x));
        let gr = g.dot(r);
        let gperp = g.x * (-r.y) + g.y * r.x;
        if gr > 0.0 || (gr == 0.0 && gperp > 0.0) {
            continue;
        }
        return false;
    }
    true
}

/// Index of the triple (as a bit mask over `knots`) with the largest `|d|`, or `None` if every
/// triple of the subset is collinear.
fn best_triple(knots: &[Vec2], mask: u32) -> Option<[usize; 3]> {
    let idx: Vec<usize> = (0..knots.len()).filter(|i| mask & (1 << i) != 0).collect();
    let mut best = None;
    let mut best_d = 0.0;
    for a in 0..idx.len() {
        for b in a + 1..idx.len() {
            for c in b + 1..idx.len() {
                let v = d(&knots[idx[a]], &knots[idx[b]], &knots[idx[c]]).abs();
                if v > best_d {
                    best_d = v;
                    best = Some([idx[a], idx[b], idx[c]]);
                }
            }
        }
    }
    best
}

fn rec(knots: &[Vec2], mask: u32, x: &Vec2) -> Jet2 {
    let k = mask.count_ones() as usize;
    if k == 3 {
        let idx: Vec<usize> = (0..knots.len()).filter(|i| mask & (1 << i) != 0).collect();
        let t = [knots[idx[0]], knots[idx[1]], knots[idx[2]]];
        let dv = d(&t[0], &t[1], &t[2]);
        if dv == 0.0 || !in_half_open(x, &t) {
            return Jet2::ZERO;
        }
        return Jet2 {
            value: 1.0 / dv.abs(),
            ..Jet2::ZERO
        };
    }
    let Some(w) = best_triple(knots, mask) else {
        return Jet2::ZERO;
    };
    let n = (k - 3) as f64;
    let wp = [knots[w[0]], knots[w[1]], knots[w[2]]];
    let (lam, glam) = barycentric(x, &wp);
    let mut out = Jet2::ZERO;
    for i in 0..3 {
        let child = rec(knots, mask & !(1 << w[i]), x);
        if child.value == 0.0 && child.grad == Vec2::zeros() {
            continue;
        }
        out.value += lam[i] * child.value;
        out.grad += n * glam[i] * child.value;
        out.hess += n * glam[i] * child.grad.transpose();
    }
    out.hess = 0.5 * (out.hess + out.hess.transpose());
    out
}

/// The simplex spline `M(x | V)` of degree `|V| − 3` (|V| = 3, 4 or 5), its gradient and Hessian.
/// Second derivatives are piecewise constant for degree 2 and one-sided under the half-open rule.
pub fn simplex_spline(knots: &[Vec2], x: &Vec2) -> Jet2 {
    assert!(
        (3..=5).contains(&knots.len()),
        "simplex splines of degree 0-2 take 3-5 knots"
    );
    rec(knots, (1u32 << knots.len()) - 1, x)
}

/// Fast-reject test: is `x` inside the closed bounding box of the knots?
#[inline]
pub fn in_bbox(knots: &[Vec2], x: &Vec2) -> bool {
    let (mut lo, mut hi) = (knots[0], knots[0]);
    for k in &knots[1..] {
        lo = lo.inf(k);
        hi = hi.sup(k);
    }
    x.x >= lo.x && x.x <= hi.x && x.y >= lo.y && x.y <= hi.y
}

/// A degree-0 leaf: a knot triangle and `1/|d|` (0 for a collinear triple), with its three edge
/// tests precomputed: edge `i` in canonical order `(p, q)` and a sign `s` such that the inside is
/// `s·d(x, p, q) > 0` (the same decisions as [`in_half_open_dir`]; the inward normal for ties is
/// recomputed from them, bit for bit the stored one of before, to keep the plans small).
#[derive(Clone, Copy, Debug)]
struct Leaf {
    edges: [(Vec2, Vec2, f64); 3],
    inv: f64,
    /// Knot pair ([`pair_id`]) of each edge, among the plan's five knots.
    pairs: [u8; 3],
}

/// The ten pairs of the five knots of a quadratic plan (the lines of its leaves' edges) in
/// canonical order, indexed as the leaves index them.
pub fn knot_pairs(knots: &[Vec2; 5]) -> [[Vec2; 2]; 10] {
    let mut pairs = [[Vec2::zeros(); 2]; 10];
    for i in 0..5 {
        for j in i + 1..5 {
            let (a, b) = (knots[i], knots[j]);
            pairs[pair_id(i, j) as usize] = if (a.x, a.y) <= (b.x, b.y) {
                [a, b]
            } else {
                [b, a]
            };
        }
    }
    pairs
}

/// Index 0..10 of the knot pair {i, j} (i ≠ j < 5).
fn pair_id(i: usize, j: usize) -> u8 {
    let (a, b) = if i < j { (i, j) } else { (j, i) };
    // Rows of the strict upper triangle of a 5 × 5 table.
    const START: [usize; 4] = [0, 4, 7, 9];
    (START[a] + b - a - 1) as u8
}

impl Leaf {
    /// The leaf of the knots `ids` (indices into the plan's knots) at positions `t`.
    fn with_ids(t: [Vec2; 3], ids: [usize; 3]) -> Leaf {
        let mut l = Leaf::new(t);
        l.pairs = [0, 1, 2].map(|i| pair_id(ids[(i + 1) % 3], ids[(i + 2) % 3]));
        l
    }

    fn new(t: [Vec2; 3]) -> Leaf {
        let dv = d(&t[0], &t[1], &t[2]);
        let sign = if dv == 0.0 { 1.0 } else { dv.signum() };
        let edges = [0, 1, 2].map(|i| {
            let (a, b) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            if (a.x, a.y) <= (b.x, b.y) {
                (a, b, sign)
            } else {
                (b, a, -sign)
            }
        });
        Leaf {
            edges,
            inv: if dv == 0.0 { 0.0 } else { 1.0 / dv.abs() },
            pairs: [0; 3],
        }
    }
    #[inline]
    fn eval(&self, x: &Vec2, r: &Vec2) -> f64 {
        if self.inv == 0.0 {
            return 0.0;
        }
        for (p, q, s) in &self.edges {
            let num = s * d(x, p, q);
            let tol = ON_LINE_TOL * linf(&(p - x)) * linf(&(q - x));
            if num > tol {
                continue;
            }
            if num < -tol {
                return 0.0;
            }
            // Inward normal sign·(a.y − b.y, b.x − a.x) of the edge (a, b) as the triangle
            // lists it; in canonical order the same numbers (up to the sign of a zero).
            let g = Vec2::new(s * (p.y - q.y), s * (q.x - p.x));
            let gr = g.dot(r);
            let gperp = g.x * (-r.y) + g.y * r.x;
            if !(gr > 0.0 || (gr == 0.0 && gperp > 0.0)) {
                return 0.0;
            }
        }
        self.inv
    }
}

/// A leaf indicator that is 0 on a whole cell ([`QuadraticPlan::classify_cell`]).
pub const LEAF_ZERO: u8 = 0;
/// A leaf indicator that is `1/|d|` on a whole cell.
pub const LEAF_ONE: u8 = 1;
/// A leaf indicator that is decided point by point (a point may lie within the on-line
/// tolerance of one of its edges).
pub const LEAF_POINT: u8 = 2;

/// The state of the nine leaves (three per child) of a quadratic plan on one cell.
pub type CellLeaves = [[u8; 3]; 3];

/// A convex knot cell and where its quadrature points lie, for [`QuadraticPlan::classify_cell`].
#[derive(Clone, Copy, Debug)]
pub struct CellShape<'a> {
    /// Vertices (absolute coordinates), counter-clockwise.
    pub vertices: &'a [Vec2],
    /// The fan sub-triangles `(0, i, i + 1)` that hold points.
    pub fans: &'a [usize],
    /// Every point has barycentric coordinates ≥ `lmin` in its fan sub-triangle.
    pub lmin: f64,
    /// Bounding box of the vertices.
    pub lo: Vec2,
    pub hi: Vec2,
    /// Largest |coordinate| of the vertices (scale of the round-off of the points).
    pub xmax: f64,
}

impl<'a> CellShape<'a> {
    pub fn new(vertices: &'a [Vec2], fans: &'a [usize], lmin: f64) -> CellShape<'a> {
        let (mut lo, mut hi) = (vertices[0], vertices[0]);
        let mut xmax: f64 = 0.0;
        for v in vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
            xmax = xmax.max(linf(v));
        }
        CellShape {
            vertices,
            fans,
            lmin,
            lo,
            hi,
            xmax,
        }
    }
}

/// Cells with more vertices than this are classified point by point.
const MAX_CELL_VERTICES: usize = 24;

/// [`segment_side`]: `d(x, p, q)` exceeds the on-line tolerance at every point of the cell.
pub const SIDE_POS: u8 = 1;
/// [`segment_side`]: `d(x, p, q)` is below minus the on-line tolerance at every point.
pub const SIDE_NEG: u8 = 2;
/// [`segment_side`]: not certain (a point may be within the tolerance of the line).
pub const SIDE_UNSURE: u8 = 0;

/// On which side of the line through the knot pair `(p, q)` (in canonical order, see
/// [`knot_pairs`]) every quadrature point of the cell lies, as the half-open
/// tests of [`Leaf::eval`] would decide it.
///
/// `d(x, p, q)` is affine in `x`, so on the cell's points it is bounded through its values at
/// the vertices. The margin `m` covers the on-line tolerance at any point of the cell
/// (`ON_LINE_TOL · lp · lq`, the ∞-distances to `p` and `q` being largest at a vertex), the
/// round-off of `d` (16 ε lp lq, a few ε of each product) and the round-off of the points'
/// coordinates (32 ε · xmax · (lp + lq)). Above `2m` at every vertex, or no vertex below `−m`
/// and every fan's largest vertex value times `lmin` above `4m`, means every point is on the
/// positive side by more than its tolerance; the same for the negative side.
pub fn segment_side(p: &Vec2, q: &Vec2, c: &CellShape) -> u8 {
    let nvert = c.vertices.len();
    if nvert > MAX_CELL_VERTICES {
        return SIDE_UNSURE;
    }
    const EPS: f64 = f64::EPSILON;
    let mut nv = [0.0f64; MAX_CELL_VERTICES];
    let (mut lp, mut lq): (f64, f64) = (0.0, 0.0);
    let (mut nmin, mut nmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, v) in c.vertices.iter().enumerate() {
        let n = d(v, p, q);
        nv[k] = n;
        nmin = nmin.min(n);
        nmax = nmax.max(n);
        lp = lp.max(linf(&(p - v)));
        lq = lq.max(linf(&(q - v)));
    }
    let m = ON_LINE_TOL * lp * lq + 16.0 * EPS * lp * lq + 32.0 * EPS * c.xmax * (lp + lq);
    if !m.is_finite() || !nmin.is_finite() || !nmax.is_finite() {
        return SIDE_UNSURE;
    }
    if nmin > 2.0 * m {
        return SIDE_POS;
    }
    if nmax < -2.0 * m {
        return SIDE_NEG;
    }
    if c.lmin <= 0.0 {
        return SIDE_UNSURE;
    }
    let fans_beyond = |sign: f64| {
        c.fans.iter().all(|&i| {
            let top = (sign * nv[0]).max(sign * nv[i]).max(sign * nv[i + 1]);
            c.lmin * top > 4.0 * m
        })
    };
    if nmin >= -m && fans_beyond(1.0) {
        return SIDE_POS;
    }
    if nmax <= m && fans_beyond(-1.0) {
        return SIDE_NEG;
    }
    SIDE_UNSURE
}

impl Leaf {
    /// The value of [`Leaf::eval`] on every point of a cell, from the sides of its edge lines
    /// on the cell ([`segment_side`], indexed by knot pair).
    #[inline]
    fn classify(&self, sides: &[u8; 10]) -> u8 {
        if self.inv == 0.0 {
            return LEAF_ZERO;
        }
        let mut pass = true;
        for (k, (_, _, s)) in self.edges.iter().enumerate() {
            let side = sides[self.pairs[k] as usize];
            // `s` turns the canonical orientation into the leaf's inside.
            let (inside, outside) = if *s > 0.0 {
                (SIDE_POS, SIDE_NEG)
            } else {
                (SIDE_NEG, SIDE_POS)
            };
            if side == outside {
                return LEAF_ZERO;
            }
            pass &= side == inside;
        }
        if pass { LEAF_ONE } else { LEAF_POINT }
    }

    /// [`Leaf::eval`] given the leaf's state on the cell of `x`.
    #[inline]
    fn eval_state(&self, state: u8, x: &Vec2, r: &Vec2) -> f64 {
        match state {
            LEAF_ZERO => 0.0,
            LEAF_ONE => self.inv,
            _ => self.eval(x, r),
        }
    }
}

/// One recursion level: the triple W, its determinant and barycentric gradients.
#[derive(Clone, Copy, Debug)]
struct Level {
    w: [Vec2; 3],
    dw: f64,
    glam: [Vec2; 3],
}

impl Level {
    fn new(w: [Vec2; 3]) -> Level {
        let (_, glam) = barycentric(&w[0], &w);
        Level {
            w,
            dw: d(&w[0], &w[1], &w[2]),
            glam,
        }
    }
    #[inline]
    fn lambda(&self, x: &Vec2) -> [f64; 3] {
        let w = &self.w;
        [
            d(x, &w[1], &w[2]) / self.dw,
            d(&w[0], x, &w[2]) / self.dw,
            d(&w[0], &w[1], x) / self.dw,
        ]
    }
}

#[derive(Clone, Debug)]
struct Linear {
    level: Option<Level>,
    leaves: [Leaf; 3],
}

/// A quadratic simplex spline with its recursion tree precomputed (the choice of W per subset,
/// barycentric gradients, leaf determinants), so that evaluation is pure arithmetic.
/// Produces exactly the values of [`simplex_spline`].
#[derive(Clone, Debug)]
pub struct QuadraticPlan {
    level: Option<Level>,
    kids: Vec<Linear>,
    lo: Vec2,
    hi: Vec2,
}

impl QuadraticPlan {
    pub fn new(knots: &[Vec2; 5]) -> QuadraticPlan {
        let (mut lo, mut hi) = (knots[0], knots[0]);
        for k in &knots[1..] {
            lo = lo.inf(k);
            hi = hi.sup(k);
        }
        let full = 0b11111u32;
        let Some(w) = best_triple(knots, full) else {
            return QuadraticPlan {
                level: None,
                kids: Vec::new(),
                lo,
                hi,
            };
        };
        let level = Level::new([knots[w[0]], knots[w[1]], knots[w[2]]]);
        let kids = (0..3)
            .map(|i| {
                let mask = full & !(1 << w[i]);
                let idx: Vec<usize> = (0..5).filter(|j| mask & (1 << j) != 0).collect();
                let sub: Vec<Vec2> = idx.iter().map(|&j| knots[j]).collect();
                match best_triple(&sub, 0b1111) {
                    None => Linear {
                        level: None,
                        leaves: [Leaf::new([sub[0], sub[1], sub[2]]); 3],
                    },
                    Some(w2) => {
                        let lvl = Level::new([sub[w2[0]], sub[w2[1]], sub[w2[2]]]);
                        let leaves = [0, 1, 2].map(|k| {
                            let m = 0b1111u32 & !(1 << w2[k]);
                            let t: Vec<usize> = (0..4)
                                .filter(|j| m & (1 << j) != 0)
                                .map(|j| idx[j])
                                .collect();
                            Leaf::with_ids(
                                [knots[t[0]], knots[t[1]], knots[t[2]]],
                                [t[0], t[1], t[2]],
                            )
                        });
                        Linear {
                            level: Some(lvl),
                            leaves,
                        }
                    }
                }
            })
            .collect();
        QuadraticPlan {
            level: Some(level),
            kids,
            lo,
            hi,
        }
    }

    /// True if `x` can be in the support (closed bounding box of the knots).
    #[inline]
    pub fn may_contain(&self, x: &Vec2) -> bool {
        x.x >= self.lo.x && x.x <= self.hi.x && x.y >= self.lo.y && x.y <= self.hi.y
    }

    pub fn eval(&self, x: &Vec2) -> Jet2 {
        self.eval_dir(x, &Vec2::new(1.0, 0.0))
    }

    /// Evaluation with the half-open rule in direction `r` (see [`in_half_open_dir`]).
    pub fn eval_dir(&self, x: &Vec2, r: &Vec2) -> Jet2 {
        let Some(level) = &self.level else {
            return Jet2::ZERO;
        };
        if !self.may_contain(x) {
            return Jet2::ZERO;
        }
        let lam = level.lambda(x);
        let mut out = Jet2::ZERO;
        for (i, kid) in self.kids.iter().enumerate() {
            let Some(l1) = &kid.level else { continue };
            let m = [
                kid.leaves[0].eval(x, r),
                kid.leaves[1].eval(x, r),
                kid.leaves[2].eval(x, r),
            ];
            if m == [0.0; 3] {
                continue;
            }
            let lam1 = l1.lambda(x);
            let v1 = lam1[0] * m[0] + lam1[1] * m[1] + lam1[2] * m[2];
            let g1 = l1.glam[0] * m[0] + l1.glam[1] * m[1] + l1.glam[2] * m[2];
            out.value += lam[i] * v1;
            out.grad += 2.0 * level.glam[i] * v1;
            out.hess += 2.0 * level.glam[i] * g1.transpose();
        }
        out.hess = 0.5 * (out.hess + out.hess.transpose());
        out
    }

    /// False if the cell `c` is clear of the knots' closed bounding box by more than the
    /// round-off of its points (then the spline is zero at all of them).
    pub fn may_meet_cell(&self, c: &CellShape) -> bool {
        let gap = 16.0 * f64::EPSILON * c.xmax;
        self.level.is_some()
            && !(c.hi.x + gap < self.lo.x
                || c.lo.x - gap > self.hi.x
                || c.hi.y + gap < self.lo.y
                || c.lo.y - gap > self.hi.y)
    }

    /// The state of every leaf on a cell from the sides of the knot pairs' lines there
    /// (`sides[k]`: [`segment_side`] of pair `k` of [`knot_pairs`] of its knots), or `None` if the spline is zero at
    /// every point of the cell. `parent`: the states on a region holding the cell (its
    /// triangle); only its [`LEAF_POINT`] leaves are classified again.
    pub fn classify_cell(
        &self,
        sides: &[u8; 10],
        parent: Option<&CellLeaves>,
    ) -> Option<CellLeaves> {
        self.level.as_ref()?;
        let mut out = [[LEAF_ZERO; 3]; 3];
        let mut any = false;
        for (i, kid) in self.kids.iter().enumerate() {
            if kid.level.is_none() {
                continue;
            }
            for k in 0..3 {
                out[i][k] = match parent {
                    Some(p) if p[i][k] != LEAF_POINT => p[i][k],
                    _ => kid.leaves[k].classify(sides),
                };
                any |= out[i][k] != LEAF_ZERO;
            }
        }
        any.then_some(out)
    }

    /// Bit mask of the knot pairs on the edges of the [`LEAF_POINT`] leaves of `st`: the lines
    /// a [`QuadraticPlan::classify_cell`] with parent `st` reads.
    pub fn unsure_pairs(&self, st: &CellLeaves) -> u16 {
        let mut mask = 0u16;
        for (i, kid) in self.kids.iter().enumerate() {
            if kid.level.is_none() {
                continue;
            }
            for k in 0..3 {
                if st[i][k] == LEAF_POINT {
                    for &p in &kid.leaves[k].pairs {
                        mask |= 1 << p;
                    }
                }
            }
        }
        mask
    }

    /// [`QuadraticPlan::eval_dir`] at a point `x` of a cell with leaf states `leaves` (from
    /// [`QuadraticPlan::classify_cell`]): the same operations, so the same jet bit for bit.
    pub fn eval_dir_cell(&self, x: &Vec2, r: &Vec2, leaves: &CellLeaves) -> Jet2 {
        let Some(level) = &self.level else {
            return Jet2::ZERO;
        };
        if !self.may_contain(x) {
            return Jet2::ZERO;
        }
        let lam = level.lambda(x);
        let mut out = Jet2::ZERO;
        for (i, kid) in self.kids.iter().enumerate() {
            let Some(l1) = &kid.level else { continue };
            let st = &leaves[i];
            let m = [
                kid.leaves[0].eval_state(st[0], x, r),
                kid.leaves[1].eval_state(st[1], x, r),
                kid.leaves[2].eval_state(st[2], x, r),
            ];
            if m == [0.0; 3] {
                continue;
            }
            let lam1 = l1.lambda(x);
            let v1 = lam1[0] * m[0] + lam1[1] * m[1] + lam1[2] * m[2];
            let g1 = l1.glam[0] * m[0] + l1.glam[1] * m[1] + l1.glam[2] * m[2];
            out.value += lam[i] * v1;
            out.grad += 2.0 * level.glam[i] * v1;
            out.hess += 2.0 * level.glam[i] * g1.transpose();
        }
        out.hess = 0.5 * (out.hess + out.hess.transpose());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    /// Paper Fig. 2 (knots of 2c corrected, dms.md §1.5); values from the notes' independent check.
    #[test]
    fn fig2_values() {
        let a = [v(0.2, 0.2), v(0.7, 0.2), v(0.5, 0.6)];
        let j = simplex_spline(&a, &v(0.5, 0.4));
        assert!(close(j.value, 5.0, 1e-12));
        let b = [v(0.2, 0.2), v(0.6, 0.7), v(0.3, 0.6), v(0.7, 0.1)];
        let j = simplex_spline(&b, &v(0.5, 0.4));
        assert!(close(j.value, 1.633393829401, 1e-10));
        assert!(close(j.grad.x, -10.889292196, 1e-8) && close(j.grad.y, -1.814882033, 1e-8));
        let j = simplex_spline(&b, &v(0.45, 0.35));
        assert!(close(j.value, 1.642036124795, 1e-10));
        assert!(close(j.grad.x, 1.642036125, 1e-8) && close(j.grad.y, 8.210180624, 1e-8));
        let c = [
            v(0.2, 0.2),
            v(0.6, 0.1),
            v(0.9, 0.3),
            v(0.7, 0.7),
            v(0.4, 0.6),
        ];
        let cases = [
            (
                v(0.5, 0.4),
                1.016988171787,
                [5.2885607684, -0.8589346670],
                [-84.28991030, -1.92109232, -63.33253949],
            ),
            (
                v(0.45, 0.35),
                0.713675213675,
                [5.2991452991, 0.6837606838],
                [1.70940171, 32.47863248, -49.57264957],
            ),
            (
                v(0.6, 0.3),
                0.912836389617,
                [-2.9483210288, 5.2822100500],
                [-84.28991030, -1.92109232, -63.33253949],
            ),
        ];
        for (p, m, g, h) in cases {
            let j = simplex_spline(&c, &p);
            assert!(close(j.value, m, 1e-10), "{} vs {m}", j.value);
            assert!(
                close(j.grad.x, g[0], 1e-8) && close(j.grad.y, g[1], 1e-8),
                "{:?}",
                j.grad
            );
            let h3 = j.hess3();
            for k in 0..3 {
                assert!(close(h3[k], h[k], 1e-7), "{h3:?} vs {h:?}");
            }
        }
    }

    /// Midpoint-rule integral on a fine grid: ∫M = 1/((n+1)(n+2)).
    #[test]
    fn integrals() {
        let c = [
            v(0.2, 0.2),
            v(0.6, 0.1),
            v(0.9, 0.3),
            v(0.7, 0.7),
            v(0.4, 0.6),
        ];
        for (n, knots) in [(0usize, &c[..3]), (1, &c[..4]), (2, &c[..])] {
            let m = 600;
            let hh = 1.0 / m as f64;
            let mut s = 0.0;
            for i in 0..m {
                for j in 0..m {
                    let p = v((i as f64 + 0.5) * hh, (j as f64 + 0.5) * hh);
                    s += simplex_spline(knots, &p).value * hh * hh;
                }
            }
            let exact = 1.0 / ((n + 1) * (n + 2)) as f64;
            assert!(
                (s - exact).abs() < 2e-3 * exact.max(0.1),
                "n={n}: {s} vs {exact}"
            );
        }
    }

    /// Finite differences of value and gradient against the exact gradient and Hessian.
    #[test]
    fn derivatives_match_finite_differences() {
        let c = [
            v(0.2, 0.2),
            v(0.6, 0.1),
            v(0.9, 0.3),
            v(0.7, 0.7),
            v(0.4, 0.6),
        ];
        let h = 1e-6;
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        while checked < 200 {
            let p = v(0.2 + 0.7 * next(), 0.1 + 0.6 * next());
            let j = simplex_spline(&c, &p);
            if j.value == 0.0 {
                continue;
            }
            // Skip points within 10h of a knot line (pieces change there).
            let mut near = false;
            for a in 0..5 {
                for b in a + 1..5 {
                    let e = c[b] - c[a];
                    let dist = d(&c[a], &c[b], &p).abs() / e.norm();
                    near |= dist < 1e-4;
                }
            }
            if near {
                continue;
            }
            for k in 0..2 {
                let mut dp = Vec2::zeros();
                dp[k] = h;
                let jp = simplex_spline(&c, &(p + dp));
                let jm = simplex_spline(&c, &(p - dp));
                let g_fd = (jp.value - jm.value) / (2.0 * h);
                assert!((g_fd - j.grad[k]).abs() < 1e-6 * (1.0 + j.grad[k].abs()));
                for l in 0..2 {
                    let h_fd = (jp.grad[l] - jm.grad[l]) / (2.0 * h);
                    assert!((h_fd - j.hess[(l, k)]).abs() < 1e-5 * (1.0 + j.hess[(l, k)].abs()));
                }
            }
            checked += 1;
        }
    }

    /// The precomputed plan gives the same jets as the plain recursion.
    #[test]
    fn plan_matches_recursion() {
        let c = [
            v(0.2, 0.2),
            v(0.6, 0.1),
            v(0.9, 0.3),
            v(0.7, 0.7),
            v(0.4, 0.6),
        ];
        let plan = QuadraticPlan::new(&c);
        for i in 0..40 {
            for j in 0..40 {
                let p = v(0.15 + 0.8 * i as f64 / 39.0, 0.05 + 0.7 * j as f64 / 39.0);
                let a = simplex_spline(&c, &p);
                let b = plan.eval(&p);
                assert!((a.value - b.value).abs() < 1e-13);
                assert!((a.grad - b.grad).norm() < 1e-12);
                assert!((a.hess - b.hess).norm() < 1e-10);
            }
        }
    }

    /// The value does not depend on the knot order (and so not on the choice of W).
    #[test]
    fn independent_of_knot_order() {
        let c = [
            v(0.2, 0.2),
            v(0.6, 0.1),
            v(0.9, 0.3),
            v(0.7, 0.7),
            v(0.4, 0.6),
        ];
        let p = v(0.52, 0.37);
        let base = simplex_spline(&c, &p);
        let mut perm = [0usize, 1, 2, 3, 4];
        // Heap's algorithm over all 120 orderings.
        let mut cnt = [0usize; 5];
        let mut i = 0;
        let mut worst: f64 = 0.0;
        while i < 5 {
            if cnt[i] < i {
                if i % 2 == 0 {
                    perm.swap(0, i)
                } else {
                    perm.swap(cnt[i], i)
                }
                let k: Vec<Vec2> = perm.iter().map(|&j| c[j]).collect();
                let j = simplex_spline(&k, &p);
                worst = worst
                    .max((j.value - base.value).abs())
                    .max((j.hess - base.hess).norm());
                cnt[i] += 1;
                i = 0;
            } else {
                cnt[i] = 0;
                i += 1;
            }
        }
        assert!(worst < 1e-12, "order dependence {worst}");
    }

    /// Half-open triangles of a triangulation tile the plane: every vertex/edge point is in exactly one.
    #[test]
    fn half_open_partition() {
        // 3x3 grid of squares, each split by a "/" diagonal.
        let n = 3;
        let mut tris = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let p = |a: usize, b: usize| v(a as f64 / n as f64, b as f64 / n as f64);
                tris.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                tris.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        for a in 1..3 * n {
            for b in 1..3 * n {
                let p = v(a as f64 / (3 * n) as f64, b as f64 / (3 * n) as f64);
                let count = tris.iter().filter(|t| in_half_open(&p, t)).count();
                assert_eq!(count, 1, "point {p:?}");
            }
        }
        // vertices and edge midpoints
        for a in 1..2 * n {
            for b in 1..2 * n {
                let p = v(a as f64 / (2 * n) as f64, b as f64 / (2 * n) as f64);
                let count = tris.iter().filter(|t| in_half_open(&p, t)).count();
                assert_eq!(count, 1, "point {p:?}");
            }
        }
    }
}
