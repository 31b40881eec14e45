"""Records the explicit references of the quasi-static solver's tests
(`tests/python/test_quasi_static.py`): the explicit solver through the built .fmu at the
issue's comparison speed, 0.2 mm/s (ten times slower than the reference runs, so that the
explicit answer is close to equilibrium), 1 ms communication steps, the harness convention
(the input set before a step is the platen position at its end), one thread:

- `slow_ramp_<structure>.csv`: the cube and spherical_random (seed 1) at u = 0.1, 0.2, 0.3,
  0.5, 0.75 and 1 mm;
- `slow_load_unload_cubic_tetrahedral.csv`: the cube 0 -> 0.5 -> 0 mm (both branches every
  0.05 mm);
- `slow_breakage_cubic_tetrahedral.csv`: the cube with all three bond strengths scaled by
  BREAKAGE_STRENGTH_SCALE, 0.1 ms communication steps (20 nm of platen travel per step), up to
  the first communication point at which `broken_bonds` rises: the last row is that point, the
  one before it the last point with every bond intact, so the first failure is bracketed to
  20 nm (under 0.01 % of the displacement it happens at).

Every row also holds `kinetic_energy`, the check that the explicit run is close to
equilibrium there.

This is not an independent physics check: it is the explicit solver's answer, against which
the quasi-static solver (another algorithm for the same equations) is compared. Record it only
once and again only for an intended physics change of the explicit model, and say in the
commit which numbers moved and why. One case at a time, under `nice` (each costs about ten
default runs: 40 s to 2 min on an idle core):

    nice .venv/bin/python tests/python/golden/record_explicit_slow.py [CASE ...]

with CASE among ramp_cubic_tetrahedral, ramp_spherical_random, load_unload, breakage (none:
all of them). AGGLOMERATE_FMU=/path/to.fmu records with another build.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fmu_helpers import FMU_PATH, Slave  # noqa: E402

SLOW_SPEED_M_PER_S = 0.2e-3  # the comparison speed
STEP_S = 1e-3  # communication step of the ramp and load-unload runs
BREAKAGE_STEP_S = 1e-4  # communication step of the breakage run: 20 nm per step
RAMP_POINTS_M = (0.1e-3, 0.2e-3, 0.3e-3, 0.5e-3, 0.75e-3, 1.0e-3)
UNLOAD_PEAK_M = 0.5e-3
UNLOAD_EVERY_M = 0.05e-3
# Bond strengths of the breakage run, the reference ones (50 / 10 / 10 MPa) times this: the
# cube's first bond then fails in tension near 0.29 mm (its largest tensile stress is about
# 1.34 MPa at 0.3 mm in the reference run).
BREAKAGE_STRENGTH_SCALE = 0.13
BREAKAGE_START = {
    "structure": "cubic_tetrahedral",
    "bond_compressive_strength": 50e6 * BREAKAGE_STRENGTH_SCALE,
    "bond_tensile_strength": 10e6 * BREAKAGE_STRENGTH_SCALE,
    "bond_shear_strength": 10e6 * BREAKAGE_STRENGTH_SCALE,
}
BREAKAGE_LIMIT_M = 0.6e-3  # give up there (no failure would be a wrong set-up)
COLUMNS = (
    "time",
    "applied_displacement",
    "reaction_force",
    "bottom_reaction_force",
    "peak_bond_stress",
    "max_compressive_bond_stress",
    "max_tensile_bond_stress",
    "max_shear_bond_stress",
    "kinetic_energy",
    "intact_bonds",
    "broken_bonds",
)


def _slave(start_values, stop_time):
    return Slave(FMU_PATH, {"threads": 1, **start_values}, stop_time)


def _write(name, rows, comment):
    path = HERE / name
    with open(path, "w", newline="") as f:
        f.write(f"# {comment}\n")
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in rows:
            # repr of a float is its shortest round-trip form: the file holds the bits.
            writer.writerow(tuple(repr(row[c].item()) for c in COLUMNS))
    print(f"wrote {path}")


def _path_run(start_values, inputs_m, step_s):
    """inputs_m[k] is the platen position at t = k * step_s; all rows."""
    times = np.arange(len(inputs_m)) * step_s
    slave = _slave(start_values, float(times[-1]))
    try:
        slave.set_input(float(inputs_m[0]))
        slave.fmu.exitInitializationMode()
        slave.record(0.0)
        for k in range(len(times) - 1):
            slave.set_input(float(inputs_m[k + 1]))
            slave.fmu.doStep(
                currentCommunicationPoint=float(times[k]),
                communicationStepSize=float(times[k + 1] - times[k]),
            )
            slave.record(float(times[k + 1]))
        return slave.result()
    finally:
        slave.close()


def _steps(distance_m, step_s):
    return int(round(distance_m / SLOW_SPEED_M_PER_S / step_s))


def ramp(structure, seed=None):
    start = {"structure": structure}
    if seed is not None:
        start["seed"] = seed
    n = _steps(RAMP_POINTS_M[-1], STEP_S)
    inputs = np.arange(n + 1) * STEP_S * SLOW_SPEED_M_PER_S
    result = _path_run(start, inputs, STEP_S)
    picks = [_steps(u, STEP_S) for u in RAMP_POINTS_M]
    _write(
        f"slow_ramp_{structure}.csv",
        result[picks],
        f"{structure}{'' if seed is None else f' seed {seed}'}, explicit, 0.2 mm/s, "
        "1 ms steps, rows at u = 0.1, 0.2, 0.3, 0.5, 0.75, 1 mm",
    )


def load_unload():
    n_up = _steps(UNLOAD_PEAK_M, STEP_S)
    k = np.arange(2 * n_up + 1)
    inputs = np.where(k <= n_up, k, 2 * n_up - k) * STEP_S * SLOW_SPEED_M_PER_S
    result = _path_run({"structure": "cubic_tetrahedral"}, inputs, STEP_S)
    every = _steps(UNLOAD_EVERY_M, STEP_S)
    _write(
        "slow_load_unload_cubic_tetrahedral.csv",
        result[every::every],
        "cubic_tetrahedral, explicit, 0.2 mm/s, 1 ms steps, 0 -> 0.5 -> 0 mm, "
        "rows every 0.05 mm on both branches",
    )


def breakage():
    step_u = BREAKAGE_STEP_S * SLOW_SPEED_M_PER_S
    n = _steps(BREAKAGE_LIMIT_M, BREAKAGE_STEP_S)
    slave = _slave(BREAKAGE_START, n * BREAKAGE_STEP_S)
    try:
        slave.set_input(0.0)
        slave.fmu.exitInitializationMode()
        slave.record(0.0)
        for k in range(n):
            slave.set_input((k + 1) * step_u)
            slave.fmu.doStep(
                currentCommunicationPoint=k * BREAKAGE_STEP_S,
                communicationStepSize=BREAKAGE_STEP_S,
            )
            slave.record((k + 1) * BREAKAGE_STEP_S)
            if slave.rows[-1][slave.outputs.index(_var(slave, "broken_bonds")) + 1] > 0:
                break
        else:
            raise SystemExit(f"no bond failed up to {BREAKAGE_LIMIT_M} m")
        result = slave.result()
    finally:
        slave.close()
    every = _steps(0.1e-3, BREAKAGE_STEP_S)
    rows = np.concatenate([result[every:-2:every], result[-2:]])
    _write(
        "slow_breakage_cubic_tetrahedral.csv",
        rows,
        f"cubic_tetrahedral, strengths x {BREAKAGE_STRENGTH_SCALE} (compressive "
        f"{BREAKAGE_START['bond_compressive_strength']!r}, tensile "
        f"{BREAKAGE_START['bond_tensile_strength']!r}, shear "
        f"{BREAKAGE_START['bond_shear_strength']!r} Pa), explicit, 0.2 mm/s, 0.1 ms steps; "
        "rows every 0.1 mm, then the last point with no broken bond and the first with one",
    )


def _var(slave, name):
    return next(v for v in slave.outputs if v.name == name)


CASES = {
    "ramp_cubic_tetrahedral": lambda: ramp("cubic_tetrahedral"),
    "ramp_spherical_random": lambda: ramp("spherical_random", seed=1),
    "load_unload": load_unload,
    "breakage": breakage,
}


def main(names):
    for name in names or CASES:
        started = time.monotonic()
        CASES[name]()
        print(f"{name}: {time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main(sys.argv[1:])
