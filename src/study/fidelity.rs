//! `rkdms study fidelity` (issue 16 item 4): cost against achieved error of the automatic
//! choices (`"fidelity": {"auto": ...}`) beside the fixed ones (rigid bodies, flexible n = 2, 4,
//! 8) on the double pendulum with E × 1 (default), E × 1e4 (stiff) and E ÷ 10 (soft).
//!
//! Error: max over the samples t ∈ [0, horizon] of |x_D − x_D,ref| (m), the reference being the
//! flexible n = 8 run at the scene's step (the finest affordable; its own error is estimated as
//! |D₈ − D₄| / 3 and reported). Cost: wall seconds on one thread (build + stepping; for the
//! automatic choice the cost of choosing plus the chosen run, both reported).

use crate::dynamics::fidelity::{
    RigidModel, Track, choose, flexible_track, level_scene, max_difference,
};
use crate::dynamics::simulation::Simulation;
use crate::error::{Error, Result};
use crate::plot::{Chart, Scale, Series};
use crate::scene::dynamic::{AutoFidelity, DynamicScene, Overrides};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// One model run of the study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Point {
    pub variant: String,
    pub young_factor: f64,
    pub horizon: f64,
    /// `fixed rigid`, `fixed n = 4`, `auto 1e-2`, …
    pub label: String,
    pub model: String,
    pub level: Option<usize>,
    pub step: f64,
    /// Against the n = 8 reference (m): |x_D| and z_D alone.
    pub error: f64,
    pub error_z: f64,
    /// Wall seconds of the run (build + stepping) and, for auto, with the cost of choosing.
    pub seconds_run: f64,
    pub seconds_total: f64,
    /// Auto only: tolerance, the estimate, whether it was met.
    pub tolerance: Option<f64>,
    pub estimate: Option<f64>,
    pub met: Option<bool>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Study {
    pub threads: String,
    pub sample: f64,
    pub points: Vec<Point>,
    /// Per variant: the estimated error of the n = 8 reference, |D₈ − D₄| / 3 (m).
    pub reference_uncertainty: Vec<(String, f64)>,
}

struct Variant {
    name: &'static str,
    young: f64,
    horizon: f64,
    tolerances: Vec<f64>,
}

fn timed_flexible(
    scene: &DynamicScene,
    base: &Path,
    n: usize,
    h: f64,
    horizon: f64,
    sample: f64,
) -> Result<(Track, f64)> {
    let t0 = Instant::now();
    let mut sim = Simulation::from_scene(&level_scene(scene, n, h)?, base)?;
    let tr = flexible_track(&mut sim, horizon, sample);
    if let Some(f) = &tr.failure {
        return Err(Error::Linalg(format!(
            "study fidelity: n = {n}, h = {h}: {f}"
        )));
    }
    Ok((tr, t0.elapsed().as_secs_f64()))
}

/// Runs the study on `scene` (the shipped pendulum) and writes fidelity_study.json, fidelity_study.md and
/// the chart fidelity_study.cost_error.{png,svg} into `out`.
pub fn run(scene: &DynamicScene, base: &Path, out: &Path, quick: bool) -> Result<Study> {
    let variants = if quick {
        vec![Variant {
            name: "default",
            young: 1.0,
            horizon: 0.1,
            tolerances: vec![1e-2, 1e-3],
        }]
    } else {
        vec![
            Variant {
                name: "default",
                young: 1.0,
                horizon: 0.3,
                tolerances: vec![3e-2, 1e-2, 1e-3],
            },
            Variant {
                name: "stiff (E x 1e4)",
                young: 1e4,
                horizon: 1.0,
                tolerances: vec![5e-3, 1e-4],
            },
            Variant {
                name: "soft (E / 10)",
                young: 0.1,
                horizon: 0.3,
                tolerances: vec![3e-2, 1e-2],
            },
        ]
    };
    let h0 = scene.integrator.step;
    // The comparison interval of `fidelity::choose` (a multiple of 8 h₀ ≥ 0.01 s).
    let sample = (0.01 / (8.0 * h0) - 1e-9).ceil().max(1.0) * 8.0 * h0;
    let mut study = Study {
        threads: std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into()),
        sample,
        points: Vec::new(),
        reference_uncertainty: Vec::new(),
    };
    for v in &variants {
        let mut s = scene.clone();
        s.output.vtk_every = 0;
        s.output.csv = false;
        s.output.plots = false;
        let e0 = s.bodies[0].material.young;
        s.apply(&Overrides {
            young: Some(e0 * v.young),
            ..Default::default()
        })?;
        s.integrator.t_end = v.horizon;
        eprintln!("study fidelity: {} over {} s", v.name, v.horizon);
        let (reference, ref_s) = timed_flexible(&s, base, 8, h0, v.horizon, sample)?;
        let mut push = |label: String,
                        model: &str,
                        level: Option<usize>,
                        step: f64,
                        tr: &Track,
                        run_s: f64,
                        total_s: f64,
                        auto: Option<(f64, f64, bool)>| {
            let (e, ez) = max_difference(tr, &reference);
            study.points.push(Point {
                variant: v.name.into(),
                young_factor: v.young,
                horizon: v.horizon,
                label,
                model: model.into(),
                level,
                step,
                error: e,
                error_z: ez,
                seconds_run: run_s,
                seconds_total: total_s,
                tolerance: auto.map(|a| a.0),
                estimate: auto.map(|a| a.1),
                met: auto.map(|a| a.2),
            });
        };
        // Fixed choices.
        let mut tracks = Vec::new();
        for n in [2, 4] {
            let (tr, secs) = timed_flexible(&s, base, n, h0, v.horizon, sample)?;
            push(
                format!("fixed n = {n}"),
                "flexible",
                Some(n),
                h0,
                &tr,
                secs,
                secs,
                None,
            );
            tracks.push(tr);
        }
        push(
            "fixed n = 8 (reference)".into(),
            "flexible",
            Some(8),
            h0,
            &reference,
            ref_s,
            ref_s,
            None,
        );
        study.reference_uncertainty.push((
            v.name.into(),
            max_difference(&tracks[1], &reference).0 / 3.0,
        ));
        let t0 = Instant::now();
        let sim = Simulation::from_scene(&level_scene(&s, 4, h0)?, base)?;
        let rigid = RigidModel::from_simulation(&sim)?;
        drop(sim);
        let tr = rigid.track(v.horizon, sample);
        let secs = t0.elapsed().as_secs_f64();
        push(
            "fixed rigid (n = 4 bodies)".into(),
            "rigid",
            Some(4),
            crate::dynamics::fidelity::RIGID_STEP,
            &tr,
            secs,
            secs,
            None,
        );
        // Automatic choices.
        for &tol in &v.tolerances {
            let a = AutoFidelity {
                position_tolerance: tol,
                horizon: Some(v.horizon),
                levels: vec![2, 4],
                rigid: true,
                step_fraction: 0.25,
                sample: 0.01,
                rigid_window: 0.1,
            };
            a.validate(v.horizon)?;
            let c = choose(&s, &a, base)?;
            let tr0 = Instant::now();
            let tr = match &c.rigid_model {
                Some(m) => m.track(v.horizon, sample),
                None => {
                    let mut sim = Simulation::from_scene(
                        &level_scene(&s, c.level.unwrap_or(2), c.step)?,
                        base,
                    )?;
                    flexible_track(&mut sim, v.horizon, sample)
                }
            };
            let run_s = tr0.elapsed().as_secs_f64();
            push(
                format!("auto {tol:e}"),
                c.model,
                c.level,
                c.step,
                &tr,
                run_s,
                run_s + c.seconds_choosing,
                Some((tol, c.estimate, c.met)),
            );
        }
    }
    write(&study, out)?;
    Ok(study)
}

fn io(p: &Path, e: std::io::Error) -> Error {
    crate::output::io_err(p, e)
}

/// fidelity_study.json, fidelity_study.md and the cost-error chart.
pub fn write(study: &Study, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let pj = out.join("fidelity_study.json");
    let text = serde_json::to_string_pretty(study).map_err(|e| Error::Input(e.to_string()))?;
    std::fs::write(&pj, text).map_err(|e| io(&pj, e))?;
    let mut md = format!(
        "# Cost against achieved error: automatic and fixed fidelity\n\nGenerated by `rkdms study fidelity` (RAYON_NUM_THREADS = {}). Error: max over t in [0, horizon] (every {} s) of |x_D - x_D,ref|, the reference the flexible n = 8 run at the scene's step. Cost: wall seconds (auto: the chosen run, and with the cost of choosing).\n\n",
        study.threads, study.sample
    );
    md += "| variant | horizon (s) | run | model | n | step (s) | error (m) | error z_D (m) | estimate (m) | met | run (s) | with choosing (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for p in &study.points {
        md += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} |\n",
            p.variant,
            p.horizon,
            p.label,
            p.model,
            p.level.map(|l| l.to_string()).unwrap_or_default(),
            p.step,
            if p.label.contains("reference") {
                "0 (ref.)".to_string()
            } else {
                format!("{:.2e}", p.error)
            },
            if p.label.contains("reference") {
                "-".to_string()
            } else {
                format!("{:.2e}", p.error_z)
            },
            p.estimate.map(|e| format!("{e:.2e}")).unwrap_or_default(),
            p.met
                .map(|m| if m { "yes" } else { "**no**" }.to_string())
                .unwrap_or_default(),
            p.seconds_run,
            p.seconds_total
        );
    }
    md += "\nEstimated error of the n = 8 reference, |D8 - D4| / 3:\n\n";
    for (v, e) in &study.reference_uncertainty {
        md += &format!("* {v}: {e:.2e} m\n");
    }
    let pm = out.join("fidelity_study.md");
    std::fs::write(&pm, md).map_err(|e| io(&pm, e))?;
    let mut c = Chart::new(
        "Cost against error in D (fixed and auto choices)",
        "wall time (s)",
        "max |x_D - x_D,ref| (m)",
        Scale::Log10,
        Scale::Log10,
    );
    let variants: Vec<String> = {
        let mut v: Vec<String> = study.points.iter().map(|p| p.variant.clone()).collect();
        v.dedup();
        v
    };
    for v in &variants {
        let pts = |auto: bool| -> Vec<(f64, f64)> {
            study
                .points
                .iter()
                .filter(|p| {
                    &p.variant == v
                        && p.label.starts_with("auto") == auto
                        && !p.label.contains("reference")
                })
                .map(|p| {
                    (
                        if auto { p.seconds_total } else { p.seconds_run },
                        p.error.max(1e-7),
                    )
                })
                .collect::<Vec<_>>()
        };
        let pts = |auto: bool| {
            let mut v = pts(auto);
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        };
        c.series.push(Series {
            dashed: true,
            ..Series::new(format!("{v}: fixed (rigid, n = 2, 4)"), pts(false))
        });
        c.series.push(Series::new(
            format!("{v}: auto (incl. choosing)"),
            pts(true),
        ));
    }
    c.write(&out.join("fidelity_study.cost_error"))?;
    Ok(())
}
