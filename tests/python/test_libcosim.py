"""A second, independent FMI host: the Open Simulation Platform's libcosim (C++, through
libcosimpy) runs the cube ramp and agrees with fmpy.

libcosim imports the .fmu with its own FMI 2.0 loader, unpacks it itself, counts time in
integer nanoseconds and passes the step sizes it computes from them; it sets the input through
an override manipulator at the start of each step and reads the outputs through an observer.
"""

import numpy as np
import pytest

from fmu_helpers import INPUT, SPEED_M_PER_S, STEP_S, output_variables, run_schedule, variable

libcosimpy = pytest.importorskip("libcosimpy", reason="libcosimpy is in requirements.txt")
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

NS_PER_S = 1_000_000_000
# The cube to 0.2 mm at 2 mm/s: 100 communication steps of 1 ms (about 44,000 DEM steps, a
# few seconds of run time), well past first contact.
FINAL_M = 0.2e-3
STRUCTURE = "cubic_tetrahedral"
# fmpy and libcosim pass step sizes that differ in their last bits (libcosim: integer
# nanoseconds converted to seconds), and the DEM integrator amplifies such differences: hosts
# agreed to about 2e-6 relative over the full 1 mm run (README "Hosts"); on this run the
# largest relative difference seen was 1e-8. 1e-5 still fails on any difference of schedule
# (an input one step early or late moves the force by several per cent at 1 ms of 50 ms).
RTOL = 1e-5


def run_libcosim(fmu_path, md, times_s, inputs_m):
    """Runs the FMU in a libcosim execution with fixed step STEP_S; before the step that ends
    at times_s[k] the input is inputs_m[k] (the harness convention). Returns {name: array}
    of the outputs at the communication points times_s[1:] (libcosim's observer has no sample
    before the first step)."""
    # libcosim logs every FMI call at debug level by default; its warnings and errors stay.
    log_output_level(CosimLogLevel.WARNING)
    step_ns = round(STEP_S * NS_PER_S)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    slave = CosimLocalSlave(fmu_path=str(fmu_path), instance_name="cube")
    index = execution.add_local_slave(slave)
    assert index >= 0, "libcosim could not load the FMU"
    structure_vr = variable(md, "structure").valueReference
    assert execution.string_initial_value(index, structure_vr, STRUCTURE)

    input_vr = variable(md, INPUT).valueReference
    manipulator = CosimManipulator.create_override()
    assert execution.add_manipulator(manipulator=manipulator)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer=observer)

    outputs = output_variables(md)
    reals = [v for v in outputs if v.type == "Real"]
    ints = [v for v in outputs if v.type == "Integer"]

    rows = []

    def record():
        real_values = observer.last_real_values(index, [v.valueReference for v in reals])
        int_values = observer.last_integer_values(index, [v.valueReference for v in ints])
        values = dict(zip((v.name for v in reals), real_values))
        values.update(zip((v.name for v in ints), int_values))
        rows.append(values)

    # The first call of step() initializes the slave (the input at its start value, 0) and
    # then runs the step from t_0 to t_1, with the override already in place.
    for k in range(1, len(times_s)):
        assert manipulator.slave_real_values(index, [input_vr], [float(inputs_m[k])])
        assert execution.step(), f"libcosim failed at the step to t = {times_s[k]} s"
        record()
        status = execution.status()
        assert status.current_time == round(times_s[k] * NS_PER_S), status
    return {v.name: np.array([r[v.name] for r in rows]) for v in outputs}


def test_libcosim_and_fmpy_agree_on_the_cube_ramp(fmu_path, model_description):
    n = round(FINAL_M / SPEED_M_PER_S / STEP_S)
    times = np.arange(n + 1) * STEP_S
    inputs = SPEED_M_PER_S * times
    inputs[-1] = FINAL_M

    cosim = run_libcosim(fmu_path, model_description, times, inputs)
    fmpy_run = run_schedule(fmu_path, {"structure": STRUCTURE}, times, inputs)

    # The platen follows the commanded ramp in both hosts.
    np.testing.assert_allclose(cosim["applied_displacement"], inputs[1:], rtol=0, atol=1e-12)
    force = fmpy_run["reaction_force"][1:]
    # The run loads the cube, so that the comparison is not one of two zeros (about 11 N at
    # 0.2 mm; any loaded state carries more than 1 N).
    assert force[-1] > 1.0, force[-1]
    for v in output_variables(model_description):
        expected = fmpy_run[v.name][1:]
        if v.type == "Integer":
            np.testing.assert_array_equal(cosim[v.name], expected, err_msg=v.name)
        else:
            # atol: quantities that are zero before contact (forces, stresses) differ by
            # round-off around zero; 1e-9 of their scale at 0.2 mm.
            scale = float(np.max(np.abs(expected))) or 1.0
            np.testing.assert_allclose(
                cosim[v.name], expected, rtol=RTOL, atol=1e-9 * scale, err_msg=v.name
            )
