//! The static solver's Newton and step-control defaults, chosen from measurements (issue 14
//! item 2): `rkdms study static-steps [--quick]`.
//!
//! Every problem is a scene file run to its end with each setting of a grid over the contraction
//! test (`NewtonParams::max_contraction`, `null` = off), the step growth factor, the
//! easy-iterations threshold and the initial step (a multiple of the scene's own). Each run records
//! factorizations, Newton iterations, converged steps, wall time and the answer (the probes at the
//! last level). The problems are the paper's cases that follow a load path (§5.2 clamped plate,
//! §5.3 pull-out cylinder, §5.4 hemisphere with a hole and the full hemisphere; §5.1, the plate
//! with a hole, is one linear solve) and three smooth large-rotation paths: a cantilever under an
//! end shear force, a strip rolled by an end moment and a plate lifted at one edge.
//!
//! The rule ([`choose`]): among the settings with the scene's own initial step that keep the
//! safeguards on the two-bar truss (load stepping stops at its limit point, [`stops_at_limit_point`];
//! arc length follows its whole snap-through, [`arc_length_follows_truss`]) and reach the end of
//! every problem with the common answer (within [`ANSWER_TOL`] of the median over the settings,
//! relative to the largest probe displacement), take the one whose worst ratio of factorizations
//! to the problem's best (the fewest of any valid setting with the scene's step) is smallest; ties
//! go to fewer factorizations in total. The
//! library defaults (`NewtonParams::default().max_contraction`, `LoadStepping::default()` and
//! `ArcLength::default()` growth and easy_iterations) are the chosen setting;
//! `tests/static_steps.rs` checks that against `docs/study/static_steps.json`.

use crate::error::{Error, Result};
use crate::scene::statics::{StaticScene, StepsSpec};
use crate::scene::{RunOptions, Scene};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Relative deviation from the median answer a run may have and still count as the same answer.
/// The Newton tolerance is 1e-8 of the load; the answers of the converged settings agree to about
/// 1e-9 (the study prints the largest deviation seen).
pub const ANSWER_TOL: f64 = 1e-6;

/// Largest worst-case ratio to the per-problem best the chosen setting may have (the acceptance of
/// issue 14 item 2: no more factorizations than the best per-case setting, within 10 %).
pub const ACCEPT_RATIO: f64 = 1.10;

/// One problem: a scene file, with the mesh of the quick and the full study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Problem {
    pub name: String,
    /// Relative to the crate root.
    pub scene: String,
    /// One of the paper's cases (the acceptance is stated on those).
    pub paper: bool,
    /// `rectangle` `nx × ny` (or `triangle` `n`, as `[n, 0]`) for this study; `None`: the scene's.
    pub mesh: Option<[usize; 2]>,
}

/// One setting of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    pub max_contraction: Option<f64>,
    pub growth: f64,
    pub easy_iterations: usize,
    /// The initial step is this multiple of the scene's (the maximum step is raised to it if
    /// needed).
    pub initial_factor: f64,
}

impl Setting {
    pub fn label(&self) -> String {
        format!(
            "contraction {}, growth {}, easy {}, initial x{}",
            self.max_contraction
                .map_or_else(|| "null".to_string(), |c| format!("{c}")),
            self.growth,
            self.easy_iterations,
            self.initial_factor
        )
    }
}

/// The settings before this study: contraction test 1.0, growth 1.5, easy 4, the scene's step.
pub const BEFORE: Setting = Setting {
    max_contraction: Some(1.0),
    growth: 1.5,
    easy_iterations: 4,
    initial_factor: 1.0,
};

/// One run of one problem with one setting.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    pub problem: String,
    pub setting: Setting,
    pub converged: bool,
    pub failure: Option<String>,
    pub factorizations: usize,
    /// Newton iterations of the converged steps (the failed attempts' are in the factorizations).
    pub iterations: usize,
    pub steps: usize,
    pub wall_seconds: f64,
    /// Probe displacements (and `along` values) at the last level, flattened.
    pub answer: Vec<f64>,
    /// Relative deviation from the problem's median answer (set by [`analyse`]).
    pub deviation: Option<f64>,
}

/// The chosen setting and what it costs against the per-problem best.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Choice {
    pub setting: Setting,
    /// Worst ratio of factorizations to the per-problem best, over all problems and over the
    /// paper's.
    pub worst_ratio: f64,
    pub worst_ratio_paper: f64,
    pub total_factorizations: usize,
    pub rule: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    pub quick: bool,
    pub threads: usize,
    pub problems: Vec<Problem>,
    pub settings: Vec<Setting>,
    pub records: Vec<Record>,
    pub choice: Option<Choice>,
}

/// The problems of the study.
pub fn problems(quick: bool) -> Vec<Problem> {
    let p = |name: &str, scene: &str, paper: bool, quick_mesh: Option<[usize; 2]>| Problem {
        name: name.into(),
        scene: format!("scenes/{scene}.json"),
        paper,
        mesh: if quick { quick_mesh } else { None },
    };
    vec![
        p("clamped-plate", "clamped_plate", true, Some([6, 6])),
        p("pullout-cylinder", "pullout_cylinder", true, Some([8, 8])),
        p("hemisphere-hole", "hemisphere_hole", true, Some([6, 6])),
        p("hemisphere-tri", "hemisphere_tri", true, Some([2, 0])),
        p("cantilever-end-shear", "cantilever_end_shear", false, None),
        p("strip-rollup", "strip_rollup", false, None),
        p("plate-edge-lift", "plate_edge_lift", false, Some([4, 4])),
    ]
}

/// The grid: contraction test null / 1 / 2 / 4 / 8, growth 1.5 / 2, easy 4 / 6, initial step × 1 / 2.
pub fn settings() -> Vec<Setting> {
    let mut out = Vec::new();
    for max_contraction in [None, Some(1.0), Some(2.0), Some(4.0), Some(8.0)] {
        for growth in [1.5, 2.0] {
            for easy_iterations in [4, 6] {
                for initial_factor in [1.0, 2.0] {
                    out.push(Setting {
                        max_contraction,
                        growth,
                        easy_iterations,
                        initial_factor,
                    });
                }
            }
        }
    }
    out
}

fn load_scene(root: &Path, problem: &Problem) -> Result<StaticScene> {
    let path = root.join(&problem.scene);
    let mut scene = match crate::scene::load(&path)? {
        Scene::Static(s) => s,
        Scene::Dynamic(_) => {
            return Err(Error::Input(format!(
                "{}: not a static scene",
                problem.scene
            )));
        }
    };
    if let Some([a, b]) = problem.mesh {
        match &mut scene.mesh {
            crate::scene::common::MeshSpec::Rectangle { nx, ny, .. } => {
                *nx = a;
                *ny = b;
            }
            crate::scene::common::MeshSpec::Triangle { n, .. } => *n = a,
            _ => {
                return Err(Error::Input(format!(
                    "{}: the study can only resize rectangle and triangle meshes",
                    problem.scene
                )));
            }
        }
    }
    scene.output.vtk = false;
    scene.output.csv = false;
    Ok(scene)
}

/// The scene with the setting applied.
pub fn apply(scene: &StaticScene, s: &Setting) -> StaticScene {
    let mut scene = scene.clone();
    scene.newton.max_contraction = s.max_contraction;
    match &mut scene.steps {
        StepsSpec::LoadStepping(l) => {
            l.growth = s.growth;
            l.easy_iterations = s.easy_iterations;
            l.initial_increment *= s.initial_factor;
            l.max_increment = l.max_increment.max(l.initial_increment);
        }
        StepsSpec::ArcLength(a) => {
            a.growth = s.growth;
            a.easy_iterations = s.easy_iterations;
            a.initial_length *= s.initial_factor;
            a.max_length = a.max_length.max(a.initial_length);
        }
    }
    scene
}

fn run_one(root: &Path, problem: &Problem, scene: &StaticScene, s: &Setting) -> Record {
    let out = std::env::temp_dir().join(format!("rkdms_static_steps_{}", std::process::id()));
    let opts = RunOptions {
        out: out.clone(),
        base: root
            .join(&problem.scene)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
        progress: false,
        resume: None,
    };
    let scene = apply(scene, s);
    let t0 = Instant::now();
    let result = crate::scene::statics::run_from(&scene, &opts, None);
    let wall_seconds = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&out);
    let mut rec = Record {
        problem: problem.name.clone(),
        setting: *s,
        converged: false,
        failure: None,
        factorizations: 0,
        iterations: 0,
        steps: 0,
        wall_seconds,
        answer: Vec::new(),
        deviation: None,
    };
    match result {
        Err(e) => rec.failure = Some(e.to_string().lines().next().unwrap_or("").to_string()),
        Ok(v) => {
            rec.converged = v["converged"].as_bool().unwrap_or(false);
            rec.factorizations = v["factorizations"].as_u64().unwrap_or(0) as usize;
            let levels = v["levels"].as_array().cloned().unwrap_or_default();
            rec.steps = levels.len().saturating_sub(1);
            rec.iterations = levels
                .iter()
                .map(|l| l["iterations"].as_u64().unwrap_or(0) as usize)
                .sum();
            if let Some(last) = levels.last() {
                for p in last["probes"].as_array().into_iter().flatten() {
                    for k in 0..3 {
                        rec.answer.push(p["u"][k].as_f64().unwrap_or(f64::NAN));
                    }
                    if let Some(a) = p["along"].as_f64() {
                        rec.answer.push(a);
                    }
                }
            }
        }
    }
    rec
}

/// The shallow two-bar truss of the solver tests (Crisfield's snap-through, one unknown w):
/// `f(w) = α w (w − H)(w − 2H)`, limit load λ = 1 at w = H (1 − 1/√3).
struct Truss {
    k: f64,
}

const TRUSS_H: f64 = 0.8;

impl Truss {
    fn alpha() -> f64 {
        2.0e3 / (16.0f64 + TRUSS_H * TRUSS_H).powf(1.5)
    }
    fn p() -> f64 {
        Self::alpha() * 2.0 * TRUSS_H.powi(3) / (3.0 * 3f64.sqrt())
    }
}

impl crate::solver::StaticSystem for Truss {
    fn dim(&self) -> usize {
        1
    }
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()> {
        let w = u[0];
        r[0] = Self::alpha() * w * (w - TRUSS_H) * (w - 2.0 * TRUSS_H) - lambda * Self::p();
        Ok(())
    }
    fn load_vector(&mut self, _u: &[f64], out: &mut [f64]) -> Result<()> {
        out[0] = Self::p();
        Ok(())
    }
    fn factor_tangent(&mut self, u: &[f64], _lambda: f64) -> Result<()> {
        let w = u[0];
        self.k = Self::alpha() * (3.0 * w * w - 6.0 * TRUSS_H * w + 2.0 * TRUSS_H * TRUSS_H);
        Ok(())
    }
    fn solve(&mut self, b: &mut [f64]) -> Result<()> {
        b[0] /= self.k;
        Ok(())
    }
}

/// Whether load stepping with the setting stops at the truss's limit point (λ = 1, the tangent
/// passes through zero and stays invertible: no factorization can tell) instead of jumping to the
/// remote branch beyond the snap (w > H (1 + 1/√3)), a state load control cannot reach statically.
pub fn stops_at_limit_point(s: &Setting) -> bool {
    let stepping = crate::solver::LoadStepping {
        initial_increment: 0.2 * s.initial_factor,
        max_increment: 0.25f64.max(0.2 * s.initial_factor),
        min_increment: 1e-5,
        lambda_end: 1.5,
        growth: s.growth,
        easy_iterations: s.easy_iterations,
        ..Default::default()
    };
    let params = crate::solver::NewtonParams {
        max_contraction: s.max_contraction,
        ..Default::default()
    };
    let jumped = match stepping.run(&mut Truss { k: 1.0 }, &params, |_| {
        std::ops::ControlFlow::Continue(())
    }) {
        Ok(points) => points.iter().any(|p| p.lambda > 1.0),
        Err(f) => f.points.iter().any(|p| p.lambda > 1.0),
    };
    !jumped
}

/// Whether arc length with the setting follows the truss's whole snap-through (both limit points,
/// w increasing at every step) to λ = 1.5 on the remote branch, instead of turning back at a limit
/// point (the contraction test also rejects such steps, which converge slowly).
pub fn arc_length_follows_truss(s: &Setting) -> bool {
    let arc = crate::solver::ArcLength {
        initial_length: 0.05 * s.initial_factor,
        max_length: 0.1f64.max(0.05 * s.initial_factor),
        lambda_end: 1.5,
        growth: s.growth,
        easy_iterations: s.easy_iterations,
        max_steps: 2000,
        ..Default::default()
    };
    let params = crate::solver::NewtonParams {
        max_contraction: s.max_contraction,
        ..Default::default()
    };
    match arc.run(&mut Truss { k: 1.0 }, &params, |_| {
        std::ops::ControlFlow::Continue(())
    }) {
        Ok(points) => {
            let forward = points.windows(2).all(|w| w[1].u[0] > w[0].u[0]);
            let last = &points[points.len() - 1];
            forward && last.lambda == 1.5 && last.u[0] > TRUSS_H * (1.0 + 1.0 / 3f64.sqrt())
        }
        Err(_) => false,
    }
}

/// Sets each record's deviation from its problem's median answer (over the converged runs).
pub fn analyse(records: &mut [Record]) {
    let names: Vec<String> = {
        let mut n: Vec<String> = records.iter().map(|r| r.problem.clone()).collect();
        n.dedup();
        n
    };
    for name in names {
        let answers: Vec<Vec<f64>> = records
            .iter()
            .filter(|r| r.problem == name && r.converged && !r.answer.is_empty())
            .map(|r| r.answer.clone())
            .collect();
        let Some(len) = answers.first().map(Vec::len) else {
            continue;
        };
        let median: Vec<f64> = (0..len)
            .map(|k| {
                let mut c: Vec<f64> = answers.iter().filter_map(|a| a.get(k).copied()).collect();
                c.sort_by(f64::total_cmp);
                c[c.len() / 2]
            })
            .collect();
        let scale = median
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        for r in records
            .iter_mut()
            .filter(|r| r.problem == name && r.converged)
        {
            r.deviation = Some(if r.answer.len() == len {
                r.answer
                    .iter()
                    .zip(&median)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
                    / scale
            } else {
                f64::INFINITY
            });
        }
    }
}

/// A run that reached the end with the common answer.
pub fn valid(r: &Record) -> bool {
    r.converged && r.deviation.is_some_and(|d| d <= ANSWER_TOL)
}

/// A setting the library default can be: the scene's own initial step (the initial step is a
/// datum of each scene, e.g. the paper's load levels; the grid's × 2 is reported beside).
pub fn default_candidate(s: &Setting) -> bool {
    s.initial_factor == 1.0
}

/// The fewest factorizations of any valid run of `problem` with a [`default_candidate`] setting
/// (today's best per-case setting).
pub fn best(records: &[Record], problem: &str) -> Option<usize> {
    records
        .iter()
        .filter(|r| r.problem == problem && valid(r) && default_candidate(&r.setting))
        .map(|r| r.factorizations)
        .min()
}

/// (worst ratio over all problems, worst over the paper's, total factorizations) of a setting,
/// `None` if it is not valid on every problem.
pub fn score(records: &[Record], problems: &[Problem], s: &Setting) -> Option<(f64, f64, usize)> {
    let (mut worst, mut worst_paper, mut total) = (0.0f64, 0.0f64, 0usize);
    for p in problems {
        let r = records
            .iter()
            .find(|r| r.problem == p.name && r.setting == *s)?;
        if !valid(r) {
            return None;
        }
        let ratio = r.factorizations as f64 / best(records, &p.name)?.max(1) as f64;
        worst = worst.max(ratio);
        if p.paper {
            worst_paper = worst_paper.max(ratio);
        }
        total += r.factorizations;
    }
    Some((worst, worst_paper, total))
}

/// The rule of the study (module documentation).
pub fn choose(records: &[Record], problems: &[Problem], settings: &[Setting]) -> Option<Choice> {
    let mut best_choice: Option<Choice> = None;
    for s in settings
        .iter()
        .filter(|s| default_candidate(s) && stops_at_limit_point(s) && arc_length_follows_truss(s))
    {
        let Some((worst, worst_paper, total)) = score(records, problems, s) else {
            continue;
        };
        let better = match &best_choice {
            None => true,
            Some(c) => {
                worst < c.worst_ratio - 1e-12
                    || (worst <= c.worst_ratio + 1e-12 && total < c.total_factorizations)
            }
        };
        if better {
            best_choice = Some(Choice {
                setting: *s,
                worst_ratio: worst,
                worst_ratio_paper: worst_paper,
                total_factorizations: total,
                rule: format!(
                    "the scene's initial step (× 1); load stepping stops at the limit point of \
                     the two-bar truss instead of jumping to its remote branch (the safeguard \
                     the contraction test is for), and arc length follows the truss's whole \
                     snap-through without turning back; valid on every problem (end reached, answer \
                     within {ANSWER_TOL:e} of the median); then the smallest worst ratio of \
                     factorizations to the problem's best (over all × 1 settings); then the \
                     fewest factorizations in total"
                ),
            });
        }
    }
    best_choice
}

/// Runs the study. `progress` gets one line per run.
pub fn run(
    root: &Path,
    quick: bool,
    threads: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Report> {
    let problems = problems(quick);
    let settings = settings();
    let records = run_records(root, &problems, &settings, threads, progress)?;
    Ok(reanalyse(Report {
        quick,
        threads,
        problems,
        settings,
        records,
        choice: None,
    }))
}

/// Runs `only` again (problem names) and replaces their records in `rep` (`--from` with
/// `--only`).
pub fn rerun(
    root: &Path,
    mut rep: Report,
    only: &[String],
    progress: &mut dyn FnMut(&str),
) -> Result<Report> {
    let chosen: Vec<Problem> = rep
        .problems
        .iter()
        .filter(|p| only.contains(&p.name))
        .cloned()
        .collect();
    if chosen.len() != only.len() {
        return Err(Error::Input(format!(
            "--only {only:?}: the report's problems are {:?}",
            rep.problems.iter().map(|p| &p.name).collect::<Vec<_>>()
        )));
    }
    let fresh = run_records(root, &chosen, &rep.settings, rep.threads, progress)?;
    rep.records.retain(|r| !only.contains(&r.problem));
    rep.records.extend(fresh);
    let order: Vec<String> = rep.problems.iter().map(|p| p.name.clone()).collect();
    rep.records
        .sort_by_key(|r| order.iter().position(|n| *n == r.problem));
    Ok(reanalyse(rep))
}

fn run_records(
    root: &Path,
    problems: &[Problem],
    settings: &[Setting],
    threads: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Record>> {
    let mut records = Vec::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Input(e.to_string()))?;
    for p in problems {
        let scene = load_scene(root, p)?;
        for s in settings {
            let rec = pool.install(|| run_one(root, p, &scene, s));
            progress(&format!(
                "{} | {}: {} factorizations, {} iterations, {} steps, {:.2} s{}",
                p.name,
                s.label(),
                rec.factorizations,
                rec.iterations,
                rec.steps,
                rec.wall_seconds,
                rec.failure
                    .as_deref()
                    .map(|f| format!(" FAILED {f}"))
                    .unwrap_or_default()
            ));
            records.push(rec);
        }
    }
    Ok(records)
}

/// The analysis and the choice again, from the records of a saved report (`--from`).
pub fn reanalyse(mut rep: Report) -> Report {
    analyse(&mut rep.records);
    rep.choice = choose(&rep.records, &rep.problems, &rep.settings);
    rep
}

/// Reads a saved `static_steps.json`.
pub fn read(path: &Path) -> Result<Report> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::output::io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", path.display())))
}

fn fmt_setting_cells(s: &Setting) -> String {
    format!(
        "{} | {} | {} | {}",
        s.max_contraction
            .map_or_else(|| "null".to_string(), |c| format!("{c}")),
        s.growth,
        s.easy_iterations,
        s.initial_factor
    )
}

/// The markdown report.
pub fn markdown(rep: &Report, command: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Newton and step-control defaults of the static solver\n"
    );
    let _ = writeln!(
        md,
        "Generated by `{command}` ({} threads; src/study/static_steps.rs). Each problem runs to its \
         end with every setting; factorizations count the failed attempts too. A run is valid if \
         it reaches the end with the problem's common answer (the probes at the last level within \
         {ANSWER_TOL:e} of the median over the settings, relative to the largest). Ratio: \
         factorizations over the fewest of any valid setting on that problem.\n",
        rep.threads
    );
    let _ = writeln!(md, "## Problems\n");
    let _ = writeln!(
        md,
        "| problem | scene | paper case | mesh | best (× 1) | best with initial × 2 | largest deviation of a converged run |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for p in &rep.problems {
        let dev = rep
            .records
            .iter()
            .filter(|r| r.problem == p.name)
            .filter_map(|r| r.deviation)
            .fold(0.0f64, f64::max);
        let best2 = rep
            .records
            .iter()
            .filter(|r| r.problem == p.name && valid(r) && r.setting.initial_factor == 2.0)
            .map(|r| r.factorizations)
            .min();
        let _ = writeln!(
            md,
            "| {} | `{}` | {} | {} | {} | {} | {:.1e} |",
            p.name,
            p.scene,
            if p.paper { "yes" } else { "no" },
            p.mesh.map_or_else(
                || "scene's".to_string(),
                |m| if m[1] == 0 {
                    format!("triangle n = {}", m[0])
                } else {
                    format!("{} x {}", m[0], m[1])
                }
            ),
            best(&rep.records, &p.name).map_or_else(|| "–".into(), |b| b.to_string()),
            best2.map_or_else(|| "–".into(), |b| b.to_string()),
            dev
        );
    }
    if let Some(c) = &rep.choice {
        let _ = writeln!(md, "\n## Choice\n");
        let _ = writeln!(
            md,
            "Rule: {}.\n\n**Chosen: {}.** Worst ratio {:.3} over all problems, {:.3} over the \
             paper's cases (acceptance: at most {ACCEPT_RATIO}); {} factorizations in total.\n",
            c.rule,
            c.setting.label(),
            c.worst_ratio,
            c.worst_ratio_paper,
            c.total_factorizations
        );
        if let Some((w, wp, t)) = score(&rep.records, &rep.problems, &BEFORE) {
            let _ = writeln!(
                md,
                "The settings before the study ({}): worst ratio {w:.3} ({wp:.3} on the paper's \
                 cases), {t} factorizations in total.\n",
                BEFORE.label()
            );
        } else {
            let _ = writeln!(
                md,
                "The settings before the study ({}) are not valid on every problem.\n",
                BEFORE.label()
            );
        }
    }
    let _ = writeln!(md, "## Settings\n");
    let mut head = "| contraction | growth | easy | initial × | stops at the truss's limit point | arc length follows the truss | worst ratio | worst ratio (paper) | total factorizations |".to_string();
    let mut sep = "|---|---|---|---|---|---|---|---|---|".to_string();
    for p in &rep.problems {
        head.push_str(&format!(" {} |", p.name));
        sep.push_str("---|");
    }
    let _ = writeln!(md, "{head}\n{sep}");
    for s in &rep.settings {
        let sc = score(&rep.records, &rep.problems, s);
        let mut row = format!(
            "| {} | {} | {} | {} | {} | {} |",
            fmt_setting_cells(s),
            if stops_at_limit_point(s) {
                "yes"
            } else {
                "**no**"
            },
            if arc_length_follows_truss(s) {
                "yes"
            } else {
                "**no**"
            },
            sc.map_or_else(|| "–".into(), |x| format!("{:.3}", x.0)),
            sc.map_or_else(|| "–".into(), |x| format!("{:.3}", x.1)),
            sc.map_or_else(|| "–".into(), |x| x.2.to_string())
        );
        for p in &rep.problems {
            let cell = rep
                .records
                .iter()
                .find(|r| r.problem == p.name && r.setting == *s)
                .map_or_else(
                    || "–".to_string(),
                    |r| {
                        if valid(r) {
                            format!("{}", r.factorizations)
                        } else if r.converged {
                            format!(
                                "{} (answer off {:.0e})",
                                r.factorizations,
                                r.deviation.unwrap_or(f64::NAN)
                            )
                        } else {
                            "failed".to_string()
                        }
                    },
                );
            row.push_str(&format!(" {cell} |"));
        }
        let _ = writeln!(md, "{row}");
    }
    let _ = writeln!(
        md,
        "\n## Per run: factorizations / Newton iterations / steps / wall seconds\n"
    );
    let _ = writeln!(
        md,
        "| problem | contraction | growth | easy | initial × | factorizations | iterations | steps | wall s | failure |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for r in &rep.records {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.2} | {} |",
            r.problem,
            fmt_setting_cells(&r.setting),
            r.factorizations,
            r.iterations,
            r.steps,
            r.wall_seconds,
            r.failure.as_deref().unwrap_or("")
        );
    }
    md
}

/// Writes `static_steps.json` and `static_steps.md` into `dir`.
pub fn write(rep: &Report, dir: &Path, command: &str) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(dir).map_err(|e| crate::output::io_err(dir, e))?;
    let jp = dir.join("static_steps.json");
    let mp = dir.join("static_steps.md");
    let text = serde_json::to_string_pretty(rep).map_err(|e| Error::Input(e.to_string()))?;
    std::fs::write(&jp, text).map_err(|e| crate::output::io_err(&jp, e))?;
    std::fs::write(&mp, markdown(rep, command)).map_err(|e| crate::output::io_err(&mp, e))?;
    Ok((jp, mp))
}
