"""Open a fem-drum fields.xdmf in ParaView (run with pvbatch) and report what it sees.

    pvbatch paraview_client.py FIELDS.xdmf REPORT.json [FRAME.png]

The report holds the reader ParaView chose, the point arrays, the time steps and, per
time step, the number of points and cells and the range of every array.  With FRAME.png
the last time step is rendered in the Fig. 4 style (ψ > 0 black, ψ < 0 white) on a red
background, so that the image can be checked against the field.
"""

import json
import sys

from paraview import simple

path, report_path = sys.argv[1], sys.argv[2]
frame = sys.argv[3] if len(sys.argv) > 3 else None

reader = simple.OpenDataFile(path)
if reader is None:
    sys.exit(f"ParaView found no reader for {path}")
times = [float(t) for t in reader.TimestepValues]
reader.UpdatePipeline(times[0])
report = {
    "reader": reader.GetXMLName(),
    "point_arrays": sorted(a.GetName() for a in reader.PointData),
    "cell_arrays": sorted(a.GetName() for a in reader.CellData),
    "times": times,
    "steps": [],
}
for t in times:
    reader.UpdatePipeline(t)
    info = reader.GetDataInformation()
    report["steps"].append(
        {
            "time": t,
            "points": info.GetNumberOfPoints(),
            "cells": info.GetNumberOfCells(),
            "bounds": list(info.GetBounds()),
            "ranges": {a.GetName(): list(a.GetRange()) for a in reader.PointData},
        }
    )

if frame:
    view = simple.CreateView("RenderView")
    view.OrientationAxesVisibility = 0
    view.UseColorPaletteForBackground = 0
    view.Background = [1.0, 0.0, 0.0]
    display = simple.Show(reader, view)
    view.ViewTime = times[-1]
    simple.ColorBy(display, ("POINTS", "psi"))
    lut = simple.GetColorTransferFunction("psi")
    lut.RGBPoints = [-1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    lut.Discretize = 1
    lut.NumberOfTableValues = 2  # ψ < 0 white, ψ > 0 black
    lut.AutomaticRescaleRangeMode = "Never"
    lut.RescaleTransferFunction(-1.0, 1.0)
    display.Interpolation = "Flat"
    display.Ambient, display.Diffuse = 1.0, 0.0
    display.MapScalars = 1
    # y (axial) across, x up, the whole drum in the picture with a red margin
    x0, x1, y0, y1 = report["steps"][-1]["bounds"][:4]
    width = 1600
    height = max(40, int(round(width * 1.2 * (x1 - x0) / (1.1 * (y1 - y0)))))
    view.InteractionMode = "2D"
    view.CameraParallelProjection = 1
    view.CameraFocalPoint = [0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0]
    # looking from −z with x up puts y to the right
    view.CameraPosition = [0.5 * (x0 + x1), 0.5 * (y0 + y1), -10.0 * (y1 - y0)]
    view.CameraViewUp = [1.0, 0.0, 0.0]
    view.CameraParallelScale = 0.6 * (x1 - x0)
    simple.SaveScreenshot(frame, view, ImageResolution=[width, height], TransparentBackground=0)
    report["frame"] = frame

with open(report_path, "w") as fh:
    json.dump(report, fh, indent=1)
