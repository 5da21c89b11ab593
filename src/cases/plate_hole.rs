//! Infinite plate with a circular hole under tension (paper §5.1, benchmarks.md §1): L² stress
//! error and its rate for the three bases, on the structured N × N × 2 meshes N = 2 … 32.
//!
//! The solve is the basis study's (`study::basis::solve_problem("plate-hole")`: exact Kirsch
//! tractions on the outer edges, symmetry on x = 0 and y = 0, error integrated on a much finer
//! rule); this module only runs the paper's sequence and puts the paper's numbers beside ours.

use crate::error::Result;
use crate::study::basis::{Config, solve_problem};
use serde::Serialize;

pub const MESHES: [usize; 5] = [2, 4, 8, 16, 32];

/// The paper's Tables 1–3 (benchmarks.md §1): (DOFs, RKDMS, plain DMS, Bézier) absolute errors.
pub const PAPER: [(usize, f64, f64, f64); 5] = [
    (50, 1.10739, 1.76637, 2.34762),
    (162, 0.548066, 0.838339, 0.844106),
    (578, 0.215968, 0.431019, 0.349894),
    (2178, 0.0654537, 0.217894, 0.157900),
    (8450, 0.0190939, 0.117894, 0.0862772),
];

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub basis: String,
    pub offset: f64,
    pub quadrature: String,
    pub mesh: String,
    pub dofs: usize,
    pub h: f64,
    /// Absolute L² stress error (∫ Δσ_xx² + Δσ_yy² + 2 Δσ_xy² dA)^½.
    pub l2_stress_error: Option<f64>,
    pub l2_stress_error_rel: Option<f64>,
    /// log(e_prev / e) / log(h_prev / h) against the previous mesh.
    pub rate: Option<f64>,
    /// The paper's error for this basis and DOF count.
    pub paper_l2_stress_error: Option<f64>,
    pub seconds: f64,
    pub failure: Option<String>,
}

/// Runs `meshes` for every configuration (rows ordered by configuration, then mesh).
pub fn run(
    configs: &[Config],
    meshes: &[usize],
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Row>> {
    let mut rows: Vec<Row> = Vec::new();
    for cfg in configs {
        let mut prev: Option<(f64, f64)> = None;
        for &n in meshes {
            let r = solve_problem(cfg, "plate-hole", n);
            let paper = PAPER
                .iter()
                .find(|p| p.0 == r.dofs)
                .map(|p| match cfg.basis {
                    crate::study::basis::BasisKind::Rkdms => p.1,
                    crate::study::basis::BasisKind::Dms => p.2,
                    crate::study::basis::BasisKind::Bezier => p.3,
                });
            let rate = match (prev, r.value) {
                (Some((e0, h0)), Some(e)) => Some((e0 / e).ln() / (h0 / r.h).ln()),
                _ => None,
            };
            prev = r.value.map(|e| (e, r.h));
            let row = Row {
                basis: cfg.basis.name().into(),
                offset: cfg.offset,
                quadrature: cfg.quadrature.to_string(),
                mesh: format!("{n}x{n}x2"),
                dofs: r.dofs,
                h: r.h,
                l2_stress_error: r.value,
                l2_stress_error_rel: r.error,
                rate,
                paper_l2_stress_error: paper,
                seconds: r.seconds,
                failure: r.failure.clone(),
            };
            progress(&format!(
                "plate-hole {} {} ({} DOFs): error {} (paper {}), rate {}, {:.2} s{}",
                cfg.label(),
                row.mesh,
                row.dofs,
                row.l2_stress_error
                    .map(|e| format!("{e:.6}"))
                    .unwrap_or("–".into()),
                paper.map(|e| format!("{e}")).unwrap_or("–".into()),
                rate.map(|e| format!("{e:.3}")).unwrap_or("–".into()),
                row.seconds,
                row.failure
                    .as_deref()
                    .map(|f| format!("; failed: {f}"))
                    .unwrap_or_default()
            ));
            rows.push(row);
        }
    }
    Ok(rows)
}
