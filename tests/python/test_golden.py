"""Golden regression of the explicit solver through the .fmu: the cube's and the sphere's
outputs at u = 0.1 ... 1.0 mm must equal the recorded table (tests/python/golden/
explicit_ramp.csv, written by tests/python/golden/record.py before the kernel rewrite) to
1e-9 relative.

What it catches: any change of the numbers by a change that should only make the code
faster (a reordered sum is round-off, 1e-15 to 1e-12 here; a wrong term is 1e-3 or more).
It is not an independent physics check: those are the Rust tests against closed forms and
the doublet tests here. An intended physics change re-records the table and says why.
"""

import csv

import numpy as np
import pytest

from golden.record import COLUMNS, CASES, GOLDEN_CSV, run_case

RTOL = 1e-9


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
    worst = 0.0
    for column in COLUMNS:
        want = np.array([float(r[column]) for r in expected])
        have = got[column].astype(float)
        rel = np.abs(have - want) / np.maximum(np.abs(want), 1e-300)
        worst = max(worst, float(rel.max()))
        np.testing.assert_allclose(have, want, rtol=RTOL, atol=0, err_msg=column)
    print(f"\n{structure}: worst relative difference from the golden table {worst:.1e}")
