//! Plain-text mesh files.
//!
//! # Format
//!
//! One record per line, fields separated by whitespace:
//!
//! ```text
//! # comment (also after leading whitespace); blank lines are ignored
//! tag NAME        optional: declares a boundary tag name (tag ids follow declaration order)
//! v x y           a vertex (coordinates as f64); vertices are numbered 0, 1, 2, ... in file order
//! t i j k         a triangle by 0-based vertex indices (any orientation: reoriented CCW)
//! b i j NAME      boundary edge (i, j) (either order) carries the tag NAME
//! ```
//!
//! Records may appear in any order; indices are checked after the whole file is read. Tag names
//! used by `b` records but not declared by `tag` records get ids after the declared ones, in order
//! of first appearance. Tag names contain no whitespace. Boundary edges without a `b` record are
//! untagged. [`write_mesh`] writes `tag` records for every tag name of the mesh, then the vertices
//! (with round-trip exact `f64` formatting), the triangles and the tagged boundary edges.
//!
//! Every failure is an [`Error::Io`] with the path and a message naming the line and its text,
//! e.g. `line 7: expected 3 integers after 't', got 't 1 2'`.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use super::{Mesh, NONE};
use crate::error::{Error, Result};
use crate::geom::{Vec2, d};

fn io_err(path: &Path, msg: impl Into<String>) -> Error {
    Error::Io {
        path: path.display().to_string(),
        msg: msg.into(),
    }
}

/// Reads a mesh in the format of the [module documentation](self).
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e.to_string()))?;
    parse_mesh(&text).map_err(|msg| io_err(path, msg))
}

/// Parses the text of a mesh file; errors are messages naming the line.
fn parse_mesh(text: &str) -> std::result::Result<Mesh, String> {
    let mut vertices: Vec<Vec2> = Vec::new();
    // (triangle, line number, line text)
    let mut tris: Vec<([u32; 3], usize, &str)> = Vec::new();
    let mut bnd: Vec<([u32; 2], String, usize, &str)> = Vec::new();
    let mut tag_names: Vec<String> = Vec::new();
    let mut declared: HashMap<String, usize> = HashMap::new();

    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut fields = line.split_whitespace();
        let rec = fields.next().unwrap_or_default();
        let rest: Vec<&str> = fields.collect();
        match rec {
            "v" => {
                let xy: Option<Vec<f64>> = if rest.len() == 2 {
                    rest.iter().map(|s| s.parse::<f64>().ok()).collect()
                } else {
                    None
                };
                let Some(xy) = xy else {
                    return Err(format!(
                        "line {ln}: expected 2 numbers after 'v', got '{line}'"
                    ));
                };
                if !xy.iter().all(|c| c.is_finite()) {
                    return Err(format!(
                        "line {ln}: non-finite vertex coordinate in '{line}'"
                    ));
                }
                vertices.push(Vec2::new(xy[0], xy[1]));
            }
            "t" => {
                let ijk: Option<Vec<u32>> = if rest.len() == 3 {
                    rest.iter().map(|s| s.parse::<u32>().ok()).collect()
                } else {
                    None
                };
                let Some(ijk) = ijk else {
                    return Err(format!(
                        "line {ln}: expected 3 integers after 't', got '{line}'"
                    ));
                };
                tris.push(([ijk[0], ijk[1], ijk[2]], ln, line));
            }
            "b" => {
                let ij: Option<Vec<u32>> = if rest.len() == 3 {
                    rest[..2].iter().map(|s| s.parse::<u32>().ok()).collect()
                } else {
                    None
                };
                let Some(ij) = ij else {
                    return Err(format!(
                        "line {ln}: expected 2 integers and a tag name after 'b', got '{line}'"
                    ));
                };
                bnd.push(([ij[0], ij[1]], rest[2].to_string(), ln, line));
            }
            "tag" => {
                if rest.len() != 1 {
                    return Err(format!(
                        "line {ln}: expected one tag name after 'tag', got '{line}'"
                    ));
                }
                if let Some(prev) = declared.get(rest[0]) {
                    return Err(format!(
                        "line {ln}: tag '{}' already declared on line {prev}",
                        rest[0]
                    ));
                }
                declared.insert(rest[0].to_string(), ln);
                tag_names.push(rest[0].to_string());
            }
            other => {
                return Err(format!(
                    "line {ln}: unknown record '{other}' in '{line}' (expected v, t, b, tag or #)"
                ));
            }
        }
    }

    let nv = vertices.len();
    if tris.is_empty() {
        return Err("the file contains no triangles ('t' records)".into());
    }
    let mut triangles = Vec::with_capacity(tris.len());
    for (tri, ln, line) in &tris {
        for &v in tri {
            if v as usize >= nv {
                return Err(format!(
                    "line {ln}: vertex index {v} out of range in '{line}' ({nv} vertices)"
                ));
            }
        }
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
            return Err(format!("line {ln}: triangle repeats a vertex in '{line}'"));
        }
        let [a, b, c] = tri.map(|v| vertices[v as usize]);
        let h2 = (b - a)
            .norm_squared()
            .max((c - b).norm_squared())
            .max((a - c).norm_squared());
        let area2 = d(&a, &b, &c);
        if area2.abs() <= 1e-12 * h2 {
            return Err(format!(
                "line {ln}: degenerate triangle in '{line}' (2*area = {area2:e})"
            ));
        }
        triangles.push(*tri);
    }
    // Tag ids: declared names first, then names in order of first use.
    let mut tag_ids: HashMap<String, u32> = tag_names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.clone(), i as u32))
        .collect();
    for (_, name, _, _) in &bnd {
        if !tag_ids.contains_key(name) {
            tag_ids.insert(name.clone(), tag_names.len() as u32);
            tag_names.push(name.clone());
        }
    }

    let mut mesh = Mesh::new(vertices, triangles, tag_names, |_, _| None)
        .map_err(|e| format!("invalid mesh: {e}"))?;

    let mut tagged_on: HashMap<usize, usize> = HashMap::new();
    for ([i, j], name, ln, line) in &bnd {
        for v in [*i, *j] {
            if v as usize >= nv {
                return Err(format!(
                    "line {ln}: vertex index {v} out of range in '{line}' ({nv} vertices)"
                ));
            }
        }
        let Some(e) = mesh.find_edge(*i, *j) else {
            return Err(format!(
                "line {ln}: ({i}, {j}) in '{line}' is not an edge of the mesh"
            ));
        };
        if mesh.edge_tris[e][1] != NONE {
            return Err(format!(
                "line {ln}: ({i}, {j}) in '{line}' is an interior edge, not a boundary edge"
            ));
        }
        if let Some(prev) = tagged_on.insert(e, *ln) {
            return Err(format!(
                "line {ln}: edge ({i}, {j}) in '{line}' was already tagged on line {prev}"
            ));
        }
        mesh.edge_tag[e] = tag_ids[name];
    }
    Ok(mesh)
}

/// Writes `mesh` in the format of the [module documentation](self). Tag names must be non-empty
/// and free of whitespace.
pub fn write_mesh(mesh: &Mesh, path: &Path) -> Result<()> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# rkdms mesh: {} vertices, {} triangles\n# v x y | t i j k | b i j TAG | tag NAME",
        mesh.num_vertices(),
        mesh.num_triangles()
    );
    for name in &mesh.tag_names {
        if name.is_empty() || name.chars().any(char::is_whitespace) {
            return Err(io_err(
                path,
                format!("tag name '{name}' is empty or contains whitespace"),
            ));
        }
        let _ = writeln!(s, "tag {name}");
    }
    for p in &mesh.vertices {
        let _ = writeln!(s, "v {:?} {:?}", p.x, p.y);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "t {} {} {}", t[0], t[1], t[2]);
    }
    for (e, [a, b]) in mesh.edges.iter().enumerate() {
        let tag = mesh.edge_tag[e];
        if tag != NONE {
            let Some(name) = mesh.tag_names.get(tag as usize) else {
                return Err(io_err(
                    path,
                    format!("edge {e} has tag id {tag} without a name"),
                ));
            };
            let _ = writeln!(s, "b {a} {b} {name}");
        }
    }
    std::fs::write(path, s).map_err(|e| io_err(path, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::{Diagonal, plate_with_hole_structured, rectangle};

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("rkdms-io-{}-{name}", std::process::id()))
    }

    fn read_str(name: &str, text: &str) -> Result<Mesh> {
        let p = tmp(name);
        std::fs::write(&p, text).unwrap();
        let r = read_mesh(&p);
        let _ = std::fs::remove_file(&p);
        r
    }

    fn err_msg(name: &str, text: &str) -> String {
        match read_str(name, text) {
            Ok(_) => panic!("{name}: expected an error"),
            Err(Error::Io { path, msg }) => {
                assert!(path.contains(name), "path {path}");
                msg
            }
            Err(e) => panic!("{name}: not an Io error: {e}"),
        }
    }

    const SQUARE: &str = "# unit square\n\nv 0 0\nv 1 0\nv 1 1\nv 0 1\nt 0 1 2\nt 0 2 3\n";

    #[test]
    fn round_trip() {
        let (m, _) = plate_with_hole_structured(4, 1.0, 4.0).unwrap();
        let m2 = rectangle(3, 2, 0.1, -0.3, 1.7, 0.9, Diagonal::Backslash).unwrap();
        for (k, m) in [m, m2].into_iter().enumerate() {
            let p = tmp(&format!("roundtrip{k}.mesh"));
            write_mesh(&m, &p).unwrap();
            let r = read_mesh(&p).unwrap();
            let _ = std::fs::remove_file(&p);
            assert_eq!(r.vertices, m.vertices);
            assert_eq!(r.triangles, m.triangles);
            assert_eq!(r.edges, m.edges);
            assert_eq!(r.tag_names, m.tag_names);
            assert_eq!(r.edge_tag, m.edge_tag);
        }
    }

    #[test]
    fn reads_tags_comments_and_any_order() {
        let text =
            "  # header\nt 0 2 1\nb 1 0 bottom\nv 0 0\nv 1 0\nv 1 1\n\nb 2 0 diag\nb 1 2 right\n";
        let m = read_str("order.mesh", text).unwrap();
        assert_eq!(m.tag_names, ["bottom", "diag", "right"]);
        assert_eq!(m.triangles, [[0, 1, 2]]); // reoriented CCW
        let e = m.find_edge(0, 2).unwrap();
        assert_eq!(m.edge_tag[e], 1);
        // Declared tags keep their ids even if unused.
        let m = read_str(
            "decl.mesh",
            &format!("tag left\ntag bottom\n{SQUARE}b 0 1 bottom\n"),
        )
        .unwrap();
        assert_eq!(m.tag_names, ["left", "bottom"]);
        assert_eq!(m.edge_tag[m.find_edge(0, 1).unwrap()], 1);
        assert_eq!(m.tagged_edges(0).count(), 0);
    }

    #[test]
    fn error_messages() {
        let cases: &[(&str, String, &str)] = &[
            (
                "t2",
                format!("{SQUARE}t 1 2\n"),
                "line 9: expected 3 integers after 't', got 't 1 2'",
            ),
            (
                "tx",
                format!("{SQUARE}t 1 2 x\n"),
                "line 9: expected 3 integers after 't', got 't 1 2 x'",
            ),
            (
                "tneg",
                format!("{SQUARE}t 1 2 -3\n"),
                "line 9: expected 3 integers after 't'",
            ),
            (
                "v1",
                "v 1.0\n".to_string(),
                "line 1: expected 2 numbers after 'v', got 'v 1.0'",
            ),
            (
                "vnan",
                "v nan 0\n".to_string(),
                "line 1: non-finite vertex coordinate in 'v nan 0'",
            ),
            (
                "b2",
                format!("{SQUARE}b 0 1\n"),
                "line 9: expected 2 integers and a tag name after 'b', got 'b 0 1'",
            ),
            (
                "unk",
                "v 0 0\nq 1 2\n".to_string(),
                "line 2: unknown record 'q' in 'q 1 2'",
            ),
            (
                "range",
                format!("{SQUARE}t 0 1 9\n"),
                "line 9: vertex index 9 out of range in 't 0 1 9' (4 vertices)",
            ),
            (
                "rep",
                format!("{SQUARE}t 0 1 1\n"),
                "line 9: triangle repeats a vertex in 't 0 1 1'",
            ),
            (
                "degen",
                "v 0 0\nv 1 0\nv 2 0\nt 0 1 2\n".to_string(),
                "line 4: degenerate triangle in 't 0 1 2'",
            ),
            (
                "notedge",
                format!("{SQUARE}b 1 3 x\n"),
                "line 9: (1, 3) in 'b 1 3 x' is not an edge of the mesh",
            ),
            (
                "interior",
                format!("{SQUARE}b 0 2 x\n"),
                "line 9: (0, 2) in 'b 0 2 x' is an interior edge",
            ),
            (
                "brange",
                format!("{SQUARE}b 0 7 x\n"),
                "line 9: vertex index 7 out of range in 'b 0 7 x'",
            ),
            (
                "twice",
                format!("{SQUARE}b 0 1 x\nb 1 0 y\n"),
                "line 10: edge (1, 0) in 'b 1 0 y' was already tagged on line 9",
            ),
            (
                "tagdup",
                format!("tag a\ntag a\n{SQUARE}"),
                "line 2: tag 'a' already declared on line 1",
            ),
            ("notri", "v 0 0\n".to_string(), "no triangles"),
            (
                "unused",
                format!("{SQUARE}v 5 5\n"),
                "invalid mesh: mesh: vertex 4 belongs to no triangle",
            ),
            (
                "overlap",
                format!("{SQUARE}t 0 1 2\n"),
                "invalid mesh: mesh: triangles 0 and 2 overlap",
            ),
        ];
        for (name, text, want) in cases {
            let msg = err_msg(name, text);
            assert!(msg.contains(want), "{name}: got '{msg}', want '{want}'");
        }
        // Missing file.
        let p = tmp("does-not-exist.mesh");
        match read_mesh(&p) {
            Err(Error::Io { path, .. }) => assert!(path.contains("does-not-exist")),
            other => panic!("expected Io error, got {other:?}"),
        }
        // Bad tag name on write.
        let mut m = read_str("ok.mesh", SQUARE).unwrap();
        m.tag_names = vec!["has space".into()];
        let e = write_mesh(&m, &tmp("bad.mesh")).unwrap_err().to_string();
        assert!(e.contains("whitespace"), "{e}");
    }
}
