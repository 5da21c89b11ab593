//! Plane-stress membranes on a mapped parametric domain, and the infinite plate with a hole
//! (benchmarks.md §1, the membrane test of paper §5.1).
//!
//! Physical coordinates `X(ξ)` come from an analytic map with Jacobian `J = ∂X/∂ξ`;
//! physical gradients are `∇_X N = J⁻ᵀ ∇_ξ N`, areas `dA = det J dξ`. Stresses (σ_xx, σ_yy, σ_xy)
//! follow Hooke's law for plane stress, `σ = E/(1 − ν²) [ε_xx + ν ε_yy, ε_yy + ν ε_xx, (1 − ν)/2 γ_xy]`.

use super::exact::Kirsch;
use super::{SolveStats, assemble_blocks, pattern, solve_constrained};
use crate::basis::Basis;
use crate::basis::table::BasisTable;
use crate::constraints::{EdgePoints, EdgeQuantity, Row, edge_pieces, edge_rows, nodal_rows};
use crate::error::{Error, Result};
use crate::geom::Vec2;
use crate::mesh::maps::PlateHoleMap;
use nalgebra::Matrix2;

/// A smooth map of the parametric domain onto the physical plane.
pub trait PlanarMap: Sync {
    /// `X(ξ)` and `J = ∂X/∂ξ` (`J[(i, j)] = ∂X_i/∂ξ_j`).
    fn eval(&self, p: &Vec2) -> (Vec2, Matrix2<f64>);
}

impl PlanarMap for PlateHoleMap {
    fn eval(&self, p: &Vec2) -> (Vec2, Matrix2<f64>) {
        PlateHoleMap::eval(self, p)
    }
}

/// The identity map (parametric = physical).
pub struct Identity;
impl PlanarMap for Identity {
    fn eval(&self, p: &Vec2) -> (Vec2, Matrix2<f64>) {
        (*p, Matrix2::identity())
    }
}

/// Physical gradients of every function entry and `det J` at every point of a table.
pub struct MappedTable {
    pub grad: Vec<[f64; 2]>,
    pub detj: Vec<f64>,
    pub x: Vec<Vec2>,
}

impl MappedTable {
    pub fn new(table: &BasisTable, map: &dyn PlanarMap) -> Result<MappedTable> {
        let mut grad = vec![[0.0; 2]; table.node.len()];
        let mut detj = Vec::with_capacity(table.num_points());
        let mut x = Vec::with_capacity(table.num_points());
        for q in 0..table.num_points() {
            let (xq, j) = map.eval(&table.qp_pos[q]);
            let dj = j.determinant();
            if dj.is_nan() || dj <= 0.0 {
                return Err(Error::Input(format!(
                    "the map is not orientation-preserving at ({}, {}): det J = {dj:e}",
                    table.qp_pos[q].x, table.qp_pos[q].y
                )));
            }
            let jit = j.try_inverse().unwrap().transpose();
            for i in table.functions_at(q) {
                let g = jit * Vec2::new(table.grad[i][0], table.grad[i][1]);
                grad[i] = [g.x, g.y];
            }
            detj.push(dj);
            x.push(xq);
        }
        Ok(MappedTable { grad, detj, x })
    }
}

/// Plane-stress material.
#[derive(Clone, Copy, Debug)]
pub struct PlaneStress {
    pub e: f64,
    pub nu: f64,
}

impl PlaneStress {
    pub fn new(e: f64, nu: f64) -> Result<PlaneStress> {
        if !(e > 0.0 && e.is_finite()) {
            return Err(Error::Input(format!(
                "Young's modulus E = {e} must be positive"
            )));
        }
        if !(nu > -1.0 && nu < 0.5) {
            return Err(Error::Input(format!(
                "Poisson ratio ν = {nu} must lie in (-1, 0.5)"
            )));
        }
        Ok(PlaneStress { e, nu })
    }
    /// Stress from the displacement gradient (∂u_x/∂X, ∂u_x/∂Y, ∂u_y/∂X, ∂u_y/∂Y).
    pub fn stress(&self, du: [f64; 4]) -> [f64; 3] {
        let c = self.e / (1.0 - self.nu * self.nu);
        let (exx, eyy, gxy) = (du[0], du[3], du[1] + du[2]);
        [
            c * (exx + self.nu * eyy),
            c * (eyy + self.nu * exx),
            c * 0.5 * (1.0 - self.nu) * gxy,
        ]
    }
}

/// Stiffness matrix of a plane-stress membrane (2 DOFs per node: u_x, u_y).
pub fn stiffness(
    table: &BasisTable,
    mt: &MappedTable,
    num_nodes: usize,
    mat: PlaneStress,
) -> Result<crate::linalg::Assembler> {
    let pat = pattern(table, num_nodes, 2)?;
    let c = mat.e / (1.0 - mat.nu * mat.nu);
    let (nu, s) = (mat.nu, 0.5 * (1.0 - mat.nu));
    // Find the point of each function entry for det J.
    let mut entry_qp = vec![0u32; table.node.len()];
    for q in 0..table.num_points() {
        for i in table.functions_at(q) {
            entry_qp[i] = q as u32;
        }
    }
    Ok(assemble_blocks(table, &pat, 2, |q, i, j, out| {
        let (gi, gj) = (mt.grad[i], mt.grad[j]);
        let w = c * mt.detj[q];
        out[0] = w * (gi[0] * gj[0] + s * gi[1] * gj[1]);
        out[1] = w * (nu * gi[0] * gj[1] + s * gi[1] * gj[0]);
        out[2] = w * (nu * gi[1] * gj[0] + s * gi[0] * gj[1]);
        out[3] = w * (gi[1] * gj[1] + s * gi[0] * gj[0]);
    }))
}

/// `∫ t(X) · N ds` over the boundary edges carrying `tags`, with the traction `t(X, n)` a
/// function of the physical point and outward unit normal. Integrated with 5 Gauss points on
/// every polynomial piece of each edge (the tractions vary along the edges).
pub fn traction_load(
    basis: &dyn Basis,
    map: &dyn PlanarMap,
    tags: &[u32],
    traction: &dyn Fn(&Vec2, &Vec2) -> [f64; 2],
) -> Result<Vec<f64>> {
    let mesh = basis.mesh();
    let mut f = vec![0.0; 2 * basis.num_functions()];
    let mut bp = crate::basis::BasisPoint::default();
    // Gauss-Legendre 5 on [0, 1].
    let (gx, gw) = crate::quadrature::gauss_legendre(5)?;
    for e in mesh.boundary_edges() {
        if !tags.contains(&mesh.edge_tag[e]) {
            continue;
        }
        let ep = edge_pieces(basis, e)?;
        let (t, a, tan, bounds) = (ep.triangle, ep.a, ep.b - ep.a, ep.breaks);
        let inward = if basis.evaluable_on_edges() {
            0.0
        } else {
            1e-3 * ep.hmin
        };
        let centroid = {
            let tri = mesh.triangle_points(t);
            (tri[0] + tri[1] + tri[2]) / 3.0
        };
        for w in bounds.windows(2) {
            for (xg, wg) in gx.iter().zip(&gw) {
                // gauss_legendre is on [-1, 1].
                let sp = w[0] + 0.5 * (xg + 1.0) * (w[1] - w[0]);
                let ws = 0.5 * wg * (w[1] - w[0]);
                let mut x = a + sp * tan;
                let (xp, j) = map.eval(&x);
                let tphys = j * tan;
                let mut n = Vec2::new(tphys.y, -tphys.x).normalize();
                let (xc, _) = map.eval(&centroid);
                if n.dot(&(xc - xp)) > 0.0 {
                    n = -n;
                }
                let tr = traction(&xp, &n);
                let ds = tphys.norm() * ws;
                if inward > 0.0 {
                    x += inward * (centroid - x).normalize();
                }
                basis.eval(t, &x, &mut bp)?;
                for i in 0..bp.len() {
                    let a = bp.nodes[i] as usize;
                    f[2 * a] += ds * tr[0] * bp.value[i];
                    f[2 * a + 1] += ds * tr[1] * bp.value[i];
                }
            }
        }
    }
    Ok(f)
}

/// Result of the plate-with-hole benchmark.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HoleResult {
    pub coef: Vec<f64>,
    pub stats: SolveStats,
    /// Absolute L² stress error `(∫ |Δσ_xx|² + |Δσ_yy|² + 2|Δσ_xy|² dA)^½`.
    pub l2_stress_error: f64,
    /// Relative to the same norm of the exact stress.
    pub l2_stress_error_rel: f64,
}

/// Solves the quarter plate with a hole under the exact Kirsch tractions on the outer edges and
/// symmetry conditions (u_x = 0 on "left", u_y = 0 on "bottom"); the hole is traction-free.
/// `fine` is a table with a much finer rule used only for the error integral.
pub fn plate_with_hole(
    basis: &dyn Basis,
    table: &BasisTable,
    fine: &BasisTable,
    map: &dyn PlanarMap,
    kirsch: &Kirsch,
    nodal_bc: bool,
) -> Result<HoleResult> {
    let mesh = basis.mesh();
    let tag = |name: &str| {
        mesh.tag_id(name)
            .ok_or_else(|| Error::Input(format!("the mesh has no boundary tag '{name}'")))
    };
    let (left, bottom, right, top) = (tag("left")?, tag("bottom")?, tag("right")?, tag("top")?);
    let mat = PlaneStress::new(kirsch.e, kirsch.nu)?;
    let n = basis.num_functions();
    let mt = MappedTable::new(table, map)?;
    let k = stiffness(table, &mt, n, mat)?;
    let f = traction_load(basis, map, &[right, top], &|x, nrm| {
        let s = kirsch.stress(x);
        [s[0] * nrm.x + s[2] * nrm.y, s[2] * nrm.x + s[1] * nrm.y]
    })?;
    let zero = |_: &Vec2| 0.0;
    let mut rows: Vec<Row> = Vec::new();
    if nodal_bc {
        rows.extend(nodal_rows(mesh, &[left], 0, 2, &zero));
        rows.extend(nodal_rows(mesh, &[bottom], 1, 2, &zero));
    } else {
        let pts = EdgePoints::for_basis(basis);
        rows.extend(edge_rows(
            basis,
            &[left],
            EdgeQuantity::Value,
            0,
            2,
            &zero,
            &pts,
        )?);
        rows.extend(edge_rows(
            basis,
            &[bottom],
            EdgeQuantity::Value,
            1,
            2,
            &zero,
            &pts,
        )?);
    }
    let (coef, stats) = solve_constrained(&k, &f, &rows)?;
    let (l2_stress_error, norm) = stress_error(fine, map, &coef, mat, &|x| kirsch.stress(x))?;
    Ok(HoleResult {
        coef,
        stats,
        l2_stress_error,
        l2_stress_error_rel: l2_stress_error / norm,
    })
}

/// Absolute L² stress error and the L² norm of the exact stress, integrated on `fine`.
pub fn stress_error(
    fine: &BasisTable,
    map: &dyn PlanarMap,
    coef: &[f64],
    mat: PlaneStress,
    exact: &dyn Fn(&Vec2) -> [f64; 3],
) -> Result<(f64, f64)> {
    let mt = MappedTable::new(fine, map)?;
    let (mut e2, mut n2) = (0.0, 0.0);
    for q in 0..fine.num_points() {
        let mut du = [0.0; 4];
        for i in fine.functions_at(q) {
            let a = fine.node[i] as usize;
            let g = mt.grad[i];
            du[0] += coef[2 * a] * g[0];
            du[1] += coef[2 * a] * g[1];
            du[2] += coef[2 * a + 1] * g[0];
            du[3] += coef[2 * a + 1] * g[1];
        }
        let s = mat.stress(du);
        let se = exact(&mt.x[q]);
        let w = fine.qp_w[q] * mt.detj[q];
        e2 += w * ((s[0] - se[0]).powi(2) + (s[1] - se[1]).powi(2) + 2.0 * (s[2] - se[2]).powi(2));
        n2 += w * (se[0].powi(2) + se[1].powi(2) + 2.0 * se[2].powi(2));
    }
    Ok((e2.sqrt(), n2.sqrt()))
}
