"""Compiled kernels of :mod:`metriccoarsen.volume.hierarchy` (numba): the edge
masks of the sheet sweeps of a level (edges along a done layer's thin
direction, edges short in the coarsened metric and aligned with both ends'
thin direction) and the row sums of the lost boundary measure.

Each kernel performs the operations of a numpy form in the same order (no
fast-math, no FMA contraction), so its results are bit-identical to it; the
masks compute edge vectors and lengths only for the edges that can pass. The
tests pin the kernels against those forms (``tests/reference/hierarchy.py``).
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, metric_length


@numba.njit(**INLINE)
def _unit_edge(pts, a, b, d, v):  # pragma: no cover - compiled
    """v[:d] = x / max(|x|, 1e-300), x = (pts[b] - pts[a])[:d]; the numpy
    form ``x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)``
    (squares summed left to right)."""
    s = 0.0
    for i in range(d):
        v[i] = pts[b, i] - pts[a, i]
        s += v[i] * v[i]
    nrm = max(np.sqrt(s), 1e-300)
    for i in range(d):
        v[i] = v[i] / nrm


@numba.njit(**INLINE)
def _abs_dot(v, h, p, d):  # pragma: no cover - compiled
    """|sum_i v[i] h[p, i]| summed left to right (``np.abs((v * h).sum(1))``)."""
    s = v[0] * h[p, 0]
    for i in range(1, d):
        s += v[i] * h[p, i]
    return abs(s)


@numba.njit(**JIT)
def thin_edge_mask(E, pts, pp, hdir, done, thr):  # pragma: no cover - compiled
    """The edge mask of a sheet sweep: an edge is left out when one of its
    ends lies in a done layer and the edge runs along that end's thin
    direction.

    E (m, 2) int64 edges of the current mesh; pts (N, g) float64 its points;
    pp (N,) int64 each point's index in the level's input; hdir (N0, d)
    float64 the input points' smallest-size directions; done (N0,) bool the
    input points of the done layers; thr the |cos| bound.

    Returns (m,) bool, ``~OR_j (done[p_j] & (|v . hdir[p_j]| >= thr))`` with
    v the unit edge vector (first d coordinates), p_j = pp[E[:, j]]; the
    vector is computed only for the edges with a done end.
    """
    m = E.shape[0]
    d = hdir.shape[1]
    out = np.ones(m, np.bool_)
    v = np.empty(3)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        pa = pp[a]
        pb = pp[b]
        if not (done[pa] or done[pb]):
            continue
        _unit_edge(pts, a, b, d, v)
        if (done[pa] and _abs_dot(v, hdir, pa, d) >= thr) or (done[pb] and _abs_dot(v, hdir, pb, d) >= thr):
            out[e] = False
    return out


@numba.njit(**JIT)
def aligned_edge_mask(E, pts, pp, hdir, an, M, max_length, thr):  # pragma: no cover - compiled
    """The edge mask of an aligned-pieces sweep: edges short in the
    coarsened metric whose both ends are free anisotropic points seeing the
    edge along their thin direction.

    E (m, 2) int64, pts (N, g), pp (N,) int64 as in :func:`thin_edge_mask`;
    hdir (N0, d) float64; an (N,) bool per current point; M (N0, d, d)
    float64 the input points' coarsened metric; max_length, thr bounds.

    Returns (m,) bool, ``L < max_length & an[a] & an[b] & |v . hdir_a| >= thr
    & |v . hdir_b| >= thr`` with L the metric length of
    ``_shared_jit.metric_length`` (metric ``M[pp]``) and v the unit edge
    vector; L and v only for the edges between two ``an`` points.
    """
    m = E.shape[0]
    d = hdir.shape[1]
    out = np.zeros(m, np.bool_)
    v = np.empty(3)
    x = np.empty(3)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        if not (an[a] and an[b]):
            continue
        pa = pp[a]
        pb = pp[b]
        _unit_edge(pts, a, b, d, v)
        if _abs_dot(v, hdir, pa, d) < thr or _abs_dot(v, hdir, pb, d) < thr:
            continue
        out[e] = metric_length(pts, M, a, b, pa, pb, d, x) < max_length
    return out


@numba.njit(**JIT)
def add_rows_at(acc, idx, vals):  # pragma: no cover - compiled
    """``np.add.at(acc, idx, vals)`` for acc (N, c) float64, idx (m,) int64,
    vals (m, c) float64: the rows added in index order (the same sums)."""
    c = acc.shape[1]
    for i in range(idx.shape[0]):
        p = idx[i]
        for j in range(c):
            acc[p, j] += vals[i, j]
