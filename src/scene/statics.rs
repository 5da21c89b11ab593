//! Static scenes: a shell body, linear constraints, loads proportional to one load factor λ,
//! a path-following driver, probes, and result files.
//!
//! Sign conventions: loads are forces in the scene's units, applied as `λ f_ref`; pressure is
//! positive along the surface normal n = a₁ × a₂/|a₁ × a₂| (+z for the plane, outward for the
//! curved maps of `shell::geometry`); displacements are `u = x − X` of the mid-surface.
//!
//! Result files in the output directory: `levels.csv` (one row per converged load level, probe
//! values), `shell.pvd` + `shell_NNNNN.vtu` (deformed surface with the displacement field),
//! `state.json` (the last converged state, for `rkdms run --resume`).

use super::RunOptions;
use super::common::{
    BasisSpec, Body, ControlPoints, MapSpec, MaterialSpec, MeshSpec, build_body, build_body_staged,
};
use crate::basis::{Basis, BasisPoint};
use crate::constraints::EdgePoints;
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::linalg::ConstraintRow;
use crate::output::{CsvWriter, PointField, Pvd, SurfaceSampler};
use crate::shell::kinematics::{RefPoint, SurfacePoint};
use crate::shell::statics::IndefiniteFallback;
use crate::shell::statics::ShellStatic;
use crate::solver::{
    ArcLength, LoadStepping, NewtonParams, PathFailureReason, PathPoint, StaticSystem,
};
use crate::stages::Stages;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::Path;
use std::time::Instant;

/// A static scene (`"analysis": "static"`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticScene {
    /// Always `"static"`.
    pub analysis: String,
    /// Free text shown in reports.
    #[serde(default)]
    pub title: String,
    pub mesh: MeshSpec,
    pub map: MapSpec,
    #[serde(default)]
    pub basis: BasisSpec,
    pub material: MaterialSpec,
    #[serde(default)]
    pub control_points: ControlPoints,
    #[serde(default)]
    pub constraints: Vec<ConstraintSpec>,
    pub loads: Vec<LoadSpec>,
    pub steps: StepsSpec,
    #[serde(default)]
    pub newton: NewtonParams,
    /// Factorization of the tangent: `cholesky` (default; the run stops where the tangent stops
    /// being positive definite and reports that point) or `lu` (sparse LU where Cholesky fails:
    /// load stepping continues through bifurcation points, arc length through limit points).
    #[serde(default)]
    pub factorization: Factorization,
    #[serde(default)]
    pub probes: Vec<Probe>,
    #[serde(default)]
    pub output: OutputSpec,
    /// A probe tolerance that chooses the mesh (issue 16, [`super::accuracy`]): absent, the
    /// scene's mesh is run as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<super::accuracy::AccuracySpec>,
}

/// Factorization of the tangent (scene key `factorization`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Factorization {
    #[default]
    Cholesky,
    Lu,
}

/// Where a path stopped at a limit or bifurcation point: an indefinite or nearly singular tangent.
#[derive(Clone, Debug, Serialize)]
pub struct CriticalPoint {
    /// The last converged load factor.
    pub lambda: f64,
    /// The load factor nearest to `lambda` whose tangent was not positive definite, if any.
    pub lambda_indefinite: Option<f64>,
    /// Smallest eigenvalue of the reduced tangent at `lambda` (inverse iteration).
    pub softest_eigenvalue: f64,
    /// The same for the unloaded tangent (the scale `softest_eigenvalue` is compared with).
    pub unloaded_softest_eigenvalue: f64,
    /// Share of the softest mode in x, y and z (sums to 1).
    pub softest_mode_share: [f64; 3],
}

/// The smallest eigenvalue of the (positive definite) reduced tangent at `(u, λ)` and the x/y/z
/// share of its mode: 30 inverse iterations with the Cholesky factor; the estimate is the
/// Rayleigh quotient 1 / (x·K⁻¹x) (fast near a critical point, where it is well separated).
fn softest_mode(sys: &mut ShellStatic, u: &[f64], lambda: f64) -> Result<(f64, [f64; 3])> {
    sys.factor_tangent(u, lambda)?;
    let n = sys.dim();
    let mut x: Vec<f64> = (0..n)
        .map(|i| ((i * 7919 + 13) % 1009) as f64 / 1009.0 - 0.5)
        .collect();
    let mut mu = f64::NAN;
    for _ in 0..30 {
        let nx = crate::solver::norm(&x);
        x.iter_mut().for_each(|v| *v /= nx);
        let mut y = x.clone();
        sys.solve(&mut y)?;
        mu = 1.0 / crate::solver::dot(&x, &y);
        x = y;
    }
    let full = sys.elim.expand(&x);
    let mut share = [0.0; 3];
    for (i, v) in full.iter().enumerate() {
        share[i % 3] += v * v;
    }
    let total: f64 = share.iter().sum();
    Ok((mu, share.map(|s| s / total)))
}

/// A Cartesian axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    fn index(self) -> usize {
        self as usize
    }
}

/// Linear constraints on the control points, imposed exactly (null-space elimination) at the
/// edge sample points of `constraints::EdgePoints` (exact along whole edges for DMS and Bézier).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ConstraintSpec {
    /// `u_c = 0` along the tagged edges for each listed component.
    Fix {
        edges: Vec<String>,
        components: Vec<Axis>,
    },
    /// Simply supported (hinged): all displacement components zero, rotation free.
    SimplySupported { edges: Vec<String> },
    /// Symmetry plane normal to the axis `normal`: `u·m = 0` and `∂x/∂d ∥ m` (the two in-plane
    /// components of ∂u/∂d zero), d the parametric direction the mirror reverses
    /// (`mirror_direction`, default the edge normal, right for rectangular maps; the octant's
    /// edges need `[0, 1]`). See `constraints::shell::edge_symmetry_rows`.
    Symmetry {
        edges: Vec<String>,
        normal: Axis,
        #[serde(default)]
        mirror_direction: Option<[f64; 2]>,
    },
    /// Clamped: position fixed and no rotation about the edge (`u = 0`, `N·∂u/∂ν = 0`,
    /// N the reference unit normal, ν the cross-edge direction).
    Clamp { edges: Vec<String> },
    /// `u_c = 0` at a parametric point.
    FixPoint {
        point: [f64; 2],
        components: Vec<Axis>,
    },
}

/// Loads, all scaled by the load factor λ.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum LoadSpec {
    /// Dead force per unit reference area.
    Surface { force: [f64; 3] },
    /// Pressure along the normal (force per area); `follower`: along the current normal per
    /// current area (with its load stiffness), otherwise along the reference normal.
    Pressure {
        value: f64,
        #[serde(default)]
        follower: bool,
    },
    /// Self-weight: density × thickness × `gravity` per unit reference area (needs
    /// `material.density`).
    SelfWeight { gravity: [f64; 3] },
    /// A point force at a parametric point.
    Point { point: [f64; 2], force: [f64; 3] },
    /// A uniform force per unit reference length on tagged edges.
    EdgeTraction { edges: Vec<String>, force: [f64; 3] },
    /// A uniform moment per unit reference length about the edge tangent (sign: see
    /// `shell::loads::add_edge_moment`). Linearised (small rotation) unless `large_rotation` is
    /// true: then it stays a moment about the reference edge tangent at any rotation
    /// (`shell::loads::LargeRotationEdgeMoment`, e.g. a strip rolled up into a circle).
    EdgeMoment {
        edges: Vec<String>,
        moment: f64,
        #[serde(default)]
        large_rotation: bool,
    },
}

/// The path-following driver (fields of `solver::LoadStepping` / `solver::ArcLength`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum StepsSpec {
    LoadStepping(LoadStepping),
    ArcLength(ArcLength),
}

/// Displacement (and stress resultants) reported at a parametric point at every load level.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    pub name: String,
    pub point: [f64; 2],
    /// Also report `u · direction` (e.g. a radial direction); normalised internally.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    /// Also report membrane resultants n₁₁, n₂₂, n₁₂ and moments m₁₁, m₂₂, m₁₂ in the local
    /// Cartesian frame (e₁ along a₁ of the reference surface).
    #[serde(default)]
    pub stresses: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Write the VTK series.
    pub vtk: bool,
    /// Uniform refinements of each parametric triangle for display.
    pub refine: u32,
    /// Write `levels.csv`.
    pub csv: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            vtk: true,
            refine: 2,
            csv: true,
        }
    }
}

/// Values of one probe at one load level.
#[derive(Clone, Debug, Serialize)]
pub struct ProbeValue {
    pub name: String,
    pub u: [f64; 3],
    pub magnitude: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub along: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub membrane: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub moments: Option<[f64; 3]>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Level {
    pub lambda: f64,
    pub iterations: usize,
    pub probes: Vec<ProbeValue>,
}

/// The state saved after every converged level (resume with `rkdms run --resume`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SavedState {
    pub scene_title: String,
    pub full_dofs: usize,
    pub reduced_dofs: usize,
    pub lambda: f64,
    pub u: Vec<f64>,
}

fn tag_ids(body: &Body, names: &[String], what: &str) -> Result<Vec<u32>> {
    let mesh = body.basis().mesh();
    names
        .iter()
        .map(|n| {
            mesh.tag_id(n).ok_or_else(|| {
                Error::Input(format!(
                    "constraints: {what} names edge tag '{n}', which the mesh does not have"
                ))
            })
        })
        .collect()
}

/// Basis functions at a parametric point (moved a hair inside for bases not evaluable on edges).
pub fn point_basis(basis: &dyn Basis, p: [f64; 2], what: &str) -> Result<BasisPoint> {
    let v = Vec2::new(p[0], p[1]);
    let mesh = basis.mesh();
    let t = mesh.locate_closed(&v).map_err(|_| {
        Error::Input(format!(
            "{what}: parametric point ({}, {}) lies outside the mesh",
            p[0], p[1]
        ))
    })?;
    let mut x = v;
    if !basis.evaluable_on_edges() {
        let [a, b, c] = mesh.triangle_points(t);
        x = v + 1e-4 * ((a + b + c) / 3.0 - v);
    }
    let mut bp = BasisPoint::default();
    basis.eval(t, &x, &mut bp)?;
    Ok(bp)
}

fn constraint_rows(body: &Body, specs: &[ConstraintSpec]) -> Result<Vec<ConstraintRow>> {
    use crate::constraints::shell as bc;
    let basis = body.basis();
    let x0 = &body.model.x0;
    let pts = EdgePoints::for_basis(basis);
    let mut rows = Vec::new();
    for s in specs {
        match s {
            ConstraintSpec::Fix { edges, components } => {
                let t = tag_ids(body, edges, "fix")?;
                let c: Vec<usize> = components.iter().map(|c| c.index()).collect();
                rows.extend(bc::edge_fixed_rows(basis, x0, &t, &c, &pts)?);
            }
            ConstraintSpec::SimplySupported { edges } => {
                let t = tag_ids(body, edges, "simply_supported")?;
                rows.extend(bc::edge_simply_supported_rows(basis, x0, &t, &pts)?);
            }
            ConstraintSpec::Symmetry {
                edges,
                normal,
                mirror_direction,
            } => {
                let t = tag_ids(body, edges, "symmetry")?;
                let mut m = [0.0; 3];
                m[normal.index()] = 1.0;
                let d = mirror_direction.map(|d| Vec2::new(d[0], d[1]));
                rows.extend(bc::edge_symmetry_rows(basis, x0, &t, m, d, &pts)?);
            }
            ConstraintSpec::Clamp { edges } => {
                let t = tag_ids(body, edges, "clamp")?;
                rows.extend(bc::edge_clamped_rows(basis, x0, &t, &pts)?);
            }
            ConstraintSpec::FixPoint { point, components } => {
                let c: Vec<usize> = components.iter().map(|c| c.index()).collect();
                let p = Vec2::new(point[0], point[1]);
                rows.extend(bc::point_fixed_rows(basis, &p, &c).map_err(|e| {
                    Error::Input(format!("fix_point ({}, {}): {e}", point[0], point[1]))
                })?);
            }
        }
    }
    Ok(rows)
}

/// The loads of a scene per unit λ: dead load vector (full DOF space), follower pressure and
/// large-rotation edge moments.
struct SceneLoads {
    f: Vec<f64>,
    follower: f64,
    moment: Option<crate::shell::loads::LargeRotationEdgeMoment>,
}

/// Reference load vector (full DOF space), the follower pressure per unit λ and the
/// large-rotation edge moments (all edges with `large_rotation` merged).
fn load_vector(body: &Body, material: &MaterialSpec, loads: &[LoadSpec]) -> Result<SceneLoads> {
    use crate::shell::loads;
    let model = &body.model;
    let basis = body.basis();
    let table = &model.table;
    let mut f = vec![0.0; model.num_dofs()];
    let mut follower = 0.0;
    let mut moment_load: Option<loads::LargeRotationEdgeMoment> = None;
    let add = |f: &mut Vec<f64>, g: Vec<f64>| f.iter_mut().zip(g).for_each(|(a, b)| *a += b);
    // Gauss points per polynomial piece of an edge for tractions and moments.
    const EDGE_POINTS: usize = 4;
    for l in loads {
        match l {
            LoadSpec::Surface { force } => add(&mut f, loads::surface_load(model, *force)?),
            LoadSpec::SelfWeight { gravity } => {
                let rho = material.density.ok_or_else(|| {
                    Error::Input("loads: self_weight needs material.density".into())
                })?;
                add(&mut f, loads::self_weight(model, rho, *gravity)?);
            }
            LoadSpec::Pressure {
                value,
                follower: true,
            } => follower += value,
            LoadSpec::Pressure {
                value,
                follower: false,
            } => {
                for q in 0..table.num_points() {
                    let r = model.reference_point(q);
                    let n = r.n0();
                    let w = table.qp_w[q] * r.da() * value;
                    for i in table.functions_at(q) {
                        let a = table.node[i] as usize;
                        for c in 0..3 {
                            f[3 * a + c] += w * table.value[i] * n[c];
                        }
                    }
                }
            }
            LoadSpec::Point { point, force } => {
                let p = Vec2::new(point[0], point[1]);
                loads::add_point_force(basis, &p, *force, &mut f).map_err(|e| {
                    Error::Input(format!("point load at ({}, {}): {e}", point[0], point[1]))
                })?;
            }
            LoadSpec::EdgeTraction { edges, force } => {
                let t = tag_ids(body, edges, "edge_traction")?;
                let force = *force;
                loads::add_edge_traction(basis, &model.x0, &t, &|_, _| force, EDGE_POINTS, &mut f)?;
            }
            LoadSpec::EdgeMoment {
                edges,
                moment,
                large_rotation,
            } => {
                let t = tag_ids(body, edges, "edge_moment")?;
                let m = *moment;
                if *large_rotation {
                    let em = loads::LargeRotationEdgeMoment::new(
                        basis,
                        &model.x0,
                        &t,
                        &|_, _| m,
                        EDGE_POINTS,
                    )?;
                    match &mut moment_load {
                        Some(all) => all.extend(em),
                        None => moment_load = Some(em),
                    }
                } else {
                    loads::add_edge_moment(basis, &model.x0, &t, &|_, _| m, EDGE_POINTS, &mut f)?;
                }
            }
        }
        if !f.iter().all(|v| v.is_finite()) || !follower.is_finite() {
            return Err(Error::Input(format!("loads: non-finite value in {l:?}")));
        }
    }
    Ok(SceneLoads {
        f,
        follower,
        moment: moment_load,
    })
}

/// Precomputed probe data: basis at the point and the reference geometry there.
struct ProbeAt {
    spec: Probe,
    bp: BasisPoint,
    reference: Option<RefPoint>,
}

impl ProbeAt {
    fn new(body: &Body, spec: &Probe) -> Result<ProbeAt> {
        let what = format!("probe '{}'", spec.name);
        let bp = point_basis(body.basis(), spec.point, &what)?;
        if let Some(d) = spec.direction {
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !(n.is_finite() && n > 0.0) {
                return Err(Error::Input(format!(
                    "{what}: direction {d:?} has no length"
                )));
            }
        }
        let reference = if spec.stresses {
            let x: Vec<[f64; 3]> = bp
                .nodes
                .iter()
                .map(|&a| body.model.x0[a as usize])
                .collect();
            Some(RefPoint::new(&bp.grad, &bp.hess, &x)?)
        } else {
            None
        };
        Ok(ProbeAt {
            spec: spec.clone(),
            bp,
            reference,
        })
    }

    fn value(&self, body: &Body, x: &[[f64; 3]]) -> ProbeValue {
        let mut u = [0.0; 3];
        for (i, &a) in self.bp.nodes.iter().enumerate() {
            for c in 0..3 {
                u[c] += self.bp.value[i] * (x[a as usize][c] - body.model.x0[a as usize][c]);
            }
        }
        let magnitude = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let along = self.spec.direction.map(|d| {
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            (u[0] * d[0] + u[1] * d[1] + u[2] * d[2]) / n
        });
        let (membrane, moments) = match &self.reference {
            Some(r) => {
                let xs: Vec<[f64; 3]> = self.bp.nodes.iter().map(|&a| x[a as usize]).collect();
                let cur = SurfacePoint::from_control_points(&self.bp.grad, &self.bp.hess, &xs);
                let m = body.model.material();
                let n = m.membrane_resultants(&r.membrane_strain(&cur));
                let k = m.bending_moments(&r.bending_strain(&cur));
                (Some([n[0], n[1], n[2]]), Some([k[0], k[1], k[2]]))
            }
            None => (None, None),
        };
        ProbeValue {
            name: self.spec.name.clone(),
            u,
            magnitude,
            along,
            membrane,
            moments,
        }
    }

    fn columns(&self) -> Vec<String> {
        let n = &self.spec.name;
        let mut c: Vec<String> = ["ux", "uy", "uz", "u_magnitude"]
            .iter()
            .map(|s| format!("{n}.{s}"))
            .collect();
        if self.spec.direction.is_some() {
            c.push(format!("{n}.u_along"));
        }
        if self.spec.stresses {
            for s in ["n11", "n22", "n12", "m11", "m22", "m12"] {
                c.push(format!("{n}.{s}"));
            }
        }
        c
    }
}

fn flat(v: &ProbeValue) -> Vec<f64> {
    let mut r = vec![v.u[0], v.u[1], v.u[2], v.magnitude];
    r.extend(v.along);
    if let (Some(n), Some(m)) = (v.membrane, v.moments) {
        r.extend(n);
        r.extend(m);
    }
    r
}

/// Runs the scene from the unloaded state, or from `resume` (a state saved by an earlier run).
pub fn run_from(
    scene: &StaticScene,
    opts: &RunOptions,
    resume: Option<&SavedState>,
) -> Result<serde_json::Value> {
    if scene.analysis != "static" {
        return Err(Error::Input(format!(
            "analysis = \"{}\" where \"static\" was expected",
            scene.analysis
        )));
    }
    let t_start = Instant::now();
    let body = build_body(
        &scene.mesh,
        &scene.map,
        &scene.basis,
        &scene.material,
        scene.control_points,
        &opts.base,
    )?;
    let t_build = t_start.elapsed();
    let rows = constraint_rows(&body, &scene.constraints)?;
    let SceneLoads {
        f: f_ref,
        follower,
        moment,
    } = load_vector(&body, &scene.material, &scene.loads)?;
    if f_ref.iter().all(|v| *v == 0.0) && follower == 0.0 && moment.is_none() {
        return Err(Error::Input("loads: the scene applies no load".into()));
    }
    let probes: Vec<ProbeAt> = scene
        .probes
        .iter()
        .map(|p| ProbeAt::new(&body, p))
        .collect::<Result<_>>()?;
    let mut sys = ShellStatic::new(&body.model, &rows, f_ref)?;
    sys.follower_pressure = follower;
    sys.edge_moment = moment;
    let check_rigid = check_no_rigid_modes(&mut sys);
    check_rigid?;
    let mut sys = IndefiniteFallback::new(sys);
    sys.allow_lu = scene.factorization == Factorization::Lu;

    std::fs::create_dir_all(&opts.out).map_err(|e| crate::output::io_err(&opts.out, e))?;
    let mut header = vec!["lambda".to_string(), "iterations".to_string()];
    for p in &probes {
        header.extend(p.columns());
    }
    let header_refs: Vec<&str> = header.iter().map(|s| s.as_str()).collect();
    let mut csv = if scene.output.csv {
        Some(CsvWriter::create(
            &opts.out.join("levels.csv"),
            &header_refs,
        )?)
    } else {
        None
    };
    let sampler = if scene.output.vtk {
        Some(SurfaceSampler::new(body.basis(), scene.output.refine)?)
    } else {
        None
    };
    let mut pvd = if scene.output.vtk {
        Some(Pvd::new(&opts.out, "shell")?)
    } else {
        None
    };
    let full_dofs = body.model.num_dofs();
    let reduced_dofs = sys.dim();
    if let Some(s) = resume
        && (s.full_dofs != full_dofs || s.reduced_dofs != reduced_dofs || s.u.len() != reduced_dofs)
    {
        return Err(Error::Input(format!(
            "resume: the saved state has {} / {} DOFs, this scene {} / {} (full / reduced)",
            s.full_dofs, s.reduced_dofs, full_dofs, reduced_dofs
        )));
    }
    let lambda_end = match &scene.steps {
        StepsSpec::LoadStepping(s) => s.lambda_end,
        StepsSpec::ArcLength(s) => s.lambda_end,
    };
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] λ = {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };

    let mut levels = Vec::new();
    let mut io_error: Option<Error> = None;
    let state_path = opts.out.join("state.json");
    let title = scene.title.clone();
    // The driver owns the system mutably; positions only need the elimination and X.
    let elim = sys.inner.elim.clone();
    let positions = |u: &[f64]| crate::shell::statics::positions(&elim, &body.model.x0, u);
    let mut on_point = |p: &PathPoint| -> ControlFlow<()> {
        let x = positions(&p.u);
        let values: Vec<ProbeValue> = probes.iter().map(|pr| pr.value(&body, &x)).collect();
        let mut result = Ok(());
        if let Some(w) = csv.as_mut() {
            let mut row = vec![p.lambda, p.iterations as f64];
            for v in &values {
                row.extend(flat(v));
            }
            result = w.row(&row);
        }
        if result.is_ok()
            && let (Some(s), Some(pv)) = (&sampler, pvd.as_mut())
        {
            let pos = s.map(&x);
            let x0 = s.map(&body.model.x0);
            let u: Vec<[f64; 3]> = pos
                .iter()
                .zip(&x0)
                .map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
                .collect();
            result = pv
                .add(
                    p.lambda,
                    &pos,
                    &s.triangles,
                    &[PointField::Vector("displacement", &u)],
                )
                .map(|_| ());
        }
        if result.is_ok() {
            let saved = SavedState {
                scene_title: title.clone(),
                full_dofs,
                reduced_dofs,
                lambda: p.lambda,
                u: p.u.clone(),
            };
            result = serde_json::to_string(&saved)
                .map_err(|e| Error::Input(e.to_string()))
                .and_then(|s| {
                    std::fs::write(&state_path, s)
                        .map_err(|e| crate::output::io_err(&state_path, e))
                });
        }
        if let Some(b) = &bar {
            b.set_position((1000.0 * (p.lambda / lambda_end).clamp(0.0, 1.0)) as u64);
            b.set_message(format!("{:.6}", p.lambda));
        }
        if result.is_ok() {
            let path = opts.out.join("final_control_points.txt");
            result = super::common::write_control_points(&path, &x);
        }
        levels.push(Level {
            lambda: p.lambda,
            iterations: p.iterations,
            probes: values,
        });
        match result {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                io_error = Some(e);
                ControlFlow::Break(())
            }
        }
    };
    let (u0, l0) = match resume {
        Some(s) => (s.u.clone(), s.lambda),
        None => (vec![0.0; reduced_dofs], 0.0),
    };
    let t_solve = Instant::now();
    let result = match &scene.steps {
        StepsSpec::LoadStepping(s) => s.resume(&mut sys, &u0, l0, &scene.newton, &mut on_point),
        StepsSpec::ArcLength(s) => s.resume(&mut sys, &u0, l0, None, &scene.newton, &mut on_point),
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if let Some(e) = io_error {
        return Err(e);
    }
    // A path that stops where the tangent is indefinite just beyond the last converged point, or
    // nearly singular there (smallest eigenvalue below 5 % of the unloaded one: the cut steps
    // then fail by not contracting before Cholesky fails), is at a limit or bifurcation point.
    // The narrow strip stops 9e-6 before its limit point with 1.1 %.
    let mut critical = None;
    if let Err(f) = &result
        && matches!(f.reason, PathFailureReason::StepTooSmall { .. })
    {
        let p = &f.last_converged;
        let zero = vec![0.0; p.u.len()];
        let nearest = sys
            .indefinite_lambdas
            .iter()
            .copied()
            .min_by(|a, b| (a - p.lambda).abs().total_cmp(&(b - p.lambda).abs()));
        if let (Ok((eig, share)), Ok((eig0, _))) = (
            softest_mode(&mut sys.inner, &p.u, p.lambda),
            softest_mode(&mut sys.inner, &zero, 0.0),
        ) && (nearest.is_some() || eig < 0.05 * eig0)
        {
            critical = Some(CriticalPoint {
                lambda: p.lambda,
                lambda_indefinite: nearest,
                softest_eigenvalue: eig,
                unloaded_softest_eigenvalue: eig0,
                softest_mode_share: share,
            });
        }
    }
    let failure = result.err().map(|f| match &critical {
        Some(c) => format!(
            "the path reaches a limit or bifurcation point at lambda = {} (smallest eigenvalue \
             of the reduced tangent {:.3e}, {:.1e} of the unloaded one, mode x/y/z \
             {:.3}/{:.3}/{:.3}; {}); the last converged state is saved in {}; to continue past \
             it set \"factorization\": \"lu\" in the scene (load stepping then stays on the \
             primary path through a bifurcation) or, for a limit point, also \"steps\": \
             {{\"arc_length\": {{\"initial_length\": 0.05, \"lambda_end\": {}}}}}, and run \
             rkdms run SCENE --resume {}",
            c.lambda,
            c.softest_eigenvalue,
            c.softest_eigenvalue / c.unloaded_softest_eigenvalue,
            c.softest_mode_share[0],
            c.softest_mode_share[1],
            c.softest_mode_share[2],
            match c.lambda_indefinite {
                Some(l) => format!("the tangent is not positive definite at lambda = {l}"),
                None => format!("{}", f.reason),
            },
            state_path.display(),
            lambda_end,
            state_path.display()
        ),
        None => format!(
            "{f}; the last converged state (lambda = {}) is saved in {}",
            f.last_converged.lambda,
            state_path.display()
        ),
    });
    let times = &sys.inner.times;
    let summary = serde_json::json!({
        "title": scene.title,
        "analysis": "static",
        "basis": body.basis().name(),
        "quadrature": scene.basis.rule()?.to_string(),
        "dofs": full_dofs,
        "free_dofs": reduced_dofs,
        "constraint_rows": rows.len(),
        "converged": failure.is_none(),
        "failure": failure,
        "lambda_end": lambda_end,
        "levels": levels,
        "seconds": {
            "build": t_build.as_secs_f64(),
            "assembly": times.assembly.as_secs_f64(),
            "factorization": times.factorization.as_secs_f64(),
            "solve": times.solve.as_secs_f64(),
            "path": t_solve.elapsed().as_secs_f64(),
            "total": t_start.elapsed().as_secs_f64(),
        },
        "factorizations": times.factorizations,
        "factorization": scene.factorization,
        "critical_point": critical,
        "first_indefinite_lambda": sys.indefinite_lambdas.first(),
        "lu_fallbacks": sys.lu_fallbacks,
        "residuals": times.residuals,
        "output": opts.out.display().to_string(),
    });
    if let Some(f) = summary["failure"].as_str() {
        return Err(Error::Linalg(format!(
            "{f}\n(partial results in {})",
            opts.out.display()
        )));
    }
    Ok(summary)
}

/// Runs a static scene from the unloaded state.
pub fn run(scene: &StaticScene, opts: &RunOptions) -> Result<serde_json::Value> {
    if let Some(a) = &scene.accuracy {
        if opts.resume.is_some() {
            return Err(Error::Input(
                "resume: a scene with an accuracy block runs a mesh sequence and cannot resume                  one saved state; remove \"accuracy\" to resume a single mesh"
                    .into(),
            ));
        }
        return super::accuracy::run(scene, a, opts);
    }
    match &opts.resume {
        Some(p) => run_from(scene, opts, Some(&read_state(p)?)),
        None => run_from(scene, opts, None),
    }
}

/// Sizes of one set-up, from [`first_solve`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SetupSizes {
    pub dofs: usize,
    pub free_dofs: usize,
    pub elements: usize,
    pub points: usize,
    /// Mean nonzero functions per point.
    pub support: f64,
    /// Stored entries of the full stiffness pattern (both triangles).
    pub nnz: usize,
    /// Largest control-point displacement of the first linear solve (a finite answer, not a result).
    pub max_abs_u: f64,
    /// Bytes of the basis table's arrays and of one precomputed reference point.
    pub table_bytes: usize,
    pub ref_point_bytes: usize,
    /// Constraint elimination: components, the largest one's DOFs, rank, stored entries of T.
    pub constraint_components: usize,
    pub largest_component_dofs: usize,
    pub constraint_rank: usize,
    pub t_nnz: usize,
}

/// The set-up of a static scene up to its first linear solve from the unloaded state, stage by
/// stage (those of [`build_body_staged`], then "constraints+loads", "static system", and the
/// solve: "tangent+factorization" and "solve"). `rkdms bench shell` measures it.
pub fn first_solve(scene: &StaticScene, base: &Path, stages: &mut Stages) -> Result<SetupSizes> {
    let body = build_body_staged(
        &scene.mesh,
        &scene.map,
        &scene.basis,
        &scene.material,
        scene.control_points,
        base,
        stages,
    )?;
    let rows = constraint_rows(&body, &scene.constraints)?;
    let loads = load_vector(&body, &scene.material, &scene.loads)?;
    stages.mark("constraints+loads");
    let mut sys = ShellStatic::new(&body.model, &rows, loads.f)?;
    sys.follower_pressure = loads.follower;
    sys.edge_moment = loads.moment;
    stages.mark("static system");
    let u0 = vec![0.0; sys.dim()];
    sys.factor_tangent(&u0, 0.0)?;
    stages.mark("tangent+factorization");
    let mut b = vec![0.0; sys.dim()];
    sys.load_vector(&u0, &mut b)?;
    sys.solve(&mut b)?;
    stages.mark("solve");
    let t = &body.model.table;
    let st = sys.elim.stats();
    Ok(SetupSizes {
        dofs: body.model.num_dofs(),
        free_dofs: sys.dim(),
        elements: t.num_elements(),
        points: t.num_points(),
        support: t.mean_support(),
        nnz: body.model.pattern().nnz(),
        // Of the control points (the reduced coordinates depend on the null-space basis).
        max_abs_u: sys
            .positions(&b)
            .iter()
            .zip(&body.model.x0)
            .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
            .fold(0.0, f64::max),
        table_bytes: t.bytes(),
        ref_point_bytes: std::mem::size_of::<RefPoint>(),
        constraint_components: st.num_components,
        largest_component_dofs: st.largest_component_dofs,
        constraint_rank: st.rank,
        t_nnz: sys.elim.t().compute_nnz(),
    })
}

/// Reads a state written by an earlier run.
pub fn read_state(path: &Path) -> Result<SavedState> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::output::io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| super::json_error(&path.display().to_string(), &e))
}

/// The constraints must remove every rigid-body mode: the unloaded tangent must be positive
/// definite. A singular tangent is reported as a constraint problem, not a solver failure.
fn check_no_rigid_modes(sys: &mut ShellStatic) -> Result<()> {
    let u = vec![0.0; sys.dim()];
    sys.factor_tangent(&u, 0.0).map_err(|e| {
        Error::Input(format!(
            "constraints: the unloaded stiffness is singular ({e}); the constraints leave a \
             rigid-body or mechanism mode free"
        ))
    })
}
