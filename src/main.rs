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
        /// Continue a static run from its saved state (OUT/state.json of an earlier run).
        #[arg(long)]
        resume: Option<PathBuf>,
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
        /// Quadrature rule (default: proj1-deg2 with an assumed membrane strain, the basis
        /// study's cells-deg2 with exact and for the plate with a hole).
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
        /// Clamped plate: membrane law, svk (the paper's), hencky (logarithmic strain) or biot.
        #[arg(long, default_value = "svk")]
        membrane_law: String,
        /// Membrane strain: exact, regge1, l2-p1, l2-p0 or regge1-stab (assumed strains against
        /// locking; default: the membrane study's choice, regge1-stab).
        #[arg(long)]
        membrane_strain: Option<String>,
    },
    /// Write the co-simulation FMU (.fmu) from the release cdylib: FMI 2.0 by default, FMI 3.0
    /// with --fmi 3 (one FMU per call; the library inside exports both APIs).
    Fmu {
        /// FMI version of the FMU: 2 (default) or 3.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
        fmi: u8,
        /// Output file (default: target/fmu/rkdms.fmu for FMI 2.0, target/fmu/rkdms_fmi3.fmu
        /// for FMI 3.0).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The cdylib to package (default: librkdms.so beside this executable).
        #[arg(long)]
        library: Option<PathBuf>,
        /// Repository root holding fmu/ and resources/ (default: the current directory).
        #[arg(long, default_value = ".")]
        root: PathBuf,
        /// Ship the library with its debug information (default: stripped, about 5 MB).
        #[arg(long)]
        keep_debug: bool,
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
        /// Quadrature rule of the default basis (paper, cells-deg1, cells-deg2, gauss-deg6, ...;
        /// default: the study's choice).
        #[arg(long)]
        quadrature: Option<String>,
        /// Membrane strain: exact, regge1, l2-p1, l2-p0, regge1-stab.
        #[arg(long, default_value = "exact")]
        membrane_strain: String,
        /// Print one JSON array on stdout.
        #[arg(long)]
        json: bool,
        /// Set-up table: n × n × 2 meshes of --scene (comma-separated).
        #[arg(long, default_value = "16,32,64")]
        meshes: String,
        /// Static scene with a rectangle mesh for the set-up table.
        #[arg(long, default_value = "scenes/pullout_cylinder.json")]
        scene: PathBuf,
        /// Which tables: all, setup (peak memory and set-up time per mesh) or iterations
        /// (time per Newton iteration on the paper's cases).
        #[arg(long, default_value = "all")]
        only: String,
        /// Internal: measure one mesh of the set-up table in this process and print its row.
        #[arg(long, hide = true)]
        child_setup: Option<usize>,
    },
    /// Overhead of fmi2DoStep + fmi2GetReal over direct calls of the model behind the FMU.
    Fmu {
        /// Communication step (s).
        #[arg(long, default_value_t = 0.01)]
        h: f64,
        /// Number of communication steps.
        #[arg(long, default_value_t = 50)]
        steps: usize,
        /// Repetitions (the best time is reported).
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Scene behind the FMU (default: the shell double pendulum).
        #[arg(long, default_value = "scenes/double_pendulum.json")]
        scene: PathBuf,
    },
    /// Double pendulum: real-time factor, time per step by stage, Newton iterations, memory.
    Dynamics {
        /// The dynamic scene.
        #[arg(long, default_value = "scenes/double_pendulum.json")]
        scene: PathBuf,
        /// Mesh levels n (n×n×6 per shell), comma separated.
        #[arg(long, value_delimiter = ',', default_value = "2,4")]
        meshes: Vec<usize>,
        /// Simulated time per mesh (s).
        #[arg(long, default_value_t = 0.1)]
        t_end: f64,
        /// Time step (s).
        #[arg(long, default_value_t = 0.002)]
        step: f64,
        /// Jacobian policy: every-iteration, every-step or reuse:K.
        #[arg(long)]
        policy: Option<String>,
        /// Newton rtol / atol overrides.
        #[arg(long)]
        rtol: Option<f64>,
        #[arg(long)]
        atol: Option<f64>,
        /// Also run the null-space elimination of the joints (no multipliers) for comparison.
        #[arg(long)]
        eliminated: bool,
        /// Print one JSON array on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Shell residual and tangent assembly: nanoseconds per quadrature point, one thread and
    /// all, on the pull-out cylinder 24×16×2 and the hemisphere 16×16×2.
    Points {
        /// Quadrature rules, comma separated.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "paper,cells-centroid,cells-deg1"
        )]
        quadrature: Vec<String>,
        /// Membrane strains, comma separated (exact, regge1, l2-p1, l2-p0, regge1-stab).
        #[arg(long, value_delimiter = ',', default_value = "exact,regge1")]
        membrane_strain: Vec<String>,
        /// Threads of the second measurement (the first is one thread).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Timed calls per figure (the best is reported).
        #[arg(long, default_value_t = 3)]
        reps: usize,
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
    /// Issue 16: cost against achieved error of the automatic fidelity choices beside the fixed
    /// ones (rigid, n = 2, 4, 8) on the default, stiff (E x 1e4) and soft (E / 10) pendulum.
    Fidelity {
        #[arg(long, default_value = "scenes/double_pendulum.json")]
        scene: PathBuf,
        /// Output directory (fidelity_study.json, fidelity_study.md, fidelity_study.cost_error.png/svg).
        #[arg(long, default_value = "docs/study")]
        out: PathBuf,
        /// The default pendulum over 0.1 s only (under a minute).
        #[arg(long)]
        quick: bool,
    },
    /// Double pendulum: mesh convergence, energy order, work-precision, stability map.
    Dynamics {
        #[arg(long, default_value = "scenes/double_pendulum.json")]
        scene: PathBuf,
        /// Output directory (dynamics.json, dynamics.md, charts).
        #[arg(long, default_value = "docs/study")]
        out: PathBuf,
        /// A small grid (about a minute).
        #[arg(long)]
        quick: bool,
        /// Simulated time per run (s).
        #[arg(long)]
        t_end: Option<f64>,
        /// Run only these sections (comma-separated: grid, energy, stability, stiff, spectrum, mass, steps);
        /// the others are kept from an existing dynamics.json in the output directory
        /// (`--only redraw` runs nothing and rewrites the tables and charts from it).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
    /// Assumed membrane strains (exact, regge1, l2-p1, l2-p0, regge1-stab) over the hemisphere with a hole, the
    /// pull-out cylinder and the clamped plate: errors, DOFs, wall time, charts, the choice.
    Membrane {
        /// Output directory (membrane.json, membrane.md, charts).
        #[arg(long, default_value = "docs/study/membrane")]
        out: PathBuf,
        /// The coarse grid (about 5 minutes) instead of the full one (about an hour).
        #[arg(long)]
        quick: bool,
        /// Only these variants (comma-separated).
        #[arg(long, value_delimiter = ',')]
        variants: Vec<String>,
        /// Quadrature of the hemisphere and the pull-out cylinder (default cells-deg1).
        #[arg(long)]
        quadrature: Option<String>,
        /// Print the rows as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Newton and step-control settings of the static solver (contraction test, growth, easy
    /// iterations, initial step) over the paper's cases and smooth load paths: factorizations,
    /// iterations and wall time against the answer, and the default the rule chooses (issue 14).
    StaticSteps {
        /// Coarser meshes of the paper's cases (a few minutes).
        #[arg(long)]
        quick: bool,
        /// Print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
        /// Output directory (static_steps.json, static_steps.md).
        #[arg(long, default_value = "docs/study")]
        out: PathBuf,
        /// The directory the scene paths are relative to (the repository).
        #[arg(long, default_value = ".")]
        root: PathBuf,
        /// Threads per run (1: the measurements of docs/study/static_steps.md).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Redo the analysis and the tables from a saved static_steps.json instead of running.
        #[arg(long)]
        from: Option<PathBuf>,
        /// With --from: run these problems again (comma-separated names) and replace their runs.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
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
            resume,
        } => match run_scene(&scene, out, json, quiet, resume) {
            // A dynamic run that stops early has printed its summary (and written the series up
            // to there); it still fails, so that scripts and sweeps see it.
            Ok(Some(stopped)) => {
                eprintln!("error: the run stopped early: {stopped}");
                return ExitCode::FAILURE;
            }
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        },
        Command::Study {
            what: Study::Fidelity { scene, out, quick },
        } => study_fidelity(&scene, &out, quick),
        Command::Study {
            what:
                Study::Dynamics {
                    scene,
                    out,
                    quick,
                    t_end,
                    only,
                },
        } => study_dynamics(&scene, &out, quick, t_end, only),
        Command::Study {
            what:
                Study::Membrane {
                    out,
                    quick,
                    variants,
                    quadrature,
                    json,
                },
        } => study_membrane(&out, quick, &variants, quadrature.as_deref(), json),
        Command::Study {
            what:
                Study::StaticSteps {
                    quick,
                    json,
                    out,
                    root,
                    threads,
                    from,
                    only,
                },
        } => study_static_steps(quick, json, &out, &root, threads, from, &only),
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
            what:
                Bench::Points {
                    quadrature,
                    membrane_strain,
                    threads,
                    reps,
                    json,
                },
        } => bench_points(&quadrature, &membrane_strain, threads, reps, json),
        Command::Bench {
            what:
                Bench::Shell {
                    large,
                    quadrature,
                    membrane_strain,
                    json,
                    meshes,
                    scene,
                    only,
                    child_setup,
                },
        } => match child_setup {
            Some(n) => bench_shell_child(&scene, n, quadrature.as_deref()),
            None => bench_shell(
                large,
                &quadrature,
                &membrane_strain,
                json,
                &meshes,
                &scene,
                &only,
            ),
        },
        Command::Bench {
            what:
                Bench::Fmu {
                    h,
                    steps,
                    reps,
                    scene,
                },
        } => bench_fmu(h, steps, reps, &scene),
        Command::Fmu {
            fmi,
            out,
            library,
            root,
            keep_debug,
        } => write_fmu(fmi, out, library, &root, keep_debug),
        Command::Bench {
            what:
                Bench::Dynamics {
                    scene,
                    meshes,
                    t_end,
                    step,
                    policy,
                    rtol,
                    atol,
                    eliminated,
                    json,
                },
        } => bench_dynamics(
            &scene, meshes, t_end, step, policy, rtol, atol, eliminated, json,
        ),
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
            membrane_law,
            membrane_strain,
        } => {
            let membrane: rkdms::shell::assumed::MembraneStrain = match membrane_strain
                .map(|m| m.parse())
                .unwrap_or(Ok(Default::default()))
            {
                Ok(m) => m,
                Err(e) => {
                    eprintln!("error: --membrane-strain: {e}");
                    return ExitCode::FAILURE;
                }
            };
            if case == "clamped-plate" {
                membrane_law.parse().and_then(|law| {
                    paper(
                        &case, json, step, quadrature, offset, meshes, follower, final_load, out,
                        law, membrane,
                    )
                })
            } else if membrane_law != "svk" {
                Err(rkdms::Error::Input(format!(
                    "--membrane-law {membrane_law}: only the clamped-plate case takes another membrane law"
                )))
            } else {
                paper_shell_case(
                    &case, json, step, quadrature, offset, meshes, bases, out, arc, membrane,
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

fn study_static_steps(
    quick: bool,
    json: bool,
    out: &std::path::Path,
    root: &std::path::Path,
    threads: usize,
    from: Option<PathBuf>,
    only: &[String],
) -> rkdms::Result<()> {
    use rkdms::study::static_steps as st;
    let rep = match &from {
        Some(p) if !only.is_empty() => {
            st::rerun(root, st::read(p)?, only, &mut |m| eprintln!("{m}"))?
        }
        Some(p) => st::reanalyse(st::read(p)?),
        None if !only.is_empty() => {
            return Err(rkdms::Error::Input("--only needs --from".into()));
        }
        None => st::run(root, quick, threads.max(1), &mut |m| eprintln!("{m}"))?,
    };
    let command = format!(
        "rkdms study static-steps{}",
        if rep.quick { " --quick" } else { "" }
    );
    let (jp, mp) = st::write(&rep, out, &command)?;
    match &rep.choice {
        Some(c) => eprintln!(
            "chosen: {} (worst ratio {:.3}, paper cases {:.3}, {} factorizations); wrote {} and {}",
            c.setting.label(),
            c.worst_ratio,
            c.worst_ratio_paper,
            c.total_factorizations,
            jp.display(),
            mp.display()
        ),
        None => eprintln!(
            "no setting is valid on every problem; wrote {} and {}",
            jp.display(),
            mp.display()
        ),
    }
    if json {
        println!(
            "{}",
            serde_json::to_string(&rep).map_err(|e| rkdms::Error::Input(e.to_string()))?
        );
    }
    Ok(())
}

fn run_scene(
    path: &std::path::Path,
    out: Option<PathBuf>,
    json: bool,
    quiet: bool,
    resume: Option<PathBuf>,
) -> rkdms::Result<Option<String>> {
    let scene = rkdms::scene::load(path)?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let opts = rkdms::scene::RunOptions {
        out: out.unwrap_or_else(|| PathBuf::from("out").join(stem)),
        base: path.parent().map(|p| p.to_path_buf()).unwrap_or_default(),
        progress: !quiet && !json,
        resume,
    };
    let summary = rkdms::runner::run(&scene, &opts)?;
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
    Ok(summary
        .get("failure")
        .and_then(|f| f.as_str())
        .map(|f| {
            let t = summary.get("t_end").and_then(|t| t.as_f64()).unwrap_or(0.0);
            format!(
                "{f} (last converged t = {t}; the summary above and the series in {} hold the run up to there)",
                opts.out.display()
            )
        }))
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
    out: Option<PathBuf>,
    law: rkdms::shell::MembraneLaw,
    membrane: rkdms::shell::assumed::MembraneStrain,
) -> rkdms::Result<()> {
    let rule: rkdms::quadrature::Rule = match quadrature {
        Some(q) => q.parse()?,
        None => membrane.default_rule(),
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
                law,
                membrane,
                &mut |l| eprintln!("{l}"),
            )?;
            let command = command_line();
            let load = if follower { "follower" } else { "dead" };
            let data = serde_json::json!({
                "case": case, "command": command, "pressure": load, "quadrature": rule.to_string(),
                "membrane_law": law.to_string(), "membrane_strain": membrane.to_string(),
                "reference_final_w_over_h": W_FINAL_REF, "rows": rows,
            });
            let mut md = format!(
                "clamped-plate: quarter plate, {load} pressure, quadrature {rule}, membrane law {law}, membrane strain {membrane}; w/h at the centre against q̄.\n\n| mesh | DOFs | q̄ | w/h (ours) | linear w/h | Newton its |\n|---|---|---|---|---|---|\n"
            );
            for r in &rows {
                md.push_str(&format!(
                    "| {} | {} | {} | {:.4} | {:.4} | {} |\n",
                    r.mesh, r.dofs, r.load, r.w_over_h, r.linear_w_over_h, r.newton_iterations
                ));
            }
            md.push_str(&format!(
                "\nreference at q̄ = {QBAR_FINAL}: w/h = {W_FINAL_REF} (ABAQUS 1600 S4R, paper Fig. 18)\n"
            ));
            if let Some(dir) = &out {
                let io = |e: std::io::Error| {
                    rkdms::Error::Input(format!("writing into {}: {e}", dir.display()))
                };
                std::fs::create_dir_all(dir).map_err(io)?;
                std::fs::write(
                    dir.join("clamped-plate.md"),
                    format!("{md}\nProduced by `{command}`.\n"),
                )
                .map_err(io)?;
                std::fs::write(
                    dir.join("clamped-plate.json"),
                    serde_json::to_string_pretty(&data).expect("rows serialize"),
                )
                .map_err(io)?;
            }
            if json {
                println!("{data}");
            } else {
                print!("{md}");
            }
            Ok(())
        }
        other => Err(rkdms::Error::Input(format!(
            "unknown paper case '{other}': implemented: clamped-plate (plate-hole, pull-out-cylinder, hemisphere-hole, hemisphere-rect, hemisphere-tri follow)"
        ))),
    }
}

/// This invocation as `rkdms ARGS…`, recorded in result files so that they can be reproduced.
fn command_line() -> String {
    std::iter::once("rkdms".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

fn bench_points(
    quadratures: &[String],
    membranes: &[String],
    threads: usize,
    reps: usize,
    json: bool,
) -> rkdms::Result<()> {
    use rkdms::study::bench_points::{header, run};
    let membranes = membranes
        .iter()
        .map(|m| m.parse())
        .collect::<rkdms::Result<Vec<_>>>()?;
    let mut say = |line: &str| {
        if json {
            eprintln!("{line}")
        } else {
            println!("{line}")
        }
    };
    say(&header());
    let rows = run(quadratures, &membranes, threads, reps, &mut say)?;
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    }
    Ok(())
}

/// Parses "16,32,64" (each a positive cell count).
fn parse_meshes(s: &str) -> rkdms::Result<Vec<usize>> {
    s.split(',')
        .map(|t| match t.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(rkdms::Error::Input(format!(
                "--meshes: '{t}' is not a positive cell count (e.g. 16,32,64)"
            ))),
        })
        .collect()
}

fn bench_shell_child(
    scene: &std::path::Path,
    n: usize,
    quadrature: Option<&str>,
) -> rkdms::Result<()> {
    let row = rkdms::study::bench_shell::setup_row(scene, n, quadrature)?;
    println!("{}", serde_json::to_string(&row).expect("row serializes"));
    Ok(())
}

fn bench_shell(
    large: bool,
    quadrature: &Option<String>,
    membrane: &str,
    json: bool,
    meshes: &str,
    scene: &std::path::Path,
    only: &str,
) -> rkdms::Result<()> {
    let (setup, iterations) = match only {
        "all" => (true, true),
        "setup" => (true, false),
        "iterations" => (false, true),
        o => {
            return Err(rkdms::Error::Input(format!(
                "--only: '{o}' is not all, setup or iterations"
            )));
        }
    };
    let meshes = parse_meshes(meshes)?;
    let membrane = membrane.parse()?;
    let mut progress = |line: &str| {
        if json {
            eprintln!("{line}")
        } else {
            println!("{line}")
        }
    };
    let mut out = serde_json::Map::new();
    if setup {
        let exe = std::env::current_exe().map_err(|e| {
            rkdms::Error::Input(format!("bench shell: cannot find this executable: {e}"))
        })?;
        let (rows, growth) = rkdms::study::bench_shell::setup_rows(
            &exe,
            scene,
            &meshes,
            quadrature.as_deref(),
            &mut progress,
        )?;
        out.insert(
            "setup".into(),
            serde_json::json!({"rows": rows, "growth": growth}),
        );
    }
    if iterations {
        let quadrature = match quadrature {
            Some(q) => q.clone(),
            None => rkdms::quadrature::Rule::default().to_string(),
        };
        let rows = rkdms::study::bench_shell::run(large, &quadrature, membrane, &mut progress)?;
        out.insert("iterations".into(), serde_json::json!(rows));
    }
    if json {
        println!("{}", serde_json::Value::Object(out));
    }
    Ok(())
}

fn write_fmu(
    fmi: u8,
    out: Option<PathBuf>,
    library: Option<PathBuf>,
    root: &std::path::Path,
    keep_debug: bool,
) -> rkdms::Result<()> {
    use rkdms::fmi::package::{PackageInputs, write_fmu};
    let mut inputs = PackageInputs::from_repo(root);
    inputs.keep_debug = keep_debug;
    inputs.fmi_version = fmi;
    inputs.library = match library {
        Some(l) => l,
        None => std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|d| d.join("librkdms.so")))
            .unwrap_or(inputs.library),
    };
    let out = out.unwrap_or_else(|| {
        root.join(if fmi == 3 {
            "target/fmu/rkdms_fmi3.fmu"
        } else {
            "target/fmu/rkdms.fmu"
        })
    });
    let entries = write_fmu(&inputs, &out)?;
    println!(
        "wrote {} ({} from {})",
        out.display(),
        entries.join(", "),
        inputs.library.display()
    );
    Ok(())
}

fn bench_fmu(h: f64, steps: usize, reps: usize, scene: &std::path::Path) -> rkdms::Result<()> {
    use rkdms::fmi::host::Host;
    use rkdms::fmi::model::{Overrides, build_model};
    use rkdms::fmi::variables::{Causality, Type, VARIABLES, guid};
    use std::time::Instant;
    let scene = std::fs::canonicalize(scene).map_err(|e| rkdms::Error::Io {
        path: scene.display().to_string(),
        msg: e.to_string(),
    })?;
    let res = scene
        .parent()
        .unwrap_or(std::path::Path::new("/"))
        .to_path_buf();
    let uri = format!("file://{}", res.display());
    let scene_vr = VARIABLES.iter().position(|v| v.name == "scene").unwrap() as u32;
    let outs: Vec<u32> = (0..VARIABLES.len() as u32)
        .filter(|&i| {
            let v = &VARIABLES[i as usize];
            v.causality == Causality::Output && v.ty == Type::Real
        })
        .collect();
    let (mut best_direct, mut best_fmu) = (f64::INFINITY, f64::INFINITY);
    let (mut last_direct, mut last_fmu) = (Vec::new(), Vec::new());
    // Alternating repetitions; the model build is outside the timed loops.
    for _ in 0..reps {
        let mut m = build_model(&scene, &Overrides::default())?;
        let t0 = Instant::now();
        for _ in 0..steps {
            m.advance(h, &Default::default())?;
            std::hint::black_box(m.outputs());
        }
        best_direct = best_direct.min(t0.elapsed().as_secs_f64());
        let o = m.outputs();
        last_direct = vec![o.pos_d[0], o.pos_d[1], o.pos_d[2], o.total];

        let mut f = Host::new("bench", &guid(), &uri, false)
            .ok_or_else(|| rkdms::Error::Input("fmi2Instantiate returned NULL".into()))?;
        f.set_string(scene_vr, &scene.display().to_string());
        if f.initialize(0.0, None) != 0 {
            return Err(rkdms::Error::Input(format!(
                "initialization failed: {}",
                f.log_text()
            )));
        }
        let mut vals = Vec::new();
        let t0 = Instant::now();
        for i in 0..steps {
            if f.do_step(i as f64 * h, h) != 0 {
                return Err(rkdms::Error::Input(format!(
                    "fmi2DoStep failed: {}",
                    f.log_text()
                )));
            }
            vals = std::hint::black_box(f.get_real(&outs).1);
        }
        best_fmu = best_fmu.min(t0.elapsed().as_secs_f64());
        let pick = |name: &str| {
            vals[outs
                .iter()
                .position(|&i| VARIABLES[i as usize].name == name)
                .unwrap()]
        };
        last_fmu = vec![pick("D.x"), pick("D.y"), pick("D.z"), pick("E_total")];
    }
    let diff = last_direct
        .iter()
        .zip(&last_fmu)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "bench fmu: {} with {steps} steps of h = {h} s, best of {reps} (model build not timed)\n  direct advance+outputs: {:.3} ms ({:.2} us/step)\n  fmi2DoStep+fmi2GetReal({} outputs): {:.3} ms ({:.2} us/step)\n  overhead: {:+.2} %\n  max |direct - FMU| of D and E_total at the end: {diff:e}",
        scene.display(),
        best_direct * 1e3,
        best_direct * 1e6 / steps as f64,
        outs.len(),
        best_fmu * 1e3,
        best_fmu * 1e6 / steps as f64,
        100.0 * (best_fmu / best_direct - 1.0),
    );
    Ok(())
}

fn dynamic_scene(path: &std::path::Path) -> rkdms::Result<rkdms::scene::dynamic::DynamicScene> {
    match rkdms::scene::load(path)? {
        rkdms::scene::Scene::Dynamic(s) => Ok(s),
        _ => Err(rkdms::Error::Input(format!(
            "{}: not a dynamic scene",
            path.display()
        ))),
    }
}

fn parse_policy(s: &str) -> rkdms::Result<rkdms::integrator::JacobianPolicy> {
    use rkdms::integrator::JacobianPolicy;
    match s {
        "every-iteration" => Ok(JacobianPolicy::EveryIteration),
        "every-step" => Ok(JacobianPolicy::EveryStep),
        _ => s
            .strip_prefix("reuse:")
            .and_then(|k| k.parse().ok())
            .map(|max_age| JacobianPolicy::Reuse { max_age })
            .ok_or_else(|| {
                rkdms::Error::Input(format!(
                    "--policy {s}: expected every-iteration, every-step or reuse:K"
                ))
            }),
    }
}

#[allow(clippy::too_many_arguments)]
fn bench_dynamics(
    scene: &std::path::Path,
    meshes: Vec<usize>,
    t_end: f64,
    step: f64,
    policy: Option<String>,
    rtol: Option<f64>,
    atol: Option<f64>,
    eliminated: bool,
    json: bool,
) -> rkdms::Result<()> {
    use rkdms::study::bench_dynamics::{BenchOptions, bench, format_table};
    let sc = dynamic_scene(scene)?;
    let opts = BenchOptions {
        meshes,
        t_end,
        step,
        policy: policy.as_deref().map(parse_policy).transpose()?,
        rtol,
        atol,
        eliminated,
    };
    let base = scene.parent().map(|p| p.to_path_buf()).unwrap_or_default();
    let rows = bench(&sc, &base, &opts)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&rows).map_err(|e| rkdms::Error::Input(e.to_string()))?
        );
    } else {
        print!("{}", format_table(&rows));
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
    membrane: rkdms::shell::assumed::MembraneStrain,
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
        // The plate with a hole is plane stress: no membrane strain, the basis study's rule.
        quadrature: match quadrature {
            Some(q) => Some(q.parse()?),
            None if case == "plate-hole" => None,
            None => Some(membrane.default_rule()),
        },
        offset,
        meshes: meshes.map(split),
        bases: bases.map(split),
        out,
        arc,
        command: command_line(),
        membrane,
    };
    rkdms::cases::table::paper(case, &opts)
}

fn study_membrane(
    out: &std::path::Path,
    quick: bool,
    variants: &[String],
    quadrature: Option<&str>,
    json: bool,
) -> rkdms::Result<()> {
    use rkdms::study::membrane::{MembraneStudyOptions, run, write};
    let mut o = if quick {
        MembraneStudyOptions::quick()
    } else {
        MembraneStudyOptions::full()
    };
    if let Some(q) = quadrature {
        o.rule = q.parse()?;
    }
    if !variants.is_empty() {
        o.variants = variants
            .iter()
            .map(|v| v.parse())
            .collect::<rkdms::Result<_>>()?;
    }
    let rows = run(&o, &mut |l| eprintln!("{l}"))?;
    write(&rows, &command_line(), out)?;
    if json {
        println!("{}", serde_json::to_string(&rows).expect("rows serialize"));
    } else {
        print!(
            "{}",
            std::fs::read_to_string(out.join("membrane.md")).unwrap_or_default()
        );
    }
    Ok(())
}

fn study_fidelity(
    scene: &std::path::Path,
    out: &std::path::Path,
    quick: bool,
) -> rkdms::Result<()> {
    let sc = dynamic_scene(scene)?;
    let base = scene.parent().map(|p| p.to_path_buf()).unwrap_or_default();
    let st = rkdms::study::fidelity::run(&sc, &base, out, quick)?;
    println!(
        "wrote {} ({} runs)",
        out.join("fidelity_study.md").display(),
        st.points.len()
    );
    Ok(())
}

fn study_dynamics(
    scene: &std::path::Path,
    out: &std::path::Path,
    quick: bool,
    t_end: Option<f64>,
    only: Vec<String>,
) -> rkdms::Result<()> {
    use rkdms::study::dynamics::{StudyOptions, StudyReport, run, write};
    let sc = dynamic_scene(scene)?;
    let mut o = if quick {
        StudyOptions::quick()
    } else {
        StudyOptions::full()
    };
    if let Some(t) = t_end {
        o.t_end = t;
    }
    let base = scene.parent().map(|p| p.to_path_buf()).unwrap_or_default();
    let mut prev = None;
    if !only.is_empty() {
        o.sections = only;
        let pj = out.join("dynamics.json");
        if let Ok(text) = std::fs::read_to_string(&pj) {
            let r: StudyReport = serde_json::from_str(&text).map_err(|e| rkdms::Error::Io {
                path: pj.display().to_string(),
                msg: e.to_string(),
            })?;
            prev = Some(r);
        }
    }
    let report = run(&sc, &base, &o, true, prev)?;
    write(&report, out)?;
    println!(
        "{}",
        std::fs::read_to_string(out.join("dynamics.md")).unwrap_or_default()
    );
    Ok(())
}
