//! Pieces shared by the shell cases: a body (basis, table, model) built from a mesh and a map, a
//! static solve, and point probes.

use crate::basis::Basis;
use crate::constraints::shell::eval_at_point;
use crate::error::Result;
use crate::geom::Vec2;
use crate::linalg::{Assembler, solve_lu};
use crate::mesh::Mesh;
use crate::quadrature::Rule;
use crate::shell::ShellMaterial;
use crate::shell::geometry::{SurfaceMap, control_points_l2_rule, control_points_qi};
use crate::shell::model::ShellModel;
use crate::shell::statics::ShellStatic;
use crate::solver::StaticSystem;
use crate::study::basis::{BasisKind, Built, Config};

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

/// A [`ShellStatic`] whose tangent may become indefinite (past a limit or bifurcation point on an
/// arc-length path): where the Cholesky factorization fails, the reduced tangent is assembled
/// again and solved by sparse LU with partial pivoting (one LU per solve; only in the indefinite
/// stretch). Counts the LU fallbacks. With `allow_lu` false the Cholesky error is passed on
/// (the run then stops at the first indefinite tangent, to be reported as a critical point).
pub struct IndefiniteFallback<'a> {
    pub inner: ShellStatic<'a>,
    asm: Assembler,
    lu: Option<faer::sparse::SparseColMat<usize, f64>>,
    pub lu_fallbacks: usize,
    pub allow_lu: bool,
    /// λ of every tangent that was not positive definite, in the order met.
    pub indefinite_lambdas: Vec<f64>,
}

impl<'a> IndefiniteFallback<'a> {
    pub fn new(inner: ShellStatic<'a>) -> Self {
        let asm = Assembler::new(inner.model.pattern().clone());
        IndefiniteFallback {
            inner,
            asm,
            lu: None,
            lu_fallbacks: 0,
            allow_lu: true,
            indefinite_lambdas: Vec::new(),
        }
    }
}

impl StaticSystem for IndefiniteFallback<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()> {
        self.inner.residual(u, lambda, r)
    }
    fn load_vector(&mut self, u: &[f64], out: &mut [f64]) -> Result<()> {
        self.inner.load_vector(u, out)
    }
    fn correction(&mut self, u: &[f64], du: &[f64]) -> Result<()> {
        self.inner.correction(u, du)
    }
    fn factor_tangent(&mut self, u: &[f64], lambda: f64) -> Result<()> {
        match self.inner.factor_tangent(u, lambda) {
            Ok(()) => {
                self.lu = None;
                Ok(())
            }
            Err(crate::Error::Linalg(m)) if m.contains("not positive definite") => {
                self.indefinite_lambdas.push(lambda);
                if !self.allow_lu {
                    return Err(crate::Error::Linalg(m));
                }
                let t0 = std::time::Instant::now();
                let x = self.inner.positions(u);
                let mut f = vec![0.0; self.inner.model.num_dofs()];
                // The same tangent as the Cholesky one: with the follower-pressure and the
                // edge-moment load stiffness.
                let p = lambda * self.inner.follower_pressure;
                if p != 0.0 {
                    self.inner
                        .model
                        .tangent_with_pressure(&x, p, &mut self.asm, &mut f)?;
                } else {
                    self.inner.model.tangent(&x, &mut self.asm, &mut f)?;
                }
                if let Some(em) = &self.inner.edge_moment {
                    let asm = &mut self.asm;
                    em.add_stiffness(&x, -lambda, &mut |i, j, v| asm.add_entry(i, j, v))?;
                }
                self.lu = Some(self.inner.elim.reduce_matrix(self.asm.matrix())?);
                self.inner.times.assembly += t0.elapsed();
                self.lu_fallbacks += 1;
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
    fn solve(&mut self, b: &mut [f64]) -> Result<()> {
        match &self.lu {
            Some(k) => {
                let t0 = std::time::Instant::now();
                solve_lu(k.as_ref(), b)?;
                self.inner.times.factorization += t0.elapsed();
                Ok(())
            }
            None => self.inner.solve(b),
        }
    }
}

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
