"""Compiled per-cell kernels of :mod:`metriccoarsen.model.geometry` (numba, ``cache=True``).

Each kernel walks the cells of one block once, gathers the cell's nodes into a
small scratch array and computes its measures there, so no ``(n, c, 3)``
temporaries are built. The floating-point operations, and their order, are
those of the numpy formulations in :mod:`metriccoarsen.model.geometry`, so the
per-cell values are bit for bit the same, signed zeros and NaN included: numpy
sums a last axis shorter than 8, and a middle axis, left to right starting
from +0.0 (``((0.0 + x0) + x1) + x2``: a sum of -0.0 is +0.0), while the
explicit ``a0 * b0 + a1 * b1 + a2 * b2`` of ``geometry._dot`` has no leading
zero; ``np.minimum`` / ``np.maximum`` return their second argument on ties and
propagate NaN. The reductions over cells stay in numpy.
``tests/model/test_geometry_jit.py`` pins every kernel against the numpy
formulation.

Local tables (plain int64 arrays, see :func:`tables`): ``corners`` (c, 3|4) as
``cells.CORNERS``; ``faces`` (f, 4) local face nodes with ``fsize`` (f,) of
them used (``cells.FACES``); ``edges`` (e, 2) as ``cells.EDGES``.

This module imports numba, which takes a noticeable moment: geometry imports it
on first use, for blocks large enough to pay for it.
"""

from __future__ import annotations

import numba
import numpy as np

from . import cells as C
from ._shared_jit import INLINE, JIT

_tables = {}

_inline = numba.njit(**INLINE)
_kernel = numba.njit(**JIT)


def tables(cell_type: str):
    """(corners (c, 3|4), faces (f, 4), fsize (f,), edges (e, 2)) int64 tables of a cell type."""
    t = _tables.get(cell_type)
    if t is None:
        fl = C.FACES[cell_type] if C.CELL_DIM[cell_type] == 3 else []
        faces = np.zeros((max(len(fl), 1), 4), np.int64)
        fsize = np.zeros(max(len(fl), 1), np.int64)
        for j, f in enumerate(fl):
            faces[j, : len(f)] = f
            fsize[j] = len(f)
        if not fl:
            fsize = fsize[:0]
        t = (np.ascontiguousarray(C.CORNERS[cell_type], np.int64), faces, fsize,
             np.ascontiguousarray(C.EDGES[cell_type], np.int64))
        _tables[cell_type] = t
    return t


# ---------------------------------------------------------------- inline helpers
# P is the (k, g) scratch array of one cell's node coordinates.


@_inline
def _gather(points, conn, i, P):  # pragma: no cover - compiled
    """P[j] = points[conn[i, j]] for the k nodes of cell i; False (and nothing
    read) if a node index is out of [0, N): the caller then stops, and the
    wrapper returns None so that geometry falls back to numpy's behaviour."""
    g = points.shape[1]
    N = points.shape[0]
    for j in range(conn.shape[1]):
        q = conn[i, j]
        if q < 0 or q >= N:
            return False
        for x in range(g):
            P[j, x] = points[q, x]
    return True


@_inline
def _nmin(a, b):  # pragma: no cover - compiled
    """np.minimum(a, b): NaN if either is NaN, b on ties."""
    if a != a:
        return a
    return a if a < b else b


@_inline
def _nmax(a, b):  # pragma: no cover - compiled
    """np.maximum(a, b): NaN if either is NaN, b on ties."""
    if a != a:
        return a
    return a if a > b else b


@_inline
def _det3(P, r0, r1, r2, r3):  # pragma: no cover - compiled
    """(a x b) . c with a, b, c = P[r1], P[r2], P[r3] - P[r0] (corner_dets' order)."""
    kx, ky, kz = P[r0, 0], P[r0, 1], P[r0, 2]
    ax, ay, az = P[r1, 0] - kx, P[r1, 1] - ky, P[r1, 2] - kz
    bx, by, bz = P[r2, 0] - kx, P[r2, 1] - ky, P[r2, 2] - kz
    cx, cy, cz = P[r3, 0] - kx, P[r3, 1] - ky, P[r3, 2] - kz
    return (ay * bz - az * by) * cx + (az * bx - ax * bz) * cy + (ax * by - ay * bx) * cz


@_inline
def _det2(P, r0, r1, r2):  # pragma: no cover - compiled
    """z of (P[r1] - P[r0]) x (P[r2] - P[r0])."""
    ax, ay = P[r1, 0] - P[r0, 0], P[r1, 1] - P[r0, 1]
    bx, by = P[r2, 0] - P[r0, 0], P[r2, 1] - P[r0, 1]
    return ax * by - ay * bx


@_inline
def _corner_sj(P, corners, c, orient):  # pragma: no cover - compiled
    """(oriented determinant, determinant / edge-length product) of corner c,
    as geometry._block_quality: d * orient and d * orient / max(sqrt(|a|^2 |b|^2 [|e|^2]), 1e-300)."""
    r0 = corners[c, 0]
    if corners.shape[1] == 3:
        ax, ay = P[corners[c, 1], 0] - P[r0, 0], P[corners[c, 1], 1] - P[r0, 1]
        bx, by = P[corners[c, 2], 0] - P[r0, 0], P[corners[c, 2], 1] - P[r0, 1]
        d = (ax * by - ay * bx) * orient
        den = np.sqrt((ax * ax + ay * ay) * (bx * bx + by * by))
    else:
        r1, r2, r3 = corners[c, 1], corners[c, 2], corners[c, 3]
        kx, ky, kz = P[r0, 0], P[r0, 1], P[r0, 2]
        ax, ay, az = P[r1, 0] - kx, P[r1, 1] - ky, P[r1, 2] - kz
        bx, by, bz = P[r2, 0] - kx, P[r2, 1] - ky, P[r2, 2] - kz
        ex, ey, ez = P[r3, 0] - kx, P[r3, 1] - ky, P[r3, 2] - kz
        d = (((0.0 + (ay * bz - az * by) * ex) + (az * bx - ax * bz) * ey) + (ax * by - ay * bx) * ez) * orient
        den = np.sqrt((((ax * ax + ay * ay) + az * az) * ((bx * bx + by * by) + bz * bz))
                      * ((ex * ex + ey * ey) + ez * ez))
    return d, d / _nmax(den, 1e-300)


@_inline
def _folded(P, k, faces, fsize):  # pragma: no cover - compiled
    """True if a sub-tet (cell centroid, face centroid, face edge) of a 3D cell
    is non-positive: (a x b) . (cc - m) >= 0 as geometry._block_quality (the
    centroids summed from 0 in node order, then divided by the count)."""
    ccx, ccy, ccz = 0.0, 0.0, 0.0
    for j in range(k):
        ccx += P[j, 0]
        ccy += P[j, 1]
        ccz += P[j, 2]
    ccx, ccy, ccz = ccx / k, ccy / k, ccz / k
    for f in range(fsize.shape[0]):
        m = fsize[f]
        mx, my, mz = 0.0, 0.0, 0.0
        for j in range(m):
            q = faces[f, j]
            mx += P[q, 0]
            my += P[q, 1]
            mz += P[q, 2]
        mx, my, mz = mx / m, my / m, mz / m
        wx, wy, wz = ccx - mx, ccy - my, ccz - mz
        # fan triangles (m, f_j, f_j+1): a = f_j - m, b = f_j+1 - m; each
        # difference is computed once and used as b, then as a
        q = faces[f, 0]
        fx, fy, fz = P[q, 0] - mx, P[q, 1] - my, P[q, 2] - mz
        ax, ay, az = fx, fy, fz
        for j in range(1, m + 1):
            if j < m:
                q = faces[f, j]
                bx, by, bz = P[q, 0] - mx, P[q, 1] - my, P[q, 2] - mz
            else:
                bx, by, bz = fx, fy, fz
            if ((ay * bz - az * by) * wx + (az * bx - ax * bz) * wy) + (ax * by - ay * bx) * wz >= 0:
                return True
            ax, ay, az = bx, by, bz
    return False


@_inline
def _aspect(P, edges):  # pragma: no cover - compiled
    """Longest over shortest edge, lmax / max(lmin, 1e-300) (NaN-propagating as np.minimum/maximum).

    The extremes are taken over the squared lengths and square-rooted once:
    sqrt is correctly rounded and non-decreasing, so min_e sqrt(s_e) is
    sqrt(min_e s_e) exactly (and NaN stays NaN)."""
    smin = np.inf
    smax = 0.0
    g = P.shape[1]
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        dx = P[j, 0] - P[i, 0]
        s = dx * dx
        for x in range(1, g):
            dx = P[j, x] - P[i, x]
            s = s + dx * dx
        smin = _nmin(smin, s)
        smax = _nmax(smax, s)
    return np.sqrt(smax) / _nmax(np.sqrt(smin), 1e-300)


@_inline
def _measure(P, k, faces, fsize):  # pragma: no cover - compiled
    """Signed area (g = 2: shoelace) or volume (3D: divergence theorem over the
    outward faces fanned around their centroids) of one cell, in the order of
    geometry.signed_measure."""
    if P.shape[1] == 2:
        s = 0.0
        for j in range(k):
            q = j + 1 if j + 1 < k else 0
            s = s + (P[j, 0] * P[q, 1] - P[j, 1] * P[q, 0])
        return 0.5 * s
    vol = 0.0
    for f in range(fsize.shape[0]):
        m = fsize[f]
        mx, my, mz = 0.0, 0.0, 0.0
        for j in range(m):
            q = faces[f, j]
            mx = mx + P[q, 0]
            my = my + P[q, 1]
            mz = mz + P[q, 2]
        mx, my, mz = mx / m, my / m, mz / m
        s = 0.0
        for j in range(m):
            qa = faces[f, j]
            qb = faces[f, j + 1] if j + 1 < m else faces[f, 0]
            ax, ay, az = P[qa, 0], P[qa, 1], P[qa, 2]
            bx, by, bz = P[qb, 0], P[qb, 1], P[qb, 2]
            s = s + ((mx * (ay * bz - az * by) + my * (az * bx - ax * bz)) + mz * (ax * by - ay * bx))
        vol = vol + s / 6.0
    return vol


# ---------------------------------------------------------------- kernels


@_inline
def _quality_loop(points, conn, corners, faces, fsize, mfsize, edges, orient, scale,
                  inv, sj, ar, vol):  # pragma: no cover - compiled
    """Per cell of a planar 2D (points (N, 2)) or 3D block: inv (n,) bool a
    non-positive oriented corner determinant or (3D, not tetra: fsize non-empty)
    sub-tet; sj (n,) minimum scaled corner Jacobian times ``scale``; ar (n,)
    aspect ratio (as geometry._cells_quality_np); and, if ``vol`` has n
    entries (else 0), the signed measure over the faces ``mfsize`` (as
    _measure_loop), from the same gathered nodes."""
    n, k = conn.shape
    P = np.empty((k, points.shape[1]))
    for i in range(n):
        if not _gather(points, conn, i, P):
            return False
        bad = False
        best = np.inf
        for c in range(corners.shape[0]):
            d, s = _corner_sj(P, corners, c, orient)
            if d <= 0:
                bad = True
            best = _nmin(best, s)
        if not bad and fsize.shape[0] > 0:
            bad = _folded(P, k, faces, fsize)
        inv[i] = bad
        sj[i] = best * scale
        ar[i] = _aspect(P, edges)
        if vol.shape[0] > 0:
            vol[i] = _measure(P, k, faces, mfsize)
    return True


@_inline
def _measure_loop(points, conn, faces, fsize, out):  # pragma: no cover - compiled
    """out (n,) signed area (points (N, 2)) or volume (3D cells) per cell."""
    n, k = conn.shape
    P = np.empty((k, points.shape[1]))
    for i in range(n):
        if not _gather(points, conn, i, P):
            return False
        out[i] = _measure(P, k, faces, fsize)
    return True


# The two heavy kernels branch on the cell type to copies of their loop over
# that type's tables as global (compile-time constant) arrays, which lets the
# compiler unroll the corner / face / edge loops.
_TRI, _QUAD, _TET, _PYR, _WEDGE, _HEX = (tables(t) for t in ("triangle", "quad", "tetra", "pyramid",
                                                             "wedge", "hexahedron"))
_TRI_C, _TRI_F, _TRI_S, _TRI_E = _TRI
_QUAD_C, _QUAD_F, _QUAD_S, _QUAD_E = _QUAD
_TET_C, _TET_F, _TET_S, _TET_E = _TET
_PYR_C, _PYR_F, _PYR_S, _PYR_E = _PYR
_WEDGE_C, _WEDGE_F, _WEDGE_S, _WEDGE_E = _WEDGE
_HEX_C, _HEX_F, _HEX_S, _HEX_E = _HEX
_NO_S = _TET_S[:0].copy()  # tetrahedra: no sub-tet check in the quality pass
#: cell type -> the ``ctype`` argument of the type-branching kernels
CTYPE = {"triangle": 0, "quad": 1, "tetra": 2, "pyramid": 3, "wedge": 4, "hexahedron": 5}


@_kernel
def _quality_kernel(points, conn, ctype, orient, scale, inv, sj, ar, vol):  # pragma: no cover - compiled
    """_quality_loop over the tables of cell type ``ctype`` (``CTYPE``)."""
    if ctype == 0:
        return _quality_loop(points, conn, _TRI_C, _TRI_F, _TRI_S, _TRI_S, _TRI_E, orient, scale, inv, sj, ar, vol)
    elif ctype == 1:
        return _quality_loop(points, conn, _QUAD_C, _QUAD_F, _QUAD_S, _QUAD_S, _QUAD_E, orient, scale,
                             inv, sj, ar, vol)
    elif ctype == 2:
        return _quality_loop(points, conn, _TET_C, _TET_F, _NO_S, _TET_S, _TET_E, orient, scale, inv, sj, ar, vol)
    elif ctype == 3:
        return _quality_loop(points, conn, _PYR_C, _PYR_F, _PYR_S, _PYR_S, _PYR_E, orient, scale, inv, sj, ar, vol)
    elif ctype == 4:
        return _quality_loop(points, conn, _WEDGE_C, _WEDGE_F, _WEDGE_S, _WEDGE_S, _WEDGE_E, orient, scale,
                             inv, sj, ar, vol)
    else:
        return _quality_loop(points, conn, _HEX_C, _HEX_F, _HEX_S, _HEX_S, _HEX_E, orient, scale, inv, sj, ar, vol)


@_kernel
def _measure_kernel(points, conn, ctype, out):  # pragma: no cover - compiled
    """_measure_loop over the tables of cell type ``ctype`` (``CTYPE``)."""
    if ctype == 0:
        return _measure_loop(points, conn, _TRI_F, _TRI_S, out)
    elif ctype == 1:
        return _measure_loop(points, conn, _QUAD_F, _QUAD_S, out)
    elif ctype == 2:
        return _measure_loop(points, conn, _TET_F, _TET_S, out)
    elif ctype == 3:
        return _measure_loop(points, conn, _PYR_F, _PYR_S, out)
    elif ctype == 4:
        return _measure_loop(points, conn, _WEDGE_F, _WEDGE_S, out)
    else:
        return _measure_loop(points, conn, _HEX_F, _HEX_S, out)


@_kernel
def _corner_dets_kernel(points, conn, corners, out):  # pragma: no cover - compiled
    """out (n, c) corner determinants of planar 2D (corners (c, 3)) or 3D cells."""
    n, k = conn.shape
    P = np.empty((k, points.shape[1]))
    for i in range(n):
        if not _gather(points, conn, i, P):
            return False
        for c in range(corners.shape[0]):
            if corners.shape[1] == 3:
                out[i, c] = _det2(P, corners[c, 0], corners[c, 1], corners[c, 2])
            else:
                out[i, c] = _det3(P, corners[c, 0], corners[c, 1], corners[c, 2], corners[c, 3])
    return True


# ---------------------------------------------------------------- wrappers
# Each returns None when a node index is out of range (nothing is read there).


def _args(points, conn):
    return np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(conn, dtype=np.int64)


def block_quality(points, cell_type, conn, orient, scale, measure=False):
    """(inv (n,) bool, sj (n,) float64, ar (n,) float64) per cell, and with
    ``measure`` also the (n,) signed measures (as :func:`signed_measure`) from
    the same pass; see ``_quality_loop``. points : (N, 2) for 2D cells, (N, 3)
    for 3D cells; conn : (n, k) int."""
    points, conn = _args(points, conn)
    n = len(conn)
    inv, sj, ar, vol = np.empty(n, np.bool_), np.empty(n), np.empty(n), np.empty(n if measure else 0)
    if n and not _quality_kernel(points, conn, CTYPE[cell_type], float(orient), float(scale), inv, sj, ar, vol):
        return None
    return (inv, sj, ar, vol) if measure else (inv, sj, ar)


def signed_measure(points, cell_type, conn):
    """(n,) float64 signed area (points (N, 2), 2D cells) or volume (3D cells)."""
    points, conn = _args(points, conn)
    out = np.empty(len(conn))
    if len(conn) and not _measure_kernel(points, conn, CTYPE[cell_type], out):
        return None
    return out


def corner_dets(points, cell_type, conn):
    """(n, c) float64 corner determinants (planar 2D or 3D cells)."""
    points, conn = _args(points, conn)
    corners = tables(cell_type)[0]
    out = np.empty((len(conn), len(corners)))
    if len(conn) and not _corner_dets_kernel(points, conn, corners, out):
        return None
    return out
