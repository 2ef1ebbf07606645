"""Compiled kernel of :mod:`metriccoarsen.volume.orthogonality`: the worst
face non-orthogonality per group of cells. Only the faces of the cells of a
group are visited: the neighbour across a face is the one other cell among
those of the face's first node that holds all its nodes (a point -> cell
incidence of the given cells, built by a counting sort); a face with no such
cell or several is not interior.

Cells are rows of ``conn`` (n, W) with type codes; ``faces`` (types, 6, 4)
holds each type's local face nodes (-1 padded), ``nface`` (types,) the face
counts, ``nnode`` (types,) the node counts.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT


@numba.njit(**INLINE)
def _normal(points, conn, c, local, k, d, n):  # pragma: no cover - compiled, inlined
    """n (3,): the face's area vector (2D: the edge turned; 3D: triangle
    cross product, quad cross product of its diagonals)."""
    a = conn[c, local[0]]
    b = conn[c, local[1]]
    if d == 2:
        n[0] = points[b, 1] - points[a, 1]
        n[1] = -(points[b, 0] - points[a, 0])
        n[2] = 0.0
        return
    if k == 3:
        q = conn[c, local[2]]
        ux, uy, uz = points[b, 0] - points[a, 0], points[b, 1] - points[a, 1], points[b, 2] - points[a, 2]
        vx, vy, vz = points[q, 0] - points[a, 0], points[q, 1] - points[a, 1], points[q, 2] - points[a, 2]
    else:
        q = conn[c, local[2]]
        r = conn[c, local[3]]
        ux, uy, uz = points[q, 0] - points[a, 0], points[q, 1] - points[a, 1], points[q, 2] - points[a, 2]
        vx, vy, vz = points[r, 0] - points[b, 0], points[r, 1] - points[b, 1], points[r, 2] - points[b, 2]
    n[0] = uy * vz - uz * vy
    n[1] = uz * vx - ux * vz
    n[2] = ux * vy - uy * vx


@numba.njit(**JIT)
def worst_face_angle(points, conn, code, owner, n_groups, faces, nface, nnode):  # pragma: no cover - compiled
    """(n_groups,) float64 deg: see ``orthogonality.worst_face_angle``."""
    n = conn.shape[0]
    d = points.shape[1]
    N = points.shape[0]
    out = np.zeros(n_groups)
    cen = np.zeros((n, 3))
    # point -> cells incidence of the given cells (counting sort)
    start = np.zeros(N + 1, np.int64)
    for c in range(n):
        k = nnode[code[c]]
        for j in range(k):
            start[conn[c, j] + 1] += 1
            for x in range(d):
                cen[c, x] += points[conn[c, j], x]
        for x in range(d):
            cen[c, x] /= k
    for i in range(N):
        start[i + 1] += start[i]
    fill = start[:N].copy()
    cells = np.empty(start[N], np.int64)
    for c in range(n):
        for j in range(nnode[code[c]]):
            p = conn[c, j]
            cells[fill[p]] = c
            fill[p] += 1
    nrm = np.empty(3)
    node = np.empty(4, np.int64)
    for c in range(n):
        if owner[c] < 0:
            continue
        t = code[c]
        for f in range(nface[t]):
            k = 0
            for j in range(4):
                if faces[t, f, j] >= 0:
                    node[k] = conn[c, faces[t, f, j]]
                    k += 1
            # the other cell holding every node of the face (exactly one: interior)
            nb = -1
            hits = 0
            p0 = node[0]
            for q in range(start[p0], start[p0 + 1]):
                c2 = cells[q]
                if c2 == c:
                    continue
                k2 = nnode[code[c2]]
                ok = True
                for j in range(1, k):
                    found = False
                    for m in range(k2):
                        if conn[c2, m] == node[j]:
                            found = True
                            break
                    if not found:
                        ok = False
                        break
                if ok:
                    nb = c2
                    hits += 1
            if hits != 1:
                continue
            if owner[nb] >= 0 and nb < c:
                continue  # the pair is measured from its first owned cell
            _normal(points, conn, c, faces[t, f], k, d, nrm)
            vx = cen[nb, 0] - cen[c, 0]
            vy = cen[nb, 1] - cen[c, 1]
            vz = cen[nb, 2] - cen[c, 2]
            dot = abs(vx * nrm[0] + vy * nrm[1] + vz * nrm[2])
            den = np.sqrt(vx * vx + vy * vy + vz * vz) * np.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1]
                                                                 + nrm[2] * nrm[2])
            ang = np.degrees(np.arccos(min(dot / den, 1.0))) if den > 0.0 else 90.0
            if ang > out[owner[c]]:
                out[owner[c]] = ang
            if owner[nb] >= 0 and ang > out[owner[nb]]:
                out[owner[nb]] = ang
    return out
