#!/usr/bin/env bash
# Runs every test of the project on a fresh machine (the README's test command).
# Installs what the tests need: the Rust toolchain must exist; Debian packages (fonts for the PNG
# charts; gcc/g++, valgrind and binutils for the C/C++ FMU masters; libtbb12 for ecos; python3-venv)
# are installed when missing and we are root; the pinned Python packages of python_tests/
# (fmpy, pytest, libcosimpy, ecospy) go into target/venv.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo >/dev/null || { echo "cargo not found: install the Rust toolchain (rustup)"; exit 1; }

apt_missing=()
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || [ -n "${RKDMS_FONT:-}" ] || apt_missing+=(fonts-dejavu-core)
command -v gcc >/dev/null || apt_missing+=(gcc)
command -v g++ >/dev/null || apt_missing+=(g++)
command -v valgrind >/dev/null || apt_missing+=(valgrind)
command -v objdump >/dev/null || apt_missing+=(binutils)
command -v python3 >/dev/null || apt_missing+=(python3)
ldconfig -p 2>/dev/null | grep -q 'libtbb.so.12' || apt_missing+=(libtbb12)
if [ ! -x target/venv/bin/python ] && ! python3 -m venv --help >/dev/null 2>&1; then apt_missing+=(python3-venv); fi
if [ ${#apt_missing[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${apt_missing[@]}"
  else
    echo "warning: missing ${apt_missing[*]} (install them: some tests will fail)"
  fi
fi

# Python environment for the FMU tests (pinned in python_tests/requirements.txt).
req=python_tests/requirements.txt
if [ ! -x target/venv/bin/python ] || ! cmp -s "$req" target/venv/.requirements; then
  python3 -m venv target/venv
  target/venv/bin/pip install -q --disable-pip-version-check -r "$req"
  cp "$req" target/venv/.requirements
fi
# The ecospy wheel loses the exec bit of its helper binaries.
chmod +x target/venv/lib/python3*/site-packages/ecospy/binaries/{ecos,proxyfmu} 2>/dev/null || true

export RKDMS_REQUIRE_FMI_TOOLS=1   # tests/fmi_c.rs must not skip here, nor any python_tests test (conftest.py)
cargo test --release 2>&1

# The FMI 2.0 and FMI 3.0 FMUs from the release build, then the masters.
cargo build --release 2>&1
target/release/rkdms fmu --out target/fmu/rkdms.fmu
target/release/rkdms fmu --fmi 3 --out target/fmu/rkdms_fmi3.fmu
RKDMS_FMU="$PWD/target/fmu/rkdms.fmu" RKDMS_FMU3="$PWD/target/fmu/rkdms_fmi3.fmu" \
  target/venv/bin/python -m pytest -q -p no:cacheprovider python_tests 2>&1
