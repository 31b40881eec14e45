#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (build/setup.sh --python:
# libclang-dev, zip, a Python venv with fmpy, libcosimpy, pytest, the ensembles' packages and
# python/), then runs the format and lint checks of the workspace (the FMU crate and tools/),
# builds the FMU and the Rust tests (and with them the harness), then runs the Rust tests and
# the Python tests side by side.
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
# (issue 9: they made the cdylib's tree 173 crates instead of 78); those live in tools/. The
# direct dependencies of the FMU's crate and of sparse_faer (the workspace's crate it links,
# faer behind non-generic functions) are checked.
step "direct dependencies of the FMU's library"
direct=$(for crate in agglomerate_fmu sparse_faer; do
    cargo tree -p "$crate" -e normal --depth 1 --prefix none | awk 'NR > 1 { print $1 }'
done)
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

# Release profile: the long physics tests run at full speed. The workspace: the FMU crate's
# tests, the tools' tests (tools/tests/study.rs, the harness's unit tests), and the harness
# binary that the Python tests run. Built first, then run beside the Python tests: many test
# binaries spend most of their time in one long test on one core, and the Python tests
# (each an FMU or a harness run) fill the other; no test of either suite reads what the
# other writes (temporary directories only). The tests before the FMU, in one cargo run: it
# compiles the FMU crate's library (the same unit as the FMU's shared library, which it
# writes too) beside its unit-test binary and the tools' dependencies, on both cores.
step "cargo test --release --workspace --no-run"
cargo test --release --workspace --no-run

# The FMU, in the same release profile: agglomerate_fmu has no features, so its library and
# the two small binaries that write modelDescription.xml and the resources are the ones just
# built (cargo only copies them out: about a second in CI).
step "build/package.sh"
bash build/package.sh

step "the Python venv (build/setup.sh --python, run in the background above)"
if ! wait "$pip_pid"; then
    cat "$pip_log" >&2
    echo "error: build/setup.sh --python failed" >&2
    exit 1
fi
cat "$pip_log"
rm -f "$pip_log"

step "cargo test --release --workspace, with pytest tests/python beside it (its log below)"
pytest_log=$(mktemp)
.venv/bin/python -m pytest tests/python -v >"$pytest_log" 2>&1 &
pytest_pid=$!
cargo_rc=0
cargo test --release --workspace || cargo_rc=$?
pytest_rc=0
wait "$pytest_pid" || pytest_rc=$?

step "pytest tests/python (ran beside cargo test)"
cat "$pytest_log"
rm -f "$pytest_log"
if [ "$cargo_rc" -ne 0 ] || [ "$pytest_rc" -ne 0 ]; then
    echo "error: cargo test exited with $cargo_rc, pytest with $pytest_rc" >&2
    exit 1
fi
