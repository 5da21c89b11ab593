//! The `rkdms` command line.
fn main() {
    println!("rkdms {}", env!("CARGO_PKG_VERSION"));
}
