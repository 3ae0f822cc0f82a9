"""XDMF sidecar of a run file, so ParaView (or VisIt) opens its fields and the fiber.

Rewritten after every frame (it is small text pointing into the HDF5 file). Full fields appear
on the cell-centre lattice (velocity averaged from the faces is not stored, so ``u`` is shown
on the faces' lattice of each component as three scalars); mid-plane sections as a 2-D
lattice at z = 0; the fiber as one polyline per frame; tracers as points.
"""

from __future__ import annotations

from pathlib import Path

SYM_NAMES = ("xx", "xy", "xz", "yy", "yz", "zz")


def _slab(h5name, path, frame, frames_shape, comp=None):
    """A hyperslab DataItem selecting one frame (and one component) of a dataset."""
    dims = list(frames_shape)
    start = [frame] + [0] * (len(dims) - 1)
    count = [1] + dims[1:]
    if comp is not None:
        start[1], count[1] = comp, 1
    out_dims = [d for d in count[1:] if d != 1] if comp is not None else count[1:]
    nd = len(dims)
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, out_dims))}">'
            f'<DataItem Dimensions="3 {nd}" Format="XML">{" ".join(map(str, start))} '
            f'{" ".join(["1"] * nd)} {" ".join(map(str, count))}</DataItem>'
            f'<DataItem Dimensions="{" ".join(map(str, dims))}" NumberType="Float" Precision="8" '
            f'Format="HDF">{h5name}:{path}</DataItem></DataItem>')


def _lattice(dim, n, lo, h, attrs):
    topo, geo = ("3DCoRectMesh", "ORIGIN_DXDYDZ") if dim == 3 else ("2DCoRectMesh", "ORIGIN_DXDY")
    dims = " ".join([str(n + 1)] * dim)
    return (f'<Grid Name="fields" GridType="Uniform"><Topology TopologyType="{topo}" Dimensions="{dims}"/>'
            f'<Geometry GeometryType="{geo}"><DataItem Dimensions="{dim}" Format="XML">{" ".join([str(lo)] * dim)}'
            f'</DataItem><DataItem Dimensions="{dim}" Format="XML">{" ".join([str(h)] * dim)}</DataItem>'
            f'</Geometry>{"".join(attrs)}</Grid>')


def write_xdmf(h5_path, scene, times, fiber_points: int = 0, tracer_points: int = 0) -> Path:
    """Write ``<run>.xdmf`` describing the frames at ``times`` of the run file."""
    h5_path = Path(h5_path)
    name = h5_path.name
    d = scene.domain
    n, h, lo = d.n, d.h, -d.length / 2
    frames = len(times)
    kind = scene.output.fields
    field_sets = {"full": (3, "/fields/Q", "/fields/u"), "midplane": (2, "/fields/Q_mid", "/fields/u_mid")}
    body = []
    for f, t in enumerate(times):
        parts = []
        if kind in field_sets:
            dim, qpath, upath = field_sets[kind]
            shape = (frames,) + (n,) * dim
            attrs = []
            if scene.suspension.enabled:
                attrs += [f'<Attribute Name="Q_{c}" Center="Cell">{_slab(name, qpath, f, shape[:1] + (6,) + shape[1:], i)}</Attribute>'
                          for i, c in enumerate(SYM_NAMES)]
            attrs += [f'<Attribute Name="u_{c}" Center="Cell">{_slab(name, upath, f, shape[:1] + (3,) + shape[1:], i)}</Attribute>'
                      for i, c in enumerate("xyz")]
            parts.append(_lattice(dim, n, lo, h, attrs))
        for key, m, topo in (("fiber", fiber_points, "Polyline"), ("tracers", tracer_points, "Polyvertex")):
            if m:
                parts.append(f'<Grid Name="{key}" GridType="Uniform"><Topology TopologyType="{topo}" '
                             f'NodesPerElement="{m}"/><Geometry GeometryType="XYZ">'
                             f'{_slab(name, f"/{key}/X", f, (frames, m, 3))}</Geometry></Grid>')
        body.append(f'<Grid Name="frame{f}" GridType="Collection"><Time Value="{float(t)!r}"/>{"".join(parts)}</Grid>')
    xml = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain><Grid Name="run" GridType="Collection" '
           f'CollectionType="Temporal">{"".join(body)}</Grid></Domain></Xdmf>\n')
    out = h5_path.with_suffix(".xdmf")
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(xml)
    tmp.replace(out)
    return out
