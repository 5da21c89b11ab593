//! Dynamic scenes (`"analysis": "dynamic"`): shell bodies with rigid placements, spherical
//! joints, gravity along −z, named output points and the generalized-α settings.
//!
//! Units SI. Parametric points are given either absolutely (`{"param": [ξ, η]}`) or as fractions
//! of the body's parametric bounding box (`{"fraction": [s, t]}`), so that a change of radius or
//! mesh keeps their meaning. A placement rotates the reference body (a matrix, or the rotation
//! that maps three of its points onto a similar target triangle) and moves an anchor point of it
//! to a position or onto an already placed point of an earlier body.

use super::common::{BasisSpec, ControlPoints, MapSpec, MaterialSpec, MeshSpec};
use crate::error::{Error, Result};
use crate::integrator::{Adaptive, NewtonOptions, Scheme};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicScene {
    /// Must be `"dynamic"`.
    pub analysis: String,
    pub bodies: Vec<BodySpec>,
    #[serde(default)]
    pub joints: Vec<JointSpec>,
    /// Gravitational acceleration magnitude (m/s²), along −z.
    #[serde(default = "d_gravity")]
    pub gravity: f64,
    /// Named points; `A`, `B`, `C`, `D` are required by the simulation API (A must be the point of
    /// a ground joint: the pivot).
    pub points: std::collections::BTreeMap<String, PointSpec>,
    pub integrator: Box<IntegratorSpec>,
    #[serde(default)]
    pub output: OutputSpec,
    /// How the model, mesh and step are chosen: `"fixed"` (default: the scene's own bodies and
    /// step) or `{"auto": {...}}` (a stated position tolerance picks them, issue 16; the
    /// runner is `dynamics::fidelity`).
    #[serde(default, skip_serializing_if = "Fidelity::is_fixed")]
    pub fidelity: Fidelity,
}

/// The `fidelity` block of a dynamic scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Fidelity {
    /// The scene's mesh levels and step as given.
    #[default]
    Fixed,
    /// The cheapest of rigid bodies, flexible shells at the candidate mesh levels and steps
    /// whose estimated error in the position of D stays below the tolerance over the horizon.
    Auto(AutoFidelity),
}

impl Fidelity {
    pub fn is_fixed(&self) -> bool {
        *self == Fidelity::Fixed
    }
}

/// Settings of `"fidelity": {"auto": {...}}` (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoFidelity {
    /// Tolerance on the position of D (m): max over the horizon of |x_D − x_D,true|.
    pub position_tolerance: f64,
    /// The time span the tolerance holds over (s); default the scene's `t_end`.
    #[serde(default)]
    pub horizon: Option<f64>,
    /// Candidate mesh levels n (n × n × 6 triangles per octant body), coarse to fine; the
    /// finest one is the most the runner may afford.
    #[serde(default = "d_levels")]
    pub levels: Vec<usize>,
    /// Consider rigid bodies (default true).
    #[serde(default = "d_true")]
    pub rigid: bool,
    /// The share of the tolerance the step error may take (the rest is the mesh's).
    #[serde(default = "d_step_fraction")]
    pub step_fraction: f64,
    /// Interval at which trajectories are compared (s).
    #[serde(default = "d_sample")]
    pub sample: f64,
    /// Length of the short flexible run that estimates the rigid model's error (s).
    #[serde(default = "d_window")]
    pub rigid_window: f64,
}

fn d_levels() -> Vec<usize> {
    vec![2, 4]
}
fn d_step_fraction() -> f64 {
    0.25
}
fn d_sample() -> f64 {
    0.01
}
fn d_window() -> f64 {
    0.1
}

impl AutoFidelity {
    /// The horizon of the tolerance (s).
    pub fn horizon(&self, t_end: f64) -> f64 {
        self.horizon.unwrap_or(t_end)
    }

    /// Ranges serde cannot check; errors name the key and the value.
    pub fn validate(&self, t_end: f64) -> Result<()> {
        let k = |name: &str| format!("fidelity.auto.{name}");
        check(
            &k("position_tolerance"),
            self.position_tolerance,
            self.position_tolerance > 0.0,
            "must be a positive and finite length (m)",
        )?;
        let h = self.horizon(t_end);
        check(
            &k("horizon"),
            h,
            h > 0.0,
            "must be positive and finite (s; default integrator.t_end)",
        )?;
        check(
            &k("step_fraction"),
            self.step_fraction,
            self.step_fraction > 0.0 && self.step_fraction < 1.0,
            "must lie in (0, 1)",
        )?;
        check(
            &k("sample"),
            self.sample,
            self.sample > 0.0 && self.sample <= h,
            "must be positive and at most the horizon",
        )?;
        check(
            &k("rigid_window"),
            self.rigid_window,
            self.rigid_window > 0.0,
            "must be positive and finite (s)",
        )?;
        if self.levels.is_empty()
            || self.levels.windows(2).any(|w| w[0] >= w[1])
            || self.levels.iter().any(|n| !(1..=64).contains(n))
        {
            return Err(Error::Input(format!(
                "{} = {:?}: must be a non-empty, strictly increasing list of mesh levels in 1..=64",
                k("levels"),
                self.levels
            )));
        }
        Ok(())
    }
}

fn d_gravity() -> f64 {
    9.81
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    pub name: String,
    pub mesh: MeshSpec,
    pub map: MapSpec,
    #[serde(default)]
    pub basis: BasisSpec,
    /// Material; `density` (kg/m³) is required.
    pub material: MaterialSpec,
    #[serde(default)]
    pub control_points: ControlPoints,
    /// Quadrature rule of the mass integral (default `cells-deg4` for cell rules, else the
    /// stiffness rule, so that the mass fits the stiffness pattern).
    #[serde(default)]
    pub mass_quadrature: Option<String>,
    #[serde(default)]
    pub placement: Option<PlacementSpec>,
}

/// A parametric point of a body.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Param {
    Param([f64; 2]),
    /// Fractions of the parametric bounding box: origin + s·width, + t·height.
    Fraction([f64; 2]),
}

/// A point of a named body.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PointSpec {
    pub body: String,
    pub at: Param,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementSpec {
    pub rotation: RotationSpec,
    /// The point of this body that is moved to `to`.
    pub anchor: Param,
    pub to: TargetSpec,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RotationSpec {
    /// Row-major proper orthogonal matrix.
    Matrix([[f64; 3]; 3]),
    /// The rotation taking the exact mapped positions of three body points onto a similar
    /// triangle `to` (any scale and position; only its shape and orientation matter).
    Points { from: [Param; 3], to: [[f64; 3]; 3] },
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetSpec {
    Position([f64; 3]),
    /// A point of an earlier (already placed) body.
    Point(PointSpec),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum JointSpec {
    /// Spherical joint of a body point to ground; `position` defaults to the point's initial
    /// position.
    Ground {
        point: PointSpec,
        #[serde(default)]
        position: Option<[f64; 3]>,
    },
    /// Spherical joint between points of two bodies.
    Bodies { a: PointSpec, b: PointSpec },
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSpec {
    /// Spectral radius at infinite step, in [0, 1] (default 0.9, dynamics notes §6).
    #[serde(default = "d_rho")]
    pub rho_inf: f64,
    /// Maximum internal step (s).
    pub step: f64,
    /// End time of `rkdms run` (s).
    pub t_end: f64,
    #[serde(default)]
    pub newton: NewtonOptions,
    /// Adaptive step control (absent: fixed steps of at most `step`).
    #[serde(default)]
    pub adaptive: Option<Adaptive>,
    /// `generalized_alpha` (default) or `energy_conserving` (discrete gradient, no numerical
    /// dissipation, `rho_inf` unused).
    #[serde(default)]
    pub scheme: Scheme,
}

fn d_rho() -> f64 {
    0.9
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Time-series CSV (`series.csv`).
    #[serde(default = "d_true")]
    pub csv: bool,
    /// Write a VTK frame every k steps (0: none).
    #[serde(default = "d_vtk_every")]
    pub vtk_every: usize,
    /// Subdivision level of the display triangulation.
    #[serde(default = "d_vtk_level")]
    pub vtk_level: u32,
    /// z_D(t) and energy charts (PNG + SVG).
    #[serde(default = "d_true")]
    pub plots: bool,
}

fn d_true() -> bool {
    true
}
fn d_vtk_every() -> usize {
    20
}
fn d_vtk_level() -> u32 {
    2
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            csv: true,
            vtk_every: d_vtk_every(),
            vtk_level: d_vtk_level(),
            plots: true,
        }
    }
}

/// Parameter overrides (None keeps the scene's value); applied to every body.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Overrides {
    pub young: Option<f64>,
    pub poisson: Option<f64>,
    pub density: Option<f64>,
    pub radius: Option<f64>,
    pub thickness: Option<f64>,
    /// Magnitude (m/s²), along −z.
    pub gravity: Option<f64>,
    pub rho_inf: Option<f64>,
    pub max_step: Option<f64>,
    /// Relative Newton tolerance (`newton.rtol`).
    pub tolerance: Option<f64>,
    /// n of the n×n×6 triangle mesh of every body.
    pub mesh_level: Option<usize>,
    /// Initial position of the pivot A (m): the whole system is translated rigidly from the
    /// scene's explicit pivot (ground joint `position`) to this one.
    #[serde(default)]
    pub pivot: Option<[f64; 3]>,
}

fn check(name: &str, v: f64, ok: bool, what: &str) -> Result<()> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(Error::Input(format!("{name} = {v}: {what}")))
    }
}

impl DynamicScene {
    /// Applies `o` to every body and the integrator, then validates the scene.
    pub fn apply(&mut self, o: &Overrides) -> Result<()> {
        if let Some(v) = o.young {
            check("young", v, v > 0.0, "must be positive and finite")?;
        }
        if let Some(v) = o.poisson {
            check("poisson", v, v > -1.0 && v < 0.5, "must lie in (-1, 0.5)")?;
        }
        for (k, v) in [
            ("density", o.density),
            ("radius", o.radius),
            ("thickness", o.thickness),
            ("max_step", o.max_step),
            ("tolerance", o.tolerance),
        ] {
            if let Some(v) = v {
                check(k, v, v > 0.0, "must be positive and finite")?;
            }
        }
        if let Some(v) = o.gravity {
            check("gravity", v, true, "must be finite")?;
        }
        if let Some(v) = o.rho_inf {
            check("rho_inf", v, (0.0..=1.0).contains(&v), "must lie in [0, 1]")?;
        }
        if let Some(n) = o.mesh_level
            && !(1..=64).contains(&n)
        {
            return Err(Error::Input(format!(
                "mesh_level = {n}: must lie in 1..=64"
            )));
        }
        for b in &mut self.bodies {
            if let Some(v) = o.young {
                b.material.young = v;
            }
            if let Some(v) = o.poisson {
                b.material.poisson = v;
            }
            if let Some(v) = o.thickness {
                b.material.thickness = v;
            }
            if let Some(v) = o.density {
                b.material.density = Some(v);
            }
            if let Some(r) = o.radius {
                match &mut b.map {
                    MapSpec::Octant { radius } => {
                        *radius = r;
                        if let MeshSpec::Triangle { side, .. } = &mut b.mesh {
                            *side = std::f64::consts::FRAC_PI_2 * r;
                        }
                    }
                    MapSpec::Cylinder { radius } | MapSpec::SphereRect { radius, .. } => {
                        *radius = r
                    }
                    MapSpec::Plane { .. } => {}
                    MapSpec::Polar { .. } => {
                        return Err(Error::Input(format!(
                            "radius: body {} has a polar map, whose radii are those of its mesh",
                            b.name
                        )));
                    }
                    MapSpec::ControlPointsFile { path } => {
                        return Err(Error::Input(format!(
                            "radius: a body takes its geometry from '{path}' and has no radius"
                        )));
                    }
                }
            }
            if let Some(n) = o.mesh_level {
                match &mut b.mesh {
                    MeshSpec::Triangle { n: m, .. } => *m = n,
                    MeshSpec::Rectangle { nx, ny, .. } => {
                        *nx = n;
                        *ny = n;
                    }
                    _ => {
                        return Err(Error::Input(format!(
                            "mesh_level: body {} has no generated mesh to refine",
                            b.name
                        )));
                    }
                }
            }
        }
        if let Some(p) = o.pivot {
            self.move_pivot(p)?;
        }
        if let Some(v) = o.gravity {
            self.gravity = v;
        }
        if let Some(v) = o.rho_inf {
            self.integrator.rho_inf = v;
        }
        if let Some(v) = o.max_step {
            self.integrator.step = v;
        }
        if let Some(v) = o.tolerance {
            self.integrator.newton.rtol = v;
        }
        self.validate()
    }

    /// The values [`Self::apply`] would override, read from the scene: `Some` where every body
    /// has the same value (the radius of octant, cylinder and sphere maps; the mesh level of
    /// triangle meshes and of square rectangle meshes), `None` otherwise. Applying the result
    /// leaves the scene unchanged.
    pub fn parameters(&self) -> Overrides {
        fn common<T: PartialEq + Copy>(mut it: impl Iterator<Item = Option<T>>) -> Option<T> {
            let first = it.next()??;
            it.all(|x| x == Some(first)).then_some(first)
        }
        let b = &self.bodies;
        Overrides {
            young: common(b.iter().map(|b| Some(b.material.young))),
            poisson: common(b.iter().map(|b| Some(b.material.poisson))),
            density: common(b.iter().map(|b| b.material.density)),
            radius: common(b.iter().map(|b| match (&b.map, &b.mesh) {
                (MapSpec::Octant { radius }, MeshSpec::Triangle { side, .. }) => {
                    // `apply` ties the side to the radius.
                    (*side == std::f64::consts::FRAC_PI_2 * radius).then_some(*radius)
                }
                (MapSpec::Octant { .. }, _) => None,
                (MapSpec::Cylinder { radius } | MapSpec::SphereRect { radius, .. }, _) => {
                    Some(*radius)
                }
                _ => None,
            })),
            thickness: common(b.iter().map(|b| Some(b.material.thickness))),
            gravity: Some(self.gravity),
            rho_inf: Some(self.integrator.rho_inf),
            max_step: Some(self.integrator.step),
            tolerance: Some(self.integrator.newton.rtol),
            mesh_level: common(b.iter().map(|b| match &b.mesh {
                MeshSpec::Triangle { n, .. } => Some(*n),
                MeshSpec::Rectangle { nx, ny, .. } if nx == ny => Some(*nx),
                _ => None,
            })),
            pivot: self.pivot_position(),
        }
    }

    /// The explicit position of the ground joint at the named point A (m), if the scene gives
    /// one; without it the pivot is where the placed point A starts.
    pub fn pivot_position(&self) -> Option<[f64; 3]> {
        let a = self.points.get("A")?;
        self.joints.iter().find_map(|j| match j {
            JointSpec::Ground { point, position } if point == a => *position,
            _ => None,
        })
    }

    /// Translates the system rigidly so that the pivot A starts at `p`: explicit ground
    /// positions and the placement targets given as positions move by p − pivot; placements
    /// onto other bodies' points follow them.
    fn move_pivot(&mut self, p: [f64; 3]) -> Result<()> {
        if let Some(x) = p.iter().find(|x| !x.is_finite()) {
            return Err(Error::Input(format!("pivot = {p:?}: {x} is not finite")));
        }
        let old = self.pivot_position().ok_or_else(|| {
            Error::Input(
                "pivot: the scene gives no explicit position of the ground joint at A (joints[..].ground.position), so the system cannot be moved to another initial pivot".into(),
            )
        })?;
        if old == p {
            return Ok(());
        }
        let d = [p[0] - old[0], p[1] - old[1], p[2] - old[2]];
        for b in &mut self.bodies {
            match &mut b.placement {
                Some(PlacementSpec {
                    to: TargetSpec::Position(x),
                    ..
                }) => {
                    for i in 0..3 {
                        x[i] += d[i];
                    }
                }
                Some(_) => {}
                None => {
                    return Err(Error::Input(format!(
                        "pivot: body \"{}\" has no placement, so it cannot be moved with the pivot",
                        b.name
                    )));
                }
            }
        }
        let a = self.points.get("A").cloned();
        for j in &mut self.joints {
            if let JointSpec::Ground {
                point,
                position: Some(x),
            } = j
            {
                if Some(&*point) == a.as_ref() {
                    *x = p;
                } else {
                    for i in 0..3 {
                        x[i] += d[i];
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks values that serde cannot (ranges, names, required points).
    pub fn validate(&self) -> Result<()> {
        if self.analysis != "dynamic" {
            return Err(Error::Input(format!(
                "analysis = \"{}\": a dynamic scene needs \"dynamic\"",
                self.analysis
            )));
        }
        if self.bodies.is_empty() {
            return Err(Error::Input("bodies: at least one body is required".into()));
        }
        let it = &self.integrator;
        check(
            "integrator.rho_inf",
            it.rho_inf,
            (0.0..=1.0).contains(&it.rho_inf),
            "must lie in [0, 1]",
        )?;
        check(
            "integrator.step",
            it.step,
            it.step > 0.0,
            "must be positive and finite",
        )?;
        check(
            "integrator.t_end",
            it.t_end,
            it.t_end >= 0.0,
            "must be non-negative and finite",
        )?;
        check("gravity", self.gravity, true, "must be finite")?;
        it.newton.validate()?;
        if let Some(a) = &it.adaptive {
            a.validate()?;
        }
        if let Fidelity::Auto(a) = &self.fidelity {
            a.validate(it.t_end)?;
        }
        let mut names = std::collections::BTreeSet::new();
        for b in &self.bodies {
            if !names.insert(b.name.as_str()) {
                return Err(Error::Input(format!(
                    "bodies: duplicate body name \"{}\"",
                    b.name
                )));
            }
            match b.material.density {
                Some(r) => check(
                    &format!("bodies[{}].material.density", b.name),
                    r,
                    r > 0.0,
                    "must be positive and finite",
                )?,
                None => {
                    return Err(Error::Input(format!(
                        "bodies[{}].material: density is required in a dynamic scene",
                        b.name
                    )));
                }
            }
            let m = &b.material;
            check(
                &format!("bodies[{}].material.young", b.name),
                m.young,
                m.young > 0.0,
                "must be positive",
            )?;
            check(
                &format!("bodies[{}].material.poisson", b.name),
                m.poisson,
                m.poisson > -1.0 && m.poisson < 0.5,
                "must lie in (-1, 0.5)",
            )?;
            check(
                &format!("bodies[{}].material.thickness", b.name),
                m.thickness,
                m.thickness > 0.0,
                "must be positive",
            )?;
            if let (MapSpec::Octant { radius }, MeshSpec::Triangle { side, .. }) = (&b.map, &b.mesh)
            {
                let want = std::f64::consts::FRAC_PI_2 * radius;
                if (side - want).abs() > 1e-9 * want {
                    return Err(Error::Input(format!(
                        "bodies[{}]: triangle mesh side {side} must equal pi R / 2 = {want} for the octant map",
                        b.name
                    )));
                }
            }
        }
        let body_ok = |p: &PointSpec, ctx: &str| -> Result<()> {
            if names.contains(p.body.as_str()) {
                Ok(())
            } else {
                Err(Error::Input(format!("{ctx}: unknown body \"{}\"", p.body)))
            }
        };
        for (k, p) in &self.points {
            body_ok(p, &format!("points.{k}"))?;
        }
        for (i, j) in self.joints.iter().enumerate() {
            match j {
                JointSpec::Ground { point, position } => {
                    body_ok(point, &format!("joints[{i}].ground.point"))?;
                    if let Some(p) = position
                        && p.iter().any(|x| !x.is_finite())
                    {
                        return Err(Error::Input(format!(
                            "joints[{i}].ground.position {p:?} is not finite"
                        )));
                    }
                }
                JointSpec::Bodies { a, b } => {
                    body_ok(a, &format!("joints[{i}].bodies.a"))?;
                    body_ok(b, &format!("joints[{i}].bodies.b"))?;
                }
            }
        }
        Ok(())
    }
}
