"""Robustness of the built .fmu against bad input (issue 4, items 1 to 3), through fmpy.

Every refused call raises FMICallException with the documented status, logs a message naming
the variable or argument and the value (captured by a Python logger callback), changes
nothing, and a good call succeeds afterwards. Kinetic energy and forces stay finite.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fmu_helpers import INPUT, REPO_ROOT
from robustness_helpers import ERROR, OK, LoggedSlave

H = 1e-3


@pytest.fixture
def doublet(fmu_path):
    s = LoggedSlave(fmu_path)
    s.initialize(structure="doublet")
    yield s
    s.close()


def good_step_works(s):
    before = s.get("applied_displacement")
    s.step(H, before + 1e-6)
    assert s.get("applied_displacement") == pytest.approx(before + 1e-6, rel=1e-12)
    s.assert_finite()


# ---------------------------------------------------------------------------------------
# 1. Bad values
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, text",
    [(math.nan, "NaN"), (math.inf, "inf"), (-math.inf, "-inf"), (-1e-3, "-0.001")],
)
def test_bad_platen_displacement_is_refused(doublet, value, text):
    s = doublet
    s.step(H, 2e-6)
    before = s.snapshot()
    msg = s.expect_failure(
        lambda: s.fmu.setReal([s.vr(INPUT)], [value]), ERROR, "platen_displacement", text
    )
    assert "fmi2SetReal" in msg
    assert s.get(INPUT) == 2e-6, "the refused value was not applied"
    assert s.snapshot() == before
    good_step_works(s)


@pytest.mark.parametrize(
    "h, text", [(0.0, "= 0 s"), (-1e-3, "-0.001"), (math.nan, "NaN"), (math.inf, "inf")]
)
def test_bad_step_size_is_refused(doublet, h, text):
    s = doublet
    s.fmu.setReal([s.vr(INPUT)], [1e-6])
    s.expect_failure(
        lambda: s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h),
        ERROR,
        "communicationStepSize",
        text,
    )
    assert s.last_successful_time() == 0.0
    good_step_works(s)


def test_communication_point_mismatch_is_refused(doublet):
    s = doublet
    s.step(H, 1e-6)
    s.expect_failure(
        lambda: s.fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=H),
        ERROR,
        "currentCommunicationPoint = 0.5 s",
        "0.001 s",
    )
    good_step_works(s)


def test_step_past_stop_time_is_refused(fmu_path):
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(stop_time=2e-3, structure="doublet")
        s.step(H, 1e-6)
        s.expect_failure(
            lambda: s.fmu.doStep(currentCommunicationPoint=H, communicationStepSize=5e-3),
            ERROR,
            "stopTime = 0.002 s",
        )
        s.step(H, 2e-6)  # up to the stop time exactly: fine
        assert s.last_successful_time() == pytest.approx(2e-3, rel=1e-12)
    finally:
        s.close()


def test_absurd_step_size_is_refused_not_run_forever(doublet):
    s = doublet
    s.expect_failure(
        lambda: s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e300),
        ERROR,
        "communicationStepSize = 1e300 s",
        "DEM time steps",
    )
    good_step_works(s)


def test_unknown_value_references_are_refused(doublet):
    s = doublet
    f = s.fmu
    for call in (
        lambda: f.getReal([4242]),
        lambda: f.setReal([4242], [1.0]),
        lambda: f.getInteger([4242]),
        lambda: f.setInteger([4242], [1]),
        lambda: f.getString([4242]),
        lambda: f.getBoolean([4242]),
        lambda: f.setBoolean([4242], [True]),
    ):
        s.expect_failure(call, ERROR, "unknown value reference 4242")
    # A known value reference of another type names the variable.
    s.expect_failure(lambda: f.getReal([s.vr("intact_bonds")]), ERROR, "`intact_bonds`")
    # Several at once: nothing is applied when one is refused.
    s.expect_failure(lambda: f.setReal([s.vr(INPUT), 4242], [5e-6, 0.0]), ERROR, "4242")
    assert s.get(INPUT) == 0.0
    good_step_works(s)


def test_null_pointers_and_zero_lengths_through_ctypes(doublet):
    """The raw C functions of the loaded library: NULL arrays with zero elements are fine,
    NULL arrays with elements announced are fmi2Error with the argument named."""
    s = doublet
    dll, c = s.fmu.dll, s.fmu.component
    vr = (ctypes.c_uint * 1)(s.vr("reaction_force"))
    out = (ctypes.c_double * 1)()
    assert dll.fmi2GetReal(c, None, 0, None) == OK
    assert dll.fmi2GetInteger(c, None, 0, None) == OK
    assert dll.fmi2SetReal(c, None, 0, None) == OK
    assert dll.fmi2SetString(c, None, 0, None) == OK
    assert dll.fmi2SetDebugLogging(c, 1, 0, None) == OK  # every category on
    s.messages.clear()
    assert dll.fmi2GetReal(c, None, 1, out) == ERROR
    assert "argument vr is NULL but 1 elements were announced" in s.messages[-1][2]
    assert dll.fmi2GetReal(c, vr, 1, None) == ERROR
    assert "argument value is NULL" in s.messages[-1][2]
    assert dll.fmi2SetReal(c, vr, 1, None) == ERROR
    assert dll.fmi2GetFMUstate(c, None) == ERROR
    assert "FMUstate" in s.messages[-1][2]
    assert dll.fmi2GetRealStatus(c, 2, None) == ERROR
    assert dll.fmi2DoStep(None, 0.0, H, 0) == ERROR
    dll.fmi2FreeInstance(None)  # a no-op
    good_step_works(s)


# ---------------------------------------------------------------------------------------
# 2. Bad parameters
# ---------------------------------------------------------------------------------------

# Every invalid material (and numerical) parameter value: refused by fmi2SetReal already,
# naming the parameter, the value and the allowed range.
BAD_MATERIAL_VALUES = [
    ("particle_radius", [0.0, -2e-3, math.nan, math.inf]),
    ("particle_density", [0.0, -1200.0, math.nan]),
    ("particle_youngs_modulus", [0.0, -1.1e9, math.inf]),
    ("particle_poisson_ratio", [0.5, -1.0, 0.7, math.nan]),
    ("particle_friction", [-0.3, math.inf]),
    ("particle_restitution", [0.0, 1.5, -0.9]),
    ("bond_youngs_modulus", [0.0, -136e6, math.nan]),
    ("bond_poisson_ratio", [0.5, -1.5]),
    ("bond_radius_multiplier", [0.0, 1.5, -0.65]),
    ("bond_compressive_strength", [0.0, -50e6]),
    ("bond_tensile_strength", [0.0, math.nan]),
    ("bond_shear_strength", [-10e6]),
    ("bond_strength_cov", [-0.1, math.inf]),
    ("bond_shear_coefficient", [0.0, -0.9]),
    ("bond_contact_radius", [-2e-3, math.nan]),
    ("platen_shear_modulus", [0.0, -70e9]),
    ("platen_poisson_ratio", [0.5, -2.0]),
    ("platen_friction", [-0.3]),
    ("platen_restitution", [0.0, 2.0]),
    ("rolling_friction", [-0.1]),
    ("gravity", [math.inf, math.nan]),
    ("time_step", [-1e-7, math.nan]),
    ("time_step_safety_factor", [0.0, 1.5]),
    ("doublet_gap", [0.0, -0.25e-3]),
    ("global_damping", [-1.0]),
    ("max_platen_speed", [0.0, -0.5, math.inf]),
    ("vtk_interval", [-1.0, math.nan]),
]


@pytest.mark.parametrize("name, values", BAD_MATERIAL_VALUES)
def test_invalid_parameter_values_are_refused(fmu_path, name, values):
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.set(structure="doublet")
        s.fmu.enterInitializationMode()
        start = s.get(name)
        for value in values:
            msg = s.expect_failure(lambda: s.set(**{name: value}), ERROR, name)
            shown = "NaN" if math.isnan(value) else ("inf" if math.isinf(value) else None)
            if shown:
                assert shown in msg, msg
            assert s.get(name) == start or (math.isnan(start) and math.isnan(s.get(name)))
        # Nothing was applied: the model builds with the start values and runs.
        s.fmu.exitInitializationMode()
        good_step_works(s)
    finally:
        s.close()


def test_invalid_integer_and_string_parameters_are_refused(fmu_path):
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.enterInitializationMode()
        s.expect_failure(lambda: s.set(seed=-1), ERROR, "seed = -1")
        s.expect_failure(lambda: s.set(threads=-2), ERROR, "threads = -2")
        s.expect_failure(lambda: s.set(structure="cube"), ERROR, "unknown structure `cube`")
        s.expect_failure(lambda: s.set(bond_csv_displacements="1e-3,x"), ERROR, "`x`")
        assert s.get("structure") == "cubic_tetrahedral"
    finally:
        s.close()


@pytest.mark.parametrize(
    "params, texts",
    [
        ({"structure": "doublet", "time_step": 1e-3}, ["time_step = 1e-3 s", "critical"]),
        ({"structure": "cubic_tetrahedral", "particle_radius": 3e-3}, ["overlap"]),
    ],
)
def test_parameters_that_only_fail_together_fail_at_initialization(fmu_path, params, texts):
    """Values valid on their own that make a model that cannot be built: fmi2Error at
    fmi2ExitInitializationMode, the instance stays in initialization mode and can be
    fixed."""
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.set(**params)
        s.fmu.enterInitializationMode()
        s.expect_failure(s.fmu.exitInitializationMode, ERROR, "fmi2ExitInitializationMode", *texts)
        s.set(structure="doublet", time_step=0.0, particle_radius=2e-3, bond_contact_radius=0.0)
        s.fmu.exitInitializationMode()
        good_step_works(s)
    finally:
        s.close()


def bad_structure_files(tmp_path: Path):
    """(path, texts the message must contain) of each kind of bad structure file."""
    cases = []
    missing = tmp_path / "missing.csv"
    cases.append((missing, [str(missing), "cannot read"]))
    unreadable = tmp_path / "a_folder.csv"
    unreadable.mkdir()
    cases.append((unreadable, [str(unreadable), "cannot read"]))
    columns = tmp_path / "columns.csv"
    columns.write_text("# two particles\n0,0,-2.1e-3\n0,2.1e-3\n")
    cases.append((columns, [f"{columns}:3", "3 or 4 fields"]))
    text = tmp_path / "text.csv"
    text.write_text("x,y,z\n0,0,-2.1e-3\n0,zero,2.1e-3\n")
    cases.append((text, [f"{text}:3", "`zero` is not a number"]))
    radius = tmp_path / "radius.csv"
    radius.write_text("0,0,-2.1e-3,2e-3\n0,0,2.1e-3,-2e-3\n")
    cases.append((radius, [f"{radius}:2", "radius"]))
    bond = tmp_path / "bond.csv"
    bond.write_text("0,0,-2.1e-3\n0,0,2.1e-3\nbond,0,7\n")
    cases.append((bond, [f"{bond}:3", "bond 0,7"]))
    overlap = tmp_path / "overlap.csv"
    overlap.write_text("0,0,-1e-3\n0,0,1e-3\n")
    cases.append((overlap, [f"{overlap}:2", "overlaps the particle on line 1"]))
    duplicate = tmp_path / "duplicate.csv"
    duplicate.write_text("0,0,-2.1e-3\n0,0,2.1e-3\nbond,0,1\nbond,1,0\n")
    cases.append((duplicate, [f"{duplicate}:4", "duplicates the bond on line 3"]))
    empty = tmp_path / "empty.csv"
    empty.write_text("# nothing\n\n")
    cases.append((empty, [str(empty), "no particles"]))
    garbage = tmp_path / "garbage.csv"
    garbage.write_bytes(os.urandom(10 * 1024 * 1024))
    cases.append((garbage, [f"{garbage}:", "not UTF-8"]))
    return cases


def test_bad_structure_files_fail_at_initialization_naming_file_and_line(fmu_path, tmp_path):
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        for path, texts in bad_structure_files(tmp_path):
            s.set(structure=str(path))
            s.expect_failure(s.fmu.exitInitializationMode, ERROR, *texts)
        # Still in initialization mode, and a good structure works.
        s.set(structure="doublet")
        s.fmu.exitInitializationMode()
        good_step_works(s)
    finally:
        s.close()


def test_printable_garbage_and_a_huge_line(fmu_path, tmp_path):
    printable = tmp_path / "printable.csv"
    rng = __import__("random").Random(4)
    printable.write_text(
        "".join(rng.choice("0123456789.,e-+ \n#bondxyz") for _ in range(10 * 1024 * 1024))
    )
    long_line = tmp_path / "long_line.csv"
    long_line.write_text("0," * 3_000_000 + "0\n")
    s = LoggedSlave(fmu_path)
    try:
        s.fmu.enterInitializationMode()
        for path, text in [(printable, f"{printable}:"), (long_line, f"{long_line}:1")]:
            s.set(structure=str(path))
            s.expect_failure(s.fmu.exitInitializationMode, ERROR, text)
    finally:
        s.close()


def test_many_coincident_particles_are_refused_without_exhausting_memory(fmu_path, tmp_path):
    """Run in a child process with 2 GB of address space, so that an abort on exhausted
    memory fails this test instead of killing the test run."""
    same = tmp_path / "same.csv"
    same.write_text("0,0,0\n" * (10 * 1024 * 1024 // 6))
    script = textwrap.dedent(
        f"""
        import resource, sys
        sys.path.insert(0, {str(REPO_ROOT / 'tests' / 'python')!r})
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
        from robustness_helpers import LoggedSlave
        s = LoggedSlave({str(fmu_path)!r})
        s.fmu.enterInitializationMode()
        s.set(structure={str(same)!r})
        try:
            s.fmu.exitInitializationMode()
        except Exception:
            print("REFUSED", s.messages[-1][2][:300])
        """
    )
    r = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "REFUSED" in r.stdout and "overlap" in r.stdout, (
        r.returncode,
        r.stdout[-500:],
        r.stderr[-500:],
    )


# ---------------------------------------------------------------------------------------
# 3. A sudden jump of the platen
# ---------------------------------------------------------------------------------------


def test_sudden_jump_is_refused_and_a_slower_command_passes(fmu_path):
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(structure="cubic_tetrahedral")
        s.ramp(5, speed=2e-3)
        before = s.snapshot()
        t = s.last_successful_time()
        # 1 mm in 1 ms is 1 m/s, above max_platen_speed = 0.5 m/s: fmi2Error (not
        # fmi2Discard, which hosts retry with shorter steps forever), no change.
        jump = 1e-5 + 1e-3
        s.fmu.setReal([s.vr(INPUT)], [jump])
        s.expect_failure(
            lambda: s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H),
            ERROR,
            "platen_displacement",
            "max_platen_speed",
        )
        assert s.messages[-1][1] == "logStatusError"
        assert s.snapshot() == before
        assert s.last_successful_time() == t
        # The retry: the same target over a longer step (0.4 m/s) passes.
        s.fmu.setReal([s.vr(INPUT)], [jump])
        s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=2.5e-3)
        assert s.get("applied_displacement") == pytest.approx(jump, rel=1e-12)
        s.assert_finite()
        assert s.get("reaction_force") > 0.0
        # And the run goes on.
        s.time = t + 2.5e-3
        for _ in range(3):
            s.step(H, jump)  # hold
            s.assert_finite()
        # Input derivatives that fast are refused too (they stay set: a refused step
        # changes nothing), and slower ones pass.
        u = s.get("applied_displacement")
        s.fmu.setReal([s.vr(INPUT)], [u])
        s.fmu.setRealInputDerivatives([s.vr(INPUT)], [1], [2.0])
        s.expect_failure(
            lambda: s.fmu.doStep(currentCommunicationPoint=s.time, communicationStepSize=H),
            ERROR,
            "max_platen_speed",
        )
        s.fmu.setRealInputDerivatives([s.vr(INPUT)], [1], [2e-3])
        s.fmu.doStep(currentCommunicationPoint=s.time, communicationStepSize=H)
        assert s.get("applied_displacement") == pytest.approx(u + 2e-6, rel=1e-9)
        s.assert_finite()
    finally:
        s.close()


def test_a_jump_below_the_limit_stays_finite(fmu_path):
    """The fastest accepted command (just below max_platen_speed) does not make the
    assembly explode: forces and kinetic energy stay finite at every step."""
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(structure="spherical_random")
        for k in range(1, 6):
            s.step(H, 0.49 * H * k)
            s.assert_finite()
    finally:
        s.close()
