"""Renders the last VTK frame of a run off-screen into docs/figures/vtk_frame.png: the
spherical agglomerate (seed 1) compressed 1 mm at 2 mm/s through the FMU, particles as
translucent spheres, intact bonds as tubes coloured by the quadratic-mean bond stress (log
scale, blue low to red high), and the two platens. Run from the repository root:

    .venv/bin/python docs/figures/render_vtk_frame.py
"""

from __future__ import annotations

import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "python"))
from fmu_helpers import FMU_PATH, ramp_input  # noqa: E402

from vtkmodules.vtkFiltersCore import vtkGlyph3D, vtkTubeFilter  # noqa: E402
from vtkmodules.vtkFiltersSources import vtkSphereSource  # noqa: E402
from vtkmodules.vtkIOImage import vtkPNGWriter  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader  # noqa: E402
from vtkmodules.vtkCommonCore import vtkLookupTable  # noqa: E402
from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor  # noqa: E402
from vtkmodules.vtkRenderingCore import (  # noqa: E402
    vtkActor,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkWindowToImageFilter,
)
import vtkmodules.vtkRenderingOpenGL2  # noqa: E402,F401


def read(path):
    r = vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    r.Update()
    return r.GetOutput()


def main():
    out = Path(tempfile.mkdtemp())
    simulate_fmu(
        str(FMU_PATH),
        start_values={"structure": "spherical_random", "seed": 1, "vtk_output_dir": str(out), "vtk_interval": 0.5},
        input=ramp_input(1e-3, speed_m_per_s=2e-3),
        stop_time=0.5,
        output_interval=1e-3,
        output=["applied_displacement"],
    )
    frames = [d for d in ET.parse(out / "agglomerate.pvd").getroot().iter("DataSet")]
    last = {d.get("part"): d.get("file") for d in frames if float(d.get("timestep")) == max(float(f.get("timestep")) for f in frames)}
    agg, plat = read(out / last["0"]), read(out / last["1"])

    ren = vtkRenderer()
    ren.SetBackground(1, 1, 1)
    sphere = vtkSphereSource()
    sphere.SetRadius(2e-3)
    sphere.SetThetaResolution(16)
    sphere.SetPhiResolution(12)
    glyph = vtkGlyph3D()
    glyph.SetInputData(agg)
    glyph.SetSourceConnection(sphere.GetOutputPort())
    glyph.SetScaleModeToDataScalingOff()
    m = vtkPolyDataMapper()
    m.SetInputConnection(glyph.GetOutputPort())
    m.ScalarVisibilityOff()
    a = vtkActor()
    a.SetMapper(m)
    a.GetProperty().SetColor(0.8, 0.8, 0.85)
    a.GetProperty().SetOpacity(0.35)
    ren.AddActor(a)

    agg.GetCellData().SetActiveScalars("quadratic_mean_stress_pa")
    tubes = vtkTubeFilter()
    tubes.SetInputData(agg)
    tubes.SetRadius(0.5e-3)
    tubes.SetNumberOfSides(10)
    tm = vtkPolyDataMapper()
    tm.SetInputConnection(tubes.GetOutputPort())
    tm.SetScalarModeToUseCellData()
    qm = agg.GetCellData().GetArray("quadratic_mean_stress_pa").GetRange()
    lut = vtkLookupTable()
    lut.SetHueRange(0.667, 0.0)  # blue (low) to red (high)
    lut.SetScaleToLog10()
    lut.Build()
    tm.SetLookupTable(lut)
    tm.SetScalarRange(max(qm[0], 1e3), qm[1])
    ta = vtkActor()
    ta.SetMapper(tm)
    ren.AddActor(ta)
    bar = vtkScalarBarActor()
    bar.SetLookupTable(lut)
    bar.SetTitle("quadratic-mean bond stress (Pa)")
    bar.GetTitleTextProperty().SetColor(0, 0, 0)
    bar.GetLabelTextProperty().SetColor(0, 0, 0)
    bar.SetNumberOfLabels(4)
    bar.SetLabelFormat("%.0e")
    ren.AddViewProp(bar)

    pm = vtkPolyDataMapper()
    pm.SetInputData(plat)
    pm.ScalarVisibilityOff()
    pa = vtkActor()
    pa.SetMapper(pm)
    pa.GetProperty().SetColor(0.6, 0.6, 0.6)
    pa.GetProperty().SetOpacity(0.4)
    ren.AddActor(pa)

    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(900, 700)
    win.AddRenderer(ren)
    cam = ren.GetActiveCamera()
    cam.SetPosition(0.08, -0.1, 0.03)
    cam.SetFocalPoint(0, 0, 0)
    cam.SetViewUp(0, 0, 1)
    ren.ResetCamera()
    win.Render()
    grab = vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    w = vtkPNGWriter()
    target = ROOT / "docs" / "figures" / "vtk_frame.png"
    w.SetFileName(str(target))
    w.SetInputConnection(grab.GetOutputPort())
    w.Write()
    print(f"wrote {target}: bonds coloured {qm[0]:.3g} .. {qm[1]:.3g} Pa (log scale, blue to red)")


if __name__ == "__main__":
    main()
