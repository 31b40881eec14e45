"""A platen command faster than `max_platen_speed` stops fmpy's `simulate_fmu` at the first
such step (issue 9, defect 1).

The FMU refuses the step with fmi2Error and a message naming `max_platen_speed`. With
fmi2Discard (the behaviour before), `simulate_fmu` retried the step forever: FMI 2.0 defines
Discard as "repeat with a shorter step", and no shorter step can meet a speed limit. Each run
happens in a child process with a timeout, so that a regression fails this test instead of
hanging the suite: 60 s is far above what the runs need (a few 1 ms steps of the doublet,
well under a second of computing) and far below an endless retry loop.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

TIMEOUT_S = 60

CHILD = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from fmpy import simulate_fmu
    fmu_path, points = sys.argv[1], json.loads(sys.argv[2])
    signal = np.array(
        [tuple(p) for p in points],
        dtype=[("time", np.float64), ("platen_displacement", np.float64)],
    )
    try:
        result = simulate_fmu(
            fmu_path,
            start_time=0.0,
            stop_time=0.05,
            output_interval=1e-3,
            start_values={"structure": "doublet"},
            input=signal,
            output=["applied_displacement"],
        )
        print("RESULT " + json.dumps([float(t) for t in result["time"]]))
    except Exception as e:
        print("RAISED " + type(e).__name__ + ": " + str(e))
    """
)


def run_child(fmu_path, points):
    try:
        r = subprocess.run(
            [sys.executable, "-c", CHILD, str(fmu_path), json.dumps(points)],
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(
            f"simulate_fmu did not return within {TIMEOUT_S} s: a too fast input makes the "
            "host retry the step (fmi2Discard?) instead of stopping"
        )
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.parametrize(
    "points",
    [
        # 0 -> 1 mm at t = 10 ms: an event in fmpy's input (two rows at one time).
        [[0.0, 0.0], [0.01, 0.0], [0.01, 1e-3], [0.05, 1e-3]],
        # A constant 1 mm from t = 0: 1 mm in the first 1 ms step, 1 m/s.
        [[0.0, 1e-3], [0.05, 1e-3]],
    ],
    ids=["step_at_10_ms", "constant_from_0"],
)
def test_a_too_fast_input_stops_simulate_fmu_with_the_reason(fmu_path, points):
    out = run_child(fmu_path, points)
    assert "RAISED" in out, out[-2000:]
    assert "RESULT" not in out
    # The FMU's message, printed by fmpy's default logger: the function, the limit, the
    # commanded speed, the advice.
    reason = [line for line in out.splitlines() if "max_platen_speed" in line]
    assert reason, out[-2000:]
    assert any("fmi2DoStep" in line and "ramp" in line for line in reason), reason


def test_a_ramp_below_the_limit_runs_to_the_end(fmu_path):
    """The same host and set-up with a ramp (0 -> 20 um over 50 ms, 0.4 mm/s) finishes: the
    child reports the result up to stop time."""
    out = run_child(fmu_path, [[0.0, 0.0], [0.05, 20e-6]])
    line = next(line for line in out.splitlines() if line.startswith("RESULT "))
    times = json.loads(line[len("RESULT ") :])
    assert times[-1] == pytest.approx(0.05, rel=1e-9)
