//! St. Venant-Kirchhoff plane-stress material of the shell, integrated through the thickness
//! (paper Eq. 23–25).
//!
//! Conventions:
//! * Strains are Cartesian components in the local reference frame (e1, e2) of
//!   [`RefPoint`](super::kinematics::RefPoint), Voigt order [11, 22, 2·12] (engineering shear):
//!   membrane ε = T0ᵀ ½ (a_αβ − A_αβ) T0 (dimensionless), bending κ = −T0ᵀ (b_αβ − B_αβ) T0
//!   (1/L; the minus sign is paper Eq. 21's, so κ11 = −1/R when the surface bends towards +n0
//!   with radius R along e1).
//! * C = E/(1 − ν²) [[1, ν, 0], [ν, 1, 0], [0, 0, (1 − ν)/2]] acts on that Voigt vector and gives
//!   the stress [S11, S22, S12] (second Piola-Kirchhoff, tensor shear).
//! * Membrane resultants n = h C ε (force/length), bending moments m = h³/12 C κ (force), strain
//!   energy per unit reference area W = ½ (nᵀ ε + mᵀ κ) (energy/L²).
//! * Units: whatever the caller uses consistently; E is force/L², h is L.

use crate::error::{Error, Result};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;

/// Isotropic linear-elastic (St. Venant-Kirchhoff) shell material with thickness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellMaterial {
    e: f64,
    nu: f64,
    thickness: f64,
}

impl ShellMaterial {
    /// Young's modulus `e` > 0, Poisson's ratio −1 < `nu` < 0.5, thickness > 0, all finite.
    /// Errors ([`Error::Input`]) name the offending parameter and its value.
    pub fn new(e: f64, nu: f64, thickness: f64) -> Result<ShellMaterial> {
        if !(e.is_finite() && e > 0.0) {
            return Err(Error::Input(format!(
                "shell material: Young's modulus E = {e} must be positive and finite"
            )));
        }
        if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(Error::Input(format!(
                "shell material: Poisson's ratio nu = {nu} must satisfy -1 < nu < 0.5"
            )));
        }
        if !(thickness.is_finite() && thickness > 0.0) {
            return Err(Error::Input(format!(
                "shell material: thickness h = {thickness} must be positive and finite"
            )));
        }
        Ok(ShellMaterial { e, nu, thickness })
    }

    /// Young's modulus E.
    pub fn e(&self) -> f64 {
        self.e
    }
    /// Poisson's ratio ν.
    pub fn nu(&self) -> f64 {
        self.nu
    }
    /// Thickness h.
    pub fn thickness(&self) -> f64 {
        self.thickness
    }

    /// Plane-stress matrix C (Voigt [11, 22, 2·12]).
    pub fn plane_stress(&self) -> Matrix3<f64> {
        let f = self.e / (1.0 - self.nu * self.nu);
        let nu = self.nu;
        Matrix3::new(
            f,
            f * nu,
            0.0,
            f * nu,
            f,
            0.0,
            0.0,
            0.0,
            0.5 * f * (1.0 - nu),
        )
    }

    /// Membrane stiffness h C.
    pub fn membrane_stiffness(&self) -> Matrix3<f64> {
        self.thickness * self.plane_stress()
    }

    /// Bending stiffness h³/12 C.
    pub fn bending_stiffness(&self) -> Matrix3<f64> {
        self.thickness.powi(3) / 12.0 * self.plane_stress()
    }

    /// Flexural rigidity D = E h³ / (12 (1 − ν²)).
    pub fn flexural_rigidity(&self) -> f64 {
        self.e * self.thickness.powi(3) / (12.0 * (1.0 - self.nu * self.nu))
    }

    /// Membrane resultants n = h C ε.
    pub fn membrane_resultants(&self, eps: &V3) -> V3 {
        self.membrane_stiffness() * eps
    }

    /// Bending moments m = h³/12 C κ.
    pub fn bending_moments(&self, kappa: &V3) -> V3 {
        self.bending_stiffness() * kappa
    }

    /// Strain energy per unit reference area W = ½ (nᵀ ε + mᵀ κ).
    pub fn energy_density(&self, eps: &V3, kappa: &V3) -> f64 {
        0.5 * (self.membrane_resultants(eps).dot(eps) + self.bending_moments(kappa).dot(kappa))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_name_the_parameter() {
        for (e, nu, h, name, val) in [
            (0.0, 0.3, 0.1, "Young's modulus E", "0"),
            (-2.0, 0.3, 0.1, "Young's modulus E", "-2"),
            (f64::NAN, 0.3, 0.1, "Young's modulus E", "NaN"),
            (f64::INFINITY, 0.3, 0.1, "Young's modulus E", "inf"),
            (1.0, 0.5, 0.1, "Poisson's ratio nu", "0.5"),
            (1.0, -1.0, 0.1, "Poisson's ratio nu", "-1"),
            (1.0, f64::NAN, 0.1, "Poisson's ratio nu", "NaN"),
            (1.0, 0.3, 0.0, "thickness h", "0"),
            (1.0, 0.3, -0.01, "thickness h", "-0.01"),
            (1.0, 0.3, f64::INFINITY, "thickness h", "inf"),
        ] {
            let msg = ShellMaterial::new(e, nu, h).unwrap_err().to_string();
            assert!(msg.contains(name), "{msg}");
            assert!(msg.contains(&format!("= {val} ")), "{msg}");
        }
        assert!(ShellMaterial::new(1.0, -0.99, 1e-6).is_ok());
        assert!(ShellMaterial::new(1.0, 0.49, 1e-6).is_ok());
    }

    #[test]
    fn resultants_and_energy() {
        let m = ShellMaterial::new(210e3, 0.3, 0.02).unwrap();
        let c = m.plane_stress();
        assert!((c - c.transpose()).norm() == 0.0);
        let f = 210e3 / (1.0 - 0.09);
        assert!((c[(0, 0)] - f).abs() < 1e-9 && (c[(2, 2)] - 0.35 * f).abs() < 1e-9);
        let eps = V3::new(1e-3, -2e-4, 5e-4);
        let kap = V3::new(0.1, 0.2, -0.05);
        let n = m.membrane_resultants(&eps);
        assert!((n - 0.02 * c * eps).norm() <= 1e-15 * n.norm());
        let mm = m.bending_moments(&kap);
        assert!((mm - 0.02f64.powi(3) / 12.0 * c * kap).norm() <= 1e-15 * mm.norm());
        let w = m.energy_density(&eps, &kap);
        assert!((w - 0.5 * (n.dot(&eps) + mm.dot(&kap))).abs() <= 1e-15 * w);
        // Uniaxial curvature: W = ½ D κ².
        let wb = m.energy_density(&V3::zeros(), &V3::new(0.4, 0.0, 0.0));
        assert!((wb - 0.5 * m.flexural_rigidity() * 0.16).abs() <= 1e-14 * wb);
    }
}
