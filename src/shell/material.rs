//! Plane-stress material of the shell, integrated through the thickness: St. Venant-Kirchhoff
//! (paper Eq. 23–25, the default) or, for the membrane only, a Hencky (logarithmic-strain) law.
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
//! * [`MembraneLaw::Hencky`]: membrane energy per reference area W_m = h/2 H:C:H with the
//!   logarithmic strain H = ½ ln(I + 2ε) (ε as a 2×2 tensor; plane stress condenses exactly as in
//!   the linear case because the normal is a principal direction). It agrees with St. Venant-
//!   Kirchhoff to first order and is softer in tension by about 3ε relative (uniaxially S =
//!   E ln λ / λ² against E (λ² − 1)/2). Bending stays linear in κ (m = h³/12 C κ). This is the
//!   strain measure of finite-strain shell codes such as ABAQUS S4R, for comparisons with them.

use crate::error::{Error, Result};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;

/// The membrane strain–stress law (bending is linear in κ for all). Scene files and the CLI
/// spell them `svk`, `hencky` and `biot`. All agree to first order in ε; in tension at strain
/// e = λ − 1 the uniaxial second Piola-Kirchhoff stress (ν = 0) is E (e + e²/2) for svk, E (e − e² + …) for biot and
/// E (e − 5e²/2 + …) for hencky.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MembraneLaw {
    /// n = h C ε with the Green-Lagrange strain ε (paper Eq. 23).
    #[default]
    #[serde(rename = "svk")]
    SaintVenantKirchhoff,
    /// Logarithmic strain: W_m = h/2 H:C:H, H = ½ ln(I + 2ε).
    #[serde(rename = "hencky")]
    Hencky,
    /// Biot strain: W_m = h/2 (U − I):C:(U − I), U = √(I + 2ε) (Hooke's law on the stretch,
    /// as in corotational small-strain shell elements).
    #[serde(rename = "biot")]
    Biot,
}

/// Principal strain measure g(c) of a squared stretch c, with g′ and g″.
#[derive(Clone, Copy)]
enum StrainFunction {
    /// g = ½ ln c (Hencky).
    Logarithmic,
    /// g = √c − 1 (Biot).
    Stretch,
}

impl StrainFunction {
    fn eval(self, c: f64) -> [f64; 3] {
        match self {
            StrainFunction::Logarithmic => [0.5 * c.ln(), 0.5 / c, -0.5 / (c * c)],
            StrainFunction::Stretch => {
                let r = c.sqrt();
                [r - 1.0, 0.5 / r, -0.25 / (c * r)]
            }
        }
    }
}

impl std::fmt::Display for MembraneLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            MembraneLaw::SaintVenantKirchhoff => "svk",
            MembraneLaw::Hencky => "hencky",
            MembraneLaw::Biot => "biot",
        })
    }
}

impl std::str::FromStr for MembraneLaw {
    type Err = Error;
    fn from_str(s: &str) -> Result<MembraneLaw> {
        match s {
            "svk" => Ok(MembraneLaw::SaintVenantKirchhoff),
            "hencky" => Ok(MembraneLaw::Hencky),
            "biot" => Ok(MembraneLaw::Biot),
            other => Err(Error::Input(format!(
                "unknown membrane law '{other}' (expected svk, hencky or biot)"
            ))),
        }
    }
}

/// Isotropic elastic shell material with thickness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellMaterial {
    e: f64,
    nu: f64,
    thickness: f64,
    membrane_law: MembraneLaw,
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
        Ok(ShellMaterial {
            e,
            nu,
            thickness,
            membrane_law: MembraneLaw::default(),
        })
    }

    /// The same material with another membrane law.
    pub fn with_membrane_law(self, membrane_law: MembraneLaw) -> ShellMaterial {
        ShellMaterial {
            membrane_law,
            ..self
        }
    }

    /// The membrane law.
    pub fn membrane_law(&self) -> MembraneLaw {
        self.membrane_law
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

    /// Membrane resultants n = ∂W_m/∂ε (h C ε for St. Venant-Kirchhoff).
    pub fn membrane_resultants(&self, eps: &V3) -> V3 {
        match self.membrane_law {
            MembraneLaw::SaintVenantKirchhoff => self.membrane_stiffness() * eps,
            MembraneLaw::Hencky | MembraneLaw::Biot => self.membrane_response(eps).1,
        }
    }

    /// Membrane energy per reference area W_m, resultants n = ∂W_m/∂ε and tangent ∂n/∂ε at the
    /// Cartesian strain ε (Voigt [ε11, ε22, 2ε12]). For Hencky the energy is NaN when I + 2ε is
    /// not positive definite (a collapsed or inverted surface element).
    pub fn membrane_response(&self, eps: &V3) -> (f64, V3, Matrix3<f64>) {
        match self.membrane_law {
            MembraneLaw::SaintVenantKirchhoff => {
                let cm = self.membrane_stiffness();
                let n = cm * eps;
                (0.5 * n.dot(eps), n, cm)
            }
            MembraneLaw::Hencky => self.isotropic_membrane(eps, StrainFunction::Logarithmic),
            MembraneLaw::Biot => self.isotropic_membrane(eps, StrainFunction::Stretch),
        }
    }

    /// A membrane law W_m = h/2 g:C:g in a principal strain measure g(C) (g_i = g(c_i), c_i the
    /// principal values of C = I + 2ε, i.e. squared principal stretches): the principal
    /// Kirchhoff-like stresses are t = Ē (g_1 + ν g_2, g_2 + ν g_1) (Ē = E/(1 − ν²)), the second
    /// Piola-Kirchhoff stress has principal values s_i = 2 h t_i g′(c_i), and ∂S/∂C follows the
    /// derivative of an isotropic tensor function: the coaxial part from ∂s_i/∂c_j, the rotational
    /// part from (s_1 − s_2)/(c_1 − c_2), taken at its limit for |c_1 − c_2| ≤ 1e-6 c̄ (the quotient
    /// is even in c_1 − c_2, so both forms agree to about 1e-12 there).
    fn isotropic_membrane(&self, eps: &V3, law: StrainFunction) -> (f64, V3, Matrix3<f64>) {
        let (h, nu) = (self.thickness, self.nu);
        let eb = self.e / (1.0 - nu * nu);
        // C = I + 2ε as a tensor.
        let (a, d, b) = (1.0 + 2.0 * eps[0], 1.0 + 2.0 * eps[1], eps[2]);
        let mean = 0.5 * (a + d);
        let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
        let (c1, c2) = (mean + r, mean - r);
        if c2.is_nan() || c2 <= 0.0 {
            return (f64::NAN, V3::repeat(f64::NAN), Matrix3::repeat(f64::NAN));
        }
        let th = 0.5 * b.atan2(0.5 * (a - d));
        let (cs, sn) = (th.cos(), th.sin());
        let n1 = [cs, sn];
        let n2 = [-sn, cs];
        let [g1, dg1, ddg1] = law.eval(c1);
        let [g2, dg2, ddg2] = law.eval(c2);
        let (t1, t2) = (eb * (g1 + nu * g2), eb * (g2 + nu * g1));
        let energy = 0.5 * h * (t1 * g1 + t2 * g2);
        let (s1, s2) = (2.0 * h * t1 * dg1, 2.0 * h * t2 * dg2);
        // Voigt [11, 22, 12] of u ⊗ v + v ⊗ u (halved).
        let sym = |u: &[f64; 2], v: &[f64; 2]| {
            V3::new(u[0] * v[0], u[1] * v[1], 0.5 * (u[0] * v[1] + u[1] * v[0]))
        };
        let p1 = sym(&n1, &n1);
        let p2 = sym(&n2, &n2);
        let p12 = sym(&n1, &n2) * 2.0; // n1⊗n2 + n2⊗n1
        let n = s1 * p1 + s2 * p2;
        // ∂s_i/∂c_j.
        let d11 = 2.0 * h * (eb * dg1 * dg1 + t1 * ddg1);
        let d22 = 2.0 * h * (eb * dg2 * dg2 + t2 * ddg2);
        let d12 = 2.0 * h * eb * nu * dg1 * dg2;
        let rot = if (c1 - c2).abs() <= 1e-6 * mean {
            let [g, dg, ddg] = law.eval(mean);
            let t = eb * (1.0 + nu) * g;
            2.0 * h * (eb * (1.0 - nu) * dg * dg + t * ddg)
        } else {
            (s1 - s2) / (c1 - c2)
        };
        // Column k: dS for dε = unit Voigt vector k (dC = 2 dε as a tensor).
        let mut tan = Matrix3::zeros();
        for k in 0..3 {
            let (x11, x22, x12) = match k {
                0 => (2.0, 0.0, 0.0),
                1 => (0.0, 2.0, 0.0),
                _ => (0.0, 0.0, 1.0),
            };
            // Components of dC in the principal frame.
            let q = |u: &[f64; 2], v: &[f64; 2]| {
                u[0] * v[0] * x11 + u[1] * v[1] * x22 + (u[0] * v[1] + u[1] * v[0]) * x12
            };
            let (y11, y22, y12) = (q(&n1, &n1), q(&n2, &n2), q(&n1, &n2));
            let col = (d11 * y11 + d12 * y22) * p1 + (d12 * y11 + d22 * y22) * p2 + rot * y12 * p12;
            tan.set_column(k, &col);
        }
        let tan = 0.5 * (tan + tan.transpose());
        (energy, n, tan)
    }

    /// Bending moments m = h³/12 C κ.
    pub fn bending_moments(&self, kappa: &V3) -> V3 {
        self.bending_stiffness() * kappa
    }

    /// Strain energy per unit reference area W = W_m(ε) + ½ mᵀ κ (W_m = ½ nᵀ ε for St. Venant-
    /// Kirchhoff).
    pub fn energy_density(&self, eps: &V3, kappa: &V3) -> f64 {
        self.membrane_response(eps).0 + 0.5 * self.bending_moments(kappa).dot(kappa)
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

    fn hencky(e: f64, nu: f64, h: f64) -> ShellMaterial {
        ShellMaterial::new(e, nu, h)
            .unwrap()
            .with_membrane_law(MembraneLaw::Hencky)
    }

    #[test]
    fn hencky_uniaxial_and_equibiaxial_closed_forms() {
        // ν = 0, uniaxial stretch λ: S11 = E h ln λ / λ², W = E h (ln λ)² / 2.
        let m = hencky(12.0, 0.0, 0.5);
        for lam in [0.8f64, 1.03, 1.5] {
            let eps = V3::new(0.5 * (lam * lam - 1.0), 0.0, 0.0);
            let (w, n, _) = m.membrane_response(&eps);
            let want = 12.0 * 0.5 * lam.ln() / (lam * lam);
            assert!((n[0] - want).abs() <= 1e-14 * want.abs(), "{n:?} {want}");
            assert!(n[1].abs() <= 1e-15 && n[2].abs() <= 1e-15);
            assert!((w - 0.5 * 12.0 * 0.5 * lam.ln().powi(2)).abs() <= 1e-14);
        }
        // Equibiaxial λ with ν: S = Ē (1 + ν) h ln λ / λ² on both axes, no shear, any frame.
        let m = hencky(5.0, 0.3, 0.2);
        let lam = 1.2f64;
        let e = 0.5 * (lam * lam - 1.0);
        let (_, n, _) = m.membrane_response(&V3::new(e, e, 0.0));
        let want = 5.0 / (1.0 - 0.09) * 1.3 * 0.2 * lam.ln() / (lam * lam);
        assert!((n[0] - want).abs() <= 1e-14 * want && (n[1] - want).abs() <= 1e-14 * want);
        assert!(n[2].abs() <= 1e-15);
        // Collapsed element: NaN, not a panic.
        assert!(m.membrane_response(&V3::new(-0.5, 0.1, 0.0)).0.is_nan());
    }

    #[test]
    fn biot_uniaxial_closed_form() {
        // ν = 0, uniaxial stretch λ: W = E h (λ − 1)²/2, S11 = E h (λ − 1)/λ.
        let m = ShellMaterial::new(12.0, 0.0, 0.5)
            .unwrap()
            .with_membrane_law(MembraneLaw::Biot);
        for lam in [0.8f64, 1.03, 1.5] {
            let (w, n, _) = m.membrane_response(&V3::new(0.5 * (lam * lam - 1.0), 0.0, 0.0));
            let want = 6.0 * (lam - 1.0) / lam;
            assert!((n[0] - want).abs() <= 1e-14 * want.abs(), "{n:?} {want}");
            assert!((w - 3.0 * (lam - 1.0).powi(2)).abs() <= 1e-14);
        }
    }

    #[test]
    fn isotropic_laws_resultants_and_tangent_are_derivatives_and_match_svk_at_small_strain() {
        for law in [MembraneLaw::Hencky, MembraneLaw::Biot] {
            check_law_derivatives(law);
        }
    }

    fn check_law_derivatives(law: MembraneLaw) {
        let m = ShellMaterial::new(7.0, 0.3, 0.4)
            .unwrap()
            .with_membrane_law(law);
        let svk = ShellMaterial::new(7.0, 0.3, 0.4).unwrap();
        let strains = [
            V3::new(0.03, -0.01, 0.02),
            V3::new(0.2, 0.15, -0.1),
            V3::new(0.05, 0.05, 0.0),      // equal principal stretches
            V3::new(0.05, 0.05, 1e-9),     // nearly equal
            V3::new(0.05, 0.0500001, 0.0), // nearly equal, within the limit band
            V3::new(-0.1, 0.3, 0.05),
        ];
        let step = 1e-6;
        for eps in strains {
            let (_, n, tan) = m.membrane_response(&eps);
            for k in 0..3 {
                let mut ep = eps;
                let mut em = eps;
                ep[k] += step;
                em[k] -= step;
                let (wp, np, _) = m.membrane_response(&ep);
                let (wm, nm, _) = m.membrane_response(&em);
                let fd_n = (wp - wm) / (2.0 * step);
                assert!(
                    (fd_n - n[k]).abs() <= 1e-7 * n.norm().max(1e-3),
                    "{law} {eps:?} k {k}"
                );
                let fd_col = (np - nm) / (2.0 * step);
                let err = (fd_col - tan.column(k)).norm() / tan.norm();
                assert!(err <= 1e-7, "{law} {eps:?} k {k}: tangent error {err:e}");
            }
            assert!((tan - tan.transpose()).norm() <= 1e-14 * tan.norm());
        }
        // Small strain: the same response as St. Venant-Kirchhoff to O(ε²).
        let eps = V3::new(1e-6, -4e-7, 3e-7);
        let (_, n, tan) = m.membrane_response(&eps);
        let (_, ns, tans) = svk.membrane_response(&eps);
        assert!((n - ns).norm() <= 1e-5 * ns.norm());
        assert!((tan - tans).norm() <= 1e-5 * tans.norm());
    }
}
