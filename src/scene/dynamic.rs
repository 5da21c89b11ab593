//! Placeholder until the dynamic scene runner lands (this session); every run is an error that says so.

use super::RunOptions;
use crate::error::{Error, Result};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicScene {
    pub analysis: String,
}

pub fn run(_scene: &DynamicScene, _opts: &RunOptions) -> Result<serde_json::Value> {
    Err(Error::Input("dynamic scenes cannot be run yet".into()))
}
