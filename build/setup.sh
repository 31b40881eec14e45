#!/usr/bin/env bash
# Installs what build/run.sh and build/test.sh need on a fresh machine that has the Rust
# toolchain and Python 3.11 (both call this script first; running it again is quick):
#   - Debian packages: libclang-dev (bindgen in the build of `fmi-sys`, which the harness's
#     `fmi` crate uses; the FMU's library needs neither) and zip (build/package.sh), with
#     apt-get when root; as another user it names what is missing and goes on.
#   - with --python: the venv .venv with tests/python/requirements.txt (fmpy, libcosimpy,
#     numpy, pytest, vtk, the ensembles' dask, pandas, matplotlib, scipy, tqdm) and the
#     package in python/; installs python3-venv with apt-get when `python3 -m venv` fails
#     (Debian keeps ensurepip in a package of its own) and this runs as root.
# Usage: bash build/setup.sh [--python]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

python=false
for arg in "$@"; do
    case "$arg" in
        --python) python=true ;;
        *) echo "setup.sh: unknown argument $arg (expected --python)" >&2; exit 2 ;;
    esac
done

step() { printf '\n==> %s\n' "$*"; }

for tool in cargo python3; do
    command -v "$tool" >/dev/null || {
        echo "setup.sh: $tool not found: install the Rust toolchain (rustup) and Python 3.11" >&2
        exit 1
    }
done

apt_updated=false
apt_install() {
    if ! $apt_updated; then
        apt-get update
        apt_updated=true
    fi
    DEBIAN_FRONTEND=noninteractive apt-get install -y "$@"
}

missing_debs=()
if command -v dpkg >/dev/null 2>&1; then
    for pkg in libclang-dev zip; do
        dpkg -s "$pkg" >/dev/null 2>&1 || missing_debs+=("$pkg")
    done
fi
if [ "${#missing_debs[@]}" -gt 0 ]; then
    if [ "$(id -u)" -eq 0 ]; then
        step "installing ${missing_debs[*]}"
        apt_install "${missing_debs[@]}"
    else
        echo "setup.sh: warning: ${missing_debs[*]} not installed and not root; the build may" \
            "fail (sudo apt-get install ${missing_debs[*]})" >&2
    fi
fi

if $python; then
    if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
        step "creating the Python venv .venv"
        rm -rf .venv
        if ! python3 -m venv .venv; then
            [ "$(id -u)" -eq 0 ] || { echo "setup.sh: python3 -m venv failed" >&2; exit 1; }
            apt_install python3-venv
            rm -rf .venv
            python3 -m venv .venv
        fi
    fi
    step "installing tests/python/requirements.txt into .venv"
    .venv/bin/python -m pip install --quiet --disable-pip-version-check \
        -r tests/python/requirements.txt
    step "installing the agglomerate_fmu package (python/) into .venv"
    .venv/bin/python -m pip install --quiet --disable-pip-version-check ./python
fi
