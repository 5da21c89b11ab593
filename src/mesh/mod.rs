//! Planar triangulations of the parametric domain and their topology.
//!
//! Nodes are the vertices followed by the edge midpoints (`V + E` nodes): node `a < V` is vertex `a`,
//! node `V + e` is the midpoint of edge `e`. This matches every DOF count of the paper (dms.md §2.5).
//!
//! Local numbering inside a triangle `t = [v0, v1, v2]` (counter-clockwise): local edge `k` joins
//! `v_k` and `v_{(k+1)%3}`; `tri_edges[t][k]` is its global edge index.

pub mod generate;
pub mod io;
pub mod maps;

use crate::error::{Error, Result};
use crate::geom::{Vec2, d};

/// Marker for "no neighbour" / "no tag".
pub const NONE: u32 = u32::MAX;

#[derive(Clone, Debug)]
pub struct Mesh {
    pub vertices: Vec<Vec2>,
    /// Counter-clockwise vertex triples.
    pub triangles: Vec<[u32; 3]>,
    /// Edges as sorted vertex pairs `a < b`.
    pub edges: Vec<[u32; 2]>,
    /// `tri_edges[t][k]`: edge joining local vertices k and k+1.
    pub tri_edges: Vec<[u32; 3]>,
    /// The (one or two) triangles of each edge; the second is `NONE` on the boundary.
    pub edge_tris: Vec<[u32; 2]>,
    /// Boundary tag per edge (`NONE` for interior edges and untagged boundary edges).
    pub edge_tag: Vec<u32>,
    /// Names of the boundary tags, indexed by tag id.
    pub tag_names: Vec<String>,
    /// Triangles incident to each vertex (CSR offsets into `vertex_tri_list`).
    pub vertex_tri_offsets: Vec<u32>,
    pub vertex_tri_list: Vec<u32>,
    /// True for vertices on the domain boundary.
    pub vertex_on_boundary: Vec<bool>,
}

impl Mesh {
    /// Builds the topology of a triangulation. Triangles are reoriented counter-clockwise;
    /// degenerate triangles and non-manifold edges are errors naming the triangle.
    /// Every boundary edge gets the tag returned by `tag(a, b)` (`None` = untagged).
    pub fn new(
        vertices: Vec<Vec2>,
        mut triangles: Vec<[u32; 3]>,
        tag_names: Vec<String>,
        tag: impl Fn(&Vec2, &Vec2) -> Option<u32>,
    ) -> Result<Mesh> {
        let nv = vertices.len();
        if triangles.is_empty() {
            return Err(Error::Mesh("the triangulation has no triangles".into()));
        }
        let mut scale = 0.0f64;
        for (t, tri) in triangles.iter_mut().enumerate() {
            for &v in tri.iter() {
                if v as usize >= nv {
                    return Err(Error::Mesh(format!(
                        "triangle {t} refers to vertex {v}, but there are only {nv} vertices"
                    )));
                }
            }
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                return Err(Error::Mesh(format!(
                    "triangle {t} repeats a vertex: {tri:?}"
                )));
            }
            let [a, b, c] = tri.map(|v| vertices[v as usize]);
            for p in [a, b, c] {
                if !p.x.is_finite() || !p.y.is_finite() {
                    return Err(Error::Mesh(format!(
                        "triangle {t} has a non-finite vertex {p:?}"
                    )));
                }
            }
            let h2 = (b - a)
                .norm_squared()
                .max((c - b).norm_squared())
                .max((a - c).norm_squared());
            scale = scale.max(h2);
            let area2 = d(&a, &b, &c);
            if area2.abs() <= 1e-12 * h2 {
                return Err(Error::Mesh(format!(
                    "triangle {t} (vertices {tri:?}) is degenerate: 2*area = {area2:e}"
                )));
            }
            if area2 < 0.0 {
                tri.swap(1, 2);
            }
        }
        let _ = scale;

        // Edges from sorted vertex pairs.
        let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                half.push((a.min(b), a.max(b), t as u32, k as u8));
            }
        }
        half.sort_unstable();
        let mut edges = Vec::new();
        let mut edge_tris = Vec::new();
        let mut tri_edges = vec![[NONE; 3]; triangles.len()];
        let mut i = 0;
        while i < half.len() {
            let (a, b, t, k) = half[i];
            let e = edges.len() as u32;
            edges.push([a, b]);
            tri_edges[t as usize][k as usize] = e;
            let mut pair = [t, NONE];
            if i + 1 < half.len() && half[i + 1].0 == a && half[i + 1].1 == b {
                let (_, _, t2, k2) = half[i + 1];
                if i + 2 < half.len() && half[i + 2].0 == a && half[i + 2].1 == b {
                    return Err(Error::Mesh(format!(
                        "edge ({a}, {b}) is shared by more than two triangles ({t}, {t2}, {})",
                        half[i + 2].2
                    )));
                }
                // Orientation consistency: the two triangles must traverse the edge in opposite senses.
                let ta = &triangles[t as usize];
                let tb = &triangles[t2 as usize];
                if ta[k as usize] == tb[k2 as usize] {
                    return Err(Error::Mesh(format!(
                        "triangles {t} and {t2} overlap across edge ({a}, {b})"
                    )));
                }
                tri_edges[t2 as usize][k2 as usize] = e;
                pair[1] = t2;
                i += 2;
            } else {
                i += 1;
            }
            edge_tris.push(pair);
        }

        let mut vertex_on_boundary = vec![false; nv];
        let mut edge_tag = vec![NONE; edges.len()];
        for (e, [a, b]) in edges.iter().enumerate() {
            if edge_tris[e][1] == NONE {
                vertex_on_boundary[*a as usize] = true;
                vertex_on_boundary[*b as usize] = true;
                if let Some(tg) = tag(&vertices[*a as usize], &vertices[*b as usize]) {
                    if tg as usize >= tag_names.len() {
                        return Err(Error::Mesh(format!(
                            "boundary edge {e} got tag {tg}, but only {} tag names exist",
                            tag_names.len()
                        )));
                    }
                    edge_tag[e] = tg;
                }
            }
        }

        let mut counts = vec![0u32; nv + 1];
        for tri in &triangles {
            for &v in tri {
                counts[v as usize + 1] += 1;
            }
        }
        for v in 0..nv {
            counts[v + 1] += counts[v];
        }
        let mut fill = counts.clone();
        let mut list = vec![0u32; counts[nv] as usize];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                list[fill[v as usize] as usize] = t as u32;
                fill[v as usize] += 1;
            }
        }
        for v in 0..nv {
            if counts[v] == counts[v + 1] {
                return Err(Error::Mesh(format!("vertex {v} belongs to no triangle")));
            }
        }

        Ok(Mesh {
            vertices,
            triangles,
            edges,
            tri_edges,
            edge_tris,
            edge_tag,
            tag_names,
            vertex_tri_offsets: counts,
            vertex_tri_list: list,
            vertex_on_boundary,
        })
    }

    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }
    pub fn num_edges(&self) -> usize {
        self.edges.len()
    }
    pub fn num_triangles(&self) -> usize {
        self.triangles.len()
    }
    /// Number of nodes, `V + E`.
    pub fn num_nodes(&self) -> usize {
        self.vertices.len() + self.edges.len()
    }
    /// Parametric position of node `a` (vertex or edge midpoint).
    pub fn node_position(&self, a: usize) -> Vec2 {
        let nv = self.vertices.len();
        if a < nv {
            self.vertices[a]
        } else {
            let [p, q] = self.edges[a - nv];
            0.5 * (self.vertices[p as usize] + self.vertices[q as usize])
        }
    }
    /// The six nodes of triangle `t`: its vertices, then the midpoints of local edges 0, 1, 2.
    pub fn triangle_nodes(&self, t: usize) -> [u32; 6] {
        let nv = self.vertices.len() as u32;
        let v = self.triangles[t];
        let e = self.tri_edges[t];
        [v[0], v[1], v[2], nv + e[0], nv + e[1], nv + e[2]]
    }
    pub fn triangle_points(&self, t: usize) -> [Vec2; 3] {
        self.triangles[t].map(|v| self.vertices[v as usize])
    }
    pub fn triangle_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.triangle_points(t);
        0.5 * d(&a, &b, &c)
    }
    /// Triangles incident to vertex `v`.
    pub fn vertex_triangles(&self, v: usize) -> &[u32] {
        &self.vertex_tri_list
            [self.vertex_tri_offsets[v] as usize..self.vertex_tri_offsets[v + 1] as usize]
    }
    /// Tag id by name.
    pub fn tag_id(&self, name: &str) -> Option<u32> {
        self.tag_names
            .iter()
            .position(|n| n == name)
            .map(|i| i as u32)
    }
    /// Boundary edges carrying `tag`.
    pub fn tagged_edges(&self, tag: u32) -> impl Iterator<Item = usize> + '_ {
        (0..self.edges.len()).filter(move |&e| self.edge_tag[e] == tag)
    }
    /// The global index of the edge joining vertices `a` and `b` (in either order), if it exists.
    pub fn find_edge(&self, a: u32, b: u32) -> Option<usize> {
        if a as usize >= self.vertices.len() || b as usize >= self.vertices.len() {
            return None;
        }
        let key = [a.min(b), a.max(b)];
        self.vertex_triangles(a as usize).iter().find_map(|&t| {
            self.tri_edges[t as usize]
                .iter()
                .find(|&&e| self.edges[e as usize] == key)
                .map(|&e| e as usize)
        })
    }
    /// Boundary edges (tagged or not).
    pub fn boundary_edges(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.edges.len()).filter(move |&e| self.edge_tris[e][1] == NONE)
    }
    /// Length of the shortest edge of the mesh (a mesh size for scaled tolerances).
    pub fn min_edge_length(&self) -> f64 {
        self.edges
            .iter()
            .map(|[a, b]| (self.vertices[*a as usize] - self.vertices[*b as usize]).norm())
            .fold(f64::INFINITY, f64::min)
    }
    /// Length of the longest edge of the mesh (the `h` of convergence tables).
    pub fn max_edge_length(&self) -> f64 {
        self.edges
            .iter()
            .map(|[a, b]| (self.vertices[*a as usize] - self.vertices[*b as usize]).norm())
            .fold(0.0, f64::max)
    }
    /// The triangle containing `p` under the half-open rule of dms.md §1.3 (direction r = (1, 0+)),
    /// found by brute force; `None` if `p` lies outside every half-open triangle.
    /// Points on the boundary may be in no half-open triangle: use [`Mesh::locate_closed`] there.
    pub fn locate(&self, p: &Vec2) -> Option<usize> {
        (0..self.triangles.len())
            .find(|&t| crate::basis::simplex::in_half_open(p, &self.triangle_points(t)))
    }
    /// A triangle whose closed hull contains `p` (within a relative tolerance), preferring the
    /// half-open owner. Errors name the point if it lies outside the domain.
    pub fn locate_closed(&self, p: &Vec2) -> Result<usize> {
        if let Some(t) = self.locate(p) {
            return Ok(t);
        }
        let tol = 1e-10;
        let mut best = (f64::NEG_INFINITY, NONE as usize);
        for t in 0..self.triangles.len() {
            let w = self.triangle_points(t);
            let (l, _) = crate::geom::barycentric(p, &w);
            let m = l[0].min(l[1]).min(l[2]);
            if m > best.0 {
                best = (m, t);
            }
        }
        if best.0 >= -tol {
            Ok(best.1)
        } else {
            Err(Error::Input(format!(
                "point ({}, {}) lies outside the parametric domain",
                p.x, p.y
            )))
        }
    }
}
