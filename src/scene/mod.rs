//! Scene files: one JSON document states what is modelled (mesh, mapping, basis, material,
//! constraints, loads, steps, outputs) and nothing more; every omitted choice takes the library
//! default chosen by `rkdms study basis`.
//!
//! * [`common`]: the pieces every scene shares (mesh, surface map, basis, material) and the
//!   builder that turns them into a [`crate::shell::model::ShellModel`].
//! * [`statics`]: static scenes (`"analysis": "static"`), load-stepped Newton / arc length.
//! * [`accuracy`]: the mesh sequence of a static scene with a probe tolerance (issue 16).
//! * [`dynamic`]: dynamic scenes (`"analysis": "dynamic"`), generalized-α multibody shells.
//!
//! This module describes and validates; it runs nothing that lies above it. Static scenes are
//! solved by [`statics::run`]; dynamic scenes by `dynamics::run`, and [`crate::runner`]
//! dispatches either (so `dynamics` reads scenes and `scene` never imports `dynamics`).
//!
//! Parsing is strict: unknown keys are rejected and every error names the file, line, column
//! and the key or value. Enumerations are externally tagged (`{"triangle": {"n": 4}}`) so that
//! serde_json streams them and positions in errors stay exact.

pub mod accuracy;
pub mod common;
pub mod dynamic;
pub mod statics;

use crate::error::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A parsed scene with the directory its relative paths are resolved against.
#[allow(clippy::large_enum_variant)] // one scene per run
pub enum Scene {
    Static(statics::StaticScene),
    Dynamic(dynamic::DynamicScene),
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum Analysis {
    Static,
    Dynamic,
}

/// Only the discriminating key; every other key is checked by the concrete scene type.
#[derive(Deserialize)]
struct Head {
    analysis: Analysis,
}

/// Formats a serde_json error as `origin:line:column: message`.
pub fn json_error(origin: &str, e: &serde_json::Error) -> Error {
    let msg = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    let msg = msg.strip_suffix(&suffix).unwrap_or(&msg);
    Error::Input(format!("{origin}:{}:{}: {msg}", e.line(), e.column()))
}

/// Parses a scene from text. `origin` names the source in error messages (usually the path).
pub fn parse(text: &str, origin: &str) -> Result<Scene> {
    let head: Head = serde_json::from_str(text).map_err(|e| {
        if e.to_string().contains("missing field `analysis`") {
            Error::Input(format!(
                "{origin}: missing key \"analysis\" (expected \"static\" or \"dynamic\")"
            ))
        } else {
            json_error(origin, &e)
        }
    })?;
    Ok(match head.analysis {
        Analysis::Static => {
            Scene::Static(serde_json::from_str(text).map_err(|e| json_error(origin, &e))?)
        }
        Analysis::Dynamic => {
            Scene::Dynamic(serde_json::from_str(text).map_err(|e| json_error(origin, &e))?)
        }
    })
}

/// Reads and parses a scene file.
pub fn load(path: &Path) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        msg: e.to_string(),
    })?;
    parse(&text, &path.display().to_string())
}

/// How a scene run reports and where it writes.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (CSV, VTK series, plots).
    pub out: PathBuf,
    /// Directory that relative paths inside the scene are resolved against.
    pub base: PathBuf,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Continue from a state saved by an earlier run (`state.json` in its output directory).
    pub resume: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_analysis_key_is_required_and_checked() {
        let e = parse("{\"mesh\": 1}", "s.json").err().unwrap().to_string();
        assert!(e.contains("missing key \"analysis\""), "{e}");
        let e = parse("{\n \"analysis\": \"modal\"\n}", "s.json")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("s.json:2:") && e.contains("modal"), "{e}");
    }
}
