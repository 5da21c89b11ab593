//! `rkdms bench points`: the cost of the shell's residual (internal force) and tangent
//! assembly per quadrature point, on one and on all threads, for the static cases' meshes and
//! the double pendulum's shells. Each figure is the best of `reps` timed calls at a fixed
//! deformed state x = X + 1e-3 · (a smooth field), so that no Newton iteration count enters.

use crate::cases::{hemisphere, pullout_cylinder};
use crate::error::{Error, Result};
use crate::linalg::Assembler;
use crate::shell::assumed::MembraneStrain;
use crate::shell::model::ShellModel;
use crate::study::basis::{BasisKind, Config};
use serde::Serialize;
use std::time::Instant;

#[derive(Clone, Debug, Serialize)]
pub struct PointsRow {
    pub case: String,
    pub mesh: String,
    pub quadrature: String,
    pub membrane_strain: String,
    pub dofs: usize,
    pub points: usize,
    pub points_per_element: f64,
    /// Mean number of functions per point (k: the point tangent is 3k × 3k).
    pub mean_support: f64,
    /// Mean number of functions per element (the element matrix is 3n × 3n).
    pub mean_element_nodes: f64,
    pub threads: usize,
    /// Residual (internal force and energy) per point, nanoseconds.
    pub residual_ns_per_point: f64,
    /// Tangent and residual, assembled into the sparse matrix, per point, nanoseconds.
    pub tangent_ns_per_point: f64,
    /// The same with the reference point kernel (before the jet forms), nanoseconds.
    pub tangent_reference_ns_per_point: f64,
    /// Largest |K − K_reference| / max |K_reference| over the assembled entries.
    pub tangent_reference_difference: f64,
}

/// A smooth deformed state near the reference, fixed for every run.
fn state(model: &ShellModel) -> Vec<[f64; 3]> {
    model
        .x0
        .iter()
        .enumerate()
        .map(|(a, p)| {
            let s = a as f64;
            [
                p[0] + 1e-3 * (0.7 * s).sin(),
                p[1] + 1e-3 * (1.3 * s).cos(),
                p[2] + 1e-3 * (0.4 * s).sin(),
            ]
        })
        .collect()
}

fn best_of(reps: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Times one model on `threads` threads.
pub fn measure(
    case: &str,
    mesh: &str,
    model: &ShellModel,
    quadrature: &str,
    threads: usize,
    reps: usize,
) -> Result<PointsRow> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Input(format!("bench points: thread pool of {threads}: {e}")))?;
    let x = state(model);
    let np = model.table.num_points();
    let mut f = vec![0.0; model.num_dofs()];
    let mut asm = Assembler::new(model.pattern().clone());
    let mut asm_ref = Assembler::new(model.pattern().clone());
    let (tr, tt, tref) = pool.install(|| -> Result<(f64, f64, f64)> {
        let tr = best_of(reps, || {
            model.internal_force(&x, &mut f);
            Ok(())
        })?;
        let tt = best_of(reps, || model.tangent(&x, &mut asm, &mut f).map(|_| ()))?;
        let tref = best_of(reps, || {
            model
                .tangent_reference(&x, &mut asm_ref, &mut f)
                .map(|_| ())
        })?;
        Ok((tr, tt, tref))
    })?;
    let (k, kr) = (asm.values(), asm_ref.values());
    let scale = kr.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = k
        .iter()
        .zip(kr)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale.max(f64::MIN_POSITIVE);
    Ok(PointsRow {
        case: case.into(),
        mesh: mesh.into(),
        quadrature: quadrature.into(),
        membrane_strain: model.membrane_strain().to_string(),
        dofs: model.num_dofs(),
        points: np,
        points_per_element: np as f64 / model.table.num_elements().max(1) as f64,
        mean_support: model.table.mean_support(),
        mean_element_nodes: model
            .table
            .elem_nodes
            .iter()
            .map(|n| n.len())
            .sum::<usize>() as f64
            / model.table.num_elements().max(1) as f64,
        threads,
        residual_ns_per_point: 1e9 * tr / np as f64,
        tangent_ns_per_point: 1e9 * tt / np as f64,
        tangent_reference_ns_per_point: 1e9 * tref / np as f64,
        tangent_reference_difference: diff,
    })
}

/// The pull-out cylinder 24×16×2 and the hemisphere with a hole 16×16×2 for every rule and
/// membrane strain asked, on one thread and on `threads` threads.
pub fn run(
    quadratures: &[String],
    membranes: &[MembraneStrain],
    threads: usize,
    reps: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<PointsRow>> {
    let mut rows = Vec::new();
    for q in quadratures {
        for &membrane in membranes {
            let cfg = Config {
                membrane,
                basis: BasisKind::Dms,
                offset: 0.4,
                quadrature: q.parse()?,
            };
            let cyl = pullout_cylinder::build(&cfg, 24, 16)?.0;
            let hemi = hemisphere::build(&cfg, hemisphere::Variant::Hole, 16)?.0;
            for (case, mesh, body) in [
                ("pull-out-cylinder", "24x16x2", &cyl),
                ("hemisphere-hole", "16x16x2", &hemi),
            ] {
                let mut counts = vec![1];
                if threads > 1 {
                    counts.push(threads);
                }
                for th in counts {
                    let r = measure(case, mesh, &body.model, q, th, reps)?;
                    progress(&format_row(&r));
                    rows.push(r);
                }
            }
        }
    }
    Ok(rows)
}

pub fn header() -> String {
    "| case | mesh | rule | membrane | points/elem | k | nodes/elem | threads | residual ns/point | tangent ns/point | reference tangent ns/point | speed-up | max rel. diff. |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|".into()
}

pub fn format_row(r: &PointsRow) -> String {
    format!(
        "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {} | {:.0} | {:.0} | {:.0} | {:.2} | {:.1e} |",
        r.case,
        r.mesh,
        r.quadrature,
        r.membrane_strain,
        r.points_per_element,
        r.mean_support,
        r.mean_element_nodes,
        r.threads,
        r.residual_ns_per_point,
        r.tangent_ns_per_point,
        r.tangent_reference_ns_per_point,
        r.tangent_reference_ns_per_point / r.tangent_ns_per_point,
        r.tangent_reference_difference
    )
}
