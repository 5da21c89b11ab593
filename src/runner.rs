//! `rkdms run`: a parsed scene to its runner. The one place that knows both the static solver
//! of [`crate::scene::statics`] and the dynamic runner of [`crate::dynamics::run`], so that
//! neither `scene` nor `dynamics` has to import the other's runner.

use crate::error::Result;
use crate::scene::{RunOptions, Scene};

/// Runs a scene and returns its JSON summary (what `rkdms run --json` prints).
pub fn run(scene: &Scene, opts: &RunOptions) -> Result<serde_json::Value> {
    match scene {
        Scene::Static(s) => crate::scene::statics::run(s, opts),
        Scene::Dynamic(s) => crate::dynamics::run::run(s, opts),
    }
}
