//! The discretisation of a shell body: which basis (RKDMS, DMS, Bézier), its knot offset, the
//! quadrature rule and the membrane strain, and the basis built from it. Below `scene`, `cases`
//! and `study`, which all choose one.

use crate::basis::Basis;
use crate::basis::bezier::Bezier;
use crate::basis::dms::Dms;
use crate::basis::knots::KnotParams;
use crate::basis::rk::Rk;
use crate::basis::table::BasisTable;
use crate::error::Result;
use crate::mesh::Mesh;
use crate::quadrature::Rule;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BasisKind {
    Rkdms,
    Dms,
    Bezier,
}

impl BasisKind {
    pub fn name(self) -> &'static str {
        match self {
            BasisKind::Rkdms => "rkdms",
            BasisKind::Dms => "dms",
            BasisKind::Bezier => "bezier",
        }
    }
}

/// One configuration of the study.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    pub basis: BasisKind,
    /// Knot offset ρ (ignored by Bézier, reported as 0).
    pub offset: f64,
    pub quadrature: Rule,
    /// Membrane strain of the shell cases (the plate problems of the study ignore it).
    #[serde(skip_serializing_if = "is_exact")]
    pub membrane: crate::shell::assumed::MembraneStrain,
}

fn is_exact(m: &crate::shell::assumed::MembraneStrain) -> bool {
    *m == crate::shell::assumed::MembraneStrain::Exact
}

impl Config {
    /// `quadrature` by name (`paper`, `cells-deg2`, …); panics on a bad name (for literals).
    pub fn new(basis: BasisKind, offset: f64, quadrature: &str) -> Config {
        Config {
            membrane: crate::shell::assumed::MembraneStrain::Exact,
            basis,
            offset,
            quadrature: quadrature.parse().expect("valid quadrature name"),
        }
    }
    pub fn label(&self) -> String {
        match self.basis {
            BasisKind::Bezier => format!("bezier {}", self.quadrature),
            b => format!(
                "{} ρ={:.0}% {}",
                b.name(),
                100.0 * self.offset,
                self.quadrature
            ),
        }
    }
}

/// A basis built on a mesh, with its RK view when it is RKDMS.
pub enum Built {
    Rk(Rk),
    Dms(Dms),
    Bezier(Bezier),
}

impl Built {
    pub fn new(cfg: &Config, mesh: Mesh) -> Result<Built> {
        let kp = KnotParams {
            offset: cfg.offset,
            ..Default::default()
        };
        Ok(match cfg.basis {
            BasisKind::Rkdms => Built::Rk(Rk::new(Dms::new(mesh, &kp)?)),
            BasisKind::Dms => Built::Dms(Dms::new(mesh, &kp)?),
            BasisKind::Bezier => Built::Bezier(Bezier::new(mesh)),
        })
    }
    pub fn basis(&self) -> &dyn Basis {
        match self {
            Built::Rk(b) => b,
            Built::Dms(b) => b,
            Built::Bezier(b) => b,
        }
    }
    pub fn rk(&self) -> Option<&Rk> {
        match self {
            Built::Rk(b) => Some(b),
            _ => None,
        }
    }
    pub fn table(&self, rule: &Rule) -> Result<BasisTable> {
        BasisTable::build(self.basis(), self.rk(), rule)
    }
}
