#!/usr/bin/env bash
# The main job (README): build, run the basis study on a small grid and the basis benchmark,
# and write the results under out/. The double pendulum and the FMU join this job when they
# exist (issues 4 and 5).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }
cargo build --release
mkdir -p out
./target/release/rkdms study basis --quick --out out/study
./target/release/rkdms bench basis --n 8 | tee out/bench-basis.txt
echo "results: out/study/basis.md, out/study/basis.json, out/bench-basis.txt"
