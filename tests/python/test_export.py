"""The bond statistics outputs and the file exports of the built .fmu as a user drives them
(issue 5, items 1 and 2): fmpy's simulate_fmu with vtk_output_dir, vtk_interval and
bond_csv_displacements set. Checks the ParaView series (the .pvd index and .vtp frames parse,
one point per particle and one line cell per bond), the per-bond table written when the
platen reaches the requested displacement, and that the total stresses and the mean strain
outputs are the sums / mean over the intact bonds of that table."""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_helpers import ramp_input

NEW_OUTPUTS = [
    "total_compressive_bond_stress",
    "total_tensile_bond_stress",
    "total_shear_bond_stress",
    "mean_bond_strain",
    "fragments",
    "largest_fragment_mass_fraction",
]
# Issue 12: the strain over the printed gap and the quadratic-mean stress of Figure 18.
GAP_OUTPUTS = ["max_bond_strain", "max_bond_gap_strain", "mean_bond_gap_strain"]


@pytest.fixture(scope="module")
def run(fmu_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("vtk")
    result = simulate_fmu(
        str(fmu_path),
        start_values={
            "structure": "cubic_tetrahedral",
            "vtk_output_dir": str(out),
            "vtk_interval": 0.01,
            "bond_csv_displacements": "5e-5,1e-4,1",
        },
        input=ramp_input(0.1e-3, speed_m_per_s=2e-3),
        stop_time=0.06,  # the ramp ends at 50 ms; fmpy's input lags one step
        output_interval=1e-3,
        output=[
            "applied_displacement",
            "reaction_force",
            "intact_bonds",
            *NEW_OUTPUTS,
            *GAP_OUTPUTS,
            "max_quadratic_mean_bond_stress",
            "peak_bond_stress",
        ],
    )
    return result, out


def test_new_outputs_are_reported(run):
    result, _ = run
    for name in NEW_OUTPUTS:
        assert name in result.dtype.names
    assert np.all(result["fragments"] == 1)
    assert np.all(result["largest_fragment_mass_fraction"] == 1.0)
    assert result["total_compressive_bond_stress"][-1] > result["total_compressive_bond_stress"][1]
    assert np.all(np.isfinite(result["mean_bond_strain"]))


def test_gap_strain_outputs_are_the_lb_strains_times_lb_over_l(run):
    """Every bond of the cube has L_b = 4.25 mm and l = 4.25 - 2 - 2 = 0.25 mm (SPEC.md), so
    the gap strain is the eq. 12 strain times L_b / l = 17, bond by bond, hence for the max
    and the mean alike (rtol 1e-9: the lattice's bond lengths carry round-off)."""
    result, _ = run
    k = slice(1, None)  # the first row is before any displacement (all strains 0)
    assert np.all(result["max_bond_strain"][k] > 0)
    np.testing.assert_allclose(
        result["max_bond_gap_strain"][k], 17.0 * result["max_bond_strain"][k], rtol=1e-9
    )
    np.testing.assert_allclose(
        result["mean_bond_gap_strain"][k], 17.0 * result["mean_bond_strain"][k], rtol=1e-9
    )
    # Per bond sqrt((C^2 + T^2 + tau^2) / 3) lies between max(|C|, |T|, tau) / sqrt(3) and
    # that max, so its maximum over bonds lies between peak_bond_stress / sqrt(3) and it.
    qm, peak = result["max_quadratic_mean_bond_stress"][k], result["peak_bond_stress"][k]
    assert np.all(qm >= peak / np.sqrt(3.0) * (1 - 1e-12))
    assert np.all(qm <= peak * (1 + 1e-12))


def read_vtp(path):
    """A .vtp frame through VTK's own XML reader (the one ParaView uses)."""
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0, path
    return reader.GetOutput()


def test_paraview_series(run):
    from vtkmodules.util.numpy_support import vtk_to_numpy

    result, out = run
    bonds = int(result["intact_bonds"][0])
    pvd = ET.parse(out / "agglomerate.pvd").getroot()
    frames = [d for d in pvd.iter("DataSet") if d.get("part") == "0"]
    assert {d.get("name") for d in pvd.iter("DataSet")} == {"agglomerate", "platens", "contacts"}
    times = [float(d.get("timestep")) for d in frames]
    # Frame 0 at initialization, then whenever 10 ms have passed: 0, 10, ..., 60 ms.
    assert times == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06], abs=1e-12)
    for d in frames:
        poly = read_vtp(out / d.get("file"))
        assert poly.GetNumberOfPoints() == 91
        assert poly.GetNumberOfLines() == bonds
        points = {poly.GetPointData().GetArrayName(k) for k in range(poly.GetPointData().GetNumberOfArrays())}
        cells = {poly.GetCellData().GetArrayName(k) for k in range(poly.GetCellData().GetNumberOfArrays())}
        assert {"particle_id", "fragment_id", "radius_m", "displacement_m", "velocity_m_s"} <= points
        assert {
            "bond_id",
            "compressive_stress_pa",
            "tensile_stress_pa",
            "shear_stress_pa",
            "quadratic_mean_stress_pa",
            "bond_strain",
            "gap_strain",
            "bond_radius_m",
            "intact",
        } <= cells
        radius = vtk_to_numpy(poly.GetPointData().GetArray("radius_m"))
        np.testing.assert_array_equal(radius, 2e-3)
    platens = [d for d in pvd.iter("DataSet") if d.get("part") == "1"]
    assert len(platens) == len(frames)
    # The platens keep their size: the same x-y corners in the first and the last frame.
    first, last = (read_vtp(out / platens[k].get("file")) for k in (0, -1))
    xy = lambda p: vtk_to_numpy(p.GetPoints().GetData())[:, :2]  # noqa: E731
    np.testing.assert_array_equal(xy(first), xy(last))
    # The contact network of the last frame: the cube rests on both platens (11 particles
    # each, kinds 1 and 2), no particle-particle contact below 1 mm (kind 0); the normal
    # forces on the top platen add up to the reaction force output (rtol 1e-5: the export
    # re-evaluates the dashpots with the end-of-step velocities, the reaction used those of
    # the force evaluation within the step; 1.3e-6 seen).
    contacts = [d for d in pvd.iter("DataSet") if d.get("part") == "2"]
    assert len(contacts) == len(frames)
    net = read_vtp(out / contacts[-1].get("file"))
    kind = vtk_to_numpy(net.GetCellData().GetArray("kind"))
    normal = vtk_to_numpy(net.GetCellData().GetArray("normal_force_n"))
    assert (kind == 1).sum() == 11 and (kind == 2).sum() == 11 and (kind == 0).sum() == 0
    assert normal[kind == 2].sum() == pytest.approx(result["reaction_force"][-1], rel=1e-5)
    # The last frame's quadratic-mean stresses: their max is the FMU output at that time.
    poly = read_vtp(out / frames[-1].get("file"))
    qm = vtk_to_numpy(poly.GetCellData().GetArray("quadratic_mean_stress_pa"))
    assert qm.max() == pytest.approx(result["max_quadratic_mean_bond_stress"][-1], rel=1e-12)


@pytest.mark.parametrize("value", ["5e-5", "1e-4"])
def test_bond_table_matches_the_outputs(run, value):
    result, out = run
    with open(out / f"bonds_u{value}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == int(result["intact_bonds"][0])
    # The row of the first communication point at which the platen has reached the value.
    k = int(np.argmax(result["applied_displacement"] >= float(value) * (1 - 1e-9)))
    assert result["applied_displacement"][k] >= float(value) * (1 - 1e-9)
    intact = [r for r in rows if r["intact"] == "1"]
    for output, column in [
        ("total_compressive_bond_stress", "compressive_stress_pa"),
        ("total_tensile_bond_stress", "tensile_stress_pa"),
        ("total_shear_bond_stress", "shear_stress_pa"),
    ]:
        total = sum(float(r[column]) for r in intact)
        assert result[output][k] == pytest.approx(total, rel=1e-12), output
    mean = sum(float(r["bond_strain"]) for r in intact) / len(intact)
    assert result["mean_bond_strain"][k] == pytest.approx(mean, rel=1e-12)


def test_unreached_displacement_writes_no_table(run):
    _, out = run
    assert not (out / "bonds_u1.csv").exists()
    tables = sorted(p.name for p in out.glob("bonds_u*.csv"))
    assert tables == ["bonds_u1e-4.csv", "bonds_u5e-5.csv"]
