"""Laplacian smoothing of the coarse mesh (paper: "smoothing is also performed N times").

Only free interior points move: points on tagged boundaries, on the boundary
of the volume, in boundary-layer/wake layers or marked anisotropic stay where
they are (so the wall and the layer heights are untouched). Each pass moves a
point part-way to the average of its edge neighbours, weighted by the inverse
of the edge's length in the point metric (a metric-weighted Laplacian: short
metric edges pull harder), then undoes the move of every point of a cell that
the pass inverted, whose scaled Jacobian it took below
``min(min_quality, the cell's value before the pass)``, or one of whose faces
it made more non-orthogonal than ``max(70 deg, the cell's worst face before)``
(repeated until no cell is): the rules edge collapses obey.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _smoothing_jit
from .orthogonality import NONORTH_LIMIT, worst_face_angle
from ..model import geometry as G
from ..model import topology as T
from ..model.mesh import pack_blocks


def smooth(mesh, *, free: np.ndarray, passes: int = 1, relax: float = 0.5, metric: np.ndarray | None = None,
           orientation: float | None = None, min_quality: float = 0.05):
    """Smoothed copy of ``mesh``.

    Parameters
    ----------
    mesh : HybridMesh (not modified).
    free : (N,) bool, points allowed to move.
    passes : number of smoothing passes.
    relax : fraction of the way to the neighbours' weighted mean a point moves.
    metric : (N, d, d) float, optional point metric for the edge weights.
    orientation : sign of planar 2D cells (default the mesh's own).
    min_quality : scaled Jacobian floor; a move is undone when a cell of the
        point ends below ``min(min_quality, its value before the pass)``.

    Returns
    -------
    (HybridMesh, moved (N,) bool)
    """
    if passes <= 0 or not free.any():
        return mesh, np.zeros(mesh.n_points, bool)
    if orientation is None:
        orientation = G.mesh_orientation(mesh)
    # points of no cell have no neighbours to average: they stay
    free = free & ~T.boundary_points(mesh) & (np.diff(T.point_cells(mesh).indptr) > 0)
    e = T.edges(mesh)
    n = mesh.n_points
    pts = mesh.points.copy()
    if metric is not None:
        from .selection import metric_edge_length

        w = 1.0 / np.maximum(metric_edge_length(pts, metric, e), 1e-12)
    else:
        w = np.ones(len(e))
    W = _weight_matrix(e, w, n)
    wsum = np.asarray(W.sum(axis=1)).ravel()
    moved_any = np.zeros(n, bool)
    cells = _Cells(mesh)
    for _ in range(passes):
        avg = (W @ pts) / np.maximum(wsum, 1e-300)[:, None]
        new = pts.copy()
        new[free] = (1 - relax) * pts[free] + relax * avg[free]
        moving = free.copy()
        for _ in range(10):
            bad_pts = _points_of_worsened_cells(mesh, pts, new, moving, orientation, min_quality)
            if not bad_pts.any():
                bad_pts = cells.points_of_skewed_faces(pts, new, moving)
            if not bad_pts.any():
                break
            new[bad_pts] = pts[bad_pts]
            moving &= ~bad_pts
        else:  # undoing moves kept uncovering others: the pass moves nothing
            new, moving = pts.copy(), np.zeros_like(moving)
        moved_any |= moving
        pts = new
    return mesh.replace(points=pts), moved_any


def _weight_matrix(e: np.ndarray, w: np.ndarray, n: int) -> sp.csr_matrix:
    """(n, n) symmetric CSR with w[k] at both (e[k, 0], e[k, 1]) and its
    transpose: the canonical matrix of the COO triplets, built in one compiled
    pass from e (E, 2), the unique edges of :func:`metriccoarsen.model.topology.edges`
    (rows sorted, e[:, 0] <= e[:, 1]) (its sums, bit for bit). A degenerate
    edge (a node repeated in a cell) takes the COO build (summed diagonal)."""
    e = np.ascontiguousarray(e, dtype=np.int64)
    if len(e) and not (e[:, 0] < e[:, 1]).all():
        return sp.csr_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    indptr, indices, data = _smoothing_jit.symmetric_csr(e, np.ascontiguousarray(w, dtype=np.float64), int(n))
    W = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    W.has_canonical_format = True
    return W


def _points_of_worsened_cells(mesh, old, new, moving, orientation, min_quality):
    """(N,) bool: moving points of a cell that ``new`` (N, d) inverts or whose
    scaled Jacobian (times ``orientation``) it takes below
    ``min(min_quality, its value under old)``."""
    bad = np.zeros(mesh.n_points, bool)
    for b in mesh.cells:
        if not len(b):
            continue
        sel = moving[b.data].any(axis=1)  # the cells of the moving points
        if not sel.any():
            continue
        conn = b.data[sel]
        worse = G.inverted_mask(new, b.type, conn, orientation)
        q_new = G.scaled_jacobian(new, b.type, conn) * orientation
        q_old = G.scaled_jacobian(old, b.type, conn) * orientation
        worse |= q_new < np.minimum(min_quality, q_old)
        if worse.any():
            bad[conn[worse].ravel()] = True
    return bad & moving


class _Cells:
    """All cells of a mesh in one padded table, for the face checks: conn and
    type codes (``model.mesh.pack_blocks``) and the point -> cell incidence."""

    def __init__(self, mesh):
        self.n = mesh.n_points
        self.conn, self.code, _ = pack_blocks(mesh.cells, mesh.cell_zone, self.n)
        self.pc = T.point_cells(mesh)

    def _cells_of(self, pts_mask):
        """Sorted ids of the cells with a point of ``pts_mask`` (N,) bool."""
        rows = np.flatnonzero(pts_mask)
        return np.unique(self.pc[rows].indices).astype(np.int64)

    def points_of_skewed_faces(self, old, new, moving):
        """(N,) bool: moving points of a cell one of whose faces ``new`` makes
        more non-orthogonal than ``max(NONORTH_LIMIT, its worst face under old)``."""
        A = self._cells_of(moving)
        if not len(A):
            return np.zeros(self.n, bool)
        near = np.zeros(self.n + 1, bool)
        near[self.conn[A].ravel()] = True
        R = self._cells_of(near[:self.n])
        owner = np.full(len(R), -1, np.int64)
        owner[np.searchsorted(R, A)] = np.arange(len(A))
        conn, code = self.conn[R], self.code[R]
        after = worst_face_angle(new, conn, code, owner, len(A))
        over = after > NONORTH_LIMIT
        bad = np.zeros(self.n + 1, bool)
        if over.any():  # the old faces matter only for the cells over the limit
            before = worst_face_angle(old, conn, code, np.where(owner >= 0, np.where(over[np.maximum(owner, 0)],
                                                                                    owner, -1), -1), len(A))
            bad[self.conn[A[over & (after > before + 1e-9)]].ravel()] = True
        return bad[:self.n] & moving
