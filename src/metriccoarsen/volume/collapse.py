"""Batched edge contraction with validity checks: the *mechanism* of coarsening.

:func:`collapse` takes candidate collapses (point ``remove[i]`` merges into
point ``keep[i]``, which stays where it is), optionally bundled into compound
groups (a chord or sheet of a boundary layer), and applies as many of them as
it legally can, in independent batches. Which edges to propose is the policy's
business (:mod:`metriccoarsen.volume.selection`); this module only decides whether a
collapse is legal and carries it out.

One call runs up to ``max_rounds`` rounds, each:

1. **Cheap per-candidate rejections** on the current connectivity: protected
   points, ``remove == keep`` or not an edge of a cell, a point removed twice
   in one group or removed and kept by one group, the boundary rule (a removed
   boundary point needs a boundary edge to a boundary point) and, with
   ``zone_rule``, the zone rule (every boundary zone of the removed point must
   contain the edge ``(remove, keep)``, i.e. have a facet with both points:
   corner points between two zones only move along the zones' junction, and in
   2D never; every cell zone around the removed point must contain a cell with
   the edge, so cell-zone interfaces stay put). A failing candidate rejects
   its whole group.
2. **Independent set of groups** (Luby rounds, deterministic): the *star* of a
   group is the set of cells containing one of its removed points. Groups are
   ranked by priority (highest first), ties broken by a splitmix64 hash of the
   group's first candidate index. A group wins when it has the highest rank on
   every cell of its star (``np.maximum.at`` over the star incidence) and no
   higher group keeps one of its removed points or removes one of its kept
   points; winners block their neighbours; repeat until every group is
   selected or blocked. So stars in one batch are disjoint and no chain
   ``u -> v, v -> w`` happens in one round.
3. **Apply**: ``remap = arange(N); remap[remove] = keep``; the cells of the
   stars get ``remap[conn]`` and the per-type transition table of
   :mod:`metriccoarsen.volume.transitions` gives their new type and node order, or
   VANISH, or ILLEGAL. Boundary facets touching a removed point are remapped
   with their own tables (keeping their zone); facets that become duplicates
   merge.
4. **Check** the changed cells, cheap first, geometry last: illegal
   transitions; duplicate cells (same sorted nodes); faces in more than two
   cells; boundary topology (a face of a changed cell that is a boundary face
   after the collapse must be the image of a boundary face before it, and the
   image of every old boundary face must still be a boundary face); every
   tagged facet touching a removed point must still be a face of exactly one
   cell; inverted cells (``geometry.inverted_mask``; planar 2D relative to the
   input orientation; surfaces: the new cell's normal against the old one's);
   low quality: scaled Jacobian below ``min(min_quality, old value)`` (an
   absolute floor, relaxed for cells that were already worse than it, so a
   collapse never makes a cell worse than both the floor and its old self).
   Cell-local failures belong to the one group owning the cell (stars are
   disjoint). A face or duplicate failure involving cells of two groups
   defers both groups to the next round. Failing groups are reverted and the
   applied groups next to them (whose neighbourhood just changed) re-checked,
   until the batch passes.
5. **Commit** the batch and go on with the still undecided groups on the
   updated connectivity.

Within one call a point that has absorbed another point is not removed
afterwards (its candidates end as CONFLICT; the caller may retry them in the
next call, mapped through ``fine_to_coarse``); a candidate whose removed or
kept point was removed by another accepted group also ends as CONFLICT.
Groups still undecided after ``max_rounds`` rounds end as CONFLICT.

Cost: each round is a fixed number of array passes over the stars of the
candidates and their one-ring (the touched part of the mesh), except the
independent set, whose iterations after the first only re-examine the
neighbours of the groups decided in the previous one (see
``_independent_groups``), and the face checks, which only build the rows that
can change the outcome of a group not yet failed. On large inputs the
point -> cell incidence, the star pairs and the live pairs, the independent
set, the changed cells, the transitions, the neighbourhood, the
duplicate-cell and face checks (2D: a pass for edges), the cell geometry and
the compaction are compiled passes of :mod:`metriccoarsen.volume._collapse_jit` (the
numpy formulations stay as the reference for small inputs and tests; both
give the same output). benchmarks/README.md, section "collapse", has the
figures; ``benchmarks/bench_collapse.py --record / --replay`` compares the
calls of one level before and after a change.

Compaction happens once per call: vanished cells and facets are dropped,
points renumbered with a cumulative sum, parent maps composed, point data
taken from the surviving (kept) points and cell data / zones from the parent
cells.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..model import cells as C
from ..model import geometry as G
from ..model import topology as T
from ..model.errors import ParameterError
from ..model.mesh import CellBlock, HybridMesh, pack_blocks
from .orthogonality import NONORTH_LIMIT, worst_face_angle
from .transitions import ILLEGAL, STANDARD, VANISH, transition_table

__all__ = ["collapse", "CollapseResult", "Reason"]


class Reason(enum.IntEnum):
    """Outcome of one candidate (stored as int8 in :attr:`CollapseResult.reason`)."""

    ACCEPTED = 0
    CONFLICT = 1  #: not in an independent set in this call (may be retried)
    PROTECTED = 2
    ILLEGAL_TRANSITION = 3
    INVERTED = 4
    LOW_QUALITY = 5
    DUPLICATE_CELL = 6
    NONMANIFOLD_FACE = 7
    BOUNDARY = 8
    NOT_AN_EDGE = 9
    BAD_GROUP = 10  #: a point removed twice, or removed and kept, within one group
    NON_ORTHOGONAL = 11  #: a new face more non-orthogonal than max(70 deg, the worst it replaces)


@dataclass(frozen=True, eq=False)
class CollapseResult:
    """Result of :func:`collapse`.

    mesh : HybridMesh after the accepted collapses, compacted.
    fine_to_coarse : (n_fine,) int64 index in ``mesh`` of the point each input point became.
    point_parent : (n_coarse,) int64 input index of each surviving point
        (``fine_to_coarse[point_parent] == arange(n_coarse)``).
    accepted : (m,) bool per candidate.
    reason : (m,) int8 :class:`Reason` code per candidate.
    cell_parent : tuple of (n_b,) int64, per output cell block, the global
        input cell index each output cell came from.
    facet_parent : tuple of (n_b,) int64, the same for the facet blocks.
    rounds : number of rounds run.
    """

    mesh: HybridMesh
    fine_to_coarse: np.ndarray
    point_parent: np.ndarray
    accepted: np.ndarray
    reason: np.ndarray
    cell_parent: tuple
    facet_parent: tuple
    rounds: int

    @property
    def n_accepted(self) -> int:
        return int(self.accepted.sum())


# --------------------------------------------------------------------------- helpers
def _compiled():
    """:mod:`._collapse_jit`, imported on first use: numba's import is paid
    only by the meshes that reach a compiled pass (the thresholds below)."""
    from . import _collapse_jit

    return _collapse_jit


_TYPES = C.TYPE_ORDER
_NN = np.array([C.NUM_NODES[t] for t in _TYPES], np.int64)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """Deterministic 64-bit hash of non-negative integers (splitmix64 finaliser)."""
    z = np.asarray(x, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


_HASH_K = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0xD6E8FEB86659FD93,
                    0xFF51AFD7ED558CCD, 0xC4CEB9FE1A85EC53, 0x27D4EB2F165667C5, 0x94D049BB133111EB], np.uint64)


def _rank_order(gpri: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Groups in ascending rank: ``np.lexsort((_splitmix64(first), gpri))``.

    gpri : (nG,) float64 finite priorities; first : (nG,) int64 distinct first
    candidate indices (splitmix64 is a bijection, so no two keys tie and the
    order is unique). When no two priorities are equal (the usual case: real
    priorities) one argsort of them is that order; otherwise the lexsort."""
    o = np.argsort(gpri)
    s = gpri[o]
    if len(s) < 2 or (s[1:] != s[:-1]).all():
        return o
    return np.lexsort((_splitmix64(first), gpri))


def _codes(a: np.ndarray) -> np.ndarray:
    """Distinct values of a small non-negative int array (type codes), sorted."""
    if len(a) == 0:
        return np.zeros(0, np.int64)
    return np.flatnonzero(np.bincount(np.asarray(a, np.int64)))


def _uniq_idx(a: np.ndarray, n: int) -> np.ndarray:
    """Sorted distinct values of an index array with values in [0, n) (mask, no sort)."""
    m = np.zeros(n, bool)
    m[a] = True
    return np.flatnonzero(m)


def _index_array(a: np.ndarray) -> np.ndarray:
    """An index array as int32 or int64 (C-contiguous; other types as int64):
    the compiled passes take both, so a CSR's int32 arrays need no copy."""
    if a.dtype in (np.int32, np.int64):
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(a, dtype=np.int64)


def _expand_rows(indptr: np.ndarray, rows: np.ndarray):
    """Positions of the CSR entries of ``rows``: (entry positions, row position of each)."""
    start = indptr[rows]
    cnt = indptr[rows + 1] - start
    tot = int(cnt.sum())
    if tot == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    which = np.repeat(np.arange(len(rows)), cnt)
    csum = np.cumsum(cnt) - cnt
    pos = np.arange(tot) - np.repeat(csum, cnt) + np.repeat(start, cnt)
    return pos, which


def _adjacency_table() -> np.ndarray:
    """(n_types, 8, 8) bool: local nodes a, b joined by an edge of the type."""
    adj = np.zeros((len(_TYPES), 8, 8), bool)
    for i, t in enumerate(_TYPES):
        e = C.EDGES[t]
        adj[i, e[:, 0], e[:, 1]] = True
        adj[i, e[:, 1], e[:, 0]] = True
    return adj


_ADJ = _adjacency_table()


def _faces_of(conn: np.ndarray, ctype: np.ndarray, dim: int):
    """Faces of a set of cells, sorted node lists, per face size.

    conn : (n, W) int64; ctype : (n,) type codes. Returns dict size ->
    ((F, size) sorted nodes, (F,) row in conn).
    """
    out: dict[int, tuple[list, list]] = {}
    for tc in _codes(ctype):
        t = _TYPES[int(tc)]
        rows = np.flatnonzero(ctype == tc)
        sub = np.take(conn, rows, axis=0)
        for f in C.FACES[t]:
            out.setdefault(len(f), ([], []))
            out[len(f)][0].append(sub[:, list(f)])
            out[len(f)][1].append(rows)
    res = {}
    for k, (a, r) in out.items():
        a = np.concatenate(a)
        if k == 2:
            a = np.stack([np.minimum(a[:, 0], a[:, 1]), np.maximum(a[:, 0], a[:, 1])], axis=1)
        else:
            a = np.sort(a, axis=1)
        res[k] = (a, np.concatenate(r))
    return res


def _dedup_sorted(s: np.ndarray):
    """Rows of sorted node lists with repeats dropped: dict size -> (rows, origin)."""
    if len(s) == 0:
        return {}
    k = s.shape[1]
    new = np.ones(s.shape, bool)
    new[:, 1:] = s[:, 1:] != s[:, :-1]
    nd = np.ones(len(s), np.int64)
    for j in range(1, k):
        nd += new[:, j]
    out = {}
    for d in _codes(nd):
        rows = np.flatnonzero(nd == d)
        if d == k:  # nothing merged: the rows as they are
            out[int(d)] = (np.take(s, rows, axis=0), rows)
        else:
            out[int(d)] = (s[rows][new[rows]].reshape(len(rows), int(d)), rows)
    return out


#: from this many rows (pairs, cells) on, the passes over rows run compiled
#: (:mod:`metriccoarsen.volume._collapse_jit`): :func:`_ids` of rows without a
#: packed 63-bit key (a hash table; below it the numpy hash-and-sort path), the
#: independent set, the live pairs, the star cells, the point -> cell incidence
#: and the 2D boundary edges; small meshes need no numba import
_KERNEL_MIN_ROWS = 1 << 16


#: from this many changed and neighbouring cells on, the duplicate-cell and
#: face checks of :func:`_check` run as compiled passes
#: (``_collapse_jit.dup_check`` / ``face_check``; below it :func:`_dup_check_np`
#: and :func:`_face_check_np`); so do the neighbourhoods (:func:`_region`,
#: :func:`_rest`, from this many old cells) and the star pairs
#: (:func:`_star_pairs`, from this many candidates)
_CHECK_KERNEL_MIN_CELLS = 4096


#: from this many cells of one type on, :func:`_apply_table` runs the
#: compiled pass ``_collapse_jit.apply_table`` (the same rows, nodes and kinds)
_TABLE_KERNEL_MIN_ROWS = 4096


#: from this many cells of one type on, :func:`_inverted_and_sj` of 3D and
#: planar 2D cells runs a compiled per-cell kernel (bit for bit the same values)
_GEOM_KERNEL_MIN_CELLS = 4096


def _ids(parts: list[np.ndarray]):
    """Common integer ids of the rows of several (n_i, k) sorted node arrays.

    Returns (list of (n_i,) int64 ids, number of distinct rows). When the packed
    row key and the row index fit together in 63 bits, one ``np.sort`` of
    ``key << b | index`` (:func:`_ids_packed`: no argsort, unlike ``np.unique``);
    otherwise, from ``_KERNEL_MIN_ROWS`` rows on, a compiled hash table, below
    it a hash of the row packed with the index and an exact check of each run
    (:func:`_ids_hashed`). The ids are dense; their numbering is unspecified
    (callers only compare and count them).
    """
    lens = [len(p) for p in parts]
    allr = np.concatenate(parts) if parts else np.zeros((0, 1), np.int64)
    n = len(allr)
    if n == 0:
        return [np.zeros(0, np.int64) for _ in parts], 0
    k = allr.shape[1]
    hi = int(allr.max()) + 1
    kbits = int(np.ceil(k * np.log2(max(hi, 2))))
    ibits = max(int(n - 1).bit_length(), 1)
    if kbits + ibits <= 63:
        inv, nu = _ids_packed(allr, hi, ibits)
    elif n >= _KERNEL_MIN_ROWS:
        # no packed key: one pass of a compiled hash table (exact; the ids
        # number the rows by first occurrence, which no caller depends on:
        # they only compare and count ids)
        inv, nu = _compiled().row_ids(allr)
    elif k > 2:
        inv, nu = _ids_hashed(allr, ibits)
    else:
        _, inv, _ = T.unique_rows(allr)
        nu = int(inv.max()) + 1
    out, o = [], 0
    for m in lens:
        out.append(inv[o : o + m])
        o += m
    return out, nu


def _sorted_runs(packed: np.ndarray, ibits: int):
    """Sort ``key << ibits | index`` (n,) int64 in place and number its runs of
    equal keys: (pos, new, gid, inv, nu), the index of each sorted entry, (n,)
    bool first of its run, (n,) int64 run of each sorted entry, (n,) int64 run
    of each index, and the number of runs."""
    n = len(packed)
    packed.sort()
    pos = packed & ((1 << ibits) - 1)
    skey = packed >> ibits
    new = np.empty(n, bool)
    new[0] = True
    np.not_equal(skey[1:], skey[:-1], out=new[1:])
    gid = np.cumsum(new) - 1
    inv = np.empty(n, np.int64)
    inv[pos] = gid
    return pos, new, gid, inv, int(gid[-1]) + 1


def _ids_packed(allr: np.ndarray, hi: int, ibits: int):
    """Ids of the rows of ``allr`` (n, k) with entries in [0, hi) whose packed
    key ``sum allr[:, j] * hi**(k-1-j)`` and row index fit in 63 bits: (inv, nu)."""
    key = allr[:, 0].copy()
    for j in range(1, allr.shape[1]):
        key *= hi
        key += allr[:, j]
    packed = (key << ibits) | np.arange(len(allr), dtype=np.int64)
    _, _, _, inv, nu = _sorted_runs(packed, ibits)
    return inv, nu


def _ids_hashed(allr: np.ndarray, ibits: int):
    """Ids of the rows of ``allr`` (n, k), k > 2: a hash of the (sorted) row,
    packed with the index, and an exact check of every run of equal hashes,
    ``unique_rows`` only on the colliding runs (a linear combination with odd
    64-bit constants, then one splitmix finaliser; collisions cost time, never
    exactness). Returns (inv, nu)."""
    n, k = allr.shape
    h = allr[:, 0].astype(np.uint64) * _HASH_K[0]
    for j in range(1, k):
        h += allr[:, j].astype(np.uint64) * _HASH_K[j]
    h = _splitmix64(h)
    hb = 63 - ibits
    hk = (h >> np.uint64(64 - hb)).astype(np.int64)
    packed = (hk << ibits) | np.arange(n, dtype=np.int64)
    pos, new, gid, inv, nu = _sorted_runs(packed, ibits)
    # every row that is not the first of its run must equal the row before it
    # (one gather of whole rows in sorted order, then sequential compares)
    srt = np.take(allr, pos, axis=0)
    diff = np.zeros(n - 1, bool)
    for j in range(k):
        diff |= srt[1:, j] != srt[:-1, j]
    d = np.flatnonzero(diff & ~new[1:]) + 1  # repeated hash, other row
    if len(d):
        # a few runs of equal (truncated) hashes hold different rows (about
        # n^2 / 2^(64 - ibits) of them): resolve only those rows exactly, then
        # renumber the ids densely
        bad_run = np.zeros(nu, bool)
        bad_run[gid[d]] = True
        rows = pos[bad_run[gid]]
        _, sub, cnt = T.unique_rows(allr[rows])
        inv[rows] = nu + sub
        used = np.zeros(nu + len(cnt), bool)
        used[inv] = True
        inv = (np.cumsum(used) - 1)[inv]
        nu = int(used.sum())
    return inv, nu


def _as_index(a, name: str, n: int) -> np.ndarray:
    """``a`` as a 1-D int64 array of point indices in [0, n), or ParameterError."""
    a = np.asarray(a)
    if a.ndim != 1:
        raise ParameterError(f"{name} must be a 1-D array of point indices, got shape {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ParameterError(f"{name} must hold integers, got dtype {a.dtype}")
    a = a.astype(np.int64)
    bad = (a < 0) | (a >= n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"{name}[{i}] = {int(a[i])} is not a point index in [0, {n})")
    return a


def _validate(mesh, remove, keep, group, priority, protect, min_quality, orientation, max_rounds):
    n = mesh.n_points
    remove = _as_index(remove, "remove", n)
    keep = _as_index(keep, "keep", n)
    m = len(remove)
    if len(keep) != m:
        raise ParameterError(f"keep has {len(keep)} entries, remove has {m}")
    if group is None:
        gid = np.arange(m, dtype=np.int64)
    else:
        g = np.asarray(group)
        if g.shape != (m,):
            raise ParameterError(f"group must have shape ({m},), got {g.shape}")
        _, gid = np.unique(g.astype(np.int64), return_inverse=True)
        gid = gid.ravel().astype(np.int64)
    if priority is None:
        pri = np.zeros(m)
    else:
        pri = np.asarray(priority, dtype=np.float64)
        if pri.shape != (m,):
            raise ParameterError(f"priority must have shape ({m},), got {pri.shape}")
        if not np.isfinite(pri).all():
            i = int(np.flatnonzero(~np.isfinite(pri))[0])
            raise ParameterError(f"priority[{i}] = {pri[i]} is not finite")
    if protect is None:
        prot = np.zeros(n, bool)
    else:
        prot = np.asarray(protect, dtype=bool)
        if prot.shape != (n,):
            raise ParameterError(f"protect must have shape ({n},) (one flag per point), got {prot.shape}")
    mq = float(min_quality)
    if not np.isfinite(mq) or mq < 0 or mq > 1:
        raise ParameterError(f"min_quality must be in [0, 1], got {min_quality}")
    if int(max_rounds) < 1:
        raise ParameterError(f"max_rounds must be >= 1, got {max_rounds}")
    if orientation is None:
        orient = G.mesh_orientation(mesh)
    else:
        orient = float(orientation)
        if orient not in (1.0, -1.0):
            raise ParameterError(f"orientation must be +1 or -1, got {orientation}")
    return remove, keep, gid, pri, prot, mq, orient



# --------------------------------------------------------------------------- the engine
class _State:
    """Mutable working copy of the connectivity (input point ids throughout).

    conn : (n_cells, W) int64 padded with the sentinel N; ctype : (n_cells,) int8;
    alive : (n_cells,) bool; the same for facets (f*). cur : (N + 1,) current
    representative of every input point; removed / absorbed : (N + 1,) bool.
    """

    def __init__(self, mesh: HybridMesh):
        N = mesh.n_points
        self.N = N
        self.conn, self.ctype, self.czone = pack_blocks(mesh.cells, mesh.cell_zone, N)
        self.alive = np.ones(len(self.conn), bool)
        self.fconn, self.ftype, self.fzone = pack_blocks(mesh.facets, mesh.facet_zone, N)
        self.falive = np.ones(len(self.fconn), bool)
        self.cur = np.arange(N + 1, dtype=np.int64)
        self.removed = np.zeros(N + 1, bool)
        self.absorbed = np.zeros(N + 1, bool)
        self.removed_ids = np.zeros(0, np.int64)


def _apply_table(conn, ctype, rows_idx, remap, kind_out, nk_out):
    """Remap cells ``rows_idx`` of (conn, ctype) in place through the transition tables.

    kind_out : (len(rows_idx),) int8 filled with STANDARD / VANISH / ILLEGAL.
    """
    sub_t = ctype[rows_idx]
    for tc in _codes(sub_t):
        t = _TYPES[int(tc)]
        k = C.NUM_NODES[t]
        loc = np.flatnonzero(sub_t == tc)
        tab = transition_table(t)
        if len(loc) >= _TABLE_KERNEL_MIN_ROWS and conn.dtype == np.int64 and ctype.dtype == np.int8:
            # one compiled pass: remap, partition code, binary search, new nodes
            _compiled().apply_table(conn, ctype, rows_idx, remap, tab, _NN, k, kind_out, loc, nk_out)
            continue
        ci = rows_idx[loc]
        r = remap[np.take(conn, ci, axis=0)[:, :k]]
        row = tab.lookup(r)
        kd = tab.kind[row]
        kind_out[loc] = kd
        st = kd == STANDARD
        if not st.any():
            continue
        nt = tab.new_type[row]
        for t2 in _codes(nt[st]):
            sel = st & (nt == t2)
            k2 = int(_NN[int(t2)])
            order = tab.order[row[sel], :k2]
            new = np.take_along_axis(r[sel], order, axis=1)
            cc = ci[sel]
            conn[cc, :k2] = new
            conn[cc, k2:] = nk_out
            ctype[cc] = t2



def _local_ids(a: np.ndarray, n: int):
    """Compact ids of the values of an index array with values in [0, n):
    (sorted distinct values (d,), (len(a),) position of each entry among them)."""
    mark = np.zeros(n, bool)
    mark[a] = True
    lut = np.cumsum(mark) - 1
    return np.flatnonzero(mark), lut[a]


def _csr_order(keys: np.ndarray, n: int):
    """Rows of a key array as CSR: (ptr (n + 1,), order) with
    ``order[ptr[k]:ptr[k + 1]]`` the positions of the entries equal to k (in no
    particular order within a row)."""
    order = np.argsort(keys)
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=ptr[1:])
    return ptr, order


def _independent_groups(nG, grank, pq, pc, cg, n_cells):
    """Luby rounds over the groups of one collapse round (module docstring, step 2).

    nG : number of groups; grank : (nG,) int64 distinct ranks (higher wins);
    pq, pc : (P,) candidate (position in the live list) and global cell of
    each (candidate, star cell) pair; cg : (Q,) group of each live candidate;
    n_cells : number of cells. Returns (nG,) bool, the selected groups.

    Two groups are neighbours when their stars share a cell (a cell containing
    a removed point of each). That also covers one group keeping or removing
    another's removed point: the kept point lies on a star cell of its own
    candidate (the pair is an edge of a live cell) and a live candidate's
    removed point has absorbed nothing, so that cell is in its star too. An
    iteration selects the undecided groups with no undecided neighbour of
    higher rank and blocks their undecided neighbours, at most 64 iterations.
    Only the first iteration looks at every group: afterwards a group can only
    start winning when a higher neighbour was just blocked, so each iteration
    re-examines the lower neighbours of the groups blocked in the previous one
    (the work is about linear in the pairs however many iterations it takes).
    From ``_KERNEL_MIN_ROWS`` pairs on, the same set comes from one sequential
    pass in rank order (``_collapse_jit.greedy_groups``: a group's iteration
    follows from its higher-ranked neighbours').
    """
    if len(pq) >= _KERNEL_MIN_ROWS:
        return _compiled().greedy_groups(nG, grank, pq, pc, cg, n_cells, 64)
    ag, Cg = _local_ids(cg, nG)
    nA = len(ag)
    rk = grank[ag]
    Pg = Cg[pq]
    cl, Pc = _local_ids(pc, n_cells)  # star cells, local ids
    # iteration 1: every live group, through the pairs
    cellmax = np.full(len(cl), -1, np.int64)
    rp = rk[Pg]
    np.maximum.at(cellmax, Pc, rp)
    lose = np.zeros(nA, bool)
    lose[Pg[cellmax[Pc] != rp]] = True
    W = np.flatnonzero(~lose)
    # neighbour lists through shared star cells: group -> its cells (pairs in
    # group order) and cell -> the groups on it (pairs in cell order)
    if len(Pg) < 2 or (Pg[1:] >= Pg[:-1]).all():
        g_cells = Pc
    else:
        g_cells = Pc[np.argsort(Pg)]
    g_ptr = np.zeros(nA + 1, np.int64)
    np.cumsum(np.bincount(Pg, minlength=nA), out=g_ptr[1:])
    c_ptr, c_order = _csr_order(Pc, len(cl))
    c_groups = Pg[c_order]

    def neighbours(X):
        """(source group, neighbour group) tuples of the groups X (local ids),
        with repeats (one per shared cell and candidate)."""
        pos, w1 = _expand_rows(g_ptr, X)
        pos2, w2 = _expand_rows(c_ptr, g_cells[pos])
        return X[w1[w2]], c_groups[pos2]

    U = np.ones(nA, bool)
    sel = np.zeros(nA, bool)
    for it in range(64):
        if not len(W):
            break
        sel[W] = True
        U[W] = False
        _, h = neighbours(W)
        B = _uniq_idx(h[U[h]], nA)
        U[B] = False
        if it == 63 or not U.any():
            break
        s_, h = neighbours(B)
        X = _uniq_idx(h[U[h] & (rk[h] < rk[s_])], nA)
        s_, h = neighbours(X)
        lose = np.zeros(nA, bool)
        lose[s_[U[h] & (rk[h] > rk[s_])]] = True
        W = X[~lose[X]]
    out = np.zeros(nG, bool)
    out[ag[sel]] = True
    return out


def collapse(
    mesh: HybridMesh,
    remove,
    keep,
    *,
    group=None,
    priority=None,
    protect=None,
    min_quality: float = 0.05,
    orientation: float | None = None,
    max_rounds: int = 8,
    check_boundary: bool = True,
    zone_rule: bool = True,
    orthogonality: bool = True,
) -> CollapseResult:
    """Apply candidate edge collapses ``remove[i] -> keep[i]`` in legal independent batches.

    Parameters
    ----------
    mesh : HybridMesh (not modified).
    remove, keep : (m,) int64 point indices; ``remove[i]`` merges into ``keep[i]``
        (which stays in place). The pair must be an edge of a cell.
    group : (m,) int64, optional, compound-collapse ids: all candidates of one
        group are applied, checked and accepted or rejected together (default:
        every candidate alone).
    priority : (m,) float64, optional; higher goes first when groups conflict
        (a group's priority is the maximum of its candidates'); ties are broken
        by a deterministic hash of the group's first candidate index.
    protect : (N,) bool, optional, points that must not be removed.
    min_quality : float in [0, 1]; a changed cell is rejected when its scaled
        Jacobian falls below ``min(min_quality, its old scaled Jacobian)``.
    orientation : +1 / -1, orientation of a planar 2D mesh (default: the
        sign of its total area, ``geometry.mesh_orientation``).
    max_rounds : int >= 1, independent batches applied in this call.
    check_boundary : bool; False skips the per-point boundary rule (a removed
        boundary point must move along a boundary edge) and the zone rule; the
        face-level boundary-topology checks always run.
    zone_rule : bool; the zone rule described in the module docstring.
    orthogonality : bool; the finite-volume face check
        (:mod:`metriccoarsen.volume.orthogonality`): a face of a new cell may
        not be more non-orthogonal than ``max(70 deg, the worst face of the
        cells it replaces)``. Volume meshes only.

    Returns
    -------
    CollapseResult

    Raises
    ------
    ParameterError for arrays of the wrong shape, indices out of range or bad options.
    """
    remove, keep, gid, pri, prot, mq, orient = _validate(
        mesh, remove, keep, group, priority, protect, min_quality, orientation, max_rounds
    )
    run = _start(mesh, remove, keep, gid, pri, mq, orient)
    run.orthogonality = bool(orthogonality) and not run.surface
    _reject_static(run, prot)
    run.rules = _BoundaryRules(mesh, run.st)
    rounds = 0
    for rnd in range(int(max_rounds)):
        undecided = np.flatnonzero(run.dec.reason < 0)
        if not len(undecided):
            break
        rounds = rnd + 1
        ci = _drop_conflicts(run, undecided)
        if len(ci) == 0:
            break
        pc, which = _reject_cheap(run, ci, check_boundary, zone_rule)
        live = _live_candidates(run, ci, pc, which)
        if live is None:
            continue
        cand, cg, pc_l, pq, pg = live
        selected = _independent_groups(run.nG, run.grank, pq, pc_l, cg, len(run.st.alive))
        if not selected.any():
            continue
        sel = _apply_checked(run, selected, cand, cg, pc_l, pg)
        if sel.any():
            _commit(run, sel, cand, cg)
    return _result(mesh, run, rounds)


class _Decisions:
    """Per-candidate reasons and per-group verdicts of one call (-1: undecided).

    gid : (m,) int64 group of each candidate; reason : (m,) int16;
    gfinal : (nG,) int16, the final reason of each group.
    """

    def __init__(self, gid: np.ndarray, nG: int):
        self.gid = gid
        self.reason = np.full(len(gid), -1, np.int16)
        self.gfinal = np.full(nG, -1, np.int16)

    def reject(self, idx: np.ndarray, r: int) -> None:
        """Candidates idx (sorted distinct; the undecided ones) get reason r; their groups fail."""
        cm = idx[self.reason[idx] < 0]
        self.reason[cm] = r
        g = np.unique(self.gid[cm])
        g = g[self.gfinal[g] < 0]
        self.gfinal[g] = r

    def reject_where(self, cmask: np.ndarray, r: int) -> None:
        """Candidates in cmask (m,) bool (the undecided ones) get reason r; their groups fail."""
        self.reject(np.flatnonzero(cmask), r)

    def open_among(self, idx: np.ndarray) -> np.ndarray:
        """(q,) bool: the candidates idx are undecided and their groups have not failed."""
        return (self.reason[idx] < 0) & (self.gfinal[self.gid[idx]] < 0)

    def fail_groups(self, final_fail: np.ndarray) -> None:
        """Groups with a reason in final_fail (nG,) (-1 none) get it, with their undecided candidates."""
        ff = np.flatnonzero(final_fail >= 0)
        for r_ in _codes(final_fail[ff]):
            g = ff[final_fail[ff] == r_]
            gm = np.zeros(len(self.gfinal), bool)
            gm[g] = True
            cm = gm[self.gid] & (self.reason < 0)
            self.reason[cm] = r_
            self.gfinal[g] = r_

    def accept(self, csel: np.ndarray, sel: np.ndarray) -> None:
        """The candidates csel and the groups sel (nG,) bool are accepted."""
        self.reason[csel] = Reason.ACCEPTED
        self.gfinal[sel] = Reason.ACCEPTED

    def final_reasons(self) -> np.ndarray:
        """(m,) int8 reasons at the end of the call: an undecided candidate takes
        its group's reason, or else CONFLICT."""
        reason = self.reason
        und = reason < 0
        g_r = self.gfinal[self.gid]
        reason[und & (g_r >= 0)] = g_r[und & (g_r >= 0)]
        reason[reason < 0] = Reason.CONFLICT
        return reason.astype(np.int8)


class _BoundaryRules:
    """What the per-candidate boundary and zone rules read (module docstring, step 1).

    bpt : (N + 1,) bool boundary points; bedge : sorted keys ``lo * (N + 1) +
    hi`` of the boundary edges, in current point ids (:meth:`follow` after a
    commit); zcz, zcp : sorted zone ids and their positions in ``mesh.zones``
    (nz of them); z_indptr, z_indices : the point -> boundary zone CSR
    (``topology.point_zones``), has_zone : (N + 1,) bool a point has one;
    cz_pos : (n_cells,) zone position of every cell, nzc : cell zones.
    """

    def __init__(self, mesh: HybridMesh, st: _State):
        N = st.N
        self.N = N
        bfaces = _boundary_faces(mesh, st, mesh.dim)
        self.bpt = np.zeros(N + 1, bool)
        for f in bfaces.values():
            self.bpt[f.ravel()] = True
        bl = []
        for f in bfaces.values():
            if len(f):
                bl.append(np.sort(np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2), axis=1))
        self.bedge = np.unique(np.concatenate(bl) @ np.array([N + 1, 1])) if bl else np.zeros(0, np.int64)
        zpos = {z.id: j for j, z in enumerate(mesh.zones)}
        self.nz = len(mesh.zones)
        Z = T.point_zones(mesh)
        self.zcz = np.array(sorted(zpos), np.int64)
        self.zcp = np.array([zpos[i] for i in sorted(zpos)], np.int64)
        self.cz_pos = self.zone_pos(st.czone) if len(st.czone) else st.czone
        self.nzc = int(self.cz_pos.max()) + 1 if len(self.cz_pos) else 1
        self.z_indptr = Z.indptr.astype(np.int64)
        self.z_indices = Z.indices
        self.has_zone = np.zeros(N + 1, bool)
        self.has_zone[:N] = self.z_indptr[1:] > self.z_indptr[:-1]

    def zone_pos(self, ids: np.ndarray) -> np.ndarray:
        """Positions in ``mesh.zones`` of the zone ids ``ids``."""
        if len(self.zcz) == 1 and len(ids) and (ids == self.zcz[0]).all():  # one zone: no search
            return np.full(len(ids), self.zcp[0], np.int64)
        return self.zcp[np.searchsorted(self.zcz, ids)]

    def follow(self, st: _State) -> None:
        """The boundary edges in the current point ids after a commit."""
        if len(self.bedge):
            N = self.N
            a_, b_ = st.cur[self.bedge // (N + 1)], st.cur[self.bedge % (N + 1)]
            ok_ = a_ != b_
            self.bedge = np.unique(np.minimum(a_, b_)[ok_] * (N + 1) + np.maximum(a_, b_)[ok_])


@dataclass(eq=False)
class _Run:
    """The state one call carries from stage to stage.

    The call's inputs (mesh, points, remove, keep, gid, grank, mq, orient and
    the shape of the mesh), the working connectivity ``st`` with its input
    point -> cell CSR (indptr, indices), the decisions ``dec``, the boundary
    rules and ``remap`` (N + 1,) int64, the identity outside an applied batch.
    """

    mesh: HybridMesh
    points: np.ndarray
    remove: np.ndarray
    keep: np.ndarray
    gid: np.ndarray
    nG: int
    grank: np.ndarray
    mq: float
    orient: float
    N: int
    dim: int
    surface: bool
    st: _State
    indptr: np.ndarray
    indices: np.ndarray
    dec: _Decisions
    remap: np.ndarray
    rules: _BoundaryRules | None = None
    orthogonality: bool = False


def _start(mesh, remove, keep, gid, pri, mq, orient) -> _Run:
    """The working state of a call: connectivity, incidence, group ranks."""
    m = len(remove)
    N = mesh.n_points
    st = _State(mesh)
    indptr, indices = _point_cells(mesh, st)
    nG = int(gid.max()) + 1 if m else 0
    return _Run(mesh=mesh, points=mesh.points, remove=remove, keep=keep, gid=gid, nG=nG,
                grank=_group_ranks(gid, pri, nG), mq=mq, orient=orient, N=N, dim=mesh.dim,
                surface=mesh.dim == 2 and mesh.gdim == 3, st=st, indptr=indptr, indices=indices,
                dec=_Decisions(gid, nG), remap=np.arange(N + 1, dtype=np.int64))


def _group_ranks(gid: np.ndarray, pri: np.ndarray, nG: int) -> np.ndarray:
    """(nG,) int64 distinct ranks (higher goes first): the group's priority
    (its candidates' maximum), then a hash of its first candidate index."""
    m = len(gid)
    first = np.full(nG, m, np.int64)
    np.minimum.at(first, gid, np.arange(m))
    gpri = np.full(nG, -np.inf)
    np.maximum.at(gpri, gid, pri)
    order = _rank_order(gpri, first)
    grank = np.empty(nG, np.int64)
    grank[order] = np.arange(nG)
    return grank


def _reject_static(run: _Run, prot: np.ndarray) -> None:
    """Rejections that do not depend on the connectivity: ``remove == keep``,
    protected points, bad groups."""
    remove, keep, dec = run.remove, run.keep, run.dec
    dec.reject_where(remove == keep, Reason.NOT_AN_EDGE)
    dec.reject_where(prot[remove], Reason.PROTECTED)
    if run.nG < len(remove):
        dec.reject_where(_bad_group_mask(run.gid, remove, keep, run.N), Reason.BAD_GROUP)


def _bad_group_mask(gid, remove, keep, N) -> np.ndarray:
    """(m,) bool candidates of a point removed twice in one group, or removed
    and kept by one group (with one candidate per group that is remove ==
    keep, which has its reason already: the caller skips that case)."""
    m = len(remove)
    kr = gid * (N + 1) + remove
    kk = gid * (N + 1) + keep
    srt = np.argsort(kr, kind="stable")
    dup = np.zeros(m, bool)
    d = kr[srt][1:] == kr[srt][:-1]
    dup[srt[1:][d]] = True
    dup[srt[:-1][d]] = True
    # np.isin(kr, kk) by one sort and a binary search
    skk = np.sort(kk)
    p_ = np.minimum(np.searchsorted(skk, kr), m - 1)
    dup |= skk[p_] == kr
    return dup


def _drop_conflicts(run: _Run, und_i: np.ndarray) -> np.ndarray:
    """The undecided candidates ``und_i`` of a round whose points were removed
    (or whose removed point absorbed another) get CONFLICT; returns the
    remaining candidates of groups not failed (sorted)."""
    st, dec = run.st, run.dec
    ru, rk = run.remove[und_i], run.keep[und_i]
    dec.reject(und_i[st.removed[ru] | st.removed[rk] | st.absorbed[ru]], Reason.CONFLICT)
    return und_i[dec.open_among(und_i)]


def _reject_cheap(run: _Run, ci: np.ndarray, check_boundary: bool, zone_rule: bool):
    """Per-candidate rejections of a round on the current connectivity: not an
    edge, the boundary rule and the zone rules. Returns the (candidate, star
    cell) pairs (pc, which) of the candidates ``ci``."""
    rules, st = run.rules, run.st
    u, v = run.remove[ci], run.keep[ci]
    # the per-pair edge flags are read by the cell-zone rule only
    cell_zones = check_boundary and zone_rule and rules.nzc > 1
    pc, which, edge, has_edge = _star_pairs(run.indptr, run.indices, st, u, v, cell_zones)
    run.dec.reject(ci[~has_edge], Reason.NOT_AN_EDGE)
    if check_boundary:
        bad = _boundary_rule(rules, u, v)
        if zone_rule and rules.nz and st.falive.any():
            bad |= _facet_zone_rule(rules, st, u, v)
        if cell_zones:
            bad |= _cell_zone_rule(rules, pc, which, edge, len(ci))
        run.dec.reject(ci[bad], Reason.BOUNDARY)
    return pc, which


def _boundary_rule(rules: _BoundaryRules, u, v) -> np.ndarray:
    """(q,) bool: a removed boundary point u does not move along a boundary edge (u, v)."""
    N = rules.N
    bad = np.zeros(len(u), bool)
    onb = rules.bpt[u]
    if onb.any():
        bedge = rules.bedge
        key = np.minimum(u, v) * (N + 1) + np.maximum(u, v)
        p = np.searchsorted(bedge, key)
        inb = (p < len(bedge)) & (bedge[np.minimum(p, len(bedge) - 1)] == key) if len(bedge) else np.zeros(len(u), bool)
        bad |= onb & ~(rules.bpt[v] & inb)
    return bad


def _facet_zone_rule(rules: _BoundaryRules, st: _State, u, v) -> np.ndarray:
    """(q,) bool: a boundary zone of the removed point u has no alive facet with
    the edge (u, v)."""
    N, nz = rules.N, rules.nz
    bad = np.zeros(len(u), bool)
    # (the rows of the candidates with boundary zones only: the same entries)
    hz = np.flatnonzero(rules.has_zone[u])
    zp_pos, zw = _expand_rows(rules.z_indptr, u[hz])
    zw = hz[zw]
    if not len(zp_pos):
        return bad
    # facet edges with their zone: key (edge, zone position), only of the
    # alive facets containing a removed point with boundary zones (the only
    # ones that can hold its edges)
    inU = np.zeros(N + 1, bool)
    inU[u[zw]] = True
    fa = np.flatnonzero(st.falive)
    fa = fa[_any_in(inU, st.fconn[fa])]
    fk = [np.zeros(0, np.int64)]
    for tc in _codes(st.ftype[fa]):
        k = int(_NN[int(tc)])
        rows = fa[st.ftype[fa] == tc]
        f = st.fconn[rows, :k]
        zp = rules.zone_pos(st.fzone[rows])
        e = np.stack([f, np.roll(f, -1, axis=1)], axis=2)
        lo, hi = e.min(axis=2), e.max(axis=2)
        fk.append(((lo * (N + 1) + hi) * nz + zp[:, None]).ravel())
    fkeys = np.unique(np.concatenate(fk))
    zj = rules.z_indices[zp_pos].astype(np.int64)
    uu, vv = u[zw], v[zw]
    key = (np.minimum(uu, vv) * (N + 1) + np.maximum(uu, vv)) * nz + zj
    hit = np.zeros(len(key), bool)
    if len(fkeys):
        p = np.searchsorted(fkeys, key)
        hit = (p < len(fkeys)) & (fkeys[np.minimum(p, len(fkeys) - 1)] == key)
    bad |= np.bincount(zw[~hit], minlength=len(u)) > 0
    return bad


def _cell_zone_rule(rules: _BoundaryRules, pc, which, edge, q: int) -> np.ndarray:
    """(q,) bool: a cell zone around the removed point has no cell with the edge
    (u, v) (only points on a cell-zone interface can fail)."""
    nzc = rules.nzc
    czp = rules.cz_pos[pc]
    zmin = np.full(q, nzc, np.int64)
    zmax = np.full(q, -1, np.int64)
    np.minimum.at(zmin, which, czp)
    np.maximum.at(zmax, which, czp)
    multi = zmin != zmax  # only points on a cell-zone interface
    pm_ = multi[which]
    w_, z_, e_ = which[pm_], czp[pm_], edge[pm_]
    k_all = np.unique(w_ * nzc + z_)
    k_edge = np.unique(w_[e_] * nzc + z_[e_])
    return np.bincount(k_all // nzc, minlength=q) != np.bincount(k_edge // nzc, minlength=q)


def _live_candidates(run: _Run, ci, pc, which):
    """The candidates of ``ci`` still open after the cheap rejections (groups with
    a failing member are out) and their pairs: (cand, cg, pc_l, pq, pg), their
    group, and the cell, candidate position in cand and group of each of
    their (candidate, star cell) pairs; None when there is none."""
    gci = run.gid[ci]
    live_c = run.dec.open_among(ci)
    cand = ci[live_c]
    if len(cand) == 0:
        return None
    pc_l, pq, pg = _live_pairs(pc, which, live_c, gci)
    return cand, run.gid[cand], pc_l, pq, pg


def _apply_checked(run: _Run, selected, cand, cg, pc_l, pg) -> np.ndarray:
    """Apply the groups ``selected`` (nG,) bool, check them, revert the failing
    ones and re-check the applied groups next to them, until the batch
    passes (at most 8 checks; then the whole batch is deferred). Failing
    groups get their reasons. Returns (nG,) bool the groups left applied."""
    st = run.st
    sel = selected.copy()
    rec = _apply(st, sel, run.gid, run.remove, run.keep, cand, cg, pc_l, pg, run.remap)
    sub = sel.copy()
    for _attempt in range(8):
        final_fail, defer = _check(run, rec, sub)
        bad = (final_fail >= 0) | defer
        if not bad.any():
            break
        run.dec.fail_groups(final_fail)
        bad_rows = bad[rec.Aown]
        R_bad = _region(st, rec.old_conn[bad_rows], run.indptr, run.indices)
        _undo(st, rec, bad, run.remap)
        sel &= ~bad
        # only groups next to a reverted one can see a different neighbourhood
        sub = np.zeros(run.nG, bool)
        ow = rec.cown[R_bad]
        sub[ow[ow >= 0]] = True
        sub &= sel
        if not sub.any():
            break
    else:
        _undo(st, rec, sel.copy(), run.remap)  # gave up for this round: everything deferred
        sel[:] = False
    run.remap[rec.us] = rec.us  # identity again for the next round
    return sel


def _commit(run: _Run, sel, cand, cg) -> None:
    """Make the applied groups ``sel`` (nG,) bool final: points removed and
    absorbed, candidates accepted, facets merged, boundary edges renamed."""
    st = run.st
    csel = cand[sel[cg]]
    us, vs = run.remove[csel], run.keep[csel]
    st.removed[us] = True
    st.cur[us] = vs
    st.absorbed[vs] = True
    st.removed_ids = np.concatenate([st.removed_ids, us])
    run.dec.accept(csel, sel)
    _merge_duplicate_facets(st)
    run.rules.follow(st)


def _result(mesh: HybridMesh, run: _Run, rounds: int) -> CollapseResult:
    """The compacted mesh and the per-candidate outcome of a call."""
    reason = run.dec.final_reasons()
    out_mesh, f2c, parent, cpar, fpar = _compact(mesh, run.st)
    return CollapseResult(
        mesh=out_mesh,
        fine_to_coarse=f2c,
        point_parent=parent,
        accepted=reason == Reason.ACCEPTED,
        reason=reason,
        cell_parent=cpar,
        facet_parent=fpar,
        rounds=rounds,
    )


def _point_cells(mesh, st):
    """(indptr (N + 1,), indices) int32 or int64 of the input's point -> cell
    CSR (``topology.point_cells``): the cached matrix when the mesh has one,
    else from ``_KERNEL_MIN_ROWS`` cells on one compiled counting sort of the
    packed connectivity (``_collapse_jit.point_cell_csr``: the same arrays
    without a sort; not stored in the mesh's cache)."""
    if "point_cells" not in mesh.cache and len(st.conn) >= _KERNEL_MIN_ROWS and st.conn.dtype == np.int64:
        return _compiled().point_cell_csr(st.conn, st.ctype, _NN, st.N)
    A = T.point_cells(mesh)
    return _index_array(A.indptr), _index_array(A.indices)  # int32 or int64, no copy


def _star_pairs(indptr, indices, st, u, v, need_edge=True):
    """(candidate, star cell) pairs of a round: (pc, which, edge, has_edge),
    the alive cells around each removed point u (CSR order), the candidate of
    each, whether (u, v) is an edge of the cell and (q,) whether it is an
    edge of one of them. From ``_CHECK_KERNEL_MIN_CELLS`` candidates on, one
    compiled pass (``_collapse_jit.star_pairs``), where ``need_edge`` False
    leaves edge empty (only has_edge is read then)."""
    if len(u) >= _CHECK_KERNEL_MIN_CELLS:
        return _compiled().star_pairs(indptr, indices, st.alive, st.conn, st.ctype, _ADJ, u, v, need_edge)
    pc, which, edge = _star_pairs_np(indptr, indices, st, u, v)
    return pc, which, edge, np.bincount(which[edge], minlength=len(u)) > 0


def _star_pairs_np(indptr, indices, st, u, v):
    """(pc, which, edge) of :func:`_star_pairs` in numpy."""
    pos, which = _expand_rows(indptr, u)
    pc = indices[pos].astype(np.int64)
    okc = st.alive[pc]
    pc, which = pc[okc], which[okc]
    cc = np.take(st.conn, pc, axis=0)
    pu = (cc == u[which, None]).argmax(axis=1)
    hasv = cc == v[which, None]
    pv = hasv.argmax(axis=1)
    edge = hasv.any(axis=1) & _ADJ[st.ctype[pc], pu, pv]
    return pc, which, edge


def _live_pairs(pc, which, live_c, gci):
    """The (candidate, star cell) pairs of the live candidates: (pc_l, pq,
    pg), their cells, the position of their candidate among the live ones
    and its group. pc, which : (P,) pairs of the round; live_c : (q,) bool;
    gci : (q,) int64 group of each candidate. From ``_KERNEL_MIN_ROWS`` pairs
    on, one compiled pass (``_collapse_jit.live_pairs``)."""
    if len(pc) >= _KERNEL_MIN_ROWS:
        return _compiled().live_pairs(pc, which, live_c, gci)
    keepc = live_c[which]
    which_l = which[keepc]
    return pc[keepc], (np.cumsum(live_c) - 1)[which_l], gci[which_l]


def _boundary_faces(mesh, st, dim):
    """dict size -> (F, size) boundary faces (in exactly one cell): the cached
    topology.face_index when present, in 2D the cached topology.edge_index
    (faces are the cell edges; rows as sorted pairs, which is all the caller
    needs: the boundary points and edges), else one packed sort per face size."""
    if "face_index" in mesh.cache:
        return T.boundary_faces(mesh)
    if dim == 2 and "edge_index" in mesh.cache:
        ei = T.edge_index(mesh)
        if len(st.conn) >= _KERNEL_MIN_ROWS:
            cnt = _compiled().id_counts(ei.cell_edges, len(ei.edges))  # the bincount, no concatenation
            return {2: np.take(ei.edges, np.flatnonzero(cnt == 1), axis=0)}
        ce = np.concatenate([c.ravel() for c in ei.cell_edges])
        cnt = np.bincount(ce, minlength=len(ei.edges))
        return {2: ei.edges[cnt == 1]}
    fs = _faces_of(st.conn, st.ctype, dim)
    raw: dict[int, list] = {}
    for tc in _codes(st.ctype):  # the same order as _faces_of, node order kept
        rows = np.flatnonzero(st.ctype == tc)
        for f in C.FACES[_TYPES[int(tc)]]:
            raw.setdefault(len(f), []).append(st.conn[rows][:, list(f)])
    out = {}
    for k, (a, _) in fs.items():
        (ids,), nu = _ids([a])
        cnt = np.bincount(ids, minlength=nu)
        out[k] = np.concatenate(raw[k])[cnt[ids] == 1]
    return out


def _merge_duplicate_facets(st: _State):
    """Drop alive facets whose sorted nodes repeat an earlier alive facet."""
    fa = np.flatnonzero(st.falive)
    if len(fa) < 2:
        return
    for tc in _codes(st.ftype[fa]):
        rows = fa[st.ftype[fa] == tc]
        k = int(_NN[int(tc)])
        s = np.sort(st.fconn[rows, :k], axis=1)
        _, inv, cnt = T.unique_rows(s)
        if (cnt > 1).any():
            firstrow = np.full(len(cnt), len(rows), np.int64)
            np.minimum.at(firstrow, inv, np.arange(len(rows)))
            dupl = firstrow[inv] != np.arange(len(rows))
            st.falive[rows[dupl]] = False


@dataclass(eq=False)
class _Batch:
    """Record of an applied batch (:func:`_apply`), what checking and undoing it read.

    us, ug : (u,) int64 removed points and their groups; cown : (n_cells,)
    int64 owner group of every cell of a star, -1 elsewhere (reverted cells
    go back to -1); Acells : (a,) int64 the changed cells (sorted), Aown their
    owners, old_conn (a, W) / old_type (a,) their rows before, kind (a,) int8
    their transition kinds; fa : (f,) int64 the facets touching a removed
    point, fold_conn / fold_type their rows before, fkind their kinds, fown
    their owner groups.
    """

    us: np.ndarray
    ug: np.ndarray
    cown: np.ndarray
    Acells: np.ndarray
    Aown: np.ndarray
    old_conn: np.ndarray
    old_type: np.ndarray
    kind: np.ndarray
    fa: np.ndarray
    fold_conn: np.ndarray
    fold_type: np.ndarray
    fkind: np.ndarray
    fown: np.ndarray


def _apply(st, sel, gid, remove, keep, cand, cg, pc_l, pg, remap):
    """Apply the groups ``sel`` (nG,) bool to ``st``; returns the record needed
    to check and to undo them (a :class:`_Batch`; remap is left set for the
    removed points)."""
    N = st.N
    csel = cand[sel[cg]]
    us, vs = remove[csel], keep[csel]
    remap[us] = vs
    owner_pt = np.full(N + 1, -1, np.int64)
    owner_pt[us] = gid[csel]
    # affected cells and their owner group
    cown, Acells, Aown, old_conn, old_type = _star_cells(sel, pg, pc_l, st)
    kind = np.empty(len(Acells), np.int8)
    _apply_table(st.conn, st.ctype, Acells, remap, kind, N)
    st.alive[Acells[kind == VANISH]] = False
    # facets touching a removed point
    rm = np.zeros(N + 1, bool)
    rm[us] = True
    fa = np.flatnonzero(st.falive & rm[st.fconn].any(axis=1))
    fold_conn = st.fconn[fa].copy()
    fold_type = st.ftype[fa].copy()
    fkind = np.empty(len(fa), np.int8)
    if len(fa):
        _apply_table(st.fconn, st.ftype, fa, remap, fkind, N)
        st.falive[fa[fkind == VANISH]] = False
    fown = owner_pt[fold_conn].max(axis=1) if len(fa) else np.zeros(0, np.int64)
    return _Batch(us=us, ug=gid[csel], cown=cown, Acells=Acells, Aown=Aown, old_conn=old_conn,
                  old_type=old_type, kind=kind, fa=fa, fold_conn=fold_conn, fold_type=fold_type,
                  fkind=fkind, fown=fown)


def _star_cells(sel, pg, pc_l, st):
    """The cells changed by the groups ``sel`` (nG,) bool, from the live
    pairs (pg, pc_l): (cown (n_cells,) owner group or -1, Acells sorted,
    Aown, old_conn, old_type copies). From ``_KERNEL_MIN_ROWS`` pairs on, one
    compiled pass (``_collapse_jit.star_cells``)."""
    nc = len(st.alive)
    if len(pg) >= _KERNEL_MIN_ROWS and st.conn.dtype == np.int64 and st.ctype.dtype == np.int8:
        return _compiled().star_cells(sel, pg, pc_l, nc, st.conn, st.ctype)
    pm = sel[pg]
    cown = np.full(nc, -1, np.int64)
    cown[pc_l[pm]] = pg[pm]  # stars of different selected groups are disjoint
    Acells = np.flatnonzero(cown >= 0)
    return cown, Acells, cown[Acells], np.take(st.conn, Acells, axis=0), st.ctype[Acells].copy()


def _undo(st, rec, groups, remap):
    """Revert the groups ``groups`` (nG,) bool of an applied record.

    The record keeps their rows (no copy of the record): a reverted group is
    out of the batch for good, and every later reader of the record picks
    the rows of groups still in it (``_check`` through ``sub``, a later
    ``_undo`` through ``groups``, both subsets of the batch)."""
    a = groups[rec.Aown]
    c = rec.Acells[a]
    st.conn[c] = rec.old_conn[a]
    st.ctype[c] = rec.old_type[a]
    st.alive[c] = True
    rec.cown[c] = -1
    f = groups[rec.fown] if len(rec.fa) else np.zeros(0, bool)
    if f.any():
        st.fconn[rec.fa[f]] = rec.fold_conn[f]
        st.ftype[rec.fa[f]] = rec.fold_type[f]
        st.falive[rec.fa[f]] = True
    u = rec.us[groups[rec.ug]]
    remap[u] = u


def _region(st, old_conn, indptr, indices):
    """Current cells containing a point of the given old cells (sorted global ids)."""
    N = st.N
    if len(old_conn) >= _CHECK_KERNEL_MIN_CELLS:
        return _compiled().region(old_conn, N, indptr, indices, st.cur, st.removed_ids, len(st.alive))
    P = _uniq_idx(old_conn.ravel(), N + 1)
    P = P[P < N]
    inP = np.zeros(N + 1, bool)
    inP[P] = True
    extra = st.removed_ids[inP[st.cur[st.removed_ids]]] if len(st.removed_ids) else st.removed_ids
    qpos, _ = _expand_rows(indptr, np.concatenate([P, extra]))
    return _uniq_idx(indices[qpos], len(st.alive))


def _rest(st, old_conn, Acells, indptr, indices):
    """The alive cells of the neighbourhood (:func:`_region` of ``old_conn``)
    other than the changed cells ``Acells``: sorted (r,) int64. From
    ``_CHECK_KERNEL_MIN_CELLS`` old cells on, one compiled pass
    (``_collapse_jit.region`` with the exclusions)."""
    if len(old_conn) >= _CHECK_KERNEL_MIN_CELLS:
        return _compiled().region(old_conn, st.N, indptr, indices, st.cur, st.removed_ids, len(st.alive),
                      exclude=Acells, alive=st.alive)
    R = _region(st, old_conn, indptr, indices)
    inA = np.zeros(len(st.alive), bool)
    inA[Acells] = True
    return R[~inA[R] & st.alive[R]]



def _all_in(mask: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(n,) bool: every entry of the row of ``a`` (n, k) is set in ``mask``
    (column by column: faster than ``mask[a].all(axis=1)`` for small k)."""
    if a.shape[1] == 0:
        return np.ones(len(a), bool)
    r = mask[a[:, 0]]
    for j in range(1, a.shape[1]):
        r &= mask[a[:, j]]
    return r


def _any_in(mask: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(n,) bool: some entry of the row of ``a`` (n, k) is set in ``mask``."""
    if a.shape[1] == 0:
        return np.zeros(len(a), bool)
    r = mask[a[:, 0]]
    for j in range(1, a.shape[1]):
        r |= mask[a[:, j]]
    return r


def _count_in(mask: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(n,) int64: entries of the row of ``a`` (n, k) set in ``mask``."""
    r = np.zeros(len(a), np.int64)
    for j in range(a.shape[1]):
        r += mask[a[:, j]]
    return r


class _Verdicts:
    """Outcome of one check of a batch: final (nG,) int16 reason of each group
    (-1 none) and defer (nG,) bool, groups put off to the next round."""

    def __init__(self, nG: int):
        self.final = np.full(nG, -1, np.int16)
        self.defer = np.zeros(nG, bool)

    def fail(self, groups: np.ndarray, r: int) -> None:
        """The groups ``groups`` (owner ids, -1 for none) without a reason get r."""
        g = np.unique(groups)
        g = g[(g >= 0) & (self.final[g] < 0)]
        self.final[g] = r

    def fail_ids(self, bad_ids: np.ndarray, id_lists, r: int) -> None:
        """Attribute bad face/cell ids: one group involved -> final, several -> defer.

        bad_ids : (b,) int64 distinct ids; id_lists : list of ((n_i,) ids,
        (n_i,) owner group or -1), the entries that involve a group in an id."""
        if not len(bad_ids):
            return
        nu = int(max(int(x[0].max()) if len(x[0]) else 0 for x in id_lists) + 1)
        nu = max(nu, int(bad_ids.max()) + 1)
        gmin = np.full(nu, np.iinfo(np.int64).max)
        gmax = np.full(nu, -1, np.int64)
        for ids, own in id_lists:
            ok = own >= 0
            np.minimum.at(gmin, ids[ok], own[ok])
            np.maximum.at(gmax, ids[ok], own[ok])
        bmin, bmax = gmin[bad_ids], gmax[bad_ids]
        has = bmax >= 0
        single = has & (bmin == bmax)
        self.fail(bmin[single], r)
        multi = has & (bmin != bmax)
        if multi.any():
            bm = np.zeros(nu, bool)
            bm[bad_ids[multi]] = True
            for ids, own in id_lists:
                hit = bm[ids] & (own >= 0)
                self.defer[own[hit]] = True


@dataclass(eq=False)
class _Checked:
    """The rows of a :class:`_Batch` that one check reads (those of the groups
    checked): Acells, Aown, old_conn, old_type, kind of the changed cells,
    newA_ok (a,) bool the new cell is alive and legal, and fa, fkind, fown of
    the touched facets."""

    Acells: np.ndarray
    Aown: np.ndarray
    old_conn: np.ndarray
    old_type: np.ndarray
    kind: np.ndarray
    newA_ok: np.ndarray
    fa: np.ndarray
    fkind: np.ndarray
    fown: np.ndarray

    @classmethod
    def of(cls, rec: _Batch, sub: np.ndarray) -> "_Checked":
        a = sub[rec.Aown]
        # (the whole record, the first check of a round: no copies)
        pick = (lambda x: x) if a.all() else (lambda x: x[a])  # noqa: E731
        kind = pick(rec.kind)
        f = sub[rec.fown] if len(rec.fa) else np.zeros(0, bool)
        return cls(Acells=pick(rec.Acells), Aown=pick(rec.Aown), old_conn=pick(rec.old_conn),
                   old_type=pick(rec.old_type), kind=kind, newA_ok=(kind != VANISH) & (kind != ILLEGAL),
                   fa=rec.fa[f], fkind=rec.fkind[f], fown=rec.fown[f])


def _check(run: _Run, rec: _Batch, sub: np.ndarray):
    """Check the applied groups ``sub`` (nG,) bool of ``rec`` against the current
    state (module docstring, step 4), cheap first: illegal transitions, then
    duplicate cells and faces in the neighbourhood, then the geometry of the
    cells of the groups still passing.

    Returns (final_fail (nG,) int16 reason or -1, defer (nG,) bool).
    """
    ch = _Checked.of(rec, sub)
    vd = _Verdicts(len(sub))
    # 1. illegal transitions
    vd.fail(ch.Aown[ch.kind == ILLEGAL], Reason.ILLEGAL_TRANSITION)
    if len(ch.fa):
        vd.fail(ch.fown[ch.fkind == ILLEGAL], Reason.BOUNDARY)
    # 2., 3. the neighbourhood: duplicate cells, faces
    _check_topology(run, rec, ch, vd)
    # 4. geometry, on the cells of groups that passed so far
    _check_geometry(run, ch, vd)
    # 5. finite-volume non-orthogonality of their faces
    if run.orthogonality:
        _check_orthogonality(run, ch, vd)
    return vd.final, vd.defer


def _open_points(run: _Run, ch: _Checked, final: np.ndarray):
    """(open_ (a,) bool the owner of each changed cell has no reason yet,
    inP (N + 1,) bool the points P that the topology checks look at).

    What the checks can still change is the outcome of the groups not failed
    yet (step 1 settled the others: a later reason or deferral of a failed
    group changes nothing). A cell, face or facet matters only if it is one
    of theirs or equals one of theirs, so it has all its nodes among P = the
    old nodes of their changed cells (which include their kept points) and
    the nodes of their touched facets. Every list of the checks keeps
    exactly its rows inside P: the counts and owners of every id that can
    affect an open group are unchanged, the rest is never built."""
    N = run.N
    open_ = final[ch.Aown] < 0
    inP = np.zeros(N + 1, bool)
    inP[(ch.old_conn if open_.all() else ch.old_conn[open_]).ravel()] = True
    if len(ch.fa):
        inP[run.st.fconn[ch.fa[final[ch.fown] < 0]].ravel()] = True
    inP[N] = True  # the padding sentinel
    return open_, inP


def _check_topology(run: _Run, rec: _Batch, ch: _Checked, vd: _Verdicts) -> None:
    """Steps 3a / 3b of :func:`_check`: duplicate cells (before the face
    checks: cheaper, more specific) and faces, among the changed cells and
    the neighbourhood R (the current cells containing a point of the old
    stars). From ``_CHECK_KERNEL_MIN_CELLS`` cells on, two compiled passes
    (``_collapse_jit.dup_check`` / ``face_check``: rows identified through a
    table chained by their first node, every face size at once, the same
    reasons and deferrals); below it :func:`_dup_check_np` and
    :func:`_face_check_np`."""
    st, N, dim, remap = run.st, run.N, run.dim, run.remap
    rest = _rest(st, ch.old_conn, ch.Acells, run.indptr, run.indices)
    Aown_new = ch.Aown[ch.newA_ok]
    conn_new = np.take(st.conn, ch.Acells[ch.newA_ok], axis=0)
    conn_rest = np.take(st.conn, rest, axis=0)
    open_, inP = _open_points(run, ch, vd.final)
    moved_pt = np.zeros(N + 1, bool)  # points moved by the applied groups
    us_ = rec.us
    moved_pt[us_[remap[us_] != us_]] = True
    if len(ch.Acells) + len(rest) >= _CHECK_KERNEL_MIN_CELLS:
        jit = _compiled()
        jit.dup_check(N, conn_new, Aown_new, conn_rest, inP, vd.final, vd.defer, Reason.DUPLICATE_CELL)
        if len(ch.fa):
            alive_f = st.falive[ch.fa] & (ch.fkind != ILLEGAL)
            frows = ch.fa[alive_f]
            fc, ft, fo_ = st.fconn[frows], st.ftype[frows], ch.fown[alive_f]
        else:
            fc = np.zeros((0, st.fconn.shape[1]), np.int64)
            ft = fo_ = np.zeros(0, np.int64)
        newrow = np.full(len(ch.Acells), -1, np.int64)
        newrow[ch.newA_ok] = np.arange(len(conn_new))
        jit.face_check(N, dim, ch.old_conn, ch.old_type, ch.Aown, open_, newrow, conn_new,
                       st.ctype[ch.Acells[ch.newA_ok]], Aown_new, conn_rest, st.ctype[rest], fc, ft, fo_,
                       inP, moved_pt, remap, vd.final, vd.defer, Reason.NONMANIFOLD_FACE, Reason.BOUNDARY)
        return
    isn = np.ones(N + 1, bool)
    isn[N] = False
    nn_rest = _count_in(isn, conn_rest)
    n_in = _count_in(inP, conn_rest) - (conn_rest.shape[1] - nn_rest)  # padding is in P
    _dup_check_np(N, inP, isn, conn_new, Aown_new, conn_rest, nn_rest, n_in, vd)
    near = n_in >= dim  # rest cells that can have a face inside P
    _face_check_np(st, ch, remap, dim, inP, moved_pt, open_, conn_new, Aown_new,
                   conn_rest[near], rest[near], vd)


def _dup_check_np(N, inP, isn, conn_new, Aown_new, conn_rest, nn_rest, n_in, vd: _Verdicts) -> None:
    """Step 3a of :func:`_check` (duplicate cells) in numpy, the reference
    formulation of ``_collapse_jit.dup_check`` (small inputs): a new cell
    inside P whose sorted nodes occur more than once among the new and the
    rest cells inside P. isn : (N + 1,) bool, not the sentinel; nn_rest, n_in
    : (b,) int64 nodes of each rest cell and those in P."""
    nn_new = _count_in(isn, conn_new)
    new_in = _all_in(inP, conn_new)
    for k in _codes(nn_new[new_in]):
        a = np.flatnonzero((nn_new == k) & new_in)
        b = np.flatnonzero((nn_rest == k) & (n_in == k))
        sa = np.sort(conn_new[a, :k], axis=1)
        sb = np.sort(conn_rest[b, :k], axis=1)
        (ia_, ib_), nu = _ids([sa, sb])
        cnt = np.bincount(np.r_[ia_, ib_], minlength=nu)
        bad = np.unique(ia_[cnt[ia_] > 1])
        vd.fail_ids(bad, [(ia_, Aown_new[a])], Reason.DUPLICATE_CELL)


def _inside(inP: np.ndarray, faces: dict) -> dict:
    """The faces of a :func:`_faces_of` dict with every node in P."""
    out = {}
    for k, (a_, r_) in faces.items():
        keep_ = _all_in(inP, a_)
        out[k] = (a_[keep_], r_[keep_])
    return out


def _face_check_np(st, ch: _Checked, remap, dim, inP, moved_pt, open_, conn_new, Aown_new, conn_near, rest_near,
                   vd: _Verdicts) -> None:
    """Step 3b of :func:`_check` (faces) in numpy, the reference formulation of
    ``_collapse_jit.face_check`` (small inputs). conn_near, rest_near : the
    rest cells with at least dim nodes in P and their cell ids."""
    fo = _inside(inP, _faces_of(ch.old_conn, ch.old_type, dim))
    fr = _inside(inP, _faces_of(conn_near, st.ctype[rest_near], dim))
    mv, fn, own_nm = _new_faces_np(st, ch, remap, dim, inP, open_, conn_new, Aown_new)
    fm, fixed = _remapped_faces_np(fo, moved_pt, remap, dim)
    ffac = _touched_facets_np(st, ch, inP)
    _face_verdicts_np(ch, fo, fr, fn, fm, fixed, ffac, mv, own_nm, vd)


def _new_faces_np(st, ch: _Checked, remap, dim, inP, open_, conn_new, Aown_new):
    """The faces of the new cells that do more than move: (mv (a,) bool the
    changed cells that only move, their faces dict, (a_n,) owners of the
    new cells that are built).

    Cells of open groups that only move (same type, new nodes = the remapped
    old nodes in the same order) have exactly their remapped old faces as new
    faces, and an old face without a removed point is its own image: those
    rows are not built and identified again, they take the id of the old face
    or of its image (all their faces are inside P). Only the other new cells
    get their faces built."""
    newA_ok = ch.newA_ok
    new_cells = ch.Acells[newA_ok]
    mvn = open_[newA_ok] & (st.ctype[new_cells] == ch.old_type[newA_ok])
    if mvn.any():
        mvn[mvn] = (conn_new[mvn] == remap[ch.old_conn[newA_ok][mvn]]).all(axis=1)
    mv = np.zeros(len(ch.Acells), bool)
    mv[newA_ok] = mvn
    nm = ~mvn
    fn = _inside(inP, _faces_of(conn_new[nm], st.ctype[new_cells[nm]], dim))
    return mv, fn, Aown_new[nm]


def _remapped_faces_np(fo: dict, moved_pt, remap, dim):
    """Images of the old faces that contain a moved point (they may shrink: a
    quad face with a merged edge is a triangle): (fm, fixed), per image size a
    list of pieces (sorted rows, origin size, rows of fo[origin]), and per
    old face size (F_k,) bool the faces without a moved point."""
    fm: dict[int, list] = {}
    fixed: dict[int, np.ndarray] = {}
    for k, (s, r) in fo.items():
        fx = ~_any_in(moved_pt, s)
        fixed[k] = fx
        moved_rows = np.flatnonzero(~fx)
        sc = s[moved_rows]
        if k == 2:  # edges (2D): a merged edge becomes a point and is no face
            lo, hi = np.minimum(remap[sc[:, 0]], remap[sc[:, 1]]), np.maximum(remap[sc[:, 0]], remap[sc[:, 1]])
            ne = np.flatnonzero(lo != hi)
            dd = {2: (np.stack([lo[ne], hi[ne]], axis=1), ne)}
        else:
            dd = _dedup_sorted(np.sort(remap[sc], axis=1))
        for k2, (s2, rows) in dd.items():
            if k2 >= dim:
                fm.setdefault(k2, []).append((s2, k, moved_rows[rows]))
    return fm, fixed


def _touched_facets_np(st, ch: _Checked, inP) -> dict:
    """The touched facets after the remap (alive, legal, inside P): dict size
    -> (sorted rows, owner groups)."""
    ffac: dict[int, tuple] = {}
    fa = ch.fa
    if len(fa):
        alive_f = st.falive[fa] & (ch.fkind != ILLEGAL)
        for tc in _codes(st.ftype[fa[alive_f]]):
            k = int(_NN[int(tc)])
            rows = np.flatnonzero(alive_f & (st.ftype[fa] == tc))
            sf_ = np.sort(st.fconn[fa[rows], :k], axis=1)
            keep_ = _all_in(inP, sf_)
            ffac[k] = (sf_[keep_], ch.fown[rows[keep_]])
    return ffac


def _empty_rows(k: int):
    return np.zeros((0, k), np.int64), np.zeros(0, np.int64)


def _face_verdicts_np(ch: _Checked, fo, fr, fn, fm, fixed, ffac, mv, own_nm, vd: _Verdicts) -> None:
    """Counts and reasons of the face rows of :func:`_face_check_np`, per face
    size in descending order (remapped faces only shrink, so their origin is
    known first): non-manifold (a new face in more than two cells), then
    boundary topology (a new boundary face that is no image of an old one, an
    image of an old boundary face that is no boundary face, a tagged facet
    that is not a face of exactly one cell)."""
    Aown = ch.Aown
    sizes = set(fo) | set(fr) | set(fn) | set(fm) | set(ffac)
    old_is_bnd: dict[int, np.ndarray] = {}  # per old face size: (F_k,) was a boundary face
    for k in sorted(sizes, reverse=True):
        so, ro = fo.get(k, _empty_rows(k))
        sr, _ = fr.get(k, _empty_rows(k))
        sn, rn = fn.get(k, _empty_rows(k))
        pieces = fm.get(k, [])
        sm = np.concatenate([p_[0] for p_ in pieces]) if pieces else np.zeros((0, k), np.int64)
        sf, of_ = ffac.get(k, _empty_rows(k))
        (io, ir, inn, im, iff), nu = _ids([so, sr, sn, sm, sf])
        cnt_old = np.bincount(np.r_[io, ir], minlength=nu)
        old_is_bnd[k] = cnt_old[io] == 1
        own_o = Aown[ro]
        # images of the old faces of size k: their own id, or the id of their
        # same-size image; the new faces of the moving cells are these images
        ids_m, is_b, m_own = [], [], []
        off = 0
        img = io.copy()
        for s2, k0, rows in pieces:
            seg = im[off : off + len(rows)]
            off += len(rows)
            if k0 == k:
                img[rows] = seg
            ids_m.append(seg)
            is_b.append(old_is_bnd[k0][rows])
            m_own.append(Aown[fo[k0][1][rows]])
        if k in fo:
            fx = fixed[k]
            ids_m.append(io[fx])
            is_b.append(old_is_bnd[k][fx])
            m_own.append(own_o[fx])
            mrow = np.flatnonzero(mv[ro])
            inn = np.concatenate([inn, img[mrow]])
            own_n = np.concatenate([own_nm[rn], own_o[mrow]])
        else:
            own_n = own_nm[rn]
        im = np.concatenate(ids_m) if ids_m else np.zeros(0, np.int64)
        is_b = np.concatenate(is_b) if is_b else np.zeros(0, bool)
        m_own = np.concatenate(m_own) if m_own else np.zeros(0, np.int64)
        cnt_new = np.bincount(np.r_[inn, ir], minlength=nu)
        bi = im[is_b]
        inB = np.zeros(nu, bool)
        inB[bi] = True
        lists = [(io, own_o), (inn, own_n), (bi, m_own[is_b]), (iff, of_)]
        # non-manifold: a new face in more than two cells
        bad = np.unique(inn[cnt_new[inn] > 2])
        vd.fail_ids(bad, lists, Reason.NONMANIFOLD_FACE)
        # boundary topology: new boundary faces must be images of old boundary faces ...
        bad = np.unique(inn[(cnt_new[inn] == 1) & ~inB[inn]])
        vd.fail_ids(bad, lists, Reason.BOUNDARY)
        # ... and images of old boundary faces must stay boundary faces
        bad = np.unique(bi[cnt_new[bi] != 1])
        vd.fail_ids(bad, lists, Reason.BOUNDARY)
        # tagged facets: a face of exactly one cell
        bad = np.unique(iff[cnt_new[iff] != 1])
        vd.fail_ids(bad, lists, Reason.BOUNDARY)


def _check_geometry(run: _Run, ch: _Checked, vd: _Verdicts) -> None:
    """Step 4 of :func:`_check`: inverted and low-quality cells among the new
    cells of the groups that passed so far (each cell belongs to one group)."""
    chk = np.flatnonzero(ch.newA_ok & (vd.final[ch.Aown] < 0) & ~vd.defer[ch.Aown])
    ca = ch.Acells[chk]
    if not len(ca):
        return
    ot = ch.old_type[chk]  # the old cells: old_conn[chk], read where needed only
    ntype = run.st.ctype[ca]
    inv = np.zeros(len(ca), bool)
    low = np.zeros(len(ca), bool)
    sgn = run.orient if run.mesh.gdim == 2 else 1.0
    for tc in _codes(ntype):
        loc = np.flatnonzero(ntype == tc)
        inv[loc], low[loc] = _geometry_of_type(run, _TYPES[int(tc)], ca[loc], ch.old_conn, chk[loc], ot[loc], sgn)
    vd.fail(ch.Aown[chk][inv], Reason.INVERTED)
    vd.fail(ch.Aown[chk][low & ~inv], Reason.LOW_QUALITY)


def _check_orthogonality(run: _Run, ch: _Checked, vd: _Verdicts) -> None:
    """Step 5 of :func:`_check`: finite-volume non-orthogonality, the angle
    between an interior face's normal and the line joining the centroids of
    its two cells. A group fails when a face of one of its new cells makes an
    angle above ``max(NONORTH_LIMIT, the largest angle of the faces of its old
    cells)``; the neighbours are the live cells sharing a point with them
    (unchanged by the batch, so the same before and after)."""
    open_g = (vd.final < 0) & ~vd.defer
    rows = np.flatnonzero(open_g[ch.Aown])
    if not len(rows):
        return
    st = run.st
    alive_new = rows[ch.newA_ok[rows]]
    rest = _rest(st, ch.old_conn[rows], ch.Acells[rows], run.indptr, run.indices)
    nr = len(rest)
    # after: the new cells of the groups, and the neighbours
    conn_a = np.concatenate([st.conn[ch.Acells[alive_new]], st.conn[rest]])
    type_a = np.concatenate([st.ctype[ch.Acells[alive_new]], st.ctype[rest]])
    own_a = np.concatenate([ch.Aown[alive_new], np.full(nr, -1, np.int64)])
    # before: their old cells, and the same neighbours
    conn_b = np.concatenate([ch.old_conn[rows], st.conn[rest]])
    type_b = np.concatenate([ch.old_type[rows], st.ctype[rest]])
    own_b = np.concatenate([ch.Aown[rows], np.full(nr, -1, np.int64)])
    nG = len(vd.final)
    worst_a = worst_face_angle(run.points, conn_a, type_a, own_a, nG)
    over = open_g & (worst_a > NONORTH_LIMIT)
    if not over.any():
        return
    # the old faces matter only for the groups over the limit
    own_b = np.where(over[np.maximum(own_b, 0)] | (own_b < 0), own_b, -1)
    worst_b = worst_face_angle(run.points, conn_b, type_b, own_b, nG)
    bad = over & (worst_a > worst_b + 1e-9)
    vd.fail(np.flatnonzero(bad), Reason.NON_ORTHOGONAL)


def _geometry_of_type(run: _Run, t: str, cells, old_conn, old_rows, ot, sgn: float):
    """(inverted (n,) bool, low quality (n,) bool) of the changed cells
    ``cells`` (n,), all of type t; their old cells are ``old_conn[old_rows]``
    of types ``ot`` (n,) codes. Low quality: the scaled Jacobian (times sgn)
    is below ``min(mq, the old cell's)``; on surfaces a cell is also inverted
    when its normal turns against the old cell's."""
    points, orient, mq, surface = run.points, run.orient, run.mq, run.surface
    k = C.NUM_NODES[t]
    if surface:
        conn = run.st.conn[cells, :k]
        inv, sj = _inverted_and_sj(points, t, conn, orient)
    else:  # the rows of st.conn, gathered only by the numpy path
        inv, sj = _inverted_and_sj_rows(points, t, run.st.conn, cells, orient)
    sj = sj * sgn
    low = np.zeros(len(cells), bool)
    if surface:
        nrm_new = _mean_normal(points, conn)
    # the old cell's value only matters where the new one is below the floor
    need = (sj < mq) | surface
    for to in _codes(ot[need]):
        t0 = _TYPES[int(to)]
        k0 = C.NUM_NODES[t0]
        j = np.flatnonzero(need & (ot == to))
        c0 = old_conn[old_rows[j], :k0]
        sj0 = G.scaled_jacobian(points, t0, c0) * sgn
        low[j] = sj[j] < np.minimum(mq, sj0)
        if surface:
            n0 = _mean_normal(points, c0)
            inv[j] |= (nrm_new[j] * n0).sum(axis=1) <= 0
    return inv, low


def _inverted_and_sj(points, cell_type, conn, orient):
    """(inverted (n,) bool, scaled Jacobian (n,)) with one corner-determinant pass;
    the same definitions as geometry.inverted_mask / geometry.scaled_jacobian.

    points : (N, g) float64; conn : (n, k) int64 cells of ``cell_type``;
    orient : +1 / -1. 3D cells and planar 2D cells: :func:`_inverted_and_sj_3d`
    / :func:`_inverted_and_sj_2d`, from ``_GEOM_KERNEL_MIN_CELLS`` cells on
    their compiled passes; surface cells: :func:`_inverted_and_sj_surface`."""
    if len(conn) >= _GEOM_KERNEL_MIN_CELLS:
        out = _inverted_and_sj_compiled(points, cell_type, conn, orient)
        if out is not None:
            return out
    if C.CELL_DIM[cell_type] == 3 and points.shape[1] == 3:
        return _inverted_and_sj_3d(points, cell_type, conn, orient)
    if C.CELL_DIM[cell_type] == 2 and points.shape[1] == 2:
        return _inverted_and_sj_2d(points, cell_type, conn, orient)
    return _inverted_and_sj_surface(points, cell_type, conn, orient)


def _inverted_and_sj_rows(points, cell_type, conn, rows, orient):
    """:func:`_inverted_and_sj` of the cells ``conn[rows, :k]`` (conn padded,
    k the type's nodes); the compiled passes read the rows in place."""
    if len(rows) >= _GEOM_KERNEL_MIN_CELLS and conn.dtype == np.int64 and conn.flags.c_contiguous:
        out = _inverted_and_sj_compiled(points, cell_type, conn, orient, rows=rows)
        if out is not None:
            return out
    return _inverted_and_sj(points, cell_type, conn[rows, :C.NUM_NODES[cell_type]], orient)


def _inverted_and_sj_compiled(points, cell_type, conn, orient, rows=None):
    """The compiled pass of :func:`_inverted_and_sj` for 3D and planar 2D cells
    (``_collapse_jit.inverted_and_sj_3d`` / ``inverted_and_sj_2d``: bit for bit
    the same values); with ``rows`` the cells ``conn[rows, :k]``, read in
    place. None for other cells (surfaces)."""
    if C.CELL_DIM[cell_type] == 3 and points.shape[1] == 3:
        faces = () if cell_type == "tetra" else C.FACES[cell_type]
        k = None if rows is None else C.NUM_NODES[cell_type]
        return _compiled().inverted_and_sj_3d(points, conn, C.CORNERS[cell_type], faces, orient, rows=rows, k=k)
    if C.CELL_DIM[cell_type] == 2 and points.shape[1] == 2:
        return _compiled().inverted_and_sj_2d(points, conn, C.CORNERS[cell_type], cell_type == "triangle", orient,
                                              rows=rows)
    return None


def _inverted_and_sj_surface(points, cell_type, conn, orient):
    """2D cells in 3D of :func:`_inverted_and_sj`: the (n, c, 3) corner vectors,
    ``geometry.corner_dets`` for the determinants."""
    cn = C.CORNERS[cell_type]
    p = points[conn]
    kk = p[:, cn[:, 0]]
    vecs = [p[:, cn[:, j]] - kk for j in range(1, cn.shape[1])]
    d = G.corner_dets(points, cell_type, conn)
    inv = (d * orient <= 0).any(axis=1)
    den = np.ones(d.shape)
    for w in vecs:
        den = den * np.sqrt((w * w).sum(-1))
    sj = d / np.maximum(den, 1e-300)
    if cell_type == "triangle":
        sj = sj * (2.0 / np.sqrt(3.0))
    return inv, sj.min(axis=1)


def _inverted_and_sj_2d(points, cell_type, conn, orient):
    """Planar 2D cells of :func:`_inverted_and_sj`, one coordinate at a time
    (the same operations in the same order as the (n, c, 2) form)."""
    cn = C.CORNERS[cell_type]
    X, Y = points[:, 0][conn], points[:, 1][conn]
    kx, ky = X[:, cn[:, 0]], Y[:, cn[:, 0]]
    V = [(X[:, cn[:, j]] - kx, Y[:, cn[:, j]] - ky) for j in (1, 2)]
    d = V[0][0] * V[1][1] - V[0][1] * V[1][0]
    inv = (d * orient <= 0).any(axis=1)
    den = np.ones(d.shape)
    for wx, wy in V:
        den = den * np.sqrt(wx * wx + wy * wy)
    sj = d / np.maximum(den, 1e-300)
    if cell_type == "triangle":
        sj = sj * (2.0 / np.sqrt(3.0))
    return inv, sj.min(axis=1)


def _inverted_and_sj_3d(points, cell_type, conn, orient):
    """3D cells of :func:`_inverted_and_sj`, one coordinate at a time: the same
    floating-point operations in the same order as geometry.corner_dets /
    geometry.sub_tet_volumes and the (n, c, 3) form (so bit for bit the same
    values), without the strided (n, c, 3) temporaries."""
    cn = C.CORNERS[cell_type]
    P = [points[:, i][conn] for i in range(3)]  # (n, k) per coordinate
    K = [x[:, cn[:, 0]] for x in P]
    V = [[x[:, cn[:, j]] - k0 for x, k0 in zip(P, K)] for j in range(1, 4)]

    def cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    d = dot(cross(V[0], V[1]), V[2])  # (n, c) corner determinants
    inv = (d * orient <= 0).any(axis=1)
    if cell_type != "tetra":
        k = conn.shape[1]

        def mean(cols):  # sequential sum / count, as ndarray.mean over a middle axis
            acc = cols[0].copy()
            for c_ in cols[1:]:
                acc = acc + c_
            return acc / len(cols)

        cc = [mean([x[:, j] for j in range(k)]) for x in P]
        for face in C.FACES[cell_type]:
            f = [x[:, list(face)] for x in P]  # (n, m)
            fm = [mean([x[:, j] for j in range(len(face))]) for x in f]
            g = [np.roll(x, -1, axis=1) for x in f]
            a = [x - m_[:, None] for x, m_ in zip(f, fm)]
            b = [x - m_[:, None] for x, m_ in zip(g, fm)]
            c = [(c0 - m_)[:, None] for c0, m_ in zip(cc, fm)]
            inv |= (-dot(cross(a, b), c) / 6.0 <= 0).any(axis=1)
    den = np.ones(d.shape)
    for w in V:
        den = den * np.sqrt((w[0] * w[0] + w[1] * w[1]) + w[2] * w[2])
    sj = d / np.maximum(den, 1e-300)
    if cell_type == "tetra":
        sj = sj * np.sqrt(2.0)
    return inv, sj.min(axis=1)


def _mean_normal(points, conn):
    p = points[conn]
    c = p.mean(axis=1, keepdims=True)
    q = np.roll(p, -1, axis=1)
    return np.cross(p - c, q - c).sum(axis=1)


def _compact_blocks(conn, ctype, alive, zone, coarse_ext):
    """The alive rows of a padded connectivity as blocks, one per type in
    type-code order, nodes renumbered through ``coarse_ext`` (N + 1,):
    (list of CellBlock, list of (n_b,) zone ids, list of (n_b,) int64 rows).
    From ``_TABLE_KERNEL_MIN_ROWS`` rows on, one compiled pass
    (``_collapse_jit.compact_blocks``)."""
    blocks, zones, rows = [], [], []
    if len(conn) >= _TABLE_KERNEL_MIN_ROWS and conn.dtype == np.int64:
        for tc, idx, data in _compiled().compact_blocks(conn, ctype, alive, _NN, coarse_ext):
            blocks.append(CellBlock(_TYPES[tc], _readonly(data)))
            zones.append(_readonly(np.take(zone, idx)))
            rows.append(idx)
        return blocks, zones, rows
    for tc, t in enumerate(_TYPES):
        idx = np.flatnonzero(alive & (ctype == tc))
        if not len(idx):
            continue
        k = C.NUM_NODES[t]
        blocks.append(CellBlock(t, _readonly(coarse_ext[conn[idx, :k]])))
        zones.append(_readonly(zone[idx]))
        rows.append(idx.astype(np.int64))
    return blocks, zones, rows


def _readonly(a: np.ndarray) -> np.ndarray:
    """A fresh array of :func:`_compact` marked read-only: the mesh takes it
    as it is instead of copying it (nothing else holds it)."""
    a.flags.writeable = False
    return a


def _compact(mesh: HybridMesh, st: _State):
    N = st.N
    surv = ~st.removed[:N]
    coarse = np.cumsum(surv) - 1
    parent = np.flatnonzero(surv).astype(np.int64)
    f2c = coarse[st.cur[:N]].astype(np.int64)
    coarse_ext = np.append(coarse, -1)
    blocks, zones, cpar = _compact_blocks(st.conn, st.ctype, st.alive, st.czone, coarse_ext)
    fblocks, fzones, fpar = _compact_blocks(st.fconn, st.ftype, st.falive, st.fzone, coarse_ext)
    cell_data = {}
    for name, arrs in mesh.cell_data.items():
        full = np.concatenate(arrs)
        cell_data[name] = tuple(_readonly(full[p]) for p in cpar)
    point_data = {k: _readonly(np.asarray(v)[parent]) for k, v in mesh.point_data.items()}
    out = HybridMesh(
        points=_readonly(np.take(mesh.points, parent, axis=0)),
        cells=tuple(blocks),
        facets=tuple(fblocks),
        cell_zone=tuple(zones),
        facet_zone=tuple(fzones),
        zones=mesh.zones,
        point_data=point_data,
        cell_data=cell_data,
    )
    return out, f2c, parent, tuple(cpar), tuple(fpar)
