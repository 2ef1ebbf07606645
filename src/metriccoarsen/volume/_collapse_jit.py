"""Compiled passes of :mod:`metriccoarsen.volume.collapse` (numba), its only
user: row ids, the independent set of collapse groups, the duplicate-cell and
face-conformity checks, transition tables applied to the connectivity,
inverted / scaled-Jacobian passes, stars, neighbourhoods, the point -> cell
incidence and the compaction. Each replaces a numpy formulation that needs a
full sort or large temporaries, and gives the same output.

Every kernel (``_<name>_kernel``) has a Python wrapper of the public name
(``row_ids``, ``greedy_groups``, ``dup_check``, ``face_check``, ...) that
takes plain arrays, converts them to the kernel's types and returns plain
arrays; they run the same on numpy 1.26 and 2.x. :mod:`.collapse` imports
this module (and so numba) on first use, so small meshes that never reach a
compiled pass do not pay the import.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, sort_small


def _c64(a):
    """``a`` as a C-contiguous int64 array (no copy when it is one)."""
    return np.ascontiguousarray(a, dtype=np.int64)


def _ix(a):
    """An index array for the kernels that take int32 or int64 (a point ->
    cell CSR): as it is when it is one of them and C-contiguous, else int64."""
    a = np.asarray(a)
    if a.dtype == np.int32 or a.dtype == np.int64:
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(a, dtype=np.int64)


@numba.njit(**JIT)
def _row_ids_kernel(rows):  # pragma: no cover - compiled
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
    ids, nu = _row_ids_kernel(rows)
    return ids, int(nu)


@numba.njit(**JIT)
def _greedy_groups_kernel(nG, grank, pq, pc, cg, n_cells, max_iter):  # pragma: no cover - compiled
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
    # group -> its cells (a counting sort; the pairs as they are when they
    # already come grouped by group)
    gcnt = np.zeros(nG + 1, np.int64)
    grouped = True
    prev = -1
    for p in range(P):
        g = cg[pq[p]]
        gcnt[g + 1] += 1
        if g < prev:
            grouped = False
        prev = g
    for i in range(nG):
        gcnt[i + 1] += gcnt[i]
    if grouped:
        g_cells = pc
    else:
        gpos = gcnt[:-1].copy()
        g_cells = np.empty(P, np.int64)
        for p in range(P):
            g = cg[pq[p]]
            g_cells[gpos[g]] = pc[p]
            gpos[g] += 1
    by_rank = np.empty(nG, np.int64)
    for g in range(nG):
        by_rank[grank[g]] = g
    # In descending rank order, the higher-ranked neighbours of a group are
    # exactly the groups decided before it on its cells: per cell, the
    # earliest iteration of a selected group on it (blk_c) and the latest
    # of a blocked one (lat_c) so far are all a group needs from them.
    big = np.int64(1) << 62
    blk_c = np.full(n_cells, big, np.int64)
    lat_c = np.zeros(n_cells, np.int64)
    out = np.zeros(nG, np.bool_)
    for r in range(nG - 1, -1, -1):
        g = by_rank[r]
        if not live[g]:
            continue
        blk = big
        lat = np.int64(0)
        for i in range(gcnt[g], gcnt[g + 1]):
            c = g_cells[i]
            if blk_c[c] < blk:
                blk = blk_c[c]
            if lat_c[c] > lat:
                lat = lat_c[c]
        if blk < big:  # blocked in the iteration of its earliest selected neighbour
            for i in range(gcnt[g], gcnt[g + 1]):
                c = g_cells[i]
                if blk > lat_c[c]:
                    lat_c[c] = blk
        else:  # selected in the iteration after its latest decided neighbour
            t = lat + 1
            out[g] = t <= max_iter
            for i in range(gcnt[g], gcnt[g + 1]):
                c = g_cells[i]
                if t < blk_c[c]:
                    blk_c[c] = t
    return out


def greedy_groups(nG, grank, pq, pc, cg, n_cells, max_iter=64):
    """(nG,) bool selected groups of ``collapse._independent_groups`` (the same
    set), one sequential pass in rank order; see ``_greedy_groups_kernel``."""
    return _greedy_groups_kernel(int(nG), _c64(grank), _c64(pq), _c64(pc), _c64(cg), int(n_cells), int(max_iter))


# --------------------------------------------------------------------------- _check: duplicate cells, faces
#
# Both checks identify rows of sorted node ids (cells, faces) through a table
# chained by the row's smallest node: ``head[n]`` is the last id whose row
# starts with node n, ``nxt[id]`` the id before it with the same first node.
# Walking the cells in order touches nearby heads (the nodes of a mesh are
# numbered with some locality), unlike a hash of the whole row. Rows are
# padded with the sentinel point N, which sorts last.


@numba.njit(**INLINE)
def _row_lookup_or_add(key, w, head, nxt, rows, nid):  # pragma: no cover - compiled, inlined
    """Id of the row key[:w] in the chained table; a new row gets id ``nid``
    (the caller counts it: the returned id equals nid; room for it is the
    caller's business)."""
    h = key[0]
    i = head[h]
    while i >= 0:
        same = True
        for j in range(1, w):
            if rows[i, j] != key[j]:
                same = False
                break
        if same:
            return i
        i = nxt[i]
    for j in range(w):
        rows[nid, j] = key[j]
    nxt[nid] = head[h]
    head[h] = nid
    return nid


@numba.njit(**INLINE)
def _row_lookup(key, w, head, nxt, rows):  # pragma: no cover - compiled, inlined
    """Id of the row key[:w] in the chained table, -1 when absent (nothing added)."""
    i = head[key[0]]
    while i >= 0:
        same = True
        for j in range(1, w):
            if rows[i, j] != key[j]:
                same = False
                break
        if same:
            return i
        i = nxt[i]
    return -1


@numba.njit(**INLINE)
def _apply_reason(i, r, gmin, gmax, flag, final):  # pragma: no cover - compiled, inlined
    """A bad row id: one group involved -> its final reason (unless it has one),
    several -> deferred (flag bit 4; the owners are marked afterwards)."""
    if gmax[i] >= 0:
        if gmin[i] == gmax[i]:
            g = gmin[i]
            if final[g] < 0:
                final[g] = r
        else:
            flag[i] |= 4


@numba.njit(**INLINE)
def _cell_key(key, cells, i, W, inP):  # pragma: no cover - compiled, inlined
    """key[:W] = cells[i, :W]; False (key partly filled) at the first node not in P."""
    for j in range(W):
        key[j] = cells[i, j]
        if not inP[key[j]]:
            return False
    return True


@numba.njit(**JIT)
def _dup_check_kernel(N, nc, no, rc, inP, final, defer, reason):  # pragma: no cover - compiled
    """Duplicate cells of ``collapse._check_topology`` (step 3a).

    nc : (a, W) int64 new cells (alive, not illegal), padded with N; no : (a,)
    int64 owner groups; rc : (b, W) int64 the other current cells of the
    neighbourhood; inP : (N + 1,) bool. A new cell with every entry in P and a
    rest cell with every entry in P are rows; a new cell whose sorted nodes
    occur more than once fails (``reason``) when only one group owns such
    new cells, else those groups are deferred. final (nG,) int16 and defer
    (nG,) bool are updated in place.
    """
    W = nc.shape[1]
    head = np.full(N + 1, -1, np.int32)
    cap = max(len(nc) + len(rc), 16)
    rows = np.empty((cap, W), np.int32)
    nxt = np.empty(cap, np.int32)
    nid = 0
    key = np.empty(W, np.int64)
    a_id = np.full(len(nc), -1, np.int64)
    r_id = np.full(len(rc), -1, np.int64)
    for i in range(len(nc)):
        if not _cell_key(key, nc, i, W, inP):
            continue
        sort_small(key, W)
        a_id[i] = _row_lookup_or_add(key, W, head, nxt, rows, nid)
        if a_id[i] == nid:
            nid += 1
    for i in range(len(rc)):
        if not _cell_key(key, rc, i, W, inP):
            continue
        sort_small(key, W)
        # a rest cell only matters when it equals a new cell: look up, never add
        r_id[i] = _row_lookup(key, W, head, nxt, rows)
    cnt = np.zeros(nid, np.int64)
    for i in range(len(nc)):
        k = a_id[i]
        if k >= 0:
            cnt[k] += 1
    for i in range(len(rc)):
        if r_id[i] >= 0:
            cnt[r_id[i]] += 1
    # the owners are read for repeated rows only (few): gathered for those
    nb = 0
    for k in range(nid):
        if cnt[k] > 1:
            nb += 1
    if nb == 0:
        return
    gmin = np.empty(nid, np.int64)
    gmax = np.empty(nid, np.int64)
    for k in range(nid):
        if cnt[k] > 1:
            gmin[k] = np.iinfo(np.int64).max
            gmax[k] = -1
    for i in range(len(nc)):
        k = a_id[i]
        if k >= 0 and cnt[k] > 1:
            g = no[i]
            if g >= 0:
                gmin[k] = min(gmin[k], g)
                gmax[k] = max(gmax[k], g)
    flag = np.zeros(nid, np.uint8)
    for k in range(nid):
        if cnt[k] > 1:
            _apply_reason(k, reason, gmin, gmax, flag, final)
    for i in range(len(nc)):
        k = a_id[i]
        if k >= 0 and flag[k] & 4 and no[i] >= 0:
            defer[no[i]] = True


def dup_check(N, nc, no, rc, inP, final, defer, reason):
    """Duplicate-cell check of ``collapse._check_topology``; see ``_dup_check_kernel``.

    N : number of points (the padding sentinel); nc : (a, W) int64 new
    cells, no : (a,) int64 their owner groups; rc : (b, W) int64 the rest
    cells of the neighbourhood; inP : (N + 1,) bool; final : (nG,) int16 and
    defer : (nG,) bool, updated in place; reason : the reason code."""
    W = nc.shape[1]
    rc = rc.reshape(-1, W) if len(rc) else np.zeros((0, W), np.int64)
    _dup_check_kernel(int(N), _c64(nc), _c64(no), _c64(rc), inP, final, defer, int(reason))


# The face checks, in 3D (``_face_check_kernel``: faces of up to 4 nodes, as
# sorted keys) and in 2D (``_face_check_2d_kernel``: every face an edge, two
# scalars), build the same entries in the same order through the helpers
# below; they differ in how a row is read and stored, and share the verdicts
# (``_face_verdicts``).


@numba.njit(**INLINE)
def _face_count(types, NF):  # pragma: no cover - compiled, inlined
    """Faces of the cells of types ``types`` (NF[t] faces per type code t)."""
    m = 0
    for i in range(len(types)):
        m += NF[types[i]]
    return m


@numba.njit(**INLINE)
def _face_entries(ot, nt, NF, n_facets):  # pragma: no cover - compiled, inlined
    """Room for the entries of a face check: (o_id, o_img, o_own) per face of
    the old cells (types ot), (n_id, n_own) per face of the new cells (types
    nt), and the number of rows the table can reach: an old face and its
    image per old entry, a new face per new entry, the facets. The table is
    sized for all of them at once, so its arrays are never reassigned inside
    the loops (a reassigned array costs reference counting on every
    iteration); untouched pages cost nothing."""
    mo = _face_count(ot, NF)
    mn = _face_count(nt, NF)
    o_id = np.empty(mo, np.int32)
    o_img = np.empty(mo, np.int32)
    o_own = np.empty(mo, np.int32)
    n_id = np.empty(mn, np.int32)
    n_own = np.empty(mn, np.int32)
    return o_id, o_img, o_own, n_id, n_own, 2 * mo + mn + n_facets + 1


@numba.njit(**INLINE)
def _moved_cell_faces(i, t, e0, e, oc, opn, newrow, nc, nt, no, NF, NN, remap, o_img, n_id, n_own, en,
                      done):  # pragma: no cover - compiled, inlined
    """Old cell i (type t, its faces the old entries e0:e) of an open group
    that only moves (its new cell has the same type and the remapped old
    nodes in the same order, and each of its faces has an image): the images
    are its new faces, written as new entries from ``en`` on, and its new
    cell is marked done. Returns the next new entry."""
    j = newrow[i]
    if j >= 0 and opn[i] and nt[j] == t and e - e0 == NF[t]:
        same = True
        for c in range(NN[t]):
            if nc[j, c] != remap[oc[i, c]]:
                same = False
        for q in range(e0, e):
            if o_img[q] < 0:
                same = False
        if same:
            for q in range(e0, e):
                n_id[en] = o_img[q]
                n_own[en] = no[j]
                en += 1
            done[j] = True
    return en


@numba.njit(**INLINE)
def _face_key(key, cells, i, FT, t, f, m, W4, inP, N):  # pragma: no cover - compiled, inlined
    """key[:W4] = the m nodes of face f of cell i (type t) of ``cells``, padded
    with N; False (key partly filled) at the first node not in P."""
    for j in range(W4):
        if j < m:
            key[j] = cells[i, FT[t, f, j]]
            if not inP[key[j]]:
                return False
        else:
            key[j] = N
    return True


@numba.njit(**INLINE)
def _facet_key(key, fc, i, m, W4, inP, N):  # pragma: no cover - compiled, inlined
    """key[:W4] = the m nodes of facet i of ``fc``, padded with N; False (key
    partly filled) at the first node not in P."""
    for j in range(W4):
        if j < m:
            key[j] = fc[i, j]
            if not inP[key[j]]:
                return False
        else:
            key[j] = N
    return True


@numba.njit(**INLINE)
def _image_key(img, key, m, remap, W4, N):  # pragma: no cover - compiled, inlined
    """img[:W4] = the distinct remapped nodes of the sorted face key[:m], sorted
    and padded with N; returns their number (the image's size)."""
    for j in range(m):
        img[j] = remap[key[j]]
    sort_small(img, m)
    d = 1
    for j in range(1, m):
        if img[j] != img[d - 1]:
            img[d] = img[j]
            d += 1
    for j in range(d, W4):
        img[j] = N
    return d


@numba.njit(**JIT)
def _face_check_kernel(N, dim, FT, FS, NF, NN, oc, ot, oo, opn, newrow, nc, nt, no, rc, rt, fc, ft, fo,
                       inP, moved, remap, final, defer, r_nm, r_bnd):  # pragma: no cover - compiled
    """Face checks of ``collapse._check_topology`` (step 3b), every face size at once.

    FT : (n_types, 6, 4) int64 local nodes of each face of each cell type,
    FS : (n_types, 6) int64 face sizes, NF : (n_types,) number of faces,
    NN : (n_types,) nodes per type. oc, ot, oo : old changed cells (n, W)
    int64, their types and owner groups; opn : (n,) bool, the owner has no
    reason yet; newrow : (n,) int64, the row of nc of each old cell or -1;
    nc, nt, no : the new changed cells (alive, not illegal); rc, rt : the
    other current cells of the neighbourhood; fc, ft, fo : the touched
    facets after the remap (alive, not illegal), their types and owners.
    inP, moved : (N + 1,) bool, the points of P (faces outside P are not
    rows) and the moved points; remap : (N + 1,) int64.

    The rows: old faces (owner), rest faces, new faces (owner), the image of
    each old face (remapped, repeats dropped, kept when it has >= dim nodes;
    an old face without a moved point is its own image) and the facets
    (owner). Counts: old = old + rest faces, new = new + rest faces; an old
    face is a boundary face when its old count is 1. Bad rows, per face
    size from the largest: non-manifold (a new face with new count > 2,
    ``r_nm``), then boundary (``r_bnd``): a new face with new count 1 that
    is no image of an old boundary face, an image of an old boundary face
    whose new count is not 1, a facet whose new count is not 1. A bad row
    owned (through the old, new, boundary-image and facet entries) by one
    group fails it unless it has a reason; by several defers them all.

    A cell of an open group that only moves (same type, its new nodes the
    remapped old ones in the same order) has the images of its old faces as
    its new faces: they are taken from the old faces, not looked up again.
    """
    W4 = 2 if dim == 2 else 4  # face rows: edges in 2D, up to quads in 3D
    head = np.full(N + 1, -1, np.int32)
    key = np.empty(W4, np.int64)
    img = np.empty(W4, np.int64)
    o_id, o_img, o_own, n_id, n_own, cap = _face_entries(ot, nt, NF, len(fc))
    rows = np.empty((cap, W4), np.int32)
    nxt = np.empty(cap, np.int32)
    nid = 0
    done = np.zeros(len(nc), np.bool_)  # new cells whose faces are the old ones' images
    # old faces: entry ids and their images
    en = 0
    e = 0
    for i in range(len(oc)):
        t = ot[i]
        e0 = e
        for f in range(NF[t]):
            m = FS[t, f]
            if not _face_key(key, oc, i, FT, t, f, m, W4, inP, N):
                continue
            sort_small(key, m)
            fid = _row_lookup_or_add(key, W4, head, nxt, rows, nid)
            if fid == nid:
                nid += 1
            o_id[e] = fid
            o_own[e] = oo[i]
            mv = False
            for j in range(m):
                if moved[key[j]]:
                    mv = True
            if not mv:
                o_img[e] = fid
            elif _image_key(img, key, m, remap, W4, N) >= dim:
                o_img[e] = _row_lookup_or_add(img, W4, head, nxt, rows, nid)
                if o_img[e] == nid:
                    nid += 1
            else:
                o_img[e] = -1
            e += 1
        en = _moved_cell_faces(i, t, e0, e, oc, opn, newrow, nc, nt, no, NF, NN, remap, o_img, n_id, n_own, en,
                               done)
    mo = e
    # new faces, facets
    e = en
    for i in range(len(nc)):
        if done[i]:
            continue
        t = nt[i]
        for f in range(NF[t]):
            m = FS[t, f]
            if not _face_key(key, nc, i, FT, t, f, m, W4, inP, N):
                continue
            sort_small(key, m)
            n_id[e] = _row_lookup_or_add(key, W4, head, nxt, rows, nid)
            if n_id[e] == nid:
                nid += 1
            n_own[e] = no[i]
            e += 1
    mn = e
    f_id = np.empty(len(fc), np.int32)
    f_own = np.empty(len(fc), np.int32)
    e = 0
    for i in range(len(fc)):
        m = NN[ft[i]]
        if not _facet_key(key, fc, i, m, W4, inP, N):
            continue
        sort_small(key, m)
        f_id[e] = _row_lookup_or_add(key, W4, head, nxt, rows, nid)
        if f_id[e] == nid:
            nid += 1
        f_own[e] = fo[i]
        e += 1
    mf = e
    # rest faces: looked up only (a face of them alone is in no list)
    r_id = np.empty(_face_count(rt, NF), np.int32)
    e = 0
    for i in range(len(rc)):
        t = rt[i]
        for f in range(NF[t]):
            m = FS[t, f]
            if not _face_key(key, rc, i, FT, t, f, m, W4, inP, N):
                continue
            sort_small(key, m)
            x = _row_lookup(key, W4, head, nxt, rows)
            if x >= 0:
                r_id[e] = x
                e += 1
    mr = e
    _face_verdicts(nid, rows, W4, N, o_id, o_img, o_own, mo, r_id, mr, n_id, n_own, mn, f_id, f_own, mf,
                   final, defer, r_nm, r_bnd)


@numba.njit(**INLINE)
def _face_verdicts(nid, rows, W4, N, o_id, o_img, o_own, mo, r_id, mr, n_id, n_own, mn, f_id, f_own, mf,
                   final, defer, r_nm, r_bnd):  # pragma: no cover - compiled, inlined
    """Counts, owners and reasons of the face rows of ``_face_check_kernel`` (and
    ``_face_check_2d_kernel``). nid rows; rows : (>= nid, W4) their nodes padded
    with N (only the size of the bad rows is read); the entries: old faces
    o_id / o_img / o_own [:mo], rest faces r_id [:mr], new faces n_id / n_own
    [:mn], facets f_id / f_own [:mf]. Updates final and defer in place.

    Which rows are bad follows from the counts alone; the owners (smallest
    and largest group over the old, boundary-image, facet and new entries of
    a row) are only read for bad rows, so they are gathered for those only,
    in a second pass over the entries (none when no row is bad)."""
    # counts and boundary images
    cnt_old = np.zeros(nid, np.int32)
    cnt_new = np.zeros(nid, np.int32)
    inB = np.zeros(nid, np.bool_)
    flag = np.zeros(nid, np.uint8)
    for e in range(mo):
        cnt_old[o_id[e]] += 1
    for e in range(mr):
        cnt_old[r_id[e]] += 1
        cnt_new[r_id[e]] += 1
    for e in range(mn):
        cnt_new[n_id[e]] += 1
    # bad rows are few: listed once when first flagged (badl[:nb])
    badl = np.empty(nid, np.int32)
    nb = 0
    for e in range(mo):
        b = o_img[e]
        if b >= 0 and cnt_old[o_id[e]] == 1:
            inB[b] = True
            if cnt_new[b] != 1:
                if flag[b] == 0:
                    badl[nb] = b
                    nb += 1
                flag[b] |= 2
    for e in range(mf):
        k = f_id[e]
        if cnt_new[k] != 1:
            if flag[k] == 0:
                badl[nb] = k
                nb += 1
            flag[k] |= 2
    for e in range(mn):
        k = n_id[e]
        if cnt_new[k] > 2 or (cnt_new[k] == 1 and not inB[k]):
            if flag[k] == 0:
                badl[nb] = k
                nb += 1
            flag[k] |= 1 if cnt_new[k] > 2 else 2
    if nb == 0:
        return
    # owners of the bad rows (set only there: nothing else reads them)
    gmin = np.empty(nid, np.int32)
    gmax = np.empty(nid, np.int32)
    for q in range(nb):
        gmin[badl[q]] = np.iinfo(np.int32).max
        gmax[badl[q]] = -1
    for e in range(mo):
        g = o_own[e]
        if g < 0:
            continue
        k = o_id[e]
        if flag[k]:
            gmin[k] = min(gmin[k], g)
            gmax[k] = max(gmax[k], g)
        b = o_img[e]
        if b >= 0 and flag[b] and cnt_old[k] == 1:
            gmin[b] = min(gmin[b], g)
            gmax[b] = max(gmax[b], g)
    for e in range(mf):
        k = f_id[e]
        g = f_own[e]
        if g >= 0 and flag[k]:
            gmin[k] = min(gmin[k], g)
            gmax[k] = max(gmax[k], g)
    for e in range(mn):
        k = n_id[e]
        g = n_own[e]
        if g >= 0 and flag[k]:
            gmin[k] = min(gmin[k], g)
            gmax[k] = max(gmax[k], g)
    # reasons, per face size from the largest: non-manifold, then boundary
    size = np.empty(nb, np.int8)
    for q in range(nb):
        k = badl[q]
        c = 0
        for j in range(W4):
            if rows[k, j] != N:
                c += 1
        size[q] = c
    for s in range(W4, 0, -1):
        for q in range(nb):
            if size[q] == s and flag[badl[q]] & 1:
                _apply_reason(badl[q], r_nm, gmin, gmax, flag, final)
        for q in range(nb):
            if size[q] == s and flag[badl[q]] & 2:
                _apply_reason(badl[q], r_bnd, gmin, gmax, flag, final)
    anyd = False
    for q in range(nb):
        if flag[badl[q]] & 4:
            anyd = True
    if not anyd:
        return
    # deferrals: every owner of an entry of a row owned by several groups
    for e in range(mo):
        g = o_own[e]
        if g >= 0:
            if flag[o_id[e]] & 4:
                defer[g] = True
            b = o_img[e]
            if b >= 0 and cnt_old[o_id[e]] == 1 and flag[b] & 4:
                defer[g] = True
    for e in range(mn):
        if n_own[e] >= 0 and flag[n_id[e]] & 4:
            defer[n_own[e]] = True
    for e in range(mf):
        if f_own[e] >= 0 and flag[f_id[e]] & 4:
            defer[f_own[e]] = True


@numba.njit(**INLINE)
def _edge_lookup_or_add(a, b, head, tab, nid):  # pragma: no cover - compiled, inlined
    """Id of the edge (a, b) (a <= b) in the table chained by its first node:
    ``head[a]`` the last id of the edges of first node a, ``tab[id]`` = (second
    node, previous id of the chain or -1), side by side (one cache line per
    step); a new edge gets id nid."""
    i = head[a]
    while i >= 0:
        if tab[i, 0] == b:
            return i
        i = tab[i, 1]
    tab[nid, 0] = b
    tab[nid, 1] = head[a]
    head[a] = nid
    return nid


@numba.njit(**INLINE)
def _edge_lookup(a, b, head, tab):  # pragma: no cover - compiled, inlined
    """Id of the edge (a, b) (a <= b), -1 when absent (nothing added)."""
    i = head[a]
    while i >= 0:
        if tab[i, 0] == b:
            return i
        i = tab[i, 1]
    return -1


@numba.njit(**INLINE)
def _edge_key(cells, i, ja, jb, inP):  # pragma: no cover - compiled, inlined
    """(a, b, ok): the nodes cells[i, ja], cells[i, jb] as a <= b, ok False when
    one is not in P (the second is read only when the first is)."""
    a = cells[i, ja]
    if not inP[a]:
        return a, a, False
    b = cells[i, jb]
    if not inP[b]:
        return a, b, False
    if a > b:
        a, b = b, a
    return a, b, True


@numba.njit(**JIT)
def _face_check_2d_kernel(N, FT, NF, NN, oc, ot, oo, opn, newrow, nc, nt, no, rc, rt, fc, ft, fo,
                          inP, moved, remap, final, defer, r_nm, r_bnd):  # pragma: no cover - compiled
    """``_face_check_kernel`` for dim == 2, where every face row is an edge: the
    same rows with the same ids in the same order, the same entries, counts
    and reasons, with the two nodes of a row held as scalars (no key arrays,
    no sorts) and only the second node stored (the chain of a row is that of
    its first node). Every 2D row has two nodes, so the rows' sizes (the
    order of the reasons) are all one size: the verdicts get the table as
    (nid, 1) second nodes, never the sentinel, i.e. one size for every row."""
    head = np.full(N + 1, -1, np.int32)
    o_id, o_img, o_own, n_id, n_own, cap = _face_entries(ot, nt, NF, len(fc))
    tab = np.empty((cap, 2), np.int32)
    nid = 0
    done = np.zeros(len(nc), np.bool_)
    en = 0
    e = 0
    for i in range(len(oc)):
        t = ot[i]
        e0 = e
        for f in range(NF[t]):
            a, b, ok = _edge_key(oc, i, FT[t, f, 0], FT[t, f, 1], inP)
            if not ok:
                continue
            fid = _edge_lookup_or_add(a, b, head, tab, nid)
            if fid == nid:
                nid += 1
            o_id[e] = fid
            o_own[e] = oo[i]
            if not (moved[a] or moved[b]):
                o_img[e] = fid
            else:
                x = remap[a]
                y = remap[b]
                if x == y:  # a merged edge: a point, no face
                    o_img[e] = -1
                else:
                    if x > y:
                        x, y = y, x
                    o_img[e] = _edge_lookup_or_add(x, y, head, tab, nid)
                    if o_img[e] == nid:
                        nid += 1
            e += 1
        en = _moved_cell_faces(i, t, e0, e, oc, opn, newrow, nc, nt, no, NF, NN, remap, o_img, n_id, n_own, en,
                               done)
    mo = e
    e = en
    for i in range(len(nc)):
        if done[i]:
            continue
        t = nt[i]
        for f in range(NF[t]):
            a, b, ok = _edge_key(nc, i, FT[t, f, 0], FT[t, f, 1], inP)
            if not ok:
                continue
            n_id[e] = _edge_lookup_or_add(a, b, head, tab, nid)
            if n_id[e] == nid:
                nid += 1
            n_own[e] = no[i]
            e += 1
    mn = e
    f_id = np.empty(len(fc), np.int32)
    f_own = np.empty(len(fc), np.int32)
    e = 0
    for i in range(len(fc)):
        a, b, ok = _edge_key(fc, i, 0, 1, inP)
        if not ok:
            continue
        f_id[e] = _edge_lookup_or_add(a, b, head, tab, nid)
        if f_id[e] == nid:
            nid += 1
        f_own[e] = fo[i]
        e += 1
    mf = e
    r_id = np.empty(_face_count(rt, NF), np.int32)
    e = 0
    for i in range(len(rc)):
        t = rt[i]
        for f in range(NF[t]):
            a, b, ok = _edge_key(rc, i, FT[t, f, 0], FT[t, f, 1], inP)
            if not ok:
                continue
            x = _edge_lookup(a, b, head, tab)
            if x >= 0:
                r_id[e] = x
                e += 1
    mr = e
    _face_verdicts(nid, tab, 1, N, o_id, o_img, o_own, mo, r_id, mr, n_id, n_own, mn, f_id, f_own, mf,
                   final, defer, r_nm, r_bnd)


def _face_tables():
    """(FT (n_types, 6, 4), FS (n_types, 6), NF (n_types,), NN (n_types,)) int64
    face tables of cells.TYPE_ORDER (``line`` has no faces)."""
    from ..model import cells as C

    nt = len(C.TYPE_ORDER)
    FT = np.zeros((nt, 6, 4), np.int64)
    FS = np.zeros((nt, 6), np.int64)
    NF = np.zeros(nt, np.int64)
    NN = np.zeros(nt, np.int64)
    for i, t in enumerate(C.TYPE_ORDER):
        NN[i] = C.NUM_NODES[t]
        faces = C.FACES[t] if C.CELL_DIM[t] > 1 else ()
        NF[i] = len(faces)
        for j, f in enumerate(faces):
            FT[i, j, : len(f)] = f
            FS[i, j] = len(f)
    return FT, FS, NF, NN


_FT = None


def face_check(N, dim, oc, ot, oo, opn, newrow, nc, nt, no, rc, rt, fc, ft, fo, inP, moved, remap, final, defer,
               r_nm, r_bnd):
    """Face checks of ``collapse._check_topology``; see ``_face_check_kernel`` (its
    arguments but the face tables). In 2D with line facets only, the edge
    pass ``_face_check_2d_kernel``, with the same verdicts. Updates final
    (nG,) int16 and defer (nG,) bool in place."""
    global _FT
    if _FT is None:
        _FT = _face_tables()
    opn = np.ascontiguousarray(opn, np.bool_)
    if dim == 2 and fc.shape[1] >= 2 and (not len(ft) or (_FT[3][np.asarray(ft)] == 2).all()):
        # edges only (facets are lines): the specialised pass, the same verdicts
        FT, FS, NF, NN = _FT
        _face_check_2d_kernel(int(N), FT, NF, NN, _c64(oc), _c64(ot), _c64(oo), opn, _c64(newrow), _c64(nc),
                              _c64(nt), _c64(no), _c64(rc), _c64(rt), _c64(fc), _c64(ft), _c64(fo),
                              inP, moved, _c64(remap), final, defer, int(r_nm), int(r_bnd))
        return
    _face_check_kernel(int(N), int(dim), *_FT, _c64(oc), _c64(ot), _c64(oo), opn, _c64(newrow), _c64(nc),
                       _c64(nt), _c64(no), _c64(rc), _c64(rt), _c64(fc), _c64(ft), _c64(fo), inP, moved,
                       _c64(remap), final, defer, int(r_nm), int(r_bnd))


# --------------------------------------------------------------------------- _apply_table, cell geometry


@numba.njit(**JIT)
def _apply_table_kernel(conn, ctype, cells, remap, codes, kind, new_type, order, NN, k, kind_out, loc, pad):  # pragma: no cover - compiled
    """Transition of the cells ``cells[loc]`` (all of one type with k nodes) in place.

    conn : (n, W) int64, ctype : (n,) int8 (updated); cells : (a,) int64 rows;
    remap : (N + 1,) int64; codes, kind, new_type, order : the type's
    ``TransitionTable`` arrays; NN : (n_types,) nodes per type; kind_out :
    (a,) int8, written at ``loc``; pad : the padding sentinel. The partition
    of each remapped cell (label = first local node with the same point) is
    looked up by binary search of its packed code; STANDARD rows get their new
    type and node order, the rest keep their nodes.
    """
    r = np.empty(8, np.int64)
    nc = len(codes)
    W = conn.shape[1]
    for q in range(len(loc)):
        c = cells[loc[q]]
        code = np.int64(0)
        p8 = np.int64(1)
        for j in range(k):
            r[j] = remap[conn[c, j]]
            lab = j
            for jj in range(j):
                if r[jj] == r[j]:
                    lab = jj
                    break
            code += lab * p8
            p8 *= 8
        lo, hi = 0, nc
        while lo < hi:  # leftmost position with codes[pos] >= code (np.searchsorted)
            mid = (lo + hi) >> 1
            if codes[mid] < code:
                lo = mid + 1
            else:
                hi = mid
        kd = kind[lo]
        kind_out[loc[q]] = kd
        if kd == 0:  # STANDARD
            t2 = new_type[lo]
            k2 = NN[t2]
            for j in range(k2):
                conn[c, j] = r[order[lo, j]]
            for j in range(k2, W):
                conn[c, j] = pad
            ctype[c] = t2


def apply_table(conn, ctype, cells, remap, tab, NN, k, kind_out, loc, pad):
    """Transition of the cells ``cells[loc]`` of one type through its
    ``TransitionTable`` ``tab``, in place; see ``_apply_table_kernel``."""
    _apply_table_kernel(conn, ctype, cells, remap, tab.codes, tab.kind, tab.new_type, tab.order, NN,
                        int(k), kind_out, np.ascontiguousarray(loc, dtype=np.int64), int(pad))


@numba.njit(**JIT)
def _inv_sj_2d_kernel(P, conn, rows, corners, is_tri, orient, inv, sj):  # pragma: no cover - compiled
    """Inverted flag and scaled Jacobian of planar 2D cells of one type, into
    ``inv`` (n,) bool and ``sj`` (n,) float64: the floating-point operations of
    ``collapse._inverted_and_sj_2d`` in the same order (bit for bit the same
    values, NaN included). P : (N, 2) float64 coordinates (C order: the two
    coordinates of a point side by side); conn : (n, W) int64, of which the
    cells ``rows`` (r,) int64 are read (inv, sj : (r,)); corners : (c, 3)
    int64 (``cells.CORNERS``)."""
    s3 = 2.0 / np.sqrt(3.0)
    for ii in range(len(rows)):
        i = rows[ii]
        bad = False
        best = np.inf
        for c in range(corners.shape[0]):
            p0 = conn[i, corners[c, 0]]
            p1 = conn[i, corners[c, 1]]
            p2 = conn[i, corners[c, 2]]
            kx, ky = P[p0, 0], P[p0, 1]
            ax, ay = P[p1, 0] - kx, P[p1, 1] - ky
            bx, by = P[p2, 0] - kx, P[p2, 1] - ky
            d = ax * by - ay * bx
            if d * orient <= 0:
                bad = True
            den = np.sqrt(ax * ax + ay * ay)
            den = den * np.sqrt(bx * bx + by * by)
            s = d / (den if den > 1e-300 else 1e-300) if den == den else d / den
            if is_tri:
                s = s * s3
            # np.minimum's rule, sequentially: NaN sticks, ties take the later
            # value (so -0.0 / +0.0 come out as in ndarray.min)
            if best == best and not (best < s):
                best = s
        inv[ii] = bad
        sj[ii] = best


def inverted_and_sj_2d(points, conn, corners, is_tri, orient, rows=None):
    """(inverted (n,) bool, scaled Jacobian (n,) float64) of planar 2D cells of
    one type; see ``_inv_sj_2d_kernel``. With ``rows`` (n,) int64, the cells
    ``conn[rows]`` (no gathered copy)."""
    conn = np.ascontiguousarray(conn, dtype=np.int64)
    if rows is None:
        rows = np.arange(len(conn), dtype=np.int64)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    n = len(rows)
    inv = np.zeros(n, np.bool_)
    sj = np.empty(n, np.float64)
    if n:
        P = np.ascontiguousarray(points, dtype=np.float64)  # (N, 2): no copy of a mesh's points
        _inv_sj_2d_kernel(P, conn, rows, np.ascontiguousarray(corners, dtype=np.int64), bool(is_tri),
                          float(orient), inv, sj)
    return inv, sj


@numba.njit(**JIT)
def _inv_sj_3d_kernel(points, conn, rows, k, corners, faces, fsize, is_tet, orient, inv, sj):  # pragma: no cover - compiled
    """Inverted flag and scaled Jacobian of 3D cells of one type, written into
    ``inv`` (n,) bool and ``sj`` (n,) float64.

    points : (N, 3) float64; conn : (n, W) int64, of which the cells ``rows``
    (r,) int64 are read, k nodes each (inv, sj : (r,)); corners : (c, 4) int64 local
    corner node and its three neighbours (``cells.CORNERS``); faces : (f, 4)
    int64 local face nodes, ``fsize`` (f,) int64 of them used; is_tet : bool;
    orient : +1 / -1. The floating-point operations and their order are those
    of ``collapse._inverted_and_sj_3d`` (corner determinants, sub-tet volumes
    around the face and cell centroids, edge-length products), so the values
    are bit for bit the same.
    """
    s2 = np.sqrt(2.0)
    for ii in range(len(rows)):
        i = rows[ii]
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
            # np.minimum's rule, sequentially: NaN sticks, ties take the later
            # value (so -0.0 / +0.0 come out as in ndarray.min)
            if best == best and not (best < s):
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
        inv[ii] = bad
        sj[ii] = best


def inverted_and_sj_3d(points, conn, corners, faces, orient, rows=None, k=None):
    """(inverted (n,) bool, scaled Jacobian (n,) float64) of 3D cells of one type;
    see ``_inv_sj_3d_kernel``. faces : list of tuples of local nodes (``cells.FACES``),
    empty for tetrahedra (whose sub-tets are not checked). With ``rows``
    (n,) int64, the cells ``conn[rows, :k]`` (no gathered copy)."""
    conn = np.ascontiguousarray(conn, dtype=np.int64)
    if rows is None:
        rows, k = np.arange(len(conn), dtype=np.int64), conn.shape[1]
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    n = len(rows)
    inv = np.zeros(n, np.bool_)
    sj = np.empty(n, np.float64)
    fa = np.zeros((max(len(faces), 1), 4), np.int64)
    fs = np.zeros(max(len(faces), 1), np.int64)
    for j, f in enumerate(faces):
        fa[j, : len(f)] = f
        fs[j] = len(f)
    if n:
        _inv_sj_3d_kernel(np.ascontiguousarray(points, dtype=np.float64), conn, rows, int(k),
                          np.ascontiguousarray(corners, dtype=np.int64), fa, fs, len(faces) == 0,
                          float(orient), inv, sj)
    return inv, sj


# --------------------------------------------------------------------------- stars, neighbourhoods, incidence


@numba.njit(**JIT)
def _region_kernel(old_conn, N, indptr, indices, cur, removed_ids, n_cells, exclude, alive):  # pragma: no cover - compiled
    """The cells (of the input point -> cell CSR) around the points of
    ``old_conn`` (< N) and around the removed points whose current
    representative is one of them (``collapse._region``), without the cells
    ``exclude`` and, when ``alive`` (n_cells,) is not empty, the dead ones:
    sorted (r,) int64."""
    mark = np.zeros(N + 1, np.bool_)
    cm = np.zeros(n_cells, np.bool_)
    n, W = old_conn.shape
    for i in range(n):
        for j in range(W):
            p = old_conn[i, j]
            if p < N and not mark[p]:
                mark[p] = True
                for q in range(indptr[p], indptr[p + 1]):
                    cm[indices[q]] = True
    for r in removed_ids:
        if mark[cur[r]]:
            for q in range(indptr[r], indptr[r + 1]):
                cm[indices[q]] = True
    for c in exclude:
        cm[c] = False
    use_alive = len(alive) == n_cells
    cnt = 0
    for c in range(n_cells):
        if cm[c] and (not use_alive or alive[c]):
            cnt += 1
    out = np.empty(cnt, np.int64)
    cnt = 0
    for c in range(n_cells):
        if cm[c] and (not use_alive or alive[c]):
            out[cnt] = c
            cnt += 1
    return out


def region(old_conn, N, indptr, indices, cur, removed_ids, n_cells, exclude=None, alive=None):
    """Sorted cells around the points of old_conn, without the cells
    ``exclude`` and, with ``alive`` (n_cells,) bool, the dead ones; see ``_region_kernel``."""
    ex = np.zeros(0, np.int64) if exclude is None else _c64(exclude)
    al = np.zeros(0, np.bool_) if alive is None else np.ascontiguousarray(alive, np.bool_)
    return _region_kernel(_c64(old_conn).reshape(len(old_conn), -1), int(N), _ix(indptr), _ix(indices), _c64(cur),
                          _c64(removed_ids), int(n_cells), ex, al)


@numba.njit(**JIT)
def _star_pairs_kernel(indptr, indices, alive, conn, ctype, adj, u, v, need_edge):  # pragma: no cover - compiled
    """(candidate, star cell) pairs of one collapse round and their edge flags.

    indptr, indices : the input point -> cell CSR; alive : (n_cells,) bool;
    conn : (n_cells, W) int64; ctype : (n_cells,) int8; adj : (n_types, 8, 8)
    bool local edges; u, v : (q,) int64 removed / kept point of each
    candidate. Returns (pc, which, edge, has_edge): the alive cells around
    each u in CSR order, the candidate of each, whether (u, v) is an edge of
    the cell (first local position of u and of v, as ``argmax`` of the
    comparisons), and (q,) bool whether it is an edge of one of them. With
    ``need_edge`` False, edge is empty and a candidate's cells are read only
    until one has the edge (has_edge is all the caller needs then).
    """
    q = len(u)
    tot = 0  # room for every cell of the rows (dead ones are skipped)
    for i in range(q):
        tot += indptr[u[i] + 1] - indptr[u[i]]
    pc = np.empty(tot, np.int64)
    which = np.empty(tot, np.int64)
    edge = np.zeros(tot if need_edge else 0, np.bool_)
    has_edge = np.zeros(q, np.bool_)
    W = conn.shape[1]
    e = 0
    for i in range(q):
        a, b = u[i], v[i]
        for p in range(indptr[a], indptr[a + 1]):
            c = indices[p]
            if not alive[c]:
                continue
            pc[e] = c
            which[e] = i
            if need_edge or not has_edge[i]:
                pu = -1
                pv = -1
                for j in range(W):
                    x = conn[c, j]
                    if x == a and pu < 0:
                        pu = j
                    if x == b and pv < 0:
                        pv = j
                if pv >= 0 and adj[ctype[c], pu if pu >= 0 else 0, pv]:
                    has_edge[i] = True
                    if need_edge:
                        edge[e] = True
            e += 1
    return pc[:e], which[:e], edge[:e], has_edge


def star_pairs(indptr, indices, alive, conn, ctype, adj, u, v, need_edge=True):
    """(pc, which, edge, has_edge) of one collapse round; see ``_star_pairs_kernel``."""
    return _star_pairs_kernel(_ix(indptr), _ix(indices), alive, conn, ctype, adj, _c64(u), _c64(v), bool(need_edge))


@numba.njit(**JIT)
def _live_pairs_kernel(pc, which, live_c, gci):  # pragma: no cover - compiled
    """The pairs of the live candidates (``collapse._live_pairs``).

    pc, which : (P,) int64 cell and candidate of each pair; live_c : (q,)
    bool; gci : (q,) int64 group of each candidate. Returns (pc_l, pq, pg)
    (P_l,) int64: the cells of the pairs of live candidates (in pair order),
    their candidate's position among the live ones, and its group.
    """
    q = len(live_c)
    pos = np.empty(q, np.int64)
    c = 0
    for i in range(q):
        pos[i] = c
        if live_c[i]:
            c += 1
    n = len(pc)  # room for every pair: one pass
    pc_l = np.empty(n, np.int64)
    pq = np.empty(n, np.int64)
    pg = np.empty(n, np.int64)
    e = 0
    for p in range(n):
        w = which[p]
        if live_c[w]:
            pc_l[e] = pc[p]
            pq[e] = pos[w]
            pg[e] = gci[w]
            e += 1
    return pc_l[:e], pq[:e], pg[:e]


def live_pairs(pc, which, live_c, gci):
    """(pc_l, pq, pg) of ``collapse._live_pairs``; see ``_live_pairs_kernel``."""
    return _live_pairs_kernel(_c64(pc), _c64(which), np.ascontiguousarray(live_c, np.bool_), _c64(gci))


@numba.njit(**JIT)
def _star_cells_kernel(sel, pg, pc, n_cells, conn, ctype):  # pragma: no cover - compiled
    """The changed cells of a batch (``collapse._star_cells``).

    sel : (nG,) bool selected groups; pg, pc : (P,) int64 group and cell of
    each (candidate, star cell) pair; conn : (n_cells, W) int64; ctype :
    (n_cells,) int8. Returns (cown (n_cells,) int64 owner group of every
    cell or -1, Acells (a,) int64 the cells with an owner in ascending
    order, Aown (a,) their owners, old_conn (a, W) and old_type (a,) int8
    copies of their rows). Stars of selected groups are disjoint, so a cell
    has one owner.
    """
    cown = np.full(n_cells, -1, np.int64)
    mark = np.zeros(n_cells, np.bool_)  # the scans read 1 byte per cell, not 8
    a = 0
    for p in range(len(pg)):
        g = pg[p]
        if sel[g]:
            c = pc[p]
            cown[c] = g
            if not mark[c]:
                mark[c] = True
                a += 1
    W = conn.shape[1]
    Acells = np.empty(a, np.int64)
    Aown = np.empty(a, np.int64)
    old_conn = np.empty((a, W), np.int64)
    old_type = np.empty(a, np.int8)
    a = 0
    for c in range(n_cells):
        if mark[c]:
            Acells[a] = c
            Aown[a] = cown[c]
            for j in range(W):
                old_conn[a, j] = conn[c, j]
            old_type[a] = ctype[c]
            a += 1
    return cown, Acells, Aown, old_conn, old_type


def star_cells(sel, pg, pc, n_cells, conn, ctype):
    """(cown, Acells, Aown, old_conn, old_type) of ``collapse._star_cells``; see ``_star_cells_kernel``."""
    return _star_cells_kernel(np.ascontiguousarray(sel, np.bool_), _c64(pg), _c64(pc), int(n_cells), conn, ctype)


@numba.njit(**JIT)
def _point_cell_csr_kernel(conn, ctype, NN, N, indptr, indices):  # pragma: no cover - compiled
    """Point -> cell incidence of a padded connectivity as CSR, written into
    indptr (N + 1,) int64 and indices (nnz,) (nnz: the rows' distinct nodes,
    counted by the caller or by a first call with an empty ``indices``).

    conn : (n, W) int64 padded with N; ctype : (n,) int8; NN : (n_types,)
    nodes per type. Row p lists the cells containing p in ascending order,
    each once (the canonical matrix ``topology.point_cells`` builds).
    Returns nnz.
    """
    n = conn.shape[0]
    cnt = np.zeros(N + 1, np.int64)
    for c in range(n):
        k = NN[ctype[c]]
        for j in range(k):
            p = conn[c, j]
            rep = False
            for jj in range(j):
                if conn[c, jj] == p:
                    rep = True
            if not rep:
                cnt[p + 1] += 1
    indptr[0] = 0
    for p in range(N):
        indptr[p + 1] = indptr[p] + cnt[p + 1]
    nnz = indptr[N]
    if len(indices) < nnz:
        return nnz
    pos = indptr[:-1].copy()
    for c in range(n):
        k = NN[ctype[c]]
        for j in range(k):
            p = conn[c, j]
            rep = False
            for jj in range(j):
                if conn[c, jj] == p:
                    rep = True
            if not rep:
                indices[pos[p]] = c
                pos[p] += 1
    return nnz


def point_cell_csr(conn, ctype, NN, N):
    """(indptr (N + 1,) int64, indices (nnz,) int32, or int64 from 2**31 - 1
    cells on) of the point -> cell incidence; see ``_point_cell_csr_kernel``."""
    f = _point_cell_csr_kernel
    conn, NN = _c64(conn), _c64(NN)
    ctype = np.ascontiguousarray(ctype, np.int8)
    indptr = np.empty(N + 1, np.int64)
    # an upper bound of nnz: the nodes of every row (repeats are rare: one pass)
    nnz_max = int(NN[ctype].sum()) if len(ctype) else 0
    it = np.int32 if max(len(conn), nnz_max) < 2**31 - 1 else np.int64
    indices = np.empty(nnz_max, it)
    nnz = f(conn, ctype, NN, int(N), indptr, indices)
    return indptr, indices[:nnz]


@numba.njit(**JIT)
def _add_counts_kernel(cnt, ids):  # pragma: no cover - compiled
    """cnt[ids[i, j]] += 1 for every entry of ids (m, k) (ids in range)."""
    for i in range(ids.shape[0]):
        for j in range(ids.shape[1]):
            cnt[ids[i, j]] += 1


def id_counts(id_arrays, n):
    """(n,) int64 occurrences of every id in a list of (m_b, k_b) integer
    arrays (np.bincount of their concatenation, without concatenating)."""
    cnt = np.zeros(n, np.int64)
    f = _add_counts_kernel
    for a in id_arrays:
        a = np.asarray(a)
        if a.size:
            if a.min() < 0 or a.max() >= n:
                raise ValueError("id out of range")
            f(cnt, np.ascontiguousarray(a.reshape(len(a), -1)))
    return cnt


# --------------------------------------------------------------------------- _compact


@numba.njit(**JIT)
def _compact_blocks_kernel(conn, ctype, alive, NN, coarse_ext):  # pragma: no cover - compiled
    """Alive rows of a padded connectivity grouped by type, renumbered.

    conn : (n, W) int64; ctype : (n,) int8 type codes; alive : (n,) bool;
    NN : (n_types,) int64 nodes per type; coarse_ext : (N + 1,) int64 new
    number of every point. Returns (idx (a,) int64 the alive rows by type
    code, then by row; cnt (n_types,) int64 rows per type; data (sum over
    types of cnt * NN,) int64 ``coarse_ext[conn[row, :NN[type]]]`` of the
    rows of idx, row after row).
    """
    n = conn.shape[0]
    nt = len(NN)
    cnt = np.zeros(nt, np.int64)
    for i in range(n):
        if alive[i]:
            cnt[ctype[i]] += 1
    ro = np.zeros(nt, np.int64)  # first position of each type in idx
    do = np.zeros(nt, np.int64)  # ... and in data
    a = 0
    d = 0
    for t in range(nt):
        ro[t] = a
        do[t] = d
        a += cnt[t]
        d += cnt[t] * NN[t]
    idx = np.empty(a, np.int64)
    data = np.empty(d, np.int64)
    for i in range(n):
        if alive[i]:
            t = ctype[i]
            idx[ro[t]] = i
            ro[t] += 1
            k = NN[t]
            p = do[t]
            for j in range(k):
                data[p + j] = coarse_ext[conn[i, j]]
            do[t] = p + k
    return idx, cnt, data


def compact_blocks(conn, ctype, alive, NN, coarse_ext):
    """Per type code t with alive rows: (t, rows (n_t,) int64, renumbered nodes
    (n_t, NN[t]) int64), in type-code order; see ``_compact_blocks_kernel``."""
    idx, cnt, data = _compact_blocks_kernel(_c64(conn), np.ascontiguousarray(ctype, np.int8),
                                            np.ascontiguousarray(alive, np.bool_), _c64(NN), _c64(coarse_ext))
    out = []
    a = d = 0
    for t in range(len(NN)):
        c = int(cnt[t])
        if c:
            k = int(NN[t])
            out.append((t, idx[a : a + c], data[d : d + c * k].reshape(c, k)))
        a += c
        d += c * int(NN[t])
    return out
