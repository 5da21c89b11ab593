#!/usr/bin/env bash
# The peer race of issue 12 (a benchmark, not part of scripts/test.sh):
#   bash scripts/bench_peers.sh [--quick | --smoke] [CASE ...]
# CASE: hemisphere-hole, clamped-plate (follower pressure), clamped-plate-dead, pull-out-cylinder
# (default: all four; --smoke: the
# coarsest mesh of hemisphere-hole, written to target/peers-smoke/).
# Installs the pinned Kratos wheels (KratosMultiphysics, StructuralMechanicsApplication,
# LinearSolversApplication 10.4.4) and matplotlib from PyPI into target/peers-venv (reused while
# bench/peers/requirements.txt is unchanged), builds target/release/rkdms if needed, then runs
# Kratos' thin corotational quad and triangle and our `rkdms paper CASE --json` in the same run,
# one thread each, and writes docs/peers/CASE.{json,md} and CASE-work-precision.{svg,png}
# (--quick: docs/peers/quick/).
# Other options are passed to bench/peers/race.py (see `--help`: mesh overrides, --out, ...).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v python3 >/dev/null || { echo "python3 not found"; exit 1; }
if ! python3 -m venv --help >/dev/null 2>&1 && [ ! -x target/peers-venv/bin/python ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv
  else
    echo "python3-venv is missing"; exit 1
  fi
fi
req=bench/peers/requirements.txt
venv=target/peers-venv
if [ ! -x $venv/bin/python ] || ! cmp -s "$req" $venv/.requirements; then
  rm -rf $venv
  python3 -m venv $venv
  $venv/bin/pip install -q --disable-pip-version-check -r "$req"
  cp "$req" $venv/.requirements
fi
# Our release binary (cargo decides whether anything needs rebuilding).
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }
cargo build --release --quiet 2>&1
export OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
exec $venv/bin/python bench/peers/race.py "$@"
