#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (the README's test command).
# Installs what the tests need: the Rust toolchain must exist; fonts for the PNG charts come from
# Debian (fonts-dejavu-core) when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] && [ -z "${RKDMS_FONT:-}" ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq fonts-dejavu-core
  else
    echo "warning: no DejaVu font; PNG chart tests will fail (install fonts-dejavu-core or set RKDMS_FONT)"
  fi
fi
cargo test --release 2>&1
