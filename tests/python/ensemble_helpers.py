"""Helpers of the ensemble tests (issue 13): the small cases, bitwise table comparison, Dask
clusters on 127.0.0.1 (always shut down) and a probe of a process's threads and mappings."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from agglomerate_fmu import NONDETERMINISTIC_COLUMNS

# The small ensembles: doublets with a weak, scattered compressive strength (3 MPa, COV 0.2:
# the bond stress reaches 2.6 to 3.7 MPa by 0.2 mm, so seeds 1, 2 and 4 break their bond at
# different displacements and seed 3 does not), and the cube with two bond moduli; all to
# failure, at most 0.2 mm.
WEAK_DOUBLET = {
    "structure": "doublet",
    "bond_compressive_strength": 3e6,
    "bond_strength_cov": 0.2,
}

DASK_BIN = Path(sys.executable).with_name("dask")
TIMEOUT_S = 60  # upper bound on any wait for a cluster or a subprocess


def mixed_cases():
    """Two cubes first (the slowest cases, so that with 2 workers cases finish out of
    order), then doublets over 4 seeds."""
    cubes = [
        {"structure": "cubic_tetrahedral", "bond_youngs_modulus": e, "seed": 1}
        for e in (136e6, 91e6)
    ]
    doublets = [{**WEAK_DOUBLET, "seed": s, "bond_youngs_modulus": 136e6} for s in (1, 2, 3, 4)]
    return cubes + doublets


#: Run settings of the small ensembles (the cube is stopped by the final displacement).
SETTINGS = dict(final_displacement=0.2e-3, until_failure=True, after_failure=0.02e-3)


def bits(series: pd.Series):
    """A column as comparable values: floats as their 64-bit patterns."""
    if series.dtype == np.float64:
        return series.to_numpy().view(np.int64).tolist()
    return series.astype(object).tolist()


def assert_tables_identical(a: pd.DataFrame, b: pd.DataFrame):
    """Same columns in the same order, same dtypes, same rows, floats bitwise; the
    non-deterministic columns (wall time) are compared only for presence."""
    assert list(a.columns) == list(b.columns)
    assert a.dtypes.astype(str).tolist() == b.dtypes.astype(str).tolist()
    assert len(a) == len(b)
    for c in a.columns:
        if c in NONDETERMINISTIC_COLUMNS:
            continue
        assert bits(a[c]) == bits(b[c]), f"column {c} differs:\n{a[c]}\n{b[c]}"


def assert_curves_identical(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for cid in a:
        x, y = a[cid], b[cid]
        assert list(x.columns) == list(y.columns)
        for c in x.columns:
            assert bits(x[c]) == bits(y[c]), f"curve {cid}, column {c} differs"


def stop_process(p: subprocess.Popen, sig=signal.SIGTERM):
    """Stops a process started with start_new_session=True and its whole group."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
            p.wait(timeout=15)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=15)


def wait_for(predicate, what, timeout_s=TIMEOUT_S, interval_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def process_probe():
    """This process's thread count and the mappings of the FMU's shared library, from
    /proc/self (Linux). Runs in a Dask worker through client.run as well."""
    threads = len(os.listdir("/proc/self/task"))
    names = []
    for tid in sorted(os.listdir("/proc/self/task")):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                names.append(f.read().strip())
        except OSError:
            pass
    with open("/proc/self/maps") as f:
        libs = sorted(
            {line.split()[-1] for line in f if line.rstrip().endswith("AgglomerateCompression.so")}
        )
    return {"threads": threads, "thread_names": names, "libraries": libs}
