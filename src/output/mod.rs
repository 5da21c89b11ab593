//! Result files: VTK surfaces and series for ParaView, CSV tables, and a sampler that turns
//! control points into a displayable triangulation of the deformed surface.
//!
//! VTK XML (`.vtu`, `.pvd`) is written by hand: the two formats are a few lines of ASCII XML and
//! the only VTK crate (vtkio 0.7) is a release candidate; a round-trip test keeps ours honest.

pub mod csv;
pub mod sampler;
pub mod vtk;

pub use csv::CsvWriter;
pub use sampler::SurfaceSampler;
pub use vtk::{PointField, Pvd, write_vtu};

use crate::error::Error;

/// An I/O error tagged with the path it concerns.
pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}
