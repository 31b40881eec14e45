#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (build/setup.sh --python:
# libclang-dev, zip, a Python venv with fmpy, libcosimpy, pytest, the ensembles' packages and
# python/), then runs the format and lint checks (the crate as the FMU builds it, and with all
# features), the Rust tests (all features: the harness and the study too), builds the FMU and
# the harness, and runs the Python tests.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n==> [%s] %s\n' "$(date +%T)" "$*"; }

# Debian packages (libclang-dev, zip) and the venv .venv with tests/python/requirements.txt.
bash build/setup.sh --python

step "cargo fmt --check"
cargo fmt --check

# The FMU's library (no features) must not depend directly on what only the harness and the
# study use (issue 9: they made the cdylib's tree 173 crates instead of 78).
step "direct dependencies of the FMU's library"
direct=$(cargo tree -e normal --no-default-features --depth 1 --prefix none | awk 'NR > 1 { print $1 }')
echo $direct
tools=$(printf '%s\n' $direct | grep -xE 'fmi|fmi-sys|plotters|xmlparser|log|strsim|tempfile' || true)
if [ -n "$tools" ]; then
    echo "error: the FMU's library depends on $(echo $tools): make them optional (feature harness or study)" >&2
    exit 1
fi

step "cargo clippy --all-targets -- -D warnings"
cargo clippy --all-targets -- -D warnings
step "cargo clippy --all-targets --all-features -- -D warnings"
cargo clippy --all-targets --all-features -- -D warnings

# The FMU first (its library without features), then the tests with all features, which
# also build the harness: each switch of the feature set recompiles the crate once.
step "build/package.sh"
bash build/package.sh

# Release profile: the same dependency build as the FMU and the harness, and the long physics
# tests run at full speed. All features: tests/study.rs and the harness's unit tests need them.
step "cargo test --release --all-features"
cargo test --release --all-features

step "cargo build --release --features harness --bin harness"
cargo build --release --features harness --bin harness

step "pytest tests/python"
.venv/bin/python -m pytest tests/python -v
