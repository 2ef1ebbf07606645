"""Small sequential numba kernels of the analysis and the topology.

Each kernel reproduces, operation for operation, the numpy expression it
replaces (same IEEE operations in the same order, no fast-math, no FMA
contraction), so results are bit-identical to the numpy code; they only save
the memory traffic of strided (n, d, d) component arrays and of sort-based
grouping.

Kernels are compiled on first use (``cache=True``: once per installation).
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = dict(cache=True, nogil=True)


# ------------------------------------------------------------------ tensors
@numba.njit(**_JIT)
def compose(w, V):  # pragma: no cover - compiled
    """``V diag(w) V^T`` per row: w (n, d) float64, V (n, d, d) float64 -> (n, d, d).

    Same arithmetic as ``metric.compose``: ``Vw = V * w`` then
    ``m = Vw[i, 0] V[j, 0] + Vw[i, 1] V[j, 1] + ...`` left to right.
    """
    n, d = w.shape
    out = np.empty((n, d, d))
    Vw = np.empty((d, d))
    for p in range(n):
        for i in range(d):
            for k in range(d):
                Vw[i, k] = V[p, i, k] * w[p, k]
        for i in range(d):
            for j in range(i, d):
                m = Vw[i, 0] * V[p, j, 0]
                for k in range(1, d):
                    m += Vw[i, k] * V[p, j, k]
                out[p, i, j] = m
                out[p, j, i] = m
    return out


# ------------------------------------------------------------------ grouping
@numba.njit(**_JIT)
def lex_group(c0, k1, k2, hi):  # pragma: no cover - compiled
    """Stable lexicographic grouping of rows given as a bucket column and two
    packed secondary keys: row i is ``(c0[i], k1[i], k2[i])``.

    c0 (m,) int32/int64 in [0, hi) (the type of ``order``); k1 (m,), k2 (m,)
    or (0,) when unused, int32/int64, any values.

    Returns
    -------
    order : (m,) c0.dtype, stable lexicographic order of the rows.
    inv : (m,) int64, group id (rank of the distinct row) of every row.
    starts : (u + 1,) int64, group g is ``order[starts[g]:starts[g + 1]]``;
        ``order[starts[g]]`` is the first occurrence of the row.

    Counting sort on c0 (the keys copied to contiguous sorted arrays), then a
    stable insertion sort of every bucket on (k1, k2); buckets larger than 32
    rows fall back to a stable merge sort (``np.argsort(kind="mergesort")``
    of the bucket's rank keys). O(m + hi) for the bounded buckets of a mesh.
    """
    m = c0.shape[0]
    use2 = k2.shape[0] == m
    cnt = np.zeros(hi + 1, np.int64)
    for i in range(m):
        cnt[c0[i] + 1] += 1
    for v in range(hi):
        cnt[v + 1] += cnt[v]
    order = np.empty(m, c0.dtype)
    s1 = np.empty(m, k1.dtype)
    s2 = np.zeros(m if use2 else 1, k2.dtype)
    pos = cnt[:-1].copy()
    for i in range(m):
        q = pos[c0[i]]
        order[q] = i
        s1[q] = k1[i]
        if use2:
            s2[q] = k2[i]
        pos[c0[i]] = q + 1
    if not use2:
        s2 = np.zeros(m, k2.dtype)  # untouched pages: read as zeros
    for v in range(hi):
        lo = cnt[v]
        up = cnt[v + 1]
        nb = up - lo
        if nb < 2:
            continue
        if nb <= 32:
            for q in range(lo + 1, up):
                x1 = s1[q]
                x2 = s2[q]
                xo = order[q]
                t = q - 1
                while t >= lo and (s1[t] > x1 or (s1[t] == x1 and s2[t] > x2)):
                    s1[t + 1] = s1[t]
                    s2[t + 1] = s2[t]
                    order[t + 1] = order[t]
                    t -= 1
                s1[t + 1] = x1
                s2[t + 1] = x2
                order[t + 1] = xo
        else:
            b1 = s1[lo:up].copy()
            b2 = s2[lo:up].copy()
            bo = order[lo:up].copy()
            p2 = np.argsort(b2, kind="mergesort")
            p1 = np.argsort(b1[p2], kind="mergesort")
            p = p2[p1]
            for q in range(nb):
                s1[lo + q] = b1[p[q]]
                s2[lo + q] = b2[p[q]]
                order[lo + q] = bo[p[q]]
    inv = np.empty(m, np.int64)
    starts = np.empty(m + 1, np.int64)
    g = -1
    for q in range(m):
        if q == 0 or c0[order[q]] != c0[order[q - 1]] or s1[q] != s1[q - 1] or s2[q] != s2[q - 1]:
            g += 1
            starts[g] = q
        inv[order[q]] = g
    starts[g + 1] = m
    return order, inv, starts[: g + 2].copy()


@numba.njit(**_JIT)
def edge_pairs(data, E):  # pragma: no cover - compiled
    """Sorted node pairs of the local edges of every cell.

    data (n, nv) int64 cell nodes, E (ne, 2) int64 local edges ->
    (n * ne, 2) int64, row ``c * ne + e`` = (min, max) of cell c's edge e:
    ``np.sort(data[:, E].reshape(-1, 2), axis=1)``.
    """
    n = data.shape[0]
    ne = E.shape[0]
    out = np.empty((n * ne, 2), np.int64)
    for c in range(n):
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            r = c * ne + e
            if p <= q:
                out[r, 0] = p
                out[r, 1] = q
            else:
                out[r, 0] = q
                out[r, 1] = p
    return out


@numba.njit(**_JIT)
def sort_rows(a):  # pragma: no cover - compiled
    """Each row of a (m, k) int64 array sorted ascending (insertion sort): the
    same result as ``np.sort(a, axis=1)``."""
    m, k = a.shape
    out = a.copy()
    for p in range(m):
        for s in range(1, k):
            x = out[p, s]
            t = s - 1
            while t >= 0 and out[p, t] > x:
                out[p, t + 1] = out[p, t]
                t -= 1
            out[p, t + 1] = x
    return out


@numba.njit(**_JIT)
def reversed_rows(indptr, indices, weight):  # pragma: no cover - compiled
    """Every CSR row's column indices in reverse order, with data = the row's
    weight: (nnz,) indices (dtype of ``indices``), (nnz,) float64 data.

    This is the layout scipy's ``diags(weight) @ P`` produces (its sparse
    product lists each row's entries backwards), so a mean matrix built here
    sums its rows in the same order, bit for bit.
    """
    nnz = indices.shape[0]
    out_i = np.empty(nnz, indices.dtype)
    out_d = np.empty(nnz, np.float64)
    n = indptr.shape[0] - 1
    for r in range(n):
        lo = indptr[r]
        up = indptr[r + 1]
        wr = weight[r]
        for q in range(lo, up):
            out_i[q] = indices[lo + up - 1 - q]
            out_d[q] = wr
    return out_i, out_d


@numba.njit(**_JIT)
def eig2_parts(M):  # pragma: no cover - compiled
    """Contiguous parts of the closed-form 2x2 eigen-decomposition
    (``metric.sym_eigh``): M (n, 2, 2) -> w (n, 2) ascending eigenvalues,
    y = 2 b, x = a - c (n,) (the direction angle is ``atan2(y, x) / 2``)."""
    n = M.shape[0]
    w = np.empty((n, 2))
    y = np.empty(n)
    x = np.empty(n)
    for p in range(n):
        a = M[p, 0, 0]
        b = 0.5 * (M[p, 0, 1] + M[p, 1, 0])
        c = M[p, 1, 1]
        m = 0.5 * (a + c)
        r = np.hypot(0.5 * (a - c), b)
        w[p, 0] = m - r
        w[p, 1] = m + r
        y[p] = 2.0 * b
        x[p] = a - c
    return w, y, x


@numba.njit(**_JIT)
def edge_vectors(pts, data, E):  # pragma: no cover - compiled
    """Edge vectors of every cell: pts (N, d) float64, data (n, nv) int64, E
    (ne, 2) local edges -> (n, ne, d) float64, ``pts[data[:, E[:, 1]]] -
    pts[data[:, E[:, 0]]]``."""
    n = data.shape[0]
    ne = E.shape[0]
    d = pts.shape[1]
    x = np.empty((n, ne, d))
    for c in range(n):
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            for i in range(d):
                x[c, e, i] = pts[q, i] - pts[p, i]
    return x


@numba.njit(**_JIT)
def edge_quadratic_forms(M, P, Q, v):  # pragma: no cover - compiled
    """``v^T M_P v`` and ``v^T M_Q v`` per edge from the d(d+1)/2 components:
    M (N, d, d), P, Q (E,) int64, v (E, d) unit directions -> qP, qQ (E,).

    Same order as ``metric.hshock``'s component loop: for i <= j,
    ``w = v_i v_j (1 if i == j else 2)``, ``q += M_ij w``.
    """
    ne = P.shape[0]
    d = v.shape[1]
    qP = np.empty(ne)
    qQ = np.empty(ne)
    for e in range(ne):
        p = P[e]
        q = Q[e]
        ap = 0.0
        aq = 0.0
        for i in range(d):
            for j in range(i, d):
                f = 1.0 if i == j else 2.0
                w = v[e, i] * v[e, j] * f
                ap += M[p, i, j] * w
                aq += M[q, i, j] * w
        qP[e] = ap
        qQ[e] = aq
    return qP, qQ
