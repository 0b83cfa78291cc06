"""A picture of one frame of a run in ParaView (pvbatch, not the project's Python): the last snapshot of a run's
XDMF sidecar read with Xdmf3ReaderT, the liquid as points coloured by speed, the beads by body, the wall at opacity
0.25, seen along -y. docs/outputs.md shows one.

    pvbatch tools/paraview_frame.py out/ep_ys100.xdmf frame.png 0.0025      # the run's dx [m] sizes the points

(On a machine without a display: xvfb-run -a pvbatch ...)
"""

import sys

import paraview.simple as pv


def main(path: str, png: str, dx: float) -> None:
    r = pv.Xdmf3ReaderT(FileName=[path])
    r.UpdatePipelineInformation()
    times = list(r.TimestepValues)
    k, t = len(times) - 1, times[-1]
    view = pv.CreateView("RenderView")
    view.ViewSize = [1400, 900]
    view.Background = [1, 1, 1]
    if hasattr(view, "UseColorPaletteForBackground"):
        view.UseColorPaletteForBackground = 0
    view.ViewTime = t
    blocks = {}
    for name in ("liquid", "beads", "wall"):  # Xdmf3ReaderT names the grids of step k "<name>[k]" (k > 0)
        blocks[name] = pv.ExtractBlock(Input=r, Selectors=[f"/Root/{name}{k}" if k else f"/Root/{name}"])
    wall = pv.Show(blocks["wall"], view)
    wall.Representation = "Surface"
    wall.ColorArrayName = ["POINTS", ""]
    wall.AmbientColor = wall.DiffuseColor = [0.75, 0.6, 0.55]
    wall.Opacity = 0.25
    for name, array, preset, radius, title, corner in (
            ("liquid", "velocity [m/s]", "Viridis (matplotlib)", 0.3, "liquid speed [m/s]", "Lower Right Corner"),
            ("beads", "body", "Rainbow Uniform", 0.5, "bead (body)", "Upper Right Corner")):
        rep = pv.Show(blocks[name], view)
        rep.SetRepresentationType("Point Gaussian")
        rep.GaussianRadius = radius * dx
        if name == "liquid":
            rep.Opacity = 0.35
            pv.ColorBy(rep, ("POINTS", array, "Magnitude"))
        else:
            pv.ColorBy(rep, ("POINTS", array))
        lut = pv.GetColorTransferFunction(array)
        lut.ApplyPreset(preset, True)
        rep.SetScalarBarVisibility(view, True)
        bar = pv.GetScalarBar(lut, view)
        bar.Title, bar.ComponentTitle, bar.WindowLocation = title, "", corner
        bar.TitleColor = bar.LabelColor = [0, 0, 0]
    pv.Render(view)
    cam = view.GetActiveCamera()
    cam.SetFocalPoint(0.0, 0.0, 0.0)
    cam.SetPosition(0.0, -1.0, 0.0)
    cam.SetViewUp(0.0, 0.0, 1.0)
    view.ResetCamera()
    label = pv.Show(pv.Text(Text=f"t = {t:.3f} s: liquid (speed), beads (by body), wall (opacity 0.25); Xdmf3ReaderT"),
                 view)
    label.Color = [0, 0, 0]
    label.FontSize = 14
    label.WindowLocation = "Upper Left Corner"
    pv.SaveScreenshot(png, view, ImageResolution=[1400, 900])
    print(f"{png}: t = {t:.6g} s")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]))
