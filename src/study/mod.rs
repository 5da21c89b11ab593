//! Studies that choose defaults from measurements (`rkdms study ...`).
pub mod basis;
pub mod bench;
pub mod bench_dynamics;
pub mod bench_points;
pub mod bench_shell;
pub mod dynamics;
pub mod fidelity;
pub mod membrane;
pub mod stages;
pub mod static_steps;
