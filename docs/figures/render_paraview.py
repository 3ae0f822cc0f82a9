"""Render a run's last frame with ParaView: the z = 0 section coloured by Q_zz, the fiber (and
tracers) drawn as lines and points in the same coordinates. Reproduces
docs/figures/paraview_quickstart.png (pvpython needs a display: xvfb-run provides one):

    activefiber run quickstart --overwrite
    xvfb-run -a pvpython docs/figures/render_paraview.py quickstart.xdmf docs/figures/paraview_quickstart.png
"""

import sys

from paraview.simple import (ColorBy, GetActiveViewOrCreate, GetAnimationScene, GetColorTransferFunction,
                             GetScalarBar, Render, SaveScreenshot, Show, XDMFReader)

source = XDMFReader(FileNames=[sys.argv[1]])
scene = GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = source.TimestepValues[-1]
view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [900, 800]
view.Background = [1, 1, 1]
view.UseColorPaletteForBackground = 0
display = Show(source, view)
ColorBy(display, ("CELLS", "Q_zz"))
display.RescaleTransferFunctionToDataRange(True, False)
display.SetScalarBarVisibility(view, True)
lut = GetColorTransferFunction("Q_zz")
lut.NanColor = [0.0, 0.0, 0.0]  # the fiber and tracers carry no cell array: drawn in black
lut.NanOpacity = 1.0
bar = GetScalarBar(lut, view)
bar.TitleColor = bar.LabelColor = [0.0, 0.0, 0.0]
display.Opacity = 0.7  # see the fiber through the section
display.LineWidth = 3.0
display.PointSize = 3.0
view.CameraPosition = [1.5, -2.5, -5.5]  # from below: the relaxed walk lies mostly at z < 0 here
view.CameraFocalPoint = [0, 0, 0]
view.CameraViewUp = [0, 1, 0]
view.ResetCamera()
Render(view)
SaveScreenshot(sys.argv[2], view, ImageResolution=[900, 800])
