"""XDMF sidecar of a run file, so ParaView (both its XDMF readers) and VisIt open it.

Rewritten at checkpoints and when the run file closes (it is small text pointing into the HDF5
file). Each frame is a spatial collection at its time holding:

- the stored fields (full fields, or the z = 0 mid-plane sections) as cell arrays ``Q_xx`` …
  ``Q_zz``, ``u_x``, ``u_y``, ``u_z`` of a structured mesh whose node coordinates are stored once
  in the run file (``/geometry/cell_nodes`` or ``/geometry/section_nodes``);
- the fiber as one polyline, the tracers as points, in the same coordinates.

Why explicit node coordinates: an XDMF uniform lattice (``3DCoRectMesh``) takes its slowest
array index as z, while the run file's fields are ``[x][y][z]`` (z fastest); on a lattice every
field would appear mirrored through the plane x = z, and a mid-plane section in the plane x = 0.
With node coordinates the cell ``[i][j][k]`` sits where it belongs whatever a reader calls its
axes. ``u_d`` is the velocity on the cell's lower face normal to d (the MAC grid's unknown),
shown on that cell.

Run files written before node coordinates were stored get the lattice description (with the
transposition above) so they still open.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .tensors import SYM_NAMES

#: The stored field sets: dimension, Q and u datasets, node coordinate dataset.
FIELD_SETS = {"full": (3, "/fields/Q", "/fields/u", "/geometry/cell_nodes"),
              "midplane": (2, "/fields/Q_mid", "/fields/u_mid", "/geometry/section_nodes")}


def node_coordinates(domain, kind: str) -> tuple[str, np.ndarray]:
    """``(dataset name, coordinates)`` of the cell corners of the stored fields: the box's
    ``(n+1)³`` lattice for ``"full"``, its ``(n+1)²`` lattice in the plane z = 0 for
    ``"midplane"``; the last axis holds x, y, z."""
    n, h, lo = domain.n, domain.h, -domain.length / 2
    x = lo + h * np.arange(n + 1)
    if kind == "full":
        X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
        return "cell_nodes", np.stack([X, Y, Z], axis=-1)
    if kind == "midplane":
        X, Y = np.meshgrid(x, x, indexing="ij")
        return "section_nodes", np.stack([X, Y, np.zeros_like(X)], axis=-1)
    raise ValueError(f"fields = {kind!r} stores no field")


def _hdf(h5name, path, dims):
    return (f'<DataItem Dimensions="{" ".join(map(str, dims))}" NumberType="Float" Precision="8" '
            f'Format="HDF">{h5name}:{path}</DataItem>')


def _slab(h5name, path, frame, frames_shape, comp=None):
    """A hyperslab DataItem selecting one frame (and one component) of a dataset."""
    dims = list(frames_shape)
    start = [frame] + [0] * (len(dims) - 1)
    count = [1] + dims[1:]
    if comp is not None:
        start[1], count[1] = comp, 1
    out_dims = [d for d in count[1:] if d != 1] if comp is not None else count[1:]
    nd = len(dims)
    # the XDMF3 reader needs the number type on the hyperslab itself, not only on its source
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, out_dims))}" NumberType="Float" '
            f'Precision="8"><DataItem Dimensions="3 {nd}" NumberType="Int" Format="XML">{" ".join(map(str, start))} '
            f'{" ".join(["1"] * nd)} {" ".join(map(str, count))}</DataItem>'
            f'{_hdf(h5name, path, dims)}</DataItem>')


def _mesh(h5name, dim, n, nodes_path, lo, h):
    """Topology and geometry of the fields' cells."""
    dims = [n + 1] * dim
    if nodes_path:
        return (f'<Topology TopologyType="{dim}DSMesh" Dimensions="{" ".join(map(str, dims))}"/>'
                f'<Geometry GeometryType="XYZ">{_hdf(h5name, nodes_path, dims + [3])}</Geometry>')
    geo = "ORIGIN_DXDYDZ" if dim == 3 else "ORIGIN_DXDY"
    return (f'<Topology TopologyType="{dim}DCoRectMesh" Dimensions="{" ".join(map(str, dims))}"/>'
            f'<Geometry GeometryType="{geo}"><DataItem Dimensions="{dim}" Format="XML">{" ".join([str(lo)] * dim)}'
            f'</DataItem><DataItem Dimensions="{dim}" Format="XML">{" ".join([str(h)] * dim)}</DataItem></Geometry>')


def _attribute(name, slab):
    return f'<Attribute Name="{name}" AttributeType="Scalar" Center="Cell">{slab}</Attribute>'


def write_xdmf(h5_path, scene, times, fiber_points: int = 0, tracer_points: int = 0, nodes: bool = True) -> Path:
    """Write ``<run>.xdmf`` describing the frames at ``times`` of the run file.

    ``nodes``: the run file holds the node coordinates of :func:`node_coordinates` (false only
    for files written before they were stored).
    """
    h5_path = Path(h5_path)
    name = h5_path.name
    d = scene.domain
    n, h, lo = d.n, d.h, -d.length / 2
    frames = len(times)
    kind = scene.output.fields
    body = []
    for f, t in enumerate(times):
        parts = []
        if kind in FIELD_SETS:
            dim, qpath, upath, nodes_path = FIELD_SETS[kind]
            shape = (frames,) + (n,) * dim
            attrs = []
            if scene.suspension.enabled:
                attrs += [_attribute(f"Q_{c}", _slab(name, qpath, f, shape[:1] + (6,) + shape[1:], i))
                          for i, c in enumerate(SYM_NAMES)]
            attrs += [_attribute(f"u_{c}", _slab(name, upath, f, shape[:1] + (3,) + shape[1:], i))
                      for i, c in enumerate("xyz")]
            parts.append(f'<Grid Name="fields" GridType="Uniform">{_mesh(name, dim, n, nodes_path if nodes else None, lo, h)}'
                         f'{"".join(attrs)}</Grid>')
        for key, m, topo in (("fiber", fiber_points, "Polyline"), ("tracers", tracer_points, "Polyvertex")):
            if m:
                parts.append(f'<Grid Name="{key}" GridType="Uniform"><Topology TopologyType="{topo}" '
                             f'NumberOfElements="1" NodesPerElement="{m}"/><Geometry GeometryType="XYZ">'
                             f'{_slab(name, f"/{key}/X", f, (frames, m, 3))}</Geometry></Grid>')
        body.append(f'<Grid Name="frame{f}" GridType="Collection" CollectionType="Spatial">'
                    f'<Time Value="{float(t)!r}"/>{"".join(parts)}</Grid>')
    xml = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain><Grid Name="run" GridType="Collection" '
           f'CollectionType="Temporal">{"".join(body)}</Grid></Domain></Xdmf>\n')
    out = h5_path.with_suffix(".xdmf")
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(xml)
    tmp.replace(out)
    return out
