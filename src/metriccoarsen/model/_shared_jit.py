"""The numba options every compiled module uses, and the kernels several share
(union-find, a small sort, the metric length of an edge).

``JIT`` compiles a kernel once per installation (``cache=True``, next to its
source) and releases the GIL; ``INLINE`` is for the small helpers inlined
into their callers. numba's cache of a caller is keyed on the caller's own
file: after an edit here, clear the ``__pycache__`` folders of the packages
(``find src -name __pycache__ -exec rm -r {} +``) so no caller keeps a stale
copy of a helper.
"""

from __future__ import annotations

import numba
import numpy as np

JIT = dict(cache=True, nogil=True)
INLINE = dict(cache=True, nogil=True, inline="always")


@numba.njit(**INLINE)
def uf_find(parent, i):  # pragma: no cover - compiled
    """Root of i with path halving (roots are the smallest member)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(**INLINE)
def uf_union(parent, i, j):  # pragma: no cover - compiled
    """Join the sets of i and j under the smaller root."""
    ri = uf_find(parent, i)
    rj = uf_find(parent, j)
    if ri < rj:
        parent[rj] = ri
    elif rj < ri:
        parent[ri] = rj


@numba.njit(**INLINE)
def sort_small(t, k):  # pragma: no cover - compiled
    """Insertion sort of t[:k] in place (k small: the node ids of a face or a cell)."""
    for s in range(1, k):
        x = t[s]
        u = s - 1
        while u >= 0 and t[u] > x:
            t[u + 1] = t[u]
            u -= 1
        t[u + 1] = x


@numba.njit(**INLINE)
def metric_length(pts, M, a, b, ma, mb, d, x):  # pragma: no cover - compiled
    """Metric length of the edge (a, b): ``0.5 (sqrt(x^T M[ma] x) + sqrt(x^T M[mb] x))``
    with ``x = (pts[b] - pts[a])[:d]`` written into the scratch x (>= d,).

    The quadratic forms sum ``x_i M_ij x_j`` with i outer, j inner, left to
    right from 0.0 (the order of ``np.einsum("ei,eij,ej->e", ...)``); ma, mb
    are the rows of M holding the two ends' metrics.
    """
    for i in range(d):
        x[i] = pts[b, i] - pts[a, i]
    qa = 0.0
    for i in range(d):
        for j in range(d):
            qa += x[i] * M[ma, i, j] * x[j]
    qb = 0.0
    for i in range(d):
        for j in range(d):
            qb += x[i] * M[mb, i, j] * x[j]
    return 0.5 * (np.sqrt(qa) + np.sqrt(qb))


@numba.njit(**INLINE)
def tri_squared(px, py, pz, qx, qy, qz, rx, ry, rz):
    """Squared measures of triangle (p, q, r), no square roots: (sin^2 of the
    smallest angle, |n|^2, n0, n1, n2, sum of squared edges), n = (q-p) x (r-p).
    The base of the surface engine's shape checks and of its flip kernel."""
    ax, ay, az = qx - px, qy - py, qz - pz
    bx, by, bz = rx - px, ry - py, rz - pz
    cx, cy, cz = rx - qx, ry - qy, rz - qz
    n0 = ay * bz - az * by
    n1 = az * bx - ax * bz
    n2 = ax * by - ay * bx
    l0 = ax * ax + ay * ay + az * az
    l1 = cx * cx + cy * cy + cz * cz
    l2 = bx * bx + by * by + bz * bz
    nn = n0 * n0 + n1 * n1 + n2 * n2
    lmin = min(l0, min(l1, l2))
    den = l0 * l1 * l2
    s2 = nn * lmin / den if den > 1e-300 else 0.0
    return s2, nn, n0, n1, n2, l0 + l1 + l2
