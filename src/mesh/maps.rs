//! Geometry maps from a polygonal parametric domain onto a curved physical domain.
//!
//! # The plate-with-hole map
//!
//! The quarter plate with a circular hole (hole radius `a` centred at the origin, square side
//! `L`, symmetry edges on the axes) is meshed in the parametric PENTAGON
//!
//! ```text
//! P = polygon (a,0), (L,0), (L,L), (0,L), (0,a)
//! ```
//!
//! i.e. the quarter plate whose hole arc is replaced by the chord from (a,0) to (0,a).
//! [`PlateHoleMap`] maps `P` onto the physical quarter plate. In polar coordinates `(r, θ)` about
//! the origin the chord is `r_c(θ) = a / (cos θ + sin θ)` and the map is
//!
//! ```text
//! r' = r + (a − r_c(θ)) · w(s),   s = clamp((r1 − r) / (r1 − r_c(θ)), 0, 1),   θ' = θ,
//! w(s) = 6 s⁵ − 15 s⁴ + 10 s³      (C² smoothstep: w(0)=0, w(1)=1, w'=w''=0 at both ends)
//! ```
//!
//! so that
//! * the chord (`s = 1`) goes onto the arc `|X| = a`,
//! * everything with `r ≥ r1` (`s = 0`) is the identity — in particular the outer edges `x = L`,
//!   `y = L` (which have `r ≥ L > r1`) are untouched,
//! * the symmetry edges `θ = 0` and `θ = π/2` stay on the axes (θ is unchanged).
//!
//! **This map is our own choice**: the mapping behind the paper's Fig. 13 is not given. It is
//! C² across the circle `r = r1` and C^∞ elsewhere in `P` (the origin, where polar coordinates are
//! singular, is outside `P`), so a C¹ spline basis can represent it well — unlike e.g. a map that
//! is piecewise defined on the two halves `x ≥ y`, `x ≤ y` with a kink along the diagonal.
//!
//! The Jacobian determinant is `det J = (r'/r) · ∂r'/∂r` with
//! `∂r'/∂r = 1 − (a − r_c) w'(s) / (r1 − r_c)`. Since `max w' = 15/8` and `(a − r_c)/(r1 − r_c)`
//! is largest at θ = π/4 (`r_c = a/√2`), the map is a diffeomorphism of `P` iff
//! `15/8 · (a − a/√2) < r1 − a/√2`; [`PlateHoleMap::with_r1`] checks this.

use crate::error::{Error, Result};
use crate::geom::Vec2;
use nalgebra::Matrix2;

/// Smooth map from the parametric pentagon onto the quarter plate with a circular hole
/// (see the [module documentation](self) for the formula and its conventions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlateHoleMap {
    /// Hole radius.
    pub a: f64,
    /// Side length of the (quarter) plate.
    pub l: f64,
    /// Radius beyond which the map is the identity (`a < r1 < l`).
    pub r1: f64,
}

/// C² quintic smoothstep and its derivative.
#[inline]
fn smoothstep(s: f64) -> (f64, f64) {
    if s <= 0.0 {
        (0.0, 0.0)
    } else if s >= 1.0 {
        (1.0, 0.0)
    } else {
        let s2 = s * s;
        let w = s2 * s * (10.0 + s * (-15.0 + 6.0 * s));
        let dw = 30.0 * s2 * (1.0 - s) * (1.0 - s);
        (w, dw)
    }
}

impl PlateHoleMap {
    /// The map with the default blending radius `r1 = (a + l) / 2`.
    pub fn new(a: f64, l: f64) -> Result<Self> {
        Self::with_r1(a, l, 0.5 * (a + l))
    }

    /// The map with an explicit blending radius. Requires `0 < a < r1 < l` and the injectivity
    /// condition `15/8 · (a − a/√2) < r1 − a/√2` (see the module documentation).
    pub fn with_r1(a: f64, l: f64, r1: f64) -> Result<Self> {
        if !(a.is_finite() && l.is_finite() && r1.is_finite() && 0.0 < a && a < r1 && r1 < l) {
            return Err(Error::Input(format!(
                "plate-with-hole map needs 0 < a < r1 < L, got a = {a}, r1 = {r1}, L = {l}"
            )));
        }
        let rc = a / std::f64::consts::SQRT_2;
        if 1.875 * (a - rc) >= r1 - rc {
            return Err(Error::Input(format!(
                "plate-with-hole map with a = {a}, r1 = {r1} is not injective: need \
                 r1 > {:.6} (i.e. L > {:.6} with the default r1)",
                rc + 1.875 * (a - rc),
                2.0 * (rc + 1.875 * (a - rc)) - a
            )));
        }
        Ok(Self { a, l, r1 })
    }

    /// The vertices of the parametric pentagon, counter-clockwise:
    /// (a,0), (L,0), (L,L), (0,L), (0,a).
    pub fn pentagon(&self) -> [Vec2; 5] {
        pentagon(self.a, self.l)
    }

    /// True if `p` lies in the closed parametric pentagon (within a relative tolerance).
    pub fn in_domain(&self, p: &Vec2) -> bool {
        let tol = 1e-12 * self.l;
        p.x >= -tol
            && p.y >= -tol
            && p.x <= self.l + tol
            && p.y <= self.l + tol
            && p.x + p.y >= self.a - tol
    }

    /// Physical position `X(ξ)` and Jacobian `J[(i, j)] = ∂X_i/∂ξ_j` at the parametric point `p`.
    /// Points with `|p| ≥ r1` are returned unchanged with `J = I`.
    pub fn eval(&self, p: &Vec2) -> (Vec2, Matrix2<f64>) {
        let r = p.norm();
        if r >= self.r1 || r == 0.0 {
            return (*p, Matrix2::identity());
        }
        let (c, s_) = (p.x / r, p.y / r);
        let er = Vec2::new(c, s_);
        let et = Vec2::new(-s_, c);
        let cs = c + s_;
        // The chord radius and its θ-derivative.
        let rc = self.a / cs;
        let drc = self.a * (s_ - c) / (cs * cs);
        let den = self.r1 - rc;
        let s = (self.r1 - r) / den;
        let (w, dw) = smoothstep(s);
        let ds_dr = -1.0 / den;
        let ds_dt = s * drc / den;
        let rp = r + (self.a - rc) * w;
        let drp_dr = 1.0 + (self.a - rc) * dw * ds_dr;
        let drp_dt = -drc * w + (self.a - rc) * dw * ds_dt;
        // X = r' e_r;  dX = e_r (r'_r dr + r'_θ dθ) + r' e_θ dθ,  dr = e_r·dξ,  dθ = e_θ·dξ / r.
        let jac = drp_dr * er * er.transpose()
            + (drp_dt / r) * er * et.transpose()
            + (rp / r) * et * et.transpose();
        (rp * er, jac)
    }

    /// Physical position only.
    pub fn map(&self, p: &Vec2) -> Vec2 {
        self.eval(p).0
    }
}

/// The parametric pentagon (a,0), (L,0), (L,L), (0,L), (0,a) (counter-clockwise).
pub fn pentagon(a: f64, l: f64) -> [Vec2; 5] {
    [
        Vec2::new(a, 0.0),
        Vec2::new(l, 0.0),
        Vec2::new(l, l),
        Vec2::new(0.0, l),
        Vec2::new(0.0, a),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_points(m: &PlateHoleMap, k: usize) -> Vec<Vec2> {
        let mut pts = Vec::new();
        for i in 0..=k {
            for j in 0..=k {
                let p = Vec2::new(m.l * i as f64 / k as f64, m.l * j as f64 / k as f64);
                if m.in_domain(&p) {
                    pts.push(p);
                }
            }
        }
        // Points on the chord and just next to it.
        for i in 0..=k {
            let t = i as f64 / k as f64;
            let q = Vec2::new(m.a * (1.0 - t), m.a * t);
            pts.push(q);
            pts.push(q * 1.01);
        }
        pts
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for (a, l) in [(1.0, 4.0), (0.5, 2.0), (1.0, 1.6)] {
            let m = PlateHoleMap::new(a, l).unwrap();
            let h = 1e-6 * l;
            for p in sample_points(&m, 23) {
                let (_, j) = m.eval(&p);
                let mut fd = Matrix2::zeros();
                for k in 0..2 {
                    let mut e = Vec2::zeros();
                    e[k] = h;
                    let col = (m.map(&(p + e)) - m.map(&(p - e))) / (2.0 * h);
                    fd.set_column(k, &col);
                }
                let err = (j - fd).norm() / j.norm();
                assert!(
                    err < 1e-6,
                    "a={a} L={l} p={p:?}: J={j} fd={fd} rel err {err:e}"
                );
            }
        }
    }

    #[test]
    fn positive_jacobian_on_the_pentagon() {
        for (a, l) in [(1.0, 4.0), (1.0, 1.6), (0.3, 1.0)] {
            let m = PlateHoleMap::new(a, l).unwrap();
            for p in sample_points(&m, 60) {
                let (_, j) = m.eval(&p);
                assert!(
                    j.determinant() > 0.0,
                    "det J <= 0 at {p:?} for a={a}, L={l}"
                );
            }
        }
    }

    #[test]
    fn chord_goes_onto_the_arc_and_axes_stay() {
        let m = PlateHoleMap::new(1.0, 4.0).unwrap();
        for i in 0..=50 {
            let t = i as f64 / 50.0;
            let q = Vec2::new(m.a * (1.0 - t), m.a * t);
            let x = m.map(&q);
            assert!((x.norm() - m.a).abs() < 1e-14, "chord point {q:?} -> {x:?}");
            // θ unchanged.
            assert!((x.y.atan2(x.x) - q.y.atan2(q.x)).abs() < 1e-14);
            // Symmetry edges stay on the axes.
            let b = Vec2::new(m.a + (m.l - m.a) * t, 0.0);
            assert_eq!(m.map(&b).y, 0.0);
            let lft = Vec2::new(0.0, m.a + (m.l - m.a) * t);
            assert_eq!(m.map(&lft).x, 0.0);
        }
    }

    #[test]
    fn identity_beyond_r1() {
        let m = PlateHoleMap::new(1.0, 4.0).unwrap();
        for p in sample_points(&m, 40) {
            if p.norm() >= m.r1 {
                let (x, j) = m.eval(&p);
                assert_eq!(x, p);
                assert_eq!(j, Matrix2::identity());
            }
        }
        // Continuity across r = r1 (C² blending: value and Jacobian continuous).
        let th = 0.3f64;
        let e = Vec2::new(th.cos(), th.sin());
        let (xi, ji) = m.eval(&((m.r1 - 1e-7) * e));
        assert!((xi - (m.r1 - 1e-7) * e).norm() < 1e-12);
        assert!((ji - Matrix2::identity()).norm() < 1e-9);
        // Outer edges untouched.
        for i in 0..=10 {
            let p = Vec2::new(m.l, m.l * i as f64 / 10.0);
            assert_eq!(m.map(&p), p);
        }
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        assert!(PlateHoleMap::new(1.0, 0.5).is_err());
        assert!(PlateHoleMap::new(0.0, 1.0).is_err());
        assert!(PlateHoleMap::new(f64::NAN, 1.0).is_err());
        assert!(PlateHoleMap::with_r1(1.0, 4.0, 4.5).is_err());
        // Too thin a blending ring: not injective.
        let e = PlateHoleMap::new(1.0, 1.2).unwrap_err().to_string();
        assert!(e.contains("not injective"), "{e}");
    }
}
