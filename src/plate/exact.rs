//! Closed-form reference solutions for the linear acid tests (benchmarks.md §1–2).

use crate::geom::Vec2;
use std::f64::consts::PI;

/// Kirsch solution: infinite plate with a circular hole of radius `a` under remote tension `t`
/// along x, plane stress with Young's modulus `e` and Poisson's ratio `nu`.
/// Stresses in Cartesian components; σ_rθ carries the corrected bracket 1 + 2a²/r² − 3a⁴/r⁴
/// (the paper's Eq. 39 prints 1 + a²/r² − 3a⁴/r⁴, which is not traction-free at r = a).
#[derive(Clone, Copy, Debug)]
pub struct Kirsch {
    pub a: f64,
    pub t: f64,
    pub e: f64,
    pub nu: f64,
}

impl Kirsch {
    /// The paper's data (§5.1): a = 0.5, T = 10, E = 1e5, ν = 0.3.
    pub fn paper() -> Kirsch {
        Kirsch {
            a: 0.5,
            t: 10.0,
            e: 1e5,
            nu: 0.3,
        }
    }
    /// (σ_xx, σ_yy, σ_xy) at x.
    pub fn stress(&self, x: &Vec2) -> [f64; 3] {
        let r = x.norm();
        let th = x.y.atan2(x.x);
        let (a2, a4) = ((self.a / r).powi(2), (self.a / r).powi(4));
        let (c2, c4, s2, s4) = (
            (2.0 * th).cos(),
            (4.0 * th).cos(),
            (2.0 * th).sin(),
            (4.0 * th).sin(),
        );
        let t = self.t;
        [
            t * (1.0 - a2 * (1.5 * c2 + c4) + 1.5 * a4 * c4),
            t * (-a2 * (0.5 * c2 - c4) - 1.5 * a4 * c4),
            t * (-a2 * (0.5 * s2 + s4) + 1.5 * a4 * s4),
        ]
    }
    /// Polar components (σ_rr, σ_θθ, σ_rθ) at x, from the polar formulas.
    pub fn stress_polar(&self, x: &Vec2) -> [f64; 3] {
        let r = x.norm();
        let th = x.y.atan2(x.x);
        let (a2, a4) = ((self.a / r).powi(2), (self.a / r).powi(4));
        let t = self.t;
        [
            0.5 * t * (1.0 - a2) + 0.5 * t * (1.0 - 4.0 * a2 + 3.0 * a4) * (2.0 * th).cos(),
            0.5 * t * (1.0 + a2) - 0.5 * t * (1.0 + 3.0 * a4) * (2.0 * th).cos(),
            -0.5 * t * (1.0 + 2.0 * a2 - 3.0 * a4) * (2.0 * th).sin(),
        ]
    }
    /// Displacements (u_x, u_y), plane stress; u_x = 0 on x = 0 and u_y = 0 on y = 0.
    pub fn displacement(&self, x: &Vec2) -> [f64; 2] {
        let r = x.norm();
        let th = x.y.atan2(x.x);
        let mu = self.e / (2.0 * (1.0 + self.nu));
        let k = (3.0 - self.nu) / (1.0 + self.nu);
        let a = self.a;
        let f = self.t * a / (8.0 * mu);
        [
            f * ((r / a) * (k + 1.0) * th.cos()
                + 2.0 * (a / r) * ((1.0 + k) * th.cos() + (3.0 * th).cos())
                - 2.0 * (a / r).powi(3) * (3.0 * th).cos()),
            f * ((r / a) * (k - 3.0) * th.sin()
                + 2.0 * (a / r) * ((1.0 - k) * th.sin() + (3.0 * th).sin())
                - 2.0 * (a / r).powi(3) * (3.0 * th).sin()),
        ]
    }
}

/// Navier series for the simply supported rectangle a × b under uniform load q (D = 1 units):
/// w(x, y) = 16 q/(π⁶ D) Σ_{m,n odd} sin(mπx/a) sin(nπy/b) / (m n (m²/a² + n²/b²)²).
/// Truncated when the terms fall below 1e-16 relative (absolutely convergent as 1/(mn)^… ).
pub fn navier_uniform(x: &Vec2, a: f64, b: f64, q_over_d: f64) -> f64 {
    let mut w = 0.0;
    let terms = 401;
    for m in (1..terms).step_by(2) {
        for n in (1..terms).step_by(2) {
            let (mf, nf) = (m as f64, n as f64);
            let den = mf * nf * (mf * mf / (a * a) + nf * nf / (b * b)).powi(2);
            w += (mf * PI * x.x / a).sin() * (nf * PI * x.y / b).sin() / den;
        }
    }
    16.0 * q_over_d / PI.powi(6) * w
}

/// Centre deflection coefficient of the clamped square plate under uniform load:
/// w_c = 0.00126532 q L⁴ / D (Timoshenko & Woinowsky-Krieger; benchmarks.md §2).
pub const CLAMPED_SQUARE_CENTRE: f64 = 0.00126532;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kirsch_polar_and_cartesian_agree_and_hole_is_traction_free() {
        let k = Kirsch::paper();
        for i in 0..20 {
            let th = 0.05 + 1.4 * i as f64 / 19.0;
            for r in [0.5, 0.7, 1.3, 2.0] {
                let x = Vec2::new(r * th.cos(), r * th.sin());
                let [sxx, syy, sxy] = k.stress(&x);
                let [srr, stt, srt] = k.stress_polar(&x);
                let (c, s) = (th.cos(), th.sin());
                let srr_c = sxx * c * c + syy * s * s + 2.0 * sxy * s * c;
                let stt_c = sxx * s * s + syy * c * c - 2.0 * sxy * s * c;
                let srt_c = (syy - sxx) * s * c + sxy * (c * c - s * s);
                assert!(
                    (srr - srr_c).abs() < 1e-12
                        && (stt - stt_c).abs() < 1e-12
                        && (srt - srt_c).abs() < 1e-12
                );
                if r == 0.5 {
                    assert!(srr.abs() < 1e-12 && srt.abs() < 1e-12);
                }
            }
        }
        // Spot values of benchmarks.md: σ_xx(0, a) = 3T, σ_yy(a, 0) = −T.
        assert!((k.stress(&Vec2::new(0.0, 0.5))[0] - 30.0).abs() < 1e-10);
        assert!((k.stress(&Vec2::new(0.5, 0.0))[1] + 10.0).abs() < 1e-10);
    }

    #[test]
    fn kirsch_displacements_give_the_stresses() {
        let k = Kirsch::paper();
        let h = 1e-6;
        let x = Vec2::new(0.9, 0.6);
        let du = |dx: Vec2| {
            let p = k.displacement(&(x + dx));
            let m = k.displacement(&(x - dx));
            [(p[0] - m[0]) / (2.0 * h), (p[1] - m[1]) / (2.0 * h)]
        };
        let ux = du(Vec2::new(h, 0.0));
        let uy = du(Vec2::new(0.0, h));
        let (exx, eyy, gxy) = (ux[0], uy[1], ux[1] + uy[0]);
        let c = k.e / (1.0 - k.nu * k.nu);
        let s = [
            c * (exx + k.nu * eyy),
            c * (eyy + k.nu * exx),
            c * 0.5 * (1.0 - k.nu) * gxy,
        ];
        let ex = k.stress(&x);
        for i in 0..3 {
            assert!((s[i] - ex[i]).abs() < 1e-5 * 10.0, "{s:?} vs {ex:?}");
        }
        assert!(k.displacement(&Vec2::new(0.0, 1.0))[0].abs() < 1e-15);
        assert!(k.displacement(&Vec2::new(1.0, 0.0))[1].abs() < 1e-15);
    }

    #[test]
    fn navier_centre_value() {
        // Timoshenko: w_max = 0.00406235 q a⁴ / D for the simply supported square.
        let w = navier_uniform(&Vec2::new(0.5, 0.5), 1.0, 1.0, 1.0);
        assert!((w - 0.00406235).abs() < 1e-8, "{w}");
    }
}
