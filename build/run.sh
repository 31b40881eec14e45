#!/usr/bin/env bash
# The main job: install what the build needs (build/setup.sh), build the FMU
# (build/package.sh), then compress the cubic agglomerate from 0 to 1 mm at 2 mm/s through it
# with the Rust harness (the workspace's crate tools/). Prints progress, a force-displacement table
# and the CSV path (target/harness/cubic_tetrahedral.csv).
# Extra arguments go to the harness, e.g. `bash build/run.sh --structure doublet`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

bash build/setup.sh
bash build/package.sh
cargo run --release -p agglomerate_tools --bin harness -- \
    --fmu "${CARGO_TARGET_DIR:-target}/fmu/AgglomerateCompression.fmu" "$@"
