//! Quadratic DMS-splines (paper Eq. 4) merged to one function per node (dms.md §2).
//!
//! For a triangle `I = [t0, t1, t2]` and `|β| = 2`, `N_β^I = |d(t_{0,β0}, t_{1,β1}, t_{2,β2})| M(· | V_β^I)`.
//! The function of β = 200/020/002 belongs to a vertex node, 110/011/101 to an edge-midpoint node;
//! functions of all triangles mapped to one node are summed into one merged function `Ñ_a`
//! (V + E functions). The merged basis is C¹ (knots in general position), a partition of unity
//! (with `Out` boundary clouds) and spans all quadratics, but its coefficients are control points,
//! not nodal values: use [`Basis::quasi_interpolate`] (the blossom quasi-interpolant of §2.3) to
//! represent a given function.

use super::knots::{BETAS, KnotNet, KnotParams, knot_set};
use super::simplex::{CellLeaves, CellShape, QuadraticPlan, SIDE_UNSURE, knot_pairs, segment_side};
use super::{Basis, BasisPoint, Jet};
use crate::error::Result;
use crate::geom::{Vec2, d};
use crate::mesh::Mesh;

/// Local node (index into [`Mesh::triangle_nodes`]) of each β in [`BETAS`] order.
pub const BETA_NODE: [usize; 6] = [0, 3, 5, 1, 4, 2];

#[derive(Clone, Debug)]
struct DmsFunction {
    plan: QuadraticPlan,
    scale: f64,
    node: u32,
    knots: [Vec2; 5],
}

/// The merged quadratic DMS basis on a mesh.
#[derive(Clone, Debug)]
pub struct Dms {
    mesh: Mesh,
    net: KnotNet,
    params: KnotParams,
    funcs: Vec<DmsFunction>,
    /// Per triangle: indices of the functions whose support may meet it.
    cand: Vec<Vec<u32>>,
}

fn bbox(pts: &[Vec2]) -> (Vec2, Vec2) {
    let (mut lo, mut hi) = (pts[0], pts[0]);
    for p in &pts[1..] {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

fn overlap(a: &(Vec2, Vec2), b: &(Vec2, Vec2)) -> bool {
    a.0.x <= b.1.x && b.0.x <= a.1.x && a.0.y <= b.1.y && b.0.y <= a.1.y
}

impl Dms {
    pub fn new(mesh: Mesh, params: &KnotParams) -> Result<Dms> {
        let net = KnotNet::build(&mesh, params)?;
        let nt = mesh.num_triangles();
        let mut funcs = Vec::with_capacity(6 * nt);
        for t in 0..nt {
            let c = net.triangle_clouds(&mesh, t);
            let nodes = mesh.triangle_nodes(t);
            for (b, beta) in BETAS.iter().enumerate() {
                let knots = knot_set(&c, beta);
                let scale = d(&c[0][beta[0]], &c[1][beta[1]], &c[2][beta[2]]).abs();
                funcs.push(DmsFunction {
                    plan: QuadraticPlan::new(&knots),
                    scale,
                    node: nodes[BETA_NODE[b]],
                    knots,
                });
            }
        }
        let fbox: Vec<(Vec2, Vec2)> = funcs.iter().map(|f| bbox(&f.knots)).collect();
        let mut cand = Vec::with_capacity(nt);
        for t in 0..nt {
            let tb = bbox(&mesh.triangle_points(t));
            let mut near: Vec<u32> = mesh.triangles[t]
                .iter()
                .flat_map(|&v| mesh.vertex_triangles(v as usize).iter().copied())
                .collect();
            near.sort_unstable();
            near.dedup();
            let mut list = Vec::new();
            for i in near {
                for b in 0..6 {
                    let f = 6 * i as usize + b;
                    if overlap(&fbox[f], &tb) {
                        list.push(f as u32);
                    }
                }
            }
            cand.push(list);
        }
        Ok(Dms {
            mesh,
            net,
            params: params.clone(),
            funcs,
            cand,
        })
    }

    pub fn knot_net(&self) -> &KnotNet {
        &self.net
    }
    pub fn knot_params(&self) -> &KnotParams {
        &self.params
    }

    /// Direction from `p` towards the inside of triangle `t`: one-sided second derivatives on knot
    /// lines, element edges and the domain boundary are taken from the side of `t`.
    fn inward_direction(&self, t: usize, p: &Vec2) -> Vec2 {
        let [a, b, c] = self.mesh.triangle_points(t);
        let g = (a + b + c) / 3.0;
        let r = g - p;
        if r.norm_squared() > 0.0 {
            r
        } else {
            Vec2::new(1.0, 0.0)
        }
    }

    /// The unmerged functions `N_β^I` nonzero at `p` in triangle `t`: (triangle, β index, value jet).
    pub fn eval_unmerged(&self, t: usize, p: &Vec2) -> Vec<(usize, usize, super::simplex::Jet2)> {
        let mut out = Vec::new();
        for &f in &self.cand[t] {
            let fu = &self.funcs[f as usize];
            let j = fu.plan.eval_dir(p, &self.inward_direction(t, p));
            if j.value != 0.0 || j.grad != Vec2::zeros() || j.hess.norm() != 0.0 {
                out.push((
                    f as usize / 6,
                    f as usize % 6,
                    super::simplex::Jet2 {
                        value: fu.scale * j.value,
                        grad: fu.scale * j.grad,
                        hess: fu.scale * j.hess,
                    },
                ));
            }
        }
        out
    }
}

impl Dms {
    /// Adds function `fu`'s jet `j` at a point to `out` (merging by node), as [`Basis::eval`].
    #[inline]
    fn accumulate(fu: &DmsFunction, j: &super::simplex::Jet2, out: &mut BasisPoint) {
        if j.value == 0.0 && j.grad == Vec2::zeros() && j.hess.norm() == 0.0 {
            return;
        }
        let s = fu.scale;
        let h = j.hess3();
        let val = s * j.value;
        let g = [s * j.grad.x, s * j.grad.y];
        let hh = [s * h[0], s * h[1], s * h[2]];
        match out.nodes.iter().position(|&n| n == fu.node) {
            Some(k) => {
                out.value[k] += val;
                out.grad[k][0] += g[0];
                out.grad[k][1] += g[1];
                for c in 0..3 {
                    out.hess[k][c] += hh[c];
                }
            }
            None => out.push(fu.node, val, g, hh),
        }
    }
}

impl Basis for Dms {
    fn name(&self) -> &'static str {
        "dms"
    }
    fn mesh(&self) -> &Mesh {
        &self.mesh
    }
    fn eval(&self, t: usize, p: &Vec2, out: &mut BasisPoint) -> Result<()> {
        super::check_eval_args(&self.mesh, t, p)?;
        out.clear();
        let r = self.inward_direction(t, p);
        for &f in &self.cand[t] {
            let fu = &self.funcs[f as usize];
            if !fu.plan.may_contain(p) {
                continue;
            }
            let j = fu.plan.eval_dir(p, &r);
            Self::accumulate(fu, &j, out);
        }
        Ok(())
    }

    /// On cell rules the leaf indicators of every candidate function are classified once per
    /// knot cell ([`QuadraticPlan::classify_cell`]); functions zero on the cell are dropped and
    /// only uncertain leaves are tested at the points. Same jets, same order of the sums.
    fn eval_points(
        &self,
        t: usize,
        rule: &crate::quadrature::Rule,
        segments: &[[Vec2; 2]],
        qps: &mut Vec<crate::quadrature::QuadPoint>,
        bp: &mut BasisPoint,
        f: &mut super::PointVisitor,
    ) -> Result<()> {
        let crate::quadrature::Rule::Cells { degree } = *rule else {
            return super::eval_points_pointwise(self, t, rule, segments, qps, bp, f);
        };
        if t >= self.mesh.num_triangles() {
            return super::check_eval_args(&self.mesh, t, &Vec2::zeros());
        }
        let tri = self.mesh.triangle_points(t);
        let mut cells = Vec::new();
        crate::quadrature::cell_points(degree, &tri, segments, qps, &mut cells)?;
        let lmin = crate::quadrature::min_barycentric(degree)?;
        // The knot-pair lines of the candidates, shared ones once: `line_of[10 c + k]` is the
        // line of pair k of candidate c.
        let cand = &self.cand[t];
        let mut keys: Vec<([u64; 4], u32)> = Vec::with_capacity(10 * cand.len());
        let mut pairs: Vec<[Vec2; 2]> = Vec::with_capacity(10 * cand.len());
        for (c, &fi) in cand.iter().enumerate() {
            for (k, [p, q]) in knot_pairs(&self.funcs[fi as usize].knots)
                .iter()
                .enumerate()
            {
                let key = [p.x.to_bits(), p.y.to_bits(), q.x.to_bits(), q.y.to_bits()];
                keys.push((key, (10 * c + k) as u32));
                pairs.push([*p, *q]);
            }
        }
        keys.sort_unstable();
        let mut line_of = vec![0u32; keys.len()];
        let mut lines: Vec<[Vec2; 2]> = Vec::new();
        for (i, (key, slot)) in keys.iter().enumerate() {
            if i == 0 || keys[i - 1].0 != *key {
                lines.push(pairs[*slot as usize]);
            }
            line_of[*slot as usize] = (lines.len() - 1) as u32;
        }
        drop((keys, pairs));
        // Lines on one side of the whole triangle are on that side in every cell; functions
        // zero on the whole triangle are dropped, and leaves settled there stay settled.
        let tri_shape = CellShape::new(&tri, &[], 0.0);
        let tri_side: Vec<u8> = lines
            .iter()
            .map(|[p, q]| segment_side(p, q, &tri_shape))
            .collect();
        // Per live candidate: its states on the triangle and the pairs whose lines each cell
        // must decide (0: the states hold on every cell).
        let mut live: Vec<(usize, CellLeaves, u16)> = Vec::new();
        for (c, &fi) in cand.iter().enumerate() {
            let sides: [u8; 10] = std::array::from_fn(|k| tri_side[line_of[10 * c + k] as usize]);
            let plan = &self.funcs[fi as usize].plan;
            if let Some(st) = plan.classify_cell(&sides, None) {
                let mut need = plan.unsure_pairs(&st);
                for k in 0..10 {
                    if tri_side[line_of[10 * c + k] as usize] != SIDE_UNSURE {
                        need &= !(1 << k);
                    }
                }
                live.push((c, st, need));
            }
        }
        const UNKNOWN: u8 = u8::MAX;
        let mut side = vec![UNKNOWN; lines.len()];
        let mut active: Vec<(u32, CellLeaves)> = Vec::new();
        for cell in &cells {
            let shape = CellShape::new(&cell.vertices, &cell.fans, lmin);
            active.clear();
            side.iter_mut().for_each(|s| *s = UNKNOWN);
            for &(c, st_tri, need) in &live {
                let fi = cand[c];
                let plan = &self.funcs[fi as usize].plan;
                if !plan.may_meet_cell(&shape) {
                    continue;
                }
                let mut sides = [SIDE_UNSURE; 10];
                for (k, sk) in sides.iter_mut().enumerate() {
                    let l = line_of[10 * c + k] as usize;
                    if need & (1 << k) == 0 {
                        *sk = tri_side[l];
                        continue;
                    }
                    if side[l] == UNKNOWN {
                        let [p, q] = &lines[l];
                        side[l] = segment_side(p, q, &shape);
                    }
                    *sk = side[l];
                }
                if let Some(st) = plan.classify_cell(&sides, Some(&st_tri)) {
                    active.push((fi, st));
                }
            }
            for q in &qps[cell.points.clone()] {
                super::check_eval_args(&self.mesh, t, &q.p)?;
                bp.clear();
                let r = self.inward_direction(t, &q.p);
                for (fi, st) in &active {
                    let fu = &self.funcs[*fi as usize];
                    if !fu.plan.may_contain(&q.p) {
                        continue;
                    }
                    let j = fu.plan.eval_dir_cell(&q.p, &r, st);
                    Self::accumulate(fu, &j, bp);
                }
                f(q, bp)?;
            }
        }
        Ok(())
    }

    /// Blossom quasi-interpolant (dms.md §2.3), exact on P2:
    /// `c_v = f(v) + ½ ∇f(v)·(v₁ − v)`, `c_e = f(m) − ⅛ (b − a)ᵀ ∇²f(m) (b − a)`.
    fn quasi_interpolate(&self, f: &dyn Fn(&Vec2) -> Jet) -> Vec<f64> {
        let m = &self.mesh;
        let nv = m.num_vertices();
        let mut c = vec![0.0; m.num_nodes()];
        for v in 0..nv {
            let (val, g, _) = f(&m.vertices[v]);
            let dv = self.net.clouds[v][1] - m.vertices[v];
            c[v] = val + 0.5 * (g[0] * dv.x + g[1] * dv.y);
        }
        for (e, [a, b]) in m.edges.iter().enumerate() {
            c[nv + e] =
                super::edge_coefficient(f, &m.vertices[*a as usize], &m.vertices[*b as usize]);
        }
        c
    }

    fn break_segments(&self, t: usize) -> Vec<[Vec2; 2]> {
        let tb = bbox(&self.mesh.triangle_points(t));
        let mut segs: Vec<[Vec2; 2]> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for &f in &self.cand[t] {
            let k = &self.funcs[f as usize].knots;
            for a in 0..5 {
                for b in a + 1..5 {
                    let (p, q) = if (k[a].x, k[a].y) <= (k[b].x, k[b].y) {
                        (k[a], k[b])
                    } else {
                        (k[b], k[a])
                    };
                    let key = [p.x.to_bits(), p.y.to_bits(), q.x.to_bits(), q.y.to_bits()];
                    if !seen.insert(key) {
                        continue;
                    }
                    if overlap(&bbox(&[p, q]), &tb) {
                        segs.push([p, q]);
                    }
                }
            }
        }
        segs
    }
}
