//! One error type for the library. Every variant names what went wrong and where
//! (element, vertex, file, key), so a caller never has to guess.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// A mesh is unusable: degenerate/inverted triangle, non-manifold edge, bad index.
    #[error("mesh: {0}")]
    Mesh(String),
    /// Knot-cloud construction or admissibility failed (names the vertex or triangle).
    #[error("knot net: {0}")]
    Knots(String),
    /// A basis could not be evaluated at a point (outside the domain, singular moment matrix, ...).
    #[error("basis: {0}")]
    Basis(String),
    /// A quadrature rule was requested with invalid parameters.
    #[error("quadrature: {0}")]
    Quadrature(String),
    /// A linear solve failed (not positive definite, inconsistent constraints, ...).
    #[error("linear algebra: {0}")]
    Linalg(String),
    /// Invalid user input (CLI argument, parameter value).
    #[error("input: {0}")]
    Input(String),
    /// File input/output with the path that failed.
    #[error("{path}: {msg}")]
    Io { path: String, msg: String },
}

pub type Result<T> = std::result::Result<T, Error>;
