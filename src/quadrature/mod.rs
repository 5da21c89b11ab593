//! Quadrature on triangles of the parametric domain.
//!
//! Conventions:
//! * A [`QuadPoint`] is a point `p` in parametric coordinates and a weight `w` that already
//!   includes the area: the weights of any rule on a triangle sum to the triangle's area
//!   (`|d(v0, v1, v2)| / 2`, independent of orientation).
//! * Reference rules ([`triangle_rule`], [`centroid_rule`], ...) are lists of `(λ, w)` with
//!   barycentric coordinates `λ = [λ0, λ1, λ2]` relative to the triangle's vertices in the order
//!   given (`p = λ0 v0 + λ1 v1 + λ2 v2`) and weights summing to 1 (fractions of the area).
//! * "Degree `k`" means exact for all polynomials of total degree `<= k`.
//!
//! Quadratic DMS splines are piecewise quadratics on the cells cut by knot segments, so their
//! Hessians are piecewise constant with thin strips; [`Rule`] selects between the paper's 27-point
//! composite rule, general composite rules, one Gauss rule per triangle, and exact cell-by-cell
//! integration over the knot arrangement ([`cells`]).

pub mod cells;
pub mod rules;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use cells::{
    CellStats, arrangement_cells, arrangement_cells_local, arrangement_cells_with_stats,
    cell_stats, polygon_area,
};
pub use rules::{
    BaryRule, MAX_DEGREE, centroid_rule, gauss_jacobi, gauss_legendre, interior3_rule,
    midpoint3_rule, radon7_rule, reference_rule, triangle_rule,
};

use crate::error::{Error, Result};
use crate::geom::{Vec2, d};

/// Largest number of edge sections `m` accepted by [`Rule::Composite`] (`m²` sub-triangles).
pub const MAX_SUBDIVISION: usize = 1000;

/// A quadrature point in parametric coordinates; `w` includes the area element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadPoint {
    pub p: Vec2,
    pub w: f64,
}

/// The `m²` congruent sub-triangles obtained by dividing every edge of `tri` into `m` equal parts
/// (`m = 0` gives none). Every sub-triangle has the orientation of `tri`.
pub fn subdivide(tri: &[Vec2; 3], m: usize) -> Vec<[Vec2; 3]> {
    let mut out = Vec::with_capacity(m * m);
    if m == 0 {
        return out;
    }
    let mf = m as f64;
    // Lattice point with barycentric coordinates ((m-i-j)/m, i/m, j/m).
    let node = |i: usize, j: usize| -> Vec2 {
        let (a, b, c) = ((m - i - j) as f64 / mf, i as f64 / mf, j as f64 / mf);
        tri[0] * a + tri[1] * b + tri[2] * c
    };
    for j in 0..m {
        for i in 0..(m - j) {
            out.push([node(i, j), node(i + 1, j), node(i, j + 1)]);
            if i + j + 2 <= m {
                out.push([node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)]);
            }
        }
    }
    out
}

/// Map a reference rule onto `tri` and append the points to `out`.
pub fn push_mapped(rule: &[([f64; 3], f64)], tri: &[Vec2; 3], out: &mut Vec<QuadPoint>) {
    let area = 0.5 * d(&tri[0], &tri[1], &tri[2]).abs();
    out.extend(rule.iter().map(|(l, w)| QuadPoint {
        p: tri[0] * l[0] + tri[1] * l[1] + tri[2] * l[2],
        w: w * area,
    }));
}

/// How to integrate over one triangle of the parametric mesh.
///
/// The default, `cells-deg2`, was chosen by `rkdms study basis` (docs/study/basis.md): with plain
/// DMS it is exact for the linear membrane and bending matrices (patch tests pass to 1e-16),
/// while the paper's rule misses them and fails the patch tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Rule {
    /// The paper's rule: 9 sub-triangles (edge trisection) × interior 3-point rule (2/3,1/6,1/6), 27 points.
    Paper,
    /// m² sub-triangles × a degree-`degree` rule on each.
    Composite { m: usize, degree: usize },
    /// One degree-`degree` rule on the whole triangle.
    Gauss { degree: usize },
    /// Exact piecewise integration: the triangle is cut into convex cells by the given knot segments
    /// (see `cells`), each cell fan-triangulated, with a degree-`degree` rule per sub-triangle.
    Cells { degree: usize },
    /// One point per convex knot cell, at the cell's centroid, weighted by its area: exact for
    /// functions linear on every cell (so for the derivatives of quadratic splines that the
    /// patch tests integrate), with about a third of the points of `cells-deg1`.
    CellCentroids,
    /// The points of `gauss-deg<degree>` on the triangle, for a table whose second derivatives
    /// are replaced by their L² projection onto polynomials of degree `order` (0, 1 or 2) on the
    /// triangle, integrated exactly cell by cell (an assumed curvature; see
    /// `basis::table::BasisTable::build`). Values and first derivatives stay exact at the points.
    /// Name `proj<order>-deg<degree>`.
    Projected { order: usize, degree: usize },
}

impl Default for Rule {
    fn default() -> Self {
        Rule::Cells { degree: 2 }
    }
}

impl Rule {
    /// Whether the points depend on the knot segments cutting the triangle.
    pub fn uses_cells(&self) -> bool {
        matches!(self, Rule::Cells { .. } | Rule::CellCentroids)
    }

    /// The order of the projected second derivatives ([`Rule::Projected`]), if any.
    pub fn hessian_projection(&self) -> Option<usize> {
        match *self {
            Rule::Projected { order, .. } => Some(order),
            _ => None,
        }
    }

    /// Error unless the parameters are supported (`degree <= MAX_DEGREE`, `1 <= m <= MAX_SUBDIVISION`).
    pub fn validate(&self) -> Result<()> {
        match *self {
            Rule::Paper | Rule::CellCentroids => Ok(()),
            Rule::Projected { order, degree } => {
                if order > 2 {
                    return Err(Error::Quadrature(format!(
                        "projected rule of order {order}; supported: 0 (constant), 1 (linear) or 2 (quadratic)"
                    )));
                }
                rules::check_degree(degree)
            }
            Rule::Composite { m, degree } => {
                if m == 0 || m > MAX_SUBDIVISION {
                    return Err(Error::Quadrature(format!(
                        "composite rule with m = {m} edge sections; supported: 1..={MAX_SUBDIVISION}"
                    )));
                }
                rules::check_degree(degree)
            }
            Rule::Gauss { degree } | Rule::Cells { degree } => rules::check_degree(degree),
        }
    }

    /// Number of points per triangle, or `None` for [`Rule::Cells`] (depends on the segments).
    pub fn points_per_triangle(&self) -> Result<Option<usize>> {
        self.validate()?;
        Ok(match *self {
            Rule::Paper => Some(27),
            Rule::Composite { m, degree } => Some(m * m * reference_rule(degree)?.len()),
            Rule::Gauss { degree } | Rule::Projected { degree, .. } => {
                Some(reference_rule(degree)?.len())
            }
            Rule::Cells { .. } | Rule::CellCentroids => None,
        })
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rule::Paper => write!(f, "paper"),
            Rule::Composite { m, degree } => write!(f, "sub{m}-deg{degree}"),
            Rule::Gauss { degree } => write!(f, "gauss-deg{degree}"),
            Rule::Cells { degree } => write!(f, "cells-deg{degree}"),
            Rule::CellCentroids => write!(f, "cells-centroid"),
            Rule::Projected { order, degree } => write!(f, "proj{order}-deg{degree}"),
        }
    }
}

impl FromStr for Rule {
    type Err = Error;

    /// Parses the names written by `Display`: `paper`, `sub{m}-deg{d}`, `gauss-deg{d}`, `cells-deg{d}`.
    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::Quadrature(format!(
                "invalid quadrature rule '{s}' ({why}); expected paper, sub<m>-deg<d>, gauss-deg<d>, cells-deg<d>, cells-centroid or proj<k>-deg<d>"
            ))
        };
        let num = |t: &str| -> Result<usize> {
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad(&format!("'{t}' is not a non-negative integer")));
            }
            t.parse()
                .map_err(|_| bad(&format!("'{t}' is out of range")))
        };
        let rule = if s == "paper" {
            Rule::Paper
        } else if s == "cells-centroid" {
            Rule::CellCentroids
        } else if let Some(rest) = s.strip_prefix("gauss-deg") {
            Rule::Gauss { degree: num(rest)? }
        } else if let Some(rest) = s.strip_prefix("proj") {
            let (k, deg) = rest
                .split_once("-deg")
                .ok_or_else(|| bad("missing '-deg<d>'"))?;
            Rule::Projected {
                order: num(k)?,
                degree: num(deg)?,
            }
        } else if let Some(rest) = s.strip_prefix("cells-deg") {
            Rule::Cells { degree: num(rest)? }
        } else if let Some(rest) = s.strip_prefix("sub") {
            let (m, deg) = rest
                .split_once("-deg")
                .ok_or_else(|| bad("missing '-deg<d>'"))?;
            Rule::Composite {
                m: num(m)?,
                degree: num(deg)?,
            }
        } else {
            return Err(bad("unknown name"));
        };
        rule.validate().map_err(|e| bad(&e.to_string()))?;
        Ok(rule)
    }
}

/// Quadrature points of `rule` on `tri` (either orientation), written to `out` (cleared first).
/// `segments` are the knot segments cutting the triangle; only [`Rule::Cells`] uses them.
/// Errors on invalid rule parameters or a degenerate / non-finite triangle.
pub fn points(
    rule: &Rule,
    tri: &[Vec2; 3],
    segments: &[[Vec2; 2]],
    out: &mut Vec<QuadPoint>,
) -> Result<()> {
    out.clear();
    rule.validate()?;
    let area2 = d(&tri[0], &tri[1], &tri[2]);
    if !area2.is_finite() || area2 == 0.0 {
        return Err(Error::Quadrature(format!(
            "degenerate or non-finite triangle ({}, {}), ({}, {}), ({}, {})",
            tri[0].x, tri[0].y, tri[1].x, tri[1].y, tri[2].x, tri[2].y
        )));
    }
    match *rule {
        Rule::Paper => {
            let r = interior3_rule();
            out.reserve(27);
            for sub in subdivide(tri, 3) {
                push_mapped(&r, &sub, out);
            }
        }
        Rule::Composite { m, degree } => {
            let r = reference_rule(degree)?;
            out.reserve(m * m * r.len());
            for sub in subdivide(tri, m) {
                push_mapped(r, &sub, out);
            }
        }
        Rule::Gauss { degree } | Rule::Projected { degree, .. } => {
            push_mapped(reference_rule(degree)?, tri, out)
        }
        Rule::Cells { degree } => cell_points_checked(degree, tri, segments, out, None)?,
        Rule::CellCentroids => {
            let min_area = 0.5e-15 * area2.abs();
            let (origin, cells, _) = arrangement_cells_local(tri, segments);
            for cell in &cells {
                // Polygon centroid from the fan about the first vertex (local coordinates).
                let o = cell[0];
                let (mut a, mut c) = (0.0, Vec2::new(0.0, 0.0));
                for w in cell[1..].windows(2) {
                    let at = 0.5 * d(&o, &w[0], &w[1]);
                    a += at;
                    c += (o + w[0] + w[1]) * (at / 3.0);
                }
                if a.abs() > min_area {
                    out.push(QuadPoint {
                        p: c / a + origin,
                        w: a.abs(),
                    });
                }
            }
        }
    }
    Ok(())
}

/// The points of one knot cell in [`cell_points`].
#[derive(Clone, Debug, Default)]
pub struct CellSpan {
    /// Range of the cell's points in the output list.
    pub points: std::ops::Range<usize>,
    /// The cell's vertices in absolute parametric coordinates (counter-clockwise).
    pub vertices: Vec<Vec2>,
    /// Fan sub-triangles that carry points: `(0, i, i + 1)` indices into `vertices`.
    pub fans: Vec<usize>,
}

/// The points of `cells-deg<degree>` on `tri` (the same points in the same order as [`points`])
/// with the cell each belongs to, so that a basis can resolve what is constant on a cell (which
/// spline piece is active) once per cell. `cells` is cleared first; cells without points are left
/// out.
pub fn cell_points(
    degree: usize,
    tri: &[Vec2; 3],
    segments: &[[Vec2; 2]],
    out: &mut Vec<QuadPoint>,
    cells: &mut Vec<CellSpan>,
) -> Result<()> {
    out.clear();
    cells.clear();
    let rule = Rule::Cells { degree };
    rule.validate()?;
    let area2 = d(&tri[0], &tri[1], &tri[2]);
    if !area2.is_finite() || area2 == 0.0 {
        return Err(Error::Quadrature(format!(
            "degenerate or non-finite triangle ({}, {}), ({}, {}), ({}, {})",
            tri[0].x, tri[0].y, tri[1].x, tri[1].y, tri[2].x, tri[2].y
        )));
    }
    cell_points_checked(degree, tri, segments, out, Some(cells))
}

/// Smallest barycentric coordinate of the points of the degree-`degree` reference rule (> 0 for
/// rules with interior points only): how far inside its fan sub-triangle a cell point lies.
pub fn min_barycentric(degree: usize) -> Result<f64> {
    Ok(reference_rule(degree)?
        .iter()
        .flat_map(|(l, _)| l.iter().copied())
        .fold(f64::INFINITY, f64::min))
}

/// [`Rule::Cells`] on a checked triangle, optionally recording the cells.
fn cell_points_checked(
    degree: usize,
    tri: &[Vec2; 3],
    segments: &[[Vec2; 2]],
    out: &mut Vec<QuadPoint>,
    mut cells: Option<&mut Vec<CellSpan>>,
) -> Result<()> {
    let r = reference_rule(degree)?;
    let area2 = d(&tri[0], &tri[1], &tri[2]);
    let min_area2 = 1e-15 * area2.abs();
    // Local coordinates (relative to `origin`) keep the weights accurate far from (0, 0).
    let (origin, local_cells, _) = arrangement_cells_local(tri, segments);
    for cell in &local_cells {
        let first = out.len();
        let mut fans = Vec::new();
        let o = cell[0];
        for (i, w) in cell[1..].windows(2).enumerate() {
            let sub = [o, w[0], w[1]];
            if d(&sub[0], &sub[1], &sub[2]).abs() > min_area2 {
                let start = out.len();
                push_mapped(r, &sub, out);
                for q in &mut out[start..] {
                    q.p += origin;
                }
                fans.push(i + 1);
            }
        }
        if let Some(cells) = cells.as_deref_mut()
            && out.len() > first
        {
            cells.push(CellSpan {
                points: first..out.len(),
                vertices: cell.iter().map(|v| v + origin).collect(),
                fans,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn integrate(
        rule: &Rule,
        tri: &[Vec2; 3],
        segs: &[[Vec2; 2]],
        f: impl Fn(&Vec2) -> f64,
    ) -> f64 {
        let mut pts = Vec::new();
        points(rule, tri, segs, &mut pts).unwrap();
        pts.iter().map(|q| q.w * f(&q.p)).sum()
    }

    fn general_tri() -> [Vec2; 3] {
        [v(0.3, -0.2), v(1.7, 0.4), v(0.1, 1.3)]
    }

    /// Deterministic xorshift generator.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn subdivide_tiles_the_triangle() {
        let tri = general_tri();
        let area = 0.5 * d(&tri[0], &tri[1], &tri[2]);
        for m in 1..=6 {
            let subs = subdivide(&tri, m);
            assert_eq!(subs.len(), m * m);
            for s in &subs {
                // congruent, same orientation
                let a = 0.5 * d(&s[0], &s[1], &s[2]);
                assert!((a - area / (m * m) as f64).abs() < 1e-15);
            }
            // sub-triangle centroids: barycentric coordinates in (0, 1)
            for s in &subs {
                let c = (s[0] + s[1] + s[2]) / 3.0;
                let (l, _) = crate::geom::barycentric(&c, &tri);
                assert!(l.iter().all(|&x| x > 0.0 && x < 1.0));
            }
        }
        assert!(subdivide(&tri, 0).is_empty());
        // A degree-1 rule on the sub-triangles integrates a quadratic only approximately, but
        // integrating x² via exact sub-rules gives the exact value (the sub-triangles tile).
        let f = |p: &Vec2| p.x * p.x + 3.0 * p.x * p.y - p.y * p.y;
        let exact = integrate(&Rule::Gauss { degree: 2 }, &tri, &[], f);
        let comp = integrate(&Rule::Composite { m: 5, degree: 2 }, &tri, &[], f);
        assert!(((comp - exact) / exact).abs() < 1e-13);
    }

    #[test]
    fn weights_sum_to_area_and_counts() {
        let tri = general_tri();
        let cw = [tri[0], tri[2], tri[1]];
        let area = 0.5 * d(&tri[0], &tri[1], &tri[2]).abs();
        let rules = [
            (Rule::Paper, 27),
            (Rule::Composite { m: 3, degree: 2 }, 27),
            (Rule::Composite { m: 4, degree: 5 }, 16 * 7),
            (Rule::Gauss { degree: 0 }, 1),
            (Rule::Gauss { degree: 7 }, 16),
            (Rule::Gauss { degree: 20 }, 121),
            (Rule::Cells { degree: 2 }, 3),
        ];
        for (rule, n) in &rules {
            for t in [&tri, &cw] {
                let mut pts = Vec::new();
                points(rule, t, &[], &mut pts).unwrap();
                assert_eq!(pts.len(), *n, "{rule}");
                let s: f64 = pts.iter().map(|q| q.w).sum();
                assert!(((s - area) / area).abs() < 1e-14, "{rule}");
                for q in &pts {
                    let (l, _) = crate::geom::barycentric(&q.p, &tri);
                    assert!(l.iter().all(|&x| x > 0.0), "{rule}: point not interior");
                }
            }
            if let Some(k) = rule.points_per_triangle().unwrap() {
                assert_eq!(k, *n);
            }
        }
    }

    #[test]
    fn paper_rule_points() {
        // Interior 3-point rule on each of the 9 trisection sub-triangles.
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let mut pts = Vec::new();
        points(&Rule::Paper, &tri, &[], &mut pts).unwrap();
        assert_eq!(pts.len(), 27);
        assert!(pts.iter().all(|q| (q.w - 0.5 / 27.0).abs() < 1e-16));
        // the first sub-triangle (0,0),(1/3,0),(0,1/3) has the point (2/3,1/6,1/6) -> (1/18, 1/18)
        assert!((pts[0].p - v(1.0 / 18.0, 1.0 / 18.0)).norm() < 1e-16);
        // exact for quadratics, not for cubics
        let q = |p: &Vec2| p.x * p.x;
        assert!((integrate(&Rule::Paper, &tri, &[], q) - 1.0 / 12.0).abs() < 1e-15);
        let c = |p: &Vec2| p.x * p.x * p.x;
        assert!((integrate(&Rule::Paper, &tri, &[], c) - 1.0 / 20.0).abs() > 1e-6);
    }

    #[test]
    fn rules_exact_on_general_triangle() {
        // Monomials in the reference coordinates of a general triangle: compare to i! j!/(i+j+2)! × 2 area.
        let tri = general_tri();
        let area = 0.5 * d(&tri[0], &tri[1], &tri[2]);
        for deg in [1usize, 3, 6, 11] {
            for rule in [
                Rule::Gauss { degree: deg },
                Rule::Composite { m: 2, degree: deg },
                Rule::Cells { degree: deg },
            ] {
                for i in 0..=deg as u32 {
                    let j = deg as u32 - i;
                    let f = |p: &Vec2| {
                        let (l, _) = crate::geom::barycentric(p, &tri);
                        l[1].powi(i as i32) * l[2].powi(j as i32)
                    };
                    let fact = |k: u32| (1..=k).map(f64::from).product::<f64>();
                    let exact = 2.0 * area * fact(i) * fact(j) / fact(i + j + 2);
                    let segs = [[v(0.0, 0.0), v(2.0, 1.0)]];
                    let q = integrate(&rule, &tri, &segs, f);
                    assert!(((q - exact) / exact).abs() < 1e-12, "{rule} i={i} j={j}");
                }
            }
        }
    }

    #[test]
    fn names_round_trip() {
        let rules = [
            Rule::Paper,
            Rule::Composite { m: 3, degree: 7 },
            Rule::Composite { m: 12, degree: 0 },
            Rule::Gauss { degree: 20 },
            Rule::Cells { degree: 2 },
        ];
        let names = [
            "paper",
            "sub3-deg7",
            "sub12-deg0",
            "gauss-deg20",
            "cells-deg2",
        ];
        for (r, n) in rules.iter().zip(names) {
            assert_eq!(r.to_string(), n);
            assert_eq!(n.parse::<Rule>().unwrap(), *r);
        }
        for bad in [
            "",
            "Paper",
            "gauss",
            "gauss-deg",
            "gauss-deg+3",
            "gauss-deg-1",
            "sub3",
            "sub-deg2",
            "sub3-deg",
            "sub0-deg2",
            "cells-deg99",
            "gauss-deg3x",
            "sub3x-deg2",
        ] {
            let e = bad.parse::<Rule>().unwrap_err().to_string();
            assert!(e.contains(&format!("'{bad}'")), "{e}");
        }
        assert_eq!(Rule::default(), Rule::Cells { degree: 2 });
    }

    #[test]
    fn serde_round_trip() {
        let r = Rule::Composite { m: 3, degree: 7 };
        let j = serde_json::to_string(&r).unwrap();
        assert_eq!(j, r#"{"kind":"composite","m":3,"degree":7}"#);
        assert_eq!(serde_json::from_str::<Rule>(&j).unwrap(), r);
        assert_eq!(
            serde_json::to_string(&Rule::Paper).unwrap(),
            r#"{"kind":"paper"}"#
        );
        assert_eq!(
            serde_json::from_str::<Rule>(r#"{"kind":"paper"}"#).unwrap(),
            Rule::Paper
        );
        assert_eq!(
            serde_json::from_str::<Rule>(r#"{"kind":"cells","degree":4}"#).unwrap(),
            Rule::Cells { degree: 4 }
        );
        assert!(serde_json::from_str::<Rule>(r#"{"kind":"gauss","degree":3,"m":2}"#).is_err());
        assert!(serde_json::from_str::<Rule>(r#"{"kind":"simpson"}"#).is_err());
    }

    #[test]
    fn invalid_inputs() {
        let tri = general_tri();
        let mut pts = vec![QuadPoint {
            p: v(0.0, 0.0),
            w: 1.0,
        }];
        assert!(
            points(
                &Rule::Gauss {
                    degree: MAX_DEGREE + 1
                },
                &tri,
                &[],
                &mut pts
            )
            .is_err()
        );
        assert!(pts.is_empty(), "out is cleared");
        assert!(points(&Rule::Composite { m: 0, degree: 2 }, &tri, &[], &mut pts).is_err());
        let flat = [v(0.0, 0.0), v(1.0, 1.0), v(2.0, 2.0)];
        assert!(points(&Rule::Paper, &flat, &[], &mut pts).is_err());
        let nan = [v(0.0, 0.0), v(f64::NAN, 1.0), v(2.0, 0.0)];
        assert!(points(&Rule::Paper, &nan, &[], &mut pts).is_err());
    }

    /// ∫ |x - a| over the reference triangle.
    fn exact_abs_vertical(a: f64) -> f64 {
        a * a / 2.0 - a * a * a / 6.0 + (1.0 - a).powi(3) / 6.0
    }

    #[test]
    fn cells_integrate_a_kink_exactly() {
        // f = |d(p, s0, s1)| = 3 |x - a| on the reference triangle.
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let a = 0.3;
        let seg = [v(a, -1.0), v(a, 2.0)];
        let f = |p: &Vec2| d(p, &seg[0], &seg[1]).abs();
        let exact = 3.0 * exact_abs_vertical(a);
        let cells = integrate(&Rule::Cells { degree: 1 }, &tri, &[seg], f);
        assert!(
            ((cells - exact) / exact).abs() < 1e-14,
            "{cells} vs {exact}"
        );
        for deg in [1usize, 5, 10, 20] {
            let g = integrate(&Rule::Gauss { degree: deg }, &tri, &[], f);
            assert!(
                ((g - exact) / exact).abs() > 1e-6,
                "gauss-deg{deg} unexpectedly exact"
            );
        }
        let p = integrate(&Rule::Paper, &tri, &[], f);
        assert!(((p - exact) / exact).abs() > 1e-6);

        // Diagonal line x + y = c on an affinely mapped triangle; the segment ends inside the
        // triangle (the full-line split still captures the kink of |d| along the whole line).
        let c = 0.55;
        let (s0, s1) = (v(0.9 * c, 0.1 * c), v(0.5 * c, 0.5 * c)); // on x + y = c
        let ma = nalgebra::Matrix2::new(1.3, 0.4, -0.2, 0.9);
        let b = v(2.0, -1.0);
        let map = |q: Vec2| ma * q + b;
        let tri2 = [map(tri[0]), map(tri[1]), map(tri[2])];
        let seg2 = [map(s0), map(s1)];
        let f2 = |p: &Vec2| d(p, &seg2[0], &seg2[1]).abs();
        // |d(q, s0, s1)| = 0.4 c |x + y - c|; ∫_T |x + y - c| = 1/3 - c/2 + c³/3; two factors det A.
        let det = ma.determinant();
        let exact2 = det * det * 0.4 * c * (1.0 / 3.0 - c / 2.0 + c * c * c / 3.0);
        for deg in [1usize, 2, 6] {
            let q = integrate(&Rule::Cells { degree: deg }, &tri2, &[seg2], f2);
            assert!(
                ((q - exact2) / exact2).abs() < 1e-13,
                "cells-deg{deg}: {q} vs {exact2}"
            );
        }
        let g = integrate(&Rule::Gauss { degree: 12 }, &tri2, &[], f2);
        assert!(((g - exact2) / exact2).abs() > 1e-6);
        // One point per cell integrates the kink as well: |d| is linear on both cells.
        let q = integrate(&Rule::CellCentroids, &tri2, &[seg2], f2);
        assert!(
            ((q - exact2) / exact2).abs() < 1e-13,
            "cells-centroid: {q} vs {exact2}"
        );
    }

    /// The centroid rule: one point per convex cell, exact for functions linear on every cell
    /// (many crossing lines), not for quadratics; far fewer points than cells-deg1.
    #[test]
    fn cell_centroids_are_exact_for_cellwise_linear_functions_only() {
        let tri = general_tri();
        let mut rng = Rng(0x0bad_cafe_1234_5678);
        let segs: Vec<[Vec2; 2]> = (0..10)
            .map(|_| {
                let a = v(rng.next() * 2.0 - 0.2, rng.next() * 1.6 - 0.3);
                let b = v(rng.next() * 2.0 - 0.2, rng.next() * 1.6 - 0.3);
                // long enough to cross the whole triangle: |d| kinks along the whole line
                [a + (b - a) * -20.0, a + (b - a) * 20.0]
            })
            .collect();
        let lin = |p: &Vec2| {
            1.0 + p.x - 0.5 * p.y + segs.iter().map(|s| d(p, &s[0], &s[1]).abs()).sum::<f64>()
        };
        let exact = integrate(&Rule::Cells { degree: 4 }, &tri, &segs, lin);
        let q = integrate(&Rule::CellCentroids, &tri, &segs, lin);
        assert!(((q - exact) / exact).abs() < 1e-13, "{q} vs {exact}");
        let quad = |p: &Vec2| p.x * p.x + p.y * p.y;
        let exact = integrate(&Rule::Cells { degree: 4 }, &tri, &segs, quad);
        let q = integrate(&Rule::CellCentroids, &tri, &segs, quad);
        assert!(
            ((q - exact) / exact).abs() > 1e-6,
            "quadratic integrated exactly: {q}"
        );
        let (mut a, mut b) = (Vec::new(), Vec::new());
        points(&Rule::CellCentroids, &tri, &segs, &mut a).unwrap();
        points(&Rule::Cells { degree: 1 }, &tri, &segs, &mut b).unwrap();
        assert!(a.len() < b.len(), "{} vs {}", a.len(), b.len());
        assert_eq!(
            "cells-centroid".parse::<Rule>().unwrap(),
            Rule::CellCentroids
        );
        assert_eq!(Rule::CellCentroids.to_string(), "cells-centroid");
    }

    #[test]
    fn cells_many_lines_additive() {
        // Long segments (through the whole triangle): ∑ |d_k| is linear on every cell, so the
        // arrangement of all lines integrates it exactly = sum of the single-line integrals;
        // ∑ max(0, d_k)² is quadratic on every cell: degree 2 and degree 8 agree.
        let tri = general_tri();
        let mut rng = Rng(0x1234_5678_9abc_def1);
        let segs: Vec<[Vec2; 2]> = (0..12)
            .map(|_| {
                let c = tri[0] * 0.2
                    + tri[1] * 0.4
                    + tri[2] * 0.4
                    + Vec2::new(rng.next() - 0.5, rng.next() - 0.5) * 0.8;
                let a = std::f64::consts::PI * rng.next();
                let u = Vec2::new(a.cos(), a.sin()) * 5.0;
                [c - u, c + u]
            })
            .collect();
        let st = cell_stats(&tri, &segs);
        assert!(st.cells > 12, "{st:?}");
        let f = |p: &Vec2| segs.iter().map(|s| d(p, &s[0], &s[1]).abs()).sum::<f64>();
        let all = integrate(&Rule::Cells { degree: 1 }, &tri, &segs, f);
        let single: f64 = segs
            .iter()
            .map(|s| {
                integrate(&Rule::Cells { degree: 1 }, &tri, &[*s], |p| {
                    d(p, &s[0], &s[1]).abs()
                })
            })
            .sum();
        assert!(((all - single) / single).abs() < 1e-13, "{all} vs {single}");
        let fine = integrate(&Rule::Composite { m: 200, degree: 1 }, &tri, &[], f);
        assert!(((fine - single) / single).abs() < 1e-4);

        let g = |p: &Vec2| {
            segs.iter()
                .map(|s| d(p, &s[0], &s[1]).max(0.0).powi(2))
                .sum::<f64>()
        };
        let q2 = integrate(&Rule::Cells { degree: 2 }, &tri, &segs, g);
        let q8 = integrate(&Rule::Cells { degree: 8 }, &tri, &segs, g);
        assert!(((q2 - q8) / q8).abs() < 1e-13, "{q2} vs {q8}");
    }

    #[test]
    fn cells_random_segments_piecewise_quadratic() {
        // A piecewise quadratic that is smooth except across segments' lines inside each split cell:
        // with 30 random (short) segments the cells rule of degree 2 and 6 agree for a quadratic,
        // and the weights sum to the area.
        let tri = [v(0.0, 0.0), v(1.0, 0.1), v(0.2, 0.9)];
        let area = 0.5 * d(&tri[0], &tri[1], &tri[2]);
        let mut rng = Rng(0xdead_beef_cafe_f00d);
        let segs: Vec<[Vec2; 2]> = (0..30)
            .map(|_| {
                [
                    Vec2::new(rng.next() * 1.2 - 0.1, rng.next() * 1.2 - 0.1),
                    Vec2::new(rng.next() * 1.2 - 0.1, rng.next() * 1.2 - 0.1),
                ]
            })
            .collect();
        let mut pts = Vec::new();
        points(&Rule::Cells { degree: 2 }, &tri, &segs, &mut pts).unwrap();
        let s: f64 = pts.iter().map(|q| q.w).sum();
        assert!(((s - area) / area).abs() < 1e-13);
        assert!(pts.iter().all(|q| q.w > 0.0));
        let quad = |p: &Vec2| 1.0 + p.x - 2.0 * p.y + 3.0 * p.x * p.y - p.y * p.y;
        let exact = integrate(&Rule::Gauss { degree: 2 }, &tri, &[], quad);
        let q = pts.iter().map(|q| q.w * quad(&q.p)).sum::<f64>();
        assert!(((q - exact) / exact).abs() < 1e-13);
        let st = cell_stats(&tri, &segs);
        assert_eq!(st.segments_in, 30);
        assert!(st.cells > 10, "{st:?}");
    }

    #[test]
    fn far_from_origin_weights() {
        let o = v(1000.0, -500.0);
        let h = 1e-3;
        let tri = [o, o + v(h, 0.0), o + v(0.3 * h, 0.8 * h)];
        let area = 0.5 * d(&Vec2::zeros(), &(tri[1] - o), &(tri[2] - o));
        let mut rng = Rng(42);
        let segs: Vec<[Vec2; 2]> = (0..30)
            .map(|_| {
                [
                    o + Vec2::new(rng.next() * 1.4 - 0.2, rng.next() * 1.4 - 0.2) * h,
                    o + Vec2::new(rng.next() * 1.4 - 0.2, rng.next() * 1.4 - 0.2) * h,
                ]
            })
            .collect();
        let mut pts = Vec::new();
        points(&Rule::Cells { degree: 2 }, &tri, &segs, &mut pts).unwrap();
        let s: f64 = pts.iter().map(|q| q.w).sum();
        assert!(((s - area) / area).abs() < 1e-13, "{s} vs {area}");
        assert!(cell_stats(&tri, &segs).cells > 10);
    }
}
