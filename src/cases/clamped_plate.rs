//! Clamped square plate under uniform load, large deflection (paper §5.2, benchmarks.md §2).
//!
//! L = 2a = 20, h = 1, E = 12, ν = 0 (D = 1); quarter OMBN = [0, a]²: symmetry (u_n = 0,
//! ∂w/∂n = 0) on x = 0 and y = 0, clamped (u = v = w = 0, ∂w/∂n = 0) on x = a and y = a.
//! Normalised load q̄ = q a⁴/(D h), deflection w_O/h at the centre O = (0, 0). Dead load.
//! Meshes of the paper: I 5×5×2 (121 nodes), II 10×10×2 (441), III 20×20×2 (1681).

use crate::basis::dms::Dms;
use crate::basis::knots::KnotParams;
use crate::basis::table::BasisTable;
use crate::basis::{Basis, evaluate};
use crate::constraints::{EdgePoints, EdgeQuantity, edge_rows};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::ConstraintRow;
use crate::mesh::generate::{Diagonal, rectangle};
use crate::quadrature::Rule;
use crate::shell::assumed::MembraneStrain;
use crate::shell::model::ShellModel;
use crate::shell::statics::ShellStatic;
use crate::shell::{MembraneLaw, ShellMaterial};
use crate::solver::{LoadStepping, NewtonParams, StaticSystem};
use serde::Serialize;
use std::time::Instant;

pub const A: f64 = 10.0;
/// q̄ per unit q (D = h = 1).
pub const QBAR_PER_Q: f64 = 1e4;
/// Final load and the reference w/h there (ABAQUS 1600 S4R, paper Fig. 18 caption).
pub const QBAR_FINAL: f64 = 375.0;
pub const W_FINAL_REF: f64 = 2.2507;
/// Small-load slope w/h per q̄ (Timoshenko & Woinowsky-Krieger, linear Kirchhoff).
pub const LINEAR_SLOPE: f64 = 0.020245;

#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub basis: String,
    pub mesh: String,
    pub dofs: usize,
    pub load: f64,
    pub w_over_h: f64,
    pub linear_w_over_h: f64,
    pub seconds: f64,
    pub newton_iterations: usize,
}

/// Converged load levels as (q̄, w/h at the centre, Newton iterations).
pub type LoadPath = Vec<(f64, f64, usize)>;

/// The discretised quarter plate on an n × n × 2 mesh.
pub struct ClampedPlate {
    pub basis: Dms,
    pub model: ShellModel,
    pub rows: Vec<ConstraintRow>,
}

impl ClampedPlate {
    /// `law`: the membrane law (the paper's St. Venant-Kirchhoff, or Hencky for comparison with
    /// finite-strain references such as ABAQUS S4R).
    pub fn new(
        n: usize,
        knots: &KnotParams,
        rule: &Rule,
        law: MembraneLaw,
    ) -> Result<ClampedPlate> {
        Self::with_membrane_strain(n, knots, rule, law, MembraneStrain::Exact)
    }

    /// As [`Self::new`] with an assumed membrane strain ([`crate::shell::assumed`]).
    pub fn with_membrane_strain(
        n: usize,
        knots: &KnotParams,
        rule: &Rule,
        law: MembraneLaw,
        membrane: MembraneStrain,
    ) -> Result<ClampedPlate> {
        let mesh = rectangle(n, n, 0.0, 0.0, A, A, Diagonal::Slash)?;
        let basis = Dms::new(mesh, knots)?;
        let table = BasisTable::build(&basis, None, rule)?;
        let cx = basis.quasi_interpolate(&|p: &Vec2| (p.x, [1.0, 0.0], [0.0; 3]));
        let cy = basis.quasi_interpolate(&|p: &Vec2| (p.y, [0.0, 1.0], [0.0; 3]));
        let x0 = cx.iter().zip(&cy).map(|(x, y)| [*x, *y, 0.0]).collect();
        let model = ShellModel::new(
            table,
            x0,
            ShellMaterial::new(12.0, 0.0, 1.0)?.with_membrane_law(law),
        )?
        .with_membrane_strain(membrane, &basis)?;
        let m = basis.mesh();
        let tag = |s: &str| {
            m.tag_id(s)
                .ok_or_else(|| Error::Mesh(format!("no boundary tag '{s}'")))
        };
        let (bottom, right, top, left) = (tag("bottom")?, tag("right")?, tag("top")?, tag("left")?);
        let pts = EdgePoints::for_basis(&basis);
        let zero = |_: &Vec2| 0.0;
        let mut rows = Vec::new();
        for c in 0..3 {
            rows.extend(edge_rows(
                &basis,
                &[right, top],
                EdgeQuantity::Value,
                c,
                3,
                &zero,
                &pts,
            )?);
        }
        rows.extend(edge_rows(
            &basis,
            &[right, top, bottom, left],
            EdgeQuantity::NormalSlope,
            2,
            3,
            &zero,
            &pts,
        )?);
        rows.extend(edge_rows(
            &basis,
            &[left],
            EdgeQuantity::Value,
            0,
            3,
            &zero,
            &pts,
        )?);
        rows.extend(edge_rows(
            &basis,
            &[bottom],
            EdgeQuantity::Value,
            1,
            3,
            &zero,
            &pts,
        )?);
        Ok(ClampedPlate { basis, model, rows })
    }

    /// Runs the load path 0 → q̄_end in steps of `step` (with automatic cutting) and returns
    /// (q̄, w/h, Newton iterations) at every converged load level.
    /// `follower`: the pressure follows the current normal instead of staying vertical (dead).
    pub fn run(
        &self,
        qbar_end: f64,
        step: f64,
        follower: bool,
    ) -> Result<(LoadPath, crate::shell::statics::StageTimes)> {
        let n = self.model.num_dofs();
        let f = if follower {
            vec![0.0; n]
        } else {
            self.model.dead_load([0.0, 0.0, 1.0 / QBAR_PER_Q])
        };
        let mut sys = ShellStatic::new(&self.model, &self.rows, f)?;
        if follower {
            sys.follower_pressure = 1.0 / QBAR_PER_Q;
        }
        let stepping = LoadStepping {
            lambda_end: qbar_end,
            initial_increment: step,
            max_increment: step,
            ..Default::default()
        };
        let mut out = Vec::new();
        let mut err = None;
        let res = stepping.run(&mut sys, &NewtonParams::default(), |p| {
            out.push((p.lambda, p.u.clone(), p.iterations));
            std::ops::ControlFlow::Continue(())
        });
        if let Err(e) = res {
            err = Some(format!(
                "load path failed at step {}: {:?} (last converged q̄ = {})",
                e.step, e.reason, e.last_converged.lambda
            ));
        }
        if let Some(e) = err {
            return Err(Error::Input(e));
        }
        let _ = sys.dim();
        let mut rows = Vec::new();
        for (qbar, u, it) in out {
            let x = sys.positions(&u);
            let cz: Vec<f64> = x.iter().map(|p| p[2]).collect();
            rows.push((
                qbar,
                evaluate(&self.basis, &cz, &Vec2::new(0.0, 0.0))?.0,
                it,
            ));
        }
        Ok((rows, sys.times.clone()))
    }
}

/// The paper's mesh sequence I–III with the default basis; rows ordered by mesh then load.
#[allow(clippy::too_many_arguments)] // one argument per CLI option of `rkdms paper clamped-plate`
pub fn run_paper(
    qbar_end: f64,
    step: f64,
    knots: &KnotParams,
    rule: &Rule,
    only: Option<&[String]>,
    follower: bool,
    law: MembraneLaw,
    membrane: MembraneStrain,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    // The paper's meshes, or finer n × n × 2 meshes named "n" (e.g. `--meshes III,40,80`).
    let mut meshes: Vec<(String, usize)> =
        vec![("I".into(), 5), ("II".into(), 10), ("III".into(), 20)];
    if let Some(o) = only {
        for m in o {
            if meshes.iter().any(|(name, _)| name == m) {
                continue;
            }
            let n: usize = m.trim_end_matches("x2").split('x').next().unwrap_or("").parse().map_err(|_| {
                Error::Input(format!(
                    "clamped-plate: unknown mesh '{m}' (expected I, II, III or n for an n×n×2 quarter mesh)"
                ))
            })?;
            if n == 0 {
                return Err(Error::Input(
                    "clamped-plate: mesh size must be at least 1".into(),
                ));
            }
            meshes.push((m.clone(), n));
        }
    }
    for (name, n) in meshes {
        if only.is_some_and(|o| !o.contains(&name)) {
            continue;
        }
        let name = name.as_str();
        let t0 = Instant::now();
        let plate = ClampedPlate::with_membrane_strain(n, knots, rule, law, membrane)?;
        let (path, times) = plate.run(qbar_end, step.min(qbar_end), follower)?;
        let secs = t0.elapsed().as_secs_f64();
        for (qbar, w, it) in path {
            rows.push(Row {
                basis: "dms".into(),
                mesh: name.into(),
                dofs: plate.model.num_dofs(),
                load: qbar,
                w_over_h: w,
                linear_w_over_h: LINEAR_SLOPE * qbar,
                seconds: secs,
                newton_iterations: it,
            });
        }
        let Some(last) = rows.last() else { continue };
        let reference = if (last.load - QBAR_FINAL).abs() < 1e-9 {
            format!(
                "reference {W_FINAL_REF}, {:+.2} %",
                100.0 * (last.w_over_h / W_FINAL_REF - 1.0)
            )
        } else {
            format!(
                "w/h per q̄ {:.6}, linear Kirchhoff slope {LINEAR_SLOPE}, {:+.2} %",
                last.w_over_h / last.load,
                100.0 * (last.w_over_h / last.load / LINEAR_SLOPE - 1.0)
            )
        };
        progress(&format!(
            "mesh {name:<3} ({} nodes, {} DOFs): w/h at q̄ = {} is {:.4} ({reference}), {:.1} s (assembly {:.1} s, factorization {:.1} s, solve {:.2} s, {} factorizations)",
            plate.model.num_nodes(),
            plate.model.num_dofs(),
            last.load,
            last.w_over_h,
            secs,
            times.assembly.as_secs_f64(),
            times.factorization.as_secs_f64(),
            times.solve.as_secs_f64(),
            times.factorizations
        ));
    }
    Ok(rows)
}
