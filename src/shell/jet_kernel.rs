//! The point kernels of [`super::element`] rewritten as forms in the basis jets, for assembly.
//!
//! At one quadrature point every variation of the strains is linear in the jet of a function,
//! φ_a = [N_a,1, N_a,2, N_a,11, N_a,22, N_a,12] (5 numbers): δe_a = Σ_i φ_ai G_i u with six-by-
//! three blocks G_i that depend on the point only. Hence
//! * the force is f_a = Σ_i φ_ai v_i with five point vectors v_i = dA G_iᵀ s, and
//! * the tangent is K_ab = Σ_ij φ_ai φ_bj K̂_ij with one symmetric 15 × 15 point matrix K̂
//!   (5 × 5 blocks of 3 × 3): material part Gᵀ C G plus the membrane and bending geometric
//!   parts of [`super::element`], each of which is bilinear in (φ_a, φ_b) too.
//!
//! So the per-function work is a 5-term sum and the per-pair work is 45 multiply-adds, against
//! the several 3 × 3 matrix products per pair of the reference kernel. The blocks, with
//! X_α = \[a_α\]×, P̃ = (I − n nᵀ)/|ã3|, D_α = P̃ X_α, R the rows r_,11, r_,22, r_,12:
//! * G_1 = [a1ᵀ; 0; ½ a2ᵀ | R D2], G_2 = [0; a2ᵀ; ½ a1ᵀ | −R D1], G_{2+k} = [0 | −e_k nᵀ]
//!   (membrane rows | bending rows, in the packed covariant order of [`super::element`]);
//! * membrane geometric: K̂_11 += s_m1 I, K̂_22 += s_m2 I, K̂_12 = K̂_21 += ½ s_m3 I;
//! * S_aᵀ H_c S_b with S_a = g_a2 X1 − g_a1 X2: K̂_11 += X2ᵀ H X2, K̂_22 += X1ᵀ H X1,
//!   K̂_12 += −X2ᵀ H X1, K̂_21 += −X1ᵀ H X2;
//! * (g_a1 g_b2 − g_a2 g_b1) \[w\]×ᵀ: K̂_12 += W, K̂_21 −= W;
//! * μ_a δn_b + μ_b δn_aᵀ with μ_a = Σ_k m_k φ_a,2+k and δn_b = g_b2 D1 − g_b1 D2:
//!   K̂_{2+k,1} += −m_k D2, K̂_{2+k,2} += m_k D1 and the transposes in K̂_{1,2+k}, K̂_{2,2+k}.
//!
//! Same sign conventions, units and Voigt orders as [`super::element`], whose kernel stays the
//! reference: the unit tests below require agreement to round-off at random large deformations.
//! The material's C̃ = Qᵀ C Q is precomputed per point by the caller (reference data only).

use super::element::skew;
use super::kinematics::{RefPoint, SurfacePoint};
use super::material::{MembraneLaw, ShellMaterial};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// The jet φ_a = [N_a,1, N_a,2, N_a,11, N_a,22, N_a,12] from the table's gradient and Hessian
/// (the table stores the Hessian as [11, 12, 22]).
#[inline]
pub(crate) fn jet(g: &[f64; 2], h: &[f64; 3]) -> [f64; 5] {
    [g[0], g[1], h[0], h[2], h[1]]
}

/// What [`PointForms::eval`] computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Want {
    Energy,
    Force,
    Tangent,
}

/// The point's energy, force vectors and tangent blocks, all multiplied by `scale` (the
/// quadrature weight times dA).
pub(crate) struct PointForms {
    pub energy: f64,
    /// f_a = Σ_i φ_ai v\[i\].
    pub v: [V3; 5],
    /// K_ab = Σ_ij φ_ai φ_bj khat\[i\]\[j\] (full, khat\[j\]\[i\] = khat\[i\]\[j\]ᵀ).
    pub khat: [[M3; 5]; 5],
    /// The same by block columns, flat for the contraction: kcol\[j\]\[9 i + 3 r + c\] =
    /// khat\[i\]\[j\]\[(r, c)\].
    kcol: [[f64; 45]; 5],
    /// Scratch of the contraction: t\[b\]\[9 i + 3 r + c\] = Σ_j φ_bj khat\[i\]\[j\]\[(r, c)\].
    t: Vec<[f64; 45]>,
}

impl Default for PointForms {
    fn default() -> Self {
        PointForms {
            energy: 0.0,
            v: [V3::zeros(); 5],
            khat: [[M3::zeros(); 5]; 5],
            kcol: [[0.0; 45]; 5],
            t: Vec::new(),
        }
    }
}

/// C̃ = Qᵀ C Q of the point: the plane-stress matrix in packed covariant strains (per unit
/// thickness; the membrane stiffness is h C̃, the bending stiffness h³/12 C̃).
pub(crate) fn packed_plane_stress(rp: &RefPoint, mat: &ShellMaterial) -> M3 {
    let q = rp.voigt_transform();
    q.transpose() * mat.plane_stress() * q
}

impl PointForms {
    /// Body of [`PointForms::eval`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn eval_impl(
        &mut self,
        rp: &RefPoint,
        ct: &M3,
        mat: &ShellMaterial,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        x: &[[f64; 3]],
        membrane: bool,
        want: Want,
        scale: f64,
    ) {
        let c = SurfacePoint::from_control_points(grads, hess, x);
        let h = mat.thickness();
        let cb = (h * h * h / 12.0) * ct;
        let eb = rp.bending_packed(&c);
        let sb = cb * eb;
        let (sm, cm, wm) = if !membrane {
            (V3::zeros(), M3::zeros(), 0.0)
        } else {
            let em = rp.membrane_packed(&c);
            match mat.membrane_law() {
                MembraneLaw::SaintVenantKirchhoff => {
                    let cm = h * ct;
                    let sm = cm * em;
                    (sm, cm, 0.5 * sm.dot(&em))
                }
                MembraneLaw::Hencky | MembraneLaw::Biot => {
                    let q = rp.voigt_transform();
                    let (wm, n, dn) = mat.membrane_response(&(q * em));
                    (q.transpose() * n, q.transpose() * dn * q, wm)
                }
            }
        };
        self.energy = scale * (wm + 0.5 * sb.dot(&eb));
        if want == Want::Energy {
            return;
        }
        let n = c.n;
        let inv = 1.0 / c.jac;
        // c' = Σ_k s_b,k r_,k; P̃ c' with P̃ = (I − n nᵀ)/|ã3|.
        let cp = sb[0] * c.r2[0] + sb[1] * c.r2[1] + sb[2] * c.r2[2];
        let pcp = inv * (cp - cp.dot(&n) * n);
        // D_αᵀ c' = X_αᵀ P̃ c' = (P̃ c') × a_α.
        self.v[0] = scale * (sm[0] * c.a1 + 0.5 * sm[2] * c.a2 + pcp.cross(&c.a2));
        self.v[1] = scale * (sm[1] * c.a2 + 0.5 * sm[2] * c.a1 - pcp.cross(&c.a1));
        for k in 0..3 {
            self.v[2 + k] = (-scale * sb[k]) * n;
        }
        if want == Want::Force {
            return;
        }

        let pj = inv * (M3::identity() - n * n.transpose());
        let (x1, x2) = (skew(&c.a1), skew(&c.a2));
        let (d1, d2) = (pj * x1, pj * x2);
        let rm = M3::from_rows(&[
            c.r2[0].transpose(),
            c.r2[1].transpose(),
            c.r2[2].transpose(),
        ]);
        // Bending rows of G_i.
        let mut gb = [M3::zeros(); 5];
        gb[0] = rm * d2;
        gb[1] = -(rm * d1);
        for k in 0..3 {
            let mut g = M3::zeros();
            g.set_row(k, &(-n.transpose()));
            gb[2 + k] = g;
        }
        let cgb: [M3; 5] = std::array::from_fn(|j| cb * gb[j]);
        let kh = &mut self.khat;
        for i in 0..5 {
            for j in i..5 {
                kh[i][j] = gb[i].tr_mul(&cgb[j]);
            }
        }
        if membrane {
            let z = V3::zeros();
            let gm1 = M3::from_rows(&[c.a1.transpose(), z.transpose(), (0.5 * c.a2).transpose()]);
            let gm2 = M3::from_rows(&[z.transpose(), c.a2.transpose(), (0.5 * c.a1).transpose()]);
            let (cg1, cg2) = (cm * gm1, cm * gm2);
            kh[0][0] += gm1.tr_mul(&cg1) + sm[0] * M3::identity();
            kh[0][1] += gm1.tr_mul(&cg2) + (0.5 * sm[2]) * M3::identity();
            kh[1][1] += gm2.tr_mul(&cg2) + sm[1] * M3::identity();
        }
        // Bending geometric part: m = −s_b, cv = Σ m_k r_,k = −c'.
        let m = -sb;
        let cv = -cp;
        let cn = cv.dot(&n);
        let nn = n * n.transpose();
        let hc = -(inv * inv)
            * (cv * n.transpose() + n * cv.transpose() + cn * (M3::identity() - 3.0 * nn));
        let (hx1, hx2) = (hc * x1, hc * x2);
        let w = skew(&(pj * cv)).transpose();
        kh[0][0] += x2.tr_mul(&hx2);
        kh[1][1] += x1.tr_mul(&hx1);
        kh[0][1] += w - x2.tr_mul(&hx1);
        for k in 0..3 {
            kh[0][2 + k] -= m[k] * d2.transpose();
            kh[1][2 + k] += m[k] * d1.transpose();
        }
        for i in 0..5 {
            for j in i..5 {
                kh[i][j] *= scale;
            }
            for j in 0..i {
                kh[i][j] = kh[j][i].transpose();
            }
        }
        for (j, col) in self.kcol.iter_mut().enumerate() {
            for i in 0..5 {
                for r in 0..3 {
                    for c in 0..3 {
                        col[9 * i + 3 * r + c] = kh[i][j][(r, c)];
                    }
                }
            }
        }
    }

    /// Body of [`PointForms::add_force`].
    #[inline(always)]
    fn add_force_impl(&self, grads: &[[f64; 2]], hess: &[[f64; 3]], locs: &[u16], fe: &mut [f64]) {
        for ((g, h), &l) in grads.iter().zip(hess).zip(locs) {
            let p = jet(g, h);
            let f = p[0] * self.v[0]
                + p[1] * self.v[1]
                + p[2] * self.v[2]
                + p[3] * self.v[3]
                + p[4] * self.v[4];
            let r = 3 * l as usize;
            fe[r] += f.x;
            fe[r + 1] += f.y;
            fe[r + 2] += f.z;
        }
    }

    /// Body of [`PointForms::add_tangent_upper`].
    #[inline(always)]
    fn add_tangent_upper_impl(
        &mut self,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        locs: &[u16],
        ke: &mut [f64],
        ndof: usize,
    ) {
        let k = locs.len();
        if self.t.len() < k {
            self.t.resize(k, [0.0; 45]);
        }
        // Flat 45- and 9-long multiply-adds: the compiler vectorizes them.
        let kc = &self.kcol;
        for ((g, h), tb) in grads.iter().zip(hess).zip(self.t.iter_mut()) {
            let p = jet(g, h);
            for (e, v) in tb.iter_mut().enumerate() {
                *v = p[0] * kc[0][e]
                    + p[1] * kc[1][e]
                    + p[2] * kc[2][e]
                    + p[3] * kc[3][e]
                    + p[4] * kc[4][e];
            }
        }
        for a in 0..k {
            let pa = jet(&grads[a], &hess[a]);
            let la = locs[a] as usize;
            for b in a..k {
                let tb = &self.t[b];
                let mut kab = [0.0; 9];
                for (e, v) in kab.iter_mut().enumerate() {
                    *v = pa[0] * tb[e]
                        + pa[1] * tb[9 + e]
                        + pa[2] * tb[18 + e]
                        + pa[3] * tb[27 + e]
                        + pa[4] * tb[36 + e];
                }
                let lb = locs[b] as usize;
                // Block (min, max) of the two local nodes; K_ba = K_abᵀ.
                if la <= lb {
                    for i in 0..3 {
                        let row = (3 * la + i) * ndof + 3 * lb;
                        for j in 0..3 {
                            ke[row + j] += kab[3 * i + j];
                        }
                    }
                } else {
                    for i in 0..3 {
                        let row = (3 * lb + i) * ndof + 3 * la;
                        for j in 0..3 {
                            ke[row + j] += kab[3 * j + i];
                        }
                    }
                }
                if a != b && la == lb {
                    // Two entries of one node at one point (not in DMS tables; kept correct).
                    for i in 0..3 {
                        let row = (3 * la + i) * ndof + 3 * la;
                        for j in 0..3 {
                            ke[row + j] += kab[3 * j + i];
                        }
                    }
                }
            }
        }
    }
}

/// Whether the CPU has AVX2: the hot loops are compiled twice, for the baseline x86-64 target
/// and with AVX2 (4-wide instead of 2-wide vectors), and picked at run time. No FMA: the two
/// builds do the same operations in the same order, so they give the same bits. The
/// environment variable `RKDMS_NO_AVX2` (any value) forces the baseline, to time the two.
#[inline]
pub(crate) fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static USE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *USE.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx2")
                && std::env::var_os("RKDMS_NO_AVX2").is_none()
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl PointForms {
    /// Evaluates the point: `ct` from [`packed_plane_stress`], `grads`/`hess`/`x` as in
    /// [`super::element`], `membrane = false` for bending only (assumed membrane strain).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn eval(
        &mut self,
        rp: &RefPoint,
        ct: &M3,
        mat: &ShellMaterial,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        x: &[[f64; 3]],
        membrane: bool,
        want: Want,
        scale: f64,
    ) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked).
            unsafe { self.eval_avx2(rp, ct, mat, grads, hess, x, membrane, want, scale) };
            return;
        }
        self.eval_impl(rp, ct, mat, grads, hess, x, membrane, want, scale)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn eval_avx2(
        &mut self,
        rp: &RefPoint,
        ct: &M3,
        mat: &ShellMaterial,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        x: &[[f64; 3]],
        membrane: bool,
        want: Want,
        scale: f64,
    ) {
        self.eval_impl(rp, ct, mat, grads, hess, x, membrane, want, scale)
    }

    /// Adds f_a to `fe` at the element-local nodes `locs` (3 DOFs each).
    pub(crate) fn add_force(
        &self,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        locs: &[u16],
        fe: &mut [f64],
    ) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked).
            unsafe { self.add_force_avx2(grads, hess, locs, fe) };
            return;
        }
        self.add_force_impl(grads, hess, locs, fe)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn add_force_avx2(&self, grads: &[[f64; 2]], hess: &[[f64; 3]], locs: &[u16], fe: &mut [f64]) {
        self.add_force_impl(grads, hess, locs, fe)
    }

    /// Adds K_ab to the upper block triangle of the row-major element matrix `ke` (`ndof`
    /// columns, local nodes `locs`): block (l_a, l_b) with l_a ≤ l_b. Call
    /// [`mirror_upper_blocks`] once per element afterwards.
    pub(crate) fn add_tangent_upper(
        &mut self,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        locs: &[u16],
        ke: &mut [f64],
        ndof: usize,
    ) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked).
            unsafe { self.add_tangent_upper_avx2(grads, hess, locs, ke, ndof) };
            return;
        }
        self.add_tangent_upper_impl(grads, hess, locs, ke, ndof)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn add_tangent_upper_avx2(
        &mut self,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        locs: &[u16],
        ke: &mut [f64],
        ndof: usize,
    ) {
        self.add_tangent_upper_impl(grads, hess, locs, ke, ndof)
    }
}

/// Completes a matrix filled by [`PointForms::add_tangent_upper`]: the lower block triangle
/// from the upper one. The diagonal blocks are symmetric already.
pub(crate) fn mirror_upper_blocks(ke: &mut [f64], ndof: usize) {
    let nodes = ndof / 3;
    for la in 0..nodes {
        for lb in la + 1..nodes {
            for i in 0..3 {
                for j in 0..3 {
                    ke[(3 * lb + j) * ndof + 3 * la + i] = ke[(3 * la + i) * ndof + 3 * lb + j];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shell::element::point_kernel;
    use crate::shell::testutil::{
        Rng, near_cylinder, random_nodes, reproducing_functions, rotation, to_arr,
    };

    fn rel(a: &[f64], b: &[f64]) -> f64 {
        let d = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        d / b.iter().map(|v| v.abs()).fold(1e-300, f64::max)
    }

    /// The jet forms reproduce the reference kernel (energy, force, tangent) at random large
    /// deformations, for every membrane law, with and without the membrane part, and with the
    /// functions in a scrambled local order.
    #[test]
    fn jet_forms_equal_the_reference_kernel() {
        for seed in 0..6u64 {
            let mut rng = Rng::new(100 + seed);
            let k = 6 + (seed as usize % 4) * 3;
            let nodes = random_nodes(&mut rng, k);
            let (g, h) = reproducing_functions(&mut rng, &nodes, (0.5, 0.5));
            let xr: Vec<V3> = nodes
                .iter()
                .map(|&p| near_cylinder(&mut rng, p, 0.01))
                .collect();
            let rp = RefPoint::new(&g, &h, &to_arr(&xr)).unwrap();
            // A large deformation: a rotation, a stretch and noise.
            let rot = rotation(rng.vec3(1.0), 0.7);
            let x: Vec<V3> = xr
                .iter()
                .map(|p| rot * (1.15 * p) + rng.vec3(0.05) + V3::new(0.1, -0.2, 0.3))
                .collect();
            let x = to_arr(&x);
            for law in [
                MembraneLaw::SaintVenantKirchhoff,
                MembraneLaw::Hencky,
                MembraneLaw::Biot,
            ] {
                let mat = ShellMaterial::new(2.1e3, 0.3, 0.05 + 0.05 * seed as f64)
                    .unwrap()
                    .with_membrane_law(law);
                let ct = packed_plane_stress(&rp, &mat);
                for membrane in [true, false] {
                    let n = 3 * k;
                    let (mut f0, mut k0) = (vec![0.0; n], vec![0.0; n * n]);
                    let e0 = point_kernel(
                        &rp,
                        &mat,
                        &g,
                        &h,
                        &x,
                        Some(&mut f0),
                        Some(&mut k0),
                        membrane,
                    );
                    // Local order reversed, and a quadrature weight 0.7.
                    let locs: Vec<u16> = (0..k as u16).rev().collect();
                    let mut pf = PointForms::default();
                    pf.eval(
                        &rp,
                        &ct,
                        &mat,
                        &g,
                        &h,
                        &x,
                        membrane,
                        Want::Tangent,
                        0.7 * rp.da(),
                    );
                    let (mut f1, mut k1) = (vec![0.0; n], vec![0.0; n * n]);
                    pf.add_force(&g, &h, &locs, &mut f1);
                    pf.add_tangent_upper(&g, &h, &locs, &mut k1, n);
                    mirror_upper_blocks(&mut k1, n);
                    let map = |i: usize| 3 * (k - 1 - i / 3) + i % 3;
                    let f1: Vec<f64> = (0..n).map(|i| f1[map(i)] / 0.7).collect();
                    let k1: Vec<f64> = (0..n * n)
                        .map(|ij| k1[map(ij / n) * n + map(ij % n)] / 0.7)
                        .collect();
                    let ctx = format!("seed {seed}, {law:?}, membrane {membrane}");
                    assert!(
                        (pf.energy / 0.7 - e0).abs() <= 1e-12 * e0.abs(),
                        "{ctx}: energy"
                    );
                    assert!(rel(&f1, &f0) < 1e-12, "{ctx}: force {}", rel(&f1, &f0));
                    assert!(rel(&k1, &k0) < 1e-12, "{ctx}: tangent {}", rel(&k1, &k0));
                    // The force-only and energy-only paths give the same numbers.
                    let mut pf2 = PointForms::default();
                    pf2.eval(
                        &rp,
                        &ct,
                        &mat,
                        &g,
                        &h,
                        &x,
                        membrane,
                        Want::Force,
                        0.7 * rp.da(),
                    );
                    assert_eq!(pf2.v, pf.v, "{ctx}: force path");
                    assert_eq!(pf2.energy, pf.energy, "{ctx}: energy of the force path");
                    // The baseline and the AVX2 builds give the same bits.
                    let mut pb = PointForms::default();
                    pb.eval_impl(
                        &rp,
                        &ct,
                        &mat,
                        &g,
                        &h,
                        &x,
                        membrane,
                        Want::Tangent,
                        0.7 * rp.da(),
                    );
                    let (mut fb, mut kb) = (vec![0.0; n], vec![0.0; n * n]);
                    pb.add_force_impl(&g, &h, &locs, &mut fb);
                    pb.add_tangent_upper_impl(&g, &h, &locs, &mut kb, n);
                    mirror_upper_blocks(&mut kb, n);
                    let (mut fa, mut ka) = (vec![0.0; n], vec![0.0; n * n]);
                    pf.add_force(&g, &h, &locs, &mut fa);
                    pf.add_tangent_upper(&g, &h, &locs, &mut ka, n);
                    mirror_upper_blocks(&mut ka, n);
                    assert_eq!(
                        (pb.energy, pb.v, pb.khat),
                        (pf.energy, pf.v, pf.khat),
                        "{ctx}: baseline point forms"
                    );
                    assert_eq!((fb, kb), (fa, ka), "{ctx}: baseline force and tangent");
                }
            }
        }
    }
}
