//! Several shell bodies, spherical joints, gravity and point loads as one
//! [`DynamicSystem`] (Lagrange-multiplier form of the paper, §4):
//!
//! ```text
//! M q'' + f_int(q) + Gᵀ λ = f_g + f_point,     G q = g
//! ```
//!
//! The iteration matrix `A = c_m M + c_k K_t` is block diagonal over the bodies (bodies couple
//! only through joints), so each body keeps its own sparse Cholesky (symbolic analysis once);
//! the saddle-point system is closed with the small dense Schur complement `S = G A⁻¹ Gᵀ`
//! (3 rows per joint, `A⁻¹ Gᵀ` computed once per factorisation).
//!
//! Energies (J): kinetic `T = ½ vᵀ M v`, strain `U = W_int(q)`, gravitational
//! `V = −f_gᵀ q` (= ∫ ρ h g z dA for gravity along −z). Point loads are external work and not in E.

use super::inputs::Trajectory;
use super::joints::{BodyPoint, ConstraintRows, Joint};
use super::mass::MassMatrix;
use crate::error::{Error, Result};
use crate::integrator::{DynamicSystem, MatrixCoefficients, Observation};
use crate::linalg::{Assembler, SpdSolver};
use crate::quadrature::Rule;
use crate::scene::common::Body;
use crate::shell::model::ShellModel;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// A rigid placement `x ↦ R x + t` of a body's reference configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub rot: [[f64; 3]; 3],
    pub trans: [f64; 3],
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid {
        rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        trans: [0.0; 3],
    };
    pub fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        let mut y = self.trans;
        for i in 0..3 {
            for j in 0..3 {
                y[i] += self.rot[i][j] * x[j];
            }
        }
        y
    }
}

/// One shell body in the multibody system.
pub struct ShellBody {
    pub name: String,
    pub body: Body,
    pub mass: MassMatrix,
    /// First global DOF.
    pub offset: usize,
    /// Placed initial control points (global frame), 3 per node.
    pub q0: Vec<f64>,
    /// Consistent gravity load `f_g = M (g, g, …)` (N).
    pub gravity_load: Vec<f64>,
    /// Rule of the mass integral (the matrix is rebuilt by [`Multibody::set_reference`]).
    mass_rule: Rule,
    ktan: Assembler,
    work: Assembler,
    solver: Option<SpdSolver>,
    xbuf: Vec<[f64; 3]>,
    fbuf: Vec<f64>,
}

impl ShellBody {
    pub fn num_dofs(&self) -> usize {
        self.body.model.num_dofs()
    }
    fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.num_dofs()
    }
    fn load_positions(&mut self, q: &[f64]) {
        let s = &q[self.range()];
        self.xbuf.clear();
        self.xbuf
            .extend(s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
    }
}

/// Wall time per stage, accumulated.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Timings {
    pub residual: Duration,
    pub tangent: Duration,
    pub factorization: Duration,
    pub solve: Duration,
    pub residuals: usize,
    /// Iteration blocks formed with the stiffness (tangent assemblies of every body).
    pub tangents: usize,
    pub factorizations: usize,
    pub solves: usize,
}

struct Schur {
    /// Columns of A⁻¹ Gᵀ.
    y: Vec<Vec<f64>>,
    lu: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
}

/// The multibody system.
pub struct Multibody {
    pub bodies: Vec<ShellBody>,
    pub joints: Vec<Joint>,
    pub rows: ConstraintRows,
    /// Dead point loads (N) at body points.
    pub point_loads: Vec<(BodyPoint, [f64; 3])>,
    /// Gravitational acceleration vector (m/s²).
    pub gravity: [f64; 3],
    n: usize,
    schur: Option<Schur>,
    pub times: Timings,
    /// Ground positions prescribed over the current advance: (joint, trajectory), evaluated
    /// at the time of each constraint evaluation.
    ground_motion: Vec<(usize, Trajectory)>,
    /// Point loads prescribed over the current advance: (load index, trajectory), evaluated at
    /// the time of each residual.
    load_motion: Vec<(usize, Trajectory)>,
    /// Π = strain energy − gravity and point-load work at the q of the last residual.
    last_potential: Option<f64>,
}

/// What a body needs to enter the system.
pub struct BodyInput {
    pub name: String,
    pub body: Body,
    /// ρh (kg/m²).
    pub areal_density: f64,
    pub placement: Rigid,
    /// Rule of the mass integral on the body's basis (evaluated batch by batch, never stored).
    pub mass_rule: Rule,
}

impl Multibody {
    pub fn new(
        inputs: Vec<BodyInput>,
        joints: Vec<Joint>,
        point_loads: Vec<(BodyPoint, [f64; 3])>,
        gravity: [f64; 3],
    ) -> Result<Multibody> {
        let mut bodies = Vec::new();
        let mut offset = 0;
        for inp in inputs {
            let model = &inp.body.model;
            let mass =
                MassMatrix::from_rule(model, inp.body.basis(), &inp.mass_rule, inp.areal_density)?;
            let nd = model.num_dofs();
            let mut q0 = Vec::with_capacity(nd);
            for x in &model.x0 {
                q0.extend_from_slice(&inp.placement.apply(*x));
            }
            let mut gvec = vec![0.0; nd];
            for a in 0..model.num_nodes() {
                gvec[3 * a..3 * a + 3].copy_from_slice(&gravity);
            }
            let mut gravity_load = vec![0.0; nd];
            mass.apply(&gvec, &mut gravity_load);
            let pattern = model.pattern().clone();
            bodies.push(ShellBody {
                name: inp.name,
                mass,
                offset,
                q0,
                gravity_load,
                mass_rule: inp.mass_rule,
                ktan: Assembler::new(pattern.clone()),
                work: Assembler::new(pattern),
                solver: None,
                xbuf: Vec::new(),
                fbuf: vec![0.0; nd],
                body: inp.body,
            });
            offset += nd;
        }
        let offsets: Vec<usize> = bodies.iter().map(|b| b.offset).collect();
        for j in &joints {
            let pts: Vec<&BodyPoint> = match j {
                Joint::Ground { point, .. } => vec![point],
                Joint::Bodies { a, b } => vec![a, b],
            };
            if pts.iter().any(|p| p.body >= bodies.len()) {
                return Err(Error::Input(
                    "joint refers to a body that does not exist".into(),
                ));
            }
        }
        let rows = ConstraintRows::new(&joints, &offsets);
        rows.check_independent(offset)?;
        Ok(Multibody {
            bodies,
            joints,
            rows,
            point_loads,
            gravity,
            n: offset,
            schur: None,
            times: Timings::default(),
            last_potential: None,
            ground_motion: Vec::new(),
            load_motion: Vec::new(),
        })
    }

    /// Prescribes the position of ground joint `j` along `tr` (until [`Self::clear_motion`]).
    pub fn set_ground_motion(&mut self, j: usize, tr: Trajectory) -> Result<()> {
        if !matches!(self.joints.get(j), Some(Joint::Ground { .. })) {
            return Err(Error::Input(format!("joint {j} is not a ground joint")));
        }
        self.ground_motion.retain(|(k, _)| *k != j);
        self.ground_motion.push((j, tr));
        Ok(())
    }

    /// Prescribes point load `k` along `tr` (until [`Self::clear_motion`]).
    pub fn set_load_motion(&mut self, k: usize, tr: Trajectory) -> Result<()> {
        if k >= self.point_loads.len() {
            return Err(Error::Input(format!("no point load {k}")));
        }
        self.load_motion.retain(|(i, _)| *i != k);
        self.load_motion.push((k, tr));
        Ok(())
    }

    /// Ends all prescribed motions; positions and loads keep their last values.
    pub fn clear_motion(&mut self) {
        self.ground_motion.clear();
        self.load_motion.clear();
    }

    fn apply_motion_at(&mut self, t: f64, ground: bool) {
        if ground {
            for k in 0..self.ground_motion.len() {
                let (j, p) = (self.ground_motion[k].0, self.ground_motion[k].1.at(t));
                if let Some(Joint::Ground { position, .. }) = self.joints.get_mut(j) {
                    *position = p;
                    self.rows.rhs[3 * j..3 * j + 3].copy_from_slice(&p);
                }
            }
        } else {
            for (k, tr) in &self.load_motion {
                self.point_loads[*k].1 = tr.at(t);
            }
        }
    }

    /// Initial (placed) configuration of all bodies.
    pub fn initial_positions(&self) -> Vec<f64> {
        self.bodies
            .iter()
            .flat_map(|b| b.q0.iter().copied())
            .collect()
    }

    /// Makes `q` (which should satisfy the joints) the stress-free reference of every body:
    /// shell model, mass matrix and gravity load are rebuilt on it, and `q0 = q`. The reference
    /// control points are then in the global frame (the energy is frame-invariant). Used after
    /// the initial projection onto `G q = g`, which otherwise leaves strain in bodies that are
    /// meant to be released undeformed (4.2e-3 J at n = 2 with the paper's E, ×1e3 when E is).
    pub fn set_reference(&mut self, q: &[f64]) -> Result<()> {
        if q.len() != self.n {
            return Err(Error::Input(format!(
                "set_reference: {} entries for {} DOFs",
                q.len(),
                self.n
            )));
        }
        let g = self.gravity;
        for b in &mut self.bodies {
            let x0: Vec<[f64; 3]> = q[b.range()]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            let old = &b.body.model;
            // The assumed membrane strain is part of the model: rebuild it on the new reference.
            let model = ShellModel::new(old.table.clone(), x0, *old.material())
                .and_then(|m| {
                    m.with_assumed_membrane(
                        old.membrane_strain(),
                        old.membrane_stabilization(),
                        b.body.basis(),
                    )
                })
                .map_err(|e| Error::Input(format!("body {}: {e}", b.name)))?;
            let mass =
                MassMatrix::from_rule(&model, b.body.basis(), &b.mass_rule, b.mass.areal_density)?;
            let nd = model.num_dofs();
            let mut gvec = vec![0.0; nd];
            for a in 0..model.num_nodes() {
                gvec[3 * a..3 * a + 3].copy_from_slice(&g);
            }
            mass.apply(&gvec, &mut b.gravity_load);
            let pattern = model.pattern().clone();
            b.ktan = Assembler::new(pattern.clone());
            b.work = Assembler::new(pattern);
            b.solver = None;
            b.q0 = q[b.range()].to_vec();
            b.mass = mass;
            b.body.model = model;
        }
        self.schur = None;
        Ok(())
    }

    /// Position of a body point.
    pub fn point_position(&self, p: &BodyPoint, q: &[f64]) -> [f64; 3] {
        p.position(&q[self.bodies[p.body].range()])
    }

    /// Kinetic energy ½ vᵀ M v (J).
    pub fn kinetic(&self, v: &[f64]) -> f64 {
        self.bodies
            .iter()
            .map(|b| 0.5 * b.mass.inner(&v[b.range()], &v[b.range()]))
            .sum()
    }

    /// Strain energy W_int(q) (J).
    pub fn strain(&self, q: &[f64]) -> f64 {
        self.bodies
            .iter()
            .map(|b| {
                let x: Vec<[f64; 3]> = q[b.range()]
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect();
                b.body.model.energy(&x)
            })
            .sum()
    }

    /// Gravitational potential −f_gᵀ q (J).
    pub fn gravity_potential(&self, q: &[f64]) -> f64 {
        self.bodies
            .iter()
            .map(|b| {
                -b.gravity_load
                    .iter()
                    .zip(&q[b.range()])
                    .map(|(f, x)| f * x)
                    .sum::<f64>()
            })
            .sum()
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies
            .iter()
            .map(|b| b.mass.properties(&b.body.model.x0).mass)
            .sum()
    }

    /// max |G q − g| (m).
    pub fn constraint_violation(&self, q: &[f64]) -> f64 {
        let mut phi = vec![0.0; self.rows.len()];
        self.rows.residual(q, &mut phi);
        phi.iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    /// Sets the ground position of joint `j` (only `g` changes).
    pub fn set_ground_position(&mut self, j: usize, p: [f64; 3]) -> Result<()> {
        match self.joints.get_mut(j) {
            Some(Joint::Ground { position, .. }) => {
                *position = p;
                self.rows.rhs[3 * j..3 * j + 3].copy_from_slice(&p);
                Ok(())
            }
            _ => Err(Error::Input(format!("joint {j} is not a ground joint"))),
        }
    }

    /// Force of the joint on body `a` of joint `j` (for a ground joint: of the ground on the body), N.
    pub fn joint_force(&self, j: usize, lambda: &[f64]) -> [f64; 3] {
        [-lambda[3 * j], -lambda[3 * j + 1], -lambda[3 * j + 2]]
    }

    /// Fills each body's iteration block `c_m M + c_k K_t(q)` (values on the body pattern).
    pub fn form_blocks(&mut self, q: &[f64], coef: MatrixCoefficients) -> Result<()> {
        let t0 = Instant::now();
        if coef.c_k != 0.0 {
            self.times.tangents += 1;
        }
        for b in &mut self.bodies {
            if coef.c_k != 0.0 {
                b.load_positions(q);
                b.body
                    .model
                    .tangent(&b.xbuf, &mut b.ktan, &mut b.fbuf)
                    .map_err(|e| Error::Linalg(format!("body {}: {e}", b.name)))?;
            }
            let (m, k) = (b.mass.asm.values(), b.ktan.values());
            let w = b.work.values_mut();
            if coef.c_k != 0.0 {
                for i in 0..w.len() {
                    w[i] = coef.c_m * m[i] + coef.c_k * k[i];
                }
            } else {
                for i in 0..w.len() {
                    w[i] = coef.c_m * m[i];
                }
            }
        }
        self.times.tangent += t0.elapsed();
        Ok(())
    }

    /// The block-diagonal global matrix of the last [`Multibody::form_blocks`].
    pub fn global_block_matrix(&self) -> faer::sparse::SparseColMat<usize, f64> {
        let n = self.n;
        let mut col_ptr = vec![0usize];
        let mut row_idx = Vec::new();
        let mut vals = Vec::new();
        for b in &self.bodies {
            let a = b.work.matrix();
            for j in 0..a.ncols() {
                for (&i, &v) in a
                    .symbolic()
                    .row_idx_of_col_raw(j)
                    .iter()
                    .zip(a.val_of_col(j))
                {
                    row_idx.push(i + b.offset);
                    vals.push(v);
                }
                col_ptr.push(row_idx.len());
            }
        }
        let sym = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        faer::sparse::SparseColMat::new(sym, vals)
    }

    fn solve_blocks(&self, x: &mut [f64]) -> Result<()> {
        // Sequential: a block solve is tens of µs, less than a loaded machine's thread hand-off
        // (measured: the parallel version was slower at load 3).
        for b in &self.bodies {
            let s = b
                .solver
                .as_ref()
                .ok_or_else(|| Error::Linalg("multibody: solve before factorize".into()))?;
            s.solve_in_place(&mut x[b.range()])?;
        }
        Ok(())
    }
}

impl DynamicSystem for Multibody {
    fn num_dofs(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.rows.len()
    }
    fn residual(
        &mut self,
        t: f64,
        q: &[f64],
        _v: &[f64],
        qdd: &[f64],
        lambda: &[f64],
        r: &mut [f64],
    ) -> Result<()> {
        let t0 = Instant::now();
        self.apply_motion_at(t, false);
        self.last_potential = None;
        let mut pot = 0.0;
        for b in &mut self.bodies {
            b.load_positions(q);
            let e = b.body.model.internal_force(&b.xbuf, &mut b.fbuf);
            pot += e - b
                .gravity_load
                .iter()
                .zip(&q[b.range()])
                .map(|(g, x)| g * x)
                .sum::<f64>();
            if !e.is_finite() {
                return Err(Error::Input(format!(
                    "body {}: non-finite strain energy (collapsed geometry)",
                    b.name
                )));
            }
            let rr = &mut r[b.range()];
            b.mass.apply(&qdd[b.range()], rr);
            for ((ri, fi), gi) in rr.iter_mut().zip(&b.fbuf).zip(&b.gravity_load) {
                *ri += fi - gi;
            }
        }
        self.rows.add_transpose(lambda, r);
        for (p, f) in &self.point_loads {
            let b = &self.bodies[p.body];
            p.add_force([-f[0], -f[1], -f[2]], &mut r[b.range()]);
            let x = p.position(&q[b.range()]);
            pot -= f[0] * x[0] + f[1] * x[1] + f[2] * x[2];
        }
        self.last_potential = Some(pot);
        self.times.residual += t0.elapsed();
        self.times.residuals += 1;
        Ok(())
    }
    fn last_potential(&self) -> Option<f64> {
        self.last_potential
    }
    fn kinetic_energy(&self, v: &[f64]) -> Option<f64> {
        Some(self.kinetic(v))
    }
    /// Centres of mass (Σ_ab M_ab q_b / m per body, linear in q), then for `Points` the first
    /// point of each joint and the loaded points (D in the pendulum).
    fn observe(&self, which: Observation, q: &[f64], out: &mut Vec<f64>) -> bool {
        out.clear();
        for b in &self.bodies {
            let nd = b.num_dofs();
            let ones = vec![1.0; nd];
            let mut w = vec![0.0; nd];
            b.mass.apply(&ones, &mut w);
            let qb = &q[b.range()];
            let mut c = [0.0; 3];
            let mut m = 0.0;
            for (a, x) in qb.chunks_exact(3).enumerate() {
                let wa = w[3 * a];
                m += wa;
                for k in 0..3 {
                    c[k] += wa * x[k];
                }
            }
            out.extend(c.iter().map(|x| x / m));
        }
        if which == Observation::Points {
            for j in &self.joints {
                let p = match j {
                    Joint::Ground { point, .. } => point,
                    Joint::Bodies { a, .. } => a,
                };
                out.extend(self.point_position(p, q));
            }
            for (p, _) in &self.point_loads {
                out.extend(self.point_position(p, q));
            }
        }
        true
    }
    fn constraint(&mut self, t: f64, q: &[f64], phi: &mut [f64]) -> Result<()> {
        self.apply_motion_at(t, true);
        self.rows.residual(q, phi);
        Ok(())
    }
    fn factorize(
        &mut self,
        _t: f64,
        q: &[f64],
        _v: &[f64],
        _lambda: &[f64],
        coef: MatrixCoefficients,
    ) -> Result<()> {
        self.schur = None;
        self.form_blocks(q, coef)?;
        // The bodies' blocks are independent: factor them side by side (one body per thread;
        // faer's numeric Cholesky of a block this small runs on one thread).
        let t1 = Instant::now();
        self.bodies.par_iter_mut().try_for_each(|b| -> Result<()> {
            if b.solver.is_none() {
                b.solver = Some(SpdSolver::new(b.work.matrix().symbolic())?);
            }
            b.solver
                .as_mut()
                .unwrap()
                .factorize(b.work.matrix())
                .map_err(|e| Error::Linalg(format!("body {}: iteration matrix: {e}", b.name)))
        })?;
        self.times.factorization += t1.elapsed();
        let t1 = Instant::now();
        let m = self.rows.len();
        // y_j = A⁻¹ g_j: per body, all rows that touch it in one multi-column solve (a joint
        // to the ground touches one body; the other body's part of y_j is zero).
        let mut y = vec![vec![0.0; self.n]; m];
        let mut block = Vec::new();
        for b in &self.bodies {
            let range = b.range();
            let touching: Vec<usize> = (0..m)
                .filter(|&j| self.rows.rows[j].iter().any(|&(d, _)| range.contains(&d)))
                .collect();
            if touching.is_empty() {
                continue;
            }
            let nb = range.len();
            block.clear();
            block.resize(nb * touching.len(), 0.0);
            for (k, &j) in touching.iter().enumerate() {
                for &(d, w) in &self.rows.rows[j] {
                    if range.contains(&d) {
                        block[k * nb + d - range.start] += w;
                    }
                }
            }
            let s = b
                .solver
                .as_ref()
                .ok_or_else(|| Error::Linalg("multibody: solve before factorize".into()))?;
            s.solve_many_in_place(&mut block, touching.len())?;
            for (k, &j) in touching.iter().enumerate() {
                y[j][range.clone()].copy_from_slice(&block[k * nb..(k + 1) * nb]);
            }
        }
        let mut s = nalgebra::DMatrix::<f64>::zeros(m, m);
        for i in 0..m {
            for j in 0..m {
                s[(i, j)] = self.rows.rows[i].iter().map(|&(d, w)| w * y[j][d]).sum();
            }
        }
        let lu = s.lu();
        if m > 0 && !lu.is_invertible() {
            return Err(Error::Linalg(
                "multibody: singular constraint Schur complement G A⁻¹ Gᵀ".into(),
            ));
        }
        self.schur = Some(Schur { y, lu });
        self.times.factorization += t1.elapsed();
        self.times.factorizations += 1;
        Ok(())
    }
    fn solve(&mut self, b: &mut [f64], c: &mut [f64]) -> Result<()> {
        let t0 = Instant::now();
        self.solve_blocks(b)?;
        let schur = self
            .schur
            .as_ref()
            .ok_or_else(|| Error::Linalg("multibody: solve before factorize".into()))?;
        let m = self.rows.len();
        if m > 0 {
            let mut rhs = nalgebra::DVector::<f64>::zeros(m);
            for i in 0..m {
                rhs[i] = self.rows.rows[i]
                    .iter()
                    .map(|&(d, w)| w * b[d])
                    .sum::<f64>()
                    - c[i];
            }
            let yv = schur
                .lu
                .solve(&rhs)
                .ok_or_else(|| Error::Linalg("multibody: Schur solve failed".into()))?;
            for j in 0..m {
                let yj = yv[j];
                for (bi, v) in b.iter_mut().zip(&schur.y[j]) {
                    *bi -= yj * v;
                }
                c[j] = yj;
            }
        }
        self.times.solve += t0.elapsed();
        self.times.solves += 1;
        Ok(())
    }
}
