//! Pull-out of an open-ended cylinder (paper §5.3, Sze 2004 §3.5; benchmarks.md §3).
//!
//! L = 10.35, R = 4.953 (mid-surface), h = 0.094, E = 10.5e6, ν = 0.3125, both ends free, two
//! opposite outward point loads P at mid-length, P_max = 40 000. Octant model on the cylinder map
//! r(s, y) = (R sin(s/R), y, R cos(s/R)) (axis along y), s ∈ [0, πR/2], y ∈ [0, L/2]: y = 0 is a
//! free end, y = L/2 the mid-length symmetry plane (m = e_y), s = 0 the plane x = 0 through the
//! load line (m = e_x), s = πR/2 the plane z = 0 (m = e_z). The load point A lies on two symmetry
//! planes: the octant carries P/4 along +z.
//!
//! Points: A = (0, L/2, R) (s = 0, y = L/2), B = (R, L/2, 0) (s = πR/2, y = L/2), C = (R, 0, 0)
//! (s = πR/2, y = 0). Reported: w_A = u_z(A) (outward radial), −u_B = −u_x(B), −u_C = −u_x(C)
//! (inward radial), and the magnitudes |u| (the paper's Fig. 22 plots magnitudes).
//! The path goes through the snap-through near P/P_max = 0.5 by cylindrical arc length (ψ = 0).
//!
//! (The brief mentions rigid diaphragms; the benchmark of Sze 2004 §3.5 and the notes have both
//! ends free, which is what is modelled.)

pub use super::common::MeshRun;
use super::common::{Body, Geometry, IndefiniteFallback, peak_memory_mib};
use crate::constraints::EdgePoints;
use crate::constraints::shell::edge_symmetry_rows;
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::mesh::generate::{Diagonal, rectangle};
use crate::shell::ShellMaterial;
use crate::shell::discretisation::Config;
use crate::shell::geometry::Cylinder;
use crate::shell::loads::add_point_force;
use crate::shell::statics::ShellStatic;
use crate::solver::{ArcLength, NewtonParams, PathPoint, newton};
use serde::Serialize;
use std::f64::consts::FRAC_PI_2;
use std::time::Instant;

pub const LENGTH: f64 = 10.35;
pub const RADIUS: f64 = 4.953;
pub const THICKNESS: f64 = 0.094;
pub const E: f64 = 10.5e6;
pub const NU: f64 = 0.3125;
pub const P_MAX: f64 = 40_000.0;
/// Sze 2004 (S4R 24 × 36 on the octant) at P_max: w_A, −u_B, −u_C.
pub const REF_UA: f64 = 2.768;
pub const REF_UB: f64 = 4.551;
pub const REF_UC: f64 = 3.269;

/// One converged load level.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub basis: String,
    pub mesh: String,
    pub dofs: usize,
    /// Total load P on the full cylinder (P_max = 40 000).
    pub load: f64,
    /// P / P_max.
    pub load_factor: f64,
    /// w_A (outward radial), −u_B and −u_C (inward radial).
    #[serde(rename = "uA")]
    pub ua: f64,
    #[serde(rename = "uB")]
    pub ub: f64,
    #[serde(rename = "uC")]
    pub uc: f64,
    /// Magnitudes |u| at A, B, C.
    pub ua_magnitude: f64,
    pub ub_magnitude: f64,
    pub uc_magnitude: f64,
    /// Wall time of the whole path on this mesh (s).
    pub seconds: f64,
    pub iterations: usize,
    /// Set on the last row of a path that stopped before P_max (why, where).
    pub failure: Option<String>,
}

pub const POINT_A: Vec2 = Vec2::new(0.0, 0.5 * LENGTH);
pub fn point_b() -> Vec2 {
    Vec2::new(FRAC_PI_2 * RADIUS, 0.5 * LENGTH)
}
pub fn point_c() -> Vec2 {
    Vec2::new(FRAC_PI_2 * RADIUS, 0.0)
}

/// The octant on an `ns × ny × 2` mesh (ns cells around, ny along the axis).
pub fn build(
    cfg: &Config,
    ns: usize,
    ny: usize,
) -> Result<(Body, Vec<crate::linalg::ConstraintRow>)> {
    let mesh = rectangle(
        ns,
        ny,
        0.0,
        0.0,
        FRAC_PI_2 * RADIUS,
        0.5 * LENGTH,
        Diagonal::Slash,
    )?;
    let body = Body::new(
        cfg,
        mesh,
        &Cylinder { radius: RADIUS },
        Geometry::Qi,
        ShellMaterial::new(E, NU, THICKNESS)?,
    )?;
    let basis = body.basis();
    let m = basis.mesh();
    let tag = |s: &str| {
        m.tag_id(s)
            .ok_or_else(|| Error::Mesh(format!("no boundary tag '{s}'")))
    };
    let pts = EdgePoints::for_basis(basis);
    let x0 = &body.model.x0;
    let mut rows = edge_symmetry_rows(basis, x0, &[tag("left")?], [1.0, 0.0, 0.0], None, &pts)?;
    rows.extend(edge_symmetry_rows(
        basis,
        x0,
        &[tag("right")?],
        [0.0, 0.0, 1.0],
        None,
        &pts,
    )?);
    rows.extend(edge_symmetry_rows(
        basis,
        x0,
        &[tag("top")?],
        [0.0, 1.0, 0.0],
        None,
        &pts,
    )?);
    Ok((body, rows))
}

/// Runs the arc-length path to P_max on one mesh; rows at every converged step. A path that
/// stops early returns the rows up to the last converged state, the last one carrying the failure.
pub fn run_mesh(
    cfg: &Config,
    ns: usize,
    ny: usize,
    arc: f64,
    progress: &mut dyn FnMut(&str),
) -> Result<(Vec<Row>, MeshRun)> {
    if !(arc.is_finite() && arc > 0.0) {
        return Err(Error::Input(format!("arc length {arc} must be positive")));
    }
    let t0 = Instant::now();
    let mesh_name = format!("{ns}x{ny}x2");
    let (body, rows) = build(cfg, ns, ny)?;
    let n = body.model.num_dofs();
    let mut f = vec![0.0; n];
    add_point_force(body.basis(), &POINT_A, [0.0, 0.0, 0.25 * P_MAX], &mut f)?;
    let mut sys = IndefiniteFallback::new(ShellStatic::new(&body.model, &rows, f)?);
    let dim = crate::solver::StaticSystem::dim(&sys);
    let f_norm = sys
        .inner
        .elim
        .reduce_vector(&sys.inner.f_ref)
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    // Spherical arc length in the reduced coordinates, scaled with √dim so that the number of
    // steps does not grow with the mesh (a displacement field of size δ has ‖u‖ ~ δ √dim); ψ
    // makes a pure load step of Δλ count as 2 Δλ √dim, so that Δλ ≤ arc/2 in stiff stretches.
    let scale = (dim as f64).sqrt();
    let driver = ArcLength {
        initial_length: 0.1 * arc * scale,
        max_length: arc * scale,
        min_length: 1e-6 * scale,
        psi: 2.0 * scale / f_norm,
        lambda_end: 1.0,
        easy_iterations: 5,
        max_steps: 2000,
        ..Default::default()
    };
    let params = NewtonParams {
        max_iterations: 12,
        ..Default::default()
    };
    let mut points = Vec::new();
    let res = driver.run(&mut sys, &params, |p| {
        points.push(p.clone());
        std::ops::ControlFlow::Continue(())
    });
    let mut failure = match res {
        Ok(_) => None,
        Err(e) => Some(format!(
            "arc length stopped at step {} ({}), last converged P/P_max = {:.4}",
            e.step, e.reason, e.last_converged.lambda
        )),
    };
    // Land on P_max exactly: Newton at λ = 1 from the state interpolated between the two
    // points that bracket it (the driver keeps its overshooting step when its own landing fails).
    if let Some(k) = points.iter().position(|p| p.lambda >= 1.0)
        && (points[k].lambda - 1.0).abs() > 1e-12
        && k > 0
    {
        let (p0, p1) = (points[k - 1].clone(), points[k].clone());
        let t = (1.0 - p0.lambda) / (p1.lambda - p0.lambda);
        let mut u: Vec<f64> =
            p0.u.iter()
                .zip(&p1.u)
                .map(|(a, b)| a + t * (b - a))
                .collect();
        let rep = newton(&mut sys, &mut u, 1.0, &params)?;
        points.truncate(k);
        if rep.converged {
            points.push(PathPoint {
                lambda: 1.0,
                u,
                iterations: rep.iterations,
            });
        } else {
            failure = Some(format!(
                "landing on P_max from P/P_max = {:.4} and {:.4} did not converge ({:?})",
                p0.lambda, p1.lambda, rep.failure
            ));
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let mut out = Vec::new();
    for p in &points {
        let x = sys.inner.positions(&p.u);
        let ua = body.displacement(&x, &POINT_A)?;
        let ub = body.displacement(&x, &point_b())?;
        let uc = body.displacement(&x, &point_c())?;
        let mag = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        out.push(Row {
            basis: cfg.basis.name().into(),
            mesh: mesh_name.clone(),
            dofs: n,
            load: p.lambda * P_MAX,
            load_factor: p.lambda,
            ua: ua[2],
            ub: -ub[0],
            uc: -uc[0],
            ua_magnitude: mag(ua),
            ub_magnitude: mag(ub),
            uc_magnitude: mag(uc),
            seconds: secs,
            iterations: p.iterations,
            failure: None,
        });
    }
    if let (Some(fl), Some(last)) = (&failure, out.last_mut()) {
        last.failure = Some(fl.clone());
    }
    if let Some(last) = out.last() {
        progress(&format!(
            "{} {mesh_name} ({n} DOFs, {dim} free): {} steps, P/P_max = {:.4}: w_A = {:.4} ({:+.2} %), -u_B = {:.4} ({:+.2} %), -u_C = {:.4} ({:+.2} %); {:.1} s (assembly {:.1} s, factorization {:.1} s, solve {:.2} s, {} factorizations{}){}",
            cfg.basis.name(),
            out.len() - 1,
            last.load_factor,
            last.ua,
            100.0 * (last.ua / REF_UA - 1.0),
            last.ub,
            100.0 * (last.ub / REF_UB - 1.0),
            last.uc,
            100.0 * (last.uc / REF_UC - 1.0),
            secs,
            sys.inner.times.assembly.as_secs_f64(),
            sys.inner.times.factorization.as_secs_f64(),
            sys.inner.times.solve.as_secs_f64(),
            sys.inner.times.factorizations,
            if sys.lu_fallbacks > 0 {
                format!(", {} indefinite tangents solved by LU", sys.lu_fallbacks)
            } else {
                String::new()
            },
            failure
                .as_deref()
                .map(|f| format!("; {f}"))
                .unwrap_or_default()
        ));
    }
    let run = MeshRun {
        basis: cfg.basis.name().into(),
        mesh: mesh_name,
        dofs: n,
        reduced_dofs: dim,
        seconds: secs,
        steps: points.len().saturating_sub(1),
        times: sys.inner.times.clone(),
        lu_fallbacks: sys.lu_fallbacks,
        peak_memory_mib: peak_memory_mib(),
        failure,
    };
    Ok((out, run))
}

/// The default mesh sequence (ns × ny, cells of aspect ≈ 1 on the surface).
pub const MESHES: [(usize, usize); 3] = [(6, 4), (12, 8), (24, 16)];

/// Parses "12x8" (or "12x8x2").
pub fn parse_mesh(s: &str) -> Result<(usize, usize)> {
    let p: Vec<&str> = s.split('x').collect();
    let bad = || Error::Input(format!("mesh '{s}': expected NSxNY (e.g. 12x8)"));
    if p.len() < 2 || p.len() > 3 || (p.len() == 3 && p[2] != "2") {
        return Err(bad());
    }
    let a: usize = p[0].parse().map_err(|_| bad())?;
    let b: usize = p[1].parse().map_err(|_| bad())?;
    if a == 0 || b == 0 {
        return Err(bad());
    }
    Ok((a, b))
}
