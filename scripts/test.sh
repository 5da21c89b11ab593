#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (the README's test command).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }
cargo test --release --all-targets 2>&1
