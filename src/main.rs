//! The `rkdms` command line.
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "rkdms",
    version,
    about = "Kirchhoff-Love shells on DMS / RKDMS splines"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene file (static or dynamic); writes CSV, a VTK series and plots to --out.
    Run {
        /// The scene (JSON); relative paths inside it are resolved against its directory.
        scene: PathBuf,
        /// Output directory (default: out/<scene file stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print one JSON summary object on stdout (progress goes to stderr).
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Studies that choose defaults from measurements.
    Study {
        #[command(subcommand)]
        what: Study,
    },
    /// The paper's benchmark cases with the reference values beside ours.
    Paper {
        /// Case: plate-hole, clamped-plate, pull-out-cylinder, hemisphere-hole, hemisphere-rect,
        /// hemisphere-tri.
        case: String,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Load step in the case's load unit (q̄ for the clamped plate).
        #[arg(long, default_value_t = 25.0)]
        step: f64,
        /// Quadrature rule (default: the study's choice).
        #[arg(long)]
        quadrature: Option<String>,
        /// Knot offset ρ (default: the study's choice).
        #[arg(long)]
        offset: Option<f64>,
        /// Only these meshes (comma-separated, e.g. I,II).
        #[arg(long)]
        meshes: Option<String>,
        /// Pressure follows the deformed normal (default: dead load).
        #[arg(long)]
        follower: bool,
        /// Final load (default: the paper's, q̄ = 375 for the clamped plate).
        #[arg(long)]
        final_load: Option<f64>,
        /// Bases (comma-separated: rkdms,bezier,dms; default all for plate-hole, dms otherwise).
        #[arg(long)]
        bases: Option<String>,
        /// Write <case>.json, <case>.md and error charts into this directory (e.g. docs/paper).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Pull-out cylinder: maximum arc length per step (displacement units per √DOF).
        #[arg(long, default_value_t = 0.1)]
        arc: f64,
    },
    /// Benchmarks that print times and ratios.
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
}

#[derive(Subcommand)]
enum Bench {
    /// Shell cases: time per Newton iteration (assembly / factorization / solve), peak memory,
    /// scaling with DOFs over the mesh sequence.
    Shell {
        /// Add one finer mesh per case.
        #[arg(long)]
        large: bool,
        /// Print one JSON array on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Cost of basis evaluation per quadrature point and per element.
    Basis {
        /// Mesh size n of the n × n × 2 unit square.
        #[arg(long, default_value_t = 16)]
        n: usize,
        /// Repetitions (the best time is reported).
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Print one JSON array on stdout.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum Study {
    /// Compare RKDMS, plain DMS and Bézier over knot offsets and quadrature rules.
    Basis {
        /// Print one JSON object on stdout (progress goes to stderr).
        #[arg(long)]
        json: bool,
        /// A small grid (seconds instead of minutes).
        #[arg(long)]
        quick: bool,
        /// Output directory for basis.json, basis.md and the charts.
        #[arg(long, default_value = "out/study")]
        out: PathBuf,
        /// Redraw the tables and charts from a saved basis.json instead of running the study.
        #[arg(long)]
        from: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            scene,
            out,
            json,
            quiet,
        } => run_scene(&scene, out, json, quiet),
        Command::Study {
            what:
                Study::Basis {
                    json,
                    quick,
                    out,
                    from,
                },
        } => study_basis(json, quick, &out, from),
        Command::Bench {
            what: Bench::Basis { n, reps, json },
        } => bench_basis(n, reps, json),
        Command::Bench {
            what: Bench::Shell { large, json },
        } => bench_shell(large, json),
        Command::Paper {
            case,
            json,
            step,
            quadrature,
            offset,
            meshes,
            follower,
            final_load,
            bases,
            out,
            arc,
        } => {
            if case == "clamped-plate" {
                paper(
                    &case, json, step, quadrature, offset, meshes, follower, final_load,
                )
            } else {
                paper_shell_case(
                    &case, json, step, quadrature, offset, meshes, bases, out, arc,
                )
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_scene(
    path: &std::path::Path,
    out: Option<PathBuf>,
    json: bool,
    quiet: bool,
) -> rkdms::Result<()> {
    let scene = rkdms::scene::load(path)?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let opts = rkdms::scene::RunOptions {
        out: out.unwrap_or_else(|| PathBuf::from("out").join(stem)),
        base: path.parent().map(|p| p.to_path_buf()).unwrap_or_default(),
        progress: !quiet && !json,
    };
    let summary = rkdms::scene::run(&scene, &opts)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&summary).map_err(|e| rkdms::Error::Input(e.to_string()))?
        );
    } else {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary)
                .map_err(|e| rkdms::Error::Input(e.to_string()))?
        );
    }
    Ok(())
}

fn study_basis(
    json: bool,
    quick: bool,
    out: &std::path::Path,
    from: Option<PathBuf>,
) -> rkdms::Result<()> {
    use rkdms::study::basis::{StudyOptions, StudyReport, run, write_charts, write_report};
    let mut report: StudyReport = match from {
        Some(path) => {
            let text = std::fs::read_to_string(&path).map_err(|e| rkdms::Error::Io {
                path: path.display().to_string(),
                msg: e.to_string(),
            })?;
            serde_json::from_str(&text).map_err(|e| rkdms::Error::Io {
                path: path.display().to_string(),
                msg: format!("line {}, column {}: {e}", e.line(), e.column()),
            })?
        }
        None => {
            let opts = if quick {
                StudyOptions::quick()
            } else {
                StudyOptions::full()
            };
            run(&opts, &mut |line| eprintln!("{line}"))
        }
    };
    // The default is re-derived from the evidence, also for a saved report.
    report.default = rkdms::study::basis::choose_default(&report.rows, &report.properties);
    rkdms::study::basis::attach_properties(&mut report);
    write_report(&report, out)?;
    match write_charts(&report, out) {
        Ok(files) => eprintln!("{} charts written", files.len()),
        Err(e) => eprintln!("warning: charts not written: {e}"),
    }
    if json {
        println!(
            "{}",
            serde_json::to_string(&report).expect("report serializes")
        );
    } else {
        println!("{}", rkdms::study::basis::markdown(&report));
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn bench_basis(n: usize, reps: usize, json: bool) -> rkdms::Result<()> {
    if n == 0 || reps == 0 {
        return Err(rkdms::Error::Input(format!(
            "--n ({n}) and --reps ({reps}) must be positive"
        )));
    }
    let rows = rkdms::study::bench::run(n, reps, &mut |line| {
        if json {
            eprintln!("{line}")
        } else {
            println!("{line}")
        }
    })?;
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)] // one argument per CLI option
fn paper(
    case: &str,
    json: bool,
    step: f64,
    quadrature: Option<String>,
    offset: Option<f64>,
    meshes: Option<String>,
    follower: bool,
    final_load: Option<f64>,
) -> rkdms::Result<()> {
    let rule: rkdms::quadrature::Rule = match quadrature {
        Some(q) => q.parse()?,
        None => Default::default(),
    };
    let knots = rkdms::basis::knots::KnotParams {
        offset: offset.unwrap_or(rkdms::basis::knots::KnotParams::default().offset),
        ..Default::default()
    };
    let meshes: Option<Vec<String>> =
        meshes.map(|m| m.split(',').map(|s| s.trim().to_string()).collect());
    if !(step.is_finite() && step > 0.0) {
        return Err(rkdms::Error::Input(format!(
            "--step must be positive, got {step}"
        )));
    }
    match case {
        "clamped-plate" => {
            use rkdms::cases::clamped_plate::*;
            let rows = run_paper(
                final_load.unwrap_or(QBAR_FINAL),
                step,
                &knots,
                &rule,
                meshes.as_deref(),
                follower,
                &mut |l| eprintln!("{l}"),
            )?;
            if json {
                println!(
                    "{}",
                    serde_json::json!({ "case": case, "reference_final_w_over_h": W_FINAL_REF, "rows": rows })
                );
            } else {
                println!(
                    "| mesh | DOFs | q̄ | w/h (ours) | linear w/h | Newton its |\n|---|---|---|---|---|---|"
                );
                for r in &rows {
                    println!(
                        "| {} | {} | {} | {:.4} | {:.4} | {} |",
                        r.mesh, r.dofs, r.load, r.w_over_h, r.linear_w_over_h, r.newton_iterations
                    );
                }
                println!(
                    "reference at q̄ = {QBAR_FINAL}: w/h = {W_FINAL_REF} (ABAQUS 1600 S4R, paper Fig. 18)"
                );
            }
            Ok(())
        }
        other => Err(rkdms::Error::Input(format!(
            "unknown paper case '{other}': implemented: clamped-plate (plate-hole, pull-out-cylinder, hemisphere-hole, hemisphere-rect, hemisphere-tri follow)"
        ))),
    }
}

fn bench_shell(large: bool, json: bool) -> rkdms::Result<()> {
    let rows = rkdms::study::bench_shell::run(large, &mut |line| {
        if json {
            eprintln!("{line}")
        } else {
            println!("{line}")
        }
    })?;
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)] // one argument per CLI option
fn paper_shell_case(
    case: &str,
    json: bool,
    step: f64,
    quadrature: Option<String>,
    offset: Option<f64>,
    meshes: Option<String>,
    bases: Option<String>,
    out: Option<PathBuf>,
    arc: f64,
) -> rkdms::Result<()> {
    let split = |s: String| -> Vec<String> { s.split(',').map(|x| x.trim().to_string()).collect() };
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if !positive(step) || !positive(arc) {
        return Err(rkdms::Error::Input(format!(
            "--step ({step}) and --arc ({arc}) must be positive"
        )));
    }
    let opts = rkdms::cases::table::PaperOptions {
        json,
        step,
        quadrature: quadrature.map(|q| q.parse()).transpose()?,
        offset,
        meshes: meshes.map(split),
        bases: bases.map(split),
        out,
        arc,
        command: std::iter::once("rkdms".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
    };
    rkdms::cases::table::paper(case, &opts)
}
