"""Compiled sequential kernels of the volume coarsening mechanism (numba,
``cache=True``), used where a numpy formulation needs a full sort.

Each kernel takes plain int64 arrays and returns plain arrays; they run the
same on numpy 1.26 and 2.x. numba is imported on first use (the import costs
about 0.3 s), so small meshes that never reach a kernel do not pay it.
"""

from __future__ import annotations

import numpy as np

_compiled = {}


def _get(name):
    f = _compiled.get(name)
    if f is None:
        from numba import njit

        f = njit(cache=True, nogil=True)(_PY[name])
        _compiled[name] = f
    return f


def _row_ids_py(rows):  # pragma: no cover - compiled
    """Dense ids of equal rows, by an open-addressing hash table.

    rows : (n, k) int64, C-contiguous, k >= 1. Returns ((n,) int64 ids in
    0..nu-1 numbered by first occurrence, nu). Rows are equal when all their
    entries are equal (exact: the hash only chooses the probe start).
    """
    n, k = rows.shape
    cap = 1
    while cap < 2 * n:
        cap *= 2
    mask = cap - 1
    slot = np.full(cap, -1, np.int64)  # id stored in each slot, -1 empty
    rep = np.empty(n, np.int64)  # first row of each id
    out = np.empty(n, np.int64)
    nu = 0
    for i in range(n):
        h = np.uint64(0x9E3779B97F4A7C15)
        for j in range(k):
            h = (h ^ np.uint64(rows[i, j])) * np.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> np.uint64(29)
        p = np.int64(h & np.uint64(mask))
        while True:
            s = slot[p]
            if s < 0:
                slot[p] = nu
                rep[nu] = i
                out[i] = nu
                nu += 1
                break
            r = rep[s]
            same = True
            for j in range(k):
                if rows[r, j] != rows[i, j]:
                    same = False
                    break
            if same:
                out[i] = s
                break
            p = (p + 1) & mask
    return out, nu


_PY = {"row_ids": _row_ids_py}


def row_ids(rows: np.ndarray):
    """Ids of equal rows: ((n,) int64 ids numbered by first occurrence, number of distinct rows).

    rows : (n, k) integer array (converted to C-contiguous int64)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    if rows.ndim != 2:
        raise ValueError(f"rows must be 2-D, got shape {rows.shape}")
    if len(rows) == 0:
        return np.zeros(0, np.int64), 0
    if rows.shape[1] == 0:
        return np.zeros(len(rows), np.int64), 1
    ids, nu = _get("row_ids")(rows)
    return ids, int(nu)


def _greedy_groups_py(nG, grank, pq, pc, cg, n_cells, max_iter):  # pragma: no cover - compiled
    """Selected groups of the deterministic Luby rounds of ``collapse._independent_groups``,
    computed sequentially in descending rank order.

    nG : int; grank : (nG,) int64 distinct ranks in [0, nG) (higher wins);
    pq, pc : (P,) int64 candidate position and global cell of each
    (candidate, star cell) pair; cg : (Q,) int64 group of each candidate;
    n_cells : int; max_iter : int, the number of Luby iterations.

    Returns (nG,) bool. The parallel rounds select a group in the iteration
    after its last undecided higher-ranked neighbour (sharing a star cell)
    was decided, unless one of those was selected, which blocks it in the
    iteration that selected it. So the iteration of every group follows from
    its higher neighbours: 1 + the latest decision among them (selected), or
    the earliest selection among them (blocked); a group is selected when
    its iteration is at most ``max_iter``, as in the capped rounds.
    """
    P = len(pq)
    live = np.zeros(nG, np.bool_)
    for q in range(len(cg)):
        live[cg[q]] = True
    # group -> pairs and cell -> pairs (counting sorts)
    gcnt = np.zeros(nG + 1, np.int64)
    ccnt = np.zeros(n_cells + 1, np.int64)
    for p in range(P):
        gcnt[cg[pq[p]] + 1] += 1
        ccnt[pc[p] + 1] += 1
    for i in range(nG):
        gcnt[i + 1] += gcnt[i]
    for i in range(n_cells):
        ccnt[i + 1] += ccnt[i]
    gpos = gcnt[:-1].copy()
    cpos = ccnt[:-1].copy()
    g_cells = np.empty(P, np.int64)
    c_groups = np.empty(P, np.int64)
    for p in range(P):
        g = cg[pq[p]]
        g_cells[gpos[g]] = pc[p]
        gpos[g] += 1
        c = pc[p]
        c_groups[cpos[c]] = g
        cpos[c] += 1
    by_rank = np.empty(nG, np.int64)
    for g in range(nG):
        by_rank[grank[g]] = g
    big = np.int64(1) << 62
    t = np.zeros(nG, np.int64)  # iteration of the decision
    selg = np.zeros(nG, np.bool_)
    out = np.zeros(nG, np.bool_)
    for r in range(nG - 1, -1, -1):
        g = by_rank[r]
        if not live[g]:
            continue
        blk = big
        lat = np.int64(0)
        for i in range(gcnt[g], gcnt[g + 1]):
            c = g_cells[i]
            for j in range(ccnt[c], ccnt[c + 1]):
                h = c_groups[j]
                if grank[h] > r:
                    if selg[h]:
                        if t[h] < blk:
                            blk = t[h]
                    elif t[h] > lat:
                        lat = t[h]
        if blk < big:
            t[g] = blk
        else:
            t[g] = lat + 1
            selg[g] = True
            out[g] = lat + 1 <= max_iter
    return out


_PY["greedy_groups"] = _greedy_groups_py


def greedy_groups(nG, grank, pq, pc, cg, n_cells, max_iter=64):
    """(nG,) bool selected groups of ``collapse._independent_groups`` (the same
    set), one sequential pass in rank order; see ``_greedy_groups_py``."""
    c64 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
    return _get("greedy_groups")(int(nG), c64(grank), c64(pq), c64(pc), c64(cg), int(n_cells), int(max_iter))


def _inv_sj_3d_py(points, conn, corners, faces, fsize, is_tet, orient, inv, sj):  # pragma: no cover - compiled
    """Inverted flag and scaled Jacobian of 3D cells of one type, written into
    ``inv`` (n,) bool and ``sj`` (n,) float64.

    points : (N, 3) float64; conn : (n, k) int64; corners : (c, 4) int64 local
    corner node and its three neighbours (``cells.CORNERS``); faces : (f, 4)
    int64 local face nodes, ``fsize`` (f,) int64 of them used; is_tet : bool;
    orient : +1 / -1. The floating-point operations and their order are those
    of ``collapse._inverted_and_sj_3d`` (corner determinants, sub-tet volumes
    around the face and cell centroids, edge-length products), so the values
    are bit for bit the same.
    """
    n, k = conn.shape
    s2 = np.sqrt(2.0)
    for i in range(n):
        bad = False
        best = np.inf
        for c in range(corners.shape[0]):
            p0 = conn[i, corners[c, 0]]
            p1 = conn[i, corners[c, 1]]
            p2 = conn[i, corners[c, 2]]
            p3 = conn[i, corners[c, 3]]
            kx, ky, kz = points[p0, 0], points[p0, 1], points[p0, 2]
            ax, ay, az = points[p1, 0] - kx, points[p1, 1] - ky, points[p1, 2] - kz
            bx, by, bz = points[p2, 0] - kx, points[p2, 1] - ky, points[p2, 2] - kz
            cx, cy, cz = points[p3, 0] - kx, points[p3, 1] - ky, points[p3, 2] - kz
            x0 = ay * bz - az * by
            x1 = az * bx - ax * bz
            x2 = ax * by - ay * bx
            d = x0 * cx + x1 * cy + x2 * cz
            if d * orient <= 0:
                bad = True
            den = np.sqrt((ax * ax + ay * ay) + az * az)
            den = den * np.sqrt((bx * bx + by * by) + bz * bz)
            den = den * np.sqrt((cx * cx + cy * cy) + cz * cz)
            s = d / (den if den > 1e-300 else 1e-300) if den == den else d / den
            if is_tet:
                s = s * s2
            if s < best or s != s:
                if best == best:
                    best = s
        if not is_tet:
            q = conn[i, 0]
            ccx, ccy, ccz = points[q, 0], points[q, 1], points[q, 2]
            for j in range(1, k):
                q = conn[i, j]
                ccx = ccx + points[q, 0]
                ccy = ccy + points[q, 1]
                ccz = ccz + points[q, 2]
            ccx, ccy, ccz = ccx / k, ccy / k, ccz / k
            for f in range(faces.shape[0]):
                m = fsize[f]
                q = conn[i, faces[f, 0]]
                mx, my, mz = points[q, 0], points[q, 1], points[q, 2]
                for j in range(1, m):
                    q = conn[i, faces[f, j]]
                    mx = mx + points[q, 0]
                    my = my + points[q, 1]
                    mz = mz + points[q, 2]
                mx, my, mz = mx / m, my / m, mz / m
                cx, cy, cz = ccx - mx, ccy - my, ccz - mz
                for j in range(m):
                    qa = conn[i, faces[f, j]]
                    qb = conn[i, faces[f, (j + 1) % m]]
                    ax, ay, az = points[qa, 0] - mx, points[qa, 1] - my, points[qa, 2] - mz
                    bx, by, bz = points[qb, 0] - mx, points[qb, 1] - my, points[qb, 2] - mz
                    x0 = ay * bz - az * by
                    x1 = az * bx - ax * bz
                    x2 = ax * by - ay * bx
                    if -(x0 * cx + x1 * cy + x2 * cz) / 6.0 <= 0:
                        bad = True
        inv[i] = bad
        sj[i] = best


_PY["inv_sj_3d"] = _inv_sj_3d_py


def inverted_and_sj_3d(points, conn, corners, faces, orient):
    """(inverted (n,) bool, scaled Jacobian (n,) float64) of 3D cells of one type;
    see ``_inv_sj_3d_py``. faces : list of tuples of local nodes (``cells.FACES``),
    empty for tetrahedra (whose sub-tets are not checked)."""
    conn = np.ascontiguousarray(conn, dtype=np.int64)
    n = len(conn)
    inv = np.zeros(n, np.bool_)
    sj = np.empty(n, np.float64)
    fa = np.zeros((max(len(faces), 1), 4), np.int64)
    fs = np.zeros(max(len(faces), 1), np.int64)
    for j, f in enumerate(faces):
        fa[j, : len(f)] = f
        fs[j] = len(f)
    if n:
        _get("inv_sj_3d")(np.ascontiguousarray(points, dtype=np.float64), conn,
                          np.ascontiguousarray(corners, dtype=np.int64), fa, fs, len(faces) == 0,
                          float(orient), inv, sj)
    return inv, sj
