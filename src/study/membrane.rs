//! The membrane-strain study (`rkdms study membrane`): every assumed membrane strain of
//! [`crate::shell::assumed`] (and `exact`) over mesh sequences of the paper's curved and
//! membrane-dominated cases, error against the reference, DOFs and wall time; tables, charts
//! and the variant the evidence favours.
//!
//! Error of a run: the largest relative error of the case's reference quantities at the final
//! load (hemisphere radial uA, uB against Sze; pull-out w_A, −u_B, −u_C against Sze; clamped
//! plate w/h at q̄ = 375 against S4R; roll-up position error / L against the exact half circle,
//! [`crate::cases::rollup`], one case per h/L). A run that stops records its message. The plate
//! with a hole is a plane-stress problem outside the shell and is not affected.

use crate::basis::knots::KnotParams;
use crate::cases::{clamped_plate, hemisphere, pullout_cylinder, rollup};
use crate::error::{Error, Result};
use crate::plot::{Chart, Scale, Series};
use crate::quadrature::Rule;
use crate::shell::MembraneLaw;
use crate::shell::assumed::MembraneStrain;
use crate::study::basis::{BasisKind, Config};
use serde::Serialize;
use std::path::Path;

/// What one study run covers.
#[derive(Clone, Debug)]
pub struct MembraneStudyOptions {
    pub variants: Vec<MembraneStrain>,
    pub hemisphere_meshes: Vec<usize>,
    pub pullout_meshes: Vec<(usize, usize)>,
    pub clamped_meshes: Vec<String>,
    /// Roll-up: elements along the strip, and the thickness ratios h / L (one case each).
    pub rollup_meshes: Vec<usize>,
    pub rollup_thickness: Vec<f64>,
    /// Quadrature of the hemisphere, the pull-out cylinder and the roll-up (the clamped plate
    /// takes the variant's library default, [`MembraneStrain::default_rule`]).
    pub rule: Rule,
}

impl MembraneStudyOptions {
    /// About 5 minutes on two cores.
    pub fn quick() -> Self {
        MembraneStudyOptions {
            variants: MembraneStrain::ALL.to_vec(),
            hemisphere_meshes: vec![8, 16],
            pullout_meshes: vec![(6, 4), (12, 8)],
            clamped_meshes: vec!["I".into(), "II".into()],
            rollup_meshes: vec![8, 16],
            rollup_thickness: vec![0.2, 0.05, 0.0125],
            rule: Rule::Cells { degree: 1 },
        }
    }
    /// The sequences of docs/study/membrane.md (about an hour).
    pub fn full() -> Self {
        MembraneStudyOptions {
            hemisphere_meshes: vec![8, 16, 32],
            pullout_meshes: vec![(6, 4), (12, 8), (24, 16)],
            clamped_meshes: vec!["I".into(), "II".into(), "III".into()],
            rollup_meshes: vec![8, 16, 32],
            ..Self::quick()
        }
    }
}

/// One run.
#[derive(Clone, Debug, Serialize)]
pub struct StudyRow {
    pub case: String,
    pub variant: String,
    pub mesh: String,
    pub dofs: usize,
    /// Largest relative error of the reference quantities (NaN when the run failed).
    pub error: f64,
    pub seconds: f64,
    pub failure: Option<String>,
}

fn cfg(rule: Rule, v: MembraneStrain) -> Config {
    Config {
        basis: BasisKind::Dms,
        offset: KnotParams::default().offset,
        quadrature: rule,
        membrane: v,
    }
}

/// Runs the grid; `log` receives progress lines.
pub fn run(o: &MembraneStudyOptions, log: &mut dyn FnMut(&str)) -> Result<Vec<StudyRow>> {
    let mut rows = Vec::new();
    for &v in &o.variants {
        let c = cfg(o.rule, v);
        for &n in &o.hemisphere_meshes {
            let r = hemisphere::run_mesh(
                &c,
                hemisphere::Variant::Hole,
                n,
                25.0 / hemisphere::P_MAX,
                &mut *log,
            );
            rows.push(match r {
                Ok((path, run)) => {
                    let last = path.last().cloned();
                    let (error, failure) = match &last {
                        Some(l) if l.failure.is_none() => (
                            (l.ua / hemisphere::SZE_UA - 1.0)
                                .abs()
                                .max((l.ub / hemisphere::SZE_UB - 1.0).abs()),
                            None,
                        ),
                        Some(l) => (f64::NAN, l.failure.clone()),
                        None => (f64::NAN, Some("no converged level".into())),
                    };
                    done("hemisphere-hole", v, &run, error, failure)
                }
                Err(e) => failed("hemisphere-hole", v, format!("{n}x{n}x2"), e),
            });
            log(&format!("{:?}", rows.last().unwrap()));
        }
        for &(ns, ny) in &o.pullout_meshes {
            let r = pullout_cylinder::run_mesh(&c, ns, ny, 0.1, &mut *log);
            rows.push(match r {
                Ok((path, run)) => {
                    let last = path.last().cloned();
                    let (error, failure) = match &last {
                        Some(l) if l.failure.is_none() && (l.load_factor - 1.0).abs() < 1e-9 => (
                            [
                                l.ua / pullout_cylinder::REF_UA,
                                l.ub / pullout_cylinder::REF_UB,
                                l.uc / pullout_cylinder::REF_UC,
                            ]
                            .iter()
                            .fold(0.0f64, |m, x| m.max((x - 1.0).abs())),
                            None,
                        ),
                        Some(l) => (
                            f64::NAN,
                            Some(l.failure.clone().unwrap_or_else(|| {
                                format!("stopped at P/P_max = {}", l.load_factor)
                            })),
                        ),
                        None => (f64::NAN, Some("no converged level".into())),
                    };
                    done("pull-out-cylinder", v, &run, error, failure)
                }
                Err(e) => failed("pull-out-cylinder", v, format!("{ns}x{ny}x2"), e),
            });
            log(&format!("{:?}", rows.last().unwrap()));
        }
        for m in &o.clamped_meshes {
            let r = clamped_plate::run_paper(
                clamped_plate::QBAR_FINAL,
                25.0,
                &KnotParams::default(),
                &v.default_rule(),
                Some(std::slice::from_ref(m)),
                true,
                MembraneLaw::SaintVenantKirchhoff,
                v,
                &mut *log,
            );
            rows.push(match r {
                Ok(path) => match path.last() {
                    Some(l) if (l.load - clamped_plate::QBAR_FINAL).abs() < 1e-9 => StudyRow {
                        case: "clamped-plate".into(),
                        variant: v.to_string(),
                        mesh: l.mesh.clone(),
                        dofs: l.dofs,
                        error: (l.w_over_h / clamped_plate::W_FINAL_REF - 1.0).abs(),
                        seconds: l.seconds,
                        failure: None,
                    },
                    _ => failed(
                        "clamped-plate",
                        v,
                        m.clone(),
                        Error::Input("did not reach q̄ = 375".into()),
                    ),
                },
                Err(e) => failed("clamped-plate", v, m.clone(), e),
            });
            log(&format!("{:?}", rows.last().unwrap()));
        }
        for &hl in &o.rollup_thickness {
            let case = rollup_case(hl);
            for &nx in &o.rollup_meshes {
                let t0 = std::time::Instant::now();
                let r = rollup::error(&c, nx, hl * rollup::L, 0.5);
                let seconds = t0.elapsed().as_secs_f64();
                let mesh = format!("{nx}x1x2");
                rows.push(match r {
                    Ok((dofs, res)) => StudyRow {
                        case: case.clone(),
                        variant: v.to_string(),
                        mesh,
                        dofs,
                        error: *res.as_ref().unwrap_or(&f64::NAN),
                        seconds,
                        failure: res.err(),
                    },
                    Err(e) => failed(&case, v, mesh, e),
                });
                log(&format!("{:?}", rows.last().unwrap()));
            }
        }
    }
    Ok(rows)
}

/// Case name of the roll-up at thickness ratio `hl`.
fn rollup_case(hl: f64) -> String {
    format!("roll-up h/L={hl}")
}

fn done(
    case: &str,
    v: MembraneStrain,
    run: &crate::cases::common::MeshRun,
    error: f64,
    failure: Option<String>,
) -> StudyRow {
    StudyRow {
        case: case.into(),
        variant: v.to_string(),
        mesh: run.mesh.clone(),
        dofs: run.dofs,
        error,
        seconds: run.seconds,
        failure,
    }
}

fn failed(case: &str, v: MembraneStrain, mesh: String, e: Error) -> StudyRow {
    StudyRow {
        case: case.into(),
        variant: v.to_string(),
        mesh,
        dofs: 0,
        error: f64::NAN,
        seconds: 0.0,
        failure: Some(e.to_string()),
    }
}

/// Error charged to a case on which a variant has a failed run: 100 %.
pub const FAILURE_ERROR: f64 = 1.0;

/// The variant with the smallest geometric mean, over the cases, of the error on each case's
/// finest mesh. A case where any run of the variant failed counts as [`FAILURE_ERROR`]: a
/// variant that fails somewhere can still win if it is far better everywhere else, and the
/// failure stays in the table. Variants that failed every case are not eligible; None if no
/// variant is.
pub fn choice(rows: &[StudyRow]) -> Option<String> {
    let mut variants: Vec<&str> = rows.iter().map(|r| r.variant.as_str()).collect();
    variants.dedup();
    let mut best: Option<(f64, &str)> = None;
    for v in variants {
        let mine: Vec<&StudyRow> = rows.iter().filter(|r| r.variant == v).collect();
        let bad = |r: &&StudyRow| r.failure.is_some() || !r.error.is_finite();
        let mut cases: Vec<&str> = mine.iter().map(|r| r.case.as_str()).collect();
        cases.dedup();
        let case_error = |c: &str| -> Option<f64> {
            let of_case: Vec<&&StudyRow> = mine.iter().filter(|r| r.case == c).collect();
            if of_case.iter().any(|r| bad(r)) {
                return None;
            }
            of_case.iter().max_by_key(|r| r.dofs).map(|r| r.error)
        };
        if cases.iter().all(|c| case_error(c).is_none()) {
            continue;
        }
        let logs: Vec<f64> = cases
            .iter()
            .map(|c| case_error(c).unwrap_or(FAILURE_ERROR).max(1e-12).ln())
            .collect();
        let g = (logs.iter().sum::<f64>() / logs.len().max(1) as f64).exp();
        if best.is_none_or(|(b, _)| g < b) {
            best = Some((g, v));
        }
    }
    best.map(|(_, v)| v.to_string())
}

/// membrane.json, membrane.md and two charts per case (error against DOFs and against wall
/// time, one series per variant) into `dir`.
pub fn write(rows: &[StudyRow], command: &str, dir: &Path) -> Result<()> {
    let io = |e: std::io::Error| Error::Io {
        path: dir.display().to_string(),
        msg: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let chosen = choice(rows);
    let json = serde_json::json!({"command": command, "choice": chosen, "rows": rows});
    std::fs::write(
        dir.join("membrane.json"),
        serde_json::to_string_pretty(&json).expect("rows serialize"),
    )
    .map_err(io)?;
    let mut md = format!(
        "Membrane-strain study (`{command}`). Error: largest relative error of the case's reference quantities at the final load.\n\n| case | variant | mesh | DOFs | error | wall s |\n|---|---|---|---|---|---|\n"
    );
    for r in rows {
        md += &format!(
            "| {} | {} | {} | {} | {} | {:.1} |\n",
            r.case,
            r.variant,
            r.mesh,
            r.dofs,
            match &r.failure {
                Some(f) => format!("failed: {}", f.replace('|', "/")),
                None => format!("{:.3} %", 100.0 * r.error),
            },
            r.seconds
        );
    }
    md += &format!(
        "\nChoice (smallest geometric mean of the finest-mesh errors, a case with a failed run charged 100 %): **{}**.\n",
        chosen.as_deref().unwrap_or("none")
    );
    std::fs::write(dir.join("membrane.md"), md).map_err(io)?;
    let mut cases: Vec<&str> = rows.iter().map(|r| r.case.as_str()).collect();
    cases.sort();
    cases.dedup();
    for case in cases {
        for (suffix, xlabel) in [("dofs", "DOFs"), ("time", "wall time (s)")] {
            let mut chart = Chart::new(
                format!("{case}: max relative error"),
                xlabel,
                "max relative error",
                Scale::Log10,
                Scale::Log10,
            );
            let mut variants: Vec<&str> = rows.iter().map(|r| r.variant.as_str()).collect();
            variants.dedup();
            for v in variants {
                let s: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| r.case == case && r.variant == v && r.error.is_finite())
                    .map(|r| {
                        (
                            if suffix == "dofs" {
                                r.dofs as f64
                            } else {
                                r.seconds
                            },
                            r.error.max(1e-12),
                        )
                    })
                    .collect();
                if !s.is_empty() {
                    chart.series.push(Series::new(v, s));
                }
            }
            if !chart.series.is_empty() {
                // Case names may hold '/' (h/L) or spaces: not in file names.
                let stem: String = case
                    .chars()
                    .map(|c| {
                        if c.is_ascii_alphanumeric() || "-.".contains(c) {
                            c
                        } else {
                            '_'
                        }
                    })
                    .collect();
                chart.write(&dir.join(format!("membrane-{stem}-{suffix}")))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(case: &str, v: &str, dofs: usize, error: f64, failed: bool) -> StudyRow {
        StudyRow {
            case: case.into(),
            variant: v.into(),
            mesh: String::new(),
            dofs,
            error: if failed { f64::NAN } else { error },
            seconds: 1.0,
            failure: failed.then(|| "stopped".into()),
        }
    }

    #[test]
    fn choice_takes_the_finest_meshes_geometric_mean_and_charges_failures() {
        let rows = vec![
            row("a", "exact", 10, 0.5, false),
            row("a", "exact", 40, 0.2, false),
            row("b", "exact", 40, 0.01, false),
            row("a", "regge1", 10, 0.9, false),
            row("a", "regge1", 40, 0.05, false),
            row("b", "regge1", 40, 0.02, false),
            // Best on "a", but its run on "b" failed: charged 100 % there, sqrt(0.002) = 0.045.
            row("a", "l2-p0", 40, 0.002, false),
            row("b", "l2-p0", 40, 0.0, true),
        ];
        // exact: sqrt(0.2 · 0.01) = 0.045; regge1: sqrt(0.05 · 0.02) = 0.032.
        assert_eq!(choice(&rows).as_deref(), Some("regge1"));
        assert_eq!(choice(&rows[..3]).as_deref(), Some("exact"));
        // Far better elsewhere wins despite the failure: sqrt(1e-6 · 1) = 0.001.
        let mut more = rows.clone();
        more.push(row("a", "x", 40, 1e-6, false));
        more.push(row("b", "x", 40, 0.0, true));
        assert_eq!(choice(&more).as_deref(), Some("x"));
        // A failure on a coarse mesh charges the whole case.
        more.push(row("a", "y", 10, 0.0, true));
        more.push(row("a", "y", 40, 1e-9, false));
        more.push(row("b", "y", 40, 0.5, false));
        assert_eq!(choice(&more).as_deref(), Some("x"));
        // Every case failed: not eligible.
        assert_eq!(choice(&rows[7..]), None);
    }
}
