"""XDMF sidecar of a run file, so ParaView (both its XDMF readers) and VisIt open it.

Rewritten at checkpoints and when the run file closes (it is small text pointing into the HDF5
file). Each frame is a spatial collection at its time holding:

- the stored fields (full fields, or the z = 0 mid-plane sections) as cell arrays ``Q_xx`` …
  ``Q_zz``, ``u_x``, ``u_y``, ``u_z`` of a structured mesh whose node coordinates are stored once
  in the run file (``/geometry/cell_nodes`` or ``/geometry/section_nodes``);
- the fibers as one polyline each (one grid of mixed topology), the tracers as points, in the
  same coordinates.

Why explicit node coordinates: an XDMF uniform lattice (``3DCoRectMesh``) takes its slowest
array index as z, while the run file's fields are ``[x][y][z]`` (z fastest); on a lattice every
field would appear mirrored through the plane x = z, and a mid-plane section in the plane x = 0.
With node coordinates the cell ``[i][j][k]`` sits where it belongs whatever a reader calls its
axes. ``u_d`` is the velocity on the cell's lower face normal to d (the MAC grid's unknown),
shown on that cell.

Why a second small file, ``<run>.view``: ParaView's XDMF3 reader does not read hyperslabs of
a dataset, and the run file stores each series as one dataset over frames. The view file holds,
per frame, one HDF5 virtual dataset per array (``/frame<f>/Q_xx`` …) that maps onto that frame's
slice of the run file without copying it (a few kB per frame); the XDMF refers to those, which
both ParaView readers read. The view is written in the HDF5 1.10 format, the oldest that has
virtual datasets, which ParaView 5.11's HDF5 reads. While a run is being written, HDF5's file
locking keeps other programs from opening the run file (set ``HDF5_USE_FILE_LOCKING=FALSE`` to
look at a run in progress).

Why the CLI prints the sidecar's absolute path (:func:`path_to_open`): ParaView 5.11's default
reader (Xdmf3, which ``OpenDataFile`` picks) finds the HDF5 files an XDMF names relative to the
XDMF's folder, but takes a bare file name (``OpenDataFile("quickstart.xdmf")`` from the run's
own folder) for its folder, joins ``quickstart.xdmfquickstart.view`` and aborts. Every relative
form of the data reference fails the same way (``./quickstart.view`` becomes
``quickstart.xdmf./quickstart.view``); only an absolute reference survives, and that would break
a run folder that is moved or copied. So the references stay relative and the path to open is
given with its folder (``./quickstart.xdmf`` or absolute both work, as does the legacy reader
with a bare name).

Run files written before node coordinates were stored get the lattice description (with the
transposition above) so they still open.
"""

from __future__ import annotations

from pathlib import Path

import h5py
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


def _series(scene, frames: int, fiber_points: int, tracer_points: int) -> dict:
    """Per-frame arrays the sidecar shows: ``{view name: (run dataset, its shape, component)}``."""
    d = scene.domain
    out = {}
    kind = scene.output.fields
    if kind in FIELD_SETS:
        dim, qpath, upath, _ = FIELD_SETS[kind]
        space = (d.n,) * dim
        if scene.suspension.enabled:
            out |= {f"Q_{c}": (qpath, (frames, 6) + space, i) for i, c in enumerate(SYM_NAMES)}
        out |= {f"u_{c}": (upath, (frames, 3) + space, i) for i, c in enumerate("xyz")}
    for key, m in (("fiber", fiber_points), ("tracers", tracer_points)):
        if m:
            out[key] = (f"/{key}/X", (frames, m, 3), None)
    return out


def _polylines(offsets) -> np.ndarray:
    """XDMF mixed-topology connectivity of one polyline per fiber: for each, the polyline's
    type code 2, its number of points and its point indices."""
    o = np.asarray(offsets, dtype=np.int64)
    return np.concatenate([np.concatenate(([2, b - a], np.arange(a, b))) for a, b in zip(o[:-1], o[1:])])


def write_view(h5_path, series: dict, frames: int, fiber_offsets=None) -> Path:
    """Write ``<run>.view``: ``/frame<f>/<name>``, a virtual dataset on frame ``f`` (and one
    component) of each run-file series of ``series`` (see :func:`_series`), and the point sets'
    connectivity (the fibers' polylines at ``fiber_offsets``, one fiber when None)."""
    h5_path = Path(h5_path)
    out = h5_path.with_suffix(".view")
    tmp = out.with_name(out.name + ".tmp")
    with h5py.File(tmp, "w", libver=("earliest", "v110")) as v:
        for name, (path, shape, comp) in series.items():
            # the source by its name alone: HDF5 looks for it beside the view file
            source = h5py.VirtualSource(h5_path.name, path, shape=shape, dtype="f8")
            item = shape[2:] if comp is not None else shape[1:]
            for f in range(frames):
                layout = h5py.VirtualLayout(shape=item, dtype="f8")
                layout[...] = source[f, comp] if comp is not None else source[f]
                v.create_virtual_dataset(f"frame{f}/{name}", layout, fillvalue=np.nan)
            if comp is None and name == "fiber":
                v.create_dataset("fiber_connectivity", data=_polylines([0, shape[1]] if fiber_offsets is None else fiber_offsets))
            elif comp is None:  # a point set: its one cell's point indices (the XDMF3 reader needs them)
                v.create_dataset(f"{name}_connectivity", data=np.arange(shape[1], dtype=np.int64)[None, :])
    tmp.replace(out)
    return out


def path_to_open(h5_path) -> Path:
    """The absolute path of the XDMF sidecar of the run file ``h5_path``: the name to give
    ParaView. A bare file name would abort ParaView's default (Xdmf3) reader (see the module's
    docstring); a name with its folder opens in both readers from any working directory."""
    return Path(h5_path).with_suffix(".xdmf").resolve()


def write_xdmf(h5_path, scene, times, fiber_points: int = 0, tracer_points: int = 0, nodes: bool = True,
               fiber_offsets=None) -> Path:
    """Write ``<run>.xdmf`` (and its ``<run>.view``) describing the frames at ``times``.

    ``nodes``: the run file holds the node coordinates of :func:`node_coordinates` (false only
    for files written before they were stored). ``fiber_offsets``: where each fiber starts
    (``/fiber_offsets`` of the run file; None: one fiber).
    """
    h5_path = Path(h5_path)
    name = h5_path.name
    view = h5_path.with_suffix(".view").name
    d = scene.domain
    n, h, lo = d.n, d.h, -d.length / 2
    frames = len(times)
    series = _series(scene, frames, fiber_points, tracer_points)
    offsets = fiber_offsets if fiber_offsets is not None else [0, fiber_points]
    write_view(h5_path, series, frames, offsets)
    fibers, connectivity = len(offsets) - 1, len(_polylines(offsets))
    kind = scene.output.fields
    body = []
    for f, t in enumerate(times):
        parts = []
        if kind in FIELD_SETS:
            dim, _, _, nodes_path = FIELD_SETS[kind]
            attrs = [_attribute(key, _hdf(view, f"/frame{f}/{key}", shape[2:]))
                     for key, (_, shape, comp) in series.items() if comp is not None]
            parts.append(f'<Grid Name="fields" GridType="Uniform">{_mesh(name, dim, n, nodes_path if nodes else None, lo, h)}'
                         f'{"".join(attrs)}</Grid>')
        for key in ("fiber", "tracers"):
            if key in series:
                m = series[key][1][1]
                if key == "fiber":
                    topology = (f'<Topology TopologyType="Mixed" NumberOfElements="{fibers}"><DataItem Dimensions="{connectivity}" '
                                f'NumberType="Int" Precision="8" Format="HDF">{view}:/fiber_connectivity</DataItem></Topology>')
                else:
                    topology = (f'<Topology TopologyType="Polyvertex" NumberOfElements="1" NodesPerElement="{m}">'
                                f'<DataItem Dimensions="1 {m}" NumberType="Int" Precision="8" Format="HDF">'
                                f'{view}:/{key}_connectivity</DataItem></Topology>')
                parts.append(f'<Grid Name="{key}" GridType="Uniform">{topology}<Geometry GeometryType="XYZ">'
                             f'{_hdf(view, f"/frame{f}/{key}", (m, 3))}</Geometry></Grid>')
        body.append(f'<Grid Name="frame{f}" GridType="Collection" CollectionType="Spatial">'
                    f'<Time Value="{float(t)!r}"/>{"".join(parts)}</Grid>')
    xml = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain><Grid Name="run" GridType="Collection" '
           f'CollectionType="Temporal">{"".join(body)}</Grid></Domain></Xdmf>\n')
    out = h5_path.with_suffix(".xdmf")
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(xml)
    tmp.replace(out)
    return out
