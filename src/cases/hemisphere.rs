//! Hemispherical shells under alternating radial point loads (paper §5.4, Sze 2004 §3.4;
//! benchmarks.md §4): r = 10, h = 0.04, E = 6.825e7, ν = 0.3, four equatorial loads 90° apart,
//! alternately outward and inward, P_max = 400 each on the full hemisphere. Quarter models: each
//! load point lies on one symmetry plane, so it carries P/2.
//!
//! Variants ([`Variant`]):
//! * `Hole`: 18° polar hole, θ ∈ [π/10, π/2] on the rectangle map [`SphereRect`] (ξ = r θ,
//!   η = r φ); symmetry planes y = 0 (η = 0, m = e_y) and x = 0 (η = rπ/2, m = e_x); hole and
//!   equator free. Paper Table 4.
//! * `Rect`: the full hemisphere on the same map with θ ∈ [0, π/2]: the edge ξ = 0 collapses to
//!   the pole, where the coefficients are tied by rows u_x = u_y = 0 and u_z(p) = u_z(pole) along
//!   that edge (the pole moves as one point, along the axis by symmetry), and ∂u_z/∂ξ = 0 there
//!   (the tangent plane at the pole stays horizontal, as both symmetry planes require, so the
//!   meridians meet without a kink). Paper Table 5.
//! * `Tri`: the full hemisphere quarter as the octant map [`Octant`] (paper Eq. 41) on the
//!   triangle (0,0), (πr/2, 0), (πr/2, πr/2), n × n × 6; symmetry on η = 0 (y = 0) and η = ξ
//!   (x = 0), both with the mirror direction d = (0, 1); geometry by L² projection (the map is
//!   singular at the pole). Paper Table 6.
//!
//! Points: A = (r, 0, 0) pulled (force +x, P/2), B = (0, r, 0) pushed (force −y, P/2). The
//! vertical rigid mode is fixed at B (u_z(B) = 0), as the paper appears to do. Reported: the
//! radial components uA = u_x(A) (outward) and uB = −u_y(B) (inward), which compare with Sze's
//! 4.067 / 8.178, and the vertical components and totals |u|, which compare with the paper's
//! tables (benchmarks.md §4: the paper's u(A) is most likely |u(A)|).

pub use super::common::MeshRun;
use super::common::{Body, Geometry, peak_memory_mib};
use crate::basis::BasisPoint;
use crate::constraints::shell::{edge_symmetry_rows, point_rows};
use crate::constraints::{EdgePoints, edge_sample_points};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::ConstraintRow;
use crate::mesh::generate::{Diagonal, TriangleSplit, rectangle, triangle_domain};
use crate::shell::ShellMaterial;
use crate::shell::discretisation::Config;
use crate::shell::geometry::{Octant, SphereRect, SurfaceMap};
use crate::shell::loads::add_point_force;
use crate::shell::statics::ShellStatic;
use crate::solver::{LoadStepping, NewtonParams};
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Instant;

pub const RADIUS: f64 = 10.0;
pub const THICKNESS: f64 = 0.04;
pub const E: f64 = 6.825e7;
pub const NU: f64 = 0.3;
pub const P_MAX: f64 = 400.0;
/// Sze 2004 (S4R 16 × 16 quarter), radial components at P_max: pulled A, pushed B.
pub const SZE_UA: f64 = 4.067;
pub const SZE_UB: f64 = 8.178;

/// A paper table: rows (mesh n, u(A), u(B)) and the S4R reference (u(A), u(B)).
pub type PaperTable = (&'static [(usize, f64, f64)], (f64, f64));

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    Hole,
    Rect,
    Tri,
}

impl Variant {
    pub fn case_name(self) -> &'static str {
        match self {
            Variant::Hole => "hemisphere-hole",
            Variant::Rect => "hemisphere-rect",
            Variant::Tri => "hemisphere-tri",
        }
    }
    /// The paper's mesh sequence (n of n × n × 2, or of n × n × 6 for `Tri`).
    pub fn meshes(self) -> &'static [usize] {
        match self {
            Variant::Tri => &[2, 4, 8, 16, 32],
            _ => &[4, 8, 16, 32, 64],
        }
    }
    pub fn mesh_name(self, n: usize) -> String {
        match self {
            Variant::Tri => format!("{n}x{n}x6"),
            _ => format!("{n}x{n}x2"),
        }
    }
    /// The paper's table: (mesh n, u(A), u(B)) for RKDMS, and its S4R 100 × 100 reference.
    pub fn paper_table(self) -> PaperTable {
        match self {
            Variant::Hole => (
                &[
                    (4, 0.3638, 0.3916),
                    (8, 2.4419, 3.1598),
                    (16, 4.4376, 6.3820),
                    (32, 5.3105, 7.8396),
                    (64, 5.5108, 8.1412),
                ],
                (5.5211, 8.1520),
            ),
            Variant::Rect => (
                &[
                    (4, 0.2724, 0.2814),
                    (8, 2.1885, 2.6031),
                    (16, 4.3660, 6.0253),
                    (32, 5.3742, 7.8097),
                    (64, 5.5769, 8.1102),
                ],
                (5.5850, 8.1278),
            ),
            Variant::Tri => (
                &[
                    (2, 0.6511, 0.6995),
                    (4, 2.9897, 3.7504),
                    (8, 4.8159, 6.8279),
                    (16, 5.4803, 8.0688),
                    (32, 5.5803, 8.1224),
                ],
                (5.5850, 8.1278),
            ),
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub basis: String,
    pub mesh: String,
    pub dofs: usize,
    /// P on the full hemisphere (P_max = 400).
    pub load: f64,
    /// Radial: uA outward at the pulled point, uB inward at the pushed point.
    #[serde(rename = "uA")]
    pub ua: f64,
    #[serde(rename = "uB")]
    pub ub: f64,
    /// Vertical components (the vertical rigid mode fixed at B).
    pub ua_z: f64,
    pub ub_z: f64,
    /// Totals |u(A)|, |u(B)| (compare with the paper's tables).
    pub ua_total: f64,
    pub ub_total: f64,
    pub seconds: f64,
    pub iterations: usize,
    pub failure: Option<String>,
}

/// Parametric points A (pulled) and B (pushed).
pub fn points(v: Variant) -> (Vec2, Vec2) {
    // Both maps send (πr/2, 0) to (r, 0, 0) and (πr/2, πr/2) to (0, r, 0).
    let _ = v;
    let q = FRAC_PI_2 * RADIUS;
    (Vec2::new(q, 0.0), Vec2::new(q, q))
}

/// The quarter model on mesh `n` with its constraint rows.
pub fn build(cfg: &Config, v: Variant, n: usize) -> Result<(Body, Vec<ConstraintRow>)> {
    let mat = ShellMaterial::new(E, NU, THICKNESS)?;
    let (body, sym) = match v {
        Variant::Hole | Variant::Rect => {
            let map = SphereRect {
                radius: RADIUS,
                theta0: if v == Variant::Hole { PI / 10.0 } else { 0.0 },
                theta1: FRAC_PI_2,
                phi0: 0.0,
                phi1: FRAC_PI_2,
            };
            let (x0, y0, lx, ly) = map.domain();
            let mesh = rectangle(n, n, x0, y0, lx, ly, Diagonal::Slash)?;
            let geometry = if v == Variant::Rect {
                Geometry::L2
            } else {
                Geometry::Qi
            };
            let body = Body::new(cfg, mesh, &map as &dyn SurfaceMap, geometry, mat)?;
            (
                body,
                [("bottom", [0.0, 1.0, 0.0]), ("top", [1.0, 0.0, 0.0])],
            )
        }
        Variant::Tri => {
            let map = Octant { radius: RADIUS };
            let mesh = triangle_domain(n, map.side(), TriangleSplit::SixTriangles)?;
            let body = Body::new(cfg, mesh, &map, Geometry::L2, mat)?;
            (
                body,
                [("bottom", [0.0, 1.0, 0.0]), ("diagonal", [1.0, 0.0, 0.0])],
            )
        }
    };
    let basis = body.basis();
    let m = basis.mesh();
    let tag = |s: &str| {
        m.tag_id(s)
            .ok_or_else(|| Error::Mesh(format!("no boundary tag '{s}'")))
    };
    let pts = EdgePoints::for_basis(basis);
    let x0 = &body.model.x0;
    let d = (v == Variant::Tri).then(|| Vec2::new(0.0, 1.0));
    let mut rows = Vec::new();
    for (name, mvec) in sym {
        rows.extend(edge_symmetry_rows(basis, x0, &[tag(name)?], mvec, d, &pts)?);
    }
    if v == Variant::Rect {
        // The collapsed pole edge ξ = 0: one point, moving along the axis.
        let pole = point_rows(basis, &Vec2::new(0.0, 0.0), [0.0, 0.0, 1.0], 0.0)?
            .pop()
            .ok_or_else(|| Error::Input("pole row".into()))?;
        // (The reference frame is degenerate on this edge: sample it directly.)
        let left = tag("left")?;
        let mut bp = BasisPoint::default();
        for e in m.tagged_edges(left) {
            let (t, _, xs) = edge_sample_points(basis, e, &pts)?;
            for p in xs {
                basis.eval(t, &p, &mut bp)?;
                for k in 0..3 {
                    let mut entries: Vec<(usize, f64)> = (0..bp.len())
                        .map(|i| (3 * bp.nodes[i] as usize + k, bp.value[i]))
                        .collect();
                    if k == 2 {
                        entries.extend(pole.0.iter().map(|&(j, c)| (j, -c)));
                    }
                    rows.push((entries, 0.0));
                }
                // Tangent plane at the pole: by the two symmetry planes the deformed normal
                // there stays e_z, so every meridian leaves the pole horizontally,
                // ∂u_z/∂ξ = 0 (the reference ∂Z/∂ξ = −sin θ vanishes at θ = 0). Without it
                // the meridians may meet at the pole with a kink (a cone point).
                let entries: Vec<(usize, f64)> = (0..bp.len())
                    .filter(|&i| bp.grad[i][0] != 0.0)
                    .map(|i| (3 * bp.nodes[i] as usize + 2, bp.grad[i][0]))
                    .collect();
                rows.push((entries, 0.0));
            }
        }
    }
    let (_, b) = points(v);
    rows.extend(point_rows(basis, &b, [0.0, 0.0, 1.0], 0.0)?);
    Ok((body, rows))
}

/// Load path to P_max on one mesh (load stepping with automatic cutting).
pub fn run_mesh(
    cfg: &Config,
    v: Variant,
    n: usize,
    step: f64,
    progress: &mut dyn FnMut(&str),
) -> Result<(Vec<Row>, MeshRun)> {
    let t0 = Instant::now();
    let mesh_name = v.mesh_name(n);
    let (body, rows) = build(cfg, v, n)?;
    let ndof = body.model.num_dofs();
    let (pa, pb) = points(v);
    let mut f = vec![0.0; ndof];
    add_point_force(body.basis(), &pa, [0.5 * P_MAX, 0.0, 0.0], &mut f)?;
    add_point_force(body.basis(), &pb, [0.0, -0.5 * P_MAX, 0.0], &mut f)?;
    let mut sys = ShellStatic::new(&body.model, &rows, f)?;
    let dim = crate::solver::StaticSystem::dim(&sys);
    let stepping = LoadStepping {
        initial_increment: step,
        max_increment: step,
        min_increment: 1e-5,
        ..Default::default()
    };
    // No contraction test: the path has no limit point, and the first corrections of a step
    // oscillate before Newton settles (the test would cut every step about 4 times).
    let params = NewtonParams {
        max_iterations: 30,
        max_contraction: None,
        ..Default::default()
    };
    let mut pts = Vec::new();
    let res = stepping.run(&mut sys, &params, |p| {
        pts.push(p.clone());
        std::ops::ControlFlow::Continue(())
    });
    let failure = match res {
        Ok(_) => None,
        Err(e) => Some(format!(
            "load stepping stopped at step {} ({}), last converged P = {:.2}",
            e.step,
            e.reason,
            e.last_converged.lambda * P_MAX
        )),
    };
    let secs = t0.elapsed().as_secs_f64();
    let mut out = Vec::new();
    for p in &pts {
        let x = sys.positions(&p.u);
        let ua = body.displacement(&x, &pa)?;
        let ub = body.displacement(&x, &pb)?;
        let mag = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        out.push(Row {
            basis: cfg.basis.name().into(),
            mesh: mesh_name.clone(),
            dofs: ndof,
            load: p.lambda * P_MAX,
            ua: ua[0],
            ub: -ub[1],
            ua_z: ua[2],
            ub_z: ub[2],
            ua_total: mag(ua),
            ub_total: mag(ub),
            seconds: secs,
            iterations: p.iterations,
            failure: None,
        });
    }
    if let (Some(fl), Some(last)) = (&failure, out.last_mut()) {
        last.failure = Some(fl.clone());
    }
    if let Some(l) = out.last() {
        progress(&format!(
            "{} {} {mesh_name} ({ndof} DOFs, {dim} free): P = {:.1}: radial uA = {:.4} ({:+.2} % vs Sze {SZE_UA}), uB = {:.4} ({:+.2} % vs {SZE_UB}); |u(A)| = {:.4}, |u(B)| = {:.4}; {:.1} s (assembly {:.1} s, factorization {:.1} s, solve {:.2} s, {} factorizations){}",
            v.case_name(),
            cfg.basis.name(),
            l.load,
            l.ua,
            100.0 * (l.ua / SZE_UA - 1.0),
            l.ub,
            100.0 * (l.ub / SZE_UB - 1.0),
            l.ua_total,
            l.ub_total,
            secs,
            sys.times.assembly.as_secs_f64(),
            sys.times.factorization.as_secs_f64(),
            sys.times.solve.as_secs_f64(),
            sys.times.factorizations,
            failure
                .as_deref()
                .map(|f| format!("; {f}"))
                .unwrap_or_default()
        ));
    }
    let run = MeshRun {
        basis: cfg.basis.name().into(),
        mesh: mesh_name,
        dofs: ndof,
        reduced_dofs: dim,
        seconds: secs,
        steps: pts.len().saturating_sub(1),
        times: sys.times.clone(),
        lu_fallbacks: 0,
        peak_memory_mib: peak_memory_mib(),
        failure,
    };
    Ok((out, run))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::evaluate;
    use crate::cases::common::case_configs;
    use crate::linalg::ConstraintElimination;
    use crate::rng::SplitMix64;

    /// Any displacement the rows allow keeps the collapsed pole edge one point on the axis and
    /// the tangent plane there horizontal, along the whole edge (not only at the sample points).
    #[test]
    fn pole_rows_keep_one_point_and_a_horizontal_tangent_plane() {
        let cfg = case_configs(None).pop().unwrap();
        let (body, rows) = build(&cfg, Variant::Rect, 4).unwrap();
        let ndof = body.model.num_dofs();
        let elim = ConstraintElimination::new(ndof, &rows).unwrap();
        let mut rng = SplitMix64(7);
        let q: Vec<f64> = (0..elim.num_reduced())
            .map(|_| rng.next_f64() - 0.5)
            .collect();
        let u = elim.expand_homogeneous(&q);
        let comp = |c: usize| -> Vec<f64> { (0..ndof / 3).map(|a| u[3 * a + c]).collect() };
        let (ux, uy, uz) = (comp(0), comp(1), comp(2));
        let basis = body.basis();
        let uz_pole = evaluate(basis, &uz, &Vec2::new(0.0, 0.0)).unwrap().0;
        let (mut worst, mut free_slope) = (0.0f64, 0.0f64);
        let q_max = FRAC_PI_2 * RADIUS;
        for k in 0..97 {
            let p = Vec2::new(0.0, q_max * (k as f64 + 0.31) / 97.0);
            let (vx, gx, _) = evaluate(basis, &ux, &p).unwrap();
            let (vy, _, _) = evaluate(basis, &uy, &p).unwrap();
            let (vz, gz, _) = evaluate(basis, &uz, &p).unwrap();
            worst = worst
                .max(vx.abs())
                .max(vy.abs())
                .max((vz - uz_pole).abs())
                .max(gz[0].abs());
            free_slope = free_slope.max(gx[0].abs());
        }
        assert!(worst < 1e-12, "pole residual {worst:e}");
        // The horizontal slope stays free (the condition is not a clamp).
        assert!(free_slope > 1e-3, "u_x slope at the pole {free_slope:e}");
    }
}
