"""Compiled kernels of :mod:`metriccoarsen.model.topology` (numba): the edge and
face tables of the cell blocks (counting-sort grouping of packed rows, unique
edges and faces with their first occurrences).

Each kernel gives the values of the numpy form (``np.unique`` of packed or
sorted rows) in linear passes instead of a sort; the tests pin them against
it.
"""

from __future__ import annotations

import numba
import numpy as np

from ._shared_jit import JIT, sort_small


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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
            sort_small(t, k)
            c0[r] = t[0]
            if k == 2:
                k1[r] = t[1]
            else:
                k1[r] = t[1] * hi + t[2]
                if k == 4:
                    k2[r] = t[3]


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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


@numba.njit(**JIT)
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
            sort_small(vals, nd)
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
