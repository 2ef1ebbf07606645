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
    of the bucket's rank keys); each bucket is grouped right after its sort.
    O(m + hi) for the bounded buckets of a mesh.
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
    inv = np.empty(m, np.int64)
    starts = np.empty(m + 1, np.int64)
    g = -1
    for v in range(hi):
        lo = cnt[v]
        up = cnt[v + 1]
        nb = up - lo
        if nb == 0:
            continue
        if nb <= 32:
            for q in range(lo + 1, up):
                x1 = s1[q]
                x2 = s2[q] if use2 else s2[0]
                xo = order[q]
                t = q - 1
                if use2:
                    while t >= lo and (s1[t] > x1 or (s1[t] == x1 and s2[t] > x2)):
                        s1[t + 1] = s1[t]
                        s2[t + 1] = s2[t]
                        order[t + 1] = order[t]
                        t -= 1
                    s2[t + 1] = x2
                else:
                    while t >= lo and s1[t] > x1:
                        s1[t + 1] = s1[t]
                        order[t + 1] = order[t]
                        t -= 1
                s1[t + 1] = x1
                order[t + 1] = xo
        else:
            b1 = s1[lo:up].copy()
            bo = order[lo:up].copy()
            if use2:
                b2 = s2[lo:up].copy()
                p2 = np.argsort(b2, kind="mergesort")
                p1 = np.argsort(b1[p2], kind="mergesort")
                p = p2[p1]
            else:
                p = np.argsort(b1, kind="mergesort")
            for q in range(nb):
                s1[lo + q] = b1[p[q]]
                if use2:
                    s2[lo + q] = b2[p[q]]
                order[lo + q] = bo[p[q]]
        # the bucket's groups right after its sort (c0 == v on all its
        # rows: no gather of c0 through order)
        g += 1
        starts[g] = lo
        inv[order[lo]] = g
        for q in range(lo + 1, up):
            if s1[q] != s1[q - 1] or (use2 and s2[q] != s2[q - 1]):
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


# ------------------------------------------------------------------ 3x3 eigen
@numba.njit(cache=True, nogil=True, inline="always")
def _jacobi3(a, v):  # pragma: no cover - compiled
    """Cyclic Jacobi eigen-decomposition of a symmetric 3x3 matrix, in place.

    a (3, 3) float64 symmetric (overwritten: its diagonal ends as the
    eigenvalues, unsorted), v (3, 3) float64 (overwritten: the eigenvectors as
    columns, ``v[:, k]`` for ``a[k, k]``).

    Rotations as in Golub & Van Loan (sym.schur2, the smaller angle); a pair
    is skipped once ``|a_pq| <= 1e-18 sqrt(|a_pp a_qq|)`` (or a_pq == 0), so
    small eigenvalues keep their relative accuracy (no absolute threshold on
    the matrix norm): a cell stretched 1e6 keeps its thin size to ~1e-15.
    At most 30 sweeps (3x3 converges quadratically, 3-5 sweeps).
    """
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(30):
        done = True
        for pq in range(3):
            if pq == 0:
                p, q, r = 0, 1, 2
            elif pq == 1:
                p, q, r = 0, 2, 1
            else:
                p, q, r = 1, 2, 0
            apq = a[p, q]
            if apq == 0.0:
                continue
            app = a[p, p]
            aqq = a[q, q]
            if abs(apq) <= 1e-18 * np.sqrt(abs(app * aqq)):
                a[p, q] = 0.0
                a[q, p] = 0.0
                continue
            done = False
            tau = (aqq - app) / (2.0 * apq)
            if abs(tau) > 1e150:
                t = 0.5 / tau
            elif tau >= 0.0:
                t = 1.0 / (tau + np.sqrt(1.0 + tau * tau))
            else:
                t = -1.0 / (-tau + np.sqrt(1.0 + tau * tau))
            c = 1.0 / np.sqrt(1.0 + t * t)
            s = t * c
            a[p, p] = app - t * apq
            a[q, q] = aqq + t * apq
            a[p, q] = 0.0
            a[q, p] = 0.0
            arp = a[r, p]
            arq = a[r, q]
            nrp = c * arp - s * arq
            nrq = s * arp + c * arq
            a[r, p] = nrp
            a[p, r] = nrp
            a[r, q] = nrq
            a[q, r] = nrq
            for k in range(3):
                vkp = v[k, p]
                vkq = v[k, q]
                v[k, p] = c * vkp - s * vkq
                v[k, q] = s * vkp + c * vkq
        if done:
            break


@numba.njit(cache=True, nogil=True, inline="always")
def _order3(a):  # pragma: no cover - compiled
    """Indices (i0, i1, i2) of the diagonal of a (3, 3) in ascending order."""
    d0 = a[0, 0]
    d1 = a[1, 1]
    d2 = a[2, 2]
    if d0 <= d1:
        if d1 <= d2:
            return 0, 1, 2
        if d0 <= d2:
            return 0, 2, 1
        return 2, 0, 1
    if d0 <= d2:
        return 1, 0, 2
    if d1 <= d2:
        return 1, 2, 0
    return 2, 1, 0


@numba.njit(**_JIT)
def eigh3(M):  # pragma: no cover - compiled
    """Batched symmetric 3x3 eigen-decomposition (cyclic Jacobi, see
    :func:`_jacobi3`): M (n, 3, 3) float64 -> w (n, 3) ascending eigenvalues,
    V (n, 3, 3) with ``V[:, :, k]`` the unit eigenvector of ``w[:, k]``
    (the ``np.linalg.eigh`` layout; signs arbitrary). Only the upper triangle
    ``M[:, i, j], i <= j`` is read."""
    n = M.shape[0]
    w = np.empty((n, 3))
    V = np.empty((n, 3, 3))
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for p in range(n):
        for i in range(3):
            for j in range(i, 3):
                a[i, j] = M[p, i, j]
                a[j, i] = M[p, i, j]
        _jacobi3(a, v)
        o0, o1, o2 = _order3(a)
        w[p, 0] = a[o0, o0]
        w[p, 1] = a[o1, o1]
        w[p, 2] = a[o2, o2]
        for i in range(3):
            V[p, i, 0] = v[i, o0]
            V[p, i, 1] = v[i, o1]
            V[p, i, 2] = v[i, o2]
    return w, V


@numba.njit(cache=True, nogil=True, inline="always")
def _compose_into(w0, w1, w2, U, out, p):  # pragma: no cover - compiled
    """``out[p] = U diag(w) U^T`` (U (3, 3) scratch, columns sorted), the
    arithmetic of :func:`compose`: ``(U_i0 w0) U_j0 + (U_i1 w1) U_j1 + ...``."""
    for i in range(3):
        a0 = U[i, 0] * w0
        a1 = U[i, 1] * w1
        a2 = U[i, 2] * w2
        for j in range(i, 3):
            m = a0 * U[j, 0]
            m += a1 * U[j, 1]
            m += a2 * U[j, 2]
            out[p, i, j] = m
            out[p, j, i] = m


@numba.njit(**_JIT)
def size_tensors3(pts, data, E, ct, out):  # pragma: no cover - compiled
    """Size tensors of 3D volume cells into ``out``: pts (N, 3) float64, data
    (n, nv) int cell nodes, E (ne, 2) int64 local edges, ct = C_T (float) ->
    out (n, 3, 3) float64, ``out[c] = (sum_e x_e x_e^T) / ct`` with
    ``x_e = pts[data[c, E[e, 1]]] - pts[data[c, E[e, 0]]]`` (edges summed in
    order; no (n, ne, 3) edge-vector array)."""
    n = data.shape[0]
    ne = E.shape[0]
    for c in range(n):
        s00 = 0.0
        s01 = 0.0
        s02 = 0.0
        s11 = 0.0
        s12 = 0.0
        s22 = 0.0
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            x0 = pts[q, 0] - pts[p, 0]
            x1 = pts[q, 1] - pts[p, 1]
            x2 = pts[q, 2] - pts[p, 2]
            s00 += x0 * x0
            s01 += x0 * x1
            s02 += x0 * x2
            s11 += x1 * x1
            s12 += x1 * x2
            s22 += x2 * x2
        out[c, 0, 0] = s00 / ct
        out[c, 0, 1] = s01 / ct
        out[c, 0, 2] = s02 / ct
        out[c, 1, 0] = s01 / ct
        out[c, 1, 1] = s11 / ct
        out[c, 1, 2] = s12 / ct
        out[c, 2, 0] = s02 / ct
        out[c, 2, 1] = s12 / ct
        out[c, 2, 2] = s22 / ct


@numba.njit(cache=True, nogil=True, inline="always")
def _cross_into(a0, a1, a2, b0, b1, b2, v):  # pragma: no cover - compiled
    """``v[:] = a x b`` in ``np.cross``'s arithmetic (``a1 b2 - a2 b1``, ...)."""
    v[0] = a1 * b2 - a2 * b1
    v[1] = a2 * b0 - a0 * b2
    v[2] = a0 * b1 - a1 * b0


@numba.njit(**_JIT)
def surface_size_tensors(pts, data, E, ct, out):  # pragma: no cover - compiled
    """Size tensors of surface cells (triangles / quads in 3D) into ``out``.

    pts (N, 3) float64, data (n, nv) int cell nodes (nv = 3 triangles, 4
    quads), E (ne, 2) int64 local edges, ct = ne / 2 (float) -> out (n, 3, 3)
    float64, ``out[c] = Tb G2 Tb^T + w_max n n^T`` with

    * n: unit normal, the cross of the edges 0->1, 0->2 (triangle) or of the
      diagonals 0->2, 1->3 (quad, non-planar ones included); a zero normal
      (degenerate cell) stays zero;
    * Tb = [t1 t2] (3, 2): t1 the first edge projected on the tangent plane,
      normalised (by at least 1e-300), t2 = n x t1;
    * G2 = (sum_e x2_e x2_e^T) / ct, x2_e = Tb^T x_e the edges in tangent
      coordinates; w_max its largest eigenvalue (``metric.sym_eigh``'s closed
      form), the size along the normal is the cell's largest tangent size.

    The operations of ``metric._surface_size_tensor_numpy`` in its order
    (bit-identical, pinned by tests/test_surface_size_kernel.py); no
    (n, ne, 3) edge-vector array.
    """
    n = data.shape[0]
    ne = E.shape[0]
    quad = data.shape[1] == 4
    nv = np.empty(3)  # unit normal
    t1 = np.empty(3)
    t2 = np.empty(3)
    T = np.empty((3, 2))  # tangent basis as columns
    x2 = np.empty((ne, 2))  # edges in tangent coordinates
    G2 = np.empty((2, 2))
    for c in range(n):
        # normal: triangle edges from corner 0, or the quad's diagonals
        i0 = data[c, 0]
        i1 = data[c, 1]
        i2 = data[c, 2]
        if quad:
            i3 = data[c, 3]
            _cross_into(pts[i2, 0] - pts[i0, 0], pts[i2, 1] - pts[i0, 1], pts[i2, 2] - pts[i0, 2],
                        pts[i3, 0] - pts[i1, 0], pts[i3, 1] - pts[i1, 1], pts[i3, 2] - pts[i1, 2], nv)
        else:
            _cross_into(pts[i1, 0] - pts[i0, 0], pts[i1, 1] - pts[i0, 1], pts[i1, 2] - pts[i0, 2],
                        pts[i2, 0] - pts[i0, 0], pts[i2, 1] - pts[i0, 1], pts[i2, 2] - pts[i0, 2], nv)
        nn = np.sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2])
        if not nn > 0:  # degenerate cell: the normal stays (0 or NaN) / 1
            nn = 1.0
        for i in range(3):
            nv[i] = nv[i] / nn
        # t1: the first edge minus its normal component, normalised
        p = data[c, E[0, 0]]
        q = data[c, E[0, 1]]
        y0 = pts[q, 0] - pts[p, 0]
        y1 = pts[q, 1] - pts[p, 1]
        y2 = pts[q, 2] - pts[p, 2]
        s = y0 * nv[0] + y1 * nv[1] + y2 * nv[2]
        t1[0] = y0 - s * nv[0]
        t1[1] = y1 - s * nv[1]
        t1[2] = y2 - s * nv[2]
        tn = np.sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2])
        if tn < 1e-300:  # (NaN stays NaN, as np.maximum)
            tn = 1e-300
        for i in range(3):
            t1[i] = t1[i] / tn
        _cross_into(nv[0], nv[1], nv[2], t1[0], t1[1], t1[2], t2)
        for i in range(3):
            T[i, 0] = t1[i]
            T[i, 1] = t2[i]
        # edges in tangent coordinates, summed over i from 0.0 (as einsum)
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            y0 = pts[q, 0] - pts[p, 0]
            y1 = pts[q, 1] - pts[p, 1]
            y2 = pts[q, 2] - pts[p, 2]
            for k in range(2):
                a = 0.0
                a += y0 * T[0, k]
                a += y1 * T[1, k]
                a += y2 * T[2, k]
                x2[e, k] = a
        # tangent Gram tensor / C_T, summed over the edges from 0.0
        for k in range(2):
            for m in range(2):
                a = 0.0
                for e in range(ne):
                    a += x2[e, k] * x2[e, m]
                G2[k, m] = a / ct
        # largest eigenvalue, sym_eigh's closed form m + hypot((a - c) / 2, b)
        ga = G2[0, 0]
        gb = 0.5 * (G2[0, 1] + G2[1, 0])
        gc = G2[1, 1]
        wmax = 0.5 * (ga + gc) + np.hypot(0.5 * (ga - gc), gb)
        # G = Tb G2 Tb^T (sum over k, l from 0.0) + (w_max n_i) n_j
        for i in range(3):
            wn = wmax * nv[i]
            for j in range(3):
                a = 0.0
                for k in range(2):
                    for m in range(2):
                        a += T[i, k] * G2[k, m] * T[j, m]
                out[c, i, j] = a + wn * nv[j]


@numba.njit(**_JIT)
def cell_eigen3(G, tiny, with_metric=True):  # pragma: no cover - compiled
    """From the cell size tensors G (n, 3, 3): the clamped eigenvalues'
    square roots and two tensors, one Jacobi decomposition per cell.

    Returns
    -------
    s : (n, 3) float64, ``sqrt(max(w, tiny))`` ascending (the cell sizes).
    half : (n, 3, 3) float64, ``V diag(s) V^T = G^1/2 = M_T^-1/2``.
    cellM : (n, 3, 3) float64, ``V diag(1 / max(w, tiny)) V^T = M_T``;
        (0, 3, 3) when ``with_metric`` is False (not computed).
    """
    n = G.shape[0]
    s = np.empty((n, 3))
    half = np.empty((n, 3, 3))
    cm = np.empty((n if with_metric else 0, 3, 3))
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    U = np.empty((3, 3))
    for p in range(n):
        for i in range(3):
            for j in range(i, 3):
                a[i, j] = G[p, i, j]
                a[j, i] = G[p, i, j]
        _jacobi3(a, v)
        o0, o1, o2 = _order3(a)
        w0 = max(a[o0, o0], tiny)
        w1 = max(a[o1, o1], tiny)
        w2 = max(a[o2, o2], tiny)
        for i in range(3):
            U[i, 0] = v[i, o0]
            U[i, 1] = v[i, o1]
            U[i, 2] = v[i, o2]
        s0 = np.sqrt(w0)
        s1 = np.sqrt(w1)
        s2 = np.sqrt(w2)
        s[p, 0] = s0
        s[p, 1] = s1
        s[p, 2] = s2
        _compose_into(s0, s1, s2, U, half, p)
        if with_metric:
            _compose_into(1.0 / w0, 1.0 / w1, 1.0 / w2, U, cm, p)
    return s, half, cm


@numba.njit(**_JIT)
def point_eigen3(indptr, indices, data, s, half, correct, hfloor):  # pragma: no cover - compiled
    """Point metric from the cells' sizes, one pass per point (3D).

    indptr, indices, data : the (N, n_cells) CSR mean matrix A (row i: the
        cells of point i with weights summing to 1; entries summed in CSR
        order, like scipy's ``A @ X``).
    s : (n_cells, 3) ascending cell sizes; half : (n_cells, 3, 3) ``M_T^-1/2``.
    correct : bool, the eigenvalue correction (sizes = ``A @ s``) or not
        (sizes = the eigenvalues of ``A @ half``).
    hfloor : smallest size kept.

    Returns
    -------
    M : (N, 3, 3) ``U diag(h^-2) U^T``; h : (N, 3) ascending sizes used;
    U : (N, 3, 3) unit eigenvectors of ``A @ half`` (columns, ascending).
    Points in no cell (empty row or zero weight) get h = 1, U = I.
    """
    n = indptr.shape[0] - 1
    M = np.empty((n, 3, 3))
    h = np.empty((n, 3))
    Uo = np.empty((n, 3, 3))
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    U = np.empty((3, 3))
    for p in range(n):
        m00 = 0.0
        m01 = 0.0
        m02 = 0.0
        m11 = 0.0
        m12 = 0.0
        m22 = 0.0
        h0 = 0.0
        h1 = 0.0
        h2 = 0.0
        tot = 0.0
        for k in range(indptr[p], indptr[p + 1]):
            c = indices[k]
            wt = data[k]
            tot += wt
            m00 += wt * half[c, 0, 0]
            m01 += wt * half[c, 0, 1]
            m02 += wt * half[c, 0, 2]
            m11 += wt * half[c, 1, 1]
            m12 += wt * half[c, 1, 2]
            m22 += wt * half[c, 2, 2]
            h0 += wt * s[c, 0]
            h1 += wt * s[c, 1]
            h2 += wt * s[c, 2]
        if not tot > 0.0:
            for i in range(3):
                for j in range(3):
                    U[i, j] = 1.0 if i == j else 0.0
            h0 = 1.0
            h1 = 1.0
            h2 = 1.0
        else:
            a[0, 0] = m00
            a[0, 1] = m01
            a[0, 2] = m02
            a[1, 0] = m01
            a[1, 1] = m11
            a[1, 2] = m12
            a[2, 0] = m02
            a[2, 1] = m12
            a[2, 2] = m22
            _jacobi3(a, v)
            o0, o1, o2 = _order3(a)
            for i in range(3):
                U[i, 0] = v[i, o0]
                U[i, 1] = v[i, o1]
                U[i, 2] = v[i, o2]
            if not correct:
                h0 = a[o0, o0]
                h1 = a[o1, o1]
                h2 = a[o2, o2]
            h0 = max(h0, hfloor)
            h1 = max(h1, hfloor)
            h2 = max(h2, hfloor)
        h[p, 0] = h0
        h[p, 1] = h1
        h[p, 2] = h2
        for i in range(3):
            for j in range(3):
                Uo[p, i, j] = U[i, j]
        _compose_into(h0 ** -2.0, h1 ** -2.0, h2 ** -2.0, U, M, p)
    return M, h, Uo


# ------------------------------------------------------------------ edge / face keys
@numba.njit(**_JIT)
def edge_keys(data, E, c0, k1, off):  # pragma: no cover - compiled
    """Sorted node pairs of the local edges of a block straight into key
    arrays: data (n, nv) int cell nodes, E (ne, 2) int64 local edges, c0, k1
    (m,) int32/int64 outputs, row ``off + c * ne + e`` = (min, max) of cell
    c's edge e (the rows of :func:`edge_pairs`, as two columns)."""
    n = data.shape[0]
    ne = E.shape[0]
    for c in range(n):
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            r = off + c * ne + e
            if p <= q:
                c0[r] = p
                k1[r] = q
            else:
                c0[r] = q
                k1[r] = p


@numba.njit(**_JIT)
def face_keys(data, F, off, gid0, hi, a, c0, k1, k2, own):  # pragma: no cover - compiled
    """Faces of size k of a block, rows and grouping keys in one pass.

    data (n, nv) int cell nodes; F (nf, k) int64 local faces of one size (k =
    2, 3 or 4); rows ``off + f * n + c`` (face-major, then cells: the order of
    ``concatenate([data[:, F[f]] for f])``) receive ``a`` (m, k) int64 the
    oriented nodes, ``own`` (m,) int64 = gid0 + c, and the keys of the sorted
    nodes s0 <= s1 <= ...: ``c0 = s0``, ``k1 = s1`` (k = 2) or
    ``s1 * hi + s2`` (k >= 3), ``k2 = s3`` (k = 4; k2 unused otherwise).
    hi > every node id.
    """
    n = data.shape[0]
    nf = F.shape[0]
    k = F.shape[1]
    t = np.empty(4, np.int64)
    for f in range(nf):
        for c in range(n):
            r = off + f * n + c
            for j in range(k):
                v = data[c, F[f, j]]
                a[r, j] = v
                t[j] = v
            _sort_small(t, k)
            c0[r] = t[0]
            if k == 2:
                k1[r] = t[1]
            else:
                k1[r] = t[1] * hi + t[2]
                if k == 4:
                    k2[r] = t[3]
            own[r] = gid0 + c


# ------------------------------------------------------------------ H-shock
@numba.njit(**_JIT)
def hshock_edges(lP, lQ, qP, qQ, L, P, Q, logb, thr, le):  # pragma: no cover - compiled
    """One H-shock sweep over some edges, after the logarithms (numpy's).

    lP, lQ (m,) ``log(qP)``, ``log(qQ)``; qP, qQ (m,) ``v^T M v`` at both
    ends; L (m,) edge lengths; P, Q (m,) int64 end points; logb = log beta;
    thr = ``logb * (1 + 1e-9)``; le (N,) float64, updated in place:
    ``le[big] = min(le[big], l logb - |lr|)`` over the shocked edges (the
    point with the larger size), as ``metric.hshock``'s ``np.minimum.at``.
    The same IEEE operations in the same order as the numpy form:
    ``lr = 0.5 (lP - lQ)``, ``l = (0.5 L) (sqrt qP + sqrt qQ)``,
    ``|lr| / l > thr``. Returns the number of shocked edges.
    """
    nb = 0
    for e in range(P.shape[0]):
        lr = 0.5 * (lP[e] - lQ[e])
        l = 0.5 * L[e] * (np.sqrt(qP[e]) + np.sqrt(qQ[e]))
        alr = abs(lr)
        if alr / l > thr:
            nb += 1
            leta = l * logb - alr
            big = Q[e] if lr > 0 else P[e]
            if leta < le[big]:
                le[big] = leta
    return nb


# ------------------------------------------------------------------ layering
@numba.njit(**_JIT)
def directed_csr(E, n, indptr, indices, data):  # pragma: no cover - compiled
    """CSR of the directed edges of a sorted edge list, in place.

    E (m, 2) int64 unique rows sorted lexicographically with E[:, 0] <
    E[:, 1]; n points; indptr (n + 1,), indices (2 m,) int32/int64, data
    (2 m,) int64 outputs. Row i lists its lower neighbours (edges (j, i),
    data = m + e + 1) then its upper ones (edges (i, j), data = e + 1), both
    ascending: the sorted CSR of ``U + U'`` with U (i, j) = e + 1 and the
    lower triangle ``m + e + 1``.
    """
    m = E.shape[0]
    for i in range(n + 1):
        indptr[i] = 0
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    for e in range(m):  # (j, i) for a fixed i in increasing j: E is sorted
        i = E[e, 1]
        q = pos[i]
        indices[q] = E[e, 0]
        data[q] = m + e + 1
        pos[i] = q + 1
    for e in range(m):
        i = E[e, 0]
        q = pos[i]
        indices[q] = E[e, 1]
        data[q] = e + 1
        pos[i] = q + 1


# ------------------------------------------------------------------ selection
@numba.njit(**_JIT)
def metric_edge_length(pts, M, E):  # pragma: no cover - compiled
    """Metric length of edges: pts (N, g) float64, M (N, d, d) float64 with
    d <= g, E (m, 2) int64 -> (m,) float64, ``0.5 (la + lb)`` with
    ``la = sqrt(v^T M_a v)``, v = (pts[b] - pts[a])[:d].

    The quadratic form sums ``v_i M_ij v_j`` with i outer, j inner, left to
    right from 0.0: the order of ``np.einsum("ei,eij,ej->e", ...)``, so the
    result equals the numpy form of ``selection.metric_edge_length`` bit for
    bit, without its (m, d, d) gathered metrics.
    """
    m = E.shape[0]
    d = M.shape[1]
    out = np.empty(m)
    v = np.empty(3)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        for i in range(d):
            v[i] = pts[b, i] - pts[a, i]
        qa = 0.0
        for i in range(d):
            for j in range(d):
                qa += v[i] * M[a, i, j] * v[j]
        qb = 0.0
        for i in range(d):
            for j in range(d):
                qb += v[i] * M[b, i, j] * v[j]
        out[e] = 0.5 * (np.sqrt(qa) + np.sqrt(qb))
    return out


@numba.njit(**_JIT)
def spacing_mask(E, L, n, beta):  # pragma: no cover - compiled
    """Spacing conflicts: E (m, 2) int64 edges, L (m,) float64 lengths, n
    points -> (m,) bool ``L < beta (Sp[a] + Sp[b])`` with ``Sp = 0.5 nn``,
    nn (n,) the smallest L at each point (inf where none; NaN propagates as
    in ``np.minimum.at``)."""
    m = E.shape[0]
    nn = np.full(n, np.inf)
    for e in range(m):
        x = L[e]
        for s in range(2):
            p = E[e, s]
            y = nn[p]
            if y != y:
                continue
            if x != x or x < y:
                nn[p] = x
    out = np.empty(m, np.bool_)
    for e in range(m):
        out[e] = L[e] < beta * (0.5 * nn[E[e, 0]] + 0.5 * nn[E[e, 1]])
    return out


@numba.njit(**_JIT)
def _both_csr(E, n):  # pragma: no cover - compiled
    """CSR of an undirected edge list, both directions: E (m, 2) int64 ->
    indptr (n + 1,) int64, adj (2 m,) int64 (a row lists, edge by edge,
    the other end of every edge at the point)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    adj = np.empty(2 * m, np.int64)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        adj[pos[a]] = b
        pos[a] += 1
        adj[pos[b]] = a
        pos[b] += 1
    return indptr, adj


@numba.njit(**_JIT)
def luby_rounds(E, pr, state, forced, max_rounds):  # pragma: no cover - compiled
    """Luby rounds of ``selection.luby_mis``, in place on ``state``.

    E (m, 2) int64 edges; pr (n,) float64 strict priorities; state (n,) int8
    (0 undecided, 1 in, -1 out; forced points already 1); forced (n,) bool.
    First the undecided neighbours of forced points go out; then, per round
    (at most ``max_rounds``), every undecided point whose priority is above
    the largest priority of its undecided neighbours (``np.maximum`` over
    them: NaN propagates, no neighbour = -inf) joins, and the undecided
    neighbours of the round's winners go out. Left undecided points join.
    The same rounds as the numpy form, evaluated on the undecided points only.
    """
    n = state.shape[0]
    indptr, adj = _both_csr(E, n)
    for p in range(n):
        if forced[p]:
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    state[q] = -1
    und = np.empty(n, np.int64)
    nu = 0
    for p in range(n):
        if state[p] == 0:
            und[nu] = p
            nu += 1
    win = np.empty(n, np.int64)
    for _r in range(max_rounds):
        if nu == 0:
            break
        nw = 0
        for i in range(nu):
            p = und[i]
            best = -np.inf
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    x = pr[q]
                    if best != best:
                        continue
                    if x != x or x > best:
                        best = x
            if pr[p] > best:
                win[nw] = p
                nw += 1
        for i in range(nw):
            state[win[i]] = 1
        for i in range(nw):
            p = win[i]
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    state[q] = -1
        k = 0
        for i in range(nu):
            if state[und[i]] == 0:
                und[k] = und[i]
                k += 1
        nu = k
    for i in range(nu):
        state[und[i]] = 1


@numba.njit(cache=True, nogil=True, inline="always")
def _before(la, ba, lb, bb):  # pragma: no cover - compiled
    """(la, ba) before (lb, bb) in ``np.lexsort((b, L))`` order (NaN last)."""
    if la != la:
        if lb != lb:
            return ba < bb
        return False
    if lb != lb:
        return True
    if la < lb:
        return True
    if la > lb:
        return False
    return ba < bb


@numba.njit(**_JIT)
def nearest_target(remove_mask, keep_mask, E, L, rank):  # pragma: no cover - compiled
    """``selection.nearest_target``: for every point p with remove_mask[p],
    the rank-th of its neighbours q (through E (m, 2) int64, both
    directions) with keep_mask[q], ordered by (L, q) (NaN lengths last).

    Returns (remove, keep) int64, ascending in remove (points with at most
    ``rank`` such neighbours are left out).
    """
    n = remove_mask.shape[0]
    m = E.shape[0]
    cnt = np.zeros(n + 1, np.int64)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        if remove_mask[a] and keep_mask[b]:
            cnt[a + 1] += 1
        if remove_mask[b] and keep_mask[a]:
            cnt[b + 1] += 1
    for i in range(n):
        cnt[i + 1] += cnt[i]
    tot = cnt[n]
    nb = np.empty(tot, np.int64)
    nl = np.empty(tot)
    pos = cnt[:-1].copy()
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        if remove_mask[a] and keep_mask[b]:
            nb[pos[a]] = b
            nl[pos[a]] = L[e]
            pos[a] += 1
        if remove_mask[b] and keep_mask[a]:
            nb[pos[b]] = a
            nl[pos[b]] = L[e]
            pos[b] += 1
    nr = 0
    for p in range(n):
        if cnt[p + 1] - cnt[p] > rank:
            nr += 1
    rem = np.empty(nr, np.int64)
    tgt = np.empty(nr, np.int64)
    k = 0
    for p in range(n):
        lo = cnt[p]
        up = cnt[p + 1]
        if up - lo <= rank:
            continue
        # insertion sort of the row by (L, q): rows are short
        for s in range(lo + 1, up):
            xl = nl[s]
            xb = nb[s]
            t = s - 1
            while t >= lo and _before(xl, xb, nl[t], nb[t]):
                nl[t + 1] = nl[t]
                nb[t + 1] = nb[t]
                t -= 1
            nl[t + 1] = xl
            nb[t + 1] = xb
        rem[k] = p
        tgt[k] = nb[lo + rank]
        k += 1
    return rem, tgt


@numba.njit(cache=True, nogil=True, inline="always")
def _find(parent, i):  # pragma: no cover - compiled
    """Root of i with path halving (roots are the smallest member)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True, inline="always")
def _union(parent, i, j):  # pragma: no cover - compiled
    """Join the sets of i and j under the smaller root. (The twin of
    ``_skernels._union``, kept per module: numba's cache of a caller does not see
    changes to an inlined function of another file.)"""
    ri = _find(parent, i)
    rj = _find(parent, j)
    if ri < rj:
        parent[rj] = ri
    elif rj < ri:
        parent[ri] = rj


@numba.njit(**_JIT)
def union_cells(data, rid, lay, parent):  # pragma: no cover - compiled
    """Join, cell by cell, the marked nodes of the same layer.

    data (n, k) int cell nodes; rid (N,) int64 index of a node among the
    marked ones (-1 unmarked); lay (R,) int64 layer of each marked node;
    parent (R,) int64 union-find forest, updated in place (a root is the
    smallest index of its set).
    """
    n, k = data.shape
    for c in range(n):
        for s in range(k):
            i = rid[data[c, s]]
            if i < 0:
                continue
            for t in range(s + 1, k):
                j = rid[data[c, t]]
                if j < 0 or lay[j] != lay[i]:
                    continue
                _union(parent, i, j)


@numba.njit(**_JIT)
def forest_labels(parent):  # pragma: no cover - compiled
    """(R,) int64 component labels of a union-find forest whose roots are the
    smallest members, numbered by their smallest member (the labels of
    ``scipy.sparse.csgraph.connected_components``)."""
    R = parent.shape[0]
    lab = np.empty(R, np.int64)
    g = 0
    for i in range(R):
        r = _find(parent, i)
        if r == i:
            lab[i] = g
            g += 1
        else:
            lab[i] = lab[r]
    return lab


@numba.njit(**_JIT)
def bfs_levels(E, use, seeds, n):  # pragma: no cover - compiled
    """Breadth-first levels from several seeds: E (m, 2) int64 edges, use (m,)
    bool edges that may be crossed (both ways), seeds (S,) int64 -> (n,)
    int64, 1 at the seeds, 1 + graph distance to the nearest seed, -1 where
    not reached (the distances of an unweighted shortest path from a
    virtual node joined to every seed)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        if use[e]:
            indptr[E[e, 0] + 1] += 1
            indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    adj = np.empty(indptr[n], np.int64)
    for e in range(m):
        if use[e]:
            a = E[e, 0]
            b = E[e, 1]
            adj[pos[a]] = b
            pos[a] += 1
            adj[pos[b]] = a
            pos[b] += 1
    d = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    qe = 0
    for s in seeds:
        if d[s] < 0:
            d[s] = 1
            queue[qe] = s
            qe += 1
    qh = 0
    while qh < qe:
        p = queue[qh]
        qh += 1
        for t in range(indptr[p], indptr[p + 1]):
            q = adj[t]
            if d[q] < 0:
                d[q] = d[p] + 1
                queue[qe] = q
                qe += 1
    return d


@numba.njit(**_JIT)
def face_firsts(ce, data, F, gid0, seen, faces, owner):  # pragma: no cover - compiled
    """First occurrences of a block's faces that are edges (2D cells): ce (n,
    nf) int64 edge id of every local face; data (n, nv) cell nodes; F (nf, 2)
    int64 local faces; gid0 global index of the block's first cell; seen
    (E,) bool, faces (E, 2) int64, owner (E,) int64 updated in place. Rows
    are visited face-major, then cell (the row order of ``face_keys``); the
    first visit of an edge writes its oriented nodes and its owner."""
    n, nf = ce.shape
    for f in range(nf):
        for c in range(n):
            g = ce[c, f]
            if not seen[g]:
                seen[g] = True
                faces[g, 0] = data[c, F[f, 0]]
                faces[g, 1] = data[c, F[f, 1]]
                owner[g] = gid0 + c


@numba.njit(**_JIT)
def face_key_cols(data, F, off, hi, c0, k1, k2):  # pragma: no cover - compiled
    """The grouping keys of :func:`face_keys` only (no oriented rows, no
    owners): rows ``off + f * n + c``, ``c0 = s0``, ``k1 = s1`` (k = 2) or
    ``s1 * hi + s2`` (k >= 3), ``k2 = s3`` (k = 4) of the sorted nodes."""
    n = data.shape[0]
    nf = F.shape[0]
    k = F.shape[1]
    t = np.empty(4, np.int64)
    for f in range(nf):
        for c in range(n):
            r = off + f * n + c
            for j in range(k):
                t[j] = data[c, F[f, j]]
            _sort_small(t, k)
            c0[r] = t[0]
            if k == 2:
                k1[r] = t[1]
            else:
                k1[r] = t[1] * hi + t[2]
                if k == 4:
                    k2[r] = t[3]


@numba.njit(**_JIT)
def face_rows(first, data, F, off, gid0, faces, owner):  # pragma: no cover - compiled
    """Oriented nodes and owners of the first occurrences that fall in one
    block's rows: first (u,) int64 row of every group; rows ``off + f * n +
    c`` (n = len(data)) are face F[f] of cell c; faces (u, k) int64, owner
    (u,) int64 written where ``off <= first[g] < off + nf * n``."""
    n = data.shape[0]
    nf, k = F.shape
    up = off + nf * n
    for g in range(first.shape[0]):
        r = first[g]
        if r < off or r >= up:
            continue
        f = (r - off) // n
        c = (r - off) - f * n
        for j in range(k):
            faces[g, j] = data[c, F[f, j]]
        owner[g] = gid0 + c


@numba.njit(**_JIT)
def face_sorted_rows(first, c0, k1, k2, hi, k):  # pragma: no cover - compiled
    """(u, k) int64 sorted nodes of the first occurrences from the keys of
    :func:`face_key_cols` (``k1 = s1 * hi + s2`` for k >= 3)."""
    u = first.shape[0]
    out = np.empty((u, k), np.int64)
    for g in range(u):
        r = first[g]
        out[g, 0] = c0[r]
        x = np.int64(k1[r])
        if k == 2:
            out[g, 1] = x
        else:
            out[g, 1] = x // hi
            out[g, 2] = x % hi
            if k == 4:
                out[g, 3] = k2[r]
    return out


# ------------------------------------------------------------------ H-shock parts
@numba.njit(**_JIT)
def edge_length_forms(pts, M, E):  # pragma: no cover - compiled
    """Euclidean lengths and end-point quadratic forms of edges, one pass:
    pts (N, d) float64, M (N, d, d) float64, E (m, 2) int64 ->
    L (m,) ``sqrt(x . x)`` (x = pts[b] - pts[a], summed left to right as
    ``np.einsum("ei,ei->e")``), qP, qQ (m,) ``v^T M v`` at both ends with
    v = x / L (as :func:`edge_quadratic_forms`; NaN where L = 0)."""
    m = E.shape[0]
    d = pts.shape[1]
    L = np.empty(m)
    qP = np.empty(m)
    qQ = np.empty(m)
    x = np.empty(3)
    v = np.empty(3)
    for e in range(m):
        p = E[e, 0]
        q = E[e, 1]
        s = 0.0
        for i in range(d):
            x[i] = pts[q, i] - pts[p, i]
            s += x[i] * x[i]
        le = np.sqrt(s)
        L[e] = le
        for i in range(d):
            v[i] = x[i] / le
        ap = 0.0
        aq = 0.0
        for i in range(d):
            for j in range(i, d):
                f = 1.0 if i == j else 2.0
                w = v[i] * v[j] * f
                ap += M[p, i, j] * w
                aq += M[q, i, j] * w
        qP[e] = ap
        qQ[e] = aq
    return L, qP, qQ


# ------------------------------------------------------------------ 2D cell metric
@numba.njit(**_JIT)
def size_tensors2(pts, data, E, ct, out):  # pragma: no cover - compiled
    """2D size tensors ``G_T = (sum_e x_e x_e^T) / C_T`` of a block into out
    (n, 2, 2): pts (N, 2) float64, data (n, nv) cell nodes, E (ne, 2) int64
    local edges, ct = C_T. The sums run over the edges left to right from 0.0
    (as ``metric._outer_sum``'s einsum), then one division by ct."""
    n = data.shape[0]
    ne = E.shape[0]
    for c in range(n):
        s00 = 0.0
        s01 = 0.0
        s11 = 0.0
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            x0 = pts[q, 0] - pts[p, 0]
            x1 = pts[q, 1] - pts[p, 1]
            s00 += x0 * x0
            s01 += x0 * x1
            s11 += x1 * x1
        out[c, 0, 0] = s00 / ct
        out[c, 0, 1] = s01 / ct
        out[c, 1, 0] = s01 / ct
        out[c, 1, 1] = s11 / ct


@numba.njit(cache=True, nogil=True, inline="always")
def _compose2_cs(w0, w1, cs, sn, out, p):  # pragma: no cover - compiled
    """``compose`` of one 2x2 matrix with V = [[-sn, cs], [cs, sn]] (the
    columns of ``metric.sym_eigh``), the same products in the same order."""
    v00 = -sn
    v01 = cs
    v10 = cs
    v11 = sn
    a00 = v00 * w0
    a01 = v01 * w1
    a10 = v10 * w0
    a11 = v11 * w1
    m = a00 * v00
    m += a01 * v01
    out[p, 0, 0] = m
    m = a00 * v10
    m += a01 * v11
    out[p, 0, 1] = m
    out[p, 1, 0] = m
    m = a10 * v10
    m += a11 * v11
    out[p, 1, 1] = m


@numba.njit(**_JIT)
def cell_parts2(w, cs, sn, tiny, with_metric=True):  # pragma: no cover - compiled
    """Cell sizes, ``G^1/2`` and cell metric of 2D size tensors from their
    eigen-parts: w (n, 2) ascending eigenvalues, cs, sn (n,) cos / sin of the
    direction angle -> s (n, 2) = sqrt(max(w, tiny)), half (n, 2, 2) =
    compose(s, V), cellM (n, 2, 2) = compose(1 / max(w, tiny), V), with V =
    [[-sn, cs], [cs, sn]]: ``metric._point_metric_parts``' 2D steps, bit for bit.
    cellM is (0, 2, 2) (not computed) when ``with_metric`` is False."""
    n = w.shape[0]
    s = np.empty((n, 2))
    half = np.empty((n, 2, 2))
    cellM = np.empty((n if with_metric else 0, 2, 2))
    for p in range(n):
        w0 = w[p, 0]
        w1 = w[p, 1]
        if w0 < tiny:
            w0 = tiny
        if w1 < tiny:
            w1 = tiny
        s0 = np.sqrt(w0)
        s1 = np.sqrt(w1)
        s[p, 0] = s0
        s[p, 1] = s1
        _compose2_cs(s0, s1, cs[p], sn[p], half, p)
        if with_metric:
            _compose2_cs(1.0 / w0, 1.0 / w1, cs[p], sn[p], cellM, p)
    return s, half, cellM


@numba.njit(**_JIT)
def point_means2(indptr, indices, data, s, half, correct):  # pragma: no cover - compiled
    """Point means of the 2D cell parts, one pass per point, and the closed-form
    eigen-parts of the averaged ``M_T^-1/2`` (``eig2_parts``).

    indptr, indices, data : the (N, n_cells) CSR mean matrix A (entries summed
        in CSR order from 0.0, like scipy's ``A @ X``).
    s : (n_cells, 2) ascending cell sizes; half : (n_cells, 2, 2) ``M_T^-1/2``.
    correct : sizes = ``A @ s`` (the eigenvalue correction) or the eigenvalues
        of ``Hm = A @ half``.

    Returns
    -------
    h : (N, 2) the sizes before the floor (``A @ s`` or the eigenvalues of Hm).
    y, x : (N,) ``eig2_parts(Hm)``'s angle parts (direction ``atan2(y, x) / 2``).
    orphan : (N,) bool, points in no cell (row weights not summing above 0).
    """
    n = indptr.shape[0] - 1
    h = np.empty((n, 2))
    y = np.empty(n)
    x = np.empty(n)
    orphan = np.empty(n, np.bool_)
    for p in range(n):
        m00 = 0.0
        m01 = 0.0
        m10 = 0.0
        m11 = 0.0
        h0 = 0.0
        h1 = 0.0
        tot = 0.0
        for k in range(indptr[p], indptr[p + 1]):
            c = indices[k]
            wt = data[k]
            tot += wt
            m00 += wt * half[c, 0, 0]
            m01 += wt * half[c, 0, 1]
            m10 += wt * half[c, 1, 0]
            m11 += wt * half[c, 1, 1]
            h0 += wt * s[c, 0]
            h1 += wt * s[c, 1]
        # eig2_parts of [[m00, m01], [m10, m11]]
        b = 0.5 * (m01 + m10)
        if not correct:
            mm = 0.5 * (m00 + m11)
            r = np.hypot(0.5 * (m00 - m11), b)
            h0 = mm - r
            h1 = mm + r
        h[p, 0] = h0
        h[p, 1] = h1
        y[p] = 2.0 * b
        x[p] = m00 - m11
        orphan[p] = not tot > 0.0
    return h, y, x, orphan


@numba.njit(**_JIT)
def point_compose2(w2, cs, sn, orphan):  # pragma: no cover - compiled
    """``compose(w2, U)`` of 2D points with U = [[-sn, cs], [cs, sn]] (the
    columns of ``metric.sym_eigh``), U = I at the orphan points: w2 (N, 2),
    cs, sn (N,), orphan (N,) bool -> (N, 2, 2), the same products in the same
    order as ``compose``."""
    n = w2.shape[0]
    M = np.empty((n, 2, 2))
    for p in range(n):
        if orphan[p]:
            w0 = w2[p, 0]
            w1 = w2[p, 1]
            # compose with V = I: V00 w0 V00 + V01 w1 V01 etc.
            a00 = 1.0 * w0
            a01 = 0.0 * w1
            a10 = 0.0 * w0
            a11 = 1.0 * w1
            m = a00 * 1.0
            m += a01 * 0.0
            M[p, 0, 0] = m
            m = a00 * 0.0
            m += a01 * 1.0
            M[p, 0, 1] = m
            M[p, 1, 0] = m
            m = a10 * 0.0
            m += a11 * 1.0
            M[p, 1, 1] = m
        else:
            _compose2_cs(w2[p, 0], w2[p, 1], cs[p], sn[p], M, p)
    return M


# ------------------------------------------------------------------ smoothing
@numba.njit(**_JIT)
def symmetric_csr(E, w, n):  # pragma: no cover - compiled
    """Canonical CSR of the symmetric matrix with entries w[e] at (a, b) and
    (b, a) for every edge e = (a, b) of E (m, 2) int64, unique rows sorted
    lexicographically with a < b: indptr (n + 1,) int64, indices (2 m,)
    int64, data (2 m,) float64; row i lists its lower neighbours then its
    upper ones, both ascending (sorted columns, no duplicates: the matrix
    scipy builds from the COO triplets)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    indices = np.empty(2 * m, np.int64)
    data = np.empty(2 * m)
    for e in range(m):  # (j, i) for a fixed i in increasing j: E is sorted
        i = E[e, 1]
        q = pos[i]
        indices[q] = E[e, 0]
        data[q] = w[e]
        pos[i] = q + 1
    for e in range(m):
        i = E[e, 0]
        q = pos[i]
        indices[q] = E[e, 1]
        data[q] = w[e]
        pos[i] = q + 1
    return indptr, indices, data


# ------------------------------------------------------------------ edge / face tables
@numba.njit(cache=True, nogil=True, inline="always")
def _sort_small(t, k):  # pragma: no cover - compiled
    """Insertion sort of t[:k] in place (k <= 4 node ids)."""
    for s in range(1, k):
        x = t[s]
        u = s - 1
        while u >= 0 and t[u] > x:
            t[u + 1] = t[u]
            u -= 1
        t[u + 1] = x


@numba.njit(**_JIT)
def edge_table(datas, Es, offs, hi, rows, ends):  # pragma: no cover - compiled
    """Unique edges of cell blocks and the edge id of every cell edge.

    datas : tuple of (n_b, nv_b) int64 cell nodes (node ids in [0, hi));
    Es : tuple of (ne_b, 2) int64 local edges of each block; offs : (nb,)
    int64 first row of each block, row ``offs[b] + c * ne_b + e`` = edge e
    of cell c of block b (the cell-major rows of :func:`edge_keys`); rows,
    ends : (m,) int32/int64 scratch.

    Returns
    -------
    uniq : (E, 2) int64 sorted unique (min, max) node pairs, lexicographic.
    inv : (m,) int64 rank in ``uniq`` of every row.

    The rows are bucketed by their smaller node (counting sort); in each
    bucket the distinct larger nodes are found with a stamp array (no sort of
    the rows), sorted (a few per bucket), and numbered: the same table as
    grouping the sorted rows lexicographically.
    """
    nb = len(datas)
    m = rows.shape[0]
    cnt = np.zeros(hi + 1, np.int64)
    for bi in range(nb):
        data = datas[bi]
        E = Es[bi]
        for c in range(data.shape[0]):
            for e in range(E.shape[0]):
                p = data[c, E[e, 0]]
                q = data[c, E[e, 1]]
                cnt[min(p, q) + 1] += 1
    big = 0
    for v in range(hi):
        big = max(big, cnt[v + 1])
        cnt[v + 1] += cnt[v]
    pos = cnt[:-1].copy()
    for bi in range(nb):
        data = datas[bi]
        E = Es[bi]
        ne = E.shape[0]
        o = offs[bi]
        for c in range(data.shape[0]):
            for e in range(ne):
                p = data[c, E[e, 0]]
                q = data[c, E[e, 1]]
                if p > q:
                    p, q = q, p
                t = pos[p]
                rows[t] = o + c * ne + e
                ends[t] = q
                pos[p] = t + 1
    mark = np.full(hi, -1, np.int64)
    slot = np.empty(hi, np.int64)
    vals = np.empty(max(big, 1), np.int64)
    inv = np.empty(m, np.int64)
    uq = np.empty((m, 2), np.int64)
    g = 0
    for v in range(hi):
        lo = cnt[v]
        up = cnt[v + 1]
        if lo == up:
            continue
        nd = 0
        for t in range(lo, up):
            b = ends[t]
            if mark[b] != v:
                mark[b] = v
                vals[nd] = b
                nd += 1
        if nd <= 16:
            _sort_small(vals, nd)
        else:
            vals[:nd] = np.sort(vals[:nd])
        for s in range(nd):
            slot[vals[s]] = g + s
            uq[g + s, 0] = v
            uq[g + s, 1] = vals[s]
        for t in range(lo, up):
            inv[rows[t]] = slot[ends[t]]
        g += nd
    return uq[:g].copy(), inv



# ------------------------------------------------------------------ sheet sweep masks
@numba.njit(cache=True, nogil=True, inline="always")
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


@numba.njit(cache=True, nogil=True, inline="always")
def _abs_dot(v, h, p, d):  # pragma: no cover - compiled
    """|sum_i v[i] h[p, i]| summed left to right (``np.abs((v * h).sum(1))``)."""
    s = v[0] * h[p, 0]
    for i in range(1, d):
        s += v[i] * h[p, i]
    return abs(s)


@numba.njit(**_JIT)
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


@numba.njit(**_JIT)
def aligned_edge_mask(E, pts, pp, hdir, an, M, max_length, thr):  # pragma: no cover - compiled
    """The edge mask of an aligned-pieces sweep: edges short in the
    coarsened metric whose both ends are free anisotropic points seeing the
    edge along their thin direction.

    E (m, 2) int64, pts (N, g), pp (N,) int64 as in :func:`thin_edge_mask`;
    hdir (N0, d) float64; an (N,) bool per current point; M (N0, d, d)
    float64 the input points' coarsened metric; max_length, thr bounds.

    Returns (m,) bool, ``L < max_length & an[a] & an[b] & |v . hdir_a| >= thr
    & |v . hdir_b| >= thr`` with L the metric length of
    :func:`metric_edge_length` (metric ``M[pp]``) and v the unit edge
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
        for i in range(d):
            x[i] = pts[b, i] - pts[a, i]
        qa = 0.0
        for i in range(d):
            for j in range(d):
                qa += x[i] * M[pa, i, j] * x[j]
        qb = 0.0
        for i in range(d):
            for j in range(d):
                qb += x[i] * M[pb, i, j] * x[j]
        out[e] = 0.5 * (np.sqrt(qa) + np.sqrt(qb)) < max_length
    return out


# ------------------------------------------------------------------ chords, lost measure
@numba.njit(**_JIT)
def chord_pairs(E, layer):  # pragma: no cover - compiled
    """Directed edges from a point of an even layer to a neighbour of the
    layer below: E (m, 2) int64, layer (N,) int64 ->
    a, b (p,) int64, the pairs (E[:, 0] -> E[:, 1]) then (E[:, 1] -> E[:, 0])
    with ``layer[a] > 0``, ``layer[a]`` even and ``layer[b] == layer[a] - 1``
    (the order of ``np.r_[E[:, 0], E[:, 1]][ok]``)."""
    m = E.shape[0]
    cnt = 0
    for s in range(2):
        for e in range(m):
            la = layer[E[e, s]]
            if la > 0 and la % 2 == 0 and layer[E[e, 1 - s]] == la - 1:
                cnt += 1
    a = np.empty(cnt, np.int64)
    b = np.empty(cnt, np.int64)
    q = 0
    for s in range(2):
        for e in range(m):
            la = layer[E[e, s]]
            if la > 0 and la % 2 == 0 and layer[E[e, 1 - s]] == la - 1:
                a[q] = E[e, s]
                b[q] = E[e, 1 - s]
                q += 1
    return a, b


@numba.njit(**_JIT)
def add_rows_at(acc, idx, vals):  # pragma: no cover - compiled
    """``np.add.at(acc, idx, vals)`` for acc (N, c) float64, idx (m,) int64,
    vals (m, c) float64: the rows added in index order (the same sums)."""
    c = acc.shape[1]
    for i in range(idx.shape[0]):
        p = idx[i]
        for j in range(c):
            acc[p, j] += vals[i, j]


@numba.njit(**_JIT)
def moved_cells(data, is_rem, remap):  # pragma: no cover - compiled
    """Cells a dry-run collapse only moves: data (n, nv) int64 cell nodes,
    is_rem (N,) bool removed points, remap (N,) int64 point -> its target.

    Returns (k,) int64 ascending ids of the cells with a removed node whose
    nodes stay pairwise distinct under ``remap``: ``np.flatnonzero`` of
    ``touched`` then of ``full`` in ``selection.prune_candidates``' numpy form
    (``is_rem[data].any(1)``, then the sorted remapped rows without repeats).
    """
    n, nv = data.shape
    out = np.empty(n, np.int64)
    k = 0
    for c in range(n):
        touched = False
        for i in range(nv):
            if is_rem[data[c, i]]:
                touched = True
                break
        if not touched:
            continue
        ok = True
        for i in range(nv):
            ri = remap[data[c, i]]
            for j in range(i + 1, nv):
                if remap[data[c, j]] == ri:
                    ok = False
                    break
            if not ok:
                break
        if ok:
            out[k] = c
            k += 1
    return out[:k].copy()
