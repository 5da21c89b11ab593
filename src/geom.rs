//! Planar geometry primitives on the parametric domain.
//!
//! Convention: `d(a, b, c)` is twice the signed area of the triangle (a, b, c), positive when
//! counter-clockwise (dms.md §1.1). Every barycentric coordinate is computed from `d` directly
//! (never as `1 - λ_j - λ_k`) so that points on edges give exact zeros.

pub type Vec2 = nalgebra::Vector2<f64>;

/// Twice the signed area of (a, b, c): det[[1,1,1],[a,b,c]] (paper Eq. 2).
#[inline]
pub fn d(a: &Vec2, b: &Vec2, c: &Vec2) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Signed barycentric coordinates of `p` with respect to (w0, w1, w2) and their (constant) gradients.
#[inline]
pub fn barycentric(p: &Vec2, w: &[Vec2; 3]) -> ([f64; 3], [Vec2; 3]) {
    let dw = d(&w[0], &w[1], &w[2]);
    let l = [
        d(p, &w[1], &w[2]) / dw,
        d(&w[0], p, &w[2]) / dw,
        d(&w[0], &w[1], p) / dw,
    ];
    let g = [
        Vec2::new(w[1].y - w[2].y, w[2].x - w[1].x) / dw,
        Vec2::new(w[2].y - w[0].y, w[0].x - w[2].x) / dw,
        Vec2::new(w[0].y - w[1].y, w[1].x - w[0].x) / dw,
    ];
    (l, g)
}
