//! CSV tables with a fixed header; numbers in shortest round-trip form.

use super::io_err;
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes rows as they arrive (flushed per row), so a run that stops early keeps its table.
pub struct CsvWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    columns: usize,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[&str]) -> Result<CsvWriter> {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| io_err(d, e))?;
        }
        let f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
        let mut w = CsvWriter {
            path: path.to_path_buf(),
            out: std::io::BufWriter::new(f),
            columns: header.len(),
        };
        writeln!(w.out, "{}", header.join(",")).map_err(|e| io_err(path, e))?;
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn row(&mut self, values: &[f64]) -> Result<()> {
        if values.len() != self.columns {
            return Err(Error::Input(format!(
                "{}: row of {} values for {} columns",
                self.path.display(),
                values.len(),
                self.columns
            )));
        }
        let line: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
        writeln!(self.out, "{}", line.join(",")).map_err(|e| io_err(&self.path, e))?;
        self.out.flush().map_err(|e| io_err(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_wrong_width_is_an_error() {
        let p = std::env::temp_dir().join(format!("rkdms_csv_{}.csv", std::process::id()));
        let mut w = CsvWriter::create(&p, &["t", "x"]).unwrap();
        w.row(&[0.1, 1.0 / 3.0]).unwrap();
        assert!(
            w.row(&[1.0])
                .unwrap_err()
                .to_string()
                .contains("1 values for 2")
        );
        drop(w);
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,x"));
        let v: Vec<f64> = lines
            .next()
            .unwrap()
            .split(',')
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(v, vec![0.1, 1.0 / 3.0]);
        std::fs::remove_file(&p).ok();
    }
}
