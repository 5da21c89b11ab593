//! Reference rules: Gauss–Legendre / Gauss–Jacobi on [-1, 1] computed by Newton iteration, the
//! collapsed (Duffy / Stroud conical) product rules on the triangle, and the classic symmetric
//! low-order triangle rules.
//!
//! A triangle rule is a list of `(λ, w)`: barycentric coordinates `λ = [λ0, λ1, λ2]` relative to the
//! triangle's vertices `(v0, v1, v2)` (point `p = λ0 v0 + λ1 v1 + λ2 v2`) and a weight `w`; the weights
//! sum to 1, i.e. they are fractions of the triangle's area.

use std::sync::OnceLock;

use crate::error::{Error, Result};

/// A reference triangle rule: barycentric point and weight (weights sum to 1).
pub type BaryRule = Vec<([f64; 3], f64)>;

/// Largest polynomial degree accepted by [`triangle_rule`] (and by every [`super::Rule`]).
pub const MAX_DEGREE: usize = 40;

/// Value and derivative of the Jacobi polynomial `P_n^{(a,b)}` at `x` (`n >= 1`, `|x| < 1`).
fn jacobi_eval(n: usize, a: f64, b: f64, x: f64) -> (f64, f64) {
    debug_assert!(n >= 1);
    let mut p_prev = 1.0; // P_0
    let mut p = 0.5 * ((a + b + 2.0) * x + (a - b)); // P_1
    for k in 2..=n {
        let k = k as f64;
        let s = 2.0 * k + a + b;
        let c0 = 2.0 * k * (k + a + b) * (s - 2.0);
        let c1 = (s - 1.0) * (s * (s - 2.0) * x + a * a - b * b);
        let c2 = 2.0 * (k + a - 1.0) * (k + b - 1.0) * s;
        let p_next = (c1 * p - c2 * p_prev) / c0;
        p_prev = p;
        p = p_next;
    }
    // (2n+a+b)(1-x²) P_n' = n[(a-b) - (2n+a+b)x] P_n + 2(n+a)(n+b) P_{n-1}
    let nf = n as f64;
    let s = 2.0 * nf + a + b;
    let dp =
        (nf * ((a - b) - s * x) * p + 2.0 * (nf + a) * (nf + b) * p_prev) / (s * (1.0 - x * x));
    (p, dp)
}

fn factorial(k: u32) -> f64 {
    (1..=k).map(f64::from).product()
}

/// Gauss–Jacobi rule with `n` points for the weight `(1-x)^alpha (1+x)^beta` on [-1, 1]:
/// exact for polynomials of degree `2n - 1`. Nodes ascending, all strictly inside (-1, 1).
///
/// Nodes are the roots of `P_n^{(alpha,beta)}`, found one by one by Newton iteration with deflation
/// of the roots already found (so each iteration converges to a new root), then polished by plain
/// Newton. Weights are `∝ 1 / ((1-x²) P_n'(x)²)`, normalised to the exact weight integral
/// `2^{alpha+beta+1} alpha! beta! / (alpha+beta+1)!`.
pub fn gauss_jacobi(n: usize, alpha: u32, beta: u32) -> Result<(Vec<f64>, Vec<f64>)> {
    if n == 0 {
        return Err(Error::Quadrature("Gauss–Jacobi rule with 0 points".into()));
    }
    let (a, b) = (f64::from(alpha), f64::from(beta));
    let nf = n as f64;
    let mut roots: Vec<f64> = Vec::with_capacity(n);
    for i in 0..n {
        // Chebyshev-like initial guess (descending), refined by deflated Newton.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut converged = false;
        for _ in 0..200 {
            let (p, dp) = jacobi_eval(n, a, b, x);
            let defl: f64 = roots.iter().map(|r| 1.0 / (x - r)).sum();
            let denom = dp / p - defl;
            let dx = if p == 0.0 { 0.0 } else { 1.0 / denom };
            x -= dx;
            x = x.clamp(-1.0 + 1e-300, 1.0 - 1e-300);
            if dx.abs() <= 1e-15 * (1.0 + x.abs()) {
                converged = true;
                break;
            }
        }
        // Polish with plain Newton (no deflation round-off).
        for _ in 0..3 {
            let (p, dp) = jacobi_eval(n, a, b, x);
            if p == 0.0 || !dp.is_finite() || dp == 0.0 {
                break;
            }
            x -= p / dp;
        }
        if !converged || !x.is_finite() || x <= -1.0 || x >= 1.0 {
            return Err(Error::Quadrature(format!(
                "Gauss–Jacobi(n={n}, alpha={alpha}, beta={beta}): Newton iteration failed for root {i}"
            )));
        }
        roots.push(x);
    }
    roots.sort_by(f64::total_cmp);
    for w in roots.windows(2) {
        if w[1] - w[0] <= 1e-14 {
            return Err(Error::Quadrature(format!(
                "Gauss–Jacobi(n={n}, alpha={alpha}, beta={beta}): duplicate root {}",
                w[0]
            )));
        }
    }
    let mut weights: Vec<f64> = roots
        .iter()
        .map(|&x| {
            let (_, dp) = jacobi_eval(n, a, b, x);
            1.0 / ((1.0 - x * x) * dp * dp)
        })
        .collect();
    let total = 2f64.powi((alpha + beta + 1) as i32) * factorial(alpha) * factorial(beta)
        / factorial(alpha + beta + 1);
    let sum: f64 = weights.iter().sum();
    for w in &mut weights {
        *w *= total / sum;
    }
    Ok((roots, weights))
}

/// Gauss–Legendre rule with `n` points on [-1, 1] (exact to degree `2n - 1`), nodes ascending.
pub fn gauss_legendre(n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    gauss_jacobi(n, 0, 0)
}

/// Collapsed (Duffy / Stroud conical) product rule on the triangle, exact for all polynomials of
/// total degree `<= degree` (`0 <= degree <= MAX_DEGREE`), with `(degree/2 + 1)²` points, all
/// strictly interior, all weights positive.
///
/// With the reference triangle (0,0), (1,0), (0,1) and `x = u`, `y = v (1 - u)`, `dx dy = (1-u) du dv`:
/// `u` uses Gauss–Jacobi with weight `(1-u)` and `v` Gauss–Legendre, `n = degree/2 + 1` points each.
/// Barycentric coordinates are `[(1-u)(1-v), u, v(1-u)]` (each formed as a product, no cancellation).
pub fn triangle_rule(degree: usize) -> Result<BaryRule> {
    check_degree(degree)?;
    let n = degree / 2 + 1;
    let (tj, wj) = gauss_jacobi(n, 1, 0)?;
    let (tl, wl) = gauss_legendre(n)?;
    let mut rule = Vec::with_capacity(n * n);
    for (&tu, &wu) in tj.iter().zip(&wj) {
        // u = (1 + t)/2, 1 - u = (1 - t)/2 (computed directly for accuracy).
        let u = 0.5 * (1.0 + tu);
        let one_u = 0.5 * (1.0 - tu);
        for (&tv, &wv) in tl.iter().zip(&wl) {
            let v = 0.5 * (1.0 + tv);
            let one_v = 0.5 * (1.0 - tv);
            // ∫_T f = Σ (wu/4)(wv/2) f; the reference area is 1/2, so normalised weight = wu wv / 4.
            rule.push(([one_u * one_v, u, v * one_u], 0.25 * wu * wv));
        }
    }
    Ok(rule)
}

/// Error unless `degree <= MAX_DEGREE`.
pub fn check_degree(degree: usize) -> Result<()> {
    if degree > MAX_DEGREE {
        return Err(Error::Quadrature(format!(
            "triangle rule of degree {degree} requested; supported degrees are 0..={MAX_DEGREE}"
        )));
    }
    Ok(())
}

/// 1-point centroid rule, degree 1.
pub fn centroid_rule() -> BaryRule {
    let t = 1.0 / 3.0;
    vec![([t, t, t], 1.0)]
}

/// 3-point interior rule: points (2/3, 1/6, 1/6) and permutations, weights 1/3; degree 2.
/// (Together with edge trisection this is the paper's 27-point rule.)
pub fn interior3_rule() -> BaryRule {
    let (a, b) = (2.0 / 3.0, 1.0 / 6.0);
    let w = 1.0 / 3.0;
    vec![([a, b, b], w), ([b, a, b], w), ([b, b, a], w)]
}

/// 3-point edge-midpoint rule: points (1/2, 1/2, 0) and permutations, weights 1/3; degree 2.
/// The points lie on the edges (not interior).
pub fn midpoint3_rule() -> BaryRule {
    let w = 1.0 / 3.0;
    vec![
        ([0.0, 0.5, 0.5], w),
        ([0.5, 0.0, 0.5], w),
        ([0.5, 0.5, 0.0], w),
    ]
}

/// 7-point degree-5 rule (Radon 1948; Hammer, Marlowe & Stroud): the centroid with weight 9/40 and
/// two 3-point orbits `(a, a, 1-2a)` with
/// `a1 = (6 - √15)/21`, `w1 = (155 - √15)/1200` and `a2 = (6 + √15)/21`, `w2 = (155 + √15)/1200`.
pub fn radon7_rule() -> BaryRule {
    let s = 15f64.sqrt();
    let t = 1.0 / 3.0;
    let mut rule = vec![([t, t, t], 9.0 / 40.0)];
    for (a, w) in [
        ((6.0 - s) / 21.0, (155.0 - s) / 1200.0),
        ((6.0 + s) / 21.0, (155.0 + s) / 1200.0),
    ] {
        let b = 1.0 - 2.0 * a;
        rule.push(([b, a, a], w));
        rule.push(([a, b, a], w));
        rule.push(([a, a, b], w));
    }
    rule
}

/// The rule with the fewest points among those available that is exact to `degree`:
/// centroid (degree <= 1), interior 3-point (2), collapsed 4-point (3), Radon 7-point (4, 5),
/// collapsed product (>= 6). All points strictly interior, all weights positive.
/// Cached: computed once per degree per process.
pub fn reference_rule(degree: usize) -> Result<&'static [([f64; 3], f64)]> {
    check_degree(degree)?;
    static CACHE: OnceLock<Vec<OnceLock<BaryRule>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| (0..=MAX_DEGREE).map(|_| OnceLock::new()).collect());
    let slot = &cache[degree];
    if let Some(r) = slot.get() {
        return Ok(r);
    }
    let rule = match degree {
        0 | 1 => centroid_rule(),
        2 => interior3_rule(),
        4 | 5 => radon7_rule(),
        _ => triangle_rule(degree)?,
    };
    Ok(slot.get_or_init(|| rule))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ x^i y^j over the reference triangle (0,0),(1,0),(0,1) = i! j! / (i+j+2)!.
    fn exact_monomial(i: u32, j: u32) -> f64 {
        // i!/(i+j+2)! * j! as a product of ratios to keep precision.
        let mut v = 1.0;
        for k in 1..=j {
            v *= f64::from(k) / f64::from(i + k);
        }
        v / (f64::from(i + j + 1) * f64::from(i + j + 2))
    }

    /// Max relative error over all monomials of degree <= `deg` for a barycentric rule
    /// (x = λ1, y = λ2 on the reference triangle whose area is 1/2).
    fn max_rel_error(rule: &[([f64; 3], f64)], deg: u32) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..=deg {
            for j in 0..=(deg - i) {
                let q: f64 = rule
                    .iter()
                    .map(|(l, w)| 0.5 * w * l[1].powi(i as i32) * l[2].powi(j as i32))
                    .sum();
                let e = exact_monomial(i, j);
                worst = worst.max(((q - e) / e).abs());
            }
        }
        worst
    }

    fn check_interior(rule: &[([f64; 3], f64)]) {
        for (l, w) in rule {
            assert!(*w > 0.0);
            assert!(l.iter().all(|&x| x > 0.0 && x < 1.0), "{l:?}");
            assert!((l[0] + l[1] + l[2] - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn exact_monomial_formula() {
        assert!((exact_monomial(0, 0) - 0.5).abs() < 1e-16);
        assert!((exact_monomial(1, 0) - 1.0 / 6.0).abs() < 1e-16);
        assert!((exact_monomial(1, 1) - 1.0 / 24.0).abs() < 1e-16);
        assert!((exact_monomial(2, 3) - 2.0 * 6.0 / 5040.0).abs() < 1e-18);
    }

    #[test]
    fn gauss_legendre_1d_exact() {
        for n in 1..=30 {
            let (x, w) = gauss_legendre(n).unwrap();
            assert_eq!(x.len(), n);
            for k in 0..(2 * n) {
                let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(k as i32)).sum();
                let e = if k % 2 == 1 {
                    0.0
                } else {
                    2.0 / (k as f64 + 1.0)
                };
                assert!((q - e).abs() < 1e-14, "n={n} k={k}: {q} vs {e}");
            }
            // symmetry of the Legendre nodes
            for i in 0..n {
                assert!((x[i] + x[n - 1 - i]).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn gauss_jacobi_1d_exact() {
        // ∫_{-1}^{1} (1-x) x^k dx
        for n in 1..=30 {
            let (x, w) = gauss_jacobi(n, 1, 0).unwrap();
            for k in 0..(2 * n) {
                let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(k as i32)).sum();
                let kf = k as f64;
                let even = if k % 2 == 0 { 2.0 / (kf + 1.0) } else { 0.0 };
                let odd = if k % 2 == 1 { 2.0 / (kf + 2.0) } else { 0.0 };
                let e = even - odd;
                assert!((q - e).abs() < 1e-14, "n={n} k={k}: {q} vs {e}");
            }
        }
        // n = 1: root (b - a)/(a + b + 2) = -1/3
        let (x, w) = gauss_jacobi(1, 1, 0).unwrap();
        assert!((x[0] + 1.0 / 3.0).abs() < 1e-15 && (w[0] - 2.0).abs() < 1e-15);
    }

    #[test]
    fn collapsed_rules_exact_to_degree_20() {
        for deg in 0..=20 {
            let rule = triangle_rule(deg).unwrap();
            assert_eq!(rule.len(), (deg / 2 + 1).pow(2));
            check_interior(&rule);
            let s: f64 = rule.iter().map(|r| r.1).sum();
            assert!((s - 1.0).abs() < 1e-14);
            let e = max_rel_error(&rule, deg as u32);
            assert!(e < 1e-13, "degree {deg}: rel error {e}");
        }
    }

    #[test]
    fn collapsed_rules_high_degree() {
        for deg in 21..=MAX_DEGREE {
            let rule = triangle_rule(deg).unwrap();
            check_interior(&rule);
            let e = max_rel_error(&rule, deg as u32);
            assert!(e < 1e-12, "degree {deg}: rel error {e}");
        }
        assert!(triangle_rule(MAX_DEGREE + 1).is_err());
    }

    #[test]
    fn collapsed_rule_not_exact_beyond_degree() {
        // Sanity check of the test itself: a degree-d rule fails somewhere at degree d + 1 (d odd).
        for deg in [1usize, 3, 5, 9] {
            let rule = triangle_rule(deg).unwrap();
            assert!(max_rel_error(&rule, deg as u32 + 1) > 1e-6, "degree {deg}");
        }
    }

    #[test]
    fn symmetric_rules_exact() {
        let cases: [(BaryRule, u32); 4] = [
            (centroid_rule(), 1),
            (interior3_rule(), 2),
            (midpoint3_rule(), 2),
            (radon7_rule(), 5),
        ];
        for (rule, deg) in &cases {
            let s: f64 = rule.iter().map(|r| r.1).sum();
            assert!((s - 1.0).abs() < 1e-15);
            let e = max_rel_error(rule, *deg);
            assert!(e < 1e-13, "degree {deg}: rel error {e}");
            // and not exact one degree higher
            assert!(max_rel_error(rule, *deg + 1) > 1e-6, "degree {deg}");
        }
        check_interior(&centroid_rule());
        check_interior(&interior3_rule());
        check_interior(&radon7_rule());
    }

    #[test]
    fn reference_rule_picks_exact_rule() {
        let sizes = [1, 1, 3, 4, 7, 7, 16, 16, 25];
        for (deg, &n) in sizes.iter().enumerate() {
            let rule = reference_rule(deg).unwrap();
            assert_eq!(rule.len(), n, "degree {deg}");
            check_interior(rule);
            assert!(max_rel_error(rule, deg as u32) < 1e-13, "degree {deg}");
        }
        for deg in 9..=MAX_DEGREE {
            assert!(max_rel_error(reference_rule(deg).unwrap(), deg as u32) < 1e-12);
        }
        assert!(reference_rule(MAX_DEGREE + 1).is_err());
    }
}
