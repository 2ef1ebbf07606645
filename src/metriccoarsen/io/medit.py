"""Medit ``.mesh`` (ASCII) / ``.meshb`` (binary) reader and writer, through
meshio, plus a ``.sol`` reader.

* Cells of the top dimension (tetrahedra, hexahedra, prisms, pyramids in 3D;
  triangles and quads in 2D) are the volume cells; elements of dimension top-1
  (triangles/quads in 3D, edges in 2D) the boundary facets. Edges of a 3D mesh
  (ridges) and corners are ignored.
* Element references ``medit:ref`` become zones ``zone_<ref>`` with
  ``meta = {"medit_ref": ref}``: cell zones (id = ref) and boundary zones (id =
  ref, or the next free id when a cell zone has that ref). Medit has no names:
  zone names other than ``zone_<ref>`` are not stored (the writer writes
  ``meta['medit_ref']``, or the zone id, as the ref).
* Vertex references go to ``point_data['medit:ref']`` and are written back.
* meshio's Medit writer is used (gmsh's own Medit writer crashes on mixed meshes).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..model.errors import MeshFormatError
from ..model.mesh import HybridMesh
from . import _meshio

REF = "medit:ref"
#: meshio notes about sections we do not use (geometry associations)
_BENIGN = re.compile(r"doesn't know Gmf\w+ type")


def read(path) -> HybridMesh:
    """Read a Medit ``.mesh``/``.meshb`` file (see the module docstring)."""
    path = str(path)
    m = _meshio.read_meshio(path, file_format="medit", ignore=_BENIGN)
    top, cparts, fparts = _meshio.split_by_dim(m, path)
    refs = {i: _meshio.native(a).astype(np.int64).ravel() for i, a in enumerate(m.cell_data.get(REF, []))}
    if not refs:
        refs = {i: np.zeros(len(c.data), np.int64) for i, c in enumerate(m.cells)}
    cells, (cref,) = _meshio.merge_by_type(cparts, [refs])
    facets, fref = _meshio.merge_by_type(fparts, [refs])
    zones, cz, fz = _meshio.zones_from_tags(list(cref), list(fref[0]) if facets else [], meta_key="medit_ref")
    pd = {}
    if REF in m.point_data:
        pd[REF] = _meshio.native(m.point_data[REF]).astype(np.int64)
    return HybridMesh(points=_meshio.points_for(m.points, top), cells=cells, facets=facets, cell_zone=cz,
                      facet_zone=fz, zones=zones, point_data=pd)


def write(mesh: HybridMesh, path) -> None:
    """Write ``mesh`` as Medit (``.meshb`` binary, else ASCII); refs from the zones."""
    import meshio

    path = str(path)
    tags = _meshio.tags_for_write(mesh, "medit_ref")
    ids = np.array(sorted(tags), np.int64)
    val = np.array([tags[i] for i in ids], np.int64)
    blocks, refs = [], []
    for bl, zs in ((mesh.cells, mesh.cell_zone), (mesh.facets, mesh.facet_zone)):
        for b, z in zip(bl, zs):
            blocks.append((b.type, b.data))
            refs.append(val[np.searchsorted(ids, z)] if len(z) else np.zeros(0, np.int64))
    pd = {}
    if REF in mesh.point_data:
        pd[REF] = np.asarray(mesh.point_data[REF], np.int64)
    pts = mesh.points
    if mesh.dim == 3 and pts.shape[1] == 2:
        pts = _meshio.points3(pts)
    m = meshio.Mesh(pts, blocks, point_data=pd, cell_data={REF: refs})
    _meshio.write_meshio(m, path, file_format="medit")


def read_sol(path) -> np.ndarray:
    """Read a Medit ``.sol`` file (ASCII) with one solution at vertices.

    Returns (N, k) float64, the values in file order: k = 1 scalar, d vector,
    or d(d+1)/2 symmetric tensor (Medit order ``m11 m12 m22 m13 m23 m33`` in 3D,
    ``m11 m12 m22`` in 2D). Raises MeshFormatError (file, line) when malformed.
    """
    path = str(path)
    text = Path(path).read_bytes()
    mdim = re.search(rb"^\s*Dimension\s+(\d+)", text, re.M | re.I)
    m = re.search(rb"^\s*SolAtVertices\s*$", text, re.M | re.I)
    if not m or not mdim:
        raise MeshFormatError("not a Medit .sol file (no Dimension / SolAtVertices)", path=path)
    dim = int(mdim.group(1))
    line0 = text.count(b"\n", 0, m.start()) + 1
    rest = text[m.end():]
    end = re.search(rb"^\s*End\s*$", rest, re.M | re.I)
    body = rest[: end.start()] if end else rest
    try:
        v = np.array(body.split(), dtype=np.float64)
    except ValueError:
        raise MeshFormatError("bad number in SolAtVertices", path=path, line=line0) from None
    if v.size < 2:
        raise MeshFormatError("truncated SolAtVertices", path=path, line=line0)
    n, ntyp = int(v[0]), int(v[1])
    types = v[2 : 2 + ntyp].astype(int)
    width = {1: 1, 2: dim, 3: dim * (dim + 1) // 2}
    if len(types) != ntyp or any(t not in width for t in types):
        raise MeshFormatError(f"bad solution types {types.tolist()}", path=path, line=line0 + 2)
    k = sum(width[t] for t in types)
    data = v[2 + ntyp :]
    if data.size != n * k:
        raise MeshFormatError(f"SolAtVertices declares {n} vertices x {k} values, found {data.size} values",
                              path=path, line=line0)
    return data.reshape(n, k)
