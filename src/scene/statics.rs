//! Placeholder until the statics scene runner lands (this session); every run is an error that says so.

use super::RunOptions;
use crate::error::{Error, Result};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticScene {
    pub analysis: String,
}

pub fn run(_scene: &StaticScene, _opts: &RunOptions) -> Result<serde_json::Value> {
    Err(Error::Input("statics scenes cannot be run yet".into()))
}
