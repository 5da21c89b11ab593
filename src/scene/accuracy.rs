//! Static scenes with a stated probe tolerance (issue 16 item 2): the scene's mesh is refined by a
//! fixed factor until the Richardson estimate of the discretisation error of every named probe
//! at the final load factor is below the tolerance.
//!
//! ```json
//! "accuracy": {"probes": ["A", "B"], "relative": 0.01}
//! ```
//!
//! Level k runs the scene with its generated mesh counts (rectangle `nx`, `ny`; triangle `n`;
//! plate with hole `n`, kept even) multiplied by `factor^k` (rounded, strictly increasing), the
//! mesh size taken as h = 1 / n (the geometric mean of `nx`, `ny` for rectangles). The probe
//! quantity is `u · direction` for probes with a direction, else |u| (scene units).
//!
//! Estimate from the last three levels f₁, f₂, f₃ (coarse to fine), `f = f* + C h^p`: the
//! observed order p solves `(f₁ − f₂)/(f₂ − f₃) = (h₁^p − h₂^p)/(h₂^p − h₃^p)`; then
//! `f₃ − f* = (f₂ − f₃) h₃^p / (h₂^p − h₃^p)` and the relative estimate is |f₃ − f*| / |f*|.
//! Where the three values do not converge monotonically (or p falls outside [0.5, 8]) the
//! observed order is not trusted: the stated `assumed_order` is used on the last two levels and
//! the report says so; such a level does not stop the refinement unless `min_levels` allows it.
//! The sequence stops, "not reached", at `max_levels` or when the next level would exceed
//! `max_dofs` (predicted from the last level's DOFs × factor²).

use super::RunOptions;
use super::common::MeshSpec;
use super::statics::{StaticScene, run_from};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The `accuracy` block of a static scene.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccuracySpec {
    /// Names of scene probes whose estimate must fall below `relative`.
    pub probes: Vec<String>,
    /// Target relative discretisation error of every probe (e.g. 0.01 for 1 %).
    pub relative: f64,
    /// Mesh count multiplier from one level to the next (> 1, at most 4).
    #[serde(default = "d_factor")]
    pub factor: f64,
    /// Levels at most, the scene's own mesh included.
    #[serde(default = "d_max_levels")]
    pub max_levels: usize,
    /// No level beyond this many DOFs (full space) is run.
    #[serde(default = "d_max_dofs")]
    pub max_dofs: usize,
    /// Order used (and reported) where the observed order cannot be trusted.
    #[serde(default = "d_assumed_order")]
    pub assumed_order: f64,
}

fn d_factor() -> f64 {
    1.5
}
fn d_max_levels() -> usize {
    6
}
fn d_max_dofs() -> usize {
    200_000
}
fn d_assumed_order() -> f64 {
    // Displacements of the quadratic DMS shells converge at second order on the clamped plate
    // (tests/scenes.rs: −18.6 % at 4 × 4, −4.0 % at 8 × 8).
    2.0
}

impl AccuracySpec {
    /// Checks values serde cannot, against the scene's probes and mesh.
    pub fn validate(&self, scene: &StaticScene) -> Result<()> {
        let bad =
            |k: &str, v: String, why: &str| Err(Error::Input(format!("accuracy.{k} = {v}: {why}")));
        if !(self.relative.is_finite() && self.relative > 0.0 && self.relative < 1.0) {
            return bad(
                "relative",
                self.relative.to_string(),
                "must be a finite relative tolerance in (0, 1)",
            );
        }
        if !(self.factor.is_finite() && self.factor > 1.0 && self.factor <= 4.0) {
            return bad("factor", self.factor.to_string(), "must lie in (1, 4]");
        }
        if self.max_levels < 2 {
            return bad(
                "max_levels",
                self.max_levels.to_string(),
                "must be at least 2 (an estimate needs two meshes)",
            );
        }
        if !(self.assumed_order.is_finite() && self.assumed_order > 0.0) {
            return bad(
                "assumed_order",
                self.assumed_order.to_string(),
                "must be positive and finite",
            );
        }
        if self.probes.is_empty() {
            return Err(Error::Input(
                "accuracy.probes: name at least one probe of the scene".into(),
            ));
        }
        for p in &self.probes {
            if !scene.probes.iter().any(|q| &q.name == p) {
                let names: Vec<&str> = scene.probes.iter().map(|q| q.name.as_str()).collect();
                return Err(Error::Input(format!(
                    "accuracy.probes: '{p}' is not a probe of the scene (probes: {names:?})"
                )));
            }
        }
        if matches!(scene.mesh, MeshSpec::File { .. }) {
            return Err(Error::Input(
                "accuracy: the mesh is read from a file; mesh refinement needs a generated mesh \
                 (rectangle, triangle or plate_with_hole)"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// The mesh of level `k` and its size parameter n (h = 1/n).
pub fn refined_mesh(mesh: &MeshSpec, factor: f64, k: usize) -> Result<(MeshSpec, f64)> {
    let f = factor.powi(k as i32);
    // Strictly increasing integer counts: level k has at least k more cells per direction.
    let scale = |n: usize, step: usize| -> usize {
        let m = ((n as f64 * f) / step as f64).round() as usize * step;
        m.max(n + k * step)
    };
    let mut m = mesh.clone();
    let n = match &mut m {
        MeshSpec::Rectangle { nx, ny, .. } => {
            let (a, b) = (*nx, *ny);
            *nx = if k == 0 { a } else { scale(a, 1) };
            *ny = if k == 0 { b } else { scale(b, 1) };
            ((*nx * *ny) as f64).sqrt()
        }
        MeshSpec::Triangle { n, .. } => {
            *n = if k == 0 { *n } else { scale(*n, 1) };
            *n as f64
        }
        MeshSpec::PlateWithHole { n, .. } => {
            *n = if k == 0 { *n } else { scale(*n, 2) };
            *n as f64
        }
        MeshSpec::File { path } => {
            return Err(Error::Input(format!(
                "accuracy: mesh file '{path}' cannot be refined"
            )));
        }
    };
    Ok((m, n))
}

/// Richardson estimate of the finest of the values `f` on mesh sizes `n` (h = 1/n).
#[derive(Clone, Debug, Serialize)]
pub struct Estimate {
    /// Value on the finest mesh.
    pub value: f64,
    /// Extrapolated value f*.
    pub extrapolated: f64,
    /// |f_finest − f*| / |f*|.
    pub relative: f64,
    /// The order used.
    pub order: f64,
    /// `observed` (three levels) or `assumed` (two levels, or three that do not converge
    /// monotonically).
    pub order_source: &'static str,
    /// Why the observed order was not used, if it was not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

fn extrapolate(f2: f64, f3: f64, h2: f64, h3: f64, p: f64) -> f64 {
    let (a, b) = (h2.powf(p), h3.powf(p));
    f3 - (f2 - f3) * b / (a - b)
}

/// The observed order from three levels, if they converge monotonically with an order in
/// [0.5, 8] (bisection on the exact relation for unequal ratios).
pub fn observed_order(f: [f64; 3], h: [f64; 3]) -> Option<f64> {
    let (d1, d2) = (f[0] - f[1], f[1] - f[2]);
    if d2 == 0.0 || d1 * d2 <= 0.0 || d1.abs() <= d2.abs() {
        return None;
    }
    let target = d1 / d2;
    let ratio = |p: f64| (h[0].powf(p) - h[1].powf(p)) / (h[1].powf(p) - h[2].powf(p)) - target;
    let (mut lo, mut hi) = (0.5, 8.0);
    if ratio(lo) > 0.0 || ratio(hi) < 0.0 {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if ratio(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The estimate of the last value of `f` (levels coarse to fine, sizes `n`), at least two.
pub fn estimate(f: &[f64], n: &[f64], assumed_order: f64) -> Estimate {
    let k = f.len();
    assert!(k >= 2 && n.len() == k);
    let h: Vec<f64> = n.iter().map(|n| 1.0 / n).collect();
    let (order, source, note) = if k >= 3 {
        match observed_order(
            [f[k - 3], f[k - 2], f[k - 1]],
            [h[k - 3], h[k - 2], h[k - 1]],
        ) {
            Some(p) => (p, "observed", None),
            None => (
                assumed_order,
                "assumed",
                Some(format!(
                    "the last three values {:.6e}, {:.6e}, {:.6e} do not converge monotonically \
                     with an order in [0.5, 8]",
                    f[k - 3],
                    f[k - 2],
                    f[k - 1]
                )),
            ),
        }
    } else {
        (
            assumed_order,
            "assumed",
            Some("two levels only".to_string()),
        )
    };
    let ext = extrapolate(f[k - 2], f[k - 1], h[k - 2], h[k - 1], order);
    Estimate {
        value: f[k - 1],
        extrapolated: ext,
        relative: (f[k - 1] - ext).abs() / ext.abs().max(f64::MIN_POSITIVE),
        order,
        order_source: source,
        note,
    }
}

/// The probe quantity of a run summary at its last level: `along` if present, else |u|.
fn probe_quantity(summary: &serde_json::Value, name: &str) -> Result<f64> {
    let last = summary["levels"]
        .as_array()
        .and_then(|l| l.last())
        .ok_or_else(|| Error::Input("accuracy: a level run reported no load level".into()))?;
    let p = last["probes"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["name"] == name))
        .ok_or_else(|| Error::Input(format!("accuracy: probe '{name}' missing in a level")))?;
    p.get("along")
        .and_then(|v| v.as_f64())
        .or_else(|| p["magnitude"].as_f64())
        .ok_or_else(|| Error::Input(format!("accuracy: probe '{name}' has no value")))
}

/// Runs the mesh sequence of `scene.accuracy` into `opts.out/level_K` and returns the summary of
/// the last level run with an `accuracy` block (levels, estimates, whether the tolerance was
/// reached and why not).
pub fn run(
    scene: &StaticScene,
    spec: &AccuracySpec,
    opts: &RunOptions,
) -> Result<serde_json::Value> {
    spec.validate(scene)?;
    let t0 = Instant::now();
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); spec.probes.len()];
    let mut sizes = Vec::new();
    let mut levels = Vec::new();
    let mut last_summary = serde_json::Value::Null;
    let mut estimates: Vec<Estimate> = Vec::new();
    let mut reached = false;
    let mut reason = String::new();
    for k in 0..spec.max_levels {
        let (mesh, n) = refined_mesh(&scene.mesh, spec.factor, k)?;
        let mut s = scene.clone();
        s.mesh = mesh.clone();
        s.accuracy = None;
        let o = RunOptions {
            out: opts.out.join(format!("level_{k}")),
            resume: None,
            ..opts.clone()
        };
        let tl = Instant::now();
        let summary = run_from(&s, &o, None).map_err(|e| {
            Error::Input(format!(
                "accuracy: the run of level {k} ({mesh:?}) failed: {e}"
            ))
        })?;
        let secs = tl.elapsed().as_secs_f64();
        let mut row = serde_json::Map::new();
        for (i, p) in spec.probes.iter().enumerate() {
            let v = probe_quantity(&summary, p)?;
            values[i].push(v);
            row.insert(p.clone(), v.into());
        }
        sizes.push(n);
        let dofs = summary["dofs"].as_u64().unwrap_or(0) as usize;
        levels.push(serde_json::json!({
            "level": k,
            "mesh": mesh,
            "n": n,
            "dofs": dofs,
            "free_dofs": summary["free_dofs"],
            "seconds": secs,
            "values": row,
            "output": o.out.display().to_string(),
        }));
        last_summary = summary;
        if k >= 1 {
            estimates = values
                .iter()
                .map(|f| estimate(f, &sizes, spec.assumed_order))
                .collect();
            // Stop only on observed orders: a two-level estimate with an assumed order is a
            // guess, reported but not trusted to end the refinement.
            if estimates
                .iter()
                .all(|e| e.order_source == "observed" && e.relative < spec.relative)
            {
                reached = true;
                break;
            }
        }
        let next_dofs = dofs as f64 * spec.factor * spec.factor;
        if k + 1 < spec.max_levels && next_dofs > spec.max_dofs as f64 {
            reason = format!(
                "the next level would have about {next_dofs:.0} DOFs, above max_dofs = {}",
                spec.max_dofs
            );
            break;
        }
    }
    if !reached && reason.is_empty() {
        reason = format!("max_levels = {} reached", spec.max_levels);
    }
    let est_json: serde_json::Map<String, serde_json::Value> = spec
        .probes
        .iter()
        .zip(&estimates)
        .map(|(p, e)| (p.clone(), serde_json::to_value(e).unwrap_or_default()))
        .collect();
    let mut summary = last_summary;
    summary["accuracy"] = serde_json::json!({
        "probes": spec.probes,
        "relative_tolerance": spec.relative,
        "factor": spec.factor,
        "reached": reached,
        "not_reached_reason": if reached { None } else { Some(reason.clone()) },
        "levels": levels,
        "estimates": est_json,
        "chosen_level": levels.len() - 1,
        "seconds_total": t0.elapsed().as_secs_f64(),
    });
    let md = report(spec, &summary["accuracy"], &estimates);
    let path = opts.out.join("accuracy.md");
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::output::io_err(&opts.out, e))?;
    std::fs::write(&path, &md).map_err(|e| crate::output::io_err(&path, e))?;
    if !reached {
        eprintln!(
            "warning: accuracy tolerance {} NOT reached: {reason} (estimates in {})",
            spec.relative,
            path.display()
        );
    }
    Ok(summary)
}

/// A short Markdown report of the sequence (`accuracy.md` in the output directory).
fn report(spec: &AccuracySpec, acc: &serde_json::Value, est: &[Estimate]) -> String {
    let mut s = format!(
        "# Mesh sequence for a relative probe tolerance of {}\n\n",
        spec.relative
    );
    s += "| level | n | DOFs | seconds |";
    for p in &spec.probes {
        s += &format!(" {p} |");
    }
    s += "\n|---|---|---|---|";
    s += &"---|".repeat(spec.probes.len());
    s += "\n";
    for l in acc["levels"].as_array().into_iter().flatten() {
        s += &format!(
            "| {} | {:.2} | {} | {:.2} |",
            l["level"],
            l["n"].as_f64().unwrap_or(0.0),
            l["dofs"],
            l["seconds"].as_f64().unwrap_or(0.0)
        );
        for p in &spec.probes {
            s += &format!(" {:.6} |", l["values"][p].as_f64().unwrap_or(f64::NAN));
        }
        s += "\n";
    }
    s += "\n";
    for (p, e) in spec.probes.iter().zip(est) {
        s += &format!(
            "* {p}: {:.6} ± {:.3} % (Richardson, {} order {:.2}; extrapolated {:.6}){}\n",
            e.value,
            100.0 * e.relative,
            e.order_source,
            e.order,
            e.extrapolated,
            e.note
                .as_ref()
                .map(|n| format!(" — {n}"))
                .unwrap_or_default()
        );
    }
    if acc["reached"].as_bool() == Some(true) {
        s += "\nEvery estimate is below the tolerance.\n";
    } else {
        s += &format!(
            "\n**Tolerance NOT reached**: {}.\n",
            acc["not_reached_reason"].as_str().unwrap_or("")
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn richardson_recovers_a_known_order_and_limit() {
        // f = 2 + 3 h^2.5 on n = 4, 6, 9 (unequal integer ratios handled exactly).
        let n = [4.0, 6.0, 9.0];
        let f: Vec<f64> = n
            .iter()
            .map(|n: &f64| 2.0 + 3.0 * (1.0 / n).powf(2.5))
            .collect();
        let e = estimate(&f, &n, 2.0);
        assert_eq!(e.order_source, "observed");
        assert!((e.order - 2.5).abs() < 1e-8, "{e:?}");
        assert!((e.extrapolated - 2.0).abs() < 1e-10, "{e:?}");
        // Oscillating values fall back to the assumed order and say why.
        let e = estimate(&[1.0, 1.1, 1.05], &n, 2.0);
        assert_eq!(e.order_source, "assumed");
        assert!(e.note.is_some());
    }

    #[test]
    fn refined_meshes_grow_strictly() {
        let m = MeshSpec::PlateWithHole {
            n: 4,
            radius: 1.0,
            side: 5.0,
        };
        let ns: Vec<f64> = (0..4)
            .map(|k| refined_mesh(&m, 1.2, k).unwrap().1)
            .collect();
        assert_eq!(ns, vec![4.0, 6.0, 8.0, 10.0]);
    }
}
