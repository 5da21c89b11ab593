//! Mid-surface kinematics of the rotation-free Kirchhoff-Love shell (paper §3.1, Eq. 13–22).
//!
//! Conventions (every quantity lives on the mid-surface, ζ = 0; dms.md §8):
//! * Parametric coordinates ξ = (ξ1, ξ2). The mid-surface is r(ξ) = Σ_a N_a(ξ) x_a with the
//!   control points x_a ∈ R³ (reference X_a, current x_a). Only the derivatives of N_a enter:
//!   `grads[a] = [N_a,1, N_a,2]`, `hess[a] = [N_a,11, N_a,12, N_a,22]` (the basis-table order
//!   [ξξ, ξη, ηη]).
//! * Covariant basis a_α = r_,α, metric a_αβ = a_α · a_β, ã3 = a1 × a2, unit normal
//!   n = ã3 / |ã3|, curvature (second fundamental form) b_αβ = r_,αβ · n. Reference quantities
//!   are written A_α, A_αβ, n0, B_αβ.
//! * Sign of b: b_αβ > 0 when the surface bends towards +n (its centre of curvature on the +n
//!   side). For a sphere with outward normal, b_αβ = −a_αβ / R.
//! * Local Cartesian frame on the reference mid-surface: e1 = A1 / |A1|, e2 = n0 × e1, e3 = n0
//!   (right-handed, e1 and e2 tangent).
//! * T0 (paper Eq. 17) = J0⁻ᵀ with J0\[α\]\[i\] = A_α · e_i. Its entries are T0\[α\]\[i\] = A^α · e_i
//!   (contravariant basis), so a covariant surface tensor S_αβ has the Cartesian components
//!   S_cart = T0ᵀ S T0 (paper Eq. 19–21). In particular T0ᵀ A T0 = I.
//! * Voigt order for Cartesian strains: [ε11, ε22, 2 ε12] (engineering shear). Covariant
//!   components are packed as [S11, S22, S12] (no factor 2); [`RefPoint::voigt_transform`] Q maps
//!   the latter to the former: ε_voigt = Q [S11, S22, S12].
//! * Strains: membrane ε = ½ (a_αβ − A_αβ), bending κ = −(b_αβ − B_αβ) (paper Eq. 21's minus
//!   sign), both to Cartesian components with T0. With ε(ζ) = ε + ζ κ (ζ along n0, Eq. 13) the
//!   fibres on the side the surface bends towards (the concave side) are compressed.
//! * dA = |A1 × A2| is the reference area per unit parametric area; the caller multiplies by the
//!   parametric quadrature weight.
//! * Units: those of the control points (lengths L). a_α ~ L, a_αβ ~ L², b_αβ ~ L (per unit
//!   parameter²), Cartesian strains dimensionless, Cartesian curvatures 1/L, dA ~ L².

use crate::error::{Error, Result};
use nalgebra::{Matrix2, Matrix3, Vector3};

type V3 = Vector3<f64>;

/// A reference point is rejected when |A1 × A2| ≤ `DEGENERACY_TOL` · |A1| |A2| (the sine of
/// the angle between the tangents), i.e. the parametrisation is singular there.
pub const DEGENERACY_TOL: f64 = 1e-10;

/// Differential geometry of a control-point surface at one parametric point (reference or
/// current configuration). No checks: a collapsed tangent plane gives non-finite `n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// a_1 = r_,1.
    pub a1: V3,
    /// a_2 = r_,2.
    pub a2: V3,
    /// Second derivatives in Voigt order: [r_,11, r_,22, r_,12].
    pub r2: [V3; 3],
    /// ã3 = a1 × a2 (not normalised).
    pub a3: V3,
    /// |ã3|: the area stretch of the parametrisation.
    pub jac: f64,
    /// Unit normal n = ã3 / |ã3|.
    pub n: V3,
}

impl SurfacePoint {
    /// Geometry of r = Σ_a N_a x_a from the derivatives of N_a and the control points.
    ///
    /// # Panics
    /// When `grads`, `hess` and `x` have different lengths.
    pub fn from_control_points(grads: &[[f64; 2]], hess: &[[f64; 3]], x: &[[f64; 3]]) -> Self {
        assert!(
            grads.len() == x.len() && hess.len() == x.len(),
            "shell kinematics: {} gradients, {} Hessians, {} control points",
            grads.len(),
            hess.len(),
            x.len()
        );
        let mut a1 = V3::zeros();
        let mut a2 = V3::zeros();
        let mut r2 = [V3::zeros(); 3];
        for ((g, h), p) in grads.iter().zip(hess).zip(x) {
            let p = V3::new(p[0], p[1], p[2]);
            a1 += g[0] * p;
            a2 += g[1] * p;
            r2[0] += h[0] * p;
            r2[1] += h[2] * p;
            r2[2] += h[1] * p;
        }
        let a3 = a1.cross(&a2);
        let jac = a3.norm();
        SurfacePoint {
            a1,
            a2,
            r2,
            a3,
            jac,
            n: a3 / jac,
        }
    }

    /// Metric a_αβ.
    pub fn metric(&self) -> Matrix2<f64> {
        let a12 = self.a1.dot(&self.a2);
        Matrix2::new(self.a1.dot(&self.a1), a12, a12, self.a2.dot(&self.a2))
    }

    /// Curvature b_αβ = r_,αβ · n.
    pub fn curvature(&self) -> Matrix2<f64> {
        let b = self.curvature_packed();
        Matrix2::new(b[0], b[2], b[2], b[1])
    }

    /// [a11, a22, a12].
    pub(crate) fn metric_packed(&self) -> V3 {
        V3::new(
            self.a1.dot(&self.a1),
            self.a2.dot(&self.a2),
            self.a1.dot(&self.a2),
        )
    }

    /// [b11, b22, b12].
    pub(crate) fn curvature_packed(&self) -> V3 {
        V3::new(
            self.r2[0].dot(&self.n),
            self.r2[1].dot(&self.n),
            self.r2[2].dot(&self.n),
        )
    }
}

/// Reference-configuration data of one quadrature point, computed once from X_a.
#[derive(Clone, Debug, PartialEq)]
pub struct RefPoint {
    surf: SurfacePoint,
    a_packed: V3,
    b_packed: V3,
    e1: V3,
    e2: V3,
    t0: Matrix2<f64>,
    q: Matrix3<f64>,
    da: f64,
}

impl RefPoint {
    /// Precomputes A_αβ, B_αβ, the frame (e1, e2, n0), T0, the Voigt transform and dA.
    ///
    /// Errors: length mismatch or no functions ([`Error::Input`]); non-finite data or a
    /// degenerate tangent plane, |A1 × A2| ≤ [`DEGENERACY_TOL`] |A1| |A2| ([`Error::Mesh`]).
    pub fn new(grads: &[[f64; 2]], hess: &[[f64; 3]], x_ref: &[[f64; 3]]) -> Result<RefPoint> {
        if grads.len() != x_ref.len() || hess.len() != x_ref.len() || x_ref.is_empty() {
            return Err(Error::Input(format!(
                "shell reference point: {} gradients, {} Hessians, {} control points \
                 (need equal, non-zero counts)",
                grads.len(),
                hess.len(),
                x_ref.len()
            )));
        }
        let finite = grads.iter().flatten().all(|v| v.is_finite())
            && hess.iter().flatten().all(|v| v.is_finite())
            && x_ref.iter().flatten().all(|v| v.is_finite());
        if !finite {
            return Err(Error::Mesh(
                "shell reference point: non-finite basis derivative or control point".into(),
            ));
        }
        let surf = SurfacePoint::from_control_points(grads, hess, x_ref);
        let (l1, l2) = (surf.a1.norm(), surf.a2.norm());
        let da = surf.jac;
        if !(da.is_finite() && l1.is_finite() && l2.is_finite()) || da <= DEGENERACY_TOL * l1 * l2 {
            return Err(Error::Mesh(format!(
                "shell reference point: degenerate tangent plane, |A1 x A2| = {da:e} with \
                 |A1| = {l1:e}, |A2| = {l2:e} (sine of the tangent angle must exceed \
                 {DEGENERACY_TOL:e})"
            )));
        }
        let n0 = surf.n;
        let e1 = surf.a1 / l1;
        let e2 = n0.cross(&e1);
        // J0[α][i] = A_α · e_i is lower triangular (A1 · e2 = 0); T0 = J0⁻ᵀ.
        let j0 = Matrix2::new(l1, 0.0, surf.a2.dot(&e1), surf.a2.dot(&e2));
        let t0 = j0
            .try_inverse()
            .ok_or_else(|| Error::Mesh("shell reference point: singular J0".into()))?
            .transpose();
        let b_packed = surf.curvature_packed();
        if !b_packed.iter().all(|v| v.is_finite()) {
            return Err(Error::Mesh(
                "shell reference point: non-finite curvature".into(),
            ));
        }
        Ok(RefPoint {
            a_packed: surf.metric_packed(),
            b_packed,
            e1,
            e2,
            t0,
            q: voigt_transform(&t0),
            da,
            surf,
        })
    }

    /// Reference geometry (A_α, r0_,αβ, n0, |A1 × A2|).
    pub fn surface(&self) -> &SurfacePoint {
        &self.surf
    }
    /// Reference metric A_αβ.
    pub fn metric(&self) -> Matrix2<f64> {
        self.surf.metric()
    }
    /// Reference curvature B_αβ.
    pub fn curvature(&self) -> Matrix2<f64> {
        self.surf.curvature()
    }
    /// e1 = A1 / |A1|.
    pub fn e1(&self) -> V3 {
        self.e1
    }
    /// e2 = n0 × e1.
    pub fn e2(&self) -> V3 {
        self.e2
    }
    /// Reference unit normal n0 = e3.
    pub fn n0(&self) -> V3 {
        self.surf.n
    }
    /// T0 of paper Eq. 17: S_cart = T0ᵀ S_cov T0.
    pub fn t0(&self) -> Matrix2<f64> {
        self.t0
    }
    /// Q with [S_c11, S_c22, 2 S_c12] = Q [S11, S22, S12] for S_cart = T0ᵀ S T0.
    pub fn voigt_transform(&self) -> &Matrix3<f64> {
        &self.q
    }
    /// Reference area element per unit parametric area, |A1 × A2|.
    pub fn da(&self) -> f64 {
        self.da
    }

    /// Cartesian components T0ᵀ S T0 of a covariant surface tensor S_αβ.
    pub fn to_cartesian(&self, s: &Matrix2<f64>) -> Matrix2<f64> {
        self.t0.transpose() * s * self.t0
    }

    /// Covariant membrane strain [E11, E22, E12], E = ½ (a − A).
    pub(crate) fn membrane_packed(&self, cur: &SurfacePoint) -> V3 {
        0.5 * (cur.metric_packed() - self.a_packed)
    }

    /// Covariant bending strain [K11, K22, K12], K = −(b − B).
    pub(crate) fn bending_packed(&self, cur: &SurfacePoint) -> V3 {
        self.b_packed - cur.curvature_packed()
    }

    /// Cartesian membrane strain (Voigt [ε11, ε22, 2ε12]) of the current geometry.
    pub fn membrane_strain(&self, cur: &SurfacePoint) -> V3 {
        self.q * self.membrane_packed(cur)
    }

    /// Cartesian bending strain κ = −T0ᵀ (b − B) T0 (Voigt [κ11, κ22, 2κ12], units 1/L).
    pub fn bending_strain(&self, cur: &SurfacePoint) -> V3 {
        self.q * self.bending_packed(cur)
    }
}

/// Q for T (= T0): row i of the Voigt result from the packed covariant components.
fn voigt_transform(t: &Matrix2<f64>) -> Matrix3<f64> {
    let (t11, t12, t21, t22) = (t[(0, 0)], t[(0, 1)], t[(1, 0)], t[(1, 1)]);
    Matrix3::new(
        t11 * t11,
        t21 * t21,
        2.0 * t11 * t21,
        t12 * t12,
        t22 * t22,
        2.0 * t12 * t22,
        2.0 * t11 * t12,
        2.0 * t21 * t22,
        2.0 * (t11 * t22 + t21 * t12),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shell::testutil::{Rng, bernstein2, taylor};

    fn packed(m: &Matrix2<f64>) -> V3 {
        V3::new(m[(0, 0)], m[(1, 1)], m[(0, 1)])
    }

    #[test]
    fn frame_and_t0_on_random_surface() {
        let mut rng = Rng::new(7);
        let (g, h) = bernstein2(0.3, 0.2);
        let x: Vec<[f64; 3]> = (0..6)
            .map(|_| {
                [
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                ]
            })
            .collect();
        let rp = RefPoint::new(&g, &h, &x).unwrap();
        let (e1, e2, n0) = (rp.e1(), rp.e2(), rp.n0());
        for (u, v, d) in [
            (e1, e1, 1.0),
            (e2, e2, 1.0),
            (n0, n0, 1.0),
            (e1, e2, 0.0),
            (e1, n0, 0.0),
            (e2, n0, 0.0),
        ] {
            assert!((u.dot(&v) - d).abs() < 1e-14);
        }
        assert!((e1.cross(&e2) - n0).norm() < 1e-14);
        let s = rp.surface();
        assert!(s.a1.dot(&n0).abs() < 1e-14 * s.a1.norm());
        // Cartesian metric is the identity.
        let id = rp.to_cartesian(&rp.metric());
        assert!((id - Matrix2::identity()).norm() < 1e-13, "{id}");
        // Voigt transform agrees with T0ᵀ S T0.
        let sm = Matrix2::new(0.3, -0.7, -0.7, 1.1);
        let c = rp.to_cartesian(&sm);
        let v = rp.voigt_transform() * packed(&sm);
        let want = V3::new(c[(0, 0)], c[(1, 1)], 2.0 * c[(0, 1)]);
        assert!((v - want).norm() < 1e-13 * want.norm());
        // dA.
        assert!((rp.da() - s.a1.cross(&s.a2).norm()).abs() < 1e-15);
        // Reference strains vanish.
        assert_eq!(rp.membrane_strain(s), V3::zeros());
        assert_eq!(rp.bending_strain(s), V3::zeros());
    }

    #[test]
    fn sphere_curvature_and_area() {
        // r(θ, φ) = R (sinθ cosφ, sinθ sinφ, cosθ) at (θ0, φ0); outward normal, b = −a / R.
        let (rr, th, ph) = (2.5f64, 0.7f64, 0.4f64);
        let (st, ct, sp, cp) = (th.sin(), th.cos(), ph.sin(), ph.cos());
        let r = V3::new(st * cp, st * sp, ct) * rr;
        let rt = V3::new(ct * cp, ct * sp, -st) * rr;
        let rf = V3::new(-st * sp, st * cp, 0.0) * rr;
        let rtt = -r;
        let rtf = V3::new(-ct * sp, ct * cp, 0.0) * rr;
        let rff = V3::new(-st * cp, -st * sp, 0.0) * rr;
        let (g, h, x) = taylor(&[r, rt, rf, rtt, rtf, rff]);
        let rp = RefPoint::new(&g, &h, &x).unwrap();
        assert!((rp.n0() - r / rr).norm() < 1e-14);
        let want = -rp.metric() / rr;
        assert!((rp.curvature() - want).norm() < 1e-14 * want.norm());
        assert!((rp.da() - rr * rr * st).abs() < 1e-14 * rr * rr);
        // Cartesian curvature −1/R · I (b in Cartesian components = −I / R).
        let bc = rp.to_cartesian(&rp.curvature());
        assert!((bc + Matrix2::identity() / rr).norm() < 1e-14);
    }

    #[test]
    fn degenerate_and_bad_reference_points_are_rejected() {
        let (g, h) = bernstein2(0.3, 0.2);
        // All control points on a line: A1 ∥ A2.
        let x: Vec<[f64; 3]> = (0..6).map(|i| [i as f64, 2.0 * i as f64, 0.5]).collect();
        let e = RefPoint::new(&g, &h, &x).unwrap_err().to_string();
        assert!(e.contains("degenerate"), "{e}");
        // Nearly degenerate (sine 1e-12).
        let mut x2 = x.clone();
        x2[2][2] += 1e-12;
        assert!(RefPoint::new(&g, &h, &x2).is_err());
        let mut x3: Vec<[f64; 3]> = (0..6).map(|i| [i as f64, (i * i) as f64, 0.0]).collect();
        assert!(RefPoint::new(&g, &h, &x3).is_ok());
        x3[1][0] = f64::NAN;
        let e = RefPoint::new(&g, &h, &x3).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
        let e = RefPoint::new(&g[..5], &h, &x).unwrap_err().to_string();
        assert!(e.contains("5 gradients"), "{e}");
    }
}
