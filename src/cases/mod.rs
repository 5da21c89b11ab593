//! The paper's benchmark cases (`rkdms paper CASE`), each with its reference values beside ours.
pub mod clamped_plate;
pub mod common;
pub mod hemisphere;
pub mod plate_hole;
pub mod pullout_cylinder;
pub mod rollup;
pub mod table;
