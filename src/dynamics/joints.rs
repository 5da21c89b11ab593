//! Spherical joints on translational DOFs: constant rows `G q = g`.
//!
//! A body point at parametric position p has the current position `x(p) = Σ_a N_a(p) x_a`
//! (plain DMS is C¹ and defined at every point, mesh vertices included), so a joint to ground
//! is `x(p) − x_g = 0` and a joint between bodies is `x₁(p₁) − x₂(p₂) = 0`: three rows each,
//! with constant coefficients. Multiplier sign (seed): the constraint force on the DOFs is
//! −Gᵀλ, so the force of the ground on the body at a ground joint is −λ (N).

use crate::basis::{Basis, BasisPoint};
use crate::error::{Error, Result};
use crate::geom::Vec2;

/// A material point of one body: basis weights at its parametric position.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyPoint {
    pub body: usize,
    pub param: [f64; 2],
    /// Nodes (body-local) and basis values N_a(p).
    pub nodes: Vec<u32>,
    pub weights: Vec<f64>,
}

impl BodyPoint {
    /// Evaluates the basis at `param`; a point outside the parametric domain is an error naming
    /// `what` (e.g. the joint).
    pub fn new(basis: &dyn Basis, body: usize, param: [f64; 2], what: &str) -> Result<BodyPoint> {
        if !(param[0].is_finite() && param[1].is_finite()) {
            return Err(Error::Input(format!(
                "{what}: parametric point ({}, {}) is not finite",
                param[0], param[1]
            )));
        }
        let p = Vec2::new(param[0], param[1]);
        let mesh = basis.mesh();
        let t = mesh.locate_closed(&p).map_err(|_| {
            Error::Input(format!(
                "{what}: parametric point ({}, {}) lies outside body {body}",
                param[0], param[1]
            ))
        })?;
        let mut x = p;
        if !basis.evaluable_on_edges() {
            // RKDMS: limit from inside the triangle (the moment matrix is singular on vertices).
            let [a, b, c] = mesh.triangle_points(t);
            let g = (a + b + c) / 3.0;
            x = p + 1e-4 * (g - p);
        }
        let mut bp = BasisPoint::default();
        basis.eval(t, &x, &mut bp)?;
        Ok(BodyPoint {
            body,
            param,
            nodes: bp.nodes,
            weights: bp.value,
        })
    }

    /// Current position from the body's DOF slice `q` (3 per node).
    pub fn position(&self, q: &[f64]) -> [f64; 3] {
        let mut x = [0.0; 3];
        for (&a, &w) in self.nodes.iter().zip(&self.weights) {
            for c in 0..3 {
                x[c] += w * q[3 * a as usize + c];
            }
        }
        x
    }

    /// Adds `f` (a point force, N) to the body's DOF slice of a global force vector.
    pub fn add_force(&self, f: [f64; 3], out: &mut [f64]) {
        for (&a, &w) in self.nodes.iter().zip(&self.weights) {
            for c in 0..3 {
                out[3 * a as usize + c] += w * f[c];
            }
        }
    }
}

/// A spherical joint.
#[derive(Clone, Debug, PartialEq)]
pub enum Joint {
    /// `x(p) = position` (the ground point may move: only `g` changes).
    Ground {
        point: BodyPoint,
        position: [f64; 3],
    },
    /// `x₁(p₁) = x₂(p₂)`.
    Bodies { a: BodyPoint, b: BodyPoint },
}

/// Sparse constant rows: `rows[j]` lists (global DOF, coefficient).
#[derive(Clone, Debug, Default)]
pub struct ConstraintRows {
    pub rows: Vec<Vec<(usize, f64)>>,
    pub rhs: Vec<f64>,
}

impl ConstraintRows {
    /// Builds the 3 rows per joint; `offsets[k]` is the first global DOF of body k.
    pub fn new(joints: &[Joint], offsets: &[usize]) -> ConstraintRows {
        let mut out = ConstraintRows::default();
        let push = |p: &BodyPoint, c: usize, sign: f64, row: &mut Vec<(usize, f64)>| {
            for (&a, &w) in p.nodes.iter().zip(&p.weights) {
                row.push((offsets[p.body] + 3 * a as usize + c, sign * w));
            }
        };
        for j in joints {
            for c in 0..3 {
                let mut row = Vec::new();
                match j {
                    Joint::Ground { point, position } => {
                        push(point, c, 1.0, &mut row);
                        out.rhs.push(position[c]);
                    }
                    Joint::Bodies { a, b } => {
                        push(a, c, 1.0, &mut row);
                        push(b, c, -1.0, &mut row);
                        out.rhs.push(0.0);
                    }
                }
                out.rows.push(row);
            }
        }
        out
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// `Φ = G q − g`.
    pub fn residual(&self, q: &[f64], phi: &mut [f64]) {
        for (j, row) in self.rows.iter().enumerate() {
            phi[j] = row.iter().map(|&(d, w)| w * q[d]).sum::<f64>() - self.rhs[j];
        }
    }

    /// `out += Gᵀ λ`.
    pub fn add_transpose(&self, lambda: &[f64], out: &mut [f64]) {
        for (row, &l) in self.rows.iter().zip(lambda) {
            for &(d, w) in row {
                out[d] += w * l;
            }
        }
    }

    /// Errors unless the rows are linearly independent (relative pivot 1e-10 in G Gᵀ):
    /// over-constraining joints (e.g. the same point joined twice) are named by joint index.
    pub fn check_independent(&self, n: usize) -> Result<()> {
        let m = self.len();
        if m == 0 {
            return Ok(());
        }
        let mut dense = vec![0.0; n];
        let mut ggt = nalgebra::DMatrix::<f64>::zeros(m, m);
        for i in 0..m {
            dense.iter_mut().for_each(|x| *x = 0.0);
            for &(d, w) in &self.rows[i] {
                dense[d] += w;
            }
            for j in 0..m {
                ggt[(i, j)] = self.rows[j].iter().map(|&(d, w)| w * dense[d]).sum();
            }
        }
        let eig = ggt.clone().symmetric_eigen();
        let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
        let (imin, min) =
            eig.eigenvalues
                .iter()
                .cloned()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |b, (i, v)| if v < b.1 { (i, v) } else { b },
                );
        if min <= 1e-10 * max {
            let v = eig.eigenvectors.column(imin);
            let mut involved: Vec<usize> = (0..m)
                .filter(|&r| v[r].abs() > 1e-6)
                .map(|r| r / 3)
                .collect();
            involved.dedup();
            return Err(Error::Input(format!(
                "joints over-constrain the system: the rows of joints {involved:?} are linearly \
                 dependent (smallest eigenvalue of G Gᵀ {min:.3e} against {max:.3e})"
            )));
        }
        Ok(())
    }
}
