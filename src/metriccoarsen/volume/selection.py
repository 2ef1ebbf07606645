"""Removable-edge selection: *what* to collapse (the policy).

Paper, "Identify removable edges and edge contraction" and "The proposed
algorithm, in brief". Three kinds of candidates, processed in layer order:

1. **Boundary-layer and wake chords** (layered points): every other layer is
   merged into its neighbour towards the wall. A point of an even layer ``2k``
   collapses along its normal edge onto layer ``2k-1``; all the points of one
   connected piece of that layer form one compound collapse (a *chord* in 2D,
   a *sheet* in 3D), so quads stay quads and hexahedra stay hexahedra::

        layer 3  o-----o-----o           o-----o-----o
                 |     |     |           |     |     |
        layer 2  x-----x-----x   --->    |     |     |     (x merged into the wall side)
                 |     |     |           |     |     |
        layer 1  o-----o-----o           o-----o-----o
        ======== wall ==========         ==============

2. **Anisotropic points outside the layers**: semi-coarsening, the edge to
   the neighbour along the point's smallest-size direction.
3. **Isotropic points**: the spacing criterion of Brune et al. (the paper's
   function-based coarsening): an edge PQ *conflicts* when
   ``dist_M(P, Q) < beta * (Sp(P) + Sp(Q))`` with ``Sp`` half the
   nearest-neighbour distance, both measured in the coarsened metric. A maximal
   independent set of the conflict graph (Luby rounds, deterministic
   priorities: corners, then boundary points, then a seeded hash) is kept;
   every other point collapses into its nearest kept conflict neighbour.
   Boundary points only conflict along boundary edges of their own zone, so
   they only ever merge along their boundary curve.

All of it is array operations over edges; the only loops are over Luby
rounds and layers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _selection_jit
from ..model import geometry as G
from ..model import topology as T


@dataclass(frozen=True)
class Candidates:
    """Candidate collapses: ``remove[i]`` merges into ``keep[i]``.

    remove, keep : (m,) int64; group : (m,) int64 compound-collapse id;
    priority : (m,) float64 (higher goes first when candidates conflict);
    kind : (m,) int8 (0 chord, 1 anisotropic, 2 isotropic).
    """

    remove: np.ndarray
    keep: np.ndarray
    group: np.ndarray
    priority: np.ndarray
    kind: np.ndarray

    def __len__(self):
        return len(self.remove)

    def take(self, idx) -> "Candidates":
        """The candidates ``idx`` (an index array or an (m,) bool mask), in order."""
        return Candidates(self.remove[idx], self.keep[idx], self.group[idx], self.priority[idx], self.kind[idx])

    @staticmethod
    def empty():
        z = np.zeros(0, np.int64)
        return Candidates(z, z, z, np.zeros(0), np.zeros(0, np.int8))


def hash_priority(n: int, seed: int = 0) -> np.ndarray:
    """(n,) float64 in [0, 1): a deterministic pseudo-random priority per index."""
    # splitmix64 finaliser; unsigned overflow is the point, so silence numpy's warning
    with np.errstate(over="ignore"):
        off = np.uint64((int(seed) * 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF)
        x = (np.arange(n, dtype=np.uint64) + off) * np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(31)
        x *= np.uint64(0x94D049BB133111EB)
        x ^= x >> np.uint64(29)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def metric_edge_length(points: np.ndarray, M: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Metric length of edges, (E,): mean of the lengths in the two end metrics.

    points (N, g); M (N, d, d); e (E, 2). Surfaces (g = 3, d = 3) and planar
    meshes (g = d) alike. One compiled pass over the edges
    (``_selection_jit.metric_edge_length``), bit for bit the
    numpy form ``0.5 * (sqrt(einsum("ei,eij,ej->e", v, M[a], v)) + ...)``.
    """
    return _selection_jit.metric_edge_length(np.ascontiguousarray(points, dtype=np.float64),
                                np.ascontiguousarray(M, dtype=np.float64),
                                np.ascontiguousarray(e, dtype=np.int64).reshape(-1, 2))


def luby_mis(n: int, edges: np.ndarray, priority: np.ndarray, *, active: np.ndarray, forced: np.ndarray) -> np.ndarray:
    """Maximal independent set of the graph (n points, ``edges`` (E, 2)).

    active : (n,) bool, points that take part; forced : (n,) bool, points that are
    in the set from the start (their neighbours are out). Returns (n,) bool, the
    set (inactive points are False unless forced). Luby rounds: an undecided point
    joins when its priority beats every undecided neighbour's.
    """
    state = np.zeros(n, np.int8)  # 0 undecided, 1 in, -1 out
    state[~active] = -1
    state[forced] = 1
    if len(edges) == 0:
        state[state == 0] = 1
        return state == 1
    pr = priority + 1e-12 * np.arange(n) / max(n, 1)  # strict ties broken by index
    # the rounds in one compiled pass over the undecided points (the same
    # rounds, winners and losers as the vectorised form, 200 rounds at most)
    _selection_jit.luby_rounds(np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2), np.ascontiguousarray(pr, dtype=np.float64),
                  state, np.ascontiguousarray(forced, dtype=np.bool_), 200)
    return state == 1


def nearest_target(remove_mask: np.ndarray, keep_mask: np.ndarray, edges: np.ndarray, length: np.ndarray, *, rank: int = 0):
    """For every point in ``remove_mask``, its ``rank``-th nearest neighbour in
    ``keep_mask`` through ``edges`` (by ``length``).

    Returns (remove, keep) int64 arrays (points with no such neighbour are left out).
    """
    # one compiled pass: the (remove, keep) directed edges by removed point,
    # each row sorted by (length, neighbour) as ``np.lexsort((b, L, a))``
    return _selection_jit.nearest_target(np.ascontiguousarray(remove_mask, dtype=np.bool_), np.ascontiguousarray(keep_mask, dtype=np.bool_),
                            np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2),
                            np.ascontiguousarray(length, dtype=np.float64), int(rank))


def boundary_edge_mask(mesh, e: np.ndarray) -> np.ndarray:
    """(E,) bool: edges lying on a tagged boundary facet (2D: the facet itself;
    3D: an edge of a boundary triangle/quad facet)."""
    if mesh.n_facets == 0:
        return np.zeros(len(e), bool)
    parts = []
    for b in mesh.facets:
        if not len(b):
            continue
        k = b.data.shape[1]
        if k == 2:
            parts.append(b.data)
        else:
            loc = np.c_[np.arange(k), np.roll(np.arange(k), -1)]
            parts.append(b.data[:, loc].reshape(-1, 2))
    fe = np.sort(np.concatenate(parts), axis=1)
    n = int(max(e.max(initial=0), fe.max(initial=0))) + 1
    ek = e[:, 0] * n + e[:, 1]
    fk = np.unique(fe[:, 0] * n + fe[:, 1])
    if not len(fk):
        return np.zeros(len(e), bool)
    if len(ek) > 1 and bool((ek[1:] > ek[:-1]).all()):
        # the mesh's edges (sorted unique rows): each (few) facet key looked
        # up in the edge keys, the same membership as the search below
        out = np.zeros(len(e), bool)
        pos = np.minimum(np.searchsorted(ek, fk), len(ek) - 1)
        out[pos[ek[pos] == fk]] = True
        return out
    # membership by binary search in the (few) sorted facet keys: np.isin's
    # answer without sorting the edge keys
    pos = np.minimum(np.searchsorted(fk, ek), len(fk) - 1)
    return fk[pos] == ek


def corner_points(mesh, *, turning_angle: float = 30.0, feature_angle: float = 45.0) -> np.ndarray:
    """(N,) bool: points that must stay: junctions of two or more boundary zones,
    boundary points with a turning angle above ``turning_angle`` degrees (2D),
    and in 3D points on feature curves (dihedral above ``feature_angle``) where
    the curve ends or branches, plus every feature-curve point (kept: they may
    only move along their curve, which the isotropic pass does not do yet)."""
    n = mesh.n_points
    pz = T.point_zones(mesh)
    nz = np.asarray(pz.sum(axis=1)).ravel()
    corner = nz >= 2
    if mesh.dim == 2:
        bf = [b.data for b in mesh.facets if b.type == "line" and len(b)]
        if bf:
            f = np.concatenate(bf)
            d = mesh.points[f[:, 1]] - mesh.points[f[:, 0]]
            d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
            # sum of unit tangents in and out: at a straight point the incoming
            # (end at p) and outgoing (start at p) tangents are equal. Only
            # the facets' points (bp, sorted) are evaluated: local ids fl
            bp, fl = np.unique(f, return_inverse=True)
            fl = fl.reshape(f.shape)
            tin = np.zeros((len(bp), d.shape[1]))
            tout = np.zeros((len(bp), d.shape[1]))
            np.add.at(tin, fl[:, 1], d)
            np.add.at(tout, fl[:, 0], d)
            deg = np.bincount(fl.ravel(), minlength=len(bp))
            both = deg == 2
            cos = (tin * tout).sum(1) / np.maximum(np.linalg.norm(tin, axis=1) * np.linalg.norm(tout, axis=1), 1e-300)
            corner[bp] |= (both & (cos < np.cos(np.radians(turning_angle)))) | (deg != 2)
    else:
        corner |= feature_points_3d(mesh, feature_angle=feature_angle)
    return corner


def feature_points_3d(mesh, *, feature_angle: float = 45.0) -> np.ndarray:
    """(N,) bool: points on boundary edges whose dihedral angle between the two
    adjacent boundary faces exceeds ``feature_angle`` degrees (feature curves)."""
    n = mesh.n_points
    bfs = T.boundary_faces(mesh)
    tris, normals = [], []
    for k, f in bfs.items():
        if not len(f):
            continue
        p = mesh.points[f]
        c = p.mean(axis=1, keepdims=True)
        nrm = np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        loc = np.c_[np.arange(k), np.roll(np.arange(k), -1)]
        tris.append(np.sort(f[:, loc].reshape(-1, 2), axis=1))
        normals.append(np.repeat(nrm, k, axis=0))
    if not tris:
        return np.zeros(n, bool)
    e = np.concatenate(tris)
    nr = np.concatenate(normals)
    u, inv, cnt = T.unique_rows(e)
    order = np.argsort(inv, kind="stable")
    s = inv[order]
    first = np.r_[True, s[1:] != s[:-1]]
    idx = np.flatnonzero(first)
    two = cnt[s[idx]] == 2
    i0 = order[idx[two]]
    i1 = order[idx[two] + 1]
    cos = (nr[i0] * nr[i1]).sum(1)
    feat = cos < np.cos(np.radians(feature_angle))
    m = np.zeros(n, bool)
    m[u[s[idx[two]]][feat].ravel()] = True
    # non-manifold boundary edges (not exactly two faces) are features too
    m[u[cnt != 2].ravel()] = True
    return m


def chord_candidates(mesh, layer: np.ndarray, h_dir: np.ndarray, *, aligned: float = 0.3,
                     anisotropic: np.ndarray | None = None, across: float = 0.5) -> Candidates:
    """Chord/sheet candidates: each point of an even layer ``2k`` merges into its
    neighbour of layer ``2k-1`` whose edge is best aligned with the point's
    smallest-size direction ``h_dir`` (N, d). In a structured layer (quads,
    hexahedra, prisms) that neighbour is unique, the column edge, whatever the
    metric says (at a trailing edge the cells fan out and the metric turns);
    ``aligned`` only drops edges nearly tangent to the layer (|cos| below it).
    Where the points are marked ``anisotropic``, an edge must also run within
    acos(``across``) of the thin direction: around a sharp trailing edge the
    rings of an O-type layer turn into streamwise columns whose cells are thin
    across the wake, and merging those rings would coarsen along the wake
    instead of across it. One group per connected piece of each even layer."""
    e = T.edges(mesh)
    # directed edges (a -> b) from an even layer to the layer below, forward
    # pairs then backward ones (compiled; its numpy form in tests/reference/selection.py)
    a, b = _selection_jit.chord_pairs(np.ascontiguousarray(e, dtype=np.int64), np.ascontiguousarray(layer, dtype=np.int64))
    if len(a) == 0:
        return Candidates.empty()
    d = h_dir.shape[1]
    v = (mesh.points[b] - mesh.points[a])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    cos = np.abs((v * h_dir[a]).sum(1))
    n_lower = np.bincount(a, minlength=mesh.n_points)
    keep_ok = (cos >= aligned) | (n_lower[a] == 1)
    if anisotropic is not None:
        keep_ok &= ~np.asarray(anisotropic, bool)[a] | (cos >= across)
    a, b, cos = a[keep_ok], b[keep_ok], cos[keep_ok]
    # among several lower neighbours (stretched triangles, trailing-edge fans)
    # take the nearest one: the radial edge of the row, not a diagonal
    length = np.linalg.norm(mesh.points[b] - mesh.points[a], axis=1)
    order = np.lexsort((b, length, a))
    a, b = a[order], b[order]
    first = np.r_[True, a[1:] != a[:-1]]
    rem, tgt = a[first], b[first]
    # groups: connected pieces of each even layer, two removed points of the
    # same layer being connected when they share a cell (not only an edge: at a
    # trailing edge the rows continue through fans of triangles whose points of
    # one row need not share an edge with the ring's last point)
    # (union-find over the cells, compiled; components numbered by their
    # smallest removed point as connected_components numbers them)
    grp = chord_groups(mesh, rem, layer)
    pr = 2.0 + 1.0 / (1.0 + layer[rem].astype(np.float64))  # inner layers first
    return Candidates(rem.astype(np.int64), tgt.astype(np.int64), grp.astype(np.int64), pr, np.zeros(len(rem), np.int8))


def chord_groups(mesh, rem: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """(R,) int64 group of each point of ``rem`` (R,): the connected pieces of
    the graph joining two points of ``rem`` with the same ``layer`` when they
    share a cell, numbered by their first point in ``rem``."""
    n = mesh.n_points
    rid = np.full(n, -1, np.int64)
    rid[rem] = np.arange(len(rem))
    lay = np.ascontiguousarray(np.asarray(layer)[rem], dtype=np.int64)
    parent = np.arange(len(rem), dtype=np.int64)
    for b in mesh.cells:
        if len(b):
            _selection_jit.union_cells(np.ascontiguousarray(b.data), rid, lay, parent)
    return _selection_jit.forest_labels(parent)


def spacing_conflicts(mesh, M: np.ndarray, *, beta: float, e: np.ndarray | None = None):
    """Edges violating the spacing condition in the metric ``M`` (the coarsened one).

    Returns (mask (E,), length (E,)): ``mask`` is True where
    ``l_M(P, Q) < beta * (Sp(P) + Sp(Q))``, ``Sp`` = half the nearest-neighbour
    metric distance of each point.
    """
    if e is None:
        e = T.edges(mesh)
    L = metric_edge_length(mesh.points, M, e)
    # nearest-neighbour distances and the test in one compiled pass each
    return _selection_jit.spacing_mask(np.ascontiguousarray(e, dtype=np.int64), L, int(mesh.n_points), float(beta)), L


def mis_candidates(mesh, *, conflict: np.ndarray, length: np.ndarray, active: np.ndarray,
                   protect: np.ndarray, priority: np.ndarray, kind: int, rank: int = 0,
                   boundary_edge: np.ndarray | None = None, e: np.ndarray | None = None) -> Candidates:
    """Candidates from a maximal independent set of the conflict graph.

    conflict : (E,) bool edges that conflict; active : (N,) bool points that
    may be removed or kept by this pass; protect : (N,) bool points forced
    into the kept set; priority : (N,) keep-priority. Boundary points (on a
    tagged facet) only conflict through boundary edges (``boundary_edge``), so
    they merge only along their curve; interior points conflict through any
    edge, with kept boundary points acting as fixed kept points.
    """
    if e is None:
        e = T.edges(mesh)
    n = mesh.n_points
    bnd = T.boundary_points(mesh) | (np.asarray(T.point_zones(mesh).sum(axis=1)).ravel() > 0)
    if boundary_edge is None:
        boundary_edge = boundary_edge_mask(mesh, e)
    e0, e1 = e[:, 0], e[:, 1]
    act_e = conflict & active[e0] & active[e1]
    both_b = bnd[e0] & bnd[e1]  # edges with two boundary end points
    # phase 1: boundary points through boundary edges
    on_b = act_e & boundary_edge & both_b
    eb = e[on_b]
    keep_b = luby_mis(n, eb, priority, active=active & bnd, forced=protect & bnd)
    # phase 2: interior points; kept boundary points (and protected) are forced in
    ei = e[act_e & ~both_b]
    forced = keep_b | (protect & active)
    keep_i = luby_mis(n, ei, priority, active=active & ~(bnd & ~keep_b), forced=forced)
    kept = keep_b | keep_i | ~active
    removed_b = active & bnd & ~keep_b
    removed_i = active & ~bnd & ~keep_i
    # targets: nearest kept conflict neighbour (boundary points: along boundary edges)
    rb, tb = nearest_target(removed_b, kept & bnd, eb, length[on_b], rank=rank)
    ri, ti = nearest_target(removed_i, kept, e[act_e], length[act_e], rank=rank)
    rem = np.r_[rb, ri].astype(np.int64)
    tgt = np.r_[tb, ti].astype(np.int64)
    pr = 1.0 + priority[rem] * 0.0 - 1e-3 * np.arange(len(rem)) / max(len(rem), 1)
    return Candidates(rem, tgt, np.arange(len(rem), dtype=np.int64), pr, np.full(len(rem), kind, np.int8))


def aligned_conflicts(mesh, points_dir: np.ndarray, *, aligned: float = 0.8, e: np.ndarray | None = None) -> np.ndarray:
    """(E,) bool: edges whose direction is within acos(aligned) of the smallest
    size direction of *both* end points (semi-coarsening direction)."""
    if e is None:
        e = T.edges(mesh)
    d = points_dir.shape[1]
    v = (mesh.points[e[:, 1]] - mesh.points[e[:, 0]])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    ca = np.abs((v * points_dir[e[:, 0]]).sum(1))
    cb = np.abs((v * points_dir[e[:, 1]]).sum(1))
    return (ca >= aligned) & (cb >= aligned)


def structured_layers(mesh, layer: np.ndarray, *, wake: np.ndarray | None = None) -> np.ndarray:
    """Renumber the boundary-layer points from the structure, and carry the
    numbering outward through the structured rows above the stretched ones.

    The metric layering (:mod:`metriccoarsen.volume.layering`) finds the stretched
    rows; its graph-distance numbering can slip by one or two near a trailing
    edge where triangles shortcut the rows, which splits a ring into pieces
    that cannot be collapsed as chords. Inside structured cells (quads in 2D,
    hexahedra and wedges in 3D) the row of a point is exactly its graph
    distance from the wall through the edges of those cells, so:

    * region = layered points that are not wake points, plus every point
      whose cells are all structured (the nearly isotropic structured rows
      above the boundary layer, which semi-coarsening keeps structured);
    * layer = 1 + breadth-first distance from the wall seeds (layer 1)
      through structured-cell edges inside the region.

    Wake points keep their layering. Returns the new (N,) layer array.
    """
    layer = np.asarray(layer).copy()
    n = mesh.n_points
    wake = np.zeros(n, bool) if wake is None else np.asarray(wake, bool)
    seeds = np.flatnonzero((layer == 1) & ~wake)
    if not len(seeds):
        return layer
    structured = {"quad", "hexahedron", "wedge"}
    only_struct = np.ones(n, bool)
    has_struct = False
    for b in mesh.cells:
        if not len(b):
            continue
        if b.type in structured:
            has_struct = True
        else:
            only_struct[b.data.ravel()] = False
    if not has_struct:
        return layer
    layered = (layer > 0) & ~wake
    region = layered | (only_struct & ~wake)
    # the structured-cell edges are edges of the mesh: mark their ids
    ei = T.edge_index(mesh)
    ae = ei.edges
    in_struct = np.zeros(len(ae), bool)
    for b, ce in zip(mesh.cells, ei.cell_edges):
        if len(b) and b.type in structured:
            in_struct[ce.ravel()] = True
    r0, r1 = region[ae[:, 0]], region[ae[:, 1]]
    # inside the metric-layered rows, triangle edges count too: a trailing-edge
    # fan of triangles continues the rings, ring k at distance k from the wall
    use = (in_struct & r0 & r1) | (layered[ae[:, 0]] & layered[ae[:, 1]])
    # multi-source breadth-first levels (compiled): 1 at the seeds, the
    # distance from a virtual node joined to every seed
    d = _selection_jit.bfs_levels(ae, use, np.ascontiguousarray(seeds, dtype=np.int64), n)
    reached = (d > 0) & region
    layer[reached] = d[reached]  # distance 1 from the virtual node = the wall row
    return layer


def prune_candidates(mesh, cands: Candidates, *, orientation: float = 1.0, min_quality: float = 0.05,
                     sweeps: int = 4) -> Candidates:
    """Drop the candidates that would invert a cell which keeps all its nodes.

    A dry run of all candidates at once (``remap[remove] = keep``): every cell
    that touches a removed point but keeps all its nodes distinct is only
    moved, so its corner Jacobians tell whether it folds; the candidates
    whose removed point belongs to such a cell (or to one whose scaled Jacobian
    falls below ``min_quality`` when it was above) are dropped, and the dry run
    repeated. This splits a chord at a trailing-edge corner into the largest
    valid pieces before the mechanism validates them (cells that change type
    are left to the mechanism's transition table and checks).
    """
    from .collapse import _inverted_and_sj

    keep_mask = np.ones(len(cands), bool)
    n = mesh.n_points
    for _ in range(sweeps):
        rem = cands.remove[keep_mask]
        remap = np.arange(n)
        remap[rem] = cands.keep[keep_mask]
        is_rem = np.zeros(n, bool)
        is_rem[rem] = True
        bad_pts = np.zeros(n, bool)
        for b in mesh.cells:
            if not len(b):
                continue
            # the cells with a removed node whose nodes stay distinct (only
            # moved), one compiled pass (its numpy form in tests/reference/selection.py)
            idx = _selection_jit.moved_cells(np.ascontiguousarray(b.data, dtype=np.int64), is_rem, remap)
            if not len(idx):
                continue
            old = b.data[idx]
            new = remap[old]
            sgn = orientation if mesh.gdim == 2 else 1.0
            # one corner-determinant pass for both (the same values as
            # geometry.inverted_mask and geometry.scaled_jacobian); the old
            # cell's value only matters where the new one is below the floor
            inv, sj_new = _inverted_and_sj(mesh.points, b.type, new, orientation)
            sj_new = sj_new * sgn
            low = np.zeros(len(new), bool)
            need = np.flatnonzero(sj_new < min_quality)
            if len(need):
                sj_old = G.scaled_jacobian(mesh.points, b.type, old[need]) * sgn
                low[need] = sj_new[need] < np.minimum(min_quality, sj_old)
            badc = inv | low
            if badc.any():
                bad_pts[old[badc].ravel()] = True
        drop = keep_mask & bad_pts[cands.remove]
        if not drop.any():
            break
        keep_mask &= ~drop
    sel = np.flatnonzero(keep_mask)
    return cands.take(sel)
