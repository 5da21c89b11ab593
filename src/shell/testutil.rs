//! Synthetic bases and random data for the shell kernel tests.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

type V3 = Vector3<f64>;

/// SplitMix64: deterministic, dependency-free.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn vec3(&mut self, amp: f64) -> V3 {
        V3::new(
            self.uniform(-amp, amp),
            self.uniform(-amp, amp),
            self.uniform(-amp, amp),
        )
    }
}

/// Derivatives of the six quadratic Bernstein polynomials on the triangle (0,0), (1,0), (0,1)
/// at (ξ, η): exact, with Σ ∇B = 0 and Σ ∇²B = 0 (partition of unity).
pub fn bernstein2(xi: f64, eta: f64) -> (Vec<[f64; 2]>, Vec<[f64; 3]>) {
    let l = [1.0 - xi - eta, xi, eta];
    let gl = [[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]];
    let terms = [
        (0, 0, 1.0),
        (1, 1, 1.0),
        (2, 2, 1.0),
        (0, 1, 2.0),
        (0, 2, 2.0),
        (1, 2, 2.0),
    ];
    let mut g = Vec::new();
    let mut h = Vec::new();
    for (p, q, c) in terms {
        g.push([
            c * (gl[p][0] * l[q] + l[p] * gl[q][0]),
            c * (gl[p][1] * l[q] + l[p] * gl[q][1]),
        ]);
        let hh = |a: usize, b: usize| c * (gl[p][a] * gl[q][b] + gl[p][b] * gl[q][a]);
        h.push([hh(0, 0), hh(0, 1), hh(1, 1)]);
    }
    (g, h)
}

/// (gradients, Hessians, control points).
pub type Functions = (Vec<[f64; 2]>, Vec<[f64; 3]>, Vec<[f64; 3]>);

/// Local Taylor basis 1, Δξ, Δη, ½Δξ², ΔξΔη, ½Δη² at its own centre, with the control points
/// `d = [r, r_,1, r_,2, r_,11, r_,12, r_,22]` of a map: reproduces r_,α and r_,αβ exactly.
pub fn taylor(d: &[V3; 6]) -> Functions {
    let g = vec![
        [0.0, 0.0],
        [1.0, 0.0],
        [0.0, 1.0],
        [0.0, 0.0],
        [0.0, 0.0],
        [0.0, 0.0],
    ];
    let h = vec![
        [0.0; 3],
        [0.0; 3],
        [0.0; 3],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let x = d.iter().map(|v| [v.x, v.y, v.z]).collect();
    (g, h, x)
}

/// Random "functions" attached to the parametric nodes `nodes`, with derivatives at `centre`
/// that reproduce the quadratics exactly (Σ_a ∂^γN_a p(ξ_a) = ∂^γp(centre), p ∈ P2, |γ| = 1, 2),
/// as a DMS/RKDMS basis does; the rest is random. Implies Σ ∇N_a = 0 and Σ ∇²N_a = 0.
pub fn reproducing_functions(
    rng: &mut Rng,
    nodes: &[(f64, f64)],
    centre: (f64, f64),
) -> (Vec<[f64; 2]>, Vec<[f64; 3]>) {
    let k = nodes.len();
    assert!(k >= 6);
    let m = DMatrix::from_fn(6, k, |j, a| {
        let (du, dv) = (nodes[a].0 - centre.0, nodes[a].1 - centre.1);
        [1.0, du, dv, du * du, du * dv, dv * dv][j]
    });
    let gram = (&m * m.transpose())
        .try_inverse()
        .expect("nodes on a conic");
    // Targets: ∂/∂ξ1, ∂/∂ξ2, ∂²/∂ξ1², ∂²/∂ξ1∂ξ2, ∂²/∂ξ2² of the monomials at the centre.
    let targets: [[f64; 6]; 5] = [
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 2.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
    ];
    let comps: Vec<DVector<f64>> = targets
        .iter()
        .map(|t| {
            let g = DVector::from_fn(k, |_, _| rng.uniform(-1.0, 1.0));
            let r = &m * &g - DVector::from_row_slice(t);
            g - m.transpose() * (&gram * r)
        })
        .collect();
    let grads = (0..k).map(|a| [comps[0][a], comps[1][a]]).collect();
    let hess = (0..k)
        .map(|a| [comps[2][a], comps[3][a], comps[4][a]])
        .collect();
    (grads, hess)
}

/// `k` random parametric nodes in the unit square.
pub fn random_nodes(rng: &mut Rng, k: usize) -> Vec<(f64, f64)> {
    (0..k)
        .map(|_| (rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)))
        .collect()
}

/// Rotation by `angle` about `axis` (Rodrigues).
pub fn rotation(axis: V3, angle: f64) -> Matrix3<f64> {
    let u = axis.normalize();
    let k = Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0);
    Matrix3::identity() + angle.sin() * k + (1.0 - angle.cos()) * k * k
}

/// Point (u, v) of a cylinder of radius 1.5 (axis along y, through (0, 0, 1.5)), with noise.
pub fn near_cylinder(rng: &mut Rng, (u, v): (f64, f64), noise: f64) -> V3 {
    let r = 1.5;
    V3::new(r * (u / r).sin(), v, r * (1.0 - (u / r).cos())) + rng.vec3(noise)
}

pub fn to_arr(v: &[V3]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p.x, p.y, p.z]).collect()
}
