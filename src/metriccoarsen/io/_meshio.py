"""Shared helpers for the meshio-based formats (VTU/VTK, Medit, OBJ, PLY).

meshio prints its warnings and errors to stderr (through ``rich``) and calls
``sys.exit(1)`` when no reader accepts a file; it also raises assorted
exceptions (``ReadError``, ``ValueError``, ``KeyError``, ``IndexError``...) on
malformed files. :func:`read_meshio` and :func:`write_meshio` silence the
printing (re-emitted as ``warnings.warn``), catch ``SystemExit`` and turn every
failure into :class:`MeshFormatError` naming the file.
"""

from __future__ import annotations

import contextlib
import io as _io
import re
import warnings

import numpy as np

from ..model import cells as C
from ..model.errors import MeshFormatError
from ..model.mesh import CellBlock

#: meshio cell types we keep (vertex cells are ignored)
KNOWN = set(C.TYPE_ORDER)


def _reemit(text: str, path: str, ignore=None) -> None:
    for ln in text.splitlines():
        ln = ln.strip()
        if ignore is not None and ignore.search(ln):
            continue
        if ln.startswith("Warning:"):
            warnings.warn(f"{path}: meshio: {ln[8:].strip()}", stacklevel=4)


def read_meshio(path: str, *, file_format: str | None = None, ignore: re.Pattern | None = None):
    """``meshio.read`` that never prints or exits; failures -> MeshFormatError(path=path).

    meshio's printed warnings are re-emitted with ``warnings.warn``, except those
    matching ``ignore``.
    """
    import meshio

    err = _io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
            m = meshio.read(path, file_format=file_format)
    except SystemExit:
        raise MeshFormatError(f"cannot read the file as {file_format or 'a mesh'} (meshio rejected it)",
                              path=path) from None
    except (MemoryError, KeyboardInterrupt):
        raise
    except Exception as e:  # meshio's ReadError, ValueError, KeyError, struct.error, zlib.error, ...
        msg = " ".join(str(e).split()) or type(e).__name__
        raise MeshFormatError(f"malformed {file_format or 'mesh'} file: {msg}", path=path) from None
    _reemit(err.getvalue(), path, ignore)
    return m


def write_meshio(m, path: str, *, file_format: str, ignore: re.Pattern | None = None, **kwargs) -> None:
    """``meshio.write`` without printing; its warnings become ``warnings.warn``."""
    import meshio

    err = _io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
        meshio.write(path, m, file_format=file_format, **kwargs)
    _reemit(err.getvalue(), path, ignore)


def split_by_dim(m, path: str):
    """Split meshio blocks into volume cells (top dimension) and facets (top-1).

    Returns ``(top, cells, facets)``; ``cells``/``facets`` are lists of
    ``(block_index, type, data (n, k) int64)``. Vertex cells and cells of lower
    dimension are left out; unknown types raise MeshFormatError.
    """
    blocks = []
    for i, cb in enumerate(m.cells):
        t = cb.type
        if t == "vertex":
            continue
        if t not in KNOWN:
            raise MeshFormatError(f"unsupported cell type {t!r} in block {i} "
                                  f"(supported: {', '.join(C.TYPE_ORDER)})", path=path)
        d = np.asarray(cb.data)
        if d.ndim != 2 or d.shape[1] != C.NUM_NODES[t]:
            raise MeshFormatError(f"{t} block {i} has shape {d.shape}", path=path)
        blocks.append((i, t, d.astype(np.int64)))
    if not blocks:
        raise MeshFormatError("no cells in the file", path=path)
    top = max(C.CELL_DIM[t] for _, t, _ in blocks)
    if top < 2:
        raise MeshFormatError("no 2D or 3D cells in the file (only lines/points)", path=path)
    n = len(m.points)
    for i, t, d in blocks:
        if len(d) and (d.min() < 0 or d.max() >= n):
            row = int(np.flatnonzero(((d < 0) | (d >= n)).any(axis=1))[0])
            raise MeshFormatError(f"{t} cell {row} of block {i} references node {d[row].tolist()} "
                                  f"outside [0, {n})", path=path)
    cells = [b for b in blocks if C.CELL_DIM[b[1]] == top]
    facets = [b for b in blocks if C.CELL_DIM[b[1]] == top - 1]
    return top, cells, facets


def merge_by_type(parts, per_block_arrays=()):
    """Concatenate ``(block_index, type, data)`` parts by type in TYPE_ORDER.

    ``per_block_arrays``: list of dict block_index -> (n, ...) array to merge the
    same way. Returns ``(blocks, [merged arrays per dict])``.
    """
    order = [t for t in C.TYPE_ORDER if any(p[1] == t for p in parts)]
    blocks = []
    merged = [[] for _ in per_block_arrays]
    for t in order:
        sel = [p for p in parts if p[1] == t]
        blocks.append(CellBlock(t, np.concatenate([p[2] for p in sel])))
        for k, arrs in enumerate(per_block_arrays):
            merged[k].append(np.concatenate([np.asarray(arrs[p[0]]) for p in sel]))
    return tuple(blocks), merged


def native(a) -> np.ndarray:
    """Array in native byte order (legacy VTK gives big-endian arrays)."""
    a = np.asarray(a)
    if a.dtype.byteorder not in ("=", "|"):
        a = a.astype(a.dtype.newbyteorder("="))
    return a


def points_for(coords: np.ndarray, top: int) -> np.ndarray:
    """(N, 2) points for a planar 2D mesh (top dim 2, all z == 0), else (N, 3)."""
    coords = np.asarray(coords, np.float64)
    if coords.shape[1] == 3 and top == 2 and not np.any(coords[:, 2]):
        return coords[:, :2]
    return coords


def points3(points: np.ndarray) -> np.ndarray:
    """Pad (N, 2) points with z = 0."""
    if points.shape[1] == 2:
        return np.column_stack([points, np.zeros(len(points))])
    return np.asarray(points)


_SAFE = re.compile(r"^[A-Za-z0-9_.:+-]+$")


def json_safe_meta(meta) -> dict:
    """The JSON-representable part of a zone's meta dict."""
    import json

    out = {}
    for k, v in dict(meta).items():
        try:
            json.dumps(v)
        except TypeError:
            continue
        out[str(k)] = v
    return out


def zones_from_tags(cell_tags, facet_tags, *, meta_key: str, cell_name=None):
    """Zones from integer tags per cell / facet (e.g. Medit refs, ``gmsh:physical``).

    ``cell_tags``/``facet_tags``: lists of (n_block,) int arrays. Cell zones get
    id = tag; boundary zones id = tag unless a cell zone already has it, then the
    next free id. Names ``zone_<tag>`` (``cell_name(tag)`` may override for
    cells); ``meta = {meta_key: tag}``. Returns ``(zones, cell_zone, facet_zone)``.
    """
    from ..model.mesh import Zone

    ct = sorted(set(np.unique(np.concatenate(cell_tags)).tolist())) if cell_tags else []
    ft = sorted(set(np.unique(np.concatenate(facet_tags)).tolist())) if facet_tags else []
    fresh = max([0] + ct + ft) + 1
    used, zones, names = set(), [], set()
    maps = []
    for tags, kind in ((ct, "cell"), (ft, "boundary")):
        mp = {}
        for t in tags:
            zid = t
            if zid in used:
                zid, fresh = fresh, fresh + 1
            used.add(zid)
            name = cell_name(t) if (kind == "cell" and cell_name) else f"zone_{t}"
            if name in names:
                name = f"{name}_{kind}"
            names.add(name)
            zones.append(Zone(name, kind, int(zid), {meta_key: int(t)}))
            mp[t] = zid
        maps.append(mp)

    def remap(arrs, mp):
        if not mp:
            return tuple(np.zeros(len(a), np.int64) for a in arrs)
        keys = np.array(sorted(mp), np.int64)
        vals = np.array([mp[k] for k in keys], np.int64)
        return tuple(vals[np.searchsorted(keys, np.asarray(a, np.int64))] for a in arrs)

    return tuple(zones), remap(cell_tags, maps[0]), remap(facet_tags, maps[1])


def tags_for_write(mesh, meta_key: str) -> dict[int, int]:
    """zone id -> integer tag for formats without names: ``meta[meta_key]`` when
    present and unique within the zone's kind, else the zone id."""
    out, used = {}, {"cell": set(), "boundary": set()}
    for z in mesh.zones:
        t = z.meta.get(meta_key)
        if not isinstance(t, (int, np.integer)) or int(t) in used[z.kind]:
            t = z.id
        out[z.id] = int(t)
        used[z.kind].add(int(t))
    return out
