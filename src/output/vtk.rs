//! VTK XML unstructured grids of triangles (`.vtu`, ASCII) and `.pvd` time collections.

use super::io_err;
use crate::error::Result;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A field attached to the points of a `.vtu` file.
pub enum PointField<'a> {
    Scalar(&'a str, &'a [f64]),
    Vector(&'a str, &'a [[f64; 3]]),
}

impl PointField<'_> {
    fn name(&self) -> &str {
        match self {
            PointField::Scalar(n, _) | PointField::Vector(n, _) => n,
        }
    }
    fn len(&self) -> usize {
        match self {
            PointField::Scalar(_, v) => v.len(),
            PointField::Vector(_, v) => v.len(),
        }
    }
}

/// Writes a triangulated surface with point fields. Values are printed with Rust's shortest
/// round-trip formatting, so reading the file back gives the same f64.
pub fn write_vtu(
    path: &Path,
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    fields: &[PointField],
) -> Result<()> {
    for f in fields {
        if f.len() != points.len() {
            return Err(crate::Error::Input(format!(
                "{}: point field '{}' has {} values for {} points",
                path.display(),
                f.name(),
                f.len(),
                points.len()
            )));
        }
    }
    if let Some(t) = triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= points.len()))
    {
        return Err(crate::Error::Input(format!(
            "{}: triangle {:?} refers to a point beyond {}",
            path.display(),
            t,
            points.len()
        )));
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n");
    let _ = writeln!(
        s,
        "<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        points.len(),
        triangles.len()
    );
    s.push_str("<PointData>\n");
    for f in fields {
        match f {
            PointField::Scalar(n, v) => {
                let _ = writeln!(
                    s,
                    "<DataArray type=\"Float64\" Name=\"{n}\" format=\"ascii\">"
                );
                for x in v.iter() {
                    let _ = writeln!(s, "{x:?}");
                }
            }
            PointField::Vector(n, v) => {
                let _ = writeln!(
                    s,
                    "<DataArray type=\"Float64\" Name=\"{n}\" NumberOfComponents=\"3\" format=\"ascii\">"
                );
                for x in v.iter() {
                    let _ = writeln!(s, "{:?} {:?} {:?}", x[0], x[1], x[2]);
                }
            }
        }
        s.push_str("</DataArray>\n");
    }
    s.push_str("</PointData>\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for p in points {
        let _ = writeln!(s, "{:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    s.push_str("</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for t in triangles {
        let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    for i in 0..triangles.len() {
        let _ = writeln!(s, "{}", 3 * (i + 1));
    }
    s.push_str("</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for _ in triangles {
        s.push_str("5\n"); // VTK_TRIANGLE
    }
    s.push_str("</DataArray>\n</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    std::fs::write(path, s).map_err(|e| io_err(path, e))
}

/// A ParaView time collection: `stem_NNNNN.vtu` files listed in `stem.pvd`.
pub struct Pvd {
    dir: PathBuf,
    stem: String,
    entries: Vec<(f64, String)>,
}

impl Pvd {
    /// Creates `dir` if needed. Nothing is written until [`Pvd::add`] / [`Pvd::finish`].
    pub fn new(dir: &Path, stem: &str) -> Result<Pvd> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        Ok(Pvd {
            dir: dir.to_path_buf(),
            stem: stem.to_string(),
            entries: Vec::new(),
        })
    }

    /// Writes the next frame (time or load factor `t`) and rewrites the collection file, so a
    /// run that stops early still leaves a readable series.
    pub fn add(
        &mut self,
        t: f64,
        points: &[[f64; 3]],
        triangles: &[[u32; 3]],
        fields: &[PointField],
    ) -> Result<PathBuf> {
        let name = format!("{}_{:05}.vtu", self.stem, self.entries.len());
        let path = self.dir.join(&name);
        write_vtu(&path, points, triangles, fields)?;
        self.entries.push((t, name));
        self.finish()?;
        Ok(path)
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Writes `stem.pvd` listing every frame so far; returns its path.
    pub fn finish(&self) -> Result<PathBuf> {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
        );
        for (t, f) in &self.entries {
            let _ = writeln!(s, "<DataSet timestep=\"{t:?}\" part=\"0\" file=\"{f}\"/>");
        }
        s.push_str("</Collection>\n</VTKFile>\n");
        let path = self.dir.join(format!("{}.pvd", self.stem));
        std::fs::write(&path, s).map_err(|e| io_err(&path, e))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads back the numbers between the `<Points>` tags.
    fn read_points(text: &str) -> Vec<f64> {
        let a = text.find("<Points>").unwrap();
        let body = &text[a..];
        let start = body.find("ascii\">").unwrap() + 7;
        let end = body.find("</DataArray>").unwrap();
        body[start..end]
            .split_whitespace()
            .map(|w| w.parse().unwrap())
            .collect()
    }

    #[test]
    fn vtu_round_trips_points_and_rejects_bad_connectivity() {
        let dir = std::env::temp_dir().join(format!("rkdms_vtk_{}", std::process::id()));
        let mut pvd = Pvd::new(&dir, "s").unwrap();
        let pts = [
            [0.1, 0.0, 1.0 / 3.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, -2.5e-300],
        ];
        let u = [[1.0, 2.0, 3.0]; 3];
        let p = pvd
            .add(0.5, &pts, &[[0, 1, 2]], &[PointField::Vector("u", &u)])
            .unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let back = read_points(&text);
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        assert_eq!(back, flat);
        let col = std::fs::read_to_string(dir.join("s.pvd")).unwrap();
        assert!(col.contains("timestep=\"0.5\"") && col.contains("s_00000.vtu"));
        let bad = write_vtu(&dir.join("bad.vtu"), &pts, &[[0, 1, 3]], &[]);
        assert!(bad.unwrap_err().to_string().contains("beyond 3"));
        let bad = write_vtu(
            &dir.join("bad.vtu"),
            &pts,
            &[],
            &[PointField::Scalar("s", &[1.0])],
        );
        assert!(bad.unwrap_err().to_string().contains("'s' has 1 values"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
