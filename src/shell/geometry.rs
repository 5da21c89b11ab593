//! Reference mid-surfaces of the shell benchmarks: analytic maps from the parametric plane to
//! R³ and their discrete spline representation (control points).
//!
//! Conventions (all maps):
//!
//! * A [`SurfaceMap`] sends the parametric point p = (ξ, η) (the coordinates of the planar
//!   triangulation the basis lives on) to r(ξ, η) ∈ R³. [`SurfaceMap::jet`] returns the three
//!   Cartesian components x, y, z, each as a [`Jet`] `(value, [∂/∂ξ, ∂/∂η], [ξξ, ξη, ηη])`,
//!   i.e. the same layout the bases use for their Hessians.
//! * Every map is oriented so that the unit normal n = r,ξ × r,η / |r,ξ × r,η| is +z for the
//!   plane and points **outward** (away from the axis or the centre) for the cylinder, the
//!   sphere patch and the octant.
//! * Lengths are the caller's units. The curved maps use arc-length-like parameters, so the
//!   parametric mesh is (close to) isometric to the surface and element sizes carry over.
//!
//! Control points (dms.md §7): for plain DMS the coefficients of the geometry are **not**
//! nodal values of r. [`control_points_qi`] applies the basis' blossom quasi-interpolant to each
//! component (exact for quadratic maps, O(h³) for smooth ones; it needs first and second
//! derivatives). [`control_points_l2`] solves the L² projection Σ_b M_ab c_b = ∫ N_a r with
//! M_ab = ∫ N_a N_b on the table's quadrature (values of the map only), which is the
//! recommended choice for maps that are not smooth on the closed domain, such as the
//! [`Octant`] at its pole. The shell then computes a_α, n, κ₀ from the discrete surface
//! Σ_a N_a c_a, not from the analytic map, so initial strains vanish.

use super::super::basis::table::BasisTable;
use super::super::basis::{Basis, BasisPoint, Jet};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::{Assembler, DofPattern, SpdSolver};
use crate::plate::{assemble_blocks, load_vector, pattern};
use crate::quadrature::{QuadPoint, Rule};

/// A smooth map (ξ, η) ↦ r ∈ R³ with first and second derivatives.
pub trait SurfaceMap: Sync {
    /// x, y, z components of r at `p`, each with gradient and Hessian (ξξ, ξη, ηη) with
    /// respect to the parametric coordinates.
    fn jet(&self, p: &Vec2) -> [Jet; 3];

    /// Position r(p) only.
    fn position(&self, p: &Vec2) -> [f64; 3] {
        let j = self.jet(p);
        [j[0].0, j[1].0, j[2].0]
    }
}

/// The plane r = origin + scale · (ξ, η, 0); normal +z (for scale > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub origin: [f64; 3],
    pub scale: f64,
}

impl SurfaceMap for Plane {
    fn jet(&self, p: &Vec2) -> [Jet; 3] {
        let s = self.scale;
        [
            (self.origin[0] + s * p.x, [s, 0.0], [0.0; 3]),
            (self.origin[1] + s * p.y, [0.0, s], [0.0; 3]),
            (self.origin[2], [0.0; 2], [0.0; 3]),
        ]
    }
}

/// Circular cylinder of radius R with its **axis along y** through the origin, parametrized by
/// (s, y) with s the arc length along the circumference measured from the generator through
/// (0, y, R):
///
/// r(s, y) = (R sin(s/R), y, R cos(s/R)).
///
/// The map is an isometry (area of a parameter patch = Δs · Δy); n = (sin, 0, cos)(s/R) points
/// outward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    pub radius: f64,
}

impl SurfaceMap for Cylinder {
    fn jet(&self, p: &Vec2) -> [Jet; 3] {
        let r = self.radius;
        let (sn, cs) = (p.x / r).sin_cos();
        [
            (r * sn, [cs, 0.0], [-sn / r, 0.0, 0.0]),
            (p.y, [0.0, 1.0], [0.0; 3]),
            (r * cs, [-sn, 0.0], [-cs / r, 0.0, 0.0]),
        ]
    }
}

/// The surface of revolution r = (ρ cos φ, ρ sin φ, z) with ρ, z functions of ξ and φ of
/// (ξ, η): the jets of x, y from those of ρ and φ (via w = x + i y = ρ e^{iφ}).
///
/// `rho`, `z`: value, first and second derivative in ξ; `phi`: value, [φ_ξ, φ_η],
/// [φ_ξξ, φ_ξη, φ_ηη].
fn revolution_jet(rho: [f64; 3], z: [f64; 3], phi: Jet) -> [Jet; 3] {
    let [r, r1, r2] = rho;
    let (f, [fx, fy], [fxx, fxy, fyy]) = phi;
    let (sn, cs) = f.sin_cos();
    // (A + iB) e^{iφ} = (A cos φ − B sin φ) + i (A sin φ + B cos φ)
    let rot = |a: f64, b: f64| (a * cs - b * sn, a * sn + b * cs);
    let wx = rot(r1, r * fx);
    let wy = rot(0.0, r * fy);
    let wxx = rot(r2 - r * fx * fx, 2.0 * r1 * fx + r * fxx);
    let wxy = rot(-r * fx * fy, r1 * fy + r * fxy);
    let wyy = rot(-r * fy * fy, r * fyy);
    [
        (r * cs, [wx.0, wy.0], [wxx.0, wxy.0, wyy.0]),
        (r * sn, [wx.1, wy.1], [wxx.1, wxy.1, wyy.1]),
        (z[0], [z[1], 0.0], [z[2], 0.0, 0.0]),
    ]
}

/// The plane in polar coordinates: ξ is the radius and η the arc length at the radius `c`,
///
/// r(ξ, η) = origin + (ξ cos(η/c), ξ sin(η/c), 0),
///
/// so the parameter rectangle [r0, r1] × [c φ0, c φ1] is the annulus or sector
/// r0 ≤ ρ ≤ r1, φ0 ≤ φ ≤ φ1 (radians), with elements of aspect about 1 near ρ = c. A rectangle
/// mesh keeps its tags: `left` is the inner circle, `right` the outer one, `bottom` the radial
/// edge at φ0 and `top` the one at φ1 (the two sides of the slit of a full annulus). The normal is
/// +z; r0 must be positive (ξ = 0 is the degenerate centre).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Polar {
    pub origin: [f64; 3],
    pub reference_radius: f64,
}

impl SurfaceMap for Polar {
    fn jet(&self, p: &Vec2) -> [Jet; 3] {
        let c = self.reference_radius;
        let mut j = revolution_jet(
            [p.x, 1.0, 0.0],
            [0.0; 3],
            (p.y / c, [0.0, 1.0 / c], [0.0; 3]),
        );
        for (k, o) in self.origin.iter().enumerate() {
            j[k].0 += o;
        }
        j
    }
}

/// Rectangular patch of a sphere of radius r centred at the origin (the paper's missing Eq. 40,
/// benchmarks.md §4): with the polar angle θ = ξ/r (from +z) and the azimuth φ = η/r (from +x
/// towards +y),
///
/// r(ξ, η) = r (sin θ cos φ, sin θ sin φ, cos θ),   ξ ∈ [r θ0, r θ1], η ∈ [r φ0, r φ1].
///
/// The parameter rectangle is `[r θ0, r θ1] × [r φ0, r φ1]`, proportional to (r θ, r φ)
/// (ξ is meridional arc length; η is arc length only on the equator). Area of the patch:
/// r² (cos θ0 − cos θ1)(φ1 − φ0). The hemisphere with an 18° hole of §5.4 is θ ∈ [π/10, π/2],
/// φ ∈ [0, π/2] per quarter. The normal points outward. The fields `theta*`, `phi*` only
/// describe the intended domain ([`SphereRect::domain`]); the formula is evaluated everywhere
/// (it is smooth; degenerate only at the poles θ = 0, π where it stays finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereRect {
    pub radius: f64,
    pub theta0: f64,
    pub theta1: f64,
    pub phi0: f64,
    pub phi1: f64,
}

impl SphereRect {
    /// The hemisphere quarter with the 18° polar hole of benchmarks.md §4.
    pub fn hemisphere_quarter(radius: f64) -> SphereRect {
        use std::f64::consts::{FRAC_PI_2, PI};
        SphereRect {
            radius,
            theta0: PI / 10.0,
            theta1: FRAC_PI_2,
            phi0: 0.0,
            phi1: FRAC_PI_2,
        }
    }
    /// Parameter rectangle as (ξ0, η0, lξ, lη), the arguments of `mesh::generate::rectangle`.
    pub fn domain(&self) -> (f64, f64, f64, f64) {
        let r = self.radius;
        (
            r * self.theta0,
            r * self.phi0,
            r * (self.theta1 - self.theta0),
            r * (self.phi1 - self.phi0),
        )
    }
    /// Exact area of the patch.
    pub fn area(&self) -> f64 {
        self.radius
            * self.radius
            * (self.theta0.cos() - self.theta1.cos())
            * (self.phi1 - self.phi0)
    }
}

impl SurfaceMap for SphereRect {
    fn jet(&self, p: &Vec2) -> [Jet; 3] {
        let r = self.radius;
        let (st, ct) = (p.x / r).sin_cos();
        revolution_jet(
            [r * st, ct, -st / r],
            [r * ct, -st, -ct / r],
            (p.y / r, [0.0, 1.0 / r], [0.0; 3]),
        )
    }
}

/// Octant of a sphere of radius R centred at the origin on the triangular parameter domain with
/// vertices (0, 0), (πR/2, 0), (πR/2, πR/2) (paper Eq. 41, benchmarks.md §5):
///
/// r(ξ, η) = R (sin(ξ/R) cos φ, sin(ξ/R) sin φ, cos(ξ/R)),  φ = π η / (2ξ),  0 ≤ η ≤ ξ ≤ πR/2.
///
/// ξ/R is the polar angle (ξ = meridional arc length), ξ = 0 the pole (0, 0, R), ξ = πR/2 the
/// equator; η = 0 is the meridian in the x–z plane, η = ξ the one in the y–z plane. Corners:
/// (0, 0) ↦ (0, 0, R), (πR/2, 0) ↦ (R, 0, 0), (πR/2, πR/2) ↦ (0, R, 0). Area πR²/2. Outward
/// normal.
///
/// **Pole.** The map is only Lipschitz at ξ = 0: its first derivatives depend on the direction
/// of approach and its second derivatives grow like 1/ξ. [`SurfaceMap::jet`] never returns NaN
/// or infinity, on the closed domain or outside it:
///
/// * for ξ ≥ ξ_min = [`Octant::XI_MIN_REL`] · R the exact formula is used, also outside the
///   triangle (η < 0 or η > ξ or ξ > πR/2: the formula is smooth there);
/// * for ξ < ξ_min (the pole, and points beyond it) the value is the exact one at
///   (max(ξ, 0), ·) (→ the pole), and the derivatives are those of the exact map at
///   (ξ_min, t ξ_min) on the ray of slope t = clamp(η/ξ, 0, 1) (t = ½, the bisector, for ξ ≤ 0).
///   So the gradient at the pole is the bisector-ray limit of the gradient and the Hessian is
///   of size ~1/ξ_min: finite, but not meaningful.
///
/// Prefer [`control_points_l2`] for this map (the blossom quasi-interpolant uses the gradient
/// at the pole vertex and second derivatives near it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Octant {
    pub radius: f64,
}

impl Octant {
    /// ξ_min / R below which the pole limit of [`Octant`] is used.
    pub const XI_MIN_REL: f64 = 1e-8;

    /// Side of the parameter triangle, πR/2 (the `a` of `mesh::generate::triangle_domain`).
    pub fn side(&self) -> f64 {
        std::f64::consts::FRAC_PI_2 * self.radius
    }
    /// Exact area πR²/2.
    pub fn area(&self) -> f64 {
        std::f64::consts::FRAC_PI_2 * self.radius * self.radius
    }
    /// The exact jet at ξ > 0 with φ = k η/ξ, k = π/2.
    fn exact(&self, xi: f64, eta: f64) -> [Jet; 3] {
        let r = self.radius;
        let k = std::f64::consts::FRAC_PI_2;
        let (st, ct) = (xi / r).sin_cos();
        let (x2, x3) = (xi * xi, xi * xi * xi);
        revolution_jet(
            [r * st, ct, -st / r],
            [r * ct, -st, -ct / r],
            (
                k * eta / xi,
                [-k * eta / x2, k / xi],
                [2.0 * k * eta / x3, -k / x2, 0.0],
            ),
        )
    }
}

impl SurfaceMap for Octant {
    fn jet(&self, p: &Vec2) -> [Jet; 3] {
        let r = self.radius;
        let xi_min = Self::XI_MIN_REL * r;
        if p.x >= xi_min {
            return self.exact(p.x, p.y);
        }
        let t = if p.x > 0.0 {
            (p.y / p.x).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let mut j = self.exact(xi_min, t * xi_min);
        let phi = std::f64::consts::FRAC_PI_2 * t;
        let rho = r * (p.x.max(0.0) / r).sin();
        j[0].0 = rho * phi.cos();
        j[1].0 = rho * phi.sin();
        j[2].0 = r * (p.x.max(0.0) / r).cos();
        j
    }
}

/// Control points by the blossom quasi-interpolant of each component of `map`
/// ([`Basis::quasi_interpolate`]): exact for quadratic maps, O(h³) in position for smooth ones.
/// Uses values, gradients and (at edge midpoints) Hessians of the map. One point per function.
pub fn control_points_qi(basis: &dyn Basis, map: &dyn SurfaceMap) -> Vec<[f64; 3]> {
    let comp: Vec<Vec<f64>> = (0..3)
        .map(|k| basis.quasi_interpolate(&|p: &Vec2| map.jet(p)[k]))
        .collect();
    (0..basis.num_functions())
        .map(|a| [comp[0][a], comp[1][a], comp[2][a]])
        .collect()
}

/// Control points by the L² projection of `map` onto the span of the basis:
/// Σ_b (∫ N_a N_b) c_b = ∫ N_a r for each component, with the integrals taken on the quadrature
/// of `table` (which must be built from `basis`; use an exact cell rule such as "cells-deg4"
/// for DMS) and the mass matrix factorized once by [`SpdSolver`]. Uses only values of the map
/// (at the quadrature points, which lie inside the triangles, so never at a singular vertex).
pub fn control_points_l2(
    basis: &dyn Basis,
    table: &BasisTable,
    map: &dyn SurfaceMap,
) -> Result<Vec<[f64; 3]>> {
    let n = basis.num_functions();
    if table.num_elements() != basis.mesh().num_triangles() {
        return Err(Error::Input(format!(
            "control_points_l2: table has {} elements, the basis mesh {} triangles",
            table.num_elements(),
            basis.mesh().num_triangles()
        )));
    }
    let pat = pattern(table, n, 1)?;
    let asm = assemble_blocks(table, &pat, 1, |_, i, j, blk| {
        blk[0] = table.value[i] * table.value[j];
    });
    let rhs = load_vector(table, n, 3, |q, v| {
        v.copy_from_slice(&map.position(&table.qp_pos[q]));
    });
    solve_components(&asm, &rhs, n)
}

/// [`control_points_l2`] on the points of `rule`, without building a table: each element's
/// points are evaluated, reduced to its mass matrix and load contributions, and dropped, so the
/// fit costs no more memory than the assembled mass matrix (a table of an exact cell rule holds
/// ~500 points per element). Bitwise identical to `control_points_l2` on
/// `BasisTable::build(basis, None, rule)`: the same point order and the same sums.
pub fn control_points_l2_rule(
    basis: &dyn Basis,
    rule: &Rule,
    map: &dyn SurfaceMap,
) -> Result<Vec<[f64; 3]>> {
    use rayon::prelude::*;
    /// Elements evaluated together (bounds the transient load contributions).
    const BATCH: usize = 64;
    /// One element: sorted nodes, the dense row-major mass matrix, and per function entry in
    /// point order its node and the load terms w N_i r.
    struct Elem {
        nodes: Vec<u32>,
        ke: Vec<f64>,
        terms: Vec<(u32, [f64; 3])>,
    }
    let mesh = basis.mesh();
    let n = basis.num_functions();
    let ne = mesh.num_triangles();
    let element = |bp: &mut BasisPoint, qps: &mut Vec<QuadPoint>, t: usize| -> Result<Elem> {
        let segs = if rule.uses_cells() {
            basis.break_segments(t)
        } else {
            Vec::new()
        };
        // First pass: the element's node set (needed for the local numbering). Cell rules
        // resolve the spline pieces once per knot cell (`Basis::eval_points`).
        let mut entries: Vec<(u32, f64)> = Vec::new();
        let mut fn_end = Vec::new();
        basis.eval_points(t, rule, &segs, qps, bp, &mut |_, bp| {
            entries.extend(bp.nodes.iter().copied().zip(bp.value.iter().copied()));
            fn_end.push(entries.len());
            Ok(())
        })?;
        let mut nodes: Vec<u32> = entries.iter().map(|e| e.0).collect();
        nodes.sort_unstable();
        nodes.dedup();
        let k = nodes.len();
        let local: Vec<usize> = entries
            .iter()
            .map(|e| nodes.binary_search(&e.0).unwrap_or(0))
            .collect();
        let mut ke = vec![0.0; k * k];
        let mut terms = Vec::with_capacity(entries.len());
        let mut start = 0;
        for (q, &end) in qps.iter().zip(&fn_end) {
            let w = q.w;
            let r = map.position(&q.p);
            for i in start..end {
                let (li, vi) = (local[i], entries[i].1);
                for j in start..end {
                    ke[li * k + local[j]] += w * (vi * entries[j].1);
                }
                terms.push((entries[i].0, [w * vi * r[0], w * vi * r[1], w * vi * r[2]]));
            }
            start = end;
        }
        Ok(Elem { nodes, ke, terms })
    };
    let mut elem_nodes: Vec<Vec<u32>> = Vec::with_capacity(ne);
    let mut ke_ptr = vec![0usize];
    let mut kes: Vec<f64> = Vec::new();
    let mut rhs = vec![0.0; 3 * n];
    for start in (0..ne).step_by(BATCH) {
        let batch: Vec<Result<Elem>> = (start..(start + BATCH).min(ne))
            .into_par_iter()
            .map_init(
                || (BasisPoint::default(), Vec::new()),
                |(bp, qps), t| element(bp, qps, t),
            )
            .collect();
        for e in batch {
            let e = e?;
            // The load vector summed in global point order, as `load_vector` does.
            for (a, v) in &e.terms {
                for (c, vc) in v.iter().enumerate() {
                    rhs[3 * *a as usize + c] += vc;
                }
            }
            kes.extend_from_slice(&e.ke);
            ke_ptr.push(kes.len());
            elem_nodes.push(e.nodes);
        }
    }
    let pat = std::sync::Arc::new(DofPattern::new(n, 1, &elem_nodes)?);
    drop(elem_nodes);
    let mut asm = Assembler::new(pat);
    for e in 0..ne {
        asm.add_element(e, &kes[ke_ptr[e]..ke_ptr[e + 1]]);
    }
    drop(kes);
    solve_components(&asm, &rhs, n)
}

/// Solves M c = b for the three interleaved components of `rhs` (one factorization).
fn solve_components(asm: &Assembler, rhs: &[f64], n: usize) -> Result<Vec<[f64; 3]>> {
    let solver = SpdSolver::from_matrix(asm.matrix())?;
    let mut out = vec![[0.0; 3]; n];
    for k in 0..3 {
        let b: Vec<f64> = (0..n).map(|a| rhs[3 * a + k]).collect();
        let c = solver.solve(&b)?;
        for (o, ck) in out.iter_mut().zip(c) {
            o[k] = ck;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::dms::Dms;
    use crate::basis::evaluate;
    use crate::basis::knots::KnotParams;
    use crate::mesh::generate::{Diagonal, TriangleSplit, rectangle, triangle_domain};
    use crate::quadrature::Rule;
    use std::f64::consts::FRAC_PI_2;

    /// Checks the jet of `map` at `p` against central differences of values (for the gradient)
    /// and of the analytic gradient (for the Hessian), relative to the largest entry.
    fn check_fd(map: &dyn SurfaceMap, p: Vec2, h: f64) {
        let j = map.jet(&p);
        let e = [Vec2::new(h, 0.0), Vec2::new(0.0, h)];
        for k in 0..3 {
            let (_, g, hs) = j[k];
            let scale_g = g[0].abs().max(g[1].abs()).max(1e-3);
            let scale_h = hs.iter().fold(1e-3_f64, |m, x| m.max(x.abs()));
            for (d, ed) in e.iter().enumerate() {
                let jp = map.jet(&(p + ed))[k];
                let jm = map.jet(&(p - ed))[k];
                let fd = (jp.0 - jm.0) / (2.0 * h);
                assert!(
                    (fd - g[d]).abs() <= 1e-6 * scale_g,
                    "grad comp {k} dir {d} at {p:?}: fd {fd} vs {}",
                    g[d]
                );
                let fd1 = [
                    (jp.1[0] - jm.1[0]) / (2.0 * h),
                    (jp.1[1] - jm.1[1]) / (2.0 * h),
                ];
                // d = 0: (ξξ, ξη); d = 1: (ηξ, ηη)
                let an = [hs[d], hs[d + 1]];
                for c in 0..2 {
                    assert!(
                        (fd1[c] - an[c]).abs() <= 1e-6 * scale_h,
                        "hess comp {k} dir {d},{c} at {p:?}: fd {} vs {}",
                        fd1[c],
                        an[c]
                    );
                }
            }
        }
    }

    #[test]
    fn jets_match_finite_differences() {
        let plane = Plane {
            origin: [1.0, -2.0, 0.5],
            scale: 2.5,
        };
        let cyl = Cylinder { radius: 4.953 };
        let sph = SphereRect::hemisphere_quarter(10.0);
        let oct = Octant { radius: 0.5 };
        for &(u, v) in &[(0.1, 0.2), (0.7, 0.3), (0.95, 0.9), (0.5, 0.5)] {
            check_fd(&plane, Vec2::new(u, v), 1e-5);
            check_fd(&cyl, Vec2::new(10.0 * u, 5.0 * v), 1e-4);
            let (x0, y0, lx, ly) = sph.domain();
            check_fd(&sph, Vec2::new(x0 + lx * u, y0 + ly * v), 1e-4);
            // octant: points of the triangle 0 < η ≤ ξ, away from the pole
            let a = oct.side();
            let xi = a * (0.05 + 0.95 * u);
            check_fd(&oct, Vec2::new(xi, xi * v), 1e-6 * a);
        }
        // polar: annulus 6 ≤ ρ ≤ 10 over the full turn (η = 8 φ)
        let pol = Polar {
            origin: [0.5, -1.0, 2.0],
            reference_radius: 8.0,
        };
        for &(u, v) in &[(0.1, 0.2), (0.7, 0.3), (0.95, 0.9), (0.5, 0.5)] {
            check_fd(
                &pol,
                Vec2::new(6.0 + 4.0 * u, 16.0 * std::f64::consts::PI * v),
                1e-4,
            );
            let (rho, phi) = (6.0 + 4.0 * u, 2.0 * std::f64::consts::PI * v);
            let x = pol.position(&Vec2::new(rho, 8.0 * phi));
            let want = [0.5 + rho * phi.cos(), -1.0 + rho * phi.sin(), 2.0];
            assert!(
                (0..3).all(|k| (x[k] - want[k]).abs() < 1e-12),
                "{x:?} {want:?}"
            );
        }
        // slightly outside the octant triangle
        let a = oct.side();
        check_fd(&oct, Vec2::new(1.01 * a, -0.01 * a), 1e-6 * a);
        check_fd(&oct, Vec2::new(0.3 * a, 0.31 * a), 1e-6 * a);
    }

    #[test]
    fn octant_corners_and_pole() {
        let r = 0.5;
        let oct = Octant { radius: r };
        let a = oct.side();
        let close = |p: [f64; 3], q: [f64; 3]| (0..3).all(|k| (p[k] - q[k]).abs() < 1e-14);
        assert!(close(oct.position(&Vec2::new(0.0, 0.0)), [0.0, 0.0, r]));
        assert!(close(oct.position(&Vec2::new(a, 0.0)), [r, 0.0, 0.0]));
        assert!(close(oct.position(&Vec2::new(a, a)), [0.0, r, 0.0]));
        // no NaN/inf on the closed domain, near the pole, and slightly outside
        let mut pts = vec![];
        for i in -3..=40 {
            for j in -3..=40 {
                pts.push(Vec2::new(a * i as f64 / 37.0, a * j as f64 / 37.0));
            }
        }
        for e in [0.0, 1e-300, 1e-12, 1e-9, 1e-8, 1e-7, -1e-10] {
            pts.extend([
                Vec2::new(e, 0.0),
                Vec2::new(e, e),
                Vec2::new(e, -e),
                Vec2::new(0.0, e),
            ]);
        }
        for p in &pts {
            for c in oct.jet(p) {
                assert!(
                    c.0.is_finite() && c.1.iter().chain(&c.2).all(|x| x.is_finite()),
                    "{p:?}: {c:?}"
                );
            }
            let x = oct.position(p);
            if p.x >= 0.0 {
                let n = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                assert!((n - r).abs() < 1e-14, "{p:?}");
            }
        }
        // outward normal at an interior point
        let j = oct.jet(&Vec2::new(0.6 * a, 0.2 * a));
        let (a1, a2) = (
            [j[0].1[0], j[1].1[0], j[2].1[0]],
            [j[0].1[1], j[1].1[1], j[2].1[1]],
        );
        let n = cross(a1, a2);
        let x = [j[0].0, j[1].0, j[2].0];
        assert!(n[0] * x[0] + n[1] * x[1] + n[2] * x[2] > 0.0);
    }

    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }

    fn components(cp: &[[f64; 3]]) -> [Vec<f64>; 3] {
        [0, 1, 2].map(|k| cp.iter().map(|c| c[k]).collect())
    }

    /// Largest |Σ N_a c_a − r| over the sample points.
    fn max_position_error(
        basis: &dyn Basis,
        cp: &[[f64; 3]],
        map: &dyn SurfaceMap,
        pts: &[Vec2],
    ) -> f64 {
        let c = components(cp);
        let mut err: f64 = 0.0;
        for p in pts {
            let x = map.position(p);
            let mut d2 = 0.0;
            for k in 0..3 {
                let v = evaluate(basis, &c[k], p).unwrap().0;
                d2 += (v - x[k]) * (v - x[k]);
            }
            err = err.max(d2.sqrt());
        }
        err
    }

    /// ∫ |r,ξ × r,η| dξ dη of the discrete surface on the table's quadrature.
    fn discrete_area(table: &BasisTable, cp: &[[f64; 3]]) -> f64 {
        let mut area = 0.0;
        for q in 0..table.num_points() {
            let mut a1 = [0.0; 3];
            let mut a2 = [0.0; 3];
            for i in table.functions_at(q) {
                let c = cp[table.node[i] as usize];
                let g = table.grad[i];
                for k in 0..3 {
                    a1[k] += g[0] * c[k];
                    a2[k] += g[1] * c[k];
                }
            }
            let n = cross(a1, a2);
            area += table.qp_w[q] * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        }
        area
    }

    fn rule() -> Rule {
        "cells-deg4".parse::<Rule>().unwrap()
    }

    fn grid(x0: f64, y0: f64, lx: f64, ly: f64, m: usize) -> Vec<Vec2> {
        let mut v = vec![];
        for i in 0..=m {
            for j in 0..=m {
                v.push(Vec2::new(
                    x0 + lx * i as f64 / m as f64,
                    y0 + ly * j as f64 / m as f64,
                ));
            }
        }
        v
    }

    /// (max position error, relative area error) of the QI geometry on an n × n rectangle mesh.
    fn qi_rect(map: &dyn SurfaceMap, dom: (f64, f64, f64, f64), n: usize, area: f64) -> (f64, f64) {
        let (x0, y0, lx, ly) = dom;
        let mesh = rectangle(n, n, x0, y0, lx, ly, Diagonal::Slash).unwrap();
        let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
        let cp = control_points_qi(&dms, map);
        let pts = grid(x0, y0, lx, ly, 23);
        let e = max_position_error(&dms, &cp, map, &pts);
        let table = BasisTable::build(&dms, None, &rule()).unwrap();
        let a = discrete_area(&table, &cp);
        (e, (a - area).abs() / area)
    }

    #[test]
    fn qi_plane_is_exact() {
        let plane = Plane {
            origin: [0.3, 0.1, -1.0],
            scale: 1.7,
        };
        let (e, ea) = qi_rect(&plane, (0.0, 0.0, 1.0, 2.0), 3, 1.7 * 1.7 * 2.0);
        assert!(e < 1e-12 && ea < 1e-12, "{e} {ea}");
    }

    #[test]
    fn qi_cylinder_converges() {
        let cyl = Cylinder { radius: 1.0 };
        let dom = (0.0, 0.0, FRAC_PI_2, 1.0);
        let area = FRAC_PI_2;
        let (e1, a1) = qi_rect(&cyl, dom, 4, area);
        let (e2, a2) = qi_rect(&cyl, dom, 8, area);
        eprintln!(
            "cylinder QI: pos err {e1:.3e} -> {e2:.3e} (ratio {:.2}), area rel err {a1:.3e} -> {a2:.3e}",
            e1 / e2
        );
        assert!(e1 / e2 > 6.0, "{e1} {e2}");
        assert!(a2 < a1 && a2 < 1e-3, "{a1} {a2}");
    }

    #[test]
    fn qi_sphere_converges() {
        let sph = SphereRect::hemisphere_quarter(1.0);
        let (e1, a1) = qi_rect(&sph, sph.domain(), 4, sph.area());
        let (e2, a2) = qi_rect(&sph, sph.domain(), 8, sph.area());
        eprintln!(
            "sphere QI: pos err {e1:.3e} -> {e2:.3e} (ratio {:.2}), area rel err {a1:.3e} -> {a2:.3e}",
            e1 / e2
        );
        assert!(e1 / e2 > 6.0, "{e1} {e2}");
        assert!(a2 < a1 && a2 < 1e-3, "{a1} {a2}");
    }

    #[test]
    fn l2_plane_exact_and_cylinder_converges() {
        let plane = Plane {
            origin: [0.3, 0.1, -1.0],
            scale: 1.7,
        };
        let cyl = Cylinder { radius: 1.0 };
        let dom = (0.0, 0.0, FRAC_PI_2, 1.0);
        let pts = grid(dom.0, dom.1, dom.2, dom.3, 23);
        let mut errs = vec![];
        for n in [4, 8] {
            let mesh = rectangle(n, n, dom.0, dom.1, dom.2, dom.3, Diagonal::Slash).unwrap();
            let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
            let table = BasisTable::build(&dms, None, &rule()).unwrap();
            let cp = control_points_l2(&dms, &table, &plane).unwrap();
            let e = max_position_error(&dms, &cp, &plane, &pts);
            assert!(e < 1e-10, "plane L2 {e}");
            let cp = control_points_l2(&dms, &table, &cyl).unwrap();
            let a = discrete_area(&table, &cp);
            errs.push((
                max_position_error(&dms, &cp, &cyl, &pts),
                (a - FRAC_PI_2).abs() / FRAC_PI_2,
            ));
        }
        eprintln!("cylinder L2: (pos err, area rel err) {errs:?}");
        assert!(errs[0].0 / errs[1].0 > 6.0, "{errs:?}");
        assert!(errs[1].1 < errs[0].1, "{errs:?}");
    }

    #[test]
    fn l2_without_a_table_is_bitwise_the_table_fit() {
        let oct = Octant { radius: 0.5 };
        let cyl = Cylinder { radius: 1.0 };
        let mesh = triangle_domain(3, oct.side(), TriangleSplit::ThreeQuads).unwrap();
        let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
        for r in [rule(), "gauss-deg4".parse::<Rule>().unwrap()] {
            let table = BasisTable::build(&dms, None, &r).unwrap();
            for map in [&oct as &dyn SurfaceMap, &cyl] {
                let a = control_points_l2(&dms, &table, map).unwrap();
                let b = control_points_l2_rule(&dms, &r, map).unwrap();
                assert!(
                    a.iter()
                        .flatten()
                        .zip(b.iter().flatten())
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{r}"
                );
            }
        }
    }

    #[test]
    fn l2_octant_area_converges() {
        let r = 0.5;
        let oct = Octant { radius: r };
        let side = oct.side();
        let exact = [[0.0, 0.0, r], [r, 0.0, 0.0], [0.0, r, 0.0]];
        let (mut prev_area, mut prev_corner) = (f64::INFINITY, f64::INFINITY);
        for n in [2, 4, 8] {
            let mesh = triangle_domain(n, side, TriangleSplit::ThreeQuads).unwrap();
            let dms = Dms::new(mesh, &KnotParams::default()).unwrap();
            let table = BasisTable::build(&dms, None, &rule()).unwrap();
            let cp = control_points_l2(&dms, &table, &oct).unwrap();
            assert!(cp.iter().flatten().all(|x| x.is_finite()));
            let a = discrete_area(&table, &cp);
            let rel = (a - oct.area()).abs() / oct.area();
            // corners of the discrete surface
            let c = components(&cp);
            let at = |p: Vec2| [0, 1, 2].map(|k| evaluate(&dms, &c[k], &p).unwrap().0);
            let corners = [
                at(Vec2::new(0.0, 0.0)),
                at(Vec2::new(side, 0.0)),
                at(Vec2::new(side, side)),
            ];
            let corner_err = (0..3)
                .flat_map(|i| (0..3).map(move |k| (i, k)))
                .map(|(i, k)| (corners[i][k] - exact[i][k]).abs())
                .fold(0.0, f64::max);
            // the QI is finite too (not recommended at the pole)
            let qi = control_points_qi(&dms, &oct);
            assert!(qi.iter().flatten().all(|x| x.is_finite()));
            let a_qi = discrete_area(&table, &qi);
            let rel_qi = (a_qi - oct.area()).abs() / oct.area();
            eprintln!(
                "octant n = {n}: L2 area {a:.6} rel err {rel:.3e}, max corner err / R {:.3e}; \
                 QI area rel err {rel_qi:.3e}",
                corner_err / r
            );
            assert!(rel < prev_area, "n = {n}: {rel} !< {prev_area}");
            assert!(
                corner_err < prev_corner,
                "n = {n}: {corner_err} !< {prev_corner}"
            );
            if n >= 4 {
                assert!(rel < 0.01, "{rel}");
                assert!(corner_err < 0.01 * r, "{corner_err}");
            }
            (prev_area, prev_corner) = (rel, corner_err);
        }
    }
}
