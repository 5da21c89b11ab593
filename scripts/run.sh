#!/usr/bin/env bash
# The main job (README): build, simulate the default double-pendulum scene (CSV time series,
# VTK series, plots of z_D(t) and the energies) and build the FMU.
#   out/double_pendulum/    series.csv, shells.pvd + shells_*.vtu, *.png / *.svg, summary.json
#   out/rkdms_double_pendulum.fmu
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }
cargo build --release
mkdir -p out/double_pendulum
./target/release/rkdms run scenes/double_pendulum.json --out out/double_pendulum --json \
  | tee out/double_pendulum/summary.json
./target/release/rkdms fmu --out out/rkdms_double_pendulum.fmu
echo "results: out/double_pendulum/ (series.csv, shells.pvd, plots), out/rkdms_double_pendulum.fmu"
