"""Golden regression of the explicit solver through the .fmu: the cube's and the sphere's
outputs at u = 0.1 ... 1.0 mm must equal the recorded table (tests/python/golden/
explicit_ramp.csv, written by tests/python/golden/record.py) to the tolerances below, and
the same run on 1 and 2 threads must give the same bits.

What it catches: any change of the numbers beyond what a last-bit change does, by a change
that should only make the code faster (a wrong term is 1e-3 or more of a force or stress).
It is not an independent physics check: those are the Rust tests against closed forms and
the doublet tests here. An intended physics change re-records the table and says why.

Why not 1e-9 everywhere. A change of one ulp of an input (particle density, radius or
Young's modulus, bond modulus or Poisson ratio, platen friction, each +-1 ulp: 12 runs
that changed anything, measured 2026-12-15 on the code of the kernel rewrite) moved the
outputs relative to the unperturbed run by at most
- the sphere: 2.0e-11 at any displacement (reaction force 1.3e-11);
- the cube up to 0.4 mm: 4.5e-8 (the bond strain; the reaction force 2.4e-10);
- the cube from 0.5 mm on: 9.0e-6 at 0.5 mm, then 1.5e-4 ... 6.2e-4 (reaction force 6.2e-4
  at 1 mm).
The cube amplifies round-off: its 22 contacts are all platen contacts, 8 to 16 of them at
the Coulomb limit, and from about 0.45 mm on the contacts switch between sticking and
sliding while the kinetic energy rises tenfold (3e-9 -> 5e-8 J): a 1-ulp difference grows
by about 10x per 10 um of platen travel until it saturates near 5e-4, the size of that
stick-slip chatter in the reaction force. No contact opens or closes and there is no
particle-particle contact (a probe of the contact set at every communication point). So a
1e-9 comparison there tests the bits, not the physics. The tolerances are 20x (cube up to
0.4 mm), 8x (cube from 0.5 mm) and 50x (sphere) the largest spread measured; a wrong term
of 1e-3 shows in the sphere and in the cube's first 0.4 mm by far more than them.

The bits are guarded separately: a block above every parallel threshold (bonds, particles,
neighbour pairs) runs a short compression on 1 and on 2 threads, and every output at every
communication point must be bit for bit the same.
"""

import csv

import numpy as np
import pytest

from fmu_helpers import STEP_S, SPEED_M_PER_S, run_schedule
from golden.record import COLUMNS, CASES, GOLDEN_CSV, run_case

# (structure, largest displacement of the range in m) -> relative tolerance; see above.
RTOL = {
    ("spherical_random", 1.0e-3): 1e-9,
    ("cubic_tetrahedral", 0.4e-3): 1e-6,
    ("cubic_tetrahedral", 1.0e-3): 5e-3,
}


def rtol_for(structure, displacement_m):
    ranges = sorted((u, tol) for (s, u), tol in RTOL.items() if s == structure)
    for u_max, tol in ranges:
        if displacement_m <= u_max * (1 + 1e-9):
            return tol
    raise AssertionError(f"no tolerance for {structure} at {displacement_m} m")


def golden_rows(structure):
    with open(GOLDEN_CSV, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["structure"] == structure]
    assert len(rows) == 10, f"{GOLDEN_CSV} has {len(rows)} rows for {structure}, not 10"
    return rows


@pytest.mark.parametrize("structure", list(CASES))
def test_explicit_ramp_matches_the_golden_table(fmu_path, structure):
    expected = golden_rows(structure)
    got = run_case(CASES[structure])
    assert len(got) == len(expected)
    u = np.array([float(r["applied_displacement"]) for r in expected])
    rtol = np.array([rtol_for(structure, x) for x in u])
    worst = 0.0
    for column in COLUMNS:
        want = np.array([float(r[column]) for r in expected])
        have = got[column].astype(float)
        rel = np.abs(have - want) / np.maximum(np.abs(want), 1e-300)
        worst = max(worst, float((rel / rtol).max()))
        bad = rel > rtol
        assert not bad.any(), (
            f"{column}: relative difference {rel[bad]} at u = {u[bad]} m "
            f"above the tolerance {rtol[bad]}"
        )
    print(f"\n{structure}: largest difference from the golden table {worst:.1e} of its tolerance")


# A block above every parallel threshold: 2 * 2048 particles, 2048 bonds, 2 * 4096 pairs.
BLOCK = "diamond_block_10"
BLOCK_STEPS = 3  # communication steps of 1 ms


def block_run(fmu_path, threads):
    times = np.arange(BLOCK_STEPS + 1) * STEP_S
    inputs = times * SPEED_M_PER_S
    return run_schedule(fmu_path, {"structure": BLOCK, "threads": threads}, times, inputs)


def test_one_and_two_threads_give_the_same_bits(fmu_path):
    one = block_run(fmu_path, 1)
    two = block_run(fmu_path, 2)
    # The run must load the block (a platen force), else the comparison says little.
    assert one["reaction_force"][-1] > 0.0
    for name in one.dtype.names:
        a = np.ascontiguousarray(one[name])
        b = np.ascontiguousarray(two[name])
        assert a.tobytes() == b.tobytes(), f"{name}: {a} on 1 thread, {b} on 2"
