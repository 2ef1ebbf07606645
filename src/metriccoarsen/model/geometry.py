"""Signed volumes and quality measures, vectorised per cell block.

Conventions are those of :mod:`metriccoarsen.model.cells`. For a 2D mesh, "signed
area" is the z component of the corner cross products, and "inverted" means a
sign opposite to the mesh's orientation (the sign of the total area of the
input, or the ``orientation`` given), as the contract says ("oriented as the
input"). Surface meshes (2D cells in 3D) have no sign: a cell counts as
inverted when a corner normal points against the cell's mean normal (a folded
quad) or its area is zero.
"""

from __future__ import annotations

import weakref

import numpy as np

from . import cells as C

#: blocks from this many cells on go through the compiled per-cell kernels of
#: :mod:`._geometry_jit` (bit for bit the same values; smaller blocks stay in numpy
#: and never import numba)
KERNEL_MIN_CELLS = 4096


def _kernels(points: np.ndarray, cell_type: str, conn: np.ndarray):
    """The :mod:`._geometry_jit` module if this block takes the compiled path, else None:
    a large float64 block of planar 2D cells (points (N, 2)) or 3D cells
    (points (N, 3)). The kernels check the node indices as they go and return
    None on one out of range, and the caller then takes the numpy path, so
    anything unusual keeps numpy's behaviour, errors included."""
    if len(conn) < KERNEL_MIN_CELLS or points.ndim != 2 or points.dtype != np.float64:
        return None
    if conn.ndim != 2 or conn.dtype.kind not in "iu" or conn.shape[1] != C.NUM_NODES[cell_type]:
        return None
    if points.shape[1] != (2 if C.CELL_DIM[cell_type] == 2 else 3) or C.CELL_DIM[cell_type] not in (2, 3):
        return None
    from . import _geometry_jit

    return _geometry_jit


def _compiled(name: str, points, cell_type, conn, *args):
    """The result of ``_geometry_jit.<name>(points, cell_type, conn, *args)``, or
    None where the numpy formulation must answer (small or unusual block, or
    a node index out of range)."""
    K = _kernels(points, cell_type, conn)
    return None if K is None else getattr(K, name)(points, cell_type, conn, *args)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, one component at a time (cheaper
    than ``np.cross`` on large (n, c, 3) arrays: no moved-axis copies)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


#: public name of the fast cross product (last axis of size 3, broadcasting)
cross3 = _cross


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def corner_dets(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Corner Jacobian determinants.

    points : (N, d) float64; conn : (n, k) int64.
    Returns (n, c) float64: one value per corner (``CORNERS[cell_type]``);
    positive for a valid cell. 2D cells in 2D give the z cross product; 2D cells
    in 3D give the dot of the corner normal with the cell's mean normal (>= 0).
    """
    r = _compiled("corner_dets", points, cell_type, conn)
    return r if r is not None else _corner_dets_np(points, cell_type, conn)


def _corner_dets_np(points, cell_type, conn):
    """:func:`corner_dets` in numpy over (n, c, 3) arrays (the reference formulation)."""
    cn = C.CORNERS[cell_type]
    p = points[conn]  # (n, k, d)
    k = p[:, cn[:, 0]]
    a = p[:, cn[:, 1]] - k
    b = p[:, cn[:, 2]] - k
    if C.CELL_DIM[cell_type] == 2:
        if points.shape[1] == 2:
            return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
        nrm = _cross(a, b)  # (n, c, 3)
        mean = nrm.sum(axis=1, keepdims=True)
        return _dot(nrm, mean) / np.maximum(np.sqrt(_dot(mean, mean)), 1e-300)
    c = p[:, cn[:, 3]] - k
    return _dot(_cross(a, b), c)


def signed_measure(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Signed area (2D) or volume (3D) of each cell, (n,) float64.

    2D polygons: shoelace formula. 3D cells: divergence theorem over the
    outward faces, each face split into triangles around its centroid (exact for
    planar faces, consistent for warped ones). Surfaces: unsigned area.
    """
    r = _compiled("signed_measure", points, cell_type, conn)
    return r if r is not None else _signed_measure_np(points, cell_type, conn)


def _signed_measure_np(points, cell_type, conn):
    """:func:`signed_measure` in numpy over (n, k, 3) arrays (the reference formulation)."""
    p = points[conn]
    if C.CELL_DIM[cell_type] == 2:
        q = np.roll(p, -1, axis=1)
        if points.shape[1] == 2:
            return 0.5 * (p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]).sum(axis=1)
        c = p.mean(axis=1, keepdims=True)
        return 0.5 * np.linalg.norm(_cross(p - c, q - c).sum(axis=1), axis=-1)
    vol = np.zeros(len(conn))
    for face in C.FACES[cell_type]:
        f = p[:, list(face)]  # (n, m, 3)
        m = f.mean(axis=1, keepdims=True)
        g = np.roll(f, -1, axis=1)
        # tet (origin-free form): sum over fan triangles (m, f_i, f_i+1) of m . (f_i x f_i+1) / 6
        vol += _dot(m, _cross(f, g)).sum(axis=1) / 6.0
    return vol


def sub_tet_volumes(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Signed volumes of the tets (cell centroid, face centroid, edge) of a 3D cell.

    (n, t) float64; all positive for a valid cell (the "any negative sub-tet"
    rule). Together with the corner Jacobians this catches folded faces that a
    total volume hides.
    """
    p = points[conn]
    cc = p.mean(axis=1)
    out = []
    for face in C.FACES[cell_type]:
        f = p[:, list(face)]
        m = f.mean(axis=1)
        g = np.roll(f, -1, axis=1)
        # tet (cc, m, f_i, f_i+1) with outward (m, f_i, f_i+1): volume = det(f_i - m, f_i+1 - m, cc - m)/6 < 0
        a = f - m[:, None]
        b = g - m[:, None]
        c = (cc - m)[:, None]
        out.append(-_dot(_cross(a, b), c) / 6.0)
    return np.concatenate(out, axis=1)


def edge_lengths(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """(n, e) float64 lengths of the local edges."""
    e = C.EDGES[cell_type]
    p = points[conn]
    return np.linalg.norm(p[:, e[:, 1]] - p[:, e[:, 0]], axis=-1)


def scaled_jacobian(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Minimum over corners of det / product of the corner's edge lengths, (n,).

    1 for right-angled corners, 0 for degenerate, negative for inverted; for
    triangles and tets the value is normalised so that the equilateral cell
    gives 1.
    """
    return _scaled_from_dets(points, cell_type, conn, corner_dets(points, cell_type, conn))


def _scaled_from_dets(points, cell_type, conn, dets):
    cn = C.CORNERS[cell_type]
    p = points[conn]
    k = p[:, cn[:, 0]]
    lens = [np.linalg.norm(p[:, cn[:, j]] - k, axis=-1) for j in range(1, cn.shape[1])]
    denom = np.prod(lens, axis=0)
    sj = dets / np.maximum(denom, 1e-300)
    if cell_type == "triangle":
        sj = sj * (2.0 / np.sqrt(3.0))
    elif cell_type == "tetra":
        sj = sj * np.sqrt(2.0)
    return sj.min(axis=1)


def aspect_ratio(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Longest over shortest edge, (n,)."""
    L = edge_lengths(points, cell_type, conn)
    return L.max(axis=1) / np.maximum(L.min(axis=1), 1e-300)


def min_angle_deg(points: np.ndarray, cell_type: str, conn: np.ndarray) -> np.ndarray:
    """Smallest corner angle of 2D cells (triangles, quads), degrees, (n,)."""
    cn = C.CORNERS[cell_type]
    p = points[conn]
    k = p[:, cn[:, 0]]
    a = p[:, cn[:, 1]] - k
    b = p[:, cn[:, 2]] - k
    cos = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1, 1))).min(axis=1)


#: per mesh (by identity; mesh arrays are read-only): the (signed, absolute)
#: sums of :func:`signed_measure` of its non-empty blocks
_MEASURE_SUMS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _cached_sums(mesh):
    try:
        return _MEASURE_SUMS.get(mesh)
    except TypeError:  # not weak-referenceable: no cache
        return None


def _store_sums(mesh, sums: tuple) -> tuple:
    try:
        _MEASURE_SUMS[mesh] = sums
    except TypeError:
        pass
    return sums


def _sums_of(v: np.ndarray) -> tuple:
    """(signed sum, absolute sum) of a block's (n,) signed measures."""
    return float(v.sum()), float(abs(v).sum())


def block_measure_sums(mesh) -> tuple:
    """((signed sum, absolute sum) of :func:`signed_measure`, as Python floats)
    per non-empty cell block of ``mesh``, computed once per mesh object
    (``mesh_orientation``, ``quality_summary``'s compiled pass and
    :func:`total_measure` of the same mesh share them)."""
    sums = _cached_sums(mesh)
    if sums is None:
        sums = _store_sums(mesh, tuple(_sums_of(signed_measure(mesh.points, b.type, b.data))
                                       for b in mesh.cells if len(b)))
    return sums


def total_measure(mesh) -> float:
    """Sum of the cells' absolute areas / volumes, block by block (from
    :func:`block_measure_sums`: once per mesh object)."""
    return float(sum(a for _, a in block_measure_sums(mesh)))


def mesh_orientation(mesh) -> float:
    """+1 or -1: the sign of the total signed area of a planar 2D mesh (1 in 3D)."""
    if mesh.dim == 3 or mesh.gdim == 3:
        return 1.0
    tot = sum(s for s, _ in block_measure_sums(mesh))
    return 1.0 if tot >= 0 else -1.0


def inverted_mask(points: np.ndarray, cell_type: str, conn: np.ndarray, orientation: float = 1.0) -> np.ndarray:
    """(n,) bool: cells with a non-positive corner Jacobian (times ``orientation``),
    or, for 3D cells, any non-positive sub-tet. Large planar 2D and 3D blocks
    take the flag of the compiled quality pass (``_geometry_jit.block_quality``)."""
    r = _compiled("block_quality", points, cell_type, conn, orientation, _quality_scale(cell_type))
    if r is not None:
        return r[0]
    d = corner_dets(points, cell_type, conn) * orientation
    bad = (d <= 0).any(axis=1)
    if C.CELL_DIM[cell_type] == 3 and cell_type != "tetra":
        bad |= (sub_tet_volumes(points, cell_type, conn) <= 0).any(axis=1)
    return bad


def quality_summary(mesh, orientation: float | None = None) -> dict:
    """``inverted_cells``, ``min_scaled_jacobian``, ``max_aspect_ratio`` of a mesh
    (2D: inverted relative to ``orientation``, default the mesh's own).

    When every block takes the compiled path and the mesh's measures are not
    known yet, the same pass also yields them (kept for
    :func:`block_measure_sums`: ``info`` of a level and its lost volume share
    one pass over the cells).
    """
    if orientation is None:
        orientation = mesh_orientation(mesh)
    o = orientation if mesh.gdim == 2 else 1.0
    blocks = [b for b in mesh.cells if len(b)]
    fused = _cached_sums(mesh) is None and all(_kernels(mesh.points, b.type, b.data) is not None for b in blocks)
    inv, msj, mar, sums = 0, np.inf, 0.0, []
    for b in blocks:
        r = _compiled("block_quality", mesh.points, b.type, b.data, o, _quality_scale(b.type), True) if fused else None
        if r is None:
            fused = False
            i, sj, ar = _block_quality(mesh.points, b.type, b.data, o)
        else:
            i, sj, ar = _reduce_quality(*r[:3])
            sums.append(_sums_of(r[3]))
        inv += i
        msj = min(msj, sj)
        mar = max(mar, ar)
    if fused:
        _store_sums(mesh, tuple(sums))
    return {"inverted_cells": inv, "min_scaled_jacobian": msj, "max_aspect_ratio": mar}


#: node permutation that mirrors a cell (reverses its orientation)
MIRROR = {
    "triangle": [0, 2, 1],
    "quad": [0, 3, 2, 1],
    "tetra": [0, 2, 1, 3],
    "pyramid": [0, 3, 2, 1, 4],
    "wedge": [0, 2, 1, 3, 5, 4],
    "hexahedron": [0, 3, 2, 1, 4, 7, 6, 5],
}


def reorient_mirrored(mesh, orientation: float | None = None):
    """Flip the node order of mirrored cells (as SU2 does on loading,
    REORIENT_ELEMENTS), leaving folded cells as they are.

    Mirrored and folded cells are told apart by their neighbours
    (:mod:`.orientation`): a cell of negative measure whose node order has the
    hand of the cells around it is folded, and flipping it would only hide
    the overlap. Planar 2D meshes measure against ``orientation`` (default:
    the mesh's majority sign). Surfaces are returned unchanged. Returns
    (mesh, n_flipped).
    """
    from .mesh import CellBlock
    from .orientation import mirrored_cells

    if mesh.dim == 2 and mesh.gdim == 3:
        return mesh, 0
    if orientation is None:
        orientation = mesh_orientation(mesh)
    blocks, n = [], 0
    for b, flip in zip(mesh.cells, mirrored_cells(mesh, orientation)):
        d = b.data
        if flip.any():
            d = d.copy()
            d[flip] = d[flip][:, MIRROR[b.type]]
            n += int(flip.sum())
        blocks.append(CellBlock(b.type, d))
    return (mesh.replace(cells=tuple(blocks)) if n else mesh), n


def _quality_scale(cell_type: str) -> float:
    """Factor making the equilateral triangle / regular tet's scaled Jacobian 1."""
    return 2.0 / np.sqrt(3.0) if cell_type == "triangle" else (np.sqrt(2.0) if cell_type == "tetra" else 1.0)


def _block_quality(points, cell_type, conn, orientation, chunk=131072):
    """(inverted count, min scaled Jacobian, max aspect ratio) of one block.

    Large planar 2D and 3D blocks: per-cell values from one compiled pass
    (``_geometry_jit.block_quality``, the operations of :func:`_block_quality_np`),
    reduced over the same chunks as there (so NaN, which a chunk's min / max
    propagates and the running Python min / max then skips, acts alike).
    """
    r = _compiled("block_quality", points, cell_type, conn, orientation, _quality_scale(cell_type))
    if r is None:
        return _block_quality_np(points, cell_type, conn, orientation, chunk)
    return _reduce_quality(*r, chunk=chunk)


def _reduce_quality(inv, sj, ar, chunk=131072):
    """(count, min, max) of per-cell (inverted, scaled Jacobian, aspect ratio),
    chunk by chunk as :func:`_block_quality_np` (a chunk's NaN min / max is
    skipped by the running Python min / max)."""
    msj, mar = np.inf, 0.0
    for s in range(0, len(sj), chunk):
        msj = min(msj, float(sj[s:s + chunk].min()))
        mar = max(mar, float(ar[s:s + chunk].max()))
    return int(inv.sum()), msj, mar


def _block_quality_np(points, cell_type, conn, orientation, chunk=131072):
    """:func:`_block_quality` in numpy (the reference formulation), chunk by chunk."""
    inv, msj, mar = 0, np.inf, 0.0
    for s in range(0, len(conn), chunk):
        bad, sj, ar = _cells_quality_np(points, cell_type, conn[s:s + chunk], orientation)
        inv += int(bad.sum())
        msj = min(msj, float(sj.min()))
        mar = max(mar, float(ar.max()))
    return inv, msj, mar


def _cells_quality_np(points, cell_type, c, orientation):
    """Per cell of ``c`` (m, k): (inverted (m,) bool, scaled Jacobian (m,),
    aspect ratio (m,)), with per-corner / per-face loops over small (m, 3)
    arrays (the reference formulation of ``_geometry_jit.block_quality``)."""
    cn = C.CORNERS[cell_type]
    dim = C.CELL_DIM[cell_type]
    E = C.EDGES[cell_type]
    scale = _quality_scale(cell_type)
    planar = points.shape[1] == 2
    P = [points[c[:, j]] for j in range(c.shape[1])]  # k arrays (m, g)
    n = len(c)
    bad = np.zeros(n, bool)
    sj = np.full(n, np.inf)
    if dim == 2 and not planar:
        dets = corner_dets(points, cell_type, c)
        bad = (dets <= 0).any(axis=1)
        sj = _scaled_from_dets(points, cell_type, c, dets)
    else:
        for row in cn:
            k = P[row[0]]
            a = P[row[1]] - k
            b = P[row[2]] - k
            if dim == 2:
                d = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) * orientation
                den = np.sqrt((a * a).sum(1) * (b * b).sum(1))
            else:
                e = P[row[3]] - k
                d = (_cross(a, b) * e).sum(1) * orientation
                den = np.sqrt((a * a).sum(1) * (b * b).sum(1) * (e * e).sum(1))
            bad |= d <= 0
            np.minimum(sj, d / np.maximum(den, 1e-300), out=sj)
        sj = sj * scale
        if dim == 3 and cell_type != "tetra":
            # sub-tets (cell centroid, face centroid, face edge): (a x b) . (cc - m) < 0 when valid
            cc = sum(P) / len(P)
            for face in C.FACES[cell_type]:
                m = sum(P[j] for j in face) / len(face)
                w = cc - m
                for i in range(len(face)):
                    a = P[face[i]] - m
                    b = P[face[(i + 1) % len(face)]] - m
                    bad |= (_cross(a, b) * w).sum(1) >= 0
    lmin = np.full(n, np.inf)
    lmax = np.zeros(n)
    for i, j in E:
        L = np.sqrt(((P[j] - P[i]) ** 2).sum(1))
        np.minimum(lmin, L, out=lmin)
        np.maximum(lmax, L, out=lmax)
    return bad, sj, lmax / np.maximum(lmin, 1e-300)
