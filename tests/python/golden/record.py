"""Records the golden regression table `explicit_ramp.csv`: the cube's and the sphere's
outputs at platen displacements 0.1, 0.2, ..., 1.0 mm through the built .fmu (explicit
solver, 2 mm/s, 1 ms communication steps, the harness convention: the input set before a
step is the platen position at its end).

This is not an independent physics check (those are the Rust tests against closed forms):
it pins today's numbers so that a rewrite of the time-step kernel that should change
nothing but speed is caught changing anything. Rerun it only for an intended physics
change, and say in the commit which numbers moved and why:

    .venv/bin/python tests/python/golden/record.py
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fmu_helpers import FMU_PATH, STEP_S, SPEED_M_PER_S, run_schedule  # noqa: E402

GOLDEN_CSV = HERE / "explicit_ramp.csv"
CASES = {
    "cubic_tetrahedral": {"structure": "cubic_tetrahedral"},
    "spherical_random": {"structure": "spherical_random", "seed": 1},
}
FINAL_M = 1e-3
# Every 50th communication point: u = 0.1, 0.2, ..., 1.0 mm.
SAMPLE_EVERY = 50
COLUMNS = (
    "applied_displacement",
    "reaction_force",
    "bottom_reaction_force",
    "peak_bond_stress",
    "max_compressive_bond_stress",
    "max_tensile_bond_stress",
    "max_shear_bond_stress",
    "max_bond_strain",
    "intact_bonds",
)


def run_case(start_values):
    """The ramp 0 -> 1 mm through the FMU; the rows at u = 0.1 ... 1.0 mm."""
    n = int(round(FINAL_M / SPEED_M_PER_S / STEP_S))
    times = np.arange(n + 1) * STEP_S
    inputs = np.minimum(times * SPEED_M_PER_S, FINAL_M)
    result = run_schedule(FMU_PATH, start_values, times, inputs)
    return result[SAMPLE_EVERY::SAMPLE_EVERY]


def main():
    with open(GOLDEN_CSV, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("structure",) + COLUMNS)
        for name, start in CASES.items():
            for row in run_case(start):
                # repr of a float is its shortest round-trip form: the file holds the bits.
                writer.writerow((name,) + tuple(repr(row[c].item()) for c in COLUMNS))
    print(f"wrote {GOLDEN_CSV}")


if __name__ == "__main__":
    main()
