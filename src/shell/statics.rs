//! Static shell problems as a [`StaticSystem`]: linear constraints eliminated exactly
//! (`u = T ũ + u_p`), a reference load scaled by the load factor λ, and the tangent analysed
//! symbolically once and refactorized numerically at every Newton iteration.
//!
//! Residual `r(ũ, λ) = Tᵀ (f_int(X + T ũ + u_p) − λ f_ref(x))`: dead loads, plus optional
//! configuration-dependent ones per unit λ (follower pressure, large-rotation edge moments) with
//! their load stiffness in the tangent.

use super::assumed::{MembraneStrain, NM};
use super::loads::LargeRotationEdgeMoment;
use super::model::ShellModel;
use crate::error::Result;
use crate::linalg::{Assembler, ConstraintElimination, ConstraintRow, SpdSolver, solve_lu};
use crate::solver::StaticSystem;
use std::time::{Duration, Instant};

/// Wall time per stage, accumulated over a run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    pub assembly: Duration,
    pub factorization: Duration,
    pub solve: Duration,
    pub residuals: usize,
    pub factorizations: usize,
}

/// Control points `X + T ũ + u_p` for reduced coordinates `ũ` (3 DOFs per node).
pub fn positions(elim: &ConstraintElimination, x0: &[[f64; 3]], u: &[f64]) -> Vec<[f64; 3]> {
    let full = elim.expand(u);
    x0.iter()
        .enumerate()
        .map(|(a, x)| {
            [
                x[0] + full[3 * a],
                x[1] + full[3 * a + 1],
                x[2] + full[3 * a + 2],
            ]
        })
        .collect()
}

pub struct ShellStatic<'a> {
    pub model: &'a ShellModel,
    pub elim: ConstraintElimination,
    /// Reference load in the full DOF space.
    pub f_ref: Vec<f64>,
    /// Follower pressure per unit λ (added to the reference load along the current normal).
    pub follower_pressure: f64,
    /// Edge moments per unit λ that stay moments at large rotation.
    pub edge_moment: Option<LargeRotationEdgeMoment>,
    asm: Assembler,
    solver: Option<SpdSolver>,
    x: Vec<[f64; 3]>,
    f: Vec<f64>,
    /// Mixed-integration-point state: the iterate it was predicted for and the linearised
    /// strain moments per element there ([`StaticSystem::correction`]).
    mip: Option<(Vec<f64>, Vec<[f64; NM]>)>,
    pub times: StageTimes,
}

impl<'a> ShellStatic<'a> {
    pub fn new(
        model: &'a ShellModel,
        rows: &[ConstraintRow],
        f_ref: Vec<f64>,
    ) -> Result<ShellStatic<'a>> {
        let n = model.num_dofs();
        let elim = ConstraintElimination::new(n, rows)?;
        Ok(ShellStatic {
            model,
            elim,
            f_ref,
            follower_pressure: 0.0,
            edge_moment: None,
            asm: Assembler::new(model.pattern().clone()),
            solver: None,
            x: model.x0.clone(),
            f: vec![0.0; n],
            mip: None,
            times: StageTimes::default(),
        })
    }

    /// Current control points for reduced coordinates `ũ`.
    pub fn positions(&self, u: &[f64]) -> Vec<[f64; 3]> {
        positions(&self.elim, &self.model.x0, u)
    }

    fn set_positions(&mut self, u: &[f64]) {
        let full = self.elim.expand(u);
        for (a, x) in self.model.x0.iter().enumerate() {
            self.x[a] = [
                x[0] + full[3 * a],
                x[1] + full[3 * a + 1],
                x[2] + full[3 * a + 2],
            ];
        }
    }
}

impl StaticSystem for ShellStatic<'_> {
    fn dim(&self) -> usize {
        self.elim.num_reduced()
    }
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()> {
        let t0 = Instant::now();
        self.set_positions(u);
        let e = self.model.internal_force(&self.x, &mut self.f);
        if !e.is_finite() {
            return Err(crate::Error::Input(
                "non-finite strain energy: the current geometry has collapsed".into(),
            ));
        }
        for (fi, fr) in self.f.iter_mut().zip(&self.f_ref) {
            *fi -= lambda * fr;
        }
        if self.follower_pressure != 0.0 {
            let fp = self
                .model
                .follower_pressure(&self.x, self.follower_pressure);
            for (fi, fr) in self.f.iter_mut().zip(&fp) {
                *fi -= lambda * fr;
            }
        }
        if let Some(em) = &mut self.edge_moment {
            em.add_force(&self.x, -lambda, &mut self.f)?;
        }
        let red = self.elim.reduce_vector(&self.f);
        r.copy_from_slice(&red);
        self.times.assembly += t0.elapsed();
        self.times.residuals += 1;
        Ok(())
    }
    fn load_vector(&mut self, u: &[f64], out: &mut [f64]) -> Result<()> {
        let mut f = self.f_ref.clone();
        if self.follower_pressure != 0.0 || self.edge_moment.is_some() {
            self.set_positions(u);
        }
        if self.follower_pressure != 0.0 {
            let fp = self
                .model
                .follower_pressure(&self.x, self.follower_pressure);
            f.iter_mut().zip(&fp).for_each(|(a, b)| *a += b);
        }
        if let Some(em) = &mut self.edge_moment {
            em.add_force(&self.x, 1.0, &mut f)?;
        }
        let red = self.elim.reduce_vector(&f);
        out.copy_from_slice(&red);
        Ok(())
    }
    fn factor_tangent(&mut self, u: &[f64], lambda: f64) -> Result<()> {
        let t0 = Instant::now();
        self.set_positions(u);
        let mut f = std::mem::take(&mut self.f);
        let p = lambda * self.follower_pressure;
        match self.mip.take() {
            Some((u_next, ms)) if u_next.as_slice() == u => {
                self.model
                    .tangent_with_membrane_state(&self.x, p, &ms, &mut self.asm, &mut f)?;
            }
            _ => {
                self.model
                    .tangent_with_pressure(&self.x, p, &mut self.asm, &mut f)?;
            }
        }
        self.f = f;
        if let Some(em) = &self.edge_moment {
            let asm = &mut self.asm;
            em.add_stiffness(&self.x, -lambda, &mut |i, j, v| asm.add_entry(i, j, v))?;
        }
        let kr = self.elim.reduce_matrix(self.asm.matrix())?;
        self.times.assembly += t0.elapsed();
        let t1 = Instant::now();
        match &mut self.solver {
            Some(s) => s.factorize(kr.as_ref())?,
            None => self.solver = Some(SpdSolver::from_matrix(kr.as_ref())?),
        }
        self.times.factorization += t1.elapsed();
        self.times.factorizations += 1;
        Ok(())
    }
    fn correction(&mut self, u: &[f64], du: &[f64]) -> Result<()> {
        if self.model.membrane_strain() == MembraneStrain::Exact {
            return Ok(());
        }
        let t0 = Instant::now();
        let u_next: Vec<f64> = u.iter().zip(du).map(|(a, b)| a + b).collect();
        let x0 = self.positions(u);
        let x1 = self.positions(&u_next);
        let dx: Vec<[f64; 3]> = x0
            .iter()
            .zip(&x1)
            .map(|(a, b)| [b[0] - a[0], b[1] - a[1], b[2] - a[2]])
            .collect();
        self.mip = self
            .model
            .linearised_membrane_state(&x0, &dx)
            .map(|ms| (u_next, ms));
        self.times.assembly += t0.elapsed();
        Ok(())
    }
    fn solve(&mut self, b: &mut [f64]) -> Result<()> {
        let t0 = Instant::now();
        let s = self
            .solver
            .as_ref()
            .ok_or_else(|| crate::Error::Linalg("solve before factorization".into()))?;
        s.solve_in_place(b)?;
        self.times.solve += t0.elapsed();
        Ok(())
    }
}

/// A [`ShellStatic`] whose tangent may become indefinite (past a limit or bifurcation point on an
/// arc-length path): where the Cholesky factorization fails, the reduced tangent is assembled
/// again and solved by sparse LU with partial pivoting (one LU per solve; only in the indefinite
/// stretch). Counts the LU fallbacks. With `allow_lu` false the Cholesky error is passed on
/// (the run then stops at the first indefinite tangent, to be reported as a critical point).
pub struct IndefiniteFallback<'a> {
    pub inner: ShellStatic<'a>,
    asm: Assembler,
    lu: Option<faer::sparse::SparseColMat<usize, f64>>,
    pub lu_fallbacks: usize,
    pub allow_lu: bool,
    /// λ of every tangent that was not positive definite, in the order met.
    pub indefinite_lambdas: Vec<f64>,
}

impl<'a> IndefiniteFallback<'a> {
    pub fn new(inner: ShellStatic<'a>) -> Self {
        let asm = Assembler::new(inner.model.pattern().clone());
        IndefiniteFallback {
            inner,
            asm,
            lu: None,
            lu_fallbacks: 0,
            allow_lu: true,
            indefinite_lambdas: Vec::new(),
        }
    }
}

impl StaticSystem for IndefiniteFallback<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn residual(&mut self, u: &[f64], lambda: f64, r: &mut [f64]) -> Result<()> {
        self.inner.residual(u, lambda, r)
    }
    fn load_vector(&mut self, u: &[f64], out: &mut [f64]) -> Result<()> {
        self.inner.load_vector(u, out)
    }
    fn correction(&mut self, u: &[f64], du: &[f64]) -> Result<()> {
        self.inner.correction(u, du)
    }
    fn factor_tangent(&mut self, u: &[f64], lambda: f64) -> Result<()> {
        match self.inner.factor_tangent(u, lambda) {
            Ok(()) => {
                self.lu = None;
                Ok(())
            }
            Err(crate::Error::Linalg(m)) if m.contains("not positive definite") => {
                self.indefinite_lambdas.push(lambda);
                if !self.allow_lu {
                    return Err(crate::Error::Linalg(m));
                }
                let t0 = std::time::Instant::now();
                let x = self.inner.positions(u);
                let mut f = vec![0.0; self.inner.model.num_dofs()];
                // The same tangent as the Cholesky one: with the follower-pressure and the
                // edge-moment load stiffness.
                let p = lambda * self.inner.follower_pressure;
                if p != 0.0 {
                    self.inner
                        .model
                        .tangent_with_pressure(&x, p, &mut self.asm, &mut f)?;
                } else {
                    self.inner.model.tangent(&x, &mut self.asm, &mut f)?;
                }
                if let Some(em) = &self.inner.edge_moment {
                    let asm = &mut self.asm;
                    em.add_stiffness(&x, -lambda, &mut |i, j, v| asm.add_entry(i, j, v))?;
                }
                self.lu = Some(self.inner.elim.reduce_matrix(self.asm.matrix())?);
                self.inner.times.assembly += t0.elapsed();
                self.lu_fallbacks += 1;
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
    fn solve(&mut self, b: &mut [f64]) -> Result<()> {
        match &self.lu {
            Some(k) => {
                let t0 = std::time::Instant::now();
                solve_lu(k.as_ref(), b)?;
                self.inner.times.factorization += t0.elapsed();
                Ok(())
            }
            None => self.inner.solve(b),
        }
    }
}
