//! Consistent mass matrix `M_ab = ∫ ρ h N_a N_b dA₀ · I₃` of one shell body, stored on the
//! stiffness pattern of the body (so the iteration matrix is an axpy of value arrays).
//!
//! Row-sum lumping is deliberately not offered: RK vertex functions integrate to ≈ 0.
//! The integrand N_a N_b dA is integrated with its own rule (default `cells-deg4`, exact for
//! the piecewise quadratic products on flat cells), independent of the stiffness rule.

use crate::basis::table::BasisTable;
use crate::error::{Error, Result};
use crate::linalg::{Assembler, sparse_matvec};
use crate::shell::model::ShellModel;

/// Mass of one body on its stiffness pattern.
#[derive(Clone, Debug)]
pub struct MassMatrix {
    /// Values on `model.pattern()` (3 × 3 blocks m_ab I₃).
    pub asm: Assembler,
    /// Mass per unit reference area ρh (kg/m²).
    pub areal_density: f64,
    /// The scalar node matrix m_ab row by row (`node_ptr`, `node_col`, `node_val`): M x costs a
    /// ninth of the 3 × 3-block product on the pattern, whose blocks are m_ab I₃.
    node_ptr: Vec<usize>,
    node_col: Vec<u32>,
    node_val: Vec<f64>,
}

/// Reference area element |X,ξ × X,η| at point `q` of `tab` for reference control points `x0`.
fn area_element(tab: &BasisTable, q: usize, x0: &[[f64; 3]]) -> f64 {
    let (mut a1, mut a2) = ([0.0; 3], [0.0; 3]);
    for e in tab.functions_at(q) {
        let g = tab.grad[e];
        let x = x0[tab.node[e] as usize];
        for c in 0..3 {
            a1[c] += g[0] * x[c];
            a2[c] += g[1] * x[c];
        }
    }
    let n = [
        a1[1] * a2[2] - a1[2] * a2[1],
        a1[2] * a2[0] - a1[0] * a2[2],
        a1[0] * a2[1] - a1[1] * a2[0],
    ];
    (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

impl MassMatrix {
    /// Assembles `ρh ∫ N_a N_b dA₀` with the points of `mass_table` (built on the same basis as
    /// the model). Every entry must fall in the model's pattern.
    pub fn new(model: &ShellModel, mass_table: &BasisTable, areal_density: f64) -> Result<Self> {
        let mut asm = Self::start(model, areal_density)?;
        Self::accumulate(model, mass_table, 0, areal_density, &mut asm)?;
        Ok(Self::finish(asm, areal_density))
    }

    /// As [`MassMatrix::new`], with the basis evaluated at `rule` batch by batch
    /// ([`BasisTable::for_each_batch`]): the table of a cell rule (hundreds of points per
    /// element) never exists for all elements at once.
    pub fn from_rule(
        model: &ShellModel,
        basis: &dyn crate::basis::Basis,
        rule: &crate::quadrature::Rule,
        areal_density: f64,
    ) -> Result<Self> {
        let mut asm = Self::start(model, areal_density)?;
        BasisTable::for_each_batch(basis, rule, |start, tab| {
            Self::accumulate(model, tab, start, areal_density, &mut asm)
        })?;
        Ok(Self::finish(asm, areal_density))
    }

    fn start(model: &ShellModel, areal_density: f64) -> Result<Assembler> {
        if !(areal_density.is_finite() && areal_density > 0.0) {
            return Err(Error::Input(format!(
                "mass: areal density rho*h = {areal_density} must be positive and finite"
            )));
        }
        Ok(Assembler::new(model.pattern().clone()))
    }

    /// Adds the elements of `mass_table` (element `i` of the table is element `first + i`).
    fn accumulate(
        model: &ShellModel,
        mass_table: &BasisTable,
        first: usize,
        areal_density: f64,
        asm: &mut Assembler,
    ) -> Result<()> {
        let pattern = asm.pattern().clone();
        let vals = asm.values_mut();
        let mut loc: Vec<f64> = Vec::new();
        for t in 0..mass_table.num_elements() {
            let nodes = &mass_table.elem_nodes[t];
            let k = nodes.len();
            loc.clear();
            loc.resize(k * k, 0.0);
            for q in mass_table.points_of(t) {
                let w = mass_table.qp_w[q] * area_element(mass_table, q, &model.x0) * areal_density;
                let fr = mass_table.functions_at(q);
                for i in fr.clone() {
                    let li = mass_table.local[i] as usize;
                    let wi = w * mass_table.value[i];
                    for j in fr.clone() {
                        loc[li * k + mass_table.local[j] as usize] += wi * mass_table.value[j];
                    }
                }
            }
            for (li, &a) in nodes.iter().enumerate() {
                for (lj, &b) in nodes.iter().enumerate() {
                    let m = loc[li * k + lj];
                    for c in 0..3 {
                        let (r, s) = (3 * a as usize + c, 3 * b as usize + c);
                        let p = pattern.position(r, s).ok_or_else(|| {
                            Error::Linalg(format!(
                                "mass: entry (node {a}, node {b}) of element {} is not in the stiffness pattern",
                                first + t
                            ))
                        })?;
                        vals[p] += m;
                    }
                }
            }
        }
        Ok(())
    }

    fn finish(asm: Assembler, areal_density: f64) -> Self {
        let pattern = asm.pattern().clone();
        let (mut node_ptr, mut node_col, mut node_val) = (vec![0], Vec::new(), Vec::new());
        let vals = asm.values();
        for a in 0..pattern.num_nodes() {
            for &b in pattern.node_adjacency(a) {
                let p = pattern
                    .position(3 * a, 3 * b as usize)
                    .expect("adjacent nodes are in the pattern");
                node_col.push(b);
                node_val.push(vals[p]);
            }
            node_ptr.push(node_col.len());
        }
        MassMatrix {
            asm,
            areal_density,
            node_ptr,
            node_col,
            node_val,
        }
    }

    /// `y = M x`.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for a in 0..self.node_ptr.len() - 1 {
            let mut acc = [0.0; 3];
            for k in self.node_ptr[a]..self.node_ptr[a + 1] {
                let (b, m) = (self.node_col[k] as usize, self.node_val[k]);
                for c in 0..3 {
                    acc[c] += m * x[3 * b + c];
                }
            }
            y[3 * a..3 * a + 3].copy_from_slice(&acc);
        }
    }

    /// `y = M x` with the 3 × 3-block product on the pattern (for tests of [`Self::apply`]).
    #[doc(hidden)]
    pub fn apply_blocks(&self, x: &[f64], y: &mut [f64]) {
        sparse_matvec(self.asm.matrix(), x, y);
    }

    /// `xᵀ M y`.
    pub fn inner(&self, x: &[f64], y: &[f64]) -> f64 {
        let mut my = vec![0.0; x.len()];
        self.apply(y, &mut my);
        x.iter().zip(&my).map(|(a, b)| a * b).sum()
    }

    /// Mass, centroid and inertia tensor about the origin (tensor convention,
    /// `I = ∫ρh (|x|² 1 − x xᵀ) dA`) of the discrete body at control points `x`, from M alone.
    pub fn properties(&self, x: &[[f64; 3]]) -> MassProperties {
        let n = x.len();
        let comp = |c: usize| -> Vec<f64> {
            let mut v = vec![0.0; 3 * n];
            for a in 0..n {
                v[3 * a] = x[a][c];
            }
            v
        };
        let mut one = vec![0.0; 3 * n];
        for a in 0..n {
            one[3 * a] = 1.0;
        }
        let mass = self.inner(&one, &one);
        let xs = [comp(0), comp(1), comp(2)];
        let mut first = [0.0; 3];
        let mut second = [[0.0; 3]; 3];
        for i in 0..3 {
            first[i] = self.inner(&one, &xs[i]);
            for j in 0..3 {
                second[i][j] = self.inner(&xs[i], &xs[j]);
            }
        }
        let tr = second[0][0] + second[1][1] + second[2][2];
        let mut inertia = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                inertia[i][j] = if i == j { tr } else { 0.0 } - second[i][j];
            }
        }
        MassProperties {
            mass,
            centroid: [first[0] / mass, first[1] / mass, first[2] / mass],
            inertia,
        }
    }
}

/// Mass properties (kg, m, kg m²).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MassProperties {
    pub mass: f64,
    pub centroid: [f64; 3],
    /// About the origin of the coordinates used.
    pub inertia: [[f64; 3]; 3],
}
