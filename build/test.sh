#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (build/setup.sh --python:
# libclang-dev, zip, a Python venv with fmpy, libcosimpy, pytest, the ensembles' packages and
# python/), then runs the format and lint checks of the workspace (the FMU crate and tools/),
# builds the FMU, runs the Rust tests (which also build the harness), and the Python tests.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n==> [%s] %s\n' "$(date +%T)" "$*"; }

# Debian packages (libclang-dev, zip) first; then the venv .venv with
# tests/python/requirements.txt in the background (mostly downloads and unpacking, about a
# minute on a fresh machine), while cargo compiles; the Python tests wait for it.
bash build/setup.sh
pip_log=$(mktemp)
bash build/setup.sh --python >"$pip_log" 2>&1 &
pip_pid=$!

step "cargo fmt --check"
cargo fmt --check

# The FMU's library must not depend directly on what only the harness and the study use
# (issue 9: they made the cdylib's tree 173 crates instead of 78); those live in tools/.
step "direct dependencies of the FMU's library"
direct=$(cargo tree -p agglomerate_fmu -e normal --depth 1 --prefix none | awk 'NR > 1 { print $1 }')
echo $direct
tools=$(printf '%s\n' $direct | grep -xE 'fmi|fmi-sys|plotters|xmlparser|log|strsim|tempfile' || true)
if [ -n "$tools" ]; then
    echo "error: the FMU's library depends on $(echo $tools): they belong in tools/Cargo.toml" >&2
    exit 1
fi

# Both crates of the workspace (the FMU's agglomerate_fmu and the tools), every target. In the
# release profile, as the builds below: the build scripts and proc macros (bindgen for
# fmi-sys, the C build of zstd under the fmi crate's zip, serde_derive, ...) are then
# compiled and run once for the lint and the builds, not once per profile.
step "cargo clippy --release --workspace --all-targets -- -D warnings"
cargo clippy --release --workspace --all-targets -- -D warnings

# The FMU first, then the tests, in the same release profile: agglomerate_fmu is compiled
# once for both (it has no features), and the dependencies are shared.
step "build/package.sh"
bash build/package.sh

# Release profile: the long physics tests run at full speed. The workspace: the FMU crate's
# tests, the tools' tests (tools/tests/study.rs, the harness's unit tests), and it builds the
# harness binary that the Python tests run.
step "cargo test --release --workspace"
cargo test --release --workspace

step "the Python venv (build/setup.sh --python, run in the background above)"
if ! wait "$pip_pid"; then
    cat "$pip_log" >&2
    echo "error: build/setup.sh --python failed" >&2
    exit 1
fi
cat "$pip_log"
rm -f "$pip_log"

step "pytest tests/python"
.venv/bin/python -m pytest tests/python -v
