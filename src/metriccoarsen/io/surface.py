"""Surface meshes: ``.obj``, ``.ply`` (through meshio), ``.off`` and ``.stl``
(our own bulk parsers: meshio's OFF writer drops quads and its reader does not
detect truncation; its STL reader reorders points).

A surface is a HybridMesh of triangles and quads with (N, 3) points, no facets
and one cell zone ``surface`` (id 0, ``meta = {"file_stem": <stem>}``).

* Quads are kept. **Polygons with more than 4 vertices are fan-triangulated**
  (vertex 0 with each pair i, i+1) **with a warning**.
* Vertices are never merged or cleaned, except for STL, which has no shared
  vertices at all: identical coordinates are merged (first-occurrence order),
  the only way STL defines connectivity.
* Per-vertex data to ``point_data``: OBJ normals ``normal`` (N, 3) and texture
  coordinates ``uv``; PLY ``nx ny nz`` -> ``normal``, ``red green blue
  [alpha]`` -> ``color`` (uint8), other vertex properties by name; OFF
  ``NOFF``/``COFF`` normals and colours likewise.
* Writers: OBJ and PLY (meshio; ``normal``/``uv``/``color`` written back),
  OFF (ours, triangles and quads, 17 significant digits), STL (binary,
  float32; quads are split into two triangles with a warning).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..model.errors import MeshFormatError
from ..model.mesh import CellBlock, HybridMesh, Zone
from . import _meshio
from .gmsh import _format_rows, _line_token_counts

ZONE_NAME = "surface"


def _ext(path) -> str:
    return Path(path).suffix.lower()


def _fan(k_blocks: dict[int, list[np.ndarray]], path: str):
    """Triangles and quads from faces grouped by size; bigger polygons fanned."""
    tris = list(k_blocks.get(3, []))
    quads = list(k_blocks.get(4, []))
    big = {k: v for k, v in k_blocks.items() if k > 4}
    if big:
        n = sum(len(a) for v in big.values() for a in v)
        warnings.warn(f"{path}: {n} polygons with more than 4 vertices were fan-triangulated", stacklevel=3)
        for k, arrs in sorted(big.items()):
            a = np.concatenate(arrs)
            i = np.arange(1, k - 1)
            fan = np.stack([np.repeat(a[:, :1], k - 2, axis=1), a[:, i], a[:, i + 1]], axis=-1)
            tris.append(fan.reshape(-1, 3))
    return tris, quads


def _build(path: str, points: np.ndarray, tris, quads, point_data) -> HybridMesh:
    blocks = []
    if tris and sum(len(t) for t in tris):
        blocks.append(CellBlock("triangle", np.concatenate(tris)))
    if quads and sum(len(q) for q in quads):
        blocks.append(CellBlock("quad", np.concatenate(quads)))
    if not blocks:
        raise MeshFormatError("no faces in the surface file", path=path)
    n = len(points)
    for b in blocks:
        if b.data.min() < 0 or b.data.max() >= n:
            row = int(np.flatnonzero(((b.data < 0) | (b.data >= n)).any(axis=1))[0])
            raise MeshFormatError(f"{b.type} face {row} references vertex {b.data[row].tolist()} "
                                  f"outside [0, {n})", path=path)
    z = Zone(ZONE_NAME, "cell", 0, {"file_stem": Path(path).stem})
    return HybridMesh(points=_meshio.points3(points), cells=tuple(blocks),
                      cell_zone=tuple(np.zeros(len(b), np.int64) for b in blocks),
                      zones=(z,), point_data=point_data)


# ------------------------------------------------------------ meshio formats
def _read_meshio(path: str, fmt: str) -> HybridMesh:
    m = _meshio.read_meshio(path, file_format=fmt)
    by_k: dict[int, list] = {}
    for i, cb in enumerate(m.cells):
        t = cb.type
        d = np.asarray(cb.data, np.int64)
        if t in ("triangle", "quad") or t.startswith("polygon"):
            by_k.setdefault(d.shape[1], []).append(d)
        elif t in ("vertex", "line"):
            continue
        else:
            raise MeshFormatError(f"not a surface: cell type {t!r} in block {i}", path=path)
    tris, quads = _fan(by_k, path)
    n = len(m.points)
    pd = {}
    for k, v in m.point_data.items():
        v = _meshio.native(v)
        if len(v) != n:
            continue
        pd[{"obj:vn": "normal", "obj:vt": "uv"}.get(k, k)] = v
    if all(c in pd for c in ("nx", "ny", "nz")):
        pd["normal"] = np.column_stack([pd.pop("nx"), pd.pop("ny"), pd.pop("nz")]).astype(np.float64)
    if all(c in pd for c in ("red", "green", "blue")):
        cols = [pd.pop("red"), pd.pop("green"), pd.pop("blue")] + ([pd.pop("alpha")] if "alpha" in pd else [])
        pd["color"] = np.column_stack(cols)
    return _build(path, m.points, tris, quads, pd)


def _write_meshio(mesh: HybridMesh, path: str, fmt: str) -> None:
    import meshio

    pd = {}
    for k, v in mesh.point_data.items():
        v = np.asarray(v)
        if fmt == "obj":
            if k in ("normal", "uv"):
                pd["obj:vn" if k == "normal" else "obj:vt"] = v
        elif k == "normal" and v.ndim == 2 and v.shape[1] == 3:
            pd.update(nx=v[:, 0], ny=v[:, 1], nz=v[:, 2])
        elif k == "color" and v.ndim == 2 and v.shape[1] in (3, 4):
            for j, c in enumerate(("red", "green", "blue", "alpha")[: v.shape[1]]):
                pd[c] = np.ascontiguousarray(v[:, j])
        elif v.ndim == 1:
            pd[k] = v
    dt = np.int32 if fmt == "ply" else np.int64
    cells = [(b.type, b.data.astype(dt)) for b in mesh.cells]
    _meshio.write_meshio(meshio.Mesh(_meshio.points3(mesh.points), cells, point_data=pd), path, file_format=fmt)


# ------------------------------------------------------------ OFF
def _read_off(path: str) -> HybridMesh:
    raw = Path(path).read_bytes()
    data = re.sub(rb"#[^\n]*", b"", raw)  # comments out, line numbers kept
    counts = _line_token_counts(data)
    nl = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    starts = np.concatenate([[0], nl + 1])
    ends = np.concatenate([nl, [len(data)]])
    lines = np.flatnonzero(counts)
    if not len(lines):
        raise MeshFormatError("empty OFF file", path=path, line=1)
    first = data[starts[lines[0]] : ends[lines[0]]].split()
    head = first[0].decode("latin-1")
    if not head.endswith("OFF") or any(c not in "STCN4n" for c in head[:-3]):
        raise MeshFormatError(f"not an OFF file: header {head!r}", path=path, line=int(lines[0]) + 1)
    if "4" in head or "n" in head:
        raise MeshFormatError(f"unsupported OFF variant {head!r}", path=path, line=int(lines[0]) + 1)
    rest = first[1:]
    li = 1
    if not rest:
        if len(lines) < 2:
            raise MeshFormatError("truncated OFF: no counts line", path=path, line=int(lines[0]) + 1)
        rest = data[starts[lines[1]] : ends[lines[1]]].split()
        li = 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise MeshFormatError(f"bad OFF counts line {b' '.join(rest).decode('latin-1')!r}", path=path,
                              line=int(lines[li - 1]) + 1) from None
    body = lines[li:]
    if len(body) < nv + nf:
        what = f"{nv} vertices" if len(body) < nv else f"{nf} faces"
        raise MeshFormatError(f"truncated OFF: declares {what}, found {max(len(body) - (nv if len(body) >= nv else 0), 0)}",
                              path=path, line=int(lines[-1]) + 1)

    def region(a, b):
        return data[starts[body[a]] : ends[body[b - 1]]] if b > a else b""

    def numbers(a, b, what):
        buf = region(a, b)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                return np.fromstring(buf, dtype=np.float64, sep=" ") if buf.strip() else np.zeros(0)
        except (ValueError, DeprecationWarning):
            for j in range(a, b):
                for tok in data[starts[body[j]] : ends[body[j]]].split():
                    try:
                        float(tok)
                    except ValueError:
                        raise MeshFormatError(f"bad token {tok.decode('latin-1')!r} in OFF {what}", path=path,
                                              line=int(body[j]) + 1) from None
            raise MeshFormatError(f"bad OFF {what}", path=path) from None

    vc = counts[body[:nv]]
    if nv and (vc != vc[0]).any() or (nv and vc[0] < 3):
        j = int(np.flatnonzero(vc != vc[0])[0]) if (vc != vc[0]).any() else 0
        raise MeshFormatError(f"OFF vertex line with {int(vc[j])} numbers (expected {int(vc[0])} >= 3)",
                              path=path, line=int(body[j]) + 1)
    w = int(vc[0]) if nv else 3
    v = numbers(0, nv, "vertices").reshape(nv, w)
    pts = v[:, :3]
    pd = {}
    extra = v[:, 3:]
    if "N" in head and extra.shape[1] >= 3:
        pd["normal"], extra = extra[:, :3], extra[:, 3:]
    if "C" in head and extra.shape[1] in (3, 4):
        pd["color"], extra = extra, extra[:, :0]
    if "ST" in head and extra.shape[1] >= 2:
        pd["uv"] = extra[:, :2]
    fc = counts[body[nv : nv + nf]]
    f = numbers(nv, nv + nf, "faces")
    off = np.concatenate([[0], np.cumsum(fc)[:-1]]).astype(np.int64)
    k = f[off]
    bad = (k < 3) | (k + 1 > fc) | (k != np.round(k))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise MeshFormatError(f"OFF face {j} has a bad vertex count {f[off[j]]:g}", path=path,
                              line=int(body[nv + j]) + 1)
    k = k.astype(np.int64)
    by_k = {}
    for kk in np.unique(k):
        sel = np.flatnonzero(k == kk)
        idx = f[off[sel, None] + 1 + np.arange(kk)]
        if (idx != np.round(idx)).any():
            j = int(sel[np.flatnonzero((idx != np.round(idx)).any(axis=1))[0]])
            raise MeshFormatError(f"OFF face {j} has a non-integer vertex index", path=path, line=int(body[nv + j]) + 1)
        by_k[int(kk)] = [idx.astype(np.int64)]
    tris, quads = _fan(by_k, path)
    return _build(path, pts, tris, quads, pd)


def _write_off(mesh: HybridMesh, path: str) -> None:
    pts = _meshio.points3(mesh.points)
    out = [f"OFF\n{len(pts)} {mesh.n_cells} 0\n", _format_rows(pts, "%.17g")]
    for b in mesh.cells:
        k = b.data.shape[1]
        out.append(_format_rows(np.column_stack([np.full(len(b), k), b.data]), "%d"))
    Path(path).write_text("".join(out), encoding="ascii")


# ------------------------------------------------------------ STL
_STL_DT = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])


def _read_stl(path: str) -> HybridMesh:
    raw = Path(path).read_bytes()
    tri = None
    if len(raw) >= 84:
        n = int(np.frombuffer(raw[80:84], "<u4")[0])
        if 84 + 50 * n == len(raw):
            tri = np.frombuffer(raw[84:], _STL_DT)["v"].astype(np.float64).reshape(-1, 3)
    if tri is None:
        if not raw.lstrip().lower().startswith(b"solid"):
            raise MeshFormatError("not an STL file (neither binary with a matching size nor ASCII 'solid')",
                                  path=path, line=1)
        nfacet = len(re.findall(rb"\bendfacet\b", raw))
        nvert = len(re.findall(rb"\bvertex\b", raw))
        body = re.sub(rb"(?im)^\s*(solid|facet|outer|endloop|endfacet|endsolid)\b[^\n]*$", b"", raw)
        body = re.sub(rb"\bvertex\b", b"", body)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                v = np.fromstring(body, dtype=np.float64, sep=" ") if body.strip() else np.zeros(0)
        except (ValueError, DeprecationWarning):
            raise MeshFormatError("malformed ASCII STL (bad vertex coordinates)", path=path) from None
        if nvert != 3 * nfacet or v.size != 9 * nfacet:
            raise MeshFormatError(f"malformed or truncated ASCII STL: {nfacet} facets, {nvert} vertices, "
                                  f"{v.size} coordinates", path=path)
        tri = v.reshape(-1, 3)
    if not len(tri):
        raise MeshFormatError("no triangles in the STL file", path=path)
    # merge identical coordinates, in first-occurrence order
    key = np.ascontiguousarray(tri).view(np.dtype((np.void, 24))).ravel()
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    pts = tri[first[order]]
    conn = rank[inv.ravel()].reshape(-1, 3)
    return _build(path, pts, [conn], [], {})


def _write_stl(mesh: HybridMesh, path: str) -> None:
    pts = _meshio.points3(mesh.points)
    tris = [b.data for b in mesh.cells if b.type == "triangle"]
    quads = [b.data for b in mesh.cells if b.type == "quad"]
    if quads:
        q = np.concatenate(quads)
        warnings.warn(f"STL holds triangles only: {len(q)} quads split into two triangles each",
                      stacklevel=3)
        tris.append(np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3))
    t = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
    p = pts[t]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    rec = np.zeros(len(t), _STL_DT)
    rec["n"] = nrm
    rec["v"] = p
    head = b"binary STL written by metriccoarsen".ljust(80, b" ")
    Path(path).write_bytes(head + np.array([len(t)], "<u4").tobytes() + rec.tobytes())


# ------------------------------------------------------------ dispatch
def read(path) -> HybridMesh:
    """Read a surface ``.obj``, ``.ply``, ``.off`` or ``.stl`` file (module docstring)."""
    path = str(path)
    ext = _ext(path)
    if ext == ".off":
        return _read_off(path)
    if ext == ".stl":
        return _read_stl(path)
    return _read_meshio(path, ext[1:])


def write(mesh: HybridMesh, path) -> None:
    """Write a surface mesh by extension (triangles and quads; STL triangulates quads)."""
    path = str(path)
    if mesh.dim != 2:
        raise MeshFormatError(f"surface formats hold 2D cells only; this mesh is {mesh.dim}D", path=path)
    ext = _ext(path)
    if ext == ".off":
        return _write_off(mesh, path)
    if ext == ".stl":
        return _write_stl(mesh, path)
    return _write_meshio(mesh, path, ext[1:])
