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
    /// Studies that choose defaults from measurements.
    Study {
        #[command(subcommand)]
        what: Study,
    },
    /// Benchmarks that print times and ratios.
    Bench {
        #[command(subcommand)]
        what: Bench,
    },
}

#[derive(Subcommand)]
enum Bench {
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
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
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
