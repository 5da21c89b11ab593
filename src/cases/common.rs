//! Pieces shared by the shell cases: a body (basis, table, model) built from a mesh and a map, a
//! static solve, and point probes.

use crate::basis::Basis;
use crate::constraints::shell::eval_at_point;
use crate::error::Result;
use crate::geom::Vec2;
use crate::mesh::Mesh;
use crate::quadrature::Rule;
use crate::shell::ShellMaterial;
use crate::shell::discretisation::{BasisKind, Built, Config};
use crate::shell::geometry::{SurfaceMap, control_points_l2_rule, control_points_qi};
use crate::shell::model::ShellModel;

/// How the reference control points are obtained from the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Geometry {
    /// Blossom quasi-interpolant (smooth maps).
    Qi,
    /// L² projection (maps singular at a vertex, e.g. the octant's pole).
    L2,
}

/// A discretised shell: the basis (with its RK view) and the model on it.
pub struct Body {
    pub built: Built,
    pub model: ShellModel,
}

impl Body {
    pub fn new(
        cfg: &Config,
        mesh: Mesh,
        map: &dyn SurfaceMap,
        geometry: Geometry,
        material: ShellMaterial,
    ) -> Result<Body> {
        let built = Built::new(cfg, mesh)?;
        let table = built.table(&cfg.quadrature)?;
        let x0 = match geometry {
            Geometry::Qi => control_points_qi(built.basis(), map),
            Geometry::L2 => control_points_l2_rule(built.basis(), &l2_rule(cfg.basis), map)?,
        };
        let model = ShellModel::new(table, x0, material)?
            .with_membrane_strain(cfg.membrane, built.basis())?;
        Ok(Body { built, model })
    }
    pub fn basis(&self) -> &dyn Basis {
        self.built.basis()
    }
    /// Displacement x(p) − X(p) at the parametric point `p` for current control points `x`.
    pub fn displacement(&self, x: &[[f64; 3]], p: &Vec2) -> Result<[f64; 3]> {
        let bp = eval_at_point(self.basis(), p)?;
        let mut u = [0.0; 3];
        for i in 0..bp.len() {
            let a = bp.nodes[i] as usize;
            for k in 0..3 {
                u[k] += bp.value[i] * (x[a][k] - self.model.x0[a][k]);
            }
        }
        Ok(u)
    }
    /// Reference position X(p).
    pub fn reference(&self, p: &Vec2) -> Result<[f64; 3]> {
        let bp = eval_at_point(self.basis(), p)?;
        let mut r = [0.0; 3];
        for i in 0..bp.len() {
            let a = bp.nodes[i] as usize;
            for k in 0..3 {
                r[k] += bp.value[i] * self.model.x0[a][k];
            }
        }
        Ok(r)
    }
}

/// A rule fine enough for the L² projection of the geometry.
fn l2_rule(kind: BasisKind) -> Rule {
    match kind {
        BasisKind::Dms => Rule::Cells { degree: 4 },
        _ => Rule::Composite { m: 2, degree: 6 },
    }
}

/// The three bases the cases offer, default (plain DMS, study choice) last.
pub fn case_configs(quadrature: Option<Rule>) -> Vec<Config> {
    let default_rule = quadrature.unwrap_or_default();
    vec![
        Config {
            membrane: crate::shell::assumed::MembraneStrain::Exact,
            basis: BasisKind::Rkdms,
            offset: 0.08,
            quadrature: Rule::Paper,
        },
        Config {
            membrane: crate::shell::assumed::MembraneStrain::Exact,
            basis: BasisKind::Bezier,
            offset: 0.0,
            quadrature: default_rule,
        },
        Config {
            membrane: crate::shell::assumed::MembraneStrain::Exact,
            basis: BasisKind::Dms,
            offset: crate::basis::knots::KnotParams::default().offset,
            quadrature: default_rule,
        },
    ]
}

/// Peak resident memory of this process in MiB (VmHWM), if /proc is available.
pub fn peak_memory_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub use crate::shell::statics::IndefiniteFallback;

/// Timing and size of one mesh's run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshRun {
    pub basis: String,
    pub mesh: String,
    pub dofs: usize,
    pub reduced_dofs: usize,
    pub seconds: f64,
    pub steps: usize,
    pub times: crate::shell::statics::StageTimes,
    /// Tangents that were indefinite (solved by LU instead of Cholesky).
    pub lu_fallbacks: usize,
    pub peak_memory_mib: Option<f64>,
    pub failure: Option<String>,
}
