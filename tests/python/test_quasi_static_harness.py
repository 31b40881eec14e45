"""The harness takes `--set solver=quasi_static` (issue 11, item 5): its run gives the same
outputs as fmpy driving the .fmu with the same schedule in quasi_static mode, every step at
rest on the command; a bad solver name stops it with the FMU's message naming the allowed
values."""

import numpy as np

from fmu_helpers import output_variables, read_harness_csv, run_schedule
from test_harness import harness, run_harness  # noqa: F401 (the fixture)


def test_harness_runs_quasi_static_like_fmpy(harness, fmu_path, model_description, tmp_path):  # noqa: F811
    csv_path = tmp_path / "qs.csv"
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "cubic_tetrahedral"),
        *("--final-displacement", "2e-4"),
        *("--set", "solver=quasi_static"),
        *("--csv", str(csv_path)),
        "--quiet",
    )
    assert run.returncode == 0, run.stderr
    columns, _ = read_harness_csv(csv_path)
    t, u = columns["time"], columns["platen_displacement"]
    assert len(t) == 101
    # At rest on the command at every communication point.
    assert np.all(columns["kinetic_energy"] == 0.0)
    np.testing.assert_array_equal(columns["applied_displacement"][1:], u[1:])
    assert columns["reaction_force"][-1] > 10.0  # about 11.3 N at 0.2 mm
    slave = run_schedule(fmu_path, {"structure": "cubic_tetrahedral", "solver": "quasi_static"}, t, u)
    for v in output_variables(model_description):
        # Same library, same calls, same inputs: the bits should agree; 1e-12 allowed.
        np.testing.assert_allclose(
            slave[v.name], columns[v.name], rtol=1e-12, atol=0, err_msg=v.name
        )


def test_harness_refuses_a_bad_solver_name(harness, fmu_path, tmp_path):  # noqa: F811
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "doublet"),
        *("--set", "solver=implicit"),
        *("--csv", str(tmp_path / "bad.csv")),
        "--quiet",
    )
    assert run.returncode != 0
    assert "[FMU" in run.stderr, run.stderr
    assert '"implicit"' in run.stderr and "`quasi_static`" in run.stderr, run.stderr
    assert not (tmp_path / "bad.csv").exists()
