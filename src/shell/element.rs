//! Per-quadrature-point kernels of the geometrically exact, rotation-free Kirchhoff-Love shell
//! (paper Eq. 26–32): energy, internal force and consistent tangent, total Lagrangian, with the
//! current control points x_a ∈ R³ as the only unknowns (3 DOFs per function).
//!
//! Conventions:
//! * Inputs at one point: `grads[a] = [N_a,1, N_a,2]`, `hess[a] = [N_a,11, N_a,12, N_a,22]`,
//!   `x[a]` the current control point; k = `x.len()` active functions. N_a itself never enters.
//! * Returned energy is W · dA (W per unit reference area, dA = |A1 × A2|): energy per unit
//!   *parametric* area. Multiply by the parametric quadrature weight and sum.
//! * Force f (length 3k, DOF 3a + i for component i of x_a) is f_a = ∂(W dA)/∂x_a: the
//!   internal force (residual = f_int − f_ext). Tangent K = ∂f/∂x (3k × 3k, row-major,
//!   `kmat[(3a + i) * 3k + 3b + j]`), symmetric, material plus geometric part.
//! * Both are *accumulated* (`+=`) into the caller's buffers; zero them first for one point.
//! * Strain measures and Voigt order: see [`super::kinematics`] and [`super::material`]:
//!   ε = T0ᵀ ½ (a − A) T0, κ = −T0ᵀ (b − B) T0, Voigt [11, 22, 2·12], W = ½ (nᵀε + mᵀκ).
//!
//! Derivation (u a variation of x_a, v of x_b; g_aα = N_a,α, h_a = [N_a,11, N_a,22, N_a,12]):
//! * With C̃ = Qᵀ C Q (Q the Voigt transform of T0) and the packed covariant strains
//!   e_m = ½ [a11 − A11, a22 − A22, a12 − A12], e_b = −[b11 − B11, b22 − B22, b12 − B12]:
//!   W = ½ h e_mᵀ C̃ e_m + ½ h³/12 e_bᵀ C̃ e_b; s_m = h C̃ e_m, s_b = h³/12 C̃ e_b.
//! * δa_α = g_aα u; δe_m = Bm_a u with rows [g_a1 a1, g_a2 a2, ½ (g_a1 a2 + g_a2 a1)].
//! * δã3 = S_a u with S_a = g_a2 \[a1\]× − g_a1 \[a2\]×; δn = P δã3 / |ã3|, P = I − n nᵀ;
//!   δb_k = (h_ak n + (P S_a / |ã3|)ᵀ r_k) · u, so Bb_a has rows −(h_ak n + (P S_a/|ã3|)ᵀ r_k).
//! * f_a = dA (Bm_aᵀ s_m + Bb_aᵀ s_b).
//! * K_ab = dA (K_mat + K_geo,m + K_geo,b) with
//!   - material: Bm_aᵀ h C̃ Bm_b + Bb_aᵀ h³/12 C̃ Bb_b;
//!   - membrane geometric: (s_m1 g_a1 g_b1 + s_m2 g_a2 g_b2 + ½ s_m3 (g_a1 g_b2 + g_a2 g_b1)) I;
//!   - bending geometric: μ_a δn_b + μ_b δn_aᵀ + S_aᵀ H_c S_b + (g_a1 g_b2 − g_a2 g_b1) \[w\]×ᵀ,
//!     where m = −s_b, c = Σ_k m_k r_k, μ_a = m · h_a, δn_a = P S_a / |ã3|, w = P c / |ã3| and
//!     H_c = −(c nᵀ + n cᵀ + (c·n)(I − 3 n nᵀ)) / |ã3|² is the Hessian of c · ã3/|ã3| in ã3.
//!     The last term is the second variation of ã3 = a1 × a2,
//!     δ²ã3 = (g_a1 g_b2 − g_a2 g_b1) u × v, contracted with ∂(c·n)/∂ã3 = w.
//!
//! No allocation: nodal data live in a fixed stack block of [`BLOCK`] functions (any k works;
//! beyond [`BLOCK`] some nodal data are recomputed). A collapsed current tangent plane
//! (a1 × a2 = 0) gives non-finite output; callers should check the result.
//!
//! # Panics
//! When `grads`, `hess`, `x` differ in length, or `f` is not 3k / `kmat` not (3k)² long.

use super::kinematics::{RefPoint, SurfacePoint};
use super::material::{MembraneLaw, ShellMaterial};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// Number of functions whose nodal data are cached on the stack in the tangent loop.
pub const BLOCK: usize = 16;

/// Strains, resultants and energy density at one point (for output and checks).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointState {
    /// Cartesian membrane strain [ε11, ε22, 2ε12] in (e1, e2).
    pub membrane_strain: V3,
    /// Cartesian bending strain [κ11, κ22, 2κ12] (1/L).
    pub bending_strain: V3,
    /// n = ∂W_m/∂ε, h C ε for St. Venant-Kirchhoff (force/L).
    pub resultants: V3,
    /// m = h³/12 C κ (force).
    pub moments: V3,
    /// W = ½ (nᵀε + mᵀκ), per unit reference area.
    pub energy_density: f64,
    /// dA = |A1 × A2|.
    pub da: f64,
    /// Current unit normal.
    pub normal: V3,
}

/// Strains, stresses and energy density of the current configuration.
pub fn point_state(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
) -> PointState {
    let cur = SurfacePoint::from_control_points(grads, hess, x);
    let eps = rp.membrane_strain(&cur);
    let kap = rp.bending_strain(&cur);
    let (wm, n, _) = mat.membrane_response(&eps);
    let m = mat.bending_moments(&kap);
    PointState {
        membrane_strain: eps,
        bending_strain: kap,
        resultants: n,
        moments: m,
        energy_density: wm + 0.5 * m.dot(&kap),
        da: rp.da(),
        normal: cur.n,
    }
}

/// W · dA at the point.
pub fn point_energy(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
) -> f64 {
    kernel(rp, mat, grads, hess, x, None, None, true)
}

/// Accumulates f_a = ∂(W dA)/∂x_a into `f` (length 3k).
pub fn point_force(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    f: &mut [f64],
) {
    kernel(rp, mat, grads, hess, x, Some(f), None, true);
}

/// Accumulates the force into `f` and returns W · dA.
pub fn point_energy_force(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    f: &mut [f64],
) -> f64 {
    kernel(rp, mat, grads, hess, x, Some(f), None, true)
}

/// Accumulates the force into `f` and the consistent tangent ∂f/∂x into `kmat`
/// (3k × 3k, row-major).
pub fn point_force_tangent(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    f: &mut [f64],
    kmat: &mut [f64],
) {
    kernel(rp, mat, grads, hess, x, Some(f), Some(kmat), true);
}

/// Energy, force and tangent in one pass: accumulates into `f` and `kmat`, returns W · dA.
pub fn point_energy_force_tangent(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    f: &mut [f64],
    kmat: &mut [f64],
) -> f64 {
    kernel(rp, mat, grads, hess, x, Some(f), Some(kmat), true)
}

/// Point-level quantities shared by all functions.
struct Stress {
    cur: SurfacePoint,
    /// ∂W/∂e_m = h C̃ e_m.
    sm: V3,
    /// ∂W/∂e_b = h³/12 C̃ e_b.
    sb: V3,
    cm: M3,
    cb: M3,
    /// P / |ã3|.
    pj: M3,
    w: f64,
}

impl Stress {
    fn new(
        rp: &RefPoint,
        mat: &ShellMaterial,
        grads: &[[f64; 2]],
        hess: &[[f64; 3]],
        x: &[[f64; 3]],
        membrane: bool,
    ) -> Stress {
        let cur = SurfacePoint::from_control_points(grads, hess, x);
        let q = rp.voigt_transform();
        let ct = q.transpose() * mat.plane_stress() * q;
        let h = mat.thickness();
        let cb = (h * h * h / 12.0) * ct;
        let em = rp.membrane_packed(&cur);
        let eb = rp.bending_packed(&cur);
        let sb = cb * eb;
        // The membrane law in packed covariant form: ε = Q e_m, so ∂W/∂e_m = Qᵀ n and
        // ∂²W/∂e_m² = Qᵀ (∂n/∂ε) Q.
        let (sm, cm, wm) = match mat.membrane_law() {
            _ if !membrane => (V3::zeros(), M3::zeros(), 0.0),
            MembraneLaw::SaintVenantKirchhoff => {
                let cm = h * ct;
                let sm = cm * em;
                (sm, cm, 0.5 * sm.dot(&em))
            }
            MembraneLaw::Hencky | MembraneLaw::Biot => {
                let (wm, n, dn) = mat.membrane_response(&(q * em));
                (q.transpose() * n, q.transpose() * dn * q, wm)
            }
        };
        let n = cur.n;
        let pj = (M3::identity() - n * n.transpose()) / cur.jac;
        Stress {
            cur,
            sm,
            sb,
            cm,
            cb,
            pj,
            w: wm + 0.5 * sb.dot(&eb),
        }
    }
}

/// The cross-product matrix of v: `skew(v) u = v × u`.
#[inline]
pub(crate) fn skew(v: &V3) -> M3 {
    M3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Nodal data of one function.
#[derive(Clone, Copy)]
struct Node {
    g1: f64,
    g2: f64,
    /// δã3 = s u.
    s: M3,
    /// δn = dn u.
    dn: M3,
    /// δe_m = bm u.
    bm: M3,
    /// δe_b = bb u.
    bb: M3,
    /// h C̃ bm.
    cbm: M3,
    /// h³/12 C̃ bb.
    cbb: M3,
    /// H_c s.
    hcs: M3,
    /// m · h_a.
    mu: f64,
}

const ZERO_NODE: Node = Node {
    g1: 0.0,
    g2: 0.0,
    s: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    dn: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    bm: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    bb: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    cbm: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    cbb: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    hcs: M3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    mu: 0.0,
};

/// First-order nodal data: (s, dn, bm, bb).
#[inline]
fn first_order(st: &Stress, g: &[f64; 2], h: &[f64; 3]) -> (M3, M3, M3, M3) {
    let c = &st.cur;
    let (g1, g2) = (g[0], g[1]);
    let s = g2 * skew(&c.a1) - g1 * skew(&c.a2);
    let dn = st.pj * s;
    let bm = M3::from_rows(&[
        (g1 * c.a1).transpose(),
        (g2 * c.a2).transpose(),
        (0.5 * (g1 * c.a2 + g2 * c.a1)).transpose(),
    ]);
    // Packed (Voigt) order of the Hessian: [11, 22, 12].
    let hv = [h[0], h[2], h[1]];
    let row = |k: usize| -(hv[k] * c.n + dn.tr_mul(&c.r2[k])).transpose();
    let bb = M3::from_rows(&[row(0), row(1), row(2)]);
    (s, dn, bm, bb)
}

/// Full nodal data for the tangent.
#[inline]
fn node_full(st: &Stress, hc: &M3, m: &V3, g: &[f64; 2], h: &[f64; 3]) -> Node {
    let (s, dn, bm, bb) = first_order(st, g, h);
    Node {
        g1: g[0],
        g2: g[1],
        s,
        dn,
        bm,
        bb,
        cbm: st.cm * bm,
        cbb: st.cb * bb,
        hcs: hc * s,
        mu: m[0] * h[0] + m[1] * h[2] + m[2] * h[1],
    }
}

#[inline]
fn add_force(f: &mut [f64], a: usize, da: f64, st: &Stress, bm: &M3, bb: &M3) {
    let fa = bm.tr_mul(&st.sm) + bb.tr_mul(&st.sb);
    for i in 0..3 {
        f[3 * a + i] += da * fa[i];
    }
}

/// The point kernel with the membrane part optional: `membrane = false` gives bending only,
/// for elements whose membrane energy comes from an assumed strain ([`super::assumed`]).
/// Energy returned, force and tangent accumulated when given (as the functions above).
#[allow(clippy::too_many_arguments)]
pub fn point_kernel(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    f: Option<&mut [f64]>,
    kmat: Option<&mut [f64]>,
    membrane: bool,
) -> f64 {
    kernel(rp, mat, grads, hess, x, f, kmat, membrane)
}

#[allow(clippy::too_many_arguments)]
fn kernel(
    rp: &RefPoint,
    mat: &ShellMaterial,
    grads: &[[f64; 2]],
    hess: &[[f64; 3]],
    x: &[[f64; 3]],
    mut f: Option<&mut [f64]>,
    kmat: Option<&mut [f64]>,
    membrane: bool,
) -> f64 {
    let k = x.len();
    let ndof = 3 * k;
    if let Some(f) = f.as_deref() {
        assert_eq!(f.len(), ndof, "shell kernel: force buffer length");
    }
    // Lengths of grads/hess are checked by SurfacePoint::from_control_points.
    let st = Stress::new(rp, mat, grads, hess, x, membrane);
    let da = rp.da();
    let energy = da * st.w;

    let Some(kmat) = kmat else {
        if let Some(f) = f {
            for a in 0..k {
                let (_, _, bm, bb) = first_order(&st, &grads[a], &hess[a]);
                add_force(f, a, da, &st, &bm, &bb);
            }
        }
        return energy;
    };
    assert_eq!(
        kmat.len(),
        ndof * ndof,
        "shell kernel: tangent buffer length"
    );

    let c = &st.cur;
    let n = c.n;
    let m = -st.sb;
    let cv = m[0] * c.r2[0] + m[1] * c.r2[1] + m[2] * c.r2[2];
    let cn = cv.dot(&n);
    let nn = n * n.transpose();
    let hc = -(cv * n.transpose() + n * cv.transpose() + cn * (M3::identity() - 3.0 * nn))
        / (c.jac * c.jac);
    let wxt = skew(&(st.pj * cv)).transpose();
    let (sm0, sm1, sm2) = (st.sm[0], st.sm[1], st.sm[2]);

    let mut cache = [ZERO_NODE; BLOCK];
    let mut b0 = 0;
    while b0 < k {
        let b1 = (b0 + BLOCK).min(k);
        for b in b0..b1 {
            let nd = node_full(&st, &hc, &m, &grads[b], &hess[b]);
            if let Some(f) = f.as_deref_mut() {
                add_force(f, b, da, &st, &nd.bm, &nd.bb);
            }
            cache[b - b0] = nd;
        }
        for a in 0..b1 {
            let na = if a >= b0 {
                cache[a - b0]
            } else {
                node_full(&st, &hc, &m, &grads[a], &hess[a])
            };
            for b in a.max(b0)..b1 {
                let nb = &cache[b - b0];
                let gam = na.g1 * nb.g2 - na.g2 * nb.g1;
                let mut kab = if membrane {
                    let geo_m = sm0 * na.g1 * nb.g1
                        + sm1 * na.g2 * nb.g2
                        + 0.5 * sm2 * (na.g1 * nb.g2 + na.g2 * nb.g1);
                    let mut k = na.bm.tr_mul(&nb.cbm)
                        + na.bb.tr_mul(&nb.cbb)
                        + na.s.tr_mul(&nb.hcs)
                        + na.mu * nb.dn
                        + nb.mu * na.dn.transpose()
                        + gam * wxt;
                    for i in 0..3 {
                        k[(i, i)] += geo_m;
                    }
                    k
                } else {
                    // Bending only (the membrane comes from an assumed strain): skip its zeros.
                    na.bb.tr_mul(&nb.cbb)
                        + na.s.tr_mul(&nb.hcs)
                        + na.mu * nb.dn
                        + nb.mu * na.dn.transpose()
                        + gam * wxt
                };
                kab *= da;
                for i in 0..3 {
                    let row = (3 * a + i) * ndof + 3 * b;
                    for j in 0..3 {
                        kmat[row + j] += kab[(i, j)];
                    }
                }
                if b != a {
                    for i in 0..3 {
                        let row = (3 * b + i) * ndof + 3 * a;
                        for j in 0..3 {
                            kmat[row + j] += kab[(j, i)];
                        }
                    }
                }
            }
        }
        b0 = b1;
    }
    energy
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shell::testutil::{
        Rng, bernstein2, near_cylinder, random_nodes, reproducing_functions, rotation, taylor,
        to_arr,
    };
    use nalgebra::{Matrix2, Matrix3x2};

    /// Reference point, gradients, Hessians and current control points of one test geometry.
    type Setup = (RefPoint, Vec<[f64; 2]>, Vec<[f64; 3]>, Vec<[f64; 3]>);

    struct Case {
        g: Vec<[f64; 2]>,
        h: Vec<[f64; 3]>,
        rp: RefPoint,
        x: Vec<[f64; 3]>,
    }

    fn random_case(seed: u64, k: usize) -> Case {
        let mut rng = Rng::new(seed);
        let nodes = random_nodes(&mut rng, k);
        let (g, h) = reproducing_functions(&mut rng, &nodes, (0.5, 0.5));
        let xr: Vec<V3> = nodes
            .iter()
            .map(|&p| near_cylinder(&mut rng, p, 0.01))
            .collect();
        let rot = rotation(rng.vec3(1.0), 0.4);
        let x: Vec<V3> = xr
            .iter()
            .map(|p| rot * p + rng.vec3(0.03) + V3::new(0.1, -0.2, 0.3))
            .collect();
        let rp = RefPoint::new(&g, &h, &to_arr(&xr)).expect("random reference point");
        Case {
            g,
            h,
            rp,
            x: to_arr(&x),
        }
    }

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }

    fn rel_err(a: &[f64], b: &[f64]) -> f64 {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        max_abs(&d) / max_abs(b)
    }

    fn force(c: &Case, mat: &ShellMaterial, x: &[[f64; 3]]) -> Vec<f64> {
        let mut f = vec![0.0; 3 * x.len()];
        point_force(&c.rp, mat, &c.g, &c.h, x, &mut f);
        f
    }

    /// Fourth-order central difference: (8 (g(δ) − g(−δ)) − (g(2δ) − g(−2δ))) / (12 δ).
    const STENCIL: [(f64, f64); 4] = [(1.0, 8.0), (-1.0, -8.0), (2.0, -1.0), (-2.0, 1.0)];

    fn fd_force(c: &Case, mat: &ShellMaterial, step: f64) -> Vec<f64> {
        let mut out = vec![0.0; 3 * c.x.len()];
        let mut xp = c.x.clone();
        for a in 0..c.x.len() {
            for i in 0..3 {
                for (t, w) in STENCIL {
                    xp[a][i] = c.x[a][i] + t * step;
                    out[3 * a + i] += w * point_energy(&c.rp, mat, &c.g, &c.h, &xp) / (12.0 * step);
                }
                xp[a][i] = c.x[a][i];
            }
        }
        out
    }

    fn fd_tangent(c: &Case, mat: &ShellMaterial, step: f64) -> Vec<f64> {
        let nd = 3 * c.x.len();
        let mut out = vec![0.0; nd * nd];
        let mut xp = c.x.clone();
        for b in 0..c.x.len() {
            for j in 0..3 {
                for (t, w) in STENCIL {
                    xp[b][j] = c.x[b][j] + t * step;
                    let fp = force(c, mat, &xp);
                    for r in 0..nd {
                        out[r * nd + 3 * b + j] += w * fp[r] / (12.0 * step);
                    }
                }
                xp[b][j] = c.x[b][j];
            }
        }
        out
    }

    /// Three thicknesses with St. Venant-Kirchhoff, two each with the Hencky and Biot laws.
    fn thicknesses() -> Vec<ShellMaterial> {
        let mat = |h| ShellMaterial::new(7.0, 0.3, h).unwrap();
        let mut out: Vec<ShellMaterial> = [0.05, 1.0, 6.0].map(mat).into();
        for law in [MembraneLaw::Hencky, MembraneLaw::Biot] {
            out.extend([0.05, 1.0].map(|h| mat(h).with_membrane_law(law)));
        }
        out
    }

    #[test]
    fn force_matches_fd_gradient_of_energy() {
        let mut worst = 0.0f64;
        for seed in 0..8 {
            let k = 6 + (seed as usize % 5);
            let c = random_case(seed, k);
            for mat in thicknesses() {
                let f = force(&c, &mat, &c.x);
                let e = rel_err(&fd_force(&c, &mat, 1e-4), &f);
                worst = worst.max(e);
                assert!(e <= 1e-6, "seed {seed} h {}: {e:e}", mat.thickness());
            }
        }
        eprintln!("force vs FD gradient of energy: max relative error {worst:e}");
    }

    #[test]
    fn tangent_matches_fd_of_force_and_is_symmetric() {
        let (mut worst, mut asym) = (0.0f64, 0.0f64);
        for (seed, k) in [(11, 6), (12, 7), (13, 8), (14, 10), (15, 9), (16, 40)] {
            let c = random_case(seed, k);
            let nd = 3 * k;
            for mat in thicknesses() {
                let mut f = vec![0.0; nd];
                let mut km = vec![0.0; nd * nd];
                point_force_tangent(&c.rp, &mat, &c.g, &c.h, &c.x, &mut f, &mut km);
                assert_eq!(f, force(&c, &mat, &c.x));
                let e = rel_err(&fd_tangent(&c, &mat, 1e-4), &km);
                worst = worst.max(e);
                assert!(e <= 1e-6, "seed {seed} k {k} h {}: {e:e}", mat.thickness());
                let kmax = max_abs(&km);
                for r in 0..nd {
                    for s in 0..nd {
                        asym = asym.max((km[r * nd + s] - km[s * nd + r]).abs() / kmax);
                    }
                }
            }
        }
        assert!(asym <= 1e-14, "asymmetry {asym:e}");
        eprintln!("tangent vs FD of force: max relative error {worst:e}; asymmetry {asym:e}");
    }

    #[test]
    fn combined_variants_agree_and_accumulate() {
        let c = random_case(21, 8);
        let mat = ShellMaterial::new(3.0, 0.25, 0.3).unwrap();
        let nd = 24;
        let e0 = point_energy(&c.rp, &mat, &c.g, &c.h, &c.x);
        let f0 = force(&c, &mat, &c.x);
        let mut k0 = vec![0.0; nd * nd];
        let mut fd = vec![0.0; nd];
        point_force_tangent(&c.rp, &mat, &c.g, &c.h, &c.x, &mut fd, &mut k0);
        let mut f1 = vec![1.0; nd];
        let mut k1 = vec![2.0; nd * nd];
        let e1 = point_energy_force_tangent(&c.rp, &mat, &c.g, &c.h, &c.x, &mut f1, &mut k1);
        assert_eq!(e0, e1);
        for i in 0..nd {
            assert_eq!(f1[i], 1.0 + f0[i]);
        }
        for i in 0..nd * nd {
            assert_eq!(k1[i], 2.0 + k0[i]);
        }
        let mut f2 = vec![0.0; nd];
        let e2 = point_energy_force(&c.rp, &mat, &c.g, &c.h, &c.x, &mut f2);
        assert_eq!((e2, f2), (e0, f0));
        let st = point_state(&c.rp, &mat, &c.g, &c.h, &c.x);
        assert!((st.energy_density * st.da - e0).abs() <= 1e-14 * e0);
    }

    /// Energy/force/tangent checks for x = R X + t (stress free).
    fn check_rigid(g: &[[f64; 2]], h: &[[f64; 3]], xr: &[V3], what: &str) -> [f64; 3] {
        let rp = RefPoint::new(g, h, &to_arr(xr)).unwrap();
        let rot = rotation(V3::new(1.0, -2.0, 0.7), 70f64.to_radians());
        let t = V3::new(3.0, -1.0, 2.5);
        let x: Vec<V3> = xr.iter().map(|p| rot * p + t).collect();
        let xa = to_arr(&x);
        let (k, nd) = (x.len(), 3 * x.len());
        let mut out = [0.0f64; 3];
        for mat in thicknesses() {
            let h_t = mat.thickness();
            let gmax = g.iter().flatten().chain(h.iter().flatten());
            let gmax = gmax.fold(0.0f64, |m, v| m.max(v.abs()));
            let xmax = x.iter().fold(0.0f64, |m, p| m.max(p.norm()));
            let e_scale = mat.e() * (h_t + h_t.powi(3) / 12.0) * rp.da();
            let f_scale = e_scale * gmax * xmax;
            let mut f = vec![0.0; nd];
            let mut km = vec![0.0; nd * nd];
            let e = point_energy_force_tangent(&rp, &mat, g, h, &xa, &mut f, &mut km);
            let re = e.abs() / e_scale;
            let rf = max_abs(&f) / f_scale;
            assert!(re <= 1e-12, "{what}: energy {re:e}");
            assert!(rf <= 1e-12, "{what}: force {rf:e}");
            // Infinitesimal rigid rotation of the deformed configuration: δx_a = ω × x_a.
            let om = V3::new(0.3, 0.8, -0.5);
            let dx: Vec<f64> = x.iter().flat_map(|p| om.cross(p).data.0[0]).collect();
            let mut kdx = vec![0.0; nd];
            for r in 0..nd {
                kdx[r] = (0..nd).map(|s| km[r * nd + s] * dx[s]).sum();
            }
            let rk = max_abs(&kdx) / (max_abs(&km) * max_abs(&dx) * nd as f64);
            assert!(rk <= 1e-12, "{what}: K·rotation {rk:e}");
            // Infinitesimal translation too (Σ ∇N = 0 here).
            let mut kt = vec![0.0; nd];
            for r in 0..nd {
                kt[r] = (0..k).map(|b| km[r * nd + 3 * b + 1]).sum();
            }
            let rt = max_abs(&kt) / (max_abs(&km) * nd as f64);
            assert!(rt <= 1e-12, "{what}: K·translation {rt:e}");
            out = [out[0].max(re), out[1].max(rf), out[2].max(rk)];
        }
        out
    }

    #[test]
    fn rigid_body_motion_is_stress_free() {
        let mut rng = Rng::new(5);
        let (g, h) = bernstein2(0.27, 0.41);
        // Control points at the domain points of the triangle, on a cylinder of radius 1.5, noisy.
        let dom = [
            (0.0, 0.0),
            (1.0, 0.0),
            (0.0, 1.0),
            (0.5, 0.0),
            (0.0, 0.5),
            (0.5, 0.5),
        ];
        let xr: Vec<V3> = dom
            .iter()
            .map(|&p| near_cylinder(&mut rng, p, 0.05))
            .collect();
        let r1 = check_rigid(&g, &h, &xr, "Bernstein P2");
        let nodes = random_nodes(&mut rng, 9);
        let (g, h) = reproducing_functions(&mut rng, &nodes, (0.4, 0.6));
        let xr: Vec<V3> = nodes
            .iter()
            .map(|&p| near_cylinder(&mut rng, p, 0.05))
            .collect();
        let r2 = check_rigid(&g, &h, &xr, "random P2-reproducing");
        eprintln!(
            "rigid motion (70 deg): energy/E h dA {:e}, force rel {:e}, K·rot rel {:e}",
            r1[0].max(r2[0]),
            r1[1].max(r2[1]),
            r1[2].max(r2[2])
        );
    }

    /// Flat reference X = J ξ in the xy-plane (J sheared), current x = F X.
    fn homogeneous(j: &Matrix3x2<f64>, fmat: &M3) -> Setup {
        let z = V3::zeros();
        let (g, h, xr) = taylor(&[z, j.column(0).into(), j.column(1).into(), z, z, z]);
        let rp = RefPoint::new(&g, &h, &xr).unwrap();
        let fj = fmat * j;
        let (_, _, x) = taylor(&[
            V3::new(0.3, 0.1, -0.2),
            fj.column(0).into(),
            fj.column(1).into(),
            z,
            z,
            z,
        ]);
        (rp, g, h, x)
    }

    #[test]
    fn membrane_only_homogeneous_stretch() {
        let mat = ShellMaterial::new(210e3, 0.3, 0.01).unwrap();
        let c = mat.plane_stress();
        // Equibiaxial stretch by ε on the unit-square parametrisation.
        let eps = 1e-3;
        let j = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let (rp, g, h, x) = homogeneous(&j, &(M3::identity() * (1.0 + eps)));
        let st = point_state(&rp, &mat, &g, &h, &x);
        let e = eps + 0.5 * eps * eps;
        let want = V3::new(e, e, 0.0);
        // ½ (a − A) cancels: absolute round-off ~ 1e-16.
        assert!((st.membrane_strain - want).norm() <= 1e-12 * e);
        let n_want = mat.thickness() * c * want;
        assert!((st.resultants - n_want).norm() <= 1e-12 * n_want.norm());
        let nn = mat.thickness() * mat.e() / (1.0 - mat.nu()) * e;
        assert!((st.resultants[0] - nn).abs() <= 1e-12 * nn);
        assert_eq!(st.bending_strain, V3::zeros());
        assert_eq!(st.moments, V3::zeros());
        let en = point_energy(&rp, &mat, &g, &h, &x);
        assert!((en - 0.5 * n_want.dot(&want)).abs() <= 1e-11 * en);

        // General in-plane F on a sheared parametrisation, then a rotation out of the plane:
        // ε_cart = [e1 e2]ᵀ ½ (FᵀF − I) [e1 e2].
        let j = Matrix3x2::new(2.0, 0.7, 0.4, 1.5, 0.0, 0.0);
        let f2 = M3::new(1.02, 0.01, 0.0, -0.005, 0.97, 0.0, 0.0, 0.0, 1.0);
        let fr = rotation(V3::new(0.2, 1.0, 0.4), 1.1) * f2;
        let (rp, g, h, x) = homogeneous(&j, &fr);
        let st = point_state(&rp, &mat, &g, &h, &x);
        let green = 0.5 * (f2.transpose() * f2 - M3::identity());
        let (e1, e2) = (rp.e1(), rp.e2());
        assert!((e1 - j.column(0).normalize()).norm() < 1e-15 && e2.z.abs() < 1e-15);
        let want = V3::new(
            e1.dot(&(green * e1)),
            e2.dot(&(green * e2)),
            2.0 * e1.dot(&(green * e2)),
        );
        let err = (st.membrane_strain - want).norm() / want.norm();
        assert!(err <= 1e-13, "{err:e}");
        assert!(
            (st.resultants - mat.membrane_resultants(&want)).norm() <= 1e-12 * st.resultants.norm()
        );
        assert!(st.bending_strain.norm() <= 1e-15);
    }

    /// Flat reference X = J ξ (+X0), current: the inextensional cylinder of radius R whose
    /// generators are perpendicular to the in-plane unit vector d (bending towards +z = n0).
    fn bent_cylinder(j: &Matrix3x2<f64>, x0: V3, d: V3, rr: f64) -> Setup {
        let z = V3::zeros();
        let (g, h, xr) = taylor(&[x0, j.column(0).into(), j.column(1).into(), z, z, z]);
        let rp = RefPoint::new(&g, &h, &xr).unwrap();
        let ez = V3::z();
        let dp = ez.cross(&d);
        let u = x0.dot(&d);
        let th = u / rr;
        let r = rr * th.sin() * d + x0.dot(&dp) * dp + rr * (1.0 - th.cos()) * ez;
        // ∂x/∂X (3×3 acting on in-plane vectors) and ∂²x/∂X² = t2 (d·U)(d·V).
        let dxdx = (th.cos() * d + th.sin() * ez) * d.transpose() + dp * dp.transpose();
        let t2 = (-th.sin() * d + th.cos() * ez) / rr;
        let j1: V3 = j.column(0).into();
        let j2: V3 = j.column(1).into();
        let (c1, c2) = (d.dot(&j1), d.dot(&j2));
        let (_, _, x) = taylor(&[
            r,
            dxdx * j1,
            dxdx * j2,
            t2 * c1 * c1,
            t2 * c1 * c2,
            t2 * c2 * c2,
        ]);
        (rp, g, h, x)
    }

    #[test]
    fn pure_bending_to_cylinder() {
        let mat = ShellMaterial::new(1e4, 0.3, 0.02).unwrap();
        let d_rig = mat.flexural_rigidity();
        let rr = 0.8;
        // Unit-square parametrisation, bending about the y axis at the origin.
        let j = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let (rp, g, h, x) = bent_cylinder(&j, V3::zeros(), V3::x(), rr);
        let st = point_state(&rp, &mat, &g, &h, &x);
        assert!((st.bending_strain - V3::new(-1.0 / rr, 0.0, 0.0)).norm() <= 1e-15);
        assert!(st.membrane_strain.norm() <= 1e-15);
        let w = 0.5 * d_rig / (rr * rr);
        assert!((st.energy_density - w).abs() <= 1e-14 * w);
        let m_want = V3::new(-d_rig / rr, -mat.nu() * d_rig / rr, 0.0);
        assert!((st.moments - m_want).norm() <= 1e-14 * m_want.norm());

        // Sheared, scaled parametrisation; bending direction at 35° away from the origin.
        let j = Matrix3x2::new(1.7, 0.6, -0.3, 1.2, 0.0, 0.0);
        let phi = 35f64.to_radians();
        let d = V3::new(phi.cos(), phi.sin(), 0.0);
        let (rp, g, h, x) = bent_cylinder(&j, V3::new(0.4, -0.9, 0.0), d, rr);
        let st = point_state(&rp, &mat, &g, &h, &x);
        let (c, s) = (d.dot(&rp.e1()), d.dot(&rp.e2()));
        let want = -V3::new(c * c, s * s, 2.0 * c * s) / rr;
        let err = (st.bending_strain - want).norm() / want.norm();
        assert!(err <= 1e-14, "{err:e}");
        assert!(st.membrane_strain.norm() <= 1e-14, "{}", st.membrane_strain);
        assert!((st.energy_density - w).abs() <= 1e-13 * w);
        let en = point_energy(&rp, &mat, &g, &h, &x);
        assert!((en - w * rp.da()).abs() <= 1e-13 * en);
        let det = Matrix2::new(j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]).determinant();
        assert!((rp.da() - det).abs() <= 1e-15 * det);
        eprintln!(
            "pure bending: κ = {:?} (want {:?}), ε_mem = {:e}, W/(D/2R²) − 1 = {:e}",
            st.bending_strain.as_slice(),
            want.as_slice(),
            st.membrane_strain.norm(),
            st.energy_density / w - 1.0
        );
    }
}
