"""Relative path parameters through fmpy (issue 9, defect 6): relative to the current
working directory first, then to the FMU's resources/ folder; the resolved absolute path is
logged (logEvents, on with loggingOn), a name found in both places warns.

The user's structure here is a chain of 3 particles at the doublet's spacing (4.25 mm
between centres, 0.25 mm gap for 2 mm radii), so its bonds tell it apart from the shipped
doublet: 2 bonds for the chain, 1 for the doublet (SPEC.md: neighbours closer than the
bonding distance are bonded; the doublet has exactly one pair).
"""

from __future__ import annotations

import pytest

from robustness_helpers import LoggedSlave

CHAIN3 = "x,y,z,radius\n0,0,-4.25e-3,2e-3\n0,0,0,2e-3\n0,0,4.25e-3,2e-3\n"


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def run(fmu_path, **params):
    s = LoggedSlave(fmu_path, logging_on=True)
    s.initialize(**params)
    return s


def test_a_relative_file_in_the_working_directory_is_found(fmu_path, in_tmp):
    (in_tmp / "chain3.csv").write_text(CHAIN3)
    s = run(fmu_path, structure="chain3.csv")
    try:
        assert s.get("intact_bonds") == 2
        texts = [m[2] for m in s.messages]
        assert any(str(in_tmp / "chain3.csv") in t for t in texts), texts
    finally:
        s.close()


def test_the_users_doublet_csv_wins_over_the_shipped_one(fmu_path, in_tmp):
    (in_tmp / "doublet.csv").write_text(CHAIN3)
    s = run(fmu_path, structure="doublet.csv")
    try:
        assert s.get("intact_bonds") == 2, "the shipped resources/doublet.csv was used"
        warnings = [m[2] for m in s.messages if m[1] == "logStatusWarning"]
        assert any("both" in w and "doublet.csv" in w for w in warnings), s.messages
    finally:
        s.close()


def test_a_shipped_file_is_found_in_resources(fmu_path, in_tmp):
    s = run(fmu_path, structure="doublet.csv")
    try:
        assert s.get("intact_bonds") == 1
        texts = [m[2] for m in s.messages]
        assert any("resources" in t and "doublet.csv" in t for t in texts), texts
        assert not any(m[1] == "logStatusWarning" for m in s.messages), s.messages
    finally:
        s.close()


def test_a_relative_vtk_folder_is_made_in_the_working_directory(fmu_path, in_tmp):
    s = run(fmu_path, structure="doublet", vtk_output_dir="frames")
    try:
        assert (in_tmp / "frames" / "agglomerate.pvd").is_file()
        assert any(str(in_tmp / "frames") in m[2] for m in s.messages), s.messages
    finally:
        s.close()
