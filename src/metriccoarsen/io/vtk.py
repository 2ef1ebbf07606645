"""VTU (XML) and legacy VTK reader/writer, through meshio.

Written files hold one unstructured grid: the volume cells, then the boundary
facets (a lower-dimensional cell type), with

* cell data ``zone`` (int64): the zone id of every cell and facet;
* field data ``metriccoarsen_zones``: the zone table as UTF-8 JSON bytes (uint8
  array) ``{"zones": [{"name", "kind", "id", "meta"}], "point_data_widths": {...}}`` (meshio 5.3.5 does not write field
  data, so we add the ``FieldData`` element / ``FIELD`` section ourselves; meshio
  and ParaView read it);
* the mesh's point data and cell data (facet rows of cell data are zero-filled
  and dropped again on reading). 2D points are padded with z = 0.

Reading: cells of the top dimension are the volume cells, cells of dimension
top-1 the facets; lower-dimensional and vertex cells are ignored. With our zone
table the zones, names and ids come back exactly. Foreign files: cell data
``zone``, ``gmsh:physical``, ``CellEntityIds`` or ``medit:ref`` (first found)
gives zone ids, named ``zone_<id>`` (a boundary id equal to a cell id is moved
to the next free id, the original kept in ``meta['tag']``); without them one
cell zone ``fluid`` and, if there are facets, one boundary zone. Planar 2D
meshes (z == 0) get (N, 2) points. Any meshio failure, including its
``sys.exit``, becomes :class:`MeshFormatError`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from ..model.errors import MeshFormatError
from ..model.mesh import HybridMesh, Zone
from . import _meshio

ZONE_KEY = "zone"
TABLE_KEY = "metriccoarsen_zones"
_TAG_KEYS = ("zone", "gmsh:physical", "CellEntityIds", "medit:ref")


def _fmt(path) -> str:
    return "vtu" if Path(path).suffix.lower() == ".vtu" else "vtk"


def read(path) -> HybridMesh:
    """Read a ``.vtu`` or ``.vtk`` file (see the module docstring)."""
    path = str(path)
    fmt = _fmt(path)
    m = _meshio.read_meshio(path, file_format=fmt)
    top, cparts, fparts = _meshio.split_by_dim(m, path)
    table = None
    if TABLE_KEY in m.field_data:
        try:
            raw = _meshio.native(m.field_data[TABLE_KEY]).astype(np.uint8).tobytes()
            table = json.loads(raw.decode("utf-8"))
            if not isinstance(table, dict) or "zones" not in table:
                raise ValueError("no 'zones' list")
        except (ValueError, UnicodeDecodeError) as e:
            raise MeshFormatError(f"bad {TABLE_KEY} field data: {e}", path=path) from None
    tag_key = next((k for k in _TAG_KEYS if k in m.cell_data), None)
    if table is not None and ZONE_KEY not in m.cell_data:
        raise MeshFormatError(f"{TABLE_KEY} field data without the {ZONE_KEY!r} cell data", path=path)
    tag_arrays = {}
    if tag_key is not None:
        tag_arrays = {i: _meshio.native(a).astype(np.int64).ravel() for i, a in enumerate(m.cell_data[tag_key])}
    other = {k: [_meshio.native(a) for a in v] for k, v in m.cell_data.items() if k != tag_key}
    keys = list(other)
    cells, merged = _meshio.merge_by_type(
        cparts, [tag_arrays] * bool(tag_arrays) + [dict(enumerate(other[k])) for k in keys])
    facets, fmerged = _meshio.merge_by_type(fparts, [tag_arrays] * bool(tag_arrays))
    pts = _meshio.points_for(m.points, top)
    pd = {k: _meshio.native(v) for k, v in m.point_data.items()}
    cd = {k: tuple(merged[i + bool(tag_arrays)]) for i, k in enumerate(keys)}
    if table is not None:
        for k, w in table.get("point_data_widths", {}).items():
            if k in pd and pd[k].ndim == 2 and pd[k].shape[1] > w:
                pd[k] = pd[k][:, :w]
        zones = tuple(Zone(str(z["name"]), str(z["kind"]), int(z["id"]), dict(z.get("meta", {}))) for z in table["zones"])
        return HybridMesh(points=pts, cells=cells, facets=facets, cell_zone=tuple(merged[0]),
                          facet_zone=tuple(fmerged[0]) if facets else (), zones=zones,
                          point_data=pd, cell_data=cd)
    if tag_arrays:
        zones, cz, fz = _meshio.zones_from_tags(list(merged[0]), list(fmerged[0]) if facets else [], meta_key="tag")
        return HybridMesh(points=pts, cells=cells, facets=facets, cell_zone=cz, facet_zone=fz,
                          zones=zones, point_data=pd, cell_data=cd)
    return HybridMesh(points=pts, cells=cells, facets=facets, point_data=pd, cell_data=cd)


def to_meshio(mesh: HybridMesh):
    """The meshio.Mesh we write: cells then facets, cell data ``zone`` and the rest."""
    import meshio

    blocks = [(b.type, b.data) for b in mesh.cells] + [(b.type, b.data) for b in mesh.facets]
    zone = [np.asarray(z, np.int64) for z in mesh.cell_zone] + [np.asarray(z, np.int64) for z in mesh.facet_zone]
    cd = {ZONE_KEY: zone}
    for k, arrs in mesh.cell_data.items():
        if k == ZONE_KEY:
            continue
        fill = [np.zeros((len(b),) + np.asarray(arrs[0]).shape[1:], np.asarray(arrs[0]).dtype) for b in mesh.facets]
        cd[k] = [np.asarray(a) for a in arrs] + fill
    return meshio.Mesh(_meshio.points3(mesh.points), blocks, point_data=dict(mesh.point_data), cell_data=cd)


def _table_bytes(mesh: HybridMesh) -> bytes:
    t = [{"name": z.name, "kind": z.kind, "id": int(z.id), "meta": _meshio.json_safe_meta(z.meta)} for z in mesh.zones]
    # legacy VTK pads 2-component vectors to 3: record the widths to trim on reading
    widths = {k: int(np.asarray(v).shape[1]) for k, v in mesh.point_data.items() if np.asarray(v).ndim == 2}
    return json.dumps({"zones": t, "point_data_widths": widths}, ensure_ascii=False).encode("utf-8")


def write(mesh: HybridMesh, path) -> None:
    """Write ``mesh`` as VTU (binary, zlib) or legacy VTK (binary) by extension."""
    path = str(path)
    fmt = _fmt(path)
    # 2-component vectors padded by legacy VTK are trimmed again on reading
    _meshio.write_meshio(to_meshio(mesh), path, file_format=fmt, ignore=re.compile("requires 3D vectors"))
    raw = _table_bytes(mesh)
    vals = " ".join(map(str, raw))
    data = Path(path).read_bytes()
    if fmt == "vtu":
        tag = b"<UnstructuredGrid>"
        i = data.find(tag)
        if i < 0:
            raise MeshFormatError("unexpected meshio VTU output (no <UnstructuredGrid>)", path=path)
        i += len(tag)
        ins = (f'\n<FieldData>\n<DataArray type="UInt8" Name="{TABLE_KEY}" NumberOfTuples="{len(raw)}" '
               f'format="ascii">\n{vals}\n</DataArray>\n</FieldData>').encode()
    else:
        # meshio files field data only between CELL_TYPES and the data sections
        j = data.find(b"\nCELL_TYPES ")
        cands = [k for k in (data.find(b"\nPOINT_DATA ", j), data.find(b"\nCELL_DATA ", j)) if k >= 0]
        if j < 0 or not cands:
            raise MeshFormatError("unexpected meshio VTK output (no CELL_TYPES/CELL_DATA)", path=path)
        i = min(cands) + 1
        head = f"FIELD FieldData 1\n{TABLE_KEY} 1 {len(raw)} vtktypeuint8\n".encode()
        binary = b"\nBINARY" in data[:256]
        ins = head + (raw + b"\n" if binary else f"{vals}\n".encode())
    Path(path).write_bytes(data[:i] + ins + data[i:])
