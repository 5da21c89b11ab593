//! `rkdms bench shell`: per shell case and mesh, the time of one Newton iteration split into
//! assembly (residual + tangent + constraint reduction), factorization and solve, measured on a
//! real first load step (λ = 0.05 of the case's final load, from the unloaded state); peak
//! memory (VmHWM of the process, so monotone over the run); and the scaling exponent of the
//! time per iteration with the DOF count between successive meshes.

use crate::cases::common::peak_memory_mib;
use crate::cases::{hemisphere, pullout_cylinder};
use crate::error::Error;
use crate::error::Result;
use crate::shell::loads::add_point_force;
use crate::shell::statics::ShellStatic;
use crate::solver::{NewtonParams, StaticSystem, newton};
use crate::study::basis::{BasisKind, Config};
use crate::study::stages::{StageRecord, Stages, status_mib};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub case: String,
    pub mesh: String,
    pub membrane_strain: String,
    pub dofs: usize,
    pub reduced_dofs: usize,
    pub newton_iterations: usize,
    /// Seconds per Newton iteration.
    pub assembly_per_iteration: f64,
    pub factorization_per_iteration: f64,
    pub solve_per_iteration: f64,
    pub total_per_iteration: f64,
    /// Setup (basis, table, geometry, constraint elimination), seconds.
    pub setup_seconds: f64,
    pub peak_memory_mib: Option<f64>,
    /// Quadrature points per element.
    pub points_per_element: f64,
    /// Mean number of nonzero basis functions per quadrature point (k; the point tangent is 3k × 3k).
    pub mean_support: f64,
    /// Assembly time per quadrature point and iteration, microseconds (both cores).
    pub assembly_us_per_point: f64,
    /// d log(time per iteration) / d log(DOFs) against the previous mesh of the case.
    pub scaling_exponent: Option<f64>,
}

fn measure(
    case: &str,
    mesh: String,
    setup: f64,
    model_dofs: usize,
    sys: &mut ShellStatic,
    lambda: f64,
) -> Result<BenchRow> {
    let mut u = vec![0.0; sys.dim()];
    let rep = newton(sys, &mut u, lambda, &NewtonParams::default())?;
    let it = rep.iterations.max(1) as f64;
    let t = &sys.times;
    let tab = &sys.model.table;
    let (a, f, s) = (
        t.assembly.as_secs_f64() / it,
        t.factorization.as_secs_f64() / it,
        t.solve.as_secs_f64() / it,
    );
    Ok(BenchRow {
        case: case.into(),
        mesh,
        membrane_strain: sys.model.membrane_strain().to_string(),
        dofs: model_dofs,
        reduced_dofs: sys.dim(),
        newton_iterations: rep.iterations,
        assembly_per_iteration: a,
        factorization_per_iteration: f,
        solve_per_iteration: s,
        total_per_iteration: a + f + s,
        setup_seconds: setup,
        peak_memory_mib: peak_memory_mib(),
        points_per_element: tab.num_points() as f64 / tab.num_elements().max(1) as f64,
        mean_support: tab.mean_support(),
        assembly_us_per_point: 1e6 * a / tab.num_points().max(1) as f64,
        scaling_exponent: None,
    })
}

/// Runs the benchmark; `large` adds one finer mesh per case.
pub fn run(
    large: bool,
    quadrature: &str,
    membrane: crate::shell::assumed::MembraneStrain,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<BenchRow>> {
    let cfg = Config {
        membrane,
        basis: BasisKind::Dms,
        offset: 0.4,
        quadrature: quadrature.parse()?,
    };
    let mut rows: Vec<BenchRow> = Vec::new();
    let mut cyl: Vec<(usize, usize)> = vec![(6, 4), (12, 8), (24, 16)];
    let mut hemi: Vec<usize> = vec![8, 16, 32];
    if large {
        cyl.push((36, 24));
        hemi.push(64);
    }
    for (ns, ny) in cyl {
        let t0 = std::time::Instant::now();
        let (body, crows) = pullout_cylinder::build(&cfg, ns, ny)?;
        let mut f = vec![0.0; body.model.num_dofs()];
        add_point_force(
            body.basis(),
            &pullout_cylinder::POINT_A,
            [0.0, 0.0, 0.25 * pullout_cylinder::P_MAX],
            &mut f,
        )?;
        let mut sys = ShellStatic::new(&body.model, &crows, f)?;
        let setup = t0.elapsed().as_secs_f64();
        rows.push(measure(
            "pull-out-cylinder",
            format!("{ns}x{ny}x2"),
            setup,
            body.model.num_dofs(),
            &mut sys,
            0.05,
        )?);
        report(&mut rows, progress);
    }
    for (v, ns) in [
        (hemisphere::Variant::Hole, hemi.clone()),
        (
            hemisphere::Variant::Tri,
            hemi.iter().map(|n| n / 2).collect(),
        ),
    ] {
        for n in ns {
            let t0 = std::time::Instant::now();
            let (body, crows) = hemisphere::build(&cfg, v, n)?;
            let (pa, pb) = hemisphere::points(v);
            let mut f = vec![0.0; body.model.num_dofs()];
            add_point_force(
                body.basis(),
                &pa,
                [0.5 * hemisphere::P_MAX, 0.0, 0.0],
                &mut f,
            )?;
            add_point_force(
                body.basis(),
                &pb,
                [0.0, -0.5 * hemisphere::P_MAX, 0.0],
                &mut f,
            )?;
            let mut sys = ShellStatic::new(&body.model, &crows, f)?;
            let setup = t0.elapsed().as_secs_f64();
            rows.push(measure(
                v.case_name(),
                v.mesh_name(n),
                setup,
                body.model.num_dofs(),
                &mut sys,
                0.05,
            )?);
            report(&mut rows, progress);
        }
    }
    Ok(rows)
}

fn report(rows: &mut [BenchRow], progress: &mut dyn FnMut(&str)) {
    let k = rows.len();
    if k >= 2 && rows[k - 2].case == rows[k - 1].case {
        let (a, b) = (&rows[k - 2], &rows[k - 1]);
        rows[k - 1].scaling_exponent = Some(
            (b.total_per_iteration / a.total_per_iteration).ln()
                / (b.dofs as f64 / a.dofs as f64).ln(),
        );
    }
    let r = &rows[k - 1];
    progress(&format!(
        "{} {} {} ({} DOFs, {} free): {} Newton its, per iteration {:.3} s = assembly {:.3} + factorization {:.3} + solve {:.4} ({:.0} % assembly; {:.0} points/element, k = {:.1}, {:.2} µs/point); setup {:.2} s; VmHWM {} MiB; scaling exponent {}",
        r.case,
        r.mesh,
        r.membrane_strain,
        r.dofs,
        r.reduced_dofs,
        r.newton_iterations,
        r.total_per_iteration,
        r.assembly_per_iteration,
        r.factorization_per_iteration,
        r.solve_per_iteration,
        100.0 * r.assembly_per_iteration / r.total_per_iteration,
        r.points_per_element,
        r.mean_support,
        r.assembly_us_per_point,
        r.setup_seconds,
        r.peak_memory_mib
            .map(|m| format!("{m:.0}"))
            .unwrap_or("?".into()),
        r.scaling_exponent
            .map(|e| format!("{e:.2}"))
            .unwrap_or("–".into())
    ));
}

/// One mesh of the set-up benchmark: the stages of a static scene up to its first linear solve,
/// measured in a child process of its own (so that the peak memory is that of this mesh alone).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SetupRow {
    pub mesh: String,
    pub quadrature: String,
    pub sizes: crate::scene::statics::SetupSizes,
    pub stages: Vec<StageRecord>,
    /// Resident set when the set-up starts (binary, scene), MiB.
    pub baseline_mib: Option<f64>,
    /// Set-up: every stage before the first tangent (wall and CPU seconds, peak MiB).
    pub setup_seconds: f64,
    pub setup_cpu_seconds: f64,
    pub setup_peak_mib: Option<f64>,
    /// The first linear solve: tangent assembly, factorization (symbolic + numeric), solve.
    pub solve_seconds: f64,
    pub solve_cpu_seconds: f64,
    pub solve_peak_mib: Option<f64>,
    /// Peak of the whole child process (the largest stage peak).
    pub peak_mib: Option<f64>,
    /// Peak memory per DOF (bytes) and set-up CPU time per DOF (µs).
    pub peak_bytes_per_dof: Option<f64>,
    pub setup_cpu_us_per_dof: f64,
}

/// Growth exponents d log(y) / d log(DOFs), least-squares fits over the meshes.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Growth {
    pub setup_cpu: Option<f64>,
    /// Of the peak above the baseline resident set.
    pub setup_peak: Option<f64>,
    pub peak: Option<f64>,
    pub solve_cpu: Option<f64>,
}

/// Stage names of the first linear solve; the others are set-up.
const SOLVE_STAGES: [&str; 2] = ["tangent+factorization", "solve"];

/// Loads `scene` (static) and replaces its rectangle mesh by `n × n` cells and, if given, its
/// quadrature.
fn scene_with_mesh(
    scene: &Path,
    n: usize,
    quadrature: Option<&str>,
) -> Result<crate::scene::statics::StaticScene> {
    use crate::scene::{Scene, common::MeshSpec};
    let mut sc = match crate::scene::load(scene)? {
        Scene::Static(s) => s,
        _ => {
            return Err(Error::Input(format!(
                "bench shell: {} is not a static scene",
                scene.display()
            )));
        }
    };
    match &mut sc.mesh {
        MeshSpec::Rectangle { nx, ny, .. } => {
            *nx = n;
            *ny = n;
        }
        _ => {
            return Err(Error::Input(format!(
                "bench shell: the mesh of {} is not a rectangle, so --meshes cannot size it",
                scene.display()
            )));
        }
    }
    if let Some(q) = quadrature {
        q.parse::<crate::quadrature::Rule>()?;
        sc.basis.quadrature = Some(q.to_string());
    }
    Ok(sc)
}

/// Measures one mesh in this process (the child side of [`setup_rows`]).
pub fn setup_row(scene: &Path, n: usize, quadrature: Option<&str>) -> Result<SetupRow> {
    let sc = scene_with_mesh(scene, n, quadrature)?;
    let base = scene.parent().unwrap_or(Path::new("."));
    let baseline_mib = status_mib("VmRSS:");
    let mut stages = Stages::start();
    let sizes = crate::scene::statics::first_solve(&sc, base, &mut stages)?;
    let list = stages.list;
    let part = |solve: bool| {
        let sel: Vec<&StageRecord> = list
            .iter()
            .filter(|s| SOLVE_STAGES.contains(&s.name.as_str()) == solve)
            .collect();
        let peak = sel
            .iter()
            .map(|s| s.peak_mib)
            .collect::<Option<Vec<f64>>>()
            .map(|v| v.into_iter().fold(0.0, f64::max));
        (
            sel.iter().map(|s| s.seconds).sum::<f64>(),
            sel.iter().map(|s| s.cpu_seconds).sum::<f64>(),
            peak,
        )
    };
    let (setup_seconds, setup_cpu_seconds, setup_peak_mib) = part(false);
    let (solve_seconds, solve_cpu_seconds, solve_peak_mib) = part(true);
    let peak_mib = match (setup_peak_mib, solve_peak_mib) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    let dofs = sizes.dofs.max(1) as f64;
    Ok(SetupRow {
        mesh: format!("{n}x{n}x2"),
        quadrature: sc.basis.rule()?.to_string(),
        sizes,
        stages: list,
        baseline_mib,
        setup_seconds,
        setup_cpu_seconds,
        setup_peak_mib,
        solve_seconds,
        solve_cpu_seconds,
        solve_peak_mib,
        peak_mib,
        peak_bytes_per_dof: peak_mib.map(|m| m * 1024.0 * 1024.0 / dofs),
        setup_cpu_us_per_dof: 1e6 * setup_cpu_seconds / dofs,
    })
}

/// Runs [`setup_row`] for each mesh size in a child process (`exe bench shell --child-setup n`)
/// and fits the growth exponents.
pub fn setup_rows(
    exe: &Path,
    scene: &Path,
    meshes: &[usize],
    quadrature: Option<&str>,
    progress: &mut dyn FnMut(&str),
) -> Result<(Vec<SetupRow>, Growth)> {
    let mut rows = Vec::new();
    for &n in meshes {
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["bench", "shell", "--child-setup", &n.to_string(), "--scene"])
            .arg(scene);
        if let Some(q) = quadrature {
            cmd.args(["--quadrature", q]);
        }
        let out = cmd.output().map_err(|e| {
            Error::Input(format!(
                "bench shell: cannot run {} as a child: {e}",
                exe.display()
            ))
        })?;
        if !out.status.success() {
            return Err(Error::Input(format!(
                "bench shell: the child for mesh {n} failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let row: SetupRow = serde_json::from_slice(&out.stdout)
            .map_err(|e| crate::scene::json_error("bench shell child output", &e))?;
        progress(&setup_line(&row));
        rows.push(row);
    }
    let growth = growth(&rows);
    progress(&format!(
        "growth exponents over {} meshes (d log / d log DOFs; 1 = linear): set-up CPU {}, set-up peak above baseline {}, process peak above baseline {}, first solve CPU {}",
        rows.len(),
        fmt_exp(growth.setup_cpu),
        fmt_exp(growth.setup_peak),
        fmt_exp(growth.peak),
        fmt_exp(growth.solve_cpu),
    ));
    Ok((rows, growth))
}

fn fmt_exp(e: Option<f64>) -> String {
    e.map(|e| format!("{e:.2}")).unwrap_or("–".into())
}

/// Least-squares slope of log y against log x (None with fewer than two positive pairs).
pub fn log_log_slope(pts: &[(f64, f64)]) -> Option<f64> {
    let p: Vec<(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

fn growth(rows: &[SetupRow]) -> Growth {
    let fit = |f: &dyn Fn(&SetupRow) -> Option<f64>| {
        let pts: Option<Vec<(f64, f64)>> = rows
            .iter()
            .map(|r| f(r).map(|y| (r.sizes.dofs as f64, y)))
            .collect();
        pts.and_then(|p| log_log_slope(&p))
    };
    let above = |m: Option<f64>, r: &SetupRow| Some(m? - r.baseline_mib?);
    Growth {
        setup_cpu: fit(&|r| Some(r.setup_cpu_seconds)),
        setup_peak: fit(&|r| above(r.setup_peak_mib, r)),
        peak: fit(&|r| above(r.peak_mib, r)),
        solve_cpu: fit(&|r| Some(r.solve_cpu_seconds)),
    }
}

fn setup_line(r: &SetupRow) -> String {
    let mib = |m: Option<f64>| m.map(|m| format!("{m:.0}")).unwrap_or("?".into());
    let stages: Vec<String> = r
        .stages
        .iter()
        .map(|s| {
            format!(
                "{} {:.2} s cpu / peak {} MiB",
                s.name,
                s.cpu_seconds,
                mib(s.peak_mib)
            )
        })
        .collect();
    format!(
        "{} {} ({} DOFs, {} free, {:.0} points/element): set-up {:.2} s cpu ({:.2} s wall, {:.1} µs/DOF), peak {} MiB; first solve {:.2} s cpu ({:.2} s wall), peak {} MiB; process peak {} MiB ({} B/DOF, baseline {} MiB)\n    {}",
        r.mesh,
        r.quadrature,
        r.sizes.dofs,
        r.sizes.free_dofs,
        r.sizes.points as f64 / r.sizes.elements.max(1) as f64,
        r.setup_cpu_seconds,
        r.setup_seconds,
        r.setup_cpu_us_per_dof,
        mib(r.setup_peak_mib),
        r.solve_cpu_seconds,
        r.solve_seconds,
        mib(r.solve_peak_mib),
        mib(r.peak_mib),
        r.peak_bytes_per_dof
            .map(|b| format!("{b:.0}"))
            .unwrap_or("?".into()),
        mib(r.baseline_mib),
        stages.join(" | ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_log_slope_fits_powers() {
        let pts: Vec<(f64, f64)> = [1.0, 4.0, 16.0].iter().map(|&x| (x, 3.0 * x)).collect();
        assert!((log_log_slope(&pts).unwrap() - 1.0).abs() < 1e-12);
        let pts: Vec<(f64, f64)> = [2.0, 8.0].iter().map(|&x: &f64| (x, x.powf(1.5))).collect();
        assert!((log_log_slope(&pts).unwrap() - 1.5).abs() < 1e-12);
        assert_eq!(log_log_slope(&[(1.0, 1.0)]), None);
        assert_eq!(log_log_slope(&[(1.0, 1.0), (1.0, 2.0)]), None);
    }
}
