//! `rkdms bench dynamics`: real-time factor of the double pendulum per mesh, time per step split
//! into residual / tangent / factorisation / solve, Newton iterations per step, peak memory.

use crate::dynamics::simulation::Simulation;
use crate::error::Result;
use crate::integrator::JacobianPolicy;
use crate::scene::dynamic::{DynamicScene, Overrides};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub meshes: Vec<usize>,
    /// Simulated time per mesh (s).
    pub t_end: f64,
    /// Step (s).
    pub step: f64,
    pub policy: Option<JacobianPolicy>,
    pub rtol: Option<f64>,
    pub atol: Option<f64>,
    /// Also run the eliminated form.
    pub eliminated: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    /// `multipliers` (the paper's index-3 form) or `eliminated` (null-space elimination).
    pub form: &'static str,
    pub mesh: usize,
    pub dofs: usize,
    /// Stiffness quadrature points per element (mean).
    pub points_per_element: f64,
    pub steps: usize,
    pub simulated_s: f64,
    pub wall_s: f64,
    pub real_time_factor: f64,
    pub ms_per_step: f64,
    pub residual_ms_per_step: f64,
    pub tangent_ms_per_step: f64,
    /// Residual time per evaluation and stiffness quadrature point (all bodies), ns.
    pub residual_ns_per_point: f64,
    /// Tangent assembly time per assembly and point, ns.
    pub tangent_ns_per_point: f64,
    pub factorization_ms_per_step: f64,
    pub solve_ms_per_step: f64,
    pub newton_per_step: f64,
    pub factorizations_per_step: f64,
    pub build_s: f64,
    pub vm_hwm_kib: Option<u64>,
    pub max_energy_drift_rel: f64,
    /// z of D at the end (m).
    pub final_z_d: f64,
    /// max |λ − λ_multipliers| at the end (N); 0 for the multiplier form itself.
    pub reaction_difference: f64,
}

/// Time per call and stiffness quadrature point of all bodies, ns (NaN without calls).
fn per_point(
    t: std::time::Duration,
    calls: usize,
    mb: &crate::dynamics::multibody::Multibody,
) -> f64 {
    let points: usize = mb
        .bodies
        .iter()
        .map(|b| b.body.model.table.num_points())
        .sum();
    if calls == 0 || points == 0 {
        return f64::NAN;
    }
    1e9 * t.as_secs_f64() / (calls * points) as f64
}

/// Peak resident memory of this process (VmHWM, KiB) from /proc/self/status.
pub fn vm_hwm_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

pub fn bench(scene: &DynamicScene, base: &Path, o: &BenchOptions) -> Result<Vec<BenchRow>> {
    let mut rows = Vec::new();
    for &n in &o.meshes {
        let mut s = scene.clone();
        s.apply(&Overrides {
            mesh_level: Some(n),
            max_step: Some(o.step),
            ..Default::default()
        })?;
        if let Some(p) = o.policy {
            s.integrator.newton.jacobian = p;
        }
        if let Some(r) = o.rtol {
            s.integrator.newton.rtol = r;
        }
        if let Some(a) = o.atol {
            s.integrator.newton.atol = a;
        }
        s.validate()?;
        let tb = Instant::now();
        let mut sim = Simulation::from_scene(&s, base)?;
        let build_s = tb.elapsed().as_secs_f64();
        let e0 = sim.outputs().total;
        let mgr = sim.mb.total_mass() * s.gravity * crate::dynamics::run::radius_of(&s);
        let t0 = sim.mb.times;
        let nsteps = (o.t_end / o.step).round().max(1.0) as usize;
        let (mut steps, mut newton) = (0, 0);
        let mut drift: f64 = 0.0;
        let tw = Instant::now();
        for _ in 0..nsteps {
            let st = sim.advance(o.step)?;
            steps += st.steps;
            newton += st.newton_iterations;
            drift = drift.max((sim.outputs().total - e0).abs() / mgr);
        }
        let wall = tw.elapsed().as_secs_f64();
        let t1 = sim.mb.times;
        let ms = |a: std::time::Duration, b: std::time::Duration| {
            1e3 * (a - b).as_secs_f64() / steps as f64
        };
        let z_mult = sim.outputs().pos_d[2];
        let lambda_mult = sim.raw_state().lambda.clone();
        rows.push(BenchRow {
            form: "multipliers",
            mesh: n,
            dofs: sim.num_dofs(),
            points_per_element: {
                let t = &sim.mb.bodies[0].body.model.table;
                t.num_points() as f64 / t.num_elements() as f64
            },
            steps,
            simulated_s: sim.time(),
            wall_s: wall,
            real_time_factor: sim.time() / wall,
            ms_per_step: 1e3 * wall / steps as f64,
            residual_ms_per_step: ms(t1.residual, t0.residual),
            tangent_ms_per_step: ms(t1.tangent, t0.tangent),
            residual_ns_per_point: per_point(
                t1.residual - t0.residual,
                t1.residuals - t0.residuals,
                &sim.mb,
            ),
            tangent_ns_per_point: per_point(
                t1.tangent - t0.tangent,
                t1.tangents - t0.tangents,
                &sim.mb,
            ),
            factorization_ms_per_step: ms(t1.factorization, t0.factorization),
            solve_ms_per_step: ms(t1.solve, t0.solve),
            newton_per_step: newton as f64 / steps as f64,
            factorizations_per_step: (t1.factorizations - t0.factorizations) as f64 / steps as f64,
            build_s,
            vm_hwm_kib: vm_hwm_kib(),
            max_energy_drift_rel: drift,
            final_z_d: z_mult,
            reaction_difference: 0.0,
        });
        if o.eliminated {
            rows.push(bench_eliminated(&s, base, n, o, z_mult, &lambda_mult)?);
        }
    }
    Ok(rows)
}

/// The same run with the joints eliminated (`Tᵀ A T`, no multipliers); reactions post-computed.
fn bench_eliminated(
    s: &DynamicScene,
    base: &Path,
    n: usize,
    o: &BenchOptions,
    z_mult: f64,
    lambda_mult: &[f64],
) -> Result<BenchRow> {
    use crate::dynamics::eliminated::Eliminated;
    use crate::integrator::DynamicSystem;
    let tb = Instant::now();
    let sim = Simulation::from_scene(s, base)?;
    let pd = sim.named[3].clone();
    let (mb, st0, integ) = sim.into_parts();
    let mut el = Eliminated::new(mb)?;
    let mut ga =
        crate::integrator::GenAlpha::new(integ.params, integ.newton)?.with_scheme(integ.scheme);
    let u0 = el.reduce_state(&st0.q);
    let nr = el.num_dofs();
    let mut st = ga.initialize(&mut el, 0.0, u0, vec![0.0; nr])?;
    let build_s = tb.elapsed().as_secs_f64();
    let energy = |el: &Eliminated, st: &crate::integrator::State| {
        let q = el.elim.expand(&st.q);
        let v = el.elim.expand_homogeneous(&st.v);
        el.mb.kinetic(&v) + el.mb.strain(&q) + el.mb.gravity_potential(&q)
    };
    let e0 = energy(&el, &st);
    let mgr = el.mb.total_mass() * s.gravity * crate::dynamics::run::radius_of(s);
    let t0 = el.mb.times;
    let nsteps = (o.t_end / o.step).round().max(1.0) as usize;
    let mut newton = 0;
    let mut drift: f64 = 0.0;
    let tw = Instant::now();
    for _ in 0..nsteps {
        let (s1, stt) = ga.step(&mut el, &st, o.step)?;
        st = s1;
        newton += stt.iterations;
        drift = drift.max((energy(&el, &st) - e0).abs() / mgr);
    }
    let wall = tw.elapsed().as_secs_f64();
    let t1 = el.mb.times;
    let q = el.elim.expand(&st.q);
    let v = el.elim.expand_homogeneous(&st.v);
    let a = el.elim.expand_homogeneous(&st.qdd);
    let lam = el.reactions(st.t, &q, &v, &a)?;
    let reaction_difference = lam
        .iter()
        .zip(lambda_mult)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let z = el.mb.point_position(&pd, &q)[2];
    let ms = |a: std::time::Duration, b: std::time::Duration| {
        1e3 * (a - b).as_secs_f64() / nsteps as f64
    };
    let _ = z_mult;
    Ok(BenchRow {
        form: "eliminated",
        mesh: n,
        dofs: nr,
        points_per_element: {
            let t = &el.mb.bodies[0].body.model.table;
            t.num_points() as f64 / t.num_elements() as f64
        },
        steps: nsteps,
        simulated_s: st.t,
        wall_s: wall,
        real_time_factor: st.t / wall,
        ms_per_step: 1e3 * wall / nsteps as f64,
        residual_ms_per_step: ms(t1.residual, t0.residual),
        tangent_ms_per_step: ms(t1.tangent, t0.tangent),
        residual_ns_per_point: per_point(
            t1.residual - t0.residual,
            t1.residuals - t0.residuals,
            &el.mb,
        ),
        tangent_ns_per_point: per_point(t1.tangent - t0.tangent, t1.tangents - t0.tangents, &el.mb),
        factorization_ms_per_step: ms(t1.factorization, t0.factorization),
        solve_ms_per_step: ms(t1.solve, t0.solve),
        newton_per_step: newton as f64 / nsteps as f64,
        factorizations_per_step: (t1.factorizations - t0.factorizations) as f64 / nsteps as f64,
        build_s,
        vm_hwm_kib: vm_hwm_kib(),
        max_energy_drift_rel: drift,
        final_z_d: z,
        reaction_difference,
    })
}

/// Least-squares exponent p of `ms_per_step ∝ dofs^p` over the rows of one form (None with
/// fewer than two distinct meshes).
pub fn cost_exponent(rows: &[BenchRow], form: &str) -> Option<f64> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.form == form)
        .map(|r| (r.dofs as f64, r.ms_per_step))
        .collect();
    fit_exponent(&pts)
}

/// Slope of the least-squares line through (ln x, ln y) of the positive points.
pub fn fit_exponent(pts: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .map(|p| (p.0.ln(), p.1.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The table `rkdms bench dynamics` prints, then per form the cost per step against the DOFs
/// and its fitted exponent.
pub fn format_table(rows: &[BenchRow]) -> String {
    let mut s = table_rows(rows);
    for form in ["multipliers", "eliminated"] {
        if let Some(p) = cost_exponent(rows, form) {
            s.push_str(&format!("cost per step against DOFs ({form}):"));
            for r in rows.iter().filter(|r| r.form == form) {
                s.push_str(&format!(" {} DOFs {:.2} ms;", r.dofs, r.ms_per_step));
            }
            s.push_str(&format!(
                " fitted exponent (least squares, log ms/step against log DOFs) {p:.3}\n"
            ));
        }
    }
    s
}

fn table_rows(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "form         mesh  dofs  qp/el  steps  RTF       ms/step  resid  tangent  factor  solve  resid-ns/pt  tan-ns/pt  newton/step  fact/step  VmHWM(MiB)  drift/(mgR)  z_D(end)  |Δλ|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{:<12} {:>4} {:>5} {:>6.1} {:>6}  {:<8.4} {:>8.2} {:>6.2} {:>8.2} {:>7.2} {:>6.2} {:>12.0} {:>10.0} {:>12.2} {:>10.2} {:>11.1}  {:.3e}  {:.6}  {:.2e}\n",
            r.form,
            r.mesh,
            r.dofs,
            r.points_per_element,
            r.steps,
            r.real_time_factor,
            r.ms_per_step,
            r.residual_ms_per_step,
            r.tangent_ms_per_step,
            r.factorization_ms_per_step,
            r.solve_ms_per_step,
            r.residual_ns_per_point,
            r.tangent_ns_per_point,
            r.newton_per_step,
            r.factorizations_per_step,
            r.vm_hwm_kib.map(|k| k as f64 / 1024.0).unwrap_or(f64::NAN),
            r.max_energy_drift_rel,
            r.final_z_d,
            r.reaction_difference
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn fit_exponent_recovers_a_power_law() {
        let pts: Vec<(f64, f64)> = [366.0, 1302.0, 4902.0, 19014.0]
            .iter()
            .map(|&d: &f64| (d, 3e-3 * d.powf(1.17)))
            .collect();
        let p = super::fit_exponent(&pts).unwrap();
        assert!((p - 1.17).abs() < 1e-12, "{p}");
        assert!(super::fit_exponent(&pts[..1]).is_none());
    }
}
