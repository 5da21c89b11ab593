//! `rkdms run` of a dynamic scene: CSV time series, VTK series of the deformed shells, charts
//! like the seed's Figs. 30–31, and the JSON summary. A run that stops early writes
//! `state.json` (the last converged state), from which `rkdms run --resume` continues.

use super::simulation::{Outputs, SimState, Simulation};
use crate::error::Result;
use crate::output::{CsvWriter, Pvd, SurfaceSampler, vtk::PointField};
use crate::plot::{Chart, Scale, Series};
use crate::scene::RunOptions;
use crate::scene::dynamic::{DynamicScene, Fidelity};
use serde_json::json;
use std::time::Instant;

/// Runs a dynamic scene to `integrator.t_end` (or, under `"fidelity": {"auto": …}`, the model
/// its tolerance picks), writing CSV, VTK and plots into `opts.out`; returns the JSON summary.
pub fn run(scene: &DynamicScene, opts: &RunOptions) -> Result<serde_json::Value> {
    if let Fidelity::Auto(a) = &scene.fidelity {
        scene.validate()?;
        if let Some(p) = &opts.resume {
            return Err(crate::Error::Input(format!(
                "--resume {}: a scene with \"fidelity\": {{\"auto\": …}} chooses its model from t = 0 \
                 and cannot resume; resume the scene of the chosen model instead",
                p.display()
            )));
        }
        return super::fidelity::run(scene, a, opts);
    }
    run_fixed(scene, opts)
}

/// What a dynamic run that stopped writes to `state.json`, and `--resume` reads.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct ResumeState {
    /// `"dynamic"`: a static run's state.json is another format.
    pub analysis: String,
    /// E_total at t = 0 (J): the reference of the energy drift, carried across resumes.
    pub energy_reference: f64,
    pub state: SimState,
}

/// Writes `dir/state.json`.
fn write_state(dir: &std::path::Path, e0: f64, state: SimState) -> Result<std::path::PathBuf> {
    let path = dir.join("state.json");
    let saved = ResumeState {
        analysis: "dynamic".into(),
        energy_reference: e0,
        state,
    };
    let text =
        serde_json::to_string(&saved).map_err(|e| crate::Error::Input(format!("state: {e}")))?;
    std::fs::write(&path, text).map_err(|e| crate::output::io_err(&path, e))?;
    Ok(path)
}

/// Reads a state written by [`run_fixed`] (file and reason on error).
pub fn read_resume_state(path: &std::path::Path) -> Result<ResumeState> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::output::io_err(path, e))?;
    let st: ResumeState = serde_json::from_str(&text)
        .map_err(|e| crate::scene::json_error(&path.display().to_string(), &e))?;
    if st.analysis != "dynamic" || !st.energy_reference.is_finite() {
        return Err(crate::Error::Input(format!(
            "{}: not the state of a dynamic run (analysis = \"{}\")",
            path.display(),
            st.analysis
        )));
    }
    Ok(st)
}

/// CSV header of the time series (SI units); followed by `j<k>_fx, j<k>_fy, j<k>_fz` for every
/// joint k: the force of the joint on its first body (of the ground, for a ground joint), N.
pub const CSV_HEADER: [&str; 25] = [
    "t",
    "ax",
    "ay",
    "az",
    "bx",
    "by",
    "bz",
    "cx",
    "cy",
    "cz",
    "dx",
    "dy",
    "dz",
    "vdx",
    "vdy",
    "vdz",
    "rax",
    "ray",
    "raz",
    "T_kinetic",
    "U_strain",
    "V_gravity",
    "E_total",
    "violation",
    "newton",
];

fn row(t: f64, o: &Outputs, sim: &Simulation) -> Vec<f64> {
    let mut r = vec![t];
    for p in [o.pos_a, o.pos_b, o.pos_c, o.pos_d, o.vel_d, o.reaction_a] {
        r.extend_from_slice(&p);
    }
    r.extend_from_slice(&[
        o.kinetic,
        o.strain,
        o.gravity_potential,
        o.total,
        o.constraint_violation,
        o.newton_iterations as f64,
    ]);
    for j in 0..sim.mb.joints.len() {
        r.extend_from_slice(&sim.mb.joint_force(j, &sim.raw_state().lambda));
    }
    r
}

/// Runs the scene's own bodies and step (fixed fidelity).
pub fn run_fixed(scene: &DynamicScene, opts: &RunOptions) -> Result<serde_json::Value> {
    let t_build = Instant::now();
    let mut sim = Simulation::from_scene(scene, &opts.base)?;
    let build_s = t_build.elapsed().as_secs_f64();
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::Error::Io {
        path: opts.out.display().to_string(),
        msg: e.to_string(),
    })?;
    let out = &scene.output;
    let mut names: Vec<String> = CSV_HEADER.iter().map(|s| s.to_string()).collect();
    for j in 0..sim.mb.joints.len() {
        for c in ["fx", "fy", "fz"] {
            names.push(format!("j{j}_{c}"));
        }
    }
    let header: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let mut csv = if out.csv {
        Some(CsvWriter::create(&opts.out.join("series.csv"), &header)?)
    } else {
        None
    };
    let samplers: Vec<SurfaceSampler> = if out.vtk_every > 0 {
        sim.mb
            .bodies
            .iter()
            .map(|b| SurfaceSampler::new(b.body.basis(), out.vtk_level))
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    let mut pvd = if out.vtk_every > 0 {
        Some(Pvd::new(&opts.out, "shells")?)
    } else {
        None
    };
    let write_vtk = |sim: &Simulation, pvd: &mut Pvd| -> Result<()> {
        let q = &sim.raw_state().q;
        let mut pts = Vec::new();
        let mut tris = Vec::new();
        let mut body_id = Vec::new();
        let mut disp = Vec::new();
        for (k, (b, s)) in sim.mb.bodies.iter().zip(&samplers).enumerate() {
            let x: Vec<[f64; 3]> = q[b.offset..b.offset + b.num_dofs()]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let x0: Vec<[f64; 3]> = b.q0.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            let p = s.map(&x);
            let p0 = s.map(&x0);
            let base = pts.len() as u32;
            tris.extend(
                s.triangles
                    .iter()
                    .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
            );
            for (a, b0) in p.iter().zip(&p0) {
                disp.push([a[0] - b0[0], a[1] - b0[1], a[2] - b0[2]]);
                body_id.push(k as f64);
            }
            pts.extend(p);
        }
        pvd.add(
            sim.time(),
            &pts,
            &tris,
            &[
                PointField::Scalar("body", &body_id),
                PointField::Vector("displacement", &disp),
            ],
        )?;
        Ok(())
    };
    // Resume: the saved state (its mesh and joints must be the scene's; set_state checks the
    // sizes), the energy reference of the original start, and the output grid continued.
    let mut e0 = None;
    if let Some(p) = &opts.resume {
        let r = read_resume_state(p)?;
        sim.set_state(&r.state)
            .map_err(|e| crate::Error::Input(format!("--resume {}: {e}", p.display())))?;
        e0 = Some(r.energy_reference);
    }
    let t0 = sim.time();
    let o0 = sim.outputs();
    let e0 = e0.unwrap_or(o0.total);
    let mg_r = sim.mb.total_mass() * scene.gravity.abs() * radius_of(scene);
    let mut max_drift: f64 = 0.0;
    let mut max_viol = o0.constraint_violation;
    let mut series = vec![(t0, o0)];
    if let Some(c) = &mut csv {
        c.row(&row(t0, &o0, &sim))?;
    }
    if let Some(p) = &mut pvd {
        write_vtk(&sim, p)?;
    }
    let h = scene.integrator.step;
    let n_out = (scene.integrator.t_end / h).round().max(0.0) as usize;
    // Output times stay on the grid i·h of the scene's step; a resumed run starts at the first
    // grid time after its state.
    let i0 = ((t0 / h) - 1e-9).ceil().max(0.0) as usize;
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(n_out as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} steps {elapsed} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let t_step = Instant::now();
    let times0 = sim.mb.times;
    let mut steps = 0usize;
    let mut newton = 0usize;
    let mut failure = None;
    let mut t_vtk = 0.0;
    let mut state_file = None;
    for i in i0..n_out {
        // Output times i·h exactly (no accumulation of rounding in t).
        match sim.advance((i + 1) as f64 * h - sim.time()) {
            Ok(s) => {
                steps += s.steps;
                newton += s.newton_iterations;
            }
            Err(e) => {
                // advance restored the state before the call: the last output time reached.
                let path = write_state(&opts.out, e0, sim.state())?;
                failure = Some(format!(
                    "{e}; the state at t = {} is in {} (continue with rkdms run --resume {}, \
                     e.g. with a smaller integrator.step)",
                    (i as f64) * h,
                    path.display(),
                    path.display()
                ));
                state_file = Some(path.display().to_string());
                break;
            }
        }
        let o = sim.outputs();
        max_drift = max_drift.max((o.total - e0).abs() / mg_r);
        max_viol = max_viol.max(o.constraint_violation);
        if let Some(c) = &mut csv {
            c.row(&row(sim.time(), &o, &sim))?;
        }
        if let Some(p) = &mut pvd
            && (i + 1) % out.vtk_every == 0
        {
            let tv = Instant::now();
            write_vtk(&sim, p)?;
            t_vtk += tv.elapsed().as_secs_f64();
        }
        series.push((sim.time(), o));
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = t_step.elapsed().as_secs_f64() - t_vtk;
    if failure.is_none() {
        // The end state too: `--resume` with a later t_end continues the run.
        state_file = Some(
            write_state(&opts.out, e0, sim.state())?
                .display()
                .to_string(),
        );
    }
    let tm = sim.mb.times;
    let stage = |a: std::time::Duration, b: std::time::Duration| (a - b).as_secs_f64();
    if out.plots && series.len() > 1 {
        let mut c = Chart::new("z of D", "t (s)", "z_D (m)", Scale::Linear, Scale::Linear);
        c.series.push(Series {
            marker: false,
            ..Series::new(
                "z_D",
                series.iter().map(|(t, o)| (*t, o.pos_d[2])).collect(),
            )
        });
        c.write(&opts.out.join("z_d"))?;
        let mut c = Chart::new(
            "Energies",
            "t (s)",
            "energy (J)",
            Scale::Linear,
            Scale::Linear,
        );
        for (name, f) in [
            (
                "T kinetic",
                (|o: &Outputs| o.kinetic) as fn(&Outputs) -> f64,
            ),
            ("U strain", |o: &Outputs| o.strain),
            ("V gravity", |o: &Outputs| o.gravity_potential),
            ("E total", |o: &Outputs| o.total),
        ] {
            c.series.push(Series {
                marker: false,
                ..Series::new(name, series.iter().map(|(t, o)| (*t, f(o))).collect())
            });
        }
        c.write(&opts.out.join("energies"))?;
    }
    let fin = sim.outputs();
    let per_step = |d: f64| if steps > 0 { d / steps as f64 } else { 0.0 };
    Ok(json!({
        "analysis": "dynamic",
        "dofs": sim.num_dofs(),
        "constraints": sim.mb.rows.len(),
        "steps": steps,
        "newton_iterations": newton,
        "newton_per_step": if steps > 0 { newton as f64 / steps as f64 } else { 0.0 },
        "t_end": sim.time(),
        "step": h,
        "rho_inf": scene.integrator.rho_inf,
        "failure": failure,
        "state_file": state_file,
        "t_start": t0,
        "max_energy_drift_rel": max_drift,
        "energy_reference_mgR": mg_r,
        "total_mass": sim.mb.total_mass(),
        "max_constraint_violation": max_viol,
        "initial_projection": sim.initial_projection,
        "real_time_factor": if wall > 0.0 { sim.time() / wall } else { 0.0 },
        "final": {"A": fin.pos_a, "B": fin.pos_b, "C": fin.pos_c, "D": fin.pos_d,
                  "reaction_a": fin.reaction_a, "T_kinetic": fin.kinetic, "U_strain": fin.strain,
                  "V_gravity": fin.gravity_potential, "E_total": fin.total},
        "seconds": {"build": build_s, "stepping": wall, "vtk": t_vtk,
                    "residual": stage(tm.residual, times0.residual),
                    "tangent": stage(tm.tangent, times0.tangent),
                    "factorization": stage(tm.factorization, times0.factorization),
                    "solve": stage(tm.solve, times0.solve),
                    "per_step": per_step(wall)},
        "factorizations": tm.factorizations - times0.factorizations,
    }))
}

/// The radius of the first body's map (the energy scale m g R); 1 if it has none.
pub fn radius_of(scene: &DynamicScene) -> f64 {
    use crate::scene::common::MapSpec;
    match scene.bodies.first().map(|b| &b.map) {
        Some(MapSpec::Octant { radius })
        | Some(MapSpec::Cylinder { radius })
        | Some(MapSpec::SphereRect { radius, .. }) => *radius,
        _ => 1.0,
    }
}
