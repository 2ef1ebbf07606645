"""Compiled kernels of :mod:`metriccoarsen.volume.metric` (numba).

They compute the cell size tensors (2D, 3D and surface cells), the closed-form
2x2 and the cyclic-Jacobi 3x3 eigen-decompositions, the point means of the
cell metrics with their eigenvalue correction, the compositions
``V diag(w) V^T`` and the H-shock edge sweeps.

Each kernel performs the operations of a numpy form in the same order (no
fast-math, no FMA contraction), so its results are bit-identical to it; it
saves the memory traffic of strided component arrays and of batched
temporaries. The tests pin the kernels against those forms.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**INLINE)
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


@numba.njit(**INLINE)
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


@numba.njit(**JIT)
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


@numba.njit(**INLINE)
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


@numba.njit(**JIT)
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


@numba.njit(**INLINE)
def _cross_into(a0, a1, a2, b0, b1, b2, v):  # pragma: no cover - compiled
    """``v[:] = a x b`` in ``np.cross``'s arithmetic (``a1 b2 - a2 b1``, ...)."""
    v[0] = a1 * b2 - a2 * b1
    v[1] = a2 * b0 - a0 * b2
    v[2] = a0 * b1 - a1 * b0


@numba.njit(**JIT)
def surface_size_tensors(pts, data, E, ct, out):  # pragma: no cover - compiled
    """Size tensors of surface cells (triangles / quads in 3D) into ``out``.

    pts (N, 3) float64, data (n, nv) int cell nodes (nv = 3 triangles, 4
    quads), E (ne, 2) int64 local edges, ct = ne / 2 (float) -> out (n, 3, 3)
    float64, ``out[c] = tb G2 tb^T + w_max n n^T`` with

    * n: unit normal, the cross of the edges 0->1, 0->2 (triangle) or of the
      diagonals 0->2, 1->3 (quad, non-planar ones included); a zero normal
      (degenerate cell) stays zero;
    * tb = [t1 t2] (3, 2): t1 the first edge projected on the tangent plane,
      normalised (by at least 1e-300), t2 = n x t1;
    * G2 = (sum_e x2_e x2_e^T) / ct, x2_e = tb^T x_e the edges in tangent
      coordinates; w_max its largest eigenvalue (``metric.sym_eigh``'s closed
      form), the size along the normal is the cell's largest tangent size.

    The operations of the numpy form in ``tests/reference/metric.py``, in
    its order (bit-identical, pinned by tests/volume/test_metric_jit.py); no
    (n, ne, 3) edge-vector array.
    """
    n = data.shape[0]
    ne = E.shape[0]
    quad = data.shape[1] == 4
    nv = np.empty(3)  # unit normal
    t1 = np.empty(3)
    t2 = np.empty(3)
    tb = np.empty((3, 2))  # tangent basis as columns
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
            tb[i, 0] = t1[i]
            tb[i, 1] = t2[i]
        # edges in tangent coordinates, summed over i from 0.0 (as einsum)
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            y0 = pts[q, 0] - pts[p, 0]
            y1 = pts[q, 1] - pts[p, 1]
            y2 = pts[q, 2] - pts[p, 2]
            for k in range(2):
                a = 0.0
                a += y0 * tb[0, k]
                a += y1 * tb[1, k]
                a += y2 * tb[2, k]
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
        # G = tb G2 tb^T (sum over k, l from 0.0) + (w_max n_i) n_j
        for i in range(3):
            wn = wmax * nv[i]
            for j in range(3):
                a = 0.0
                for k in range(2):
                    for m in range(2):
                        a += tb[i, k] * G2[k, m] * tb[j, m]
                out[c, i, j] = a + wn * nv[j]


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**INLINE)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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
