"""Finite-volume non-orthogonality: the angle between an interior face's
normal and the line joining the centroids of its two cells (0 for a
Cartesian grid; OpenFOAM's checkMesh calls faces above 70 deg "severe").
Collapses and smoothing moves may not make a face worse than
``max(NONORTH_LIMIT, the worst face they replace)``.
"""

from __future__ import annotations

import numpy as np

from ..model import cells as C
from ..model import topology as T

#: faces above this non-orthogonality (deg) are severe for finite-volume codes
NONORTH_LIMIT = 70.0


def worst_face_angle(points, conn, ctype, owner, n_groups: int) -> np.ndarray:
    """The largest non-orthogonality of each group's faces.

    Parameters
    ----------
    points : (N, d) float64.
    conn : (n, W) int64 cells, the first ``NUM_NODES[type]`` entries used.
    ctype : (n,) int type codes (index into ``cells.TYPE_ORDER``).
    owner : (n,) int64 group of each cell, -1 for none.
    n_groups : number of groups.

    Returns
    -------
    (n_groups,) float64, deg: over the interior faces (shared by exactly two
    of the cells) with a cell of the group; degenerate faces or coincident
    centroids count as 90 deg; 0 for a group without such faces.
    """
    out = np.zeros(n_groups)
    N = len(points)
    if not len(conn):
        return out
    d = points.shape[1]
    cen = np.zeros((len(conn), d))
    keys, cell, nrm = [], [], []
    for tc in np.unique(ctype):
        t = C.TYPE_ORDER[int(tc)]
        loc = np.flatnonzero(ctype == tc)
        k = C.NUM_NODES[t]
        c = conn[loc, :k]
        x = points[c]
        cen[loc] = x.mean(axis=1)
        for f in C.FACES[t]:
            fn = c[:, list(f)]
            fx = points[fn]
            if d == 2:
                w = fx[:, 1] - fx[:, 0]
                n = np.c_[w[:, 1], -w[:, 0]]
            elif len(f) == 3:
                n = np.cross(fx[:, 1] - fx[:, 0], fx[:, 2] - fx[:, 0])
            else:
                n = np.cross(fx[:, 2] - fx[:, 0], fx[:, 3] - fx[:, 1])
            sk = np.full((len(loc), 4), N, np.int64)
            sk[:, :len(f)] = np.sort(fn, axis=1)
            keys.append(sk)
            cell.append(loc)
            nrm.append(n)
    keys = np.concatenate(keys)
    cell = np.concatenate(cell)
    nrm = np.concatenate(nrm)
    _, inv, cnt = T.unique_rows(keys)
    two = np.flatnonzero(cnt[inv] == 2)
    if not len(two):
        return out
    two = two[np.argsort(inv[two], kind="stable")]
    i, j = two[0::2], two[1::2]
    ci, cj = cell[i], cell[j]
    hit = (owner[ci] >= 0) | (owner[cj] >= 0)
    i, ci, cj = i[hit], ci[hit], cj[hit]
    v = cen[cj] - cen[ci]
    n = nrm[i]
    den = np.linalg.norm(v, axis=1) * np.linalg.norm(n, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", v, n)) / np.where(den > 0, den, 1.0)
    ang = np.where(den > 0, np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))), 90.0)
    for ow in (owner[ci], owner[cj]):
        m = ow >= 0
        np.maximum.at(out, ow[m], ang[m])
    return out
