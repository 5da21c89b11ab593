//! A shell discretised on a basis: reference geometry precomputed at every quadrature point,
//! energy, internal force and tangent assembled in parallel into faer sparse storage.
//!
//! Unknowns are the current control points `x_a ∈ R³` (3 DOFs per node, DOF = 3a + i).
//! The reference configuration `X_a` is fixed; forces are ∂W/∂x (internal force, no sign flip).

use super::assumed::{AssumedMembrane, MembraneStrain};
use super::element::point_kernel;
use super::kinematics::RefPoint;
use super::material::ShellMaterial;
use crate::basis::table::BasisTable;
use crate::error::{Error, Result};
use crate::linalg::{Assembler, DofPattern};
use rayon::prelude::*;
use std::sync::Arc;

/// The discrete shell: basis table, reference points and material.
pub struct ShellModel {
    pub table: BasisTable,
    pub material: ShellMaterial,
    /// Reference control points.
    pub x0: Vec<[f64; 3]>,
    refs: Vec<RefPoint>,
    pattern: Arc<DofPattern>,
    /// Assumed membrane strain (None: the exact strain at every point).
    membrane: Option<AssumedMembrane>,
}

impl ShellModel {
    /// Precomputes the reference geometry at every quadrature point. Errors name the point of a
    /// degenerate (or inverted-to-degenerate) mapped element.
    pub fn new(
        table: BasisTable,
        x0: Vec<[f64; 3]>,
        material: ShellMaterial,
    ) -> Result<ShellModel> {
        let refs: Result<Vec<RefPoint>> = (0..table.num_points())
            .into_par_iter()
            .map(|q| {
                let fr = table.functions_at(q);
                let x: Vec<[f64; 3]> = table.node[fr.clone()]
                    .iter()
                    .map(|&a| x0[a as usize])
                    .collect();
                RefPoint::new(&table.grad[fr.clone()], &table.hess[fr.clone()], &x).map_err(|e| {
                    Error::Mesh(format!(
                        "reference geometry at parametric point ({}, {}): {e}",
                        table.qp_pos[q].x, table.qp_pos[q].y
                    ))
                })
            })
            .collect();
        let pattern = Arc::new(DofPattern::new(x0.len(), 3, &table.elem_nodes)?);
        Ok(ShellModel {
            table,
            material,
            x0,
            refs: refs?,
            pattern,
            membrane: None,
        })
    }

    /// Uses the assumed membrane strain `variant` ([`super::assumed`]); `basis` is the basis
    /// the table was built on (for the edge points of the Regge variant).
    pub fn with_membrane_strain(
        mut self,
        variant: MembraneStrain,
        basis: &dyn crate::basis::Basis,
    ) -> Result<ShellModel> {
        self.membrane = AssumedMembrane::build(variant, basis, &self.table, &self.x0)?;
        Ok(self)
    }

    pub fn membrane_strain(&self) -> MembraneStrain {
        self.membrane
            .as_ref()
            .map_or(MembraneStrain::Exact, |m| m.variant)
    }

    pub fn num_nodes(&self) -> usize {
        self.x0.len()
    }
    pub fn num_dofs(&self) -> usize {
        3 * self.x0.len()
    }
    pub fn pattern(&self) -> &Arc<DofPattern> {
        &self.pattern
    }
    pub fn reference_point(&self, q: usize) -> &RefPoint {
        &self.refs[q]
    }

    fn gather(&self, q: usize, x: &[[f64; 3]], buf: &mut Vec<[f64; 3]>) {
        buf.clear();
        buf.extend(
            self.table.node[self.table.functions_at(q)]
                .iter()
                .map(|&a| x[a as usize]),
        );
    }

    /// Dead load `p` per unit reference area (N/m² in SI): `f_a = ∫ N_a p dA₀`.
    pub fn dead_load(&self, p: [f64; 3]) -> Vec<f64> {
        let mut f = vec![0.0; self.num_dofs()];
        for q in 0..self.table.num_points() {
            let w = self.table.qp_w[q] * self.refs[q].da();
            for i in self.table.functions_at(q) {
                let a = self.table.node[i] as usize;
                for c in 0..3 {
                    f[3 * a + c] += w * self.table.value[i] * p[c];
                }
            }
        }
        f
    }

    /// Follower pressure `p` (per unit current area, along the current normal a₁ × a₂ direction):
    /// `f_a = ∫ p N_a (a₁ × a₂) dξ dη`. Its load stiffness is not assembled (the Newton
    /// iteration then converges linearly instead of quadratically).
    pub fn follower_pressure(&self, x: &[[f64; 3]], p: f64) -> Vec<f64> {
        let mut f = vec![0.0; self.num_dofs()];
        let mut buf = Vec::new();
        for q in 0..self.table.num_points() {
            self.gather(q, x, &mut buf);
            let fr = self.table.functions_at(q);
            let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
            for (i, e) in fr.clone().enumerate() {
                let g = self.table.grad[e];
                for c in 0..3 {
                    a1[c] += g[0] * buf[i][c];
                    a2[c] += g[1] * buf[i][c];
                }
            }
            let n = [
                a1[1] * a2[2] - a1[2] * a2[1],
                a1[2] * a2[0] - a1[0] * a2[2],
                a1[0] * a2[1] - a1[1] * a2[0],
            ];
            let w = self.table.qp_w[q] * p;
            for e in fr {
                let a = self.table.node[e] as usize;
                for c in 0..3 {
                    f[3 * a + c] += w * self.table.value[e] * n[c];
                }
            }
        }
        f
    }

    /// Strain energy W(x) = Σ_q w_q W_q dA_q. The points are evaluated in parallel and summed
    /// in point order, so the value is the same bits on every run and thread count.
    pub fn energy(&self, x: &[[f64; 3]]) -> f64 {
        let exact = self.membrane.is_none();
        let parts: Vec<f64> = (0..self.table.num_points())
            .into_par_iter()
            .map_init(Vec::new, |buf, q| {
                self.gather(q, x, buf);
                let fr = self.table.functions_at(q);
                self.table.qp_w[q]
                    * point_kernel(
                        &self.refs[q],
                        &self.material,
                        &self.table.grad[fr.clone()],
                        &self.table.hess[fr],
                        buf,
                        None,
                        None,
                        exact,
                    )
            })
            .collect();
        let mut w: f64 = parts.iter().sum();
        if let Some(am) = &self.membrane {
            let el: Vec<f64> = (0..self.table.num_elements())
                .into_par_iter()
                .map_init(Vec::new, |scr, t| {
                    am.element(
                        t,
                        &self.table,
                        &self.refs,
                        &self.material,
                        x,
                        None,
                        None,
                        scr,
                    )
                })
                .collect();
            w += el.iter().sum::<f64>();
        }
        w
    }

    /// Internal force f = ∂W/∂x (length 3·nodes, overwritten); returns the energy.
    pub fn internal_force(&self, x: &[[f64; 3]], f: &mut [f64]) -> f64 {
        let tab = &self.table;
        let parts: Vec<(f64, Vec<f64>)> = (0..tab.num_elements())
            .into_par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), Vec::new()),
                |(buf, fl, buf2), t| {
                    let nloc = tab.elem_nodes[t].len();
                    let mut fe = vec![0.0; 3 * nloc];
                    let mut w = 0.0;
                    for q in tab.points_of(t) {
                        self.gather(q, x, buf);
                        let fr = tab.functions_at(q);
                        let k = fr.len();
                        fl.clear();
                        fl.resize(3 * k, 0.0);
                        w += tab.qp_w[q]
                            * point_kernel(
                                &self.refs[q],
                                &self.material,
                                &tab.grad[fr.clone()],
                                &tab.hess[fr.clone()],
                                buf,
                                Some(fl),
                                None,
                                self.membrane.is_none(),
                            );
                        for (i, e) in fr.enumerate() {
                            let li = tab.local[e] as usize;
                            for c in 0..3 {
                                fe[3 * li + c] += tab.qp_w[q] * fl[3 * i + c];
                            }
                        }
                    }
                    if let Some(am) = &self.membrane {
                        w += am.element(
                            t,
                            tab,
                            &self.refs,
                            &self.material,
                            x,
                            Some(&mut fe),
                            None,
                            buf2,
                        );
                    }
                    (w, fe)
                },
            )
            .collect();
        f.iter_mut().for_each(|v| *v = 0.0);
        let mut energy = 0.0;
        for (t, (w, fe)) in parts.into_iter().enumerate() {
            energy += w;
            for (li, &a) in tab.elem_nodes[t].iter().enumerate() {
                for c in 0..3 {
                    f[3 * a as usize + c] += fe[3 * li + c];
                }
            }
        }
        energy
    }

    /// Tangent K = ∂f/∂x into `asm` (zeroed first) and the internal force into `f`; returns the energy.
    pub fn tangent(&self, x: &[[f64; 3]], asm: &mut Assembler, f: &mut [f64]) -> Result<f64> {
        self.tangent_with_pressure(x, 0.0, asm, f)
    }

    /// As [`ShellModel::tangent`], plus the load stiffness −∂f_p/∂x of a follower pressure `p`
    /// (the current load level times the pressure per unit load), symmetrised so that the
    /// Cholesky solver applies: δf_p,a = ∫ p N_a (δa₁ × a₂ + a₁ × δa₂) dξ dη. Its antisymmetric
    /// part vanishes for pressure on a surface whose boundary does not move; elsewhere Newton
    /// then converges superlinearly rather than quadratically.
    pub fn tangent_with_pressure(
        &self,
        x: &[[f64; 3]],
        p: f64,
        asm: &mut Assembler,
        f: &mut [f64],
    ) -> Result<f64> {
        let tab = &self.table;
        asm.zero();
        f.iter_mut().for_each(|v| *v = 0.0);
        // Per-element energies, summed in element order afterwards: bitwise deterministic.
        let energies = std::sync::Mutex::new(vec![0.0f64; tab.num_elements()]);
        asm.try_assemble_par(
            |t, ke, fe| {
                let nloc = tab.elem_nodes[t].len();
                let ndof = 3 * nloc;
                let mut buf = Vec::new();
                let mut fl = Vec::new();
                let mut kl = Vec::new();
                let mut locs: Vec<usize> = Vec::new();
                let mut w = 0.0;
                for q in tab.points_of(t) {
                    self.gather(q, x, &mut buf);
                    let fr = tab.functions_at(q);
                    let k = fr.len();
                    fl.clear();
                    fl.resize(3 * k, 0.0);
                    kl.clear();
                    kl.resize(9 * k * k, 0.0);
                    let wq = tab.qp_w[q];
                    w += wq
                        * point_kernel(
                            &self.refs[q],
                            &self.material,
                            &tab.grad[fr.clone()],
                            &tab.hess[fr.clone()],
                            &buf,
                            Some(&mut fl),
                            Some(&mut kl),
                            self.membrane.is_none(),
                        );
                    locs.clear();
                    locs.extend(fr.clone().map(|e| tab.local[e] as usize));
                    if p != 0.0 {
                        // K_ab −= p w N_a (−N_b,1 [a₂]× + N_b,2 [a₁]×), then symmetrised.
                        let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
                        for (i, e) in fr.clone().enumerate() {
                            let g = tab.grad[e];
                            for c in 0..3 {
                                a1[c] += g[0] * buf[i][c];
                                a2[c] += g[1] * buf[i][c];
                            }
                        }
                        let cross = |v: [f64; 3]| [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
                        let (c1, c2) = (cross(a1), cross(a2));
                        for (i, ei) in fr.clone().enumerate() {
                            let na = tab.value[ei];
                            for (j, ej) in fr.clone().enumerate() {
                                let gb = tab.grad[ej];
                                for r in 0..3 {
                                    for c in 0..3 {
                                        let kab = -p * na * (-gb[0] * c2[r][c] + gb[1] * c1[r][c]);
                                        // Add ½ K_ab at (a r, b c) and ½ K_ab at (b c, a r).
                                        kl[(3 * i + r) * 3 * k + 3 * j + c] += 0.5 * kab;
                                        kl[(3 * j + c) * 3 * k + 3 * i + r] += 0.5 * kab;
                                    }
                                }
                            }
                        }
                    }
                    for (i, &li) in locs.iter().enumerate() {
                        for c in 0..3 {
                            fe[3 * li + c] += wq * fl[3 * i + c];
                        }
                        for (j, &lj) in locs.iter().enumerate() {
                            for a in 0..3 {
                                let row = (3 * li + a) * ndof + 3 * lj;
                                let src = (3 * i + a) * 3 * k + 3 * j;
                                for b in 0..3 {
                                    ke[row + b] += wq * kl[src + b];
                                }
                            }
                        }
                    }
                }
                if let Some(am) = &self.membrane {
                    let mut scr = Vec::new();
                    w += am.element(t, tab, &self.refs, &self.material, x, Some(fe), Some(ke), &mut scr);
                }
                if !w.is_finite() {
                    return Err(Error::Input(format!(
                        "element {t}: non-finite strain energy (collapsed or inverted current geometry)"
                    )));
                }
                energies.lock().unwrap()[t] = w;
                Ok(())
            },
            Some(f),
        )?;
        Ok(energies.into_inner().unwrap().iter().sum())
    }
}
