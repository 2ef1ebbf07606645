"""The hybrid mesh model.

A :class:`HybridMesh` is points plus homogeneous blocks of cells (one
:class:`CellBlock` per meshio cell type), as in meshio, with two additions that
coarsening needs and meshio loses: tagged boundary facets (lines in 2D,
triangles and quads in 3D) and named zones with their original ids.

* ``points``: (N, 2) or (N, 3) float64, read-only.
* ``cells``: tuple of CellBlock, the *volume* cells (topological dimension
  ``dim``: 2 for triangles/quads, 3 for tets/hexes/wedges/pyramids). Global cell
  index = position in the concatenation of the blocks.
* ``facets``: tuple of CellBlock, the tagged boundary facets.
* ``cell_zone`` / ``facet_zone``: tuple of (n_block,) int64 arrays aligned with
  ``cells`` / ``facets``: the zone id of each cell / facet.
* ``zones``: tuple of :class:`Zone` (name, kind ``'cell'`` or ``'boundary'``, id,
  and a free ``meta`` dict, e.g. the Fluent zone type ``'wall'``).
* ``point_data``: dict of (N, ...) arrays; ``cell_data``: dict name -> tuple of
  per-block arrays.

Arrays are made read-only on construction; derived topology lives in
:mod:`metriccoarsen.model.topology` and is cached on the instance (``mesh.cache``), so
treat a mesh as immutable and build a new one to change it
(:meth:`HybridMesh.replace`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from . import cells as C
from .errors import InvalidMeshError


_KERNEL_MIN_ROWS = 65536  # from here on the repeated-node check is one compiled pass


def _repeated_node_rows(data: np.ndarray):
    """Mask (m,) of the rows of ``data`` (m, k) with a repeated node, or None when
    there is none: every pair of columns compared (k <= 8, so at most 28 (m,)
    comparisons, cheaper than sorting the rows); large blocks in one
    compiled pass over the rows (:mod:`._mesh_jit`, the same mask)."""
    if len(data) >= _KERNEL_MIN_ROWS and data.dtype == np.int64:
        from . import _mesh_jit

        rep, count = _mesh_jit.repeated_node_rows(np.ascontiguousarray(data))
        return rep if count else None
    k = data.shape[1]
    cols = [data[:, i] for i in range(k)]
    rep = None
    for i in range(k):
        for j in range(i + 1, k):
            e = cols[i] == cols[j]
            rep = e if rep is None else (rep | e)
    return rep if rep is not None and rep.any() else None


def _distinct_ids(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of an int array of zone ids (bincount when the ids
    are small non-negative integers, as they are: no sort of the whole array)."""
    if len(a) == 0:
        return a[:0]
    lo, hi = int(a.min()), int(a.max())
    if lo >= 0 and hi < 1 << 20:
        return np.flatnonzero(np.bincount(a, minlength=hi + 1))
    return np.unique(a)


def _frozen(a: np.ndarray) -> np.ndarray:
    # copy writeable input so neither the caller nor we can change the other's array
    a = np.ascontiguousarray(a)
    if a.flags.writeable:
        a = a.copy()
        a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CellBlock:
    """A homogeneous block of cells.

    Parameters
    ----------
    type : str
        meshio cell-type name (``'triangle'``, ``'quad'``, ``'tetra'``, ...).
    data : (n, k) int64
        node indices, k = nodes of the type, VTK local order.
    """

    type: str
    data: np.ndarray

    def __post_init__(self):
        C.check_type(self.type)
        d = np.asarray(self.data)
        if d.size == 0:
            d = d.reshape(0, C.NUM_NODES[self.type])
        if d.ndim != 2 or d.shape[1] != C.NUM_NODES[self.type]:
            raise InvalidMeshError(
                f"{self.type} block must have shape (n, {C.NUM_NODES[self.type]}), got {d.shape}"
            )
        object.__setattr__(self, "data", _frozen(d.astype(np.int64, copy=False)))

    def __len__(self) -> int:
        return len(self.data)

    @property
    def dim(self) -> int:
        return C.CELL_DIM[self.type]


@dataclass(frozen=True)
class Zone:
    """A named zone: a group of cells (``kind='cell'``) or of boundary facets
    (``kind='boundary'``), with its name and id as in the file."""

    name: str
    kind: str
    id: int
    meta: Mapping[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        if self.kind not in ("cell", "boundary"):
            raise InvalidMeshError(f"zone {self.name!r}: kind must be 'cell' or 'boundary', got {self.kind!r}")


def _as_blocks(blocks) -> tuple[CellBlock, ...]:
    out = []
    if isinstance(blocks, Mapping):
        blocks = list(blocks.items())
    for b in blocks:
        if isinstance(b, CellBlock):
            out.append(b)
        else:
            t, d = b
            out.append(CellBlock(t, d))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class HybridMesh:
    """Points, volume cell blocks, tagged boundary facets and named zones.

    Build with keyword arguments; blocks may be given as CellBlock or as
    ``(type, array)`` pairs or a ``{type: array}`` dict. Missing zone arrays
    default to one cell zone ``fluid`` (id 0) / no boundary zones. The
    constructor validates shapes, index ranges, finite coordinates and repeated
    nodes (:class:`InvalidMeshError`, naming the block and element).
    """

    points: np.ndarray
    cells: tuple = ()
    facets: tuple = ()
    cell_zone: tuple = ()
    facet_zone: tuple = ()
    zones: tuple = ()
    point_data: Mapping[str, np.ndarray] = field(default_factory=dict)
    cell_data: Mapping[str, tuple] = field(default_factory=dict)
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise InvalidMeshError(f"points must have shape (N, 2) or (N, 3), got {pts.shape}")
        if len(pts) == 0:
            raise InvalidMeshError("empty mesh: no points")
        bad = ~np.isfinite(pts).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidMeshError(f"point {i} has a non-finite coordinate {pts[i].tolist()} ({int(bad.sum())} such points)")
        object.__setattr__(self, "points", _frozen(pts))
        cells = _as_blocks(self.cells)
        facets = _as_blocks(self.facets)
        if not cells or sum(len(b) for b in cells) == 0:
            raise InvalidMeshError("empty mesh: no cells")
        dims = {b.dim for b in cells if len(b)}
        if len(dims) != 1:
            raise InvalidMeshError(
                f"volume cells of mixed dimension {sorted(dims)}: {[b.type for b in cells]}"
            )
        dim = dims.pop()
        if dim < 2:
            raise InvalidMeshError(f"volume cells must be 2D or 3D, got {[b.type for b in cells]}")
        if dim > pts.shape[1]:
            raise InvalidMeshError(f"{dim}D cells need 3D points, got {pts.shape[1]}D points")
        for b in facets:
            if b.dim != dim - 1:
                raise InvalidMeshError(f"boundary facets of a {dim}D mesh must be {dim - 1}D, got {b.type!r}")
        n = len(pts)
        for kind, blocks in (("cell", cells), ("facet", facets)):
            for b in blocks:
                if len(b) == 0:
                    continue
                lo, hi = int(b.data.min()), int(b.data.max())
                if lo < 0 or hi >= n:
                    row = int(np.flatnonzero(((b.data < 0) | (b.data >= n)).any(axis=1))[0])
                    raise InvalidMeshError(
                        f"{b.type} {kind} {row} has node index out of range [0, {n}): {b.data[row].tolist()}"
                    )
                rep = _repeated_node_rows(b.data)
                if rep is not None:
                    row = int(np.flatnonzero(rep)[0])
                    raise InvalidMeshError(
                        f"{b.type} {kind} {row} has a repeated node: {b.data[row].tolist()} ({int(rep.sum())} such)"
                    )
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "facets", facets)
        # zones
        zones = tuple(self.zones)
        cz = tuple(self.cell_zone)
        fz = tuple(self.facet_zone)
        if not cz:
            cz = tuple(np.zeros(len(b), np.int64) for b in cells)
            if not any(z.kind == "cell" for z in zones):
                zid = 0 if not zones else max(z.id for z in zones) + 1
                zones = zones + (Zone("fluid", "cell", zid),)
                cz = tuple(np.full(len(b), zid, np.int64) for b in cells)
        if not fz:
            fz = tuple(np.zeros(len(b), np.int64) for b in facets)
            if facets and not any(z.kind == "boundary" for z in zones):
                zid = max(z.id for z in zones) + 1
                zones = zones + (Zone(f"zone_{zid}", "boundary", zid),)
                fz = tuple(np.full(len(b), zid, np.int64) for b in facets)
        if len(cz) != len(cells) or any(len(z) != len(b) for z, b in zip(cz, cells)):
            raise InvalidMeshError("cell_zone must have one array per cell block, one entry per cell")
        if len(fz) != len(facets) or any(len(z) != len(b) for z, b in zip(fz, facets)):
            raise InvalidMeshError("facet_zone must have one array per facet block, one entry per facet")
        ids = [z.id for z in zones]
        if len(set(ids)) != len(ids):
            raise InvalidMeshError(f"zone ids are not unique: {ids}")
        names = [z.name for z in zones]
        if len(set(names)) != len(names):
            raise InvalidMeshError(f"zone names are not unique: {names}")
        known_c = {z.id for z in zones if z.kind == "cell"}
        known_f = {z.id for z in zones if z.kind == "boundary"}
        for arrs, known, what in ((cz, known_c, "cell"), (fz, known_f, "boundary")):
            for a in arrs:
                u = _distinct_ids(np.asarray(a))
                missing = set(u.tolist()) - known
                if missing:
                    raise InvalidMeshError(f"{what} zone ids {sorted(missing)} have no {what} zone")
        object.__setattr__(self, "cell_zone", tuple(_frozen(np.asarray(a, np.int64)) for a in cz))
        object.__setattr__(self, "facet_zone", tuple(_frozen(np.asarray(a, np.int64)) for a in fz))
        object.__setattr__(self, "zones", zones)
        pd = {}
        for k, v in dict(self.point_data).items():
            v = np.asarray(v)
            if len(v) != n:
                raise InvalidMeshError(f"point data {k!r} has {len(v)} rows for {n} points")
            pd[k] = _frozen(v)
        object.__setattr__(self, "point_data", pd)
        cd = {}
        for k, v in dict(self.cell_data).items():
            v = tuple(np.asarray(a) for a in v)
            if len(v) != len(cells) or any(len(a) != len(b) for a, b in zip(v, cells)):
                raise InvalidMeshError(f"cell data {k!r} is not aligned with the cell blocks")
            cd[k] = tuple(_frozen(a) for a in v)
        object.__setattr__(self, "cell_data", cd)

    # ------------------------------------------------------------------ basics
    @property
    def dim(self) -> int:
        """Topological dimension of the volume cells (2 or 3)."""
        return self.cells[0].dim if len(self.cells[0]) else next(b.dim for b in self.cells if len(b))

    @property
    def gdim(self) -> int:
        """Dimension of the embedding space (columns of ``points``)."""
        return self.points.shape[1]

    @property
    def is_surface(self) -> bool:
        """True for 2D cells embedded in 3D with a non-planar (or non z=const) surface."""
        if self.dim != 2 or self.gdim != 3:
            return False
        z = self.points[:, 2]
        return bool(np.ptp(z) > 1e-12 * max(1.0, float(np.ptp(self.points[:, :2]))))

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_cells(self) -> int:
        return int(sum(len(b) for b in self.cells))

    @property
    def n_facets(self) -> int:
        return int(sum(len(b) for b in self.facets))

    def cell_counts(self) -> dict[str, int]:
        """``{type: count}`` of the volume cells (types with zero cells left out)."""
        out: dict[str, int] = {}
        for b in self.cells:
            if len(b):
                out[b.type] = out.get(b.type, 0) + len(b)
        return out

    def facet_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for b in self.facets:
            if len(b):
                out[b.type] = out.get(b.type, 0) + len(b)
        return out

    def zone(self, name: str) -> Zone:
        for z in self.zones:
            if z.name == name:
                return z
        raise KeyError(name)

    def zone_counts(self) -> dict[str, dict]:
        """``{name: {'kind': ..., 'cells'|'faces': count}}`` as in ``info --json``."""
        out = {}
        for z in self.zones:
            if z.kind == "cell":
                n = int(sum(int((a == z.id).sum()) for a in self.cell_zone))
                out[z.name] = {"kind": "cell", "cells": n}
            else:
                n = int(sum(int((a == z.id).sum()) for a in self.facet_zone))
                out[z.name] = {"kind": "boundary", "faces": n}
        return out

    def block(self, cell_type: str) -> np.ndarray:
        """All volume cells of one type as one (n, k) array (empty if none)."""
        parts = [b.data for b in self.cells if b.type == cell_type]
        if not parts:
            return np.zeros((0, C.NUM_NODES[cell_type]), np.int64)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def replace(self, **changes) -> "HybridMesh":
        """A new mesh with some fields replaced (caches are not carried over)."""
        changes.setdefault("cache", {})
        return dataclasses.replace(self, **changes)

    def fingerprint(self) -> str:
        """A hash of every array and name: equal fingerprints mean equal meshes."""
        import hashlib

        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.points).tobytes())
        for blocks, zs in ((self.cells, self.cell_zone), (self.facets, self.facet_zone)):
            for b, z in zip(blocks, zs):
                h.update(b.type.encode())
                h.update(b.data.tobytes())
                h.update(z.tobytes())
        for z in self.zones:
            h.update(f"{z.name}|{z.kind}|{z.id}".encode())
        for k in sorted(self.point_data):
            h.update(k.encode())
            h.update(np.ascontiguousarray(self.point_data[k]).tobytes())
        return h.hexdigest()

    def __repr__(self) -> str:
        return (
            f"HybridMesh(dim={self.dim}, points={self.n_points}, cells={self.cell_counts()}, "
            f"facets={self.facet_counts()}, zones={[z.name for z in self.zones]})"
        )


def merge_blocks(blocks: Iterable[CellBlock], zones: Iterable[np.ndarray]):
    """Concatenate blocks of the same type, in TYPE_ORDER; returns (blocks, zone arrays)."""
    by: dict[str, list] = {}
    bz: dict[str, list] = {}
    for b, z in zip(blocks, zones):
        by.setdefault(b.type, []).append(b.data)
        bz.setdefault(b.type, []).append(np.asarray(z))
    out_b, out_z = [], []
    for t in C.TYPE_ORDER:
        if t in by:
            out_b.append(CellBlock(t, np.concatenate(by[t])))
            out_z.append(np.concatenate(bz[t]))
    return tuple(out_b), tuple(out_z)


def pack_blocks(blocks: Iterable[CellBlock], zones: Iterable[np.ndarray], n_points: int):
    """Blocks of several types in one padded table, rows in block order.

    Returns
    -------
    conn : (n, W) int64, W the most nodes of a block's type (unused columns
        hold the sentinel point ``n_points``).
    ctype : (n,) int8 type codes (``cells.TYPE_CODE``).
    zone : (n,) int64 zone ids.
    """
    blocks, zones = list(blocks), list(zones)
    W = max([C.NUM_NODES[b.type] for b in blocks], default=2)
    n = int(sum(len(b) for b in blocks))
    conn = np.full((n, W), n_points, np.int64)
    ctype = np.empty(n, np.int8)
    zone = np.empty(n, np.int64)
    o = 0
    for b, z in zip(blocks, zones):
        k = C.NUM_NODES[b.type]
        conn[o : o + len(b), :k] = b.data
        ctype[o : o + len(b)] = C.TYPE_CODE[b.type]
        zone[o : o + len(b)] = z
        o += len(b)
    return conn, ctype, zone
