//! The roll-up: a strip clamped at x = 0 and loaded at x = L by a large-rotation end moment
//! μ = 2π D / L per unit width rolls into a circle of radius R = D / μ (pure bending, ν = 0);
//! the load factor λ gives a circle of radius L / (2π λ), λ = 0.5 a half circle. The exact answer
//! makes it the locking test of inextensional large bending: an element that locks in membrane is
//! too stiff by a factor that grows as h / L falls.
//!
//! Strip: L = 4, width b = 2, E = 1.2e4, ν = 0, thickness h = (h/L)·L, `nx × 1 × 2` triangles.

use crate::cases::common::{Body, Geometry};
use crate::constraints::EdgePoints;
use crate::constraints::shell::edge_clamped_rows;
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::mesh::generate::{Diagonal, rectangle};
use crate::shell::ShellMaterial;
use crate::shell::discretisation::Config;
use crate::shell::geometry::Plane;
use crate::shell::loads::LargeRotationEdgeMoment;
use crate::shell::statics::ShellStatic;
use crate::solver::{LoadStepping, NewtonParams};

/// Strip length.
pub const L: f64 = 4.0;
/// Strip width (one element across).
pub const WIDTH: f64 = 2.0;
/// Young's modulus (ν = 0).
pub const YOUNG: f64 = 1.2e4;

/// The end moment per unit width that rolls the strip of thickness `h` into one full circle
/// (λ = 1): 2π D / L with D = E h³ / 12.
pub fn full_circle_moment(h: f64) -> f64 {
    2.0 * std::f64::consts::PI * (YOUNG * h * h * h / 12.0) / L
}

/// The strip, its clamp rows and the end moment.
pub fn strip(
    cfg: &Config,
    nx: usize,
    width: f64,
    h: f64,
) -> Result<(
    Body,
    Vec<crate::linalg::ConstraintRow>,
    LargeRotationEdgeMoment,
)> {
    let mesh = rectangle(nx, 1, 0.0, 0.0, L, width, Diagonal::Slash)?;
    let plane = Plane {
        origin: [0.0; 3],
        scale: 1.0,
    };
    let body = Body::new(
        cfg,
        mesh,
        &plane,
        Geometry::Qi,
        ShellMaterial::new(YOUNG, 0.0, h)?,
    )?;
    let basis = body.basis();
    let m = basis.mesh();
    let tag = |s: &str| {
        m.tag_id(s)
            .ok_or_else(|| Error::Input(format!("roll-up mesh has no '{s}' edge")))
    };
    let pts = EdgePoints::for_basis(basis);
    let rows = edge_clamped_rows(basis, &body.model.x0, &[tag("left")?], &pts)?;
    let mu = full_circle_moment(h);
    let em = LargeRotationEdgeMoment::new(basis, &body.model.x0, &[tag("right")?], &|_, _| mu, 4)?;
    Ok((body, rows, em))
}

/// Largest position error / L against the exact circle at load factor `target` (path from 0 in
/// steps of 0.05; 12 sample points over the strip), with the DOF count. The inner Err says where the path stopped
/// (reason and last converged λ); the outer one is a set-up failure.
pub fn error(
    cfg: &Config,
    nx: usize,
    h: f64,
    target: f64,
) -> Result<(usize, std::result::Result<f64, String>)> {
    let (body, rows, em) = strip(cfg, nx, WIDTH, h)?;
    let mut sys = ShellStatic::new(&body.model, &rows, vec![0.0; body.model.num_dofs()])?;
    sys.edge_moment = Some(em);
    let stepping = LoadStepping {
        initial_increment: 0.05,
        max_increment: 0.05,
        lambda_end: target,
        ..Default::default()
    };
    let pts = match stepping.run(&mut sys, &NewtonParams::default(), |_| {
        std::ops::ControlFlow::Continue(())
    }) {
        Ok(p) => p,
        Err(e) => {
            let why = format!("{} at λ = {}", e.reason, e.last_converged.lambda);
            return Ok((body.model.num_dofs(), Err(why)));
        }
    };
    let p = pts.last().expect("a converged path has points");
    let x = sys.positions(&p.u);
    let r = L / (2.0 * std::f64::consts::PI * target);
    let mut worst = 0.0f64;
    for s in [0.5, 1.7, 2.9, L] {
        for y in [0.3, 1.0, 1.7] {
            let u = body.displacement(&x, &Vec2::new(s, y))?;
            let want = [r * (s / r).sin() - s, 0.0, -r * (1.0 - (s / r).cos())];
            let err = (0..3).map(|k| (u[k] - want[k]).abs()).fold(0.0, f64::max);
            worst = worst.max(err / L);
        }
    }
    Ok((body.model.num_dofs(), Ok(worst)))
}
