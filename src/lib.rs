//! # rkdms
//!
//! Rotation-free Kirchhoff-Love shells on quadratic DMS-splines and their reproducing-kernel
//! correction (RKDMS, Chang, Tian & Hu, CMES 2023), with the baselines the paper compares against.
//!
//! Layers (the module layout follows the mathematics):
//! * [`mesh`]: planar triangulations of the parametric domain (generators, topology, file input).
//! * [`basis`]: simplex splines, knot clouds, DMS, RKDMS and Bézier bases behind one interface.
//! * [`quadrature`]: triangle rules, composite sub-triangle rules and knot-arrangement cells.
//! * [`linalg`]: sparsity patterns, sparse assembly, linear-constraint elimination, faer solves.
//! * [`plate`]: the linear acid tests on the basis (plane stress, Kirchhoff plate).
//! * [`shell`]: the Kirchhoff-Love shell point kernels (strains, St. Venant-Kirchhoff, energy,
//!   internal force and analytic tangent).
//! * [`solver`]: Newton, load stepping, arc length and displacement control on a narrow
//!   `StaticSystem` interface (used by the shell statics).
//! * [`scene`]: scene files (description and validation; static scenes solved here).
//! * [`dynamics`]: flexible multibody shells, the stepping API, dynamic scenes and fidelity.
//! * [`runner`]: `rkdms run` of either kind of scene.
//! * [`fmi`]: the FMI 2.0 / 3.0 co-simulation FMU of the double pendulum.
//! * [`study`]: the measurements that choose defaults, and benchmarks.

#![allow(clippy::needless_range_loop)] // index loops read closer to the formulas in numerical kernels

pub mod basis;
pub mod cases;
pub mod constraints;
pub mod dynamics;
pub mod error;
pub mod fmi;
pub mod geom;
pub mod integrator;
pub mod linalg;
pub mod mesh;
pub mod output;
pub mod plate;
pub mod plot;
pub mod quadrature;
pub mod rng;
pub mod runner;
pub mod scene;
pub mod shell;
pub mod solver;
pub mod stages;
pub mod study;

pub use error::{Error, Result};
