#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (libclang-dev for the
# bindgen build of fmi-sys, a Python venv with fmpy and pytest), then runs the format and
# lint checks, the Rust tests, builds the FMU and the harness, and runs the fmpy tests.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n==> %s\n' "$*"; }

missing_debs=()
if command -v dpkg >/dev/null 2>&1; then
    for pkg in libclang-dev zip; do
        dpkg -s "$pkg" >/dev/null 2>&1 || missing_debs+=("$pkg")
    done
fi
if [ "${#missing_debs[@]}" -gt 0 ]; then
    if [ "$(id -u)" -eq 0 ]; then
        step "installing ${missing_debs[*]}"
        apt-get update
        DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing_debs[@]}"
    else
        echo "warning: ${missing_debs[*]} not installed and not root; the build may fail" >&2
    fi
fi

if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
    step "creating the Python venv .venv"
    rm -rf .venv
    if ! python3 -m venv .venv; then
        # Debian's python3 keeps venv (ensurepip) in a package of its own.
        [ "$(id -u)" -eq 0 ] || { echo "error: python3 -m venv failed" >&2; exit 1; }
        apt-get update
        DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv
        rm -rf .venv
        python3 -m venv .venv
    fi
fi
step "installing tests/python/requirements.txt into .venv"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
.venv/bin/python -m pip install --quiet --disable-pip-version-check ./python

step "cargo fmt --check"
cargo fmt --check

step "cargo clippy --all-targets -- -D warnings"
cargo clippy --all-targets -- -D warnings

# Release profile: the same build as the FMU and the harness below (one compile instead of
# two on a fresh machine), and the long physics tests run at full speed.
step "cargo test --release"
cargo test --release

step "build/package.sh"
bash build/package.sh

step "cargo build --release --bin harness"
cargo build --release --bin harness

step "pytest tests/python"
.venv/bin/python -m pytest tests/python -v
