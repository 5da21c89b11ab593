//! A shell discretised on a basis: reference geometry precomputed at every quadrature point,
//! energy, internal force and tangent assembled in parallel into faer sparse storage.
//!
//! Unknowns are the current control points `x_a ∈ R³` (3 DOFs per node, DOF = 3a + i).
//! The reference configuration `X_a` is fixed; forces are ∂W/∂x (internal force, no sign flip).

use super::assumed::{AssumedMembrane, MembraneStrain, NM};
use super::jet_kernel::{PointForms, Want, mirror_upper_blocks, packed_plane_stress};
use super::kinematics::RefPoint;
use super::material::ShellMaterial;
use crate::basis::table::BasisTable;
use crate::error::{Error, Result};
use crate::linalg::{Assembler, DofPattern};
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::Arc;

/// The discrete shell: basis table, reference points and material.
pub struct ShellModel {
    pub table: BasisTable,
    /// Private: the per-point C̃ below is precomputed from it.
    material: ShellMaterial,
    /// Reference control points.
    pub x0: Vec<[f64; 3]>,
    refs: Vec<RefPoint>,
    /// C̃ = Qᵀ C Q per point (reference data and material only).
    ctilde: Vec<nalgebra::Matrix3<f64>>,
    /// Offsets of the element vectors in the force buffer.
    fe_ptr: Vec<usize>,
    /// Element energies and vectors of the last force evaluation (reused, no allocation).
    force_buffer: std::sync::Mutex<(Vec<f64>, Vec<f64>)>,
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
        let refs = refs?;
        let ctilde = refs
            .iter()
            .map(|rp| packed_plane_stress(rp, &material))
            .collect();
        let mut fe_ptr = vec![0];
        for nodes in &table.elem_nodes {
            fe_ptr.push(fe_ptr.last().unwrap() + 3 * nodes.len());
        }
        Ok(ShellModel {
            table,
            material,
            x0,
            refs,
            ctilde,
            fe_ptr,
            force_buffer: Default::default(),
            pattern,
            membrane: None,
        })
    }

    /// Uses the assumed membrane strain `variant` ([`super::assumed`]); `basis` is the basis
    /// the table was built on (for the edge points of the Regge variant).
    pub fn with_membrane_strain(
        self,
        variant: MembraneStrain,
        basis: &dyn crate::basis::Basis,
    ) -> Result<ShellModel> {
        self.with_assumed_membrane(variant, variant.default_stabilization(), basis)
    }

    /// [`ShellModel::with_membrane_strain`] with the stabilization α of
    /// [`AssumedMembrane::stabilize`] (None: none; an error for `exact` and `l2-p0`).
    pub fn with_assumed_membrane(
        mut self,
        variant: MembraneStrain,
        stabilization: Option<f64>,
        basis: &dyn crate::basis::Basis,
    ) -> Result<ShellModel> {
        self.membrane = AssumedMembrane::build(variant, basis, &self.table, &self.x0)?;
        match (&mut self.membrane, stabilization) {
            (Some(am), Some(alpha)) => am.stabilize(
                basis,
                &self.table,
                &self.refs,
                self.material.thickness(),
                alpha,
            )?,
            (None, Some(_)) => {
                return Err(Error::Input(format!(
                    "membrane stabilization needs an assumed membrane strain, not {variant}"
                )));
            }
            _ => {}
        }
        if let Some(am) = &mut self.membrane {
            am.precompute_linear(&self.table, &self.refs, &self.material);
        }
        Ok(self)
    }

    /// α of the stabilized membrane strain, if any.
    pub fn membrane_stabilization(&self) -> Option<f64> {
        self.membrane.as_ref().and_then(|m| m.stabilization())
    }

    pub fn membrane_strain(&self) -> MembraneStrain {
        self.membrane
            .as_ref()
            .map_or(MembraneStrain::Exact, |m| m.variant)
    }

    pub fn material(&self) -> &ShellMaterial {
        &self.material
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

    /// Runs `body` with this thread's element scratch (kept between calls: no allocation in
    /// assembly once it has grown).
    fn with_scratch<R>(body: impl FnOnce(&mut Scratch) -> R) -> R {
        thread_local! {
            static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
        }
        SCRATCH.with(|s| body(&mut s.borrow_mut()))
    }

    /// The bending (and, for the exact strain, membrane) part of element `t` from the point
    /// kernels in jet form: energy returned, force and upper block triangle of the tangent
    /// accumulated into `fe` / `ke` (local numbering of `table.elem_nodes[t]`).
    fn element_points(
        &self,
        t: usize,
        x: &[[f64; 3]],
        want: Want,
        sc: &mut Scratch,
        mut fe: Option<&mut [f64]>,
        mut ke: Option<&mut [f64]>,
    ) -> f64 {
        let tab = &self.table;
        let nodes = &tab.elem_nodes[t];
        let ndof = 3 * nodes.len();
        sc.xe.clear();
        sc.xe.extend(nodes.iter().map(|&a| x[a as usize]));
        let membrane = self.membrane.is_none();
        let mut w = 0.0;
        for q in tab.points_of(t) {
            let fr = tab.functions_at(q);
            let locs = &tab.local[fr.clone()];
            sc.xq.clear();
            sc.xq.extend(locs.iter().map(|&l| sc.xe[l as usize]));
            let (g, h) = (&tab.grad[fr.clone()], &tab.hess[fr]);
            let rp = &self.refs[q];
            sc.forms.eval(
                rp,
                &self.ctilde[q],
                &self.material,
                g,
                h,
                &sc.xq,
                membrane,
                want,
                tab.qp_w[q] * rp.da(),
            );
            w += sc.forms.energy;
            if let Some(fe) = fe.as_deref_mut() {
                sc.forms.add_force(g, h, locs, fe);
            }
            if let Some(ke) = ke.as_deref_mut() {
                sc.forms.add_tangent_upper(g, h, locs, ke, ndof);
            }
        }
        w
    }

    /// Strain energy W(x) = Σ_q w_q W_q dA_q. The elements are evaluated in parallel and
    /// summed in element order, so the value is the same bits on every run and thread count.
    pub fn energy(&self, x: &[[f64; 3]]) -> f64 {
        let parts: Vec<f64> = (0..self.table.num_elements())
            .into_par_iter()
            .map(|t| {
                Self::with_scratch(|sc| {
                    let mut w = self.element_points(t, x, Want::Energy, sc, None, None);
                    if let Some(am) = &self.membrane {
                        w += am.element(
                            t,
                            &self.table,
                            &self.refs,
                            &self.material,
                            x,
                            None,
                            None,
                            &mut sc.am,
                        );
                    }
                    w
                })
            })
            .collect();
        parts.iter().sum()
    }

    /// Internal force f = ∂W/∂x (length 3·nodes, overwritten); returns the energy. The element
    /// vectors are computed in parallel into one buffer and added in element order (the same
    /// bits on every run and thread count).
    pub fn internal_force(&self, x: &[[f64; 3]], f: &mut [f64]) -> f64 {
        let tab = &self.table;
        let ne = tab.num_elements();
        let mut buf = self.force_buffer.lock().unwrap_or_else(|e| e.into_inner());
        let (w_el, fe_all) = &mut *buf;
        w_el.resize(ne, 0.0);
        fe_all.clear();
        fe_all.resize(*self.fe_ptr.last().unwrap_or(&0), 0.0);
        // Element vectors in disjoint slices of one buffer.
        let mut slots: Vec<(usize, &mut f64, &mut [f64])> = Vec::with_capacity(ne);
        let mut rest = &mut fe_all[..];
        for (t, w) in w_el.iter_mut().enumerate() {
            let (head, tail) = rest.split_at_mut(self.fe_ptr[t + 1] - self.fe_ptr[t]);
            slots.push((t, w, head));
            rest = tail;
        }
        slots
            .into_par_iter()
            .with_min_len(8)
            .for_each(|(t, w, fe)| {
                *w = Self::with_scratch(|sc| {
                    let mut w = self.element_points(t, x, Want::Force, sc, Some(fe), None);
                    if let Some(am) = &self.membrane {
                        w += am.element(
                            t,
                            tab,
                            &self.refs,
                            &self.material,
                            x,
                            Some(fe),
                            None,
                            &mut sc.am,
                        );
                    }
                    w
                });
            });
        f.iter_mut().for_each(|v| *v = 0.0);
        for (t, nodes) in tab.elem_nodes.iter().enumerate() {
            let fe = &fe_all[self.fe_ptr[t]..self.fe_ptr[t + 1]];
            for (li, &a) in nodes.iter().enumerate() {
                for c in 0..3 {
                    f[3 * a as usize + c] += fe[3 * li + c];
                }
            }
        }
        w_el.iter().sum()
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
        self.tangent_impl(x, p, None, asm, f)
    }

    /// Strain moments of the assumed membrane per element at `x`, linearised along `dx`
    /// (the membrane state of the mixed-integration-point Newton); None without an assumed
    /// membrane strain.
    pub fn linearised_membrane_state(
        &self,
        x: &[[f64; 3]],
        dx: &[[f64; 3]],
    ) -> Option<Vec<[f64; NM]>> {
        use rayon::prelude::*;
        let am = self.membrane.as_ref()?;
        Some(
            (0..self.table.num_elements())
                .into_par_iter()
                .map(|t| am.linearised_moments(t, &self.table, x, dx))
                .collect(),
        )
    }

    /// As [`ShellModel::tangent_with_pressure`], with the assumed membrane's stress taken from
    /// the per-element strain moments `m_state` (see [`AssumedMembrane::element_tangent_at`]);
    /// `f` receives the bending part of the force only.
    pub fn tangent_with_membrane_state(
        &self,
        x: &[[f64; 3]],
        p: f64,
        m_state: &[[f64; NM]],
        asm: &mut Assembler,
        f: &mut [f64],
    ) -> Result<f64> {
        self.tangent_impl(x, p, Some(m_state), asm, f)
    }

    fn tangent_impl(
        &self,
        x: &[[f64; 3]],
        p: f64,
        m_state: Option<&[[f64; NM]]>,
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
                let ndof = 3 * tab.elem_nodes[t].len();
                let w = Self::with_scratch(|sc| {
                    let mut w = self.element_points(t, x, Want::Tangent, sc, Some(fe), Some(ke));
                    mirror_upper_blocks(ke, ndof);
                    if p != 0.0 {
                        self.add_pressure_stiffness(t, x, p, ke);
                    }
                    if let Some(am) = &self.membrane {
                        w += match m_state {
                            Some(ms) => am.element_tangent_at(
                                t,
                                tab,
                                &self.refs,
                                &self.material,
                                x,
                                &ms[t],
                                ke,
                                &mut sc.am,
                            ),
                            None => am.element(
                                t,
                                tab,
                                &self.refs,
                                &self.material,
                                x,
                                Some(fe),
                                Some(ke),
                                &mut sc.am,
                            ),
                        };
                    }
                    w
                });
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

    /// The tangent and force assembled with the reference point kernel of [`super::element`]
    /// (one 3k × 3k point matrix at a time), as before the jet forms: kept to check
    /// [`ShellModel::tangent`] against it and to time the two in one run (`rkdms bench points`).
    #[doc(hidden)]
    pub fn tangent_reference(
        &self,
        x: &[[f64; 3]],
        asm: &mut Assembler,
        f: &mut [f64],
    ) -> Result<f64> {
        use super::element::point_kernel;
        let tab = &self.table;
        asm.zero();
        f.iter_mut().for_each(|v| *v = 0.0);
        let energies = std::sync::Mutex::new(vec![0.0f64; tab.num_elements()]);
        asm.try_assemble_par(
            |t, ke, fe| {
                let ndof = 3 * tab.elem_nodes[t].len();
                let (mut xq, mut fl, mut kl) = (Vec::new(), Vec::new(), Vec::new());
                let mut w = 0.0;
                for q in tab.points_of(t) {
                    let fr = tab.functions_at(q);
                    let k = fr.len();
                    xq.clear();
                    xq.extend(tab.node[fr.clone()].iter().map(|&a| x[a as usize]));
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
                            &xq,
                            Some(&mut fl),
                            Some(&mut kl),
                            self.membrane.is_none(),
                        );
                    let locs = &tab.local[fr];
                    for (i, &li) in locs.iter().enumerate() {
                        let li = li as usize;
                        for c in 0..3 {
                            fe[3 * li + c] += wq * fl[3 * i + c];
                        }
                        for (j, &lj) in locs.iter().enumerate() {
                            let lj = lj as usize;
                            for a in 0..3 {
                                for b in 0..3 {
                                    ke[(3 * li + a) * ndof + 3 * lj + b] +=
                                        wq * kl[(3 * i + a) * 3 * k + 3 * j + b];
                                }
                            }
                        }
                    }
                }
                if let Some(am) = &self.membrane {
                    let mut scr = Vec::new();
                    w += am.element(
                        t,
                        tab,
                        &self.refs,
                        &self.material,
                        x,
                        Some(fe),
                        Some(ke),
                        &mut scr,
                    );
                }
                energies.lock().unwrap()[t] = w;
                Ok(())
            },
            Some(f),
        )?;
        Ok(energies.into_inner().unwrap().iter().sum())
    }

    /// Adds the symmetrised load stiffness of a follower pressure `p` on element `t` to `ke`:
    /// K_ab −= p w N_a (−N_b,1 \[a₂\]× + N_b,2 \[a₁\]×), half at (a, b) and half transposed at (b, a).
    fn add_pressure_stiffness(&self, t: usize, x: &[[f64; 3]], p: f64, ke: &mut [f64]) {
        let tab = &self.table;
        let ndof = 3 * tab.elem_nodes[t].len();
        for q in tab.points_of(t) {
            let fr = tab.functions_at(q);
            let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
            for e in fr.clone() {
                let (g, xa) = (tab.grad[e], x[tab.node[e] as usize]);
                for c in 0..3 {
                    a1[c] += g[0] * xa[c];
                    a2[c] += g[1] * xa[c];
                }
            }
            let cross = |v: [f64; 3]| [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
            let (c1, c2) = (cross(a1), cross(a2));
            let wq = tab.qp_w[q];
            for ei in fr.clone() {
                let (na, li) = (tab.value[ei], tab.local[ei] as usize);
                for ej in fr.clone() {
                    let (gb, lj) = (tab.grad[ej], tab.local[ej] as usize);
                    for r in 0..3 {
                        for c in 0..3 {
                            let kab = -wq * p * na * (-gb[0] * c2[r][c] + gb[1] * c1[r][c]);
                            ke[(3 * li + r) * ndof + 3 * lj + c] += 0.5 * kab;
                            ke[(3 * lj + c) * ndof + 3 * li + r] += 0.5 * kab;
                        }
                    }
                }
            }
        }
    }
}

/// Per-thread scratch of the element loops.
#[derive(Default)]
struct Scratch {
    /// Current control points of the element (local order).
    xe: Vec<[f64; 3]>,
    /// Current control points of the functions at one point.
    xq: Vec<[f64; 3]>,
    forms: PointForms,
    /// Scratch of the assumed membrane strain.
    am: Vec<f64>,
}
