"""The Rust harness (tools/src/bin/harness.rs, importing the .fmu through the `fmi` crate) and fmpy
give the same outputs for the same input schedule; a failed harness run keeps the previous
CSV, and its errors are one line with a hint."""

import shutil
import subprocess

import numpy as np
import pytest

from fmu_helpers import (
    HARNESS_BIN,
    INPUT,
    REPO_ROOT,
    SPEED_M_PER_S,
    STEP_S,
    output_variables,
    read_harness_csv,
    run_schedule,
)


@pytest.fixture(scope="module")
def harness():
    """The release harness binary, brought up to date with cargo where cargo is available."""
    if shutil.which("cargo"):
        command = ["cargo", "build", "--release", "--quiet", "-p", "agglomerate_tools"]
        build = subprocess.run(
            [*command, "--bin", "harness"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
        )
        if build.returncode != 0:
            pytest.fail(f"{' '.join(command)} --bin harness failed:\n{build.stderr}")
    if not HARNESS_BIN.is_file():
        pytest.fail(f"{HARNESS_BIN} is missing: run `{' '.join(command)} --bin harness`")
    return HARNESS_BIN


def run_harness(harness, fmu_path, *args):
    return subprocess.run(
        [str(harness), "--fmu", str(fmu_path), *args],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    "structure, final_m",
    [("doublet", 0.25e-3), ("cubic_tetrahedral", 0.2e-3)],
)
def test_harness_and_fmpy_give_the_same_outputs(
    harness, fmu_path, model_description, tmp_path, structure, final_m
):
    csv_path = tmp_path / f"{structure}.csv"
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", structure),
        *("--final-displacement", repr(final_m)),
        *("--csv", str(csv_path)),
        "--quiet",
    )
    assert run.returncode == 0, run.stderr
    columns, units = read_harness_csv(csv_path)

    # The harness schedule: u = speed * t set before each step for the END of the step.
    t, u = columns["time"], columns["platen_displacement"]
    n = round(final_m / SPEED_M_PER_S / STEP_S)
    assert len(t) == n + 1
    assert t[-1] == pytest.approx(final_m / SPEED_M_PER_S, rel=1e-15)
    np.testing.assert_allclose(u[1:-1], SPEED_M_PER_S * t[1:-1], rtol=1e-15)
    assert u[-1] == final_m
    assert units["time"] == "s" and units["platen_displacement"] == "m"
    assert units["reaction_force"] == "N" and units["peak_bond_stress"] == "Pa"

    outputs = output_variables(model_description)
    assert [v.name for v in outputs] == [c for c in columns if c not in ("time", INPUT)]
    slave = run_schedule(fmu_path, {"structure": structure}, t, u)
    np.testing.assert_array_equal(slave["time"], t)
    not_bitwise = [v.name for v in outputs if not np.array_equal(slave[v.name], columns[v.name])]
    print(f"\n{structure}: outputs not bitwise equal: {not_bitwise or 'none'}")
    for v in outputs:
        if v.type == "Integer":
            np.testing.assert_array_equal(slave[v.name], columns[v.name], err_msg=v.name)
        else:
            # Same library, same calls, same inputs: the bits should agree; 1e-12 allowed.
            np.testing.assert_allclose(
                slave[v.name], columns[v.name], rtol=1e-12, atol=0, err_msg=v.name
            )
    # The platen reaches each set value at the end of its step (FMI.md).
    np.testing.assert_allclose(slave["applied_displacement"], u, rtol=0, atol=1e-15)


def test_harness_prints_the_table_and_the_csv_path(harness, fmu_path, tmp_path):
    csv_path = tmp_path / "doublet.csv"
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "doublet"),
        *("--final-displacement", "2e-4"),
        *("--csv", str(csv_path)),
    )
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert "reaction_force [N]" in lines[0] and "intact_bonds" in lines[0]
    rows = [line.split() for line in lines[1:12]]
    assert len(rows) == 11
    assert float(rows[0][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(0.2)
    assert f"CSV: {csv_path}" in run.stdout
    assert "wall time" in run.stdout
    assert "100 %" in run.stderr  # progress


def test_harness_reports_an_fmu_error_with_the_fmus_message(harness, fmu_path, tmp_path):
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "doublet"),
        *("--set", "bond_youngs_modulus=-1"),
        *("--csv", str(tmp_path / "bad.csv")),
        "--quiet",
    )
    assert run.returncode != 0
    assert "[FMU" in run.stderr, run.stderr  # the FMU's own log message
    assert "bond_youngs_modulus" in run.stderr, run.stderr


def test_harness_refuses_an_unknown_parameter(harness, fmu_path, tmp_path):
    run = run_harness(harness, fmu_path, "--set", "no_such_parameter=1", "--quiet")
    assert run.returncode != 0
    assert "no variable `no_such_parameter`" in run.stderr


def files_in(folder):
    return sorted(p.name for p in folder.iterdir())


DOUBLET_RUN = ("--structure", "doublet", "--final-displacement", "2e-5", "--quiet")


def test_a_failed_run_keeps_the_previous_csv_and_leaves_no_file(harness, fmu_path, tmp_path):
    csv_path = tmp_path / "doublet.csv"
    good = run_harness(harness, fmu_path, *DOUBLET_RUN, "--csv", str(csv_path))
    assert good.returncode == 0, good.stderr
    before = csv_path.read_bytes()
    # A header and 11 rows (0 to 2e-5 m at 2 mm/s in 1 ms steps): a real result.
    assert len(before.splitlines()) == 12

    # Refused by the FMU in initialization (negative modulus): after the CSV was opened.
    bad = run_harness(
        harness,
        fmu_path,
        *DOUBLET_RUN,
        *("--set", "bond_youngs_modulus=-5"),
        *("--csv", str(csv_path)),
    )
    assert bad.returncode != 0
    assert csv_path.read_bytes() == before
    assert files_in(tmp_path) == ["doublet.csv"]

    # A misspelled structure file: no CSV of that name, nothing else either.
    other = tmp_path / "missing.csv"
    bad = run_harness(
        harness,
        fmu_path,
        *DOUBLET_RUN,
        *("--structure", "no_such_file.csv"),
        *("--csv", str(other)),
    )
    assert bad.returncode != 0
    assert files_in(tmp_path) == ["doublet.csv"]


def test_a_good_run_replaces_the_csv(harness, fmu_path, tmp_path):
    csv_path = tmp_path / "doublet.csv"
    csv_path.write_text("old contents\n")
    run = run_harness(harness, fmu_path, *DOUBLET_RUN, "--csv", str(csv_path))
    assert run.returncode == 0, run.stderr
    assert csv_path.read_text().startswith("time [s],platen_displacement [m],")
    assert files_in(tmp_path) == ["doublet.csv"]


def error_lines(run):
    """stderr without the FMU's own log lines ("[FMU ...")."""
    return [line for line in run.stderr.splitlines() if not line.startswith("[FMU")]


def test_errors_are_one_line_and_a_hint(harness, fmu_path):
    run = run_harness(harness, fmu_path, "--bogus")
    assert run.returncode == 2
    assert error_lines(run) == [
        "harness: error: unknown argument `--bogus`",
        "hint: `harness --help` lists the options",
    ]
    assert "Usage" not in run.stderr
    run = run_harness(harness, fmu_path, "--speed", "0")
    assert run.returncode == 2
    lines = error_lines(run)
    assert len(lines) == 2 and "--speed" in lines[0] and lines[1].startswith("hint: "), lines


@pytest.mark.parametrize(
    "typed, nearest",
    [
        # one letter missing, one swapped case, a prefix missing
        ("bond_young_modulus", ["bond_youngs_modulus"]),
        ("Particle_Radius", ["particle_radius"]),
        ("youngs_modulus", ["bond_youngs_modulus", "particle_youngs_modulus"]),
    ],
)
def test_an_unknown_set_name_gets_the_nearest_names(harness, fmu_path, typed, nearest):
    run = run_harness(harness, fmu_path, "--set", f"{typed}=1", "--quiet")
    assert run.returncode == 1
    lines = error_lines(run)
    assert lines[0] == f"harness: error: the FMU has no variable `{typed}`"
    quoted = " or ".join(f"`{n}`" for n in nearest)
    assert lines[1:] == [f"hint: did you mean {quoted}?"]


def test_the_vtk_folder_is_printed(harness, fmu_path, tmp_path):
    vtk = tmp_path / "vtk"
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "doublet", "--final-displacement", "2e-5"),
        *("--csv", str(tmp_path / "doublet.csv")),
        *("--set", f"vtk_output_dir={vtk}"),
    )
    assert run.returncode == 0, run.stderr
    assert f"VTK: {vtk}" in run.stdout.splitlines()
    assert (vtk / "agglomerate.pvd").is_file()
    # Without the parameter there is no such line.
    run = run_harness(
        harness,
        fmu_path,
        *("--structure", "doublet", "--final-displacement", "2e-5"),
        *("--csv", str(tmp_path / "doublet.csv")),
    )
    assert run.returncode == 0, run.stderr
    assert not [line for line in run.stdout.splitlines() if line.startswith("VTK")]
