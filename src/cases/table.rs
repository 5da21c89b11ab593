//! `rkdms paper CASE` for the cases of this module: runs the mesh sequences per basis, prints
//! the paper's table with the references beside ours, and (with `--out`) writes JSON, a markdown
//! table and error charts (against DOFs and against wall time, per basis).

use super::common::case_configs;
use super::{hemisphere, plate_hole, pullout_cylinder};
use crate::error::{Error, Result};
use crate::plot::{Chart, Scale, Series};
use crate::quadrature::Rule;
use crate::shell::discretisation::{BasisKind, Config};
use std::path::{Path, PathBuf};

/// Command-line options of `rkdms paper` used by these cases.
#[derive(Clone, Debug, Default)]
pub struct PaperOptions {
    pub json: bool,
    /// Hemispheres: load increment in units of P (default 25, i.e. P_max/16).
    pub step: f64,
    /// Quadrature for DMS and Bézier (RKDMS always uses the paper's rule).
    pub quadrature: Option<Rule>,
    /// Knot offset of plain DMS.
    pub offset: Option<f64>,
    pub meshes: Option<Vec<String>>,
    /// Bases to run ("rkdms", "bezier", "dms"); default: all for plate-hole, "dms" otherwise.
    pub bases: Option<Vec<String>>,
    /// Output directory for JSON, markdown and charts.
    pub out: Option<PathBuf>,
    /// Pull-out cylinder: maximum arc length (in displacement units per √DOF).
    pub arc: f64,
    /// The command line, recorded in the outputs.
    pub command: String,
    /// Membrane strain of every basis ([`crate::shell::assumed`]).
    pub membrane: crate::shell::assumed::MembraneStrain,
}

fn configs(opts: &PaperOptions, default: &[&str]) -> Result<Vec<Config>> {
    let all = case_configs(opts.quadrature);
    let wanted: Vec<String> = match &opts.bases {
        Some(b) => b.clone(),
        None => default.iter().map(|s| s.to_string()).collect(),
    };
    for w in &wanted {
        if !["rkdms", "bezier", "dms"].contains(&w.as_str()) {
            return Err(Error::Input(format!(
                "--bases: unknown basis '{w}' (rkdms, bezier, dms)"
            )));
        }
    }
    Ok(all
        .into_iter()
        .filter(|c| wanted.iter().any(|w| w == c.basis.name()))
        .map(|mut c| {
            c.membrane = opts.membrane;
            if c.basis == BasisKind::Dms
                && let Some(o) = opts.offset
            {
                c.offset = o;
            }
            c
        })
        .collect())
}

/// One point of an error chart.
struct ErrPoint {
    basis: String,
    dofs: f64,
    seconds: f64,
    error: f64,
}

fn write_charts(case: &str, what: &str, pts: &[ErrPoint], dir: &Path) -> Result<()> {
    let mut bases: Vec<&str> = pts.iter().map(|p| p.basis.as_str()).collect();
    bases.dedup();
    for (suffix, xlabel) in [("dofs", "DOFs"), ("time", "wall time (s)")] {
        let mut chart = Chart::new(
            format!("{case}: {what}"),
            xlabel,
            what,
            Scale::Log10,
            Scale::Log10,
        );
        for b in &bases {
            let s: Vec<(f64, f64)> = pts
                .iter()
                .filter(|p| p.basis == *b && p.error.is_finite() && p.error > 0.0)
                .map(|p| (if suffix == "dofs" { p.dofs } else { p.seconds }, p.error))
                .collect();
            if !s.is_empty() {
                chart.series.push(Series::new(*b, s));
            }
        }
        if chart.series.is_empty() {
            continue;
        }
        chart.write(&dir.join(format!("{case}-error-{suffix}")))?;
    }
    Ok(())
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::Io {
        path: path.display().to_string(),
        msg: e.to_string(),
    })
}

fn emit(
    case: &str,
    opts: &PaperOptions,
    json: serde_json::Value,
    md: String,
    pts: &[ErrPoint],
    what: &str,
) -> Result<()> {
    if let Some(dir) = &opts.out {
        std::fs::create_dir_all(dir).map_err(|e| Error::Io {
            path: dir.display().to_string(),
            msg: e.to_string(),
        })?;
        write_file(
            &dir.join(format!("{case}.json")),
            &serde_json::to_string_pretty(&json).map_err(|e| Error::Input(e.to_string()))?,
        )?;
        write_file(
            &dir.join(format!("{case}.md")),
            &format!("{md}\nProduced by `{}`.\n", opts.command),
        )?;
        if let Err(e) = write_charts(case, what, pts, dir) {
            eprintln!("warning: charts not written: {e}");
        }
    }
    if opts.json {
        println!("{json}");
    } else {
        println!("{md}");
    }
    Ok(())
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// Runs `case` (plate-hole, pull-out-cylinder, hemisphere-hole, hemisphere-rect, hemisphere-tri).
pub fn paper(case: &str, opts: &PaperOptions) -> Result<()> {
    let mut log = |l: &str| eprintln!("{l}");
    match case {
        "plate-hole" => {
            let cfgs = configs(opts, &["rkdms", "bezier", "dms"])?;
            let meshes: Vec<usize> = match &opts.meshes {
                Some(m) => m.iter().map(|s| parse_n(s)).collect::<Result<_>>()?,
                None => plate_hole::MESHES.to_vec(),
            };
            let rows = plate_hole::run(&cfgs, &meshes, &mut log)?;
            let mut md = String::from(
                "| basis | mesh | DOFs | L² stress error | rel. | rate | paper error |\n|---|---|---|---|---|---|---|\n",
            );
            for r in &rows {
                md += &format!(
                    "| {} | {} | {} | {} | {} | {} | {} |\n",
                    r.basis,
                    r.mesh,
                    r.dofs,
                    match (&r.failure, r.l2_stress_error) {
                        (Some(f), _) => format!("failed: {f}"),
                        (None, e) => fmt_opt(e, 6),
                    },
                    fmt_opt(r.l2_stress_error_rel, 3),
                    fmt_opt(r.rate, 3),
                    fmt_opt(r.paper_l2_stress_error, 6)
                );
            }
            md += "\nPaper final rates: RKDMS 1.82, DMS 0.906, Bézier 0.892 (Tables 1–3). Theory for a quadratic basis: 2.\n";
            let pts: Vec<ErrPoint> = rows
                .iter()
                .filter_map(|r| {
                    Some(ErrPoint {
                        basis: r.basis.clone(),
                        dofs: r.dofs as f64,
                        seconds: r.seconds,
                        error: r.l2_stress_error?,
                    })
                })
                .collect();
            let json = serde_json::json!({"case": case, "command": opts.command, "rows": rows});
            emit(case, opts, json, md, &pts, "L2 stress error")
        }
        "pull-out-cylinder" => {
            use pullout_cylinder::*;
            let cfgs = configs(opts, &["dms"])?;
            let meshes: Vec<(usize, usize)> = match &opts.meshes {
                Some(m) => m.iter().map(|s| parse_mesh(s)).collect::<Result<_>>()?,
                None => MESHES.to_vec(),
            };
            let mut rows = Vec::new();
            let mut runs = Vec::new();
            for cfg in &cfgs {
                for (i, &(ns, ny)) in meshes.iter().enumerate() {
                    if skip_other(cfg, i) {
                        continue;
                    }
                    match run_mesh(cfg, ns, ny, opts.arc, &mut log) {
                        Ok((r, run)) => {
                            rows.extend(r);
                            runs.push(run);
                        }
                        Err(e) => {
                            log(&format!("{} {ns}x{ny}x2 failed: {e}", cfg.basis.name()));
                            rows.push(failed_cyl_row(cfg, ns, ny, &e));
                            if cfg.basis != BasisKind::Dms {
                                break;
                            }
                        }
                    }
                }
            }
            let mut md = format!(
                "Pull-out cylinder, octant, P/4 at A, arc length. Sze 2004 at P_max = {P_MAX}: w_A = {REF_UA}, −u_B = {REF_UB}, −u_C = {REF_UC}.\n\n| basis | mesh | DOFs | steps | P/P_max | w_A | −u_B | −u_C | \\|u_A\\| | \\|u_B\\| | \\|u_C\\| | s |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
            );
            let mut pts = Vec::new();
            for run in &runs {
                let last = rows
                    .iter()
                    .rfind(|r| r.basis == run.basis && r.mesh == run.mesh);
                if let Some(l) = last {
                    md += &format!(
                        "| {} | {} | {} | {} | {:.4} | {:.4} ({:+.2} %) | {:.4} ({:+.2} %) | {:.4} ({:+.2} %) | {:.4} | {:.4} | {:.4} | {:.1} |{}\n",
                        l.basis,
                        l.mesh,
                        l.dofs,
                        run.steps,
                        l.load_factor,
                        l.ua,
                        100.0 * (l.ua / REF_UA - 1.0),
                        l.ub,
                        100.0 * (l.ub / REF_UB - 1.0),
                        l.uc,
                        100.0 * (l.uc / REF_UC - 1.0),
                        l.ua_magnitude,
                        l.ub_magnitude,
                        l.uc_magnitude,
                        l.seconds,
                        l.failure
                            .as_deref()
                            .map(|f| format!(" {f}"))
                            .unwrap_or_default()
                    );
                    if l.failure.is_none() {
                        let err = [
                            l.ua / REF_UA - 1.0,
                            l.ub / REF_UB - 1.0,
                            l.uc / REF_UC - 1.0,
                        ]
                        .iter()
                        .fold(0.0f64, |m, e| m.max(e.abs()));
                        pts.push(ErrPoint {
                            basis: l.basis.clone(),
                            dofs: l.dofs as f64,
                            seconds: l.seconds,
                            error: err,
                        });
                    }
                }
            }
            md += "\nThe whole load path (every converged arc-length step) is in the JSON rows.\n";
            let json = serde_json::json!({"case": case, "command": opts.command,
                "reference": {"uA": REF_UA, "uB": REF_UB, "uC": REF_UC, "source": "Sze, Liu & Lo 2004, S4R 24x36 octant"},
                "runs": runs, "rows": rows});
            emit(
                case,
                opts,
                json,
                md,
                &pts,
                "max relative error at P_max vs Sze 2004",
            )
        }
        "hemisphere-hole" | "hemisphere-rect" | "hemisphere-tri" => {
            use hemisphere::*;
            let v = match case {
                "hemisphere-hole" => Variant::Hole,
                "hemisphere-rect" => Variant::Rect,
                _ => Variant::Tri,
            };
            let cfgs = configs(opts, &["dms"])?;
            let meshes: Vec<usize> = match &opts.meshes {
                Some(m) => m.iter().map(|s| parse_n(s)).collect::<Result<_>>()?,
                None => v.meshes()[..4].to_vec(),
            };
            let step = opts.step / P_MAX;
            let mut rows = Vec::new();
            let mut runs = Vec::new();
            for cfg in &cfgs {
                for (i, &n) in meshes.iter().enumerate() {
                    if skip_other(cfg, i) {
                        continue;
                    }
                    match run_mesh(cfg, v, n, step, &mut log) {
                        Ok((r, run)) => {
                            rows.extend(r);
                            runs.push(run);
                        }
                        Err(e) => {
                            log(&format!(
                                "{} {} failed: {e}",
                                cfg.basis.name(),
                                v.mesh_name(n)
                            ));
                            rows.push(failed_hemi_row(cfg, v, n, &e));
                            if cfg.basis != BasisKind::Dms {
                                break;
                            }
                        }
                    }
                }
            }
            let (table, s4r) = v.paper_table();
            let mut md = format!(
                "{case}: P = {P_MAX}, quarter model, P/2 per load point, vertical mode fixed at B. Radial: uA outward at the pulled point, uB inward at the pushed point (Sze 2004 with the hole: {SZE_UA} / {SZE_UB}). Totals |u| compare with the paper's table (S4R 100×100: {} / {}).\n\n| basis | mesh | DOFs | P | uA radial | uB radial | u_z(A) | \\|u(A)\\| | \\|u(B)\\| | paper u(A) | paper u(B) | s |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
                s4r.0, s4r.1
            );
            let mut pts = Vec::new();
            for run in &runs {
                if let Some(l) = rows
                    .iter()
                    .rfind(|r| r.basis == run.basis && r.mesh == run.mesh)
                {
                    let n: usize = run
                        .mesh
                        .split('x')
                        .next()
                        .and_then(|s| s.parse().ok())
                        .unwrap_or(0);
                    let paper = table.iter().find(|t| t.0 == n);
                    md += &format!(
                        "| {} | {} | {} | {:.1} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {} | {} | {:.1} |{}\n",
                        l.basis,
                        l.mesh,
                        l.dofs,
                        l.load,
                        l.ua,
                        l.ub,
                        l.ua_z,
                        l.ua_total,
                        l.ub_total,
                        fmt_opt(paper.map(|p| p.1), 4),
                        fmt_opt(paper.map(|p| p.2), 4),
                        l.seconds,
                        l.failure
                            .as_deref()
                            .map(|f| format!(" {f}"))
                            .unwrap_or_default()
                    );
                    if l.failure.is_none() {
                        let err = if v == Variant::Hole {
                            (l.ua / SZE_UA - 1.0).abs().max((l.ub / SZE_UB - 1.0).abs())
                        } else {
                            (l.ua_total / s4r.0 - 1.0)
                                .abs()
                                .max((l.ub_total / s4r.1 - 1.0).abs())
                        };
                        pts.push(ErrPoint {
                            basis: l.basis.clone(),
                            dofs: l.dofs as f64,
                            seconds: l.seconds,
                            error: err,
                        });
                    }
                }
            }
            md += "\nThe paper's RKDMS column: ";
            md += &table
                .iter()
                .map(|t| format!("{} {:.4}/{:.4}", v.mesh_name(t.0), t.1, t.2))
                .collect::<Vec<_>>()
                .join(", ");
            md += "\n";
            let what = if v == Variant::Hole {
                "max relative error of radial uA, uB vs Sze 2004"
            } else {
                "max relative error of |u(A)|, |u(B)| vs the paper's S4R 100x100"
            };
            let json = serde_json::json!({"case": case, "command": opts.command,
                "reference": {"sze_radial_uA": SZE_UA, "sze_radial_uB": SZE_UB, "paper_s4r_total": [s4r.0, s4r.1]},
                "runs": runs, "rows": rows});
            emit(case, opts, json, md, &pts, what)
        }
        other => Err(Error::Input(format!(
            "unknown paper case '{other}': plate-hole, clamped-plate, pull-out-cylinder, hemisphere-hole, hemisphere-rect, hemisphere-tri"
        ))),
    }
}

/// Shell cases: the non-default bases (RKDMS at the paper's configuration, C⁰ Bézier) run only
/// on the two coarsest meshes of the sequence, and stop at their first failure (recorded).
fn skip_other(cfg: &Config, mesh_index: usize) -> bool {
    cfg.basis != BasisKind::Dms && mesh_index >= 2
}

fn parse_n(s: &str) -> Result<usize> {
    let head = s.split('x').next().unwrap_or(s);
    head.parse::<usize>()
        .ok()
        .filter(|&n| n > 0)
        .ok_or_else(|| {
            Error::Input(format!(
                "mesh '{s}': expected a positive N (e.g. 16 or 16x16x2)"
            ))
        })
}

fn failed_cyl_row(cfg: &Config, ns: usize, ny: usize, e: &Error) -> pullout_cylinder::Row {
    pullout_cylinder::Row {
        basis: cfg.basis.name().into(),
        mesh: format!("{ns}x{ny}x2"),
        dofs: 0,
        load: f64::NAN,
        load_factor: f64::NAN,
        ua: f64::NAN,
        ub: f64::NAN,
        uc: f64::NAN,
        ua_magnitude: f64::NAN,
        ub_magnitude: f64::NAN,
        uc_magnitude: f64::NAN,
        seconds: 0.0,
        iterations: 0,
        failure: Some(e.to_string()),
    }
}

fn failed_hemi_row(cfg: &Config, v: hemisphere::Variant, n: usize, e: &Error) -> hemisphere::Row {
    hemisphere::Row {
        basis: cfg.basis.name().into(),
        mesh: v.mesh_name(n),
        dofs: 0,
        load: f64::NAN,
        ua: f64::NAN,
        ub: f64::NAN,
        ua_z: f64::NAN,
        ub_z: f64::NAN,
        ua_total: f64::NAN,
        ub_total: f64::NAN,
        seconds: 0.0,
        iterations: 0,
        failure: Some(e.to_string()),
    }
}
