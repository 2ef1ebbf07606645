"""Compiled kernels of the triangle-surface engine (numba, ``cache=True``).

Why compiled: the cheapest-first order of edge collapses is a sequential
process (each collapse changes the costs and the validity of its neighbours).
Vectorised array code can only approximate it with batches of star-disjoint
collapses, each batch a pass of O(E) array work over the whole surface; a
priority queue over the edges, with the same cost, placement and checks, does
the work in one sweep that touches only the stars it changes (timings in
``benchmarks/README.md``, "surfaces").

The two main kernels (the others prepare the input, fill and compact the
queue and the point -> faces lists):

* :func:`surface_fields` -- per-vertex quadrics (Garland-Heckbert, area
  weighted, plus constraint planes through feature edges) and the target
  metric: curvature metric (size ``sqrt(8 tol / |kappa_i|)`` along each
  principal direction) intersected with the tangent-plane mesh metric scaled
  by the coarsening factor; the intersection is done in each vertex's
  tangent frame (both metrics are tangent-plane metrics; the normal direction
  keeps the larger of the two normal eigenvalues).
* :func:`collapse_greedy` -- cheapest-first half-edge / placed collapses from
  a bucket priority queue with lazy deletion (entries carry the version stamps of both
  ends; a changed end makes the entry stale). Checks before each collapse:
  link condition (genus and manifoldness kept), curve rules (a curve point
  moves only along its curve onto its neighbour; a closed curve that shrinks
  to two points leaves them locked), no normal of a surviving face turning by more than ``maxn`` degrees,
  no degenerate face, no smallest angle falling below ``min(before, floor)``.

State: the sweep kernels and their caller share one int64 vector ``st``
(queue scalars, counters, why a kernel returned), its slots named by the
``ST_*`` constants below.

Point classes ``cls``: 0 free, 1 curve (exactly two feature edges, neighbours
in ``fnb``), 2 locked (corner, non-manifold, user-locked).

Compact layouts: quadrics (n, 10) rows q00 q01 q02 q03 q11 q12 q13 q22 q23 q33;
metrics (n, 6) rows m00 m01 m02 m11 m12 m22.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, tri_squared

# --------------------------------------------------------------------------- small math


@numba.njit(**INLINE)
def _qerr(C, x0, x1, x2):
    e = (C[0] * x0 * x0 + C[4] * x1 * x1 + C[7] * x2 * x2
         + 2.0 * (C[1] * x0 * x1 + C[2] * x0 * x2 + C[5] * x1 * x2 + C[3] * x0 + C[6] * x1 + C[8] * x2) + C[9])
    return e if e > 0.0 else 0.0


@numba.njit(**JIT)
def _sym2_eig(a, b, c):
    """Eigen of [[a, b], [b, c]]: (l1, l2, v1x, v1y) with l1 >= l2, v1 unit for l1."""
    m = 0.5 * (a + c)
    q = np.sqrt(0.25 * (a - c) * (a - c) + b * b)
    l1 = m + q
    l2 = m - q
    vx, vy = b, l1 - a
    wx, wy = l1 - c, b
    if vx * vx + vy * vy < wx * wx + wy * wy:
        vx, vy = wx, wy
    nv = np.sqrt(vx * vx + vy * vy)
    if nv > 1e-300:
        return l1, l2, vx / nv, vy / nv
    return l1, l2, 1.0, 0.0


# --------------------------------------------------------------------------- preparation


@numba.njit(**JIT)
def zorder(P):
    """Permutation (n,) sorting points along a Z-order (Morton) curve, 21 bits per
    axis, so that points near in space are near in memory (the sweep is bound by
    memory latency)."""
    n = P.shape[0]
    lo0, lo1, lo2 = np.inf, np.inf, np.inf
    hi = -np.inf
    for i in range(n):
        lo0 = min(lo0, P[i, 0])
        lo1 = min(lo1, P[i, 1])
        lo2 = min(lo2, P[i, 2])
    for i in range(n):
        hi = max(hi, P[i, 0] - lo0, P[i, 1] - lo1, P[i, 2] - lo2)
    scale = (2.0 ** 21 - 1.0) / hi if hi > 0 else 0.0
    code = np.empty(n, np.uint64)
    for i in range(n):
        c = np.uint64(0)
        for ax in range(3):
            lo = lo0 if ax == 0 else (lo1 if ax == 1 else lo2)
            x = np.uint64(int((P[i, ax] - lo) * scale))
            x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
            x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
            x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
            x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
            x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
            c |= x << np.uint64(ax)
        code[i] = c
    return np.argsort(code, kind="mergesort")


@numba.njit(**JIT)
def renumber_faces(T0, inv, n):
    """Faces (F, 3) with points renumbered by ``inv`` (n,), ordered by their
    smallest new point (a stable counting sort)."""
    F = T0.shape[0]
    key = np.empty(F, np.int64)
    cnt = np.zeros(n + 1, np.int64)
    for f in range(F):
        m = min(inv[T0[f, 0]], inv[T0[f, 1]], inv[T0[f, 2]])
        key[f] = m
        cnt[m + 1] += 1
    for v in range(n):
        cnt[v + 1] += cnt[v]
    T = np.empty((F, 3), np.int64)
    for f in range(F):
        j = cnt[key[f]]
        cnt[key[f]] += 1
        for c in range(3):
            T[j, c] = inv[T0[f, c]]
    return T


@numba.njit(**JIT)
def doubled_faces(T, start, cnt, refs):
    """(F,) bool: faces with the same three points as an earlier face (point ->
    faces lists in ascending face order, :func:`build_refs`)."""
    F = T.shape[0]
    out = np.zeros(F, np.bool_)
    for f in range(F):
        a = min(T[f, 0], T[f, 1], T[f, 2])
        c = max(T[f, 0], T[f, 1], T[f, 2])
        b = T[f, 0] + T[f, 1] + T[f, 2] - a - c
        for t in range(cnt[a]):
            g = refs[start[a] + t]
            if g >= f:
                break
            if out[g]:
                continue
            ga = min(T[g, 0], T[g, 1], T[g, 2])
            gc = max(T[g, 0], T[g, 1], T[g, 2])
            if ga == a and gc == c and T[g, 0] + T[g, 1] + T[g, 2] - ga - gc == b:
                out[f] = True
                break
    return out


# --------------------------------------------------------------------------- fields


@numba.njit(**JIT)
def surface_fields(P, T, ea, eb, tol, h_max, c2):
    """Per-vertex quadrics and target metrics of a triangle surface.

    P (n, 3) float64; T (F, 3) int64; ea, eb (E,) int64 unique edges;
    tol: geometric tolerance (length); h_max: largest size; c2: area coarsening
    factor (current / target faces).

    Returns Q (n, 10), M (n, 6), unit face normals (F, 3), sine of each face's
    smallest angle (F,), unit vertex normals
    (n, 3), kappa (n, 2) principal curvatures (|k0| >= |k1|), mean face area.
    """
    n = P.shape[0]
    F = T.shape[0]
    Q = np.zeros((n, 10))
    L = np.zeros((n, 6))  # vertex sums of the faces' length distribution tensors
    cnt = np.zeros(n)
    nrm = np.zeros((n, 3))
    fn = np.empty((F, 3))
    smin = np.empty(F)  # sine of each face's smallest angle
    area_sum = 0.0
    for f in range(F):
        i, j, k = T[f, 0], T[f, 1], T[f, 2]
        ax, ay, az = P[j, 0] - P[i, 0], P[j, 1] - P[i, 1], P[j, 2] - P[i, 2]
        bx, by, bz = P[k, 0] - P[i, 0], P[k, 1] - P[i, 1], P[k, 2] - P[i, 2]
        cx, cy, cz = P[k, 0] - P[j, 0], P[k, 1] - P[j, 1], P[k, 2] - P[j, 2]
        n0 = ay * bz - az * by
        n1 = az * bx - ax * bz
        n2 = ax * by - ay * bx
        a2 = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        area = 0.5 * a2
        area_sum += area
        u0, u1, u2 = (n0 / a2, n1 / a2, n2 / a2) if a2 > 0 else (0.0, 0.0, 0.0)
        fn[f, 0], fn[f, 1], fn[f, 2] = u0, u1, u2
        la, lb, lc = ax * ax + ay * ay + az * az, bx * bx + by * by + bz * bz, cx * cx + cy * cy + cz * cz
        den = np.sqrt(la * lb * lc)
        smin[f] = a2 * np.sqrt(min(la, min(lb, lc))) / den if den > 0 else 0.0
        d = -(u0 * P[i, 0] + u1 * P[i, 1] + u2 * P[i, 2])
        q = (u0 * u0, u0 * u1, u0 * u2, u0 * d, u1 * u1, u1 * u2, u1 * d, u2 * u2, u2 * d, d * d)
        l00 = (ax * ax + bx * bx + cx * cx) / 3.0
        l01 = (ax * ay + bx * by + cx * cy) / 3.0
        l02 = (ax * az + bx * bz + cx * cz) / 3.0
        l11 = (ay * ay + by * by + cy * cy) / 3.0
        l12 = (ay * az + by * bz + cy * cz) / 3.0
        l22 = (az * az + bz * bz + cz * cz) / 3.0
        for c in range(3):
            v = T[f, c]
            for t in range(10):
                Q[v, t] += area * q[t]
            L[v, 0] += l00
            L[v, 1] += l01
            L[v, 2] += l02
            L[v, 3] += l11
            L[v, 4] += l12
            L[v, 5] += l22
            cnt[v] += 1.0
            nrm[v, 0] += n0
            nrm[v, 1] += n1
            nrm[v, 2] += n2
    mean_area = area_sum / max(F, 1)
    # unit normals and tangent frames
    t1 = np.empty((n, 3))
    t2 = np.empty((n, 3))
    for v in range(n):
        ln = np.sqrt(nrm[v, 0] ** 2 + nrm[v, 1] ** 2 + nrm[v, 2] ** 2)
        if ln > 0:
            nrm[v, 0] /= ln
            nrm[v, 1] /= ln
            nrm[v, 2] /= ln
        x, y, z = nrm[v, 0], nrm[v, 1], nrm[v, 2]
        hx, hy, hz = (1.0, 0.0, 0.0) if abs(x) < 0.9 else (0.0, 1.0, 0.0)
        a0, a1, a2_ = y * hz - z * hy, z * hx - x * hz, x * hy - y * hx
        la = np.sqrt(a0 * a0 + a1 * a1 + a2_ * a2_)
        if la > 0:
            a0, a1, a2_ = a0 / la, a1 / la, a2_ / la
        t1[v, 0], t1[v, 1], t1[v, 2] = a0, a1, a2_
        t2[v, 0] = y * a2_ - z * a1
        t2[v, 1] = z * a0 - x * a2_
        t2[v, 2] = x * a1 - y * a0
    # second fundamental form by least squares on the edges' normal curvatures
    A = np.zeros((n, 6))  # AtA (sym 3x3: 00 01 02 11 12 22)
    B = np.zeros((n, 3))
    E = ea.shape[0]
    for e in range(E):
        for s in range(2):
            i = ea[e] if s == 0 else eb[e]
            j = eb[e] if s == 0 else ea[e]
            dx, dy, dz = P[j, 0] - P[i, 0], P[j, 1] - P[i, 1], P[j, 2] - P[i, 2]
            l2 = dx * dx + dy * dy + dz * dz
            if l2 <= 0:
                l2 = 1.0
            kap = 2.0 * (nrm[i, 0] * dx + nrm[i, 1] * dy + nrm[i, 2] * dz) / l2
            x = dx * t1[i, 0] + dy * t1[i, 1] + dz * t1[i, 2]
            y = dx * t2[i, 0] + dy * t2[i, 1] + dz * t2[i, 2]
            r2 = x * x + y * y
            if r2 <= 0:
                r2 = 1.0
            g0, g1, g2 = x * x / r2, 2.0 * x * y / r2, y * y / r2
            A[i, 0] += g0 * g0
            A[i, 1] += g0 * g1
            A[i, 2] += g0 * g2
            A[i, 3] += g1 * g1
            A[i, 4] += g1 * g2
            A[i, 5] += g2 * g2
            B[i, 0] += g0 * kap
            B[i, 1] += g1 * kap
            B[i, 2] += g2 * kap
    M = np.zeros((n, 6))
    kappa = np.zeros((n, 2))
    hmin2 = 1.0 / (h_max * h_max)
    for v in range(n):
        if cnt[v] == 0:
            M[v, 0] = M[v, 3] = M[v, 5] = 1.0
            continue
        # regularised 3x3 solve (Cramer)
        reg = 1e-6 * (A[v, 0] + A[v, 3] + A[v, 5]) + 1e-12
        a00, a01, a02 = A[v, 0] + reg, A[v, 1], A[v, 2]
        a11, a12, a22 = A[v, 3] + reg, A[v, 4], A[v, 5] + reg
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        if det != 0 and np.isfinite(det):
            b0, b1, b2 = B[v, 0], B[v, 1], B[v, 2]
            sa = (c00 * b0 + c01 * b1 + c02 * b2) / det
            sb = (c01 * b0 + c11 * b1 + c12 * b2) / det
            sc = (c02 * b0 + c12 * b1 + c22 * b2) / det
        else:
            sa = sb = sc = 0.0
        if not (np.isfinite(sa) and np.isfinite(sb) and np.isfinite(sc)):
            sa = sb = sc = 0.0
        k1, k2, vx, vy = _sym2_eig(sa, sb, sc)
        if abs(k2) > abs(k1):  # principal direction of the larger |kappa| first
            k1, k2 = k2, k1
            vx, vy = -vy, vx
        kappa[v, 0], kappa[v, 1] = k1, k2
        # curvature metric in the tangent frame: lam_i = 1 / h_i^2
        lam1 = max(abs(k1) / (8.0 * tol), hmin2)
        lam2 = max(abs(k2) / (8.0 * tol), hmin2)
        wx, wy = -vy, vx
        C00 = lam1 * vx * vx + lam2 * wx * wx
        C01 = lam1 * vx * vy + lam2 * wx * wy
        C11 = lam1 * vy * vy + lam2 * wy * wy
        # mesh metric: tangent block of the averaged length tensor, inverted, / c2
        ic = 1.0 / cnt[v]
        g00 = L[v, 0] * ic
        g01 = L[v, 1] * ic
        g02 = L[v, 2] * ic
        g11 = L[v, 3] * ic
        g12 = L[v, 4] * ic
        g22 = L[v, 5] * ic
        h2 = 0.5 * (g00 + g11 + g22)
        T0 = (t1[v, 0], t1[v, 1], t1[v, 2])
        T1 = (t2[v, 0], t2[v, 1], t2[v, 2])
        # G t for t in (T0, T1)
        gt0x = g00 * T0[0] + g01 * T0[1] + g02 * T0[2]
        gt0y = g01 * T0[0] + g11 * T0[1] + g12 * T0[2]
        gt0z = g02 * T0[0] + g12 * T0[1] + g22 * T0[2]
        gt1x = g00 * T1[0] + g01 * T1[1] + g02 * T1[2]
        gt1y = g01 * T1[0] + g11 * T1[1] + g12 * T1[2]
        gt1z = g02 * T1[0] + g12 * T1[1] + g22 * T1[2]
        s00 = T0[0] * gt0x + T0[1] * gt0y + T0[2] * gt0z + 1e-12 * h2
        s01 = T0[0] * gt1x + T0[1] * gt1y + T0[2] * gt1z
        s11 = T1[0] * gt1x + T1[1] * gt1y + T1[2] * gt1z + 1e-12 * h2
        sd = s00 * s11 - s01 * s01
        if not sd > 0:
            sd = max(h2 * h2, 1e-300)
            s00 = s11 = max(h2, 1e-300)
            s01 = 0.0
        Am00 = s11 / sd / c2
        Am01 = -s01 / sd / c2
        Am11 = s00 / sd / c2
        # intersection: A = Lc Lc^T (Cholesky), K = Lc^-1 C Lc^-T, keep max(mu, 1)
        l00_ = np.sqrt(max(Am00, 1e-300))
        l10_ = Am01 / l00_
        l11_ = np.sqrt(max(Am11 - l10_ * l10_, 1e-300))
        # Lc^-1 = [[1/l00, 0], [-l10/(l00 l11), 1/l11]]
        i00 = 1.0 / l00_
        i10 = -l10_ / (l00_ * l11_)
        i11 = 1.0 / l11_
        k00 = i00 * i00 * C00
        k01 = i00 * (i10 * C00 + i11 * C01)
        k11 = i10 * i10 * C00 + 2.0 * i10 * i11 * C01 + i11 * i11 * C11
        mu1, mu2, ux, uy = _sym2_eig(k00, k01, k11)
        mu1 = max(mu1, 1.0)
        mu2 = max(mu2, 1.0)
        wx, wy = -uy, ux
        r00 = mu1 * ux * ux + mu2 * wx * wx
        r01 = mu1 * ux * uy + mu2 * wx * wy
        r11 = mu1 * uy * uy + mu2 * wy * wy
        # back: Lc R Lc^T
        m00 = l00_ * l00_ * r00
        m01 = l00_ * (l10_ * r00 + l11_ * r01)
        m11 = l10_ * l10_ * r00 + 2.0 * l10_ * l11_ * r01 + l11_ * l11_ * r11
        lam_n = max(1.0 / (max(h2, 1e-300) * c2), hmin2)
        # 3D: [t1 t2] m [t1 t2]^T + lam_n n n^T
        idx = 0
        for p in range(3):
            for q in range(p, 3):
                M[v, idx] = (m00 * T0[p] * T0[q] + m01 * (T0[p] * T1[q] + T1[p] * T0[q]) + m11 * T1[p] * T1[q]
                             + lam_n * nrm[v, p] * nrm[v, q])
                idx += 1
    return Q, M, fn, smin, nrm, kappa, mean_area


@numba.njit(**JIT)
def feature_planes(Q, P, fn, fa, fb, fface, mean_area):
    """Add to the quadrics Q (n, >= 10) the constraint planes through the feature
    edges (fa, fb) (K,), each perpendicular to the adjacent face fface (K,) (unit
    normals fn (F, 3)), weighted by the squared edge length relative to the mean
    (x 10 x mean face area), so that curves resist being straightened."""
    K = fa.shape[0]
    if K > 0:
        el2 = 0.0
        for e in range(K):
            a, b = fa[e], fb[e]
            for t in range(3):
                el2 += (P[b, t] - P[a, t]) ** 2
        el2 /= K
        for e in range(K):
            a, b = fa[e], fb[e]
            f = fface[e]
            ex, ey, ez = P[b, 0] - P[a, 0], P[b, 1] - P[a, 1], P[b, 2] - P[a, 2]
            c0 = ey * fn[f, 2] - ez * fn[f, 1]
            c1 = ez * fn[f, 0] - ex * fn[f, 2]
            c2_ = ex * fn[f, 1] - ey * fn[f, 0]
            cl = np.sqrt(c0 * c0 + c1 * c1 + c2_ * c2_)
            if cl <= 0:
                continue
            c0, c1, c2_ = c0 / cl, c1 / cl, c2_ / cl
            d = -(c0 * P[a, 0] + c1 * P[a, 1] + c2_ * P[a, 2])
            w = (ex * ex + ey * ey + ez * ez) * 10.0 * max(mean_area, 1e-300) / max(el2, 1e-300)
            q = (c0 * c0, c0 * c1, c0 * c2_, c0 * d, c1 * c1, c1 * c2_, c1 * d, c2_ * c2_, c2_ * d, d * d)
            for t in range(10):
                Q[a, t] += w * q[t]
                Q[b, t] += w * q[t]


@numba.njit(**JIT)
def dihedral_cos(fn, ef0, ef1, count, smin, sliver):
    """(E,) cosine of the angle between the unit normals fn (F, 3) of the two faces
    of each manifold interior edge (count == 2); 1.0 elsewhere, and 1.0 where either
    face is a sliver (sine of its smallest angle smin (F,) below ``sliver``): the
    normal of a needle is noise, and calling its edges creases would lock the
    very faces that most need collapsing."""
    E = ef0.shape[0]
    out = np.ones(E)
    for e in range(E):
        if count[e] == 2:
            f, g = ef0[e], ef1[e]
            if smin[f] < sliver or smin[g] < sliver:
                continue
            out[e] = fn[f, 0] * fn[g, 0] + fn[f, 1] * fn[g, 1] + fn[f, 2] * fn[g, 2]
    return out


# --------------------------------------------------------------------------- costs


@numba.njit(**INLINE)
def _edge_cost(a, b, P, QM, cls, fnb, qscale, sw, X):
    """Best allowed collapse of edge (a, b): returns (cost, u removed, v kept) and
    writes the new position of v into X (3,); cost = inf when not allowed.
    Placement among {a, b, midpoint, QEM optimum} (first minimum; the optimum
    only closer to the midpoint than the edge length)."""
    ca, cb = cls[a], cls[b]
    feat = (ca == 1 and (fnb[a, 0] == b or fnb[a, 1] == b)) or (cb == 1 and (fnb[b, 0] == a or fnb[b, 1] == a))
    both_free = ca == 0 and cb == 0
    a_into_b = (ca == 0 and cb != 0) or (ca == 1 and feat)
    b_into_a = (cb == 0 and ca != 0) or (cb == 1 and feat)
    INF = np.inf
    if not (both_free or a_into_b or b_into_a):
        return INF, -1, -1
    C = (QM[a, 0] + QM[b, 0], QM[a, 1] + QM[b, 1], QM[a, 2] + QM[b, 2], QM[a, 3] + QM[b, 3], QM[a, 4] + QM[b, 4],
         QM[a, 5] + QM[b, 5], QM[a, 6] + QM[b, 6], QM[a, 7] + QM[b, 7], QM[a, 8] + QM[b, 8], QM[a, 9] + QM[b, 9])
    pa0, pa1, pa2 = P[a, 0], P[a, 1], P[a, 2]
    pb0, pb1, pb2 = P[b, 0], P[b, 1], P[b, 2]
    best = INF
    choice = -1
    if b_into_a or both_free:
        best = _qerr(C, pa0, pa1, pa2)
        choice = 0
    if a_into_b or both_free:
        e = _qerr(C, pb0, pb1, pb2)
        if e < best:
            best, choice = e, 1
    xo0 = xo1 = xo2 = 0.0
    if both_free:
        m0, m1, m2 = 0.5 * (pa0 + pb0), 0.5 * (pa1 + pb1), 0.5 * (pa2 + pb2)
        e = _qerr(C, m0, m1, m2)
        if e < best:
            best, choice = e, 2
        # QEM optimum (closed-form 3 x 3 inverse)
        A_, B_, C_, D_, E_, F_ = C[0], C[1], C[2], C[4], C[5], C[7]
        c00 = D_ * F_ - E_ * E_
        c01 = C_ * E_ - B_ * F_
        c02 = B_ * E_ - C_ * D_
        c11 = A_ * F_ - C_ * C_
        c12 = B_ * C_ - A_ * E_
        c22 = A_ * D_ - B_ * B_
        det = A_ * c00 + B_ * c01 + C_ * c02
        if abs(det) > 1e-9 * (A_ + D_ + F_) ** 3 + 1e-300:
            g0, g1, g2 = C[3], C[6], C[8]
            xo0 = -(c00 * g0 + c01 * g1 + c02 * g2) / det
            xo1 = -(c01 * g0 + c11 * g1 + c12 * g2) / det
            xo2 = -(c02 * g0 + c12 * g1 + c22 * g2) / det
            L2 = (pb0 - pa0) ** 2 + (pb1 - pa1) ** 2 + (pb2 - pa2) ** 2
            if (xo0 - m0) ** 2 + (xo1 - m1) ** 2 + (xo2 - m2) ** 2 < L2:
                e = _qerr(C, xo0, xo1, xo2)
                if e < best:
                    best, choice = e, 3
    if choice == 0:
        X[0], X[1], X[2] = pa0, pa1, pa2
        u, v = b, a
    else:
        u, v = a, b
        if choice == 1:
            X[0], X[1], X[2] = pb0, pb1, pb2
        elif choice == 2:
            X[0], X[1], X[2] = 0.5 * (pa0 + pb0), 0.5 * (pa1 + pb1), 0.5 * (pa2 + pb2)
        else:
            X[0], X[1], X[2] = xo0, xo1, xo2
    d0, d1, d2 = pb0 - pa0, pb1 - pa1, pb2 - pa2
    ml2 = 0.5 * ((QM[a, 10] + QM[b, 10]) * d0 * d0 + (QM[a, 13] + QM[b, 13]) * d1 * d1 + (QM[a, 15] + QM[b, 15]) * d2 * d2
                 + 2.0 * ((QM[a, 11] + QM[b, 11]) * d0 * d1 + (QM[a, 12] + QM[b, 12]) * d0 * d2
                          + (QM[a, 14] + QM[b, 14]) * d1 * d2))
    return best / qscale + sw * ml2, u, v


# --------------------------------------------------------------------------- state vector
# The sweep kernels share one (ST_SIZE,) int64 state vector ``st`` with the
# caller (:func:`.coarsen._new_state`); its slots (numba reads these globals as
# compile-time constants, so ``st[ST_FACES]`` compiles as ``st[2]`` would):
ST_ENTRIES = 0  # live and stale entries in the queue
ST_REFS_END = 1  # end of the used part of ``refs``
ST_FACES = 2  # live faces
ST_COLLAPSES = 3  # collapses done
ST_REJECTED = 4  # pops rejected by a check
ST_LINK_STAMP = 5  # stamp counter of the link-condition marks
ST_POPS = 6  # queue pops
ST_PUSHES = 7  # queue pushes
ST_LOW_BIN = 8  # lowest possibly non-empty bin
ST_FREE_HEAD = 9  # head of the list of free blocks (-1: none)
ST_STATUS = 10  # why the last kernel call returned (STATUS_*)
ST_FREE_BLOCKS = 11  # free blocks
ST_REFS_CAP = 12  # end of the part of ``refs`` this sweep may append to
ST_SIZE = 13
# values of st[ST_STATUS]
STATUS_OK = 0  # target reached or queue empty
STATUS_COMPACT_QUEUE = 1  # fewer than RESERVE free blocks: compact the queue (:func:`compact_queue`)
STATUS_COMPACT_REFS = 2  # fewer than REFS_RESERVE free refs slots: compact refs (:func:`compact_refs`)
STATUS_NO_BLOCKS = 3  # a push or a merge ran out of blocks


# --------------------------------------------------------------------------- queue
# Bucket priority queue: costs are binned by log2 with RES bins per octave
# (RES = 2: bin width 2^(1/2) - 1 = 41 %); each bin is a stack of blocks of BLOCK
# entries (key = a << 32 | b with a < b, version stamp ver[a] << 32 | ver[b] at
# push time), so pushes and pops walk memory sequentially. Within a bin the
# order is the reverse push order, deterministic. A removed point's version is
# bumped, so a stale entry is one whose stamp differs (dead ends included).
# Blocks rather than a binary heap or bins of single linked entries: those pay
# a cache miss per pop. Queue arrays: head (NBINS,) top block of each bin (-1:
# empty), gocc (NGROUPS,) non-empty bins per group of 64 (the search for the
# cheapest bin skips empty groups: costs pushed below the current bin would
# make it scan hundreds of empty bins back up), blocks (nb, BLOCK, 2) int64,
# bnext (nb,) block below, bcount (nb,) entries used.
# All queue and cost helpers are inlined: a call passing arrays costs an atomic
# incref/decref of each.
# Queue scalars in the state vector: ST_ENTRIES, ST_LOW_BIN, ST_FREE_HEAD, ST_FREE_BLOCKS.
# Why wide bins: the sweep is bound by cache misses on the records of the
# points it visits (perf: the hot loads are refs, T, P, QM and ver). Within a
# bin the newest entries come first, and they are the edges just pushed around
# the last collapse, or the initial fill in Z-order: the wider the bin, the more
# the sweep stays where its data is in cache. Two bins per octave: wider bins
# are faster but one bin per octave orders the collapses too coarsely (a larger
# Hausdorff distance on the bunny), two keep the error of finer binning.

RES = 2
LOG2_CMIN = -60.0
NBINS = 1 + 120 * RES
NGROUPS = (NBINS + 63) // 64  # gocc[g]: non-empty bins among 64 g .. 64 g + 63
BLOCK = 32
RESERVE = 256  # free blocks kept for one collapse's pushes (each push needs at most one)
REFS_RESERVE = 4096  # free refs slots kept for one collapse


@numba.njit(**INLINE)
def _bin(c):
    if not c > 2.0 ** LOG2_CMIN:
        return 0
    k = int((np.log2(c) - LOG2_CMIN) * RES) + 1
    return k if k < NBINS else NBINS - 1


@numba.njit(**INLINE)
def _stamp(ver, a, b):
    return (ver[a] << 32) | ver[b]


@numba.njit(**JIT)
def init_queue(head, gocc, blocks, bnext, bcount, st):
    """Empty queue: every block free."""
    head[:] = -1
    gocc[:] = 0
    m = bnext.shape[0]
    for i in range(m - 1):
        bnext[i] = i + 1
    bnext[m - 1] = -1
    bcount[:] = 0
    st[ST_ENTRIES] = 0
    st[ST_LOW_BIN] = NBINS
    st[ST_FREE_HEAD] = 0
    st[ST_FREE_BLOCKS] = m


@numba.njit(**JIT)
def compact_queue(head, gocc, blocks, bnext, bcount, st, ver, n):
    """Drop the stale entries: every bin is rewritten into as few blocks as it
    needs, in the same order."""
    tmp = np.empty((st[ST_ENTRIES], 2), np.int64)
    lo = st[ST_LOW_BIN]
    for k in range(NBINS):
        if head[k] < 0:
            continue
        # gather the bin bottom-up (reverse block order) so the order is kept
        m = 0
        b = head[k]
        while b >= 0:
            m += 1
            b = bnext[b]
        chain = np.empty(m, np.int64)
        b = head[k]
        for i in range(m):
            chain[m - 1 - i] = b
            b = bnext[b]
        cnt = 0
        for i in range(m):
            b = chain[i]
            for j in range(bcount[b]):
                key = blocks[b, j, 0]
                if blocks[b, j, 1] == _stamp(ver, key >> 32, key & 0xFFFFFFFF):
                    tmp[cnt, 0] = key
                    tmp[cnt, 1] = blocks[b, j, 1]
                    cnt += 1
            bcount[b] = 0
            bnext[b] = st[ST_FREE_HEAD]
            st[ST_FREE_HEAD] = b
            st[ST_FREE_BLOCKS] += 1
        head[k] = -1
        gocc[k >> 6] -= 1
        for j in range(cnt):
            _append(head, gocc, blocks, bnext, bcount, st, k, tmp[j, 0], tmp[j, 1])
    st[ST_LOW_BIN] = lo
    total = 0
    for k in range(NBINS):
        b = head[k]
        while b >= 0:
            total += bcount[b]
            b = bnext[b]
    st[ST_ENTRIES] = total


@numba.njit(**INLINE)
def _append(head, gocc, blocks, bnext, bcount, st, k, key, stamp):
    b = head[k]
    if b < 0 or bcount[b] == BLOCK:
        nb = st[ST_FREE_HEAD]
        if nb < 0:
            return False
        st[ST_FREE_HEAD] = bnext[nb]
        st[ST_FREE_BLOCKS] -= 1
        bnext[nb] = b
        bcount[nb] = 0
        if b < 0:
            gocc[k >> 6] += 1
        head[k] = nb
        b = nb
    c = bcount[b]
    blocks[b, c, 0] = key
    blocks[b, c, 1] = stamp
    bcount[b] = c + 1
    return True


@numba.njit(**INLINE)
def _push(head, gocc, blocks, bnext, bcount, st, cost, a, b, ver, n):
    k = _bin(cost)
    if not _append(head, gocc, blocks, bnext, bcount, st, k, (a << 32) | b, _stamp(ver, a, b)):
        st[ST_STATUS] = STATUS_NO_BLOCKS  # pragma: no cover - callers keep >= RESERVE free blocks
        return
    if k < st[ST_LOW_BIN]:
        st[ST_LOW_BIN] = k
    st[ST_ENTRIES] += 1
    st[ST_PUSHES] += 1


@numba.njit(**INLINE)
def _pop(head, gocc, blocks, bnext, bcount, st):
    """(key, stamp) of the newest entry of the cheapest bin; (-1, 0) when empty."""
    k = st[ST_LOW_BIN]
    while k < NBINS and head[k] < 0:
        if gocc[k >> 6] == 0:
            k = ((k >> 6) + 1) << 6
        else:
            k += 1
    if k > NBINS:
        k = NBINS
    st[ST_LOW_BIN] = k
    if k == NBINS:
        return -1, 0
    b = head[k]
    c = bcount[b] - 1
    key, stamp = blocks[b, c, 0], blocks[b, c, 1]
    bcount[b] = c
    if c == 0:
        head[k] = bnext[b]
        if head[k] < 0:
            gocc[k >> 6] -= 1
        bnext[b] = st[ST_FREE_HEAD]
        st[ST_FREE_HEAD] = b
        st[ST_FREE_BLOCKS] += 1
    st[ST_ENTRIES] -= 1
    st[ST_POPS] += 1
    return key, stamp


# --------------------------------------------------------------------------- state


@numba.njit(**JIT)
def build_refs(T, n, cap):
    """Point -> faces lists: (start (n,), count (n,), refs (cap,), end)."""
    F = T.shape[0]
    cnt = np.zeros(n, np.int64)
    for f in range(F):
        for c in range(3):
            cnt[T[f, c]] += 1
    start = np.zeros(n, np.int64)
    s = 0
    for v in range(n):
        start[v] = s
        s += cnt[v]
    refs = np.empty(cap, np.int64)
    fill = start.copy()
    for f in range(F):
        for c in range(3):
            v = T[f, c]
            refs[fill[v]] = f
            fill[v] += 1
    return start, cnt, refs, s


@numba.njit(**JIT)
def edges_from_refs(T, start, cnt, refs, n):
    """Unique edges of a triangle mesh from its point -> faces lists.

    Returns ea, eb (E,) int64 with ea < eb (ordered by ea), count (E,) int64 faces
    on each edge (1 border, 2 interior, > 2 non-manifold), f0, f1 (E,) int64 the
    first two of those faces (-1 when absent)."""
    E_max = 3 * T.shape[0]
    ea = np.empty(E_max, np.int64)
    eb = np.empty(E_max, np.int64)
    ec = np.zeros(E_max, np.int64)
    f0 = np.full(E_max, -1, np.int64)
    f1 = np.full(E_max, -1, np.int64)
    slot = np.full(n, -1, np.int64)  # edge id of (a, w) while a is scanned
    E = 0
    for a in range(n):
        first = E
        for t in range(cnt[a]):
            f = refs[start[a] + t]
            for c in range(3):
                b = T[f, c]
                if b <= a:
                    continue
                e = slot[b]
                if e < first:  # not yet seen from a (ids below first belong to earlier points)
                    e = E
                    slot[b] = e
                    ea[e] = a
                    eb[e] = b
                    E += 1
                ec[e] += 1
                if f0[e] < 0:
                    f0[e] = f
                elif f1[e] < 0:
                    f1[e] = f
    return ea[:E].copy(), eb[:E].copy(), ec[:E].copy(), f0[:E].copy(), f1[:E].copy()


@numba.njit(**JIT)
def compact_refs(start, cnt, refs, fdead, vdead):
    """Move every live point's live face list to the front of ``refs``; returns end."""
    n = start.shape[0]
    tmp = np.empty(refs.shape[0], np.int64)
    s = 0
    for v in range(n):
        if vdead[v]:
            cnt[v] = 0
            continue
        b = start[v]
        start[v] = s
        k = 0
        for t in range(cnt[v]):
            f = refs[b + t]
            if not fdead[f]:
                tmp[s + k] = f
                k += 1
        cnt[v] = k
        s += k
    refs[:s] = tmp[:s]
    return s


@numba.njit(**JIT, _nrt=False)
def fill_queue(P, QM, T, cls, fnb, start, cnt, refs, fdead, vdead, ver, qscale, sw, mark, work,
               region, r, head, gocc, blocks, bnext, bcount, st):
    """Empty the queue, then push every live edge (a < b) with a finite cost whose
    point a is in ``region`` r (region (n,) int8; r < 0: every edge).
    work (2, 3) float64 scratch. Compiled without reference counting (the
    sweep kernels allocate nothing) and without the GIL (two regions may be
    swept by two threads)."""
    n = P.shape[0]
    X = work[0]
    init_queue(head, gocc, blocks, bnext, bcount, st)
    mark[:] = 0
    for a in range(n):
        if vdead[a] or (r >= 0 and region[a] != r):
            continue
        stamp = a + 1  # mark[w] == a + 1: edge (a, w) already pushed in this sweep
        for t in range(cnt[a]):
            f = refs[start[a] + t]
            if fdead[f]:
                continue
            for c in range(3):
                b = T[f, c]
                if b <= a or mark[b] == stamp:
                    continue
                mark[b] = stamp
                cost, u, v = _edge_cost(a, b, P, QM, cls, fnb, qscale, sw, X)
                if cost < np.inf:
                    _push(head, gocc, blocks, bnext, bcount, st, cost, a, b, ver, n)
    mark[:] = 0


@numba.njit(**JIT)
def merge_queue(head, gocc, blocks, bnext, bcount, st, shead, sblocks, sbnext, sbcount, ver, n):
    """Append the live entries of a second queue (its own arrays: shead,
    sblocks, sbnext, sbcount) to this one, bin by bin in their pop order's
    reverse (so within a bin the second queue's entries pop first, in their own
    order). The two region sweeps' queues become the sequential sweep's one
    without evaluating a cost again. Stops early (st[ST_STATUS] = STATUS_NO_BLOCKS) if blocks run out."""
    nb = sbnext.shape[0]
    chain = np.empty(nb, np.int64)
    for k in range(NBINS):
        b = shead[k]
        m = 0
        while b >= 0:
            chain[m] = b
            m += 1
            b = sbnext[b]
        for i in range(m - 1, -1, -1):  # bottom block first: the push order
            b = chain[i]
            for j in range(sbcount[b]):
                key = sblocks[b, j, 0]
                stamp = sblocks[b, j, 1]
                if stamp != _stamp(ver, key >> 32, key & 0xFFFFFFFF):
                    continue
                if st[ST_FREE_BLOCKS] < RESERVE:
                    st[ST_STATUS] = STATUS_NO_BLOCKS
                    return
                _append(head, gocc, blocks, bnext, bcount, st, k, key, stamp)
                if k < st[ST_LOW_BIN]:
                    st[ST_LOW_BIN] = k
                st[ST_ENTRIES] += 1


@numba.njit(**JIT, _nrt=False)
def push_point_edges(P, QM, T, cls, fnb, start, cnt, refs, fdead, vdead, ver, qscale, sw, mark, work,
                     sel, head, gocc, blocks, bnext, bcount, st):
    """Push every live edge with a finite cost that has an end point with
    ``sel`` (n,) bool set (an edge between two such points once), without
    emptying the queue: the seam of the two region sweeps, whose points were
    locked there. mark (n,) int64 scratch (zeros, left zeroed)."""
    n = P.shape[0]
    X = work[0]
    for a in range(n):
        if not sel[a] or vdead[a]:
            continue
        stamp = a + 1
        for t in range(cnt[a]):
            f = refs[start[a] + t]
            if fdead[f]:
                continue
            for c in range(3):
                b = T[f, c]
                if b == a or mark[b] == stamp or (sel[b] and b < a):
                    continue
                mark[b] = stamp
                if st[ST_FREE_BLOCKS] < RESERVE:
                    st[ST_STATUS] = STATUS_NO_BLOCKS
                    return
                lo, hi = (a, b) if a < b else (b, a)
                cost, u, v = _edge_cost(lo, hi, P, QM, cls, fnb, qscale, sw, X)
                if cost < np.inf:
                    _push(head, gocc, blocks, bnext, bcount, st, cost, lo, hi, ver, n)
    mark[:] = 0


@numba.njit(**JIT, _nrt=False)
def fill_repair(P, T, fdead, ver, sfloor2, head, gocc, blocks, bnext, bcount, st):
    """Empty the queue, then push the edges of every live face whose smallest
    angle is below the floor (sin^2 < sfloor2), worst faces first (cost = the
    face's sin^2): the queue of :func:`collapse_greedy`'s repair mode."""
    n = P.shape[0]
    init_queue(head, gocc, blocks, bnext, bcount, st)
    for f in range(T.shape[0]):
        if fdead[f]:
            continue
        i0, i1, i2 = T[f, 0], T[f, 1], T[f, 2]
        s, _, _, _, _, _ = tri_squared(P[i0, 0], P[i0, 1], P[i0, 2], P[i1, 0], P[i1, 1], P[i1, 2],
                                 P[i2, 0], P[i2, 1], P[i2, 2])
        if not s < sfloor2:
            continue
        for c in range(3):
            a, b = T[f, c], T[f, (c + 1) % 3]
            if st[ST_FREE_BLOCKS] < RESERVE:
                return
            lo, hi = (a, b) if a < b else (b, a)
            _push(head, gocc, blocks, bnext, bcount, st, s, lo, hi, ver, n)


@numba.njit(**JIT, _nrt=False)
def collapse_greedy(P, QM, T, cls, fnb, start, cnt, refs, fdead, vdead, ver, parent, mark, nbuf, work,
                    head, gocc, blocks, bnext, bcount, st, target, qscale, sw, maxn, floor, fst, repair):
    """Cheapest-first collapses until st[ST_FACES] (live faces) <= ``target`` or the queue
    is empty. Everything is updated in place.

    st (ST_SIZE,) int64 state vector (slots ST_*); on return st[ST_STATUS] is
    STATUS_OK (target reached or queue empty), STATUS_COMPACT_QUEUE or
    STATUS_COMPACT_REFS (the caller compacts with :func:`compact_queue` or
    :func:`compact_refs` and calls again).
    mark (n,) int64 scratch (zeros); nbuf (n,) int64 scratch; work (2, 3)
    float64 scratch.
    parent (n,) int64: the point each removed point merged into (-1: alive).
    fst (2,) float64: fst[0] the largest cost accepted so far (updated),
    fst[1] the cost cap of the repair mode.
    repair: the repair mode (queue from :func:`fill_repair`): an edge goes only
    when its cost is at most fst[1] and every face it leaves has a smallest
    angle strictly above the worst face of the star it removes (below the
    floor); nothing is pushed after a collapse.
    Returns the number of collapses done by this call."""
    n = P.shape[0]
    rend, nface = st[ST_REFS_END], st[ST_FACES]
    stamp = st[ST_LINK_STAMP]
    cosmax = np.cos(np.radians(maxn))
    cos2max = cosmax * cosmax  # maxn < 90 degrees
    sfloor = np.sin(np.radians(floor)) if floor > 0 else 0.0
    sfloor2 = sfloor * sfloor
    X = work[0]
    Y = work[1]
    done = 0
    cap_refs = st[ST_REFS_CAP]  # end of this sweep's part of refs
    st[ST_STATUS] = STATUS_OK
    while nface > target:
        # room for one collapse, else back to the caller to compact (allocations
        # happen there: this kernel runs without reference counting)
        if st[ST_FREE_BLOCKS] < RESERVE:
            st[ST_STATUS] = STATUS_COMPACT_QUEUE
            break
        if rend + REFS_RESERVE > cap_refs:
            st[ST_STATUS] = STATUS_COMPACT_REFS
            break
        key, stamp_e = _pop(head, gocc, blocks, bnext, bcount, st)
        if key < 0:
            break
        a, b = key >> 32, key & 0xFFFFFFFF
        if stamp_e != _stamp(ver, a, b):
            continue
        cost, u, v = _edge_cost(a, b, P, QM, cls, fnb, qscale, sw, X)
        if not cost < np.inf:
            continue
        if repair and cost > fst[1]:
            st[ST_REJECTED] += 1
            continue
        # ---- link condition: common neighbours == faces on the edge
        stamp += 1
        nshared = 0
        for t in range(cnt[u]):
            f = refs[start[u] + t]
            if fdead[f]:
                continue
            has_v = False
            for c in range(3):
                w = T[f, c]
                if w == v:
                    has_v = True
                elif w != u:
                    mark[w] = stamp
            if has_v:
                nshared += 1
        stamp += 1
        common = 0
        for t in range(cnt[v]):
            f = refs[start[v] + t]
            if fdead[f]:
                continue
            for c in range(3):
                w = T[f, c]
                if w != u and w != v and mark[w] == stamp - 1:
                    mark[w] = stamp  # count each common neighbour once
                    common += 1
        if common != nshared or nshared == 0:
            st[ST_REJECTED] += 1
            continue
        # ---- geometry of the surviving faces of star(u) + star(v) (each has exactly
        # one corner at u or v, which moves to X)
        x0, x1, x2 = X[0], X[1], X[2]
        # repair mode: the worst face of the star (the vanishing ones included)
        # before; every face left must be strictly better, so the star's worst
        # angle rises. Sweep mode: no face may end below min(its old angle, floor)
        thr = 0.0
        if repair:
            star_min = 1.0
            for side in range(2):
                x = u if side == 0 else v
                for t in range(cnt[x]):
                    f = refs[start[x] + t]
                    if fdead[f]:
                        continue
                    i0, i1, i2 = T[f, 0], T[f, 1], T[f, 2]
                    so, _, _, _, _, _ = tri_squared(P[i0, 0], P[i0, 1], P[i0, 2], P[i1, 0], P[i1, 1], P[i1, 2],
                                              P[i2, 0], P[i2, 1], P[i2, 2])
                    star_min = min(star_min, so)
            if not star_min < sfloor2:
                continue
            thr = star_min * (1.0 + 1e-6) + 1e-24
        ok = True
        for side in range(2):
            x = u if side == 0 else v
            for t in range(cnt[x]):
                f = refs[start[x] + t]
                if fdead[f]:
                    continue
                i0, i1, i2 = T[f, 0], T[f, 1], T[f, 2]
                hu = i0 == u or i1 == u or i2 == u
                has_v = i0 == v or i1 == v or i2 == v
                if hu and has_v:
                    continue
                ax, ay, az = P[i0, 0], P[i0, 1], P[i0, 2]
                bx, by, bz = P[i1, 0], P[i1, 1], P[i1, 2]
                cx, cy, cz = P[i2, 0], P[i2, 1], P[i2, 2]
                s_old, a_old, o0, o1, o2, _ = tri_squared(ax, ay, az, bx, by, bz, cx, cy, cz)
                if i0 == u or i0 == v:
                    ax, ay, az = x0, x1, x2
                elif i1 == u or i1 == v:
                    bx, by, bz = x0, x1, x2
                else:
                    cx, cy, cz = x0, x1, x2
                s_new, a_new, m0, m1, m2, l2s = tri_squared(ax, ay, az, bx, by, bz, cx, cy, cz)
                # squared forms (no square roots): degenerate, normal turn, smallest angle
                if a_new <= 1e-20 * max(l2s * l2s, 1e-300):
                    ok = False
                    break
                dot = m0 * o0 + m1 * o1 + m2 * o2
                if dot < 0.0 or dot * dot < cos2max * max(a_new * a_old, 1e-300):
                    ok = False
                    break
                if repair:
                    if s_new < thr:
                        ok = False
                        break
                elif sfloor2 > 0 and s_new < min(s_old, sfloor2) * (1.0 - 1e-12) - 1e-24:
                    ok = False
                    break
            if not ok:
                break
        if not ok:
            st[ST_REJECTED] += 1
            continue
        # ---- apply u -> v at X
        if rend + cnt[u] + cnt[v] > cap_refs:  # pragma: no cover - a point of > 4096 faces
            st[ST_REJECTED] += 1
            continue
        new_start = rend
        for side in range(2):
            x = v if side == 0 else u
            for t in range(cnt[x]):
                f = refs[start[x] + t]
                if fdead[f]:
                    continue
                hu = T[f, 0] == u or T[f, 1] == u or T[f, 2] == u
                has_v = T[f, 0] == v or T[f, 1] == v or T[f, 2] == v
                if hu and has_v:
                    fdead[f] = True
                    nface -= 1
                    continue
                if side == 1:
                    for c in range(3):
                        if T[f, c] == u:
                            T[f, c] = v
                refs[rend] = f
                rend += 1
        start[v] = new_start
        cnt[v] = rend - new_start
        cnt[u] = 0
        # the curve through u now runs v - w; a point left with one distinct curve
        # neighbour (a closed curve of three edges shrank to two) becomes an end
        # point: locked, as a point with one feature edge is from the start
        w_changed = -1
        if cls[u] == 1:
            # fnb is updated by match, not by class: in the two-region phase the
            # points next to the other region are locked but keep their curve
            w = fnb[u, 0] if fnb[u, 1] == v else fnb[u, 1]
            if fnb[w, 0] == u:
                fnb[w, 0] = v
            elif fnb[w, 1] == u:
                fnb[w, 1] = v
            if cls[w] == 1 and fnb[w, 0] == fnb[w, 1]:
                cls[w] = 2
                w_changed = w
            if fnb[v, 0] == u:
                fnb[v, 0] = w
            elif fnb[v, 1] == u:
                fnb[v, 1] = w
            if cls[v] == 1 and fnb[v, 0] == fnb[v, 1]:
                cls[v] = 2
        P[v, 0], P[v, 1], P[v, 2] = X[0], X[1], X[2]
        for t in range(10):
            QM[v, t] += QM[u, t]
        vdead[u] = True
        parent[u] = v
        ver[u] += 1  # every queued edge of u is stale
        ver[v] += 1
        done += 1
        if cost > fst[0]:
            fst[0] = cost
        if repair:
            continue
        # ---- push the edges of v's new star (and of w's when its class changed).
        # Two passes: gather the distinct neighbours and touch their records (the
        # loads are independent, so their cache misses overlap), then the costs.
        for x in (v, w_changed):
            if x < 0:
                continue
            if x != v:
                ver[x] += 1
            stamp += 1
            k = 0
            touch = 0.0
            for t in range(cnt[x]):
                f = refs[start[x] + t]
                if fdead[f]:
                    continue
                for c in range(3):
                    w = T[f, c]
                    if w == x or mark[w] == stamp:
                        continue
                    mark[w] = stamp
                    nbuf[k] = w
                    k += 1
                    touch += QM[w, 0] + QM[w, 15] + P[w, 0]
            work[1, 2] = touch
            for j in range(k):
                w = nbuf[j]
                lo, hi = (x, w) if x < w else (w, x)
                cost, _, _ = _edge_cost(lo, hi, P, QM, cls, fnb, qscale, sw, Y)
                if cost < np.inf:
                    _push(head, gocc, blocks, bnext, bcount, st, cost, lo, hi, ver, n)
    st[ST_REFS_END], st[ST_FACES] = rend, nface
    st[ST_COLLAPSES] += done
    st[ST_LINK_STAMP] = stamp
    return done


@numba.njit(**JIT)
def roots(parent):
    """Final point of each point (n,) after the merges ``parent`` (-1 = alive)."""
    n = parent.shape[0]
    r = np.empty(n, np.int64)
    for i in range(n):
        j = i
        while parent[j] >= 0:
            j = parent[j]
        r[i] = j
        # path compression
        k = i
        while parent[k] >= 0:
            nxt = parent[k]
            parent[k] = j
            k = nxt
    return r
