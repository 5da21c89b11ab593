//! Scene pieces shared by static and dynamic scenes, and the builder from them to a shell model.
//!
//! Units are the scene's own (SI for the double pendulum, the paper's non-dimensional units for
//! the static benchmarks); nothing here converts.

use crate::basis::Basis;
use crate::basis::knots::KnotParams;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::mesh::generate::{self, Diagonal, TriangleSplit};
use crate::quadrature::Rule;
use crate::shell::assumed::MembraneStrain;
use crate::shell::discretisation::{BasisKind, Built, Config};
use crate::shell::geometry::{self, SurfaceMap};
use crate::shell::model::ShellModel;
use crate::shell::{MembraneLaw, ShellMaterial};
use crate::stages::Stages;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The parametric mesh.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MeshSpec {
    /// `nx × ny` cells, each split into two triangles; tags bottom/right/top/left.
    Rectangle {
        nx: usize,
        ny: usize,
        #[serde(default)]
        origin: [f64; 2],
        size: [f64; 2],
        #[serde(default)]
        diagonal: DiagonalSpec,
    },
    /// The triangle (0,0), (side,0), (side,side) split into `6 n²` triangles (the octant
    /// reference domain); tags bottom/right/diagonal.
    Triangle {
        n: usize,
        side: f64,
        #[serde(default)]
        split: SplitSpec,
    },
    /// Quarter plate with a circular hole (structured pentagon mesh, `n` even);
    /// tags hole/bottom/right/top/left.
    PlateWithHole { n: usize, radius: f64, side: f64 },
    /// A mesh file (format of `mesh::io`), relative to the scene file.
    File { path: String },
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiagonalSpec {
    #[default]
    Slash,
    Backslash,
    /// Union jack: "/" and "\\" alternating like a chessboard (no preferred diagonal).
    Alternating,
    /// Both diagonals: four triangles per cell around a centre vertex.
    Crossed,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitSpec {
    #[default]
    SixTriangles,
    ThreeQuads,
}

impl MeshSpec {
    pub fn build(&self, base: &Path) -> Result<Mesh> {
        match self {
            MeshSpec::Rectangle {
                nx,
                ny,
                origin,
                size,
                diagonal,
            } => generate::rectangle(
                *nx,
                *ny,
                origin[0],
                origin[1],
                size[0],
                size[1],
                match diagonal {
                    DiagonalSpec::Slash => Diagonal::Slash,
                    DiagonalSpec::Backslash => Diagonal::Backslash,
                    DiagonalSpec::Alternating => Diagonal::Alternating,
                    DiagonalSpec::Crossed => Diagonal::Crossed,
                },
            ),
            MeshSpec::Triangle { n, side, split } => generate::triangle_domain(
                *n,
                *side,
                match split {
                    SplitSpec::SixTriangles => TriangleSplit::SixTriangles,
                    SplitSpec::ThreeQuads => TriangleSplit::ThreeQuads,
                },
            ),
            MeshSpec::PlateWithHole { n, radius, side } => {
                Ok(generate::plate_with_hole_structured(*n, *radius, *side)?.0)
            }
            MeshSpec::File { path } => crate::mesh::io::read_mesh(&base.join(path)),
        }
    }
}

/// The map from the parametric plane to the reference mid-surface (see `shell::geometry`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MapSpec {
    /// r = origin + scale (ξ, η, 0).
    Plane {
        #[serde(default)]
        origin: [f64; 3],
        #[serde(default = "one")]
        scale: f64,
    },
    /// r = (R sin(ξ/R), η, R cos(ξ/R)).
    Cylinder { radius: f64 },
    /// Spherical patch, polar angle θ = ξ/R ∈ [θ0, θ1], azimuth φ = η/R ∈ [φ0, φ1] (degrees).
    SphereRect {
        radius: f64,
        theta_deg: [f64; 2],
        phi_deg: [f64; 2],
    },
    /// Octant of a sphere on the triangle (0,0), (πR/2, 0), (πR/2, πR/2) (paper Eq. 41).
    Octant { radius: f64 },
    /// The plane in polar coordinates: r = origin + (ξ cos(η/c), ξ sin(η/c), 0), ξ the radius,
    /// η the arc length at the radius c = `reference_radius`. A rectangle [r0, r1] × [c φ0, c φ1]
    /// (r0 > 0) gives the annulus or sector; its tags: left = inner circle, right = outer,
    /// bottom = the radial edge at φ0, top = the one at φ1.
    Polar {
        #[serde(default)]
        origin: [f64; 3],
        reference_radius: f64,
    },
    /// Control points read from a text file (relative to the scene): one `x y z` line per node,
    /// vertices first, then edges, in the mesh's numbering; `#` starts a comment. Static runs
    /// write their final configuration in this format (`final_control_points.txt`).
    ControlPointsFile { path: String },
}

fn one() -> f64 {
    1.0
}

impl MapSpec {
    /// The analytic map (an error for [`MapSpec::ControlPointsFile`], which has none).
    pub fn build(&self) -> Result<Box<dyn SurfaceMap + Send>> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(Error::Input(format!(
                    "map: {name} = {v} must be positive and finite"
                )))
            }
        };
        Ok(match self {
            MapSpec::Plane { origin, scale } => Box::new(geometry::Plane {
                origin: *origin,
                scale: pos("scale", *scale)?,
            }),
            MapSpec::Cylinder { radius } => Box::new(geometry::Cylinder {
                radius: pos("radius", *radius)?,
            }),
            MapSpec::SphereRect {
                radius,
                theta_deg,
                phi_deg,
            } => Box::new(geometry::SphereRect {
                radius: pos("radius", *radius)?,
                theta0: theta_deg[0].to_radians(),
                theta1: theta_deg[1].to_radians(),
                phi0: phi_deg[0].to_radians(),
                phi1: phi_deg[1].to_radians(),
            }),
            MapSpec::Octant { radius } => Box::new(geometry::Octant {
                radius: pos("radius", *radius)?,
            }),
            MapSpec::Polar {
                origin,
                reference_radius,
            } => Box::new(geometry::Polar {
                origin: *origin,
                reference_radius: pos("reference_radius", *reference_radius)?,
            }),
            MapSpec::ControlPointsFile { path } => {
                return Err(Error::Input(format!(
                    "map: control points from '{path}' have no analytic map"
                )));
            }
        })
    }
}

/// Reads control points written by [`write_control_points`] (or by hand).
pub fn read_control_points(path: &Path, expected: usize) -> Result<Vec<[f64; 3]>> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: origin.clone(),
        msg: e.to_string(),
    })?;
    let mut out = Vec::with_capacity(expected);
    for (i, line) in text.lines().enumerate() {
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let v: Vec<&str> = body.split_whitespace().collect();
        let parsed: Vec<f64> = v.iter().filter_map(|w| w.parse().ok()).collect();
        if v.len() != 3 || parsed.len() != 3 || !parsed.iter().all(|x| x.is_finite()) {
            return Err(Error::Input(format!(
                "{origin}:{}: expected three finite numbers 'x y z', found '{body}'",
                i + 1
            )));
        }
        out.push([parsed[0], parsed[1], parsed[2]]);
    }
    if out.len() != expected {
        return Err(Error::Input(format!(
            "{origin}: {} control points for a mesh with {expected} nodes (vertices + edges)",
            out.len()
        )));
    }
    Ok(out)
}

/// Writes control points, one `x y z` line per node, in round-trip precision.
pub fn write_control_points(path: &Path, x: &[[f64; 3]]) -> Result<()> {
    let mut s = String::from("# rkdms control points: x y z per node (vertices, then edges)\n");
    for p in x {
        s.push_str(&format!("{:?} {:?} {:?}\n", p[0], p[1], p[2]));
    }
    std::fs::write(path, s).map_err(|e| Error::Io {
        path: path.display().to_string(),
        msg: e.to_string(),
    })
}

/// Basis and quadrature. Omitted fields take the study's defaults (DMS, ρ = 0.4, cells-deg2).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BasisSpec {
    #[serde(default = "default_kind")]
    pub kind: BasisKind,
    /// Knot offset ρ as a fraction of the shortest incident edge (DMS and RKDMS only).
    #[serde(default)]
    pub knot_offset: Option<f64>,
    /// Quadrature rule name (`cells-deg2`, `paper`, `gauss-deg4`, `sub3-deg2`, …).
    #[serde(default)]
    pub quadrature: Option<String>,
    /// Membrane strain: `exact` (default), `regge1`, `l2-p1` or `l2-p0`
    /// ([`crate::shell::assumed`]).
    #[serde(default)]
    pub membrane_strain: MembraneStrain,
    /// α of the stabilized assumed strain (`regge1-stab` defaults to
    /// [`crate::shell::assumed::STABILIZATION_ALPHA`]; also accepted with `regge1` and `l2-p1`).
    #[serde(default)]
    pub membrane_stabilization: Option<f64>,
}

fn default_kind() -> BasisKind {
    BasisKind::Dms
}

impl Default for BasisSpec {
    fn default() -> Self {
        BasisSpec {
            kind: default_kind(),
            knot_offset: None,
            quadrature: None,
            membrane_strain: MembraneStrain::default(),
            membrane_stabilization: None,
        }
    }
}

impl BasisSpec {
    /// The stabilization α the body uses: the key, else the variant's default.
    pub fn stabilization(&self) -> Option<f64> {
        self.membrane_stabilization
            .or(self.membrane_strain.default_stabilization())
    }
    pub fn rule(&self) -> Result<Rule> {
        match &self.quadrature {
            Some(q) => q.parse(),
            None => Ok(self.membrane_strain.default_rule()),
        }
    }
    pub fn build(&self, mesh: Mesh) -> Result<Built> {
        let offset = self.knot_offset.unwrap_or(KnotParams::default().offset);
        if !(offset.is_finite() && offset > 0.0 && offset < 0.5) {
            return Err(Error::Input(format!(
                "basis: knot_offset = {offset} must lie in (0, 0.5)"
            )));
        }
        let cfg = Config {
            membrane: self.membrane_strain,
            basis: self.kind,
            offset,
            quadrature: self.rule()?,
        };
        Built::new(&cfg, mesh)
    }
}

/// Elastic shell material: plane-stress resultants, St. Venant-Kirchhoff unless
/// `membrane_law` says `hencky` (logarithmic membrane strain, see [`MembraneLaw`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Young's modulus E.
    pub young: f64,
    /// Poisson's ratio ν ∈ (−1, 0.5).
    pub poisson: f64,
    /// Thickness h.
    pub thickness: f64,
    /// Mass density ρ (per unit volume); needed by dynamics and self-weight only.
    #[serde(default)]
    pub density: Option<f64>,
    /// `svk` (default, the paper's) or `hencky`.
    #[serde(default)]
    pub membrane_law: MembraneLaw,
}

impl MaterialSpec {
    pub fn build(&self) -> Result<ShellMaterial> {
        if let Some(r) = self.density
            && !(r.is_finite() && r > 0.0)
        {
            return Err(Error::Input(format!(
                "material: density = {r} must be positive and finite"
            )));
        }
        Ok(
            ShellMaterial::new(self.young, self.poisson, self.thickness)?
                .with_membrane_law(self.membrane_law),
        )
    }
}

/// How the control points of the reference surface are obtained.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlPoints {
    /// L² projection of the map (values only; robust at singular points such as the octant pole).
    #[default]
    L2,
    /// Blossom quasi-interpolant (exact for quadratic maps).
    QuasiInterpolant,
}

/// One discretised shell body: basis, table and model.
pub struct Body {
    pub basis: Built,
    pub model: ShellModel,
}

/// Builds mesh → basis → table → control points → model. The L² fit uses an exact cell rule
/// (`cells-deg4`) for DMS and Bézier, and the body's own rule for RKDMS.
pub fn build_body(
    mesh: &MeshSpec,
    map: &MapSpec,
    basis: &BasisSpec,
    material: &MaterialSpec,
    control_points: ControlPoints,
    base: &Path,
) -> Result<Body> {
    build_body_staged(
        mesh,
        map,
        basis,
        material,
        control_points,
        base,
        &mut Stages::disabled(),
    )
}

/// [`build_body`] with the time and memory of each stage recorded in `stages` ("mesh+basis",
/// "table", "geometry", "model").
pub fn build_body_staged(
    mesh: &MeshSpec,
    map: &MapSpec,
    basis: &BasisSpec,
    material: &MaterialSpec,
    control_points: ControlPoints,
    base: &Path,
    stages: &mut Stages,
) -> Result<Body> {
    let material = material.build()?;
    let mesh = mesh.build(base)?;
    let built = basis.build(mesh)?;
    stages.mark("mesh+basis");
    let rule = basis.rule()?;
    let table = built.table(&rule)?;
    stages.mark("table");
    if let MapSpec::ControlPointsFile { path } = map {
        let x0 = read_control_points(&base.join(path), built.basis().num_functions())?;
        stages.mark("geometry");
        let model = ShellModel::new(table, x0, material)?
            .with_assumed_membrane(basis.membrane_strain, basis.stabilization(), built.basis())
            .map_err(|e| Error::Input(format!("basis: {e}")))?;
        stages.mark("model");
        return Ok(Body {
            basis: built,
            model,
        });
    }
    let surface = map.build()?;
    let x0 = match control_points {
        ControlPoints::QuasiInterpolant => geometry::control_points_qi(built.basis(), &*surface),
        ControlPoints::L2 => {
            let fit_rule = match built {
                Built::Rk(_) if rule.hessian_projection().is_none() => rule,
                _ => Rule::Cells { degree: 4 },
            };
            if fit_rule == rule {
                geometry::control_points_l2(built.basis(), &table, &*surface)?
            } else {
                geometry::control_points_l2_rule(built.basis(), &fit_rule, &*surface)?
            }
        }
    };
    stages.mark("geometry");
    let model = ShellModel::new(table, x0, material)?
        .with_assumed_membrane(basis.membrane_strain, basis.stabilization(), built.basis())
        .map_err(|e| Error::Input(format!("basis: {e}")))?;
    stages.mark("model");
    Ok(Body {
        basis: built,
        model,
    })
}

impl Body {
    pub fn basis(&self) -> &dyn Basis {
        self.basis.basis()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_body_builds_with_defaults_and_bad_material_is_named() {
        let mesh: MeshSpec =
            serde_json::from_str(r#"{"rectangle": {"nx": 2, "ny": 2, "size": [1.0, 1.0]}}"#)
                .unwrap();
        let map: MapSpec = serde_json::from_str(r#"{"plane": {}}"#).unwrap();
        let mat: MaterialSpec =
            serde_json::from_str(r#"{"young": 1.0, "poisson": 0.3, "thickness": 0.1}"#).unwrap();
        let body = build_body(
            &mesh,
            &map,
            &BasisSpec::default(),
            &mat,
            ControlPoints::L2,
            Path::new("."),
        )
        .unwrap();
        assert_eq!(body.model.num_dofs(), 3 * (9 + 16));
        assert!(body.model.x0.iter().all(|p| p[2].abs() < 1e-14));
        let bad = MaterialSpec {
            thickness: -1.0,
            ..mat
        };
        let e = bad.build().err().unwrap().to_string();
        assert!(e.contains("thickness"), "{e}");
        let e = serde_json::from_str::<MeshSpec>(
            r#"{"rectangle": {"nx": 2, "ny": 2, "size": [1.0, 1.0], "nz": 3}}"#,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("nz"), "{e}");
    }

    #[test]
    fn membrane_law_key() {
        let parse = |law: &str| {
            serde_json::from_str::<MaterialSpec>(&format!(
                r#"{{"young": 1.0, "poisson": 0.3, "thickness": 0.1, "membrane_law": "{law}"}}"#
            ))
        };
        for (name, law) in [
            ("svk", MembraneLaw::SaintVenantKirchhoff),
            ("biot", MembraneLaw::Biot),
            ("hencky", MembraneLaw::Hencky),
        ] {
            assert_eq!(parse(name).unwrap().build().unwrap().membrane_law(), law);
            assert_eq!(name.parse::<MembraneLaw>().unwrap(), law);
            assert_eq!(law.to_string(), name);
        }
        let e = parse("neo_hooke").err().unwrap().to_string();
        assert!(e.contains("neo_hooke") && e.contains("hencky"), "{e}");
        let e = "neo_hooke"
            .parse::<MembraneLaw>()
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("neo_hooke") && e.contains("biot"), "{e}");
    }
}
