"""The quasi-static solver through the built .fmu (issue 11), as a user drives it with fmpy,
against the explicit solver's answers at 0.2 mm/s recorded in `golden/slow_*.csv` by
`golden/record_explicit_slow.py` (the explicit solver there is close to equilibrium: its
kinetic energy at the compared points is below 2e-9 J, against about 3e-4 to 3e-2 J of
elastic energy; see that script):

- the cube and spherical_random (seed 1), 0 -> 1 mm in 500 communication steps: force and
  peak bond stress within 0.05 % at u = 0.1, 0.2, 0.3, 0.5, 0.75 and 1 mm;
- the cube 0 -> 0.5 -> 0 mm (friction hysteresis: the unloading force is up to 10 % below the
  loading one): the force within 0.5 % on both branches;
- the cube with lowered strengths: the first bond failure at the explicit displacement within
  1 %; after the switch the instance stays explicit (the speed guard is back, the particles
  move);
- the `solver` parameter refuses a bad value naming the allowed ones;
- FMU state get/set/serialize in quasi_static mode: restore and re-step gives bitwise the same
  outputs; fmi2Reset returns to the parameter's mode.

The mode is observed from outside: a quasi-static step accepts a platen jump faster than
`max_platen_speed` (no dynamics), an explicit one refuses it with fmi2Error.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from robustness_helpers import ERROR, OK, LoggedSlave

GOLDEN = Path(__file__).resolve().parent / "golden"

# The quasi-static runs: 2 um per communication step (500 steps to 1 mm), with the time of
# the 0.2 mm/s reference (0.01 s per step), so that after a switch to explicit the platen moves
# at the reference speed.
STEP_M = 2e-6
STEP_S = 0.01
RAMP_POINTS_M = (0.1e-3, 0.2e-3, 0.3e-3, 0.5e-3, 0.75e-3, 1.0e-3)
# Targets of issue 11 (relative).
RAMP_RTOL = 5e-4
LOAD_UNLOAD_RTOL = 5e-3
ONSET_RTOL = 1e-2
# The breakage set-up of the reference (record_explicit_slow.BREAKAGE_START).
BREAKAGE = {
    "structure": "cubic_tetrahedral",
    "bond_compressive_strength": 50e6 * 0.13,
    "bond_tensile_strength": 10e6 * 0.13,
    "bond_shear_strength": 10e6 * 0.13,
}
SWITCH = re.compile(r"bond reaches its strength at platen displacement (\S+) m")


def reference(name):
    """Rows of golden/<name> as dicts of floats (comment lines skipped)."""
    with open(GOLDEN / name, newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return [{k: float(v) for k, v in row.items()} for row in rows]


def quasi_static(fmu_path, logging_on=False, **params):
    s = LoggedSlave(fmu_path, logging_on=logging_on, name="quasi_static")
    s.initialize(solver="quasi_static", threads=1, **params)
    return s


def run_path(s, displacements_m):
    """One communication step of STEP_S to each displacement; the outputs after each."""
    rows = []
    for u in displacements_m:
        s.step(STEP_S, float(u))
        rows.append({name: s.get(name) for name in RECORDED})
    return rows


RECORDED = (
    "applied_displacement",
    "reaction_force",
    "peak_bond_stress",
    "kinetic_energy",
    "broken_bonds",
)


def steps_to(u_m):
    return int(round(u_m / STEP_M))


def jump_is_accepted(s, jump_m=1e-6, h=1e-6):
    """Whether a platen jump of `jump_m` in `h` (1 m/s, twice max_platen_speed) is
    accepted; down (unloading, which breaks no bond) unless the platen is above `jump_m`.
    The instance is restored to where it was either way."""
    state = s.fmu.getFMUstate()
    u = s.get("applied_displacement")
    try:
        s.messages.clear()
        s.step(h, u - jump_m if u >= jump_m else u + jump_m)
        return True
    except FMICallException:
        assert any("max_platen_speed" in m[2] for m in s.messages), s.messages
        return False
    finally:
        s.fmu.setFMUstate(state)
        s.fmu.freeFMUstate(state)
        s.time = s.last_successful_time()


def relative(a, b):
    return abs(a - b) / abs(b)


@pytest.fixture(scope="module", params=["cubic_tetrahedral", "spherical_random"])
def ramp_run(request, fmu_path):
    structure = request.param
    params = {"structure": structure}
    if structure == "spherical_random":
        params["seed"] = 1
    s = quasi_static(fmu_path, **params)
    try:
        rows = run_path(s, np.arange(1, steps_to(1e-3) + 1) * STEP_M)
        messages = list(s.messages)
    finally:
        s.close()
    return structure, rows, messages


@pytest.mark.parametrize("quantity", ["reaction_force", "peak_bond_stress"])
def test_ramp_agrees_with_explicit_at_0_2_mm_per_s(ramp_run, quantity):
    structure, rows, _ = ramp_run
    ref = reference(f"slow_ramp_{structure}.csv")
    assert [r["applied_displacement"] for r in ref] == pytest.approx(RAMP_POINTS_M, rel=1e-12)
    errors = []
    for r in ref:
        qs = rows[steps_to(r["applied_displacement"]) - 1]
        assert qs["applied_displacement"] == pytest.approx(r["applied_displacement"], rel=1e-12)
        errors.append(relative(qs[quantity], r[quantity]))
    worst = max(errors)
    assert worst < RAMP_RTOL, (
        f"{structure} {quantity}: relative differences from explicit "
        f"{['%.2e' % e for e in errors]} at u = 0.1 ... 1 mm (target {RAMP_RTOL})"
    )


def test_ramp_steps_end_at_rest_on_the_command_without_failure(ramp_run):
    _, rows, messages = ramp_run
    for k, row in enumerate(rows):
        assert row["kinetic_energy"] == 0.0, k
        # Bitwise: the platen is where it was commanded, (k + 1) * 2 um as the step set it.
        assert row["applied_displacement"] == float((k + 1) * STEP_M), k
        assert row["broken_bonds"] == 0, k
    assert not any(SWITCH.search(m[2]) for m in messages), messages


def load_unload_path(last_k=None):
    """0 -> 0.5 -> 0 mm in 2 um steps (250 up, 250 down); the first `last_k` of them."""
    n_up = steps_to(0.5e-3)
    k = np.arange(1, 2 * n_up + 1)
    return (np.where(k <= n_up, k, 2 * n_up - k) * STEP_M)[:last_k]


@pytest.fixture(scope="module")
def load_unload_run(fmu_path):
    """The cube's quasi-static 0 -> 0.5 -> 0 mm: the rows down to 2 um, and the row of the
    last step (to 0) or the log of its failure."""
    path = load_unload_path()
    s = quasi_static(fmu_path, structure="cubic_tetrahedral")
    try:
        rows = run_path(s, path[:-1])
        try:
            last = run_path(s, path[-1:])[0]
        except FMICallException:
            last = [m[2] for m in s.messages]
    finally:
        s.close()
    return rows, last


def test_load_unload_agrees_with_explicit_on_both_branches(load_unload_run):
    rows, _ = load_unload_run
    ref = reference("slow_load_unload_cubic_tetrahedral.csv")
    every = steps_to(0.05e-3)
    compared = []
    for j, r in enumerate(ref[:-1]):  # the last row, u = 0, is the next test's
        qs = rows[(j + 1) * every - 1]
        assert qs["applied_displacement"] == pytest.approx(r["applied_displacement"], rel=1e-9)
        error = relative(qs["reaction_force"], r["reaction_force"])
        compared.append((r["applied_displacement"], error))
    # Both branches: 10 points up (0.05 ... 0.5 mm), 9 down (0.45 ... 0.05 mm).
    assert len(compared) == 19
    worst = max(e for _, e in compared)
    assert worst < LOAD_UNLOAD_RTOL, [(f"{u * 1e3:.2f} mm", f"{e:.2e}") for u, e in compared]


def test_load_unload_returns_to_zero(load_unload_run):
    _, last = load_unload_run
    assert isinstance(last, dict), f"the step to u = 0 failed: {last[-1:]}"
    ref = reference("slow_load_unload_cubic_tetrahedral.csv")
    peak = max(r["reaction_force"] for r in ref)
    assert ref[-1]["applied_displacement"] == 0.0
    assert last["applied_displacement"] == 0.0
    # Nothing to be relative to at u = 0 (2.2e-5 N): within 0.5 % of the peak force.
    assert abs(last["reaction_force"] - ref[-1]["reaction_force"]) < LOAD_UNLOAD_RTOL * peak


def test_breakage_onset_agrees_with_explicit_and_the_mode_stays_explicit(fmu_path):
    ref = reference("slow_breakage_cubic_tetrahedral.csv")
    intact, broken = ref[-2], ref[-1]
    assert intact["broken_bonds"] == 0 and broken["broken_bonds"] > 0
    # The explicit onset, bracketed to 20 nm (1 step of 0.1 ms at 0.2 mm/s).
    u_ref = 0.5 * (intact["applied_displacement"] + broken["applied_displacement"])
    s = quasi_static(fmu_path, **BREAKAGE)
    try:
        k_limit = steps_to(0.5e-3)
        switched_at = None
        for k in range(1, k_limit + 1):
            assert jump_is_accepted(s), f"a quasi-static step refused a jump at step {k}"
            s.messages.clear()
            s.step(STEP_S, k * STEP_M)
            switches = [m for m in s.messages if SWITCH.search(m[2])]
            if switches:
                switched_at = k
                break
            assert s.get("kinetic_energy") == 0.0
        assert switched_at is not None, "no bond failure up to 0.5 mm"
        (status, category, text), = switches
        # fmi2OK, in the category of warnings (shown with loggingOn = false).
        assert (status, category) == (OK, "logStatusWarning"), switches
        u_onset = float(SWITCH.search(text).group(1))
        assert (switched_at - 1) * STEP_M <= u_onset <= switched_at * STEP_M
        assert relative(u_onset, u_ref) < ONSET_RTOL, (
            f"onset at {u_onset!r} m, explicit at {u_ref!r} m: "
            f"{relative(u_onset, u_ref):.2e} relative"
        )
        # The step that found the onset ends explicit, on the command.
        assert s.get("applied_displacement") == switched_at * STEP_M
        # Outputs continue explicitly: bonds break and the particles move, for the rest of
        # the run; the speed guard is back; there is only one switch.
        assert not jump_is_accepted(s)
        s.messages.clear()
        energies = []
        for k in range(switched_at + 1, switched_at + 11):
            s.step(STEP_S, k * STEP_M)
            energies.append(s.get("kinetic_energy"))
        assert s.get("broken_bonds") > 0
        assert max(energies) > 0.0, energies
        assert not any(SWITCH.search(m[2]) for m in s.messages), s.messages
        assert not jump_is_accepted(s)
    finally:
        s.close()


def test_a_bad_solver_value_is_refused_naming_the_allowed_ones(fmu_path):
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        for bad in ("implicit", "Quasi_Static", "quasi-static", ""):
            s.expect_failure(
                lambda: s.set(solver=bad), ERROR, f'"{bad}"', "`explicit`", "`quasi_static`"
            )
        s.fmu.enterInitializationMode()
        assert s.get("solver") == "explicit"
        s.set(solver="quasi_static")
        assert s.get("solver") == "quasi_static"
    finally:
        s.close()


def test_state_round_trip_in_quasi_static_mode_is_bitwise(fmu_path):
    s = quasi_static(fmu_path, structure="cubic_tetrahedral")
    try:
        for k in range(1, 51):
            s.step(STEP_S, k * STEP_M)
        saved_at = s.snapshot()
        state = s.fmu.getFMUstate()
        serialized = s.fmu.serializeFMUstate(state)

        def rerun():
            rows = []
            for k in range(51, 76):
                s.step(STEP_S, k * STEP_M)
                rows.append(s.snapshot())
            return rows

        first = rerun()
        assert float.fromhex(first[-1]["kinetic_energy"]) == 0.0
        s.fmu.setFMUstate(state)
        s.time = s.last_successful_time()
        assert s.snapshot() == saved_at
        assert rerun() == first
        # Through the serialized form.
        restored = s.fmu.deSerializeFMUstate(serialized)
        s.fmu.setFMUstate(restored)
        s.time = s.last_successful_time()
        assert s.snapshot() == saved_at
        assert jump_is_accepted(s), "the restored state is quasi_static"
        assert rerun() == first
        s.fmu.freeFMUstate(restored)
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


def test_reset_returns_to_the_parameters_mode(fmu_path):
    s = quasi_static(fmu_path, structure="cubic_tetrahedral")
    try:
        for k in range(1, 11):
            s.step(STEP_S, k * STEP_M)
        assert jump_is_accepted(s)
        s.fmu.reset()
        # The parameters are back at their start values: explicit.
        s.initialize(structure="cubic_tetrahedral")
        assert s.get("solver") == "explicit"
        s.step(STEP_S, STEP_M)
        assert not jump_is_accepted(s)
        assert s.get("kinetic_energy") > 0.0
        # And quasi_static again when the parameter says so.
        s.fmu.reset()
        s.initialize(structure="cubic_tetrahedral", solver="quasi_static")
        s.step(STEP_S, STEP_M)
        assert jump_is_accepted(s)
        assert s.get("kinetic_energy") == 0.0
    finally:
        s.close()
