//! Moved to [`crate::stages`] (below `scene`); kept as a path for existing users.
pub use crate::stages::*;
