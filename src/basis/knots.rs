//! Knot clouds for quadratic DMS-splines (dms.md §2.2, §2.4).
//!
//! Every vertex `v` owns one ordered cloud `(t_{v,0} = v, t_{v,1}, t_{v,2})` shared by all its
//! triangles. The extra knots sit at distances `δ_v` and `0.8 δ_v` from `v`, with
//! `δ_v = ρ × (shortest edge incident to v)` (the paper: ρ ≈ 8 %), clamped below
//! `sliver_guard × (smallest altitude of the star of v)` so that thin triangles cannot flip.
//!
//! Directions:
//! * interior vertex: a pair of directions (default 20° and 110°, the structured-mesh choice of the
//!   notes), improved by a small angle search that maximises the general-position margin `gp` of
//!   every knot set touching the vertex and keeps the knots off incident edges;
//! * boundary vertex, `Out` rule: both knots strictly inside the cone of directions that leave the
//!   domain across both boundary edges (at 1/3 and 2/3 of its angle); hole boundaries put them into
//!   the hole. `In` (knots inside the domain, mirrored) is kept only to show that Σ N → 0 on the
//!   boundary then.
//!
//! Admissibility (checked, with errors naming the triangle): A1 every knot triangle
//! `[t_{0,i}, t_{1,j}, t_{2,k}]`, `i + j + k ≤ 2`, is non-degenerate and oriented like the triangle;
//! A3 no three knots of any knot set `V_β` are (relatively) collinear. `gp` is reported.

use crate::error::{Error, Result};
use crate::geom::{Vec2, d};
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};

/// Where the extra knots of boundary vertices go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryRule {
    /// Outside the domain, inside the exterior cone (required for a partition of unity up to the boundary).
    Out,
    /// Inside the domain (mirror of `Out`): only for demonstrating the boundary failure.
    In,
}

/// Knot-cloud parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KnotParams {
    /// ρ: distance of the first extra knot as a fraction of the shortest incident edge.
    pub offset: f64,
    /// Distance of the second extra knot relative to the first (unequal distances avoid symmetric collinearities).
    pub second_ratio: f64,
    pub boundary: BoundaryRule,
    /// Default directions (degrees) of the two extra knots of interior vertices.
    pub interior_angles: [f64; 2],
    /// Run the local angle search that maximises the general-position margin.
    pub search: bool,
    /// δ_v is clamped to at most this fraction of the smallest altitude of the star of v.
    pub sliver_guard: f64,
    /// Relative collinearity tolerance τ: |d(a,b,c)| ≥ τ (max edge)² for every knot triple.
    pub collinear_tol: f64,
}

/// The default offset ρ = 0.4 was chosen by `rkdms study basis` (docs/study/basis.md): with exact
/// cell integration plain DMS is most accurate at the largest offset of the 1–40 % range on every
/// linear test problem (the slope-jump penalty of small offsets makes coarse meshes stiff).
/// [`KnotParams::paper`] gives the paper's 8 %.
impl Default for KnotParams {
    fn default() -> Self {
        KnotParams {
            offset: 0.4,
            second_ratio: 0.8,
            boundary: BoundaryRule::Out,
            interior_angles: [20.0, 110.0],
            search: true,
            sliver_guard: 0.6,
            collinear_tol: 1e-6,
        }
    }
}

impl KnotParams {
    /// The paper's configuration: ρ = 8 % of the shortest side (Mihalík's knot-net rule).
    pub fn paper() -> KnotParams {
        KnotParams {
            offset: 0.08,
            ..Default::default()
        }
    }
}

/// The knot net of a mesh: one cloud per vertex.
#[derive(Clone, Debug)]
pub struct KnotNet {
    /// `clouds[v] = [v, t1, t2]`.
    pub clouds: Vec<[Vec2; 3]>,
    /// δ_v per vertex (after the sliver guard).
    pub delta: Vec<f64>,
    /// Minimum general-position margin over all knot sets.
    pub gp_min: f64,
    /// Vertices whose δ was reduced by the sliver guard.
    pub clamped: usize,
}

/// Local indices of the knots of `V_β` for β in the order [200, 110, 101, 020, 011, 002]:
/// `(vertex-local index, cloud index)` pairs.
pub const BETAS: [[usize; 3]; 6] = [
    [2, 0, 0],
    [1, 1, 0],
    [1, 0, 1],
    [0, 2, 0],
    [0, 1, 1],
    [0, 0, 2],
];

/// The knots of `V_β` for a triangle with clouds `c[0..3]`.
pub fn knot_set(c: &[[Vec2; 3]; 3], beta: &[usize; 3]) -> [Vec2; 5] {
    let mut out = [Vec2::zeros(); 5];
    let mut k = 0;
    for (i, &b) in beta.iter().enumerate() {
        for j in 0..=b {
            out[k] = c[i][j];
            k += 1;
        }
    }
    debug_assert_eq!(k, 5);
    out
}

/// General-position margin of a knot set: min over triples of the distance of one knot to the line
/// through the other two, divided by their spacing.
pub fn general_position(knots: &[Vec2]) -> f64 {
    let n = knots.len();
    // Pair spacings once (knot sets have 5 knots; longer lists take the plain path).
    let mut spacing = [[0.0f64; 5]; 5];
    if n <= 5 {
        for b in 0..n {
            for c in b + 1..n {
                spacing[b][c] = (knots[c] - knots[b]).norm();
            }
        }
    }
    let mut gp = f64::INFINITY;
    for a in 0..n {
        for b in 0..n {
            if b == a {
                continue;
            }
            for c in b + 1..n {
                if c == a {
                    continue;
                }
                let base = if n <= 5 {
                    spacing[b][c]
                } else {
                    (knots[c] - knots[b]).norm()
                };
                if base == 0.0 {
                    return 0.0;
                }
                let dist = d(&knots[b], &knots[c], &knots[a]).abs() / base;
                gp = gp.min(dist / base);
            }
        }
    }
    gp
}

fn unit(angle: f64) -> Vec2 {
    Vec2::new(angle.cos(), angle.sin())
}

/// Everything needed to place the cloud of one vertex.
struct VertexFrame {
    delta: f64,
    /// Boundary: the exterior cone as (start angle, width) in radians.
    cone: Option<(f64, f64)>,
}

fn vertex_frames(mesh: &Mesh, p: &KnotParams) -> Result<(Vec<VertexFrame>, usize)> {
    let nv = mesh.num_vertices();
    let mut shortest = vec![f64::INFINITY; nv];
    for [a, b] in &mesh.edges {
        let l = (mesh.vertices[*a as usize] - mesh.vertices[*b as usize]).norm();
        shortest[*a as usize] = shortest[*a as usize].min(l);
        shortest[*b as usize] = shortest[*b as usize].min(l);
    }
    // Boundary edges per vertex, oriented with the domain on the left (from the triangle's CCW order).
    let mut bnd: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nv];
    for e in mesh.boundary_edges() {
        let t = mesh.edge_tris[e][0] as usize;
        let tri = mesh.triangles[t];
        let k = (0..3)
            .find(|&k| mesh.tri_edges[t][k] as usize == e)
            .unwrap();
        let (a, b) = (tri[k] as usize, tri[(k + 1) % 3] as usize);
        bnd[a].push((a, b));
        bnd[b].push((a, b));
    }
    let mut clamped = 0;
    let mut frames = Vec::with_capacity(nv);
    for v in 0..nv {
        // Smallest altitude over the star of v.
        let mut alt = f64::INFINITY;
        for &t in mesh.vertex_triangles(v) {
            let [a, b, c] = mesh.triangle_points(t as usize);
            let area2 = d(&a, &b, &c).abs();
            for (x, y) in [(a, b), (b, c), (c, a)] {
                alt = alt.min(area2 / (y - x).norm());
            }
        }
        let mut delta = p.offset * shortest[v];
        if delta > p.sliver_guard * alt {
            delta = p.sliver_guard * alt;
            clamped += 1;
        }
        let cone = if mesh.vertex_on_boundary[v] {
            if bnd[v].len() != 2 {
                return Err(Error::Knots(format!(
                    "boundary vertex {v} at ({}, {}) has {} boundary edges (a pinched boundary); \
                     knot clouds need exactly 2",
                    mesh.vertices[v].x,
                    mesh.vertices[v].y,
                    bnd[v].len()
                )));
            }
            // Outward normals of the two boundary edges (domain on the left of a->b).
            let mut normals = [Vec2::zeros(); 2];
            for (i, &(a, b)) in bnd[v].iter().enumerate() {
                let t = mesh.vertices[b] - mesh.vertices[a];
                normals[i] = Vec2::new(t.y, -t.x).normalize();
            }
            let (n1, n2) = (normals[0], normals[1]);
            let bis = n1 + n2;
            if bis.norm() < 1e-12 {
                return Err(Error::Knots(format!(
                    "boundary vertex {v} is a cusp (its boundary edges fold back); no exterior cone"
                )));
            }
            // Cone {u: u·n1 > 0, u·n2 > 0}: its rays are perpendicular to n1 or n2.
            let mut rays = Vec::new();
            for (n, other) in [(n1, n2), (n2, n1)] {
                for s in [1.0, -1.0] {
                    let u = s * Vec2::new(-n.y, n.x);
                    if u.dot(&other) >= -1e-12 {
                        rays.push(u);
                    }
                }
            }
            // Pick the two rays bounding the arc that contains the bisector.
            let ab = bis.y.atan2(bis.x);
            let mut lo = f64::NEG_INFINITY;
            let mut hi = f64::INFINITY;
            for u in rays {
                let mut da = u.y.atan2(u.x) - ab;
                while da <= -std::f64::consts::PI {
                    da += 2.0 * std::f64::consts::PI;
                }
                while da > std::f64::consts::PI {
                    da -= 2.0 * std::f64::consts::PI;
                }
                if da < 0.0 {
                    lo = lo.max(da);
                } else {
                    hi = hi.min(da);
                }
            }
            if !lo.is_finite() || !hi.is_finite() {
                return Err(Error::Knots(format!(
                    "boundary vertex {v}: exterior cone not found"
                )));
            }
            let (start, width) = (ab + lo, hi - lo);
            Some(match p.boundary {
                BoundaryRule::Out => (start, width),
                BoundaryRule::In => (start + std::f64::consts::PI, width),
            })
        } else {
            None
        };
        frames.push(VertexFrame { delta, cone });
    }
    Ok((frames, clamped))
}

fn cloud_at(v: Vec2, delta: f64, ratio: f64, a1: f64, a2: f64) -> [Vec2; 3] {
    [v, v + delta * unit(a1), v + ratio * delta * unit(a2)]
}

/// Search objective at vertex `v` (larger is better): minus the sum over the knot sets of the
/// triangles around `v` of 1/gp². Unlike the plain minimum it responds to every set the vertex
/// takes part in, so the search still makes progress where the worst set is fixed by a neighbour.
///
/// `fixed` caches the terms of the knot sets that hold none of the extra knots of `v` (β is 0 at
/// `v`'s corner, so the set sees only the vertex itself): they don't change while the search
/// moves `v`'s knots. `fill` recomputes them; otherwise they are read back. The terms are
/// subtracted in the same order either way, so the score is bitwise that of the plain sum.
fn local_score(
    mesh: &Mesh,
    clouds: &[[Vec2; 3]],
    v: usize,
    fixed: &mut Vec<f64>,
    fill: bool,
) -> f64 {
    if fill {
        fixed.clear();
    }
    let mut k = 0;
    let mut s = 0.0;
    for &t in mesh.vertex_triangles(v) {
        let tri = mesh.triangles[t as usize];
        let corner = tri.iter().position(|&w| w as usize == v);
        let c = [
            clouds[tri[0] as usize],
            clouds[tri[1] as usize],
            clouds[tri[2] as usize],
        ];
        for beta in &BETAS {
            let constant = corner.is_some_and(|i| beta[i] == 0);
            let term = if constant && !fill && k < fixed.len() {
                fixed[k]
            } else {
                let g = general_position(&knot_set(&c, beta));
                1.0 / (g * g).max(1e-300)
            };
            if constant {
                if fill {
                    fixed.push(term);
                }
                k += 1;
            }
            s -= term;
        }
    }
    s
}

impl KnotNet {
    /// Builds and validates the knot net of `mesh`.
    pub fn build(mesh: &Mesh, p: &KnotParams) -> Result<KnotNet> {
        if !(p.offset.is_finite() && p.offset > 0.0 && p.offset <= 0.6) {
            return Err(Error::Input(format!(
                "knot offset ρ = {} is invalid: it must lie in (0, 0.6] (fraction of the shortest incident edge)",
                p.offset
            )));
        }
        if !(p.second_ratio.is_finite() && p.second_ratio > 0.0 && p.second_ratio < 1.0) {
            return Err(Error::Input(format!(
                "knot second_ratio = {} is invalid: it must lie in (0, 1)",
                p.second_ratio
            )));
        }
        let (frames, clamped) = vertex_frames(mesh, p)?;
        let nv = mesh.num_vertices();
        let deg = std::f64::consts::PI / 180.0;
        let mut clouds: Vec<[Vec2; 3]> = (0..nv)
            .map(|v| {
                let f = &frames[v];
                let (a1, a2) = match f.cone {
                    Some((s, w)) => (s + w / 3.0, s + 2.0 * w / 3.0),
                    None => (p.interior_angles[0] * deg, p.interior_angles[1] * deg),
                };
                cloud_at(mesh.vertices[v], f.delta, p.second_ratio, a1, a2)
            })
            .collect();

        if p.search {
            // Two sweeps of a local search over direction pairs, vertex by vertex.
            let mut fixed = Vec::new();
            for _sweep in 0..3 {
                for v in 0..nv {
                    let f = &frames[v];
                    let before = local_score(mesh, &clouds, v, &mut fixed, true);
                    let mut best = (before, clouds[v]);
                    let candidates: Vec<(f64, f64)> = match f.cone {
                        Some((s, w)) => {
                            let mut c = Vec::new();
                            for i in 1..8 {
                                for j in 1..8 {
                                    if i != j {
                                        c.push((s + w * i as f64 / 8.0, s + w * j as f64 / 8.0));
                                    }
                                }
                            }
                            c
                        }
                        None => {
                            let mut c = Vec::new();
                            for i in 0..18 {
                                for sep in [70.0, 90.0, 120.0] {
                                    let a = (p.interior_angles[0] + 10.0 * i as f64) * deg;
                                    c.push((a, a + sep * deg));
                                }
                            }
                            c
                        }
                    };
                    for (a1, a2) in candidates {
                        clouds[v] = cloud_at(mesh.vertices[v], f.delta, p.second_ratio, a1, a2);
                        let g = local_score(mesh, &clouds, v, &mut fixed, false);
                        if g > best.0 {
                            best = (g, clouds[v]);
                        }
                    }
                    clouds[v] = best.1;
                }
            }
        }

        let net = KnotNet {
            clouds,
            delta: frames.iter().map(|f| f.delta).collect(),
            gp_min: 0.0,
            clamped,
        };
        let gp_min = net.validate(mesh, p)?;
        Ok(KnotNet { gp_min, ..net })
    }

    /// The three clouds of triangle `t`, in its vertex order.
    pub fn triangle_clouds(&self, mesh: &Mesh, t: usize) -> [[Vec2; 3]; 3] {
        mesh.triangles[t].map(|v| self.clouds[v as usize])
    }

    /// Checks A1 and A3 for every triangle; returns the minimum gp.
    pub fn validate(&self, mesh: &Mesh, p: &KnotParams) -> Result<f64> {
        let mut gp_min = f64::INFINITY;
        for t in 0..mesh.num_triangles() {
            let c = self.triangle_clouds(mesh, t);
            let [a, b, cc] = mesh.triangle_points(t);
            let h = (b - a).norm().max((cc - b).norm()).max((a - cc).norm());
            let scale = h * h;
            for i in 0..3 {
                for j in 0..3 - i {
                    for k in 0..3 - i - j {
                        let dk = d(&c[0][i], &c[1][j], &c[2][k]);
                        if dk <= p.collinear_tol * scale {
                            return Err(Error::Knots(format!(
                                "triangle {t}: knot triangle [t0{i}, t1{j}, t2{k}] is degenerate or \
                                 inverted (2*area = {dk:e}); reduce the knot offset (ρ = {})",
                                p.offset
                            )));
                        }
                    }
                }
            }
            for beta in &BETAS {
                let ks = knot_set(&c, beta);
                for x in 0..5 {
                    for y in x + 1..5 {
                        for z in y + 1..5 {
                            let dd = d(&ks[x], &ks[y], &ks[z]).abs();
                            if dd <= p.collinear_tol * scale {
                                return Err(Error::Knots(format!(
                                    "triangle {t}: knot set V_{}{}{} has three (nearly) collinear knots \
                                     ({:?}, {:?}, {:?}); change the knot directions or offset",
                                    beta[0], beta[1], beta[2], ks[x], ks[y], ks[z]
                                )));
                            }
                        }
                    }
                }
                gp_min = gp_min.min(general_position(&ks));
            }
        }
        Ok(gp_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::{Diagonal, perturb_interior, rectangle};

    /// The plain sum of [`local_score`] (every term recomputed).
    fn plain_score(mesh: &Mesh, clouds: &[[Vec2; 3]], v: usize) -> f64 {
        let mut s = 0.0;
        for &t in mesh.vertex_triangles(v) {
            let tri = mesh.triangles[t as usize];
            let c = tri.map(|w| clouds[w as usize]);
            for beta in &BETAS {
                let g = general_position(&knot_set(&c, beta));
                s -= 1.0 / (g * g).max(1e-300);
            }
        }
        s
    }

    /// The cached terms give the plain score bit for bit while a vertex's knots move.
    #[test]
    fn cached_score_is_the_plain_sum() {
        let m = rectangle(5, 4, 0.0, 0.0, 1.0, 0.8, Diagonal::Alternating).unwrap();
        let m = perturb_interior(&m, 0.15, 3).unwrap();
        let p = KnotParams::default();
        let net = KnotNet::build(&m, &p).unwrap();
        let mut clouds = net.clouds.clone();
        let mut fixed = Vec::new();
        for v in 0..m.num_vertices() {
            let before = local_score(&m, &clouds, v, &mut fixed, true);
            assert_eq!(before.to_bits(), plain_score(&m, &clouds, v).to_bits());
            let keep = clouds[v];
            for k in 0..5 {
                let a = 0.3 * k as f64;
                clouds[v] = cloud_at(m.vertices[v], net.delta[v], p.second_ratio, a, a + 1.4);
                let g = local_score(&m, &clouds, v, &mut fixed, false);
                assert_eq!(g.to_bits(), plain_score(&m, &clouds, v).to_bits());
            }
            clouds[v] = keep;
        }
    }

    /// Pair spacings computed once give the margin of the triple loop bit for bit.
    #[test]
    fn general_position_of_five_and_more_knots() {
        let k: Vec<Vec2> = (0..6)
            .map(|i| {
                let a = 1.1 * i as f64;
                Vec2::new(a.cos() + 0.1 * i as f64, a.sin())
            })
            .collect();
        let plain = |k: &[Vec2]| {
            let mut gp = f64::INFINITY;
            for a in 0..k.len() {
                for b in 0..k.len() {
                    for c in b + 1..k.len() {
                        if a == b || a == c {
                            continue;
                        }
                        let base = (k[c] - k[b]).norm();
                        gp = gp.min(d(&k[b], &k[c], &k[a]).abs() / base / base);
                    }
                }
            }
            gp
        };
        for n in 3..=6 {
            assert_eq!(
                general_position(&k[..n]).to_bits(),
                plain(&k[..n]).to_bits()
            );
        }
        let mut dup = k[..5].to_vec();
        dup[3] = dup[1];
        assert_eq!(general_position(&dup), 0.0);
    }
}
