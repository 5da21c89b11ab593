//! Convex cells of a triangle cut by knot segments.
//!
//! A quadratic DMS spline is one polynomial on each cell of the arrangement of its knot segments;
//! integrating cell by cell is therefore exact for a rule of sufficient degree. The cells built
//! here are convex polygons (counter-clockwise) tiling the triangle such that no segment crosses the
//! interior of any cell.
//!
//! Algorithm: start with the triangle as the only cell. For every (deduplicated) segment, clip it
//! to the triangle; for every current cell whose interior the open segment passes through, split
//! that cell by the segment's full supporting line into two convex pieces. Splitting whole cells by
//! full lines over-splits a little (the extension of a segment inside a cell it touches becomes a
//! cell boundary too) but keeps every cell convex and the algorithm simple and robust. Segments
//! are processed longest (clipped) first, so the result does not depend on the input order and a
//! segment ending on a longer one does not split beyond it. Everything is computed relative to
//! `tri[0]` ([`arrangement_cells_local`]) for accuracy far from the coordinate origin.
//!
//! Tolerances: a segment "passes through" a cell when the cell has vertices farther than `tol`
//! from the line on both sides and the open segment overlaps the line's chord through the cell by
//! more than `tol`, with `tol = 1e-12 × (cell bounding-box diagonal) + 16 ε × (coordinate scale)`.
//! Splitting itself uses exact signs (vertices within round-off of the line are shared by both
//! pieces), so the pieces tile their parent up to round-off. Pieces with area below
//! `1e-14 × triangle area` are dropped and counted in [`CellStats::dropped`].

use crate::geom::{Vec2, d};

/// Counts from one [`arrangement_cells_with_stats`] call.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CellStats {
    /// Number of cells returned.
    pub cells: usize,
    /// Segments given by the caller.
    pub segments_in: usize,
    /// Segments left after removing non-finite, zero-length and duplicate segments.
    pub segments_unique: usize,
    /// Unique segments whose clip to the triangle is non-empty.
    pub segments_inside: usize,
    /// Number of cell splits performed.
    pub splits: usize,
    /// Pieces dropped because their area was below `1e-14 ×` the triangle area.
    pub dropped: usize,
}

/// Relative tolerance (× cell diameter) for "the segment passes through the cell's interior".
const REL_TOL: f64 = 1e-12;
/// Pieces smaller than this fraction of the triangle's area are dropped.
const REL_DROP: f64 = 1e-14;

/// Signed area of a polygon (shoelace formula), positive when counter-clockwise.
pub fn polygon_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    if n < 3 {
        return 0.0;
    }
    let o = poly[0];
    (1..n - 1)
        .map(|i| d(&o, &poly[i], &poly[i + 1]))
        .sum::<f64>()
        * 0.5
}

/// Convex cells (counter-clockwise polygons) tiling `tri` such that no segment crosses the interior
/// of any cell. A degenerate (zero-area or non-finite) triangle gives no cells.
pub fn arrangement_cells(tri: &[Vec2; 3], segments: &[[Vec2; 2]]) -> Vec<Vec<Vec2>> {
    arrangement_cells_with_stats(tri, segments).0
}

/// Only the counts of [`arrangement_cells_with_stats`] (e.g. to print the number of cells per triangle).
pub fn cell_stats(tri: &[Vec2; 3], segments: &[[Vec2; 2]]) -> CellStats {
    arrangement_cells_with_stats(tri, segments).1
}

fn bbox_diag(poly: &[Vec2]) -> f64 {
    let (mut lo, mut hi) = (poly[0], poly[0]);
    for p in poly {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (hi - lo).norm()
}

#[inline]
fn cross(u: &Vec2, v: &Vec2) -> f64 {
    u.x * v.y - u.y * v.x
}

/// Unique segments: finite, longer than `min_len`, endpoints ordered lexicographically, duplicates
/// (both endpoints within `min_len`) removed.
fn unique_segments(segments: &[[Vec2; 2]], min_len: f64) -> Vec<[Vec2; 2]> {
    let lex = |a: &Vec2, b: &Vec2| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y));
    let mut segs: Vec<[Vec2; 2]> = segments
        .iter()
        .filter(|s| s.iter().all(|p| p.x.is_finite() && p.y.is_finite()))
        .filter(|s| (s[1] - s[0]).norm() > min_len)
        .map(|s| {
            if lex(&s[0], &s[1]).is_gt() {
                [s[1], s[0]]
            } else {
                *s
            }
        })
        .collect();
    segs.sort_by(|a, b| lex(&a[0], &b[0]).then(lex(&a[1], &b[1])));
    segs.dedup_by(|a, b| (a[0] - b[0]).norm() <= min_len && (a[1] - b[1]).norm() <= min_len);
    segs
}

/// Parameter range `[t0, t1] ⊂ [0, 1]` of the segment `a + t (b - a)` inside the convex CCW polygon
/// (padded by `tol`), or `None` if it is shorter than `tol`.
fn clip_segment(poly: &[Vec2], a: &Vec2, b: &Vec2, tol: f64) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let n = poly.len();
    for i in 0..n {
        let (p, q) = (&poly[i], &poly[(i + 1) % n]);
        let len = (q - p).norm();
        let fa = d(p, q, a) / len;
        let fb = d(p, q, b) / len;
        if fa < -tol && fb < -tol {
            return None;
        }
        if fa < -tol {
            t0 = t0.max((-tol - fa) / (fb - fa));
        } else if fb < -tol {
            t1 = t1.min((-tol - fa) / (fb - fa));
        }
    }
    ((t1 - t0) * (b - a).norm() > tol).then_some((t0, t1))
}

/// Signed distances of the cell's vertices to the line `c0 + τ u` (`u` unit), if the open segment
/// `τ ∈ (0, len)` passes through the open cell (see the module docs for the tolerance).
fn crossing(cell: &[Vec2], c0: &Vec2, u: &Vec2, len: f64, floor: f64) -> Option<Vec<f64>> {
    let tol = REL_TOL * bbox_diag(cell) + floor;
    let s: Vec<f64> = cell.iter().map(|v| cross(u, &(v - c0))).collect();
    let (smin, smax) = s
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    if smax <= tol || smin >= -tol {
        return None;
    }
    // Chord of the line through the cell, as a τ-interval.
    let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = cell.len();
    for i in 0..n {
        let j = (i + 1) % n;
        let (vi, vj) = (&cell[i], &cell[j]);
        if s[i].abs() <= tol {
            let t = u.dot(&(vi - c0));
            tmin = tmin.min(t);
            tmax = tmax.max(t);
        }
        if (s[i] > 0.0 && s[j] < 0.0) || (s[i] < 0.0 && s[j] > 0.0) {
            let q = vi + (vj - vi) * (s[i] / (s[i] - s[j]));
            let t = u.dot(&(q - c0));
            tmin = tmin.min(t);
            tmax = tmax.max(t);
        }
    }
    let (lo, hi) = (tmin.max(0.0), tmax.min(len));
    (hi - lo > tol).then_some(s)
}

/// Remove consecutive (cyclic) vertices closer than `eps`.
fn dedup_cyclic(poly: &mut Vec<Vec2>, eps: f64) {
    poly.dedup_by(|a, b| (*a - *b).norm() <= eps);
    while poly.len() > 1 && (poly[0] - poly[poly.len() - 1]).norm() <= eps {
        poly.pop();
    }
}

/// Split a convex CCW polygon by the line with signed vertex distances `s` (left: `s >= 0`).
/// Vertices with `|s| <= snap` lie on the line and go to both pieces.
fn split(cell: &[Vec2], s: &[f64], snap: f64) -> (Vec<Vec2>, Vec<Vec2>) {
    let n = cell.len();
    let class = |x: f64| {
        if x > snap {
            1
        } else if x < -snap {
            -1
        } else {
            0
        }
    };
    let mut left = Vec::with_capacity(n + 2);
    let mut right = Vec::with_capacity(n + 2);
    for i in 0..n {
        let j = (i + 1) % n;
        let (ci, cj) = (class(s[i]), class(s[j]));
        if ci >= 0 {
            left.push(cell[i]);
        }
        if ci <= 0 {
            right.push(cell[i]);
        }
        if ci * cj < 0 {
            // Canonical endpoint order: the neighbour sharing this edge gets the same point bitwise.
            let (a, b) = if (cell[i].x, cell[i].y) < (cell[j].x, cell[j].y) {
                (i, j)
            } else {
                (j, i)
            };
            let q = cell[a] + (cell[b] - cell[a]) * (s[a] / (s[a] - s[b]));
            left.push(q);
            right.push(q);
        }
    }
    dedup_cyclic(&mut left, snap);
    dedup_cyclic(&mut right, snap);
    (left, right)
}

/// [`arrangement_cells`] together with its counts.
pub fn arrangement_cells_with_stats(
    tri: &[Vec2; 3],
    segments: &[[Vec2; 2]],
) -> (Vec<Vec<Vec2>>, CellStats) {
    let (origin, mut cells, stats) = arrangement_cells_local(tri, segments);
    if stats.splits == 0 && cells.len() == 1 {
        // Unsplit triangle: return the caller's vertices exactly.
        let area2 = d(&tri[0], &tri[1], &tri[2]);
        return (vec![cells_hull(tri, area2).to_vec()], stats);
    }
    for cell in &mut cells {
        for p in cell.iter_mut() {
            *p += origin;
        }
    }
    (cells, stats)
}

/// The cells of [`arrangement_cells`] in coordinates relative to `origin = tri[0]` (returned
/// first): a cell vertex is `origin + v`. Far from the coordinate origin this keeps areas (and hence
/// quadrature weights) accurate to round-off relative to the triangle's size.
pub fn arrangement_cells_local(
    tri: &[Vec2; 3],
    segments: &[[Vec2; 2]],
) -> (Vec2, Vec<Vec<Vec2>>, CellStats) {
    let mut stats = CellStats {
        segments_in: segments.len(),
        ..Default::default()
    };
    let global_area2 = d(&tri[0], &tri[1], &tri[2]);
    if !global_area2.is_finite() || global_area2 == 0.0 {
        return (tri[0], Vec::new(), stats);
    }
    // Work in coordinates relative to tri[0] (accurate intersections far from the origin); the
    // round-off floor of the tolerances still follows the caller's coordinate magnitude.
    let origin = tri[0];
    let coord_scale = tri
        .iter()
        .map(|p| p.x.abs().max(p.y.abs()))
        .fold(0.0, f64::max);
    let floor = 16.0 * f64::EPSILON * coord_scale;
    let local_tri = [Vec2::zeros(), tri[1] - origin, tri[2] - origin];
    let area2 = d(&local_tri[0], &local_tri[1], &local_tri[2]);
    let hull = cells_hull(&local_tri, area2);
    let start = hull.to_vec();
    if area2 == 0.0 || area2.signum() != global_area2.signum() {
        return (origin, Vec::new(), stats);
    }
    let tri_area = 0.5 * area2.abs();
    let tol_tri = REL_TOL * bbox_diag(&start) + floor;
    let min_area = REL_DROP * tri_area;

    let local: Vec<[Vec2; 2]> = segments
        .iter()
        .map(|s| [s[0] - origin, s[1] - origin])
        .collect();
    let segs = unique_segments(&local, tol_tri);
    stats.segments_unique = segs.len();

    // Clip to the triangle; process the longest clipped segments first (fewer over-splits: a
    // segment spanning the triangle splits it once, shorter ones ending on it then only split the
    // cells they reach). The order depends only on the segment set, not on the input order.
    let mut clipped: Vec<(Vec2, Vec2, f64)> = segs
        .iter()
        .filter_map(|seg| {
            let (t0, t1) = clip_segment(&hull, &seg[0], &seg[1], tol_tri)?;
            let dir = seg[1] - seg[0];
            let full = dir.norm();
            Some((seg[0] + dir * t0, dir / full, (t1 - t0) * full))
        })
        .collect();
    clipped.sort_by(|a, b| b.2.total_cmp(&a.2));
    stats.segments_inside = clipped.len();

    let mut cells = vec![start];
    let mut next = Vec::new();
    for (c0, u, len) in &clipped {
        let (c0, u, len) = (*c0, *u, *len);
        next.clear();
        for cell in cells.drain(..) {
            match crossing(&cell, &c0, &u, len, floor) {
                None => next.push(cell),
                Some(s) => {
                    stats.splits += 1;
                    let (l, r) = split(&cell, &s, floor);
                    for piece in [l, r] {
                        if piece.len() >= 3 && polygon_area(&piece) >= min_area {
                            next.push(piece);
                        } else {
                            stats.dropped += 1;
                        }
                    }
                }
            }
        }
        std::mem::swap(&mut cells, &mut next);
    }
    stats.cells = cells.len();
    (origin, cells, stats)
}

/// The triangle as a CCW polygon.
fn cells_hull(tri: &[Vec2; 3], area2: f64) -> [Vec2; 3] {
    if area2 > 0.0 {
        *tri
    } else {
        [tri[0], tri[2], tri[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic xorshift generator for reproducible random tests.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn point(&mut self, lo: f64, hi: f64) -> Vec2 {
            Vec2::new(lo + (hi - lo) * self.next(), lo + (hi - lo) * self.next())
        }
    }

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    /// Checks every cell is CCW and convex (up to a small tolerance), areas sum to the triangle area,
    /// and no segment has a sample point strictly inside any cell.
    pub(crate) fn check_cells(tri: &[Vec2; 3], segments: &[[Vec2; 2]], cells: &[Vec<Vec2>]) {
        check_cells_tol(tri, segments, cells, 1e-13)
    }

    /// [`check_cells`] with a given relative tolerance on the area sum.
    pub(crate) fn check_cells_tol(
        tri: &[Vec2; 3],
        segments: &[[Vec2; 2]],
        cells: &[Vec<Vec2>],
        rel: f64,
    ) {
        let area = 0.5 * d(&tri[0], &tri[1], &tri[2]).abs();
        let diam = bbox_diag(tri);
        let sum: f64 = cells.iter().map(|c| polygon_area(c)).sum();
        assert!(
            ((sum - area) / area).abs() < rel,
            "area sum {sum} vs {area}"
        );
        for c in cells {
            assert!(c.len() >= 3);
            assert!(polygon_area(c) > 0.0);
            let n = c.len();
            for i in 0..n {
                let turn = d(&c[i], &c[(i + 1) % n], &c[(i + 2) % n]);
                assert!(turn >= -1e-12 * diam * diam, "non-convex cell {c:?}");
            }
        }
        let margin = 1e-9 * diam;
        for s in segments {
            for k in 1..400 {
                let p = s[0] + (s[1] - s[0]) * (k as f64 / 400.0);
                for c in cells {
                    let n = c.len();
                    let inside = (0..n).all(|i| {
                        let (a, b) = (&c[i], &c[(i + 1) % n]);
                        d(a, b, &p) / (b - a).norm() > margin
                    });
                    assert!(!inside, "segment {s:?} crosses cell {c:?} at {p:?}");
                }
            }
        }
    }

    #[test]
    fn no_segments_gives_the_triangle() {
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let (cells, st) = arrangement_cells_with_stats(&tri, &[]);
        assert_eq!(cells, vec![tri.to_vec()]);
        assert_eq!(st.cells, 1);
        // clockwise input gives a CCW cell
        let cw = [tri[0], tri[2], tri[1]];
        let cells = arrangement_cells(&cw, &[]);
        assert_eq!(cells.len(), 1);
        assert!(polygon_area(&cells[0]) > 0.0);
        // degenerate triangle
        assert!(arrangement_cells(&[v(0.0, 0.0), v(1.0, 1.0), v(2.0, 2.0)], &[]).is_empty());
    }

    #[test]
    fn segments_outside_or_on_edges_do_nothing() {
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let segs = [
            [v(2.0, 2.0), v(3.0, 2.0)],  // outside
            [v(-1.0, 0.0), v(2.0, 0.0)], // along edge y = 0
            [v(0.0, 0.2), v(0.0, 0.7)],  // along edge x = 0
            [v(1.0, 0.0), v(0.0, 1.0)],  // the hypotenuse
            [v(0.5, 0.5), v(1.0, 1.0)],  // touches a vertex... of the hypotenuse only
            [v(0.3, 0.3), v(0.3, 0.3)],  // zero length
        ];
        let (cells, st) = arrangement_cells_with_stats(&tri, &segs);
        assert_eq!(cells.len(), 1, "{cells:?}");
        assert_eq!(st.splits, 0);
        assert_eq!(st.segments_unique, 5);
    }

    #[test]
    fn full_line_split_and_duplicates() {
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        // The same vertical line three times (one reversed, one collinear overlapping piece).
        let segs = [
            [v(0.25, -1.0), v(0.25, 0.3)],
            [v(0.25, 0.3), v(0.25, -1.0)],
            [v(0.25, 0.1), v(0.25, 2.0)],
        ];
        let (cells, st) = arrangement_cells_with_stats(&tri, &segs);
        assert_eq!(st.segments_unique, 2);
        assert_eq!(cells.len(), 2);
        assert_eq!(st.splits, 1);
        check_cells(&tri, &segs, &cells);
        let mut areas: Vec<f64> = cells.iter().map(|c| polygon_area(c)).collect();
        areas.sort_by(f64::total_cmp);
        let right = 0.5 * 0.75 * 0.75;
        assert!((areas[1] - right).abs() < 1e-15 && (areas[0] - (0.5 - right)).abs() < 1e-15);
    }

    #[test]
    fn t_junction_does_not_over_split() {
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        // Vertical line x = 0.5 across, then a horizontal segment ending on it from the left.
        let segs = [[v(0.5, -1.0), v(0.5, 2.0)], [v(-1.0, 0.2), v(0.5, 0.2)]];
        let (cells, st) = arrangement_cells_with_stats(&tri, &segs);
        assert_eq!(cells.len(), 3, "{cells:?}");
        assert_eq!(st.splits, 2);
        check_cells(&tri, &segs, &cells);
        // A segment that ends inside the triangle still splits its cell by the full line.
        let segs = [[v(0.1, 0.1), v(0.2, 0.2)]];
        let cells = arrangement_cells(&tri, &segs);
        assert_eq!(cells.len(), 2);
        check_cells(&tri, &segs, &cells);
    }

    #[test]
    fn segment_through_vertex() {
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let segs = [[v(0.0, 0.0), v(1.0, 1.0)]]; // from vertex 0 through the hypotenuse midpoint
        let cells = arrangement_cells(&tri, &segs);
        assert_eq!(cells.len(), 2);
        assert!(cells.iter().all(|c| c.len() == 3));
        check_cells(&tri, &segs, &cells);
    }

    #[test]
    fn random_segments() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for trial in 0..20 {
            let tri = [
                rng.point(-1.0, 1.0),
                rng.point(-1.0, 1.0),
                rng.point(-1.0, 1.0),
            ];
            if d(&tri[0], &tri[1], &tri[2]).abs() < 0.05 {
                continue;
            }
            let segs: Vec<[Vec2; 2]> = (0..30)
                .map(|_| [rng.point(-1.2, 1.2), rng.point(-1.2, 1.2)])
                .collect();
            let (cells, st) = arrangement_cells_with_stats(&tri, &segs);
            assert_eq!(st.cells, cells.len());
            assert!(cells.len() > 1, "trial {trial}");
            check_cells(&tri, &segs, &cells);
        }
        // Far from the origin and tiny.
        let o = v(1000.0, -500.0);
        let h = 1e-3;
        let tri = [o, o + v(h, 0.0), o + v(0.3 * h, 0.8 * h)];
        let segs: Vec<[Vec2; 2]> = (0..30)
            .map(|_| [o + rng.point(-0.2, 1.2) * h, o + rng.point(-0.2, 1.2) * h])
            .collect();
        let cells = arrangement_cells(&tri, &segs);
        assert!(cells.len() > 1);
        // Output vertices are rounded to the global coordinates (ulp(1000) ≈ 1e-13 vs h = 1e-3,
        // so areas are only good to ~1e-10 relative) ...
        check_cells_tol(&tri, &segs, &cells, 1e-9);
        // ... but the local cells are accurate.
        let (origin, local, _) = arrangement_cells_local(&tri, &segs);
        let sum: f64 = local.iter().map(|c| polygon_area(c)).sum();
        let area = 0.5 * d(&Vec2::zeros(), &(tri[1] - origin), &(tri[2] - origin));
        assert!(((sum - area) / area).abs() < 1e-13, "{sum} vs {area}");
    }

    #[test]
    fn concurrent_lines() {
        // Many segments through one interior point: robust handling of near-coincident vertices.
        let tri = [v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
        let c = v(0.3, 0.3);
        let segs: Vec<[Vec2; 2]> = (0..12)
            .map(|k| {
                let a = std::f64::consts::PI * k as f64 / 12.0;
                let u = v(a.cos(), a.sin());
                [c - u * 2.0, c + u * 2.0]
            })
            .collect();
        let (cells, st) = arrangement_cells_with_stats(&tri, &segs);
        assert_eq!(cells.len(), 24, "{st:?}");
        check_cells(&tri, &segs, &cells);
    }
}
