"""Finite-volume non-orthogonality: the angle between an interior face's
normal and the line joining the centroids of its two cells (0 for a
Cartesian grid; OpenFOAM's checkMesh calls faces above 70 deg "severe").
Collapses and smoothing moves may not make a face worse than
``max(NONORTH_LIMIT, the worst face they replace)``.
"""

from __future__ import annotations

import numpy as np

from . import _orthogonality_jit
from ..model import cells as C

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
    if not len(conn):
        return np.zeros(n_groups)
    faces, nface, nnode = _tables()
    return _orthogonality_jit.worst_face_angle(
        np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(conn, dtype=np.int64),
        np.ascontiguousarray(ctype, dtype=np.int64), np.ascontiguousarray(owner, dtype=np.int64),
        int(n_groups), faces, nface, nnode)


_TABLES = None


def _tables():
    """(faces (types, 6, 4) int64 local face nodes, -1 padded; nface (types,);
    nnode (types,)) in ``cells.TYPE_ORDER``."""
    global _TABLES
    if _TABLES is None:
        nt = len(C.TYPE_ORDER)
        faces = np.full((nt, 6, 4), -1, np.int64)
        nface = np.zeros(nt, np.int64)
        nnode = np.zeros(nt, np.int64)
        for i, t in enumerate(C.TYPE_ORDER):
            nnode[i] = C.NUM_NODES[t]
            for f, loc in enumerate(C.FACES.get(t, [])):
                faces[i, f, :len(loc)] = loc
            nface[i] = len(C.FACES.get(t, []))
        _TABLES = (faces, nface, nnode)
    return _TABLES
