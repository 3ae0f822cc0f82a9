"""Run by ParaView's ``pvpython``: open an XDMF sidecar with one of ParaView's readers and print,
as JSON, what a user would see: the time values, and at the last time each block's type, sizes,
bounds and cell arrays, the cell values nearest to given points, and the fiber's points.

    pvpython --force-offscreen-rendering paraview_probe.py FILE.xdmf {xdmf3,legacy,default} 'x,y,z;x,y,z'

``default`` is the reader ParaView picks for the file itself (``OpenDataFile``), as a user's
script or the File > Open dialog does.
"""

import json
import sys

from paraview import servermanager
from paraview.simple import OpenDataFile, XDMFReader, Xdmf3ReaderS
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkFiltersCore import vtkCellCenters


def leaves(block, name=""):
    if block is None:
        return
    if block.IsA("vtkMultiBlockDataSet"):
        for i in range(block.GetNumberOfBlocks()):
            meta = block.GetMetaData(i) if block.HasMetaData(i) else None
            yield from leaves(block.GetBlock(i), meta.Get(block.NAME()) if meta else f"{name}{i}")
    elif block.IsA("vtkMultiPieceDataSet"):  # the XDMF3 reader wraps each grid in pieces
        for i in range(block.GetNumberOfPieces()):
            yield from leaves(block.GetPiece(i), name)
    else:
        yield name, block


def main(path, reader, targets):
    if reader == "default":
        source = OpenDataFile(path)
    else:
        source = Xdmf3ReaderS(FileName=[path]) if reader == "xdmf3" else XDMFReader(FileNames=[path])
    source.UpdatePipelineInformation()
    times = list(source.TimestepValues)
    source.UpdatePipeline(times[-1])
    out = {"times": times, "blocks": {}}
    for name, data in leaves(servermanager.Fetch(source)):
        cells = data.GetCellData()
        info = {"type": data.GetClassName(), "points": data.GetNumberOfPoints(), "cells": data.GetNumberOfCells(),
                "bounds": list(data.GetBounds()), "arrays": [cells.GetArrayName(i) for i in range(cells.GetNumberOfArrays())]}
        if info["arrays"]:
            centres = vtkCellCenters()
            centres.SetInputData(data)
            centres.Update()
            xyz = vtk_to_numpy(centres.GetOutput().GetPoints().GetData())
            picks = [int(((xyz - t) ** 2).sum(axis=1).argmin()) for t in targets]
            info["centres"] = [xyz[p].tolist() for p in picks]
            info["values"] = {a: [float(vtk_to_numpy(cells.GetArray(a))[p]) for p in picks] for a in info["arrays"]}
        else:
            info["xyz"] = vtk_to_numpy(data.GetPoints().GetData()).tolist()
            # each cell's point ids, in order (a polyline per fiber)
            info["cell_points"] = [[data.GetCell(c).GetPointId(k) for k in range(data.GetCell(c).GetNumberOfPoints())]
                                   for c in range(data.GetNumberOfCells())]
        # the XDMF3 reader numbers its blocks instead of naming them: name them by what they are
        kind = {"vtkStructuredGrid": "fields"}.get(info["type"])
        if kind is None and data.GetNumberOfCells():
            # VTK_POLY_LINE; VTK_VERTEX or VTK_POLY_VERTEX
            kind = {4: "fiber", 1: "tracers", 2: "tracers"}.get(data.GetCellType(0))
        out["blocks"][kind or name.split("[")[0]] = info
    print("PROBE " + json.dumps(out))


if __name__ == "__main__":
    pts = [[float(v) for v in p.split(",")] for p in sys.argv[3].split(";")] if len(sys.argv) > 3 else []
    main(sys.argv[1], sys.argv[2], pts)
