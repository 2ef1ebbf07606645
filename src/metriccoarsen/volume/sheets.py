"""Sheets (3D) and chords (2D) of structured regions: compound collapses that
keep hexahedra hexahedra and quads quads (DESIGN.md, "Structured regions:
chords and sheets"; Borden et al. 2002, "Hexahedral sheet extraction").

A single edge collapse is illegal for a hexahedron (a 7-node cell) and turns a
quad into a triangle. In a structured region the unit of coarsening is a
*sheet*: two edges are *topologically parallel* when they are opposite edges
of one quad face (a hexahedron's face, a wedge's lateral face, a pyramid's
base, a quad cell in 2D); the transitive closure is an equivalence class of
edges. Collapsing every edge of a class at once, all towards the same side,
removes the layer of cells between the two sides (every hexahedron of the
sheet has its 4 parallel edges collapsed: VANISH) and the neighbouring cells
stretch over it::

    side B  o-----o-----o-----o           o-----o-----o-----o
            |     |     |     |           |     |     |     |
            |     |     |     |           |     |     |     |      layer above
    side B  x-----x-----x-----x   --->    |     |     |     |      stretched
            |     |     |     |           |     |     |     |
    side A  o-----o-----o-----o           o-----o-----o-----o
             the 4 class edges |            (x merged into side A)

Sides: across a quad face ``f0 f1 f2 f3`` holding the class edges ``f0-f1``
and ``f2-f3``, ``f0`` and ``f3`` are on one side, ``f1`` and ``f2`` on the
other (they are joined by the face's other two edges). Every edge end is a
node ``2 e + s`` (``s = 0`` for the smaller point id of edge ``e``); linking the
ends across every quad face and taking connected components gives, per class,
two side components, or one when the sheet is a Moebius band / self-
intersecting (an edge with both ends on one side): such a class is never
proposed. The same components give the classes (an edge's class is the
unordered pair of its two end components).

Policy (:func:`plan_sheets`):

1. pieces: class edges that also belong to a tetrahedron, pyramid or triangle
   are dropped (the structured region ends there), the rest of the class splits
   into connected pieces through the quad faces of quads, wedges and
   hexahedra; a piece whose cells are then only partly collapsed is left to the
   mechanism's verdict (a hexahedron with two co-facial parallel edges
   collapsed becomes a wedge, others are ILLEGAL and reject the piece).
   Exception: a *pyramid slot* (a hexahedron split into six pyramids around
   a centre point used by no other cell) is crossed like a hexahedron, its
   centre merging into the slot's smallest kept corner (all six vanish);
2. a piece is proposed only when every edge has both ends ``active``, no point
   is on both sides, and one side can be removed as a whole: a removed point
   must not be protected (a corner, a zone-junction or feature-curve end),
   must move along a boundary edge if it is a boundary point, along a feature
   edge if it lies on a feature curve, along an edge lying in every boundary
   zone and every cell zone it touches (the rules of
   :func:`metriccoarsen.volume.collapse.collapse`), and must belong to a single edge
   of the piece. The removed side is the one with fewer boundary points (ties:
   the side with the larger smallest point id); when only one side can go, that
   one;
3. a maximal set of pairwise non-adjacent pieces (two pieces are adjacent when
   their edges share a point: the layers they remove touch, or cross each
   other) by Luby rounds over the piece graph; priorities first favour every
   other sheet of each parallel family (parity of the breadth-first level in
   the graph of *parallel* neighbours, those that touch without crossing,
   rooted at a family's end), then sheets with short edges (in ``metric``,
   or Euclidean without one: the finest direction first), then a seeded
   hash. Crossing sheets are adjacent, so one call proposes (mostly) one
   direction; :func:`collapse_sheets` runs a few passes to coarsen all
   directions (about 8x fewer hexahedra in a block, 4x fewer quads).

Everything is array operations over edges, faces and cells, or one of the
compiled linear passes of :mod:`metriccoarsen.volume._sheets_jit` (edge lookups, the
end components by union-find, piece numbering, sides, removal rules, the
piece graph); the only Python loops are over cell types, zones and Luby
rounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from . import _sheets_jit
from ..model import topology as T
from ..model.errors import ParameterError
from .selection import Candidates, corner_points, hash_priority, luby_mis, metric_edge_length

__all__ = [
    "edge_classes",
    "sheet_candidates",
    "plan_sheets",
    "SheetPlan",
    "sheet_protect",
    "collapse_sheets",
    "SheetCollapseResult",
    "SHEET_KIND",
]

#: ``Candidates.kind`` code of sheet/chord candidates
SHEET_KIND = 3
#: cell types through whose quad faces sheets are followed
STRUCTURED_TYPES = ("quad", "wedge", "hexahedron")
#: cell types that end a sheet (their edges are dropped from it)
UNSTRUCTURED_TYPES = ("triangle", "tetra", "pyramid")


# --------------------------------------------------------------------------- helpers
def _edge_table(mesh):
    """Cached lookup table of ``topology.edges(mesh)`` (E, 2) (lexicographically
    sorted pairs lo < hi): (ptr (N + 1,) int64, hi (E,) int64), the edges whose
    smaller point is ``p`` being ``ptr[p]:ptr[p + 1]``."""
    key = "sheets.edge_table"
    if key not in mesh.cache:
        E = T.edges(mesh)
        n = mesh.n_points
        ptr = np.zeros(n + 1, np.int64)
        if len(E):
            np.cumsum(np.bincount(E[:, 0], minlength=n), out=ptr[1:])
        mesh.cache[key] = (ptr, np.ascontiguousarray(E[:, 1], dtype=np.int64))
    return mesh.cache[key]


def _edge_lookup(mesh, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) int64 edge ids (``topology.edges`` order) of the point pairs
    (a, b) (m,), either order; -1 where the pair is no edge."""
    ptr, hi = _edge_table(mesh)
    a = np.ascontiguousarray(a, dtype=np.int64).ravel()
    b = np.ascontiguousarray(b, dtype=np.int64).ravel()
    return _sheets_jit.lookup_edges(ptr, hi, a, b)


def _quad_faces(mesh, *, types=None) -> np.ndarray:
    """(F, 4) int64 quad faces in cyclic node order: unique quad faces of the
    3D cells (restricted to faces of a cell of ``types`` when given) or the
    quad cells of a 2D mesh."""
    if mesh.dim == 2:
        q = [b.data for b in mesh.cells if b.type == "quad" and len(b)]
        return np.concatenate(q).astype(np.int64) if q else np.zeros((0, 4), np.int64)
    fi = T.face_index(mesh)
    if 4 not in fi.faces:
        return np.zeros((0, 4), np.int64)
    F = fi.faces[4]
    if types is None:
        return F
    # faces owned by a cell of ``types`` (a face between a pyramid and a hexahedron
    # is kept when either side is allowed: its edges are filtered by the caller)
    keep = np.zeros(len(F), bool)
    off = T.cell_offsets(mesh)
    ctype_ok = np.zeros(int(off[-1]), bool)
    for bi, b in enumerate(mesh.cells):
        if b.type in types:
            ctype_ok[off[bi]:off[bi + 1]] = True
    keep |= ctype_ok[fi.owner[4]]
    return F[keep] if not keep.all() else F


def _quad_topology(mesh):
    """Cached (Q (F, 4) quad faces, (F, 4) their edge ids, (2E,) end components
    over all quad faces)."""
    return _quad_all(mesh)[:3]


def _quad_edges(mesh):
    """Cached facts of the quad faces' edges: ((E,) bool edges of a quad face,
    (F', 2) int64 edge ids ``f0-f1``, ``f1-f2`` of the faces whose four edges
    exist: the first edges of a face's two opposite-edge pairs, where a sheet
    through one pair crosses a sheet through the other)."""
    return _quad_all(mesh)[3:]


def _quad_all(mesh):
    """Cached (Q, qe, lab, has_q, cross) of :func:`_quad_topology` and
    :func:`_quad_edges`, from one compiled pass over the quad faces."""
    key = "sheets.quad_topology"
    if key not in mesh.cache:
        Q = np.ascontiguousarray(_quad_faces(mesh), dtype=np.int64)
        nE = len(T.edges(mesh))
        ptr, hi = _edge_table(mesh)
        proto = np.zeros(0, np.int32 if 2 * nE < 2**31 - 1 else np.int64)
        qe, lab, has_q, cross = _sheets_jit.quad_topology(ptr, hi, Q, nE, proto)
        for a in (qe, lab, has_q, cross):
            a.flags.writeable = False
        mesh.cache[key] = (Q, qe, lab, has_q, cross)
    return mesh.cache[key]


def _end_components(nE: int, Q: np.ndarray, qe: np.ndarray, eligible: np.ndarray | None = None) -> np.ndarray:
    """(2 nE,) int32 (int64 past 2**31 ends) component label of every edge-end node ``2 e + s``, the
    ends linked across the quad faces ``Q`` (F, 4) with edge ids ``qe`` (F, 4)
    (across ``f0 f1 f2 f3`` holding the opposite edges ``f0-f1`` and
    ``f2-f3``: ``f0 ~ f3``, ``f1 ~ f2``; likewise for ``f1-f2`` / ``f3-f0``).
    With ``eligible`` (nE,) bool, a pair links only when both its edges are
    eligible. Labels follow the order of each component's smallest node (as
    scipy's ``connected_components``)."""
    el = np.zeros(0, bool) if eligible is None else np.ascontiguousarray(eligible, dtype=bool)
    proto = np.zeros(0, np.int32 if 2 * nE < 2**31 - 1 else np.int64)
    return _sheets_jit.end_components(int(nE), Q, qe, el, proto)


def _classes_from_ends(lab: np.ndarray):
    """Class id per edge from its two end components: (ids (E,), n_classes, moebius (E,) bool).
    Ids rank the unordered pairs of end components lexicographically."""
    ids, k = _sheets_jit.rank_ends(lab, np.arange(len(lab) // 2, dtype=np.int64))
    return ids, int(k), lab[0::2] == lab[1::2]


def edge_classes(mesh) -> np.ndarray:
    """(E,) int64 class id of every unique edge (``topology.edges(mesh)`` order).

    Two edges are in one class when a chain of quad faces (of hexahedra,
    wedges, pyramids, or the quad cells of a 2D mesh) joins them, each face
    holding two consecutive edges of the chain as opposite edges. Edges in no
    quad face are singleton classes. Ids are 0..K-1 (deterministic).
    """

    def build():
        _, _, lab = _quad_topology(mesh)
        ids, _, _ = _classes_from_ends(lab)
        return ids

    key = "sheets.edge_classes"
    if key not in mesh.cache:
        mesh.cache[key] = build()
    return mesh.cache[key]


def _pyramid_slots(mesh) -> list:
    """Per cell block, (n_b,) bool: pyramids of a *pyramid slot*, a hexahedral
    cell split into six pyramids around a centre point (their common apex,
    which is a node of no other cell). A sheet crosses such a slot like a
    hexahedron, the apex merging into a kept corner."""
    key = "sheets.pyramid_slots"
    if key not in mesh.cache:
        mesh.cache[key] = _find_pyramid_slots(mesh)
    return mesh.cache[key]


def _find_pyramid_slots(mesh) -> list:
    out = [np.zeros(len(b), bool) for b in mesh.cells]
    pyr = [i for i, b in enumerate(mesh.cells) if b.type == "pyramid" and len(b)]
    if not pyr:
        return out
    n = mesh.n_points
    apex_cnt = np.zeros(n, np.int64)
    for i in pyr:
        apex_cnt += np.bincount(mesh.cells[i].data[:, 4], minlength=n)
    used = np.zeros(n, np.int64)
    for b in mesh.cells:
        used += np.bincount(b.data.ravel(), minlength=n)
    ok = (apex_cnt == 6) & (used == 6)
    for i in pyr:
        out[i] = ok[mesh.cells[i].data[:, 4]]
    return out


# --------------------------------------------------------------------------- removal rules
def _zone_bits(n_rows: int, masks) -> np.ndarray:
    """(n_rows, W) uint64 bit sets from an iterable of (column, row-index array)."""
    masks = list(masks)
    ncol = max((c for c, _ in masks), default=-1) + 1
    W = max((ncol + 63) // 64, 1)
    bits = np.zeros((n_rows, W), np.uint64)
    for c, rows in masks:
        # repeated rows all write the same value (bit set or not, OR is idempotent)
        col = bits[:, c // 64]
        col[rows] |= np.uint64(1) << np.uint64(c % 64)
    return bits


@dataclass(frozen=True)
class _Rules:
    """Per point / per edge facts for the removal rules.

    hard : (N,) bool never removed; curve : (N,) bool on a feature curve (moves
    only along a feature edge); bnd : (N,) bool boundary point; bedge, fedge :
    (E,) bool boundary / feature edge; pz, ez : boundary-zone bit sets of points
    and edges; pcz, ecz : cell-zone bit sets of points and edges.
    """

    hard: np.ndarray
    curve: np.ndarray
    bnd: np.ndarray
    bedge: np.ndarray
    fedge: np.ndarray
    pz: np.ndarray
    ez: np.ndarray
    pcz: np.ndarray
    ecz: np.ndarray


def _rules(mesh, *, protect, feature_angle: float, turning_angle: float) -> _Rules:
    """The removal rules of ``mesh``, ``protect`` (N,) bool or None added to
    ``hard``. The protect-free rules are cached per mesh (meshes are
    immutable), so :func:`sheet_protect` and :func:`plan_sheets` share one build."""
    key = ("sheets.rules", float(feature_angle), float(turning_angle))
    R = mesh.cache.get(key)
    if R is None:
        R = _build_rules(mesh, feature_angle=feature_angle, turning_angle=turning_angle)
        mesh.cache[key] = R
    if protect is None:
        return R
    return _Rules(R.hard | protect, R.curve, R.bnd, R.bedge, R.fedge, R.pz, R.ez, R.pcz, R.ecz)


def _cell_zone_ids(mesh) -> np.ndarray:
    """Sorted distinct cell-zone ids of the mesh (np.unique of all cell zones;
    blocks holding a single zone are read from their min and max)."""
    if not mesh.cell_zone:
        return np.zeros(0)
    zs = [np.asarray(z) for z in mesh.cell_zone]
    if all(z.dtype.kind in "iu" for z in zs):
        one = [z for z in zs if len(z)]
        if all(z.min() == z.max() for z in one):
            return np.unique(np.array([z[0] for z in one], dtype=np.result_type(*zs)))
    return np.unique(np.concatenate(zs))


def _sets_per_item(n: int, sets) -> np.ndarray:
    """(n,) int64: in how many of the index arrays ``sets`` each item 0..n-1
    occurs (repeats within one array count once)."""
    if not sets:
        return np.zeros(n, np.int64)
    vals = np.concatenate([np.asarray(x, np.int64).ravel() for x in sets])
    sid = np.repeat(np.arange(len(sets), dtype=np.int64), [np.asarray(x).size for x in sets])
    return _sheets_jit.sets_per_item(n, vals, sid)


def _build_rules(mesh, *, feature_angle: float, turning_angle: float) -> _Rules:
    n = mesh.n_points
    E = T.edges(mesh)
    nE = len(E)
    bnd = T.boundary_points(mesh).copy()
    bf = T.boundary_faces(mesh)
    # boundary edges with the normals of their boundary faces (3D) / the faces themselves (2D)
    be_ids, be_nrm = [], []
    for k, f in bf.items():
        if not len(f):
            continue
        if k == 2:
            be_ids.append(_edge_lookup(mesh, f[:, 0], f[:, 1]))
            continue
        p = mesh.points[f]
        c = p.mean(axis=1, keepdims=True)
        nrm = np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        nxt = np.roll(np.arange(k), -1)
        be_ids.append(_edge_lookup(mesh, f.ravel(), f[:, nxt].ravel()))
        be_nrm.append(np.repeat(nrm, k, axis=0))
    bedge = np.zeros(nE, bool)
    ids = np.concatenate(be_ids) if be_ids else np.zeros(0, np.int64)
    bedge[ids[ids >= 0]] = True
    # boundary zones: points (topology.point_zones columns) and edges (an edge of a facet of the zone)
    bzone_cols = {z.id: j for j, z in enumerate(mesh.zones)}
    pmask, emask = [], []
    for b, fz in zip(mesh.facets, mesh.facet_zone):
        if not len(b):
            continue
        k = b.data.shape[1]
        nxt = np.roll(np.arange(k), -1)
        eid = _edge_lookup(mesh, b.data.ravel(), b.data[:, nxt].ravel()).reshape(len(b), k)
        for zid in np.unique(fz):
            sel = fz == zid
            col = bzone_cols[int(zid)]
            pmask.append((col, b.data[sel].ravel()))
            e_ = eid[sel].ravel() if k > 2 else eid[sel][:, 0]
            emask.append((col, e_[e_ >= 0]))
    pz = _zone_bits(n, pmask)
    ez = _zone_bits(nE, emask)
    if pz.shape[1] != ez.shape[1]:
        W = max(pz.shape[1], ez.shape[1])
        pz = np.pad(pz, ((0, 0), (0, W - pz.shape[1])))
        ez = np.pad(ez, ((0, 0), (0, W - ez.shape[1])))
    # cell zones
    ei = T.edge_index(mesh)
    czids = _cell_zone_ids(mesh)
    if len(czids) > 1:
        ccol = {int(z): j for j, z in enumerate(czids)}
        pm, em = [], []
        for b, cz, ce in zip(mesh.cells, mesh.cell_zone, ei.cell_edges):
            for zid in np.unique(cz):
                sel = cz == zid
                pm.append((ccol[int(zid)], b.data[sel].ravel()))
                em.append((ccol[int(zid)], ce[sel].ravel()))
        pcz = _zone_bits(n, pm)
        ecz = _zone_bits(nE, em)
    else:
        pcz = np.zeros((n, 1), np.uint64)
        ecz = np.zeros((nE, 1), np.uint64)
    # features and hard points
    fedge = np.zeros(nE, bool)
    if mesh.dim == 2:
        hard = corner_points(mesh, turning_angle=turning_angle).copy()
        curve = np.zeros(n, bool)
    else:
        if be_nrm:
            ids3 = ids  # 3D: every boundary face has a normal
            nr = np.concatenate(be_nrm)
            okk = ids3 >= 0
            ids3, nr = ids3[okk], nr[okk]
            order = np.argsort(ids3, kind="stable")
            s = ids3[order]
            cnt = np.bincount(s, minlength=nE)
            first = np.r_[True, s[1:] != s[:-1]] if len(s) else np.zeros(0, bool)
            fi_ = np.flatnonzero(first)
            two = cnt[s[fi_]] == 2
            i0, i1 = order[fi_[two]], order[fi_[two] + 1]
            cos = (nr[i0] * nr[i1]).sum(1)
            fedge[s[fi_[two]][cos < np.cos(np.radians(feature_angle))]] = True
            fedge |= bedge & (cnt != 2)  # non-manifold boundary edges
        # zone junction edges: in facets of two or more boundary zones
        fedge |= _sets_per_item(nE, [e_ for _, e_ in emask]) >= 2
        fe = E[fedge]
        deg = np.bincount(fe.ravel(), minlength=n)
        # straightness of the curve at degree-2 points: sum of unit tangents away from p
        d = mesh.points[fe[:, 1]] - mesh.points[fe[:, 0]]
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        tsum = np.zeros((n, 3))
        np.add.at(tsum, fe[:, 0], d)
        np.add.at(tsum, fe[:, 1], -d)
        # |u1 + u2| = 2 cos(theta / 2), theta the angle between the two edges at p
        # (only the points of degree 2 are asked; row-wise, the same values)
        on2 = np.flatnonzero(deg == 2)
        half = np.clip(np.linalg.norm(tsum[on2], axis=1) / 2.0, 0.0, 1.0)
        kink = np.zeros(n, bool)
        kink[on2] = 180.0 - 2.0 * np.degrees(np.arccos(half)) > turning_angle
        hard = (deg >= 1) & ((deg != 2) | kink)
        # three or more boundary zones meet at a point
        hard |= _sets_per_item(n, [p_ for _, p_ in pmask]) >= 3
        curve = (deg == 2) & ~hard
    for a in (hard, curve, bnd, bedge, fedge, pz, ez, pcz, ecz):
        a.flags.writeable = False
    return _Rules(hard, curve, bnd, bedge, fedge, pz, ez, pcz, ecz)


def _removable(R: _Rules, e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(m,) bool: point ``p[i]`` may be merged along edge ``e[i]`` into its
    other end: not hard, a boundary point along a boundary edge, a feature
    curve point along a feature edge, and the edge in every boundary / cell
    zone of the point."""
    e = np.ascontiguousarray(e, dtype=np.int64).ravel()
    p = np.ascontiguousarray(p, dtype=np.int64).ravel()
    return _sheets_jit.removable(R.hard, R.bnd, R.bedge, R.curve, R.fedge, R.pz, R.ez, R.pcz, R.ecz, e, p)


def sheet_protect(mesh, *, feature_angle: float = 45.0, turning_angle: float = 30.0) -> np.ndarray:
    """(N,) bool: the points a sheet must never remove (to pass as ``protect``
    to :func:`metriccoarsen.volume.collapse.collapse` with sheet candidates).

    2D: :func:`metriccoarsen.volume.selection.corner_points`. 3D: the ends and
    branch points of feature curves (boundary edges with a dihedral above
    ``feature_angle``, zone-junction edges, non-manifold boundary edges),
    kinks of those curves (turning above ``turning_angle``) and points of
    three or more boundary zones. Unlike ``corner_points`` in 3D, interior
    points of feature curves are *not* protected: a sheet moves them along
    their curve (the zone rule of collapse checks the junction edges).
    """
    key = ("sheets.protect", float(feature_angle), float(turning_angle))
    if key not in mesh.cache:  # meshes are immutable: cache per mesh
        hard = np.array(_rules(mesh, protect=None, feature_angle=feature_angle, turning_angle=turning_angle).hard)
        hard.flags.writeable = False
        mesh.cache[key] = hard
    return mesh.cache[key]


# --------------------------------------------------------------------------- policy
@dataclass(frozen=True)
class SheetPlan:
    """Result of :func:`plan_sheets`.

    candidates : Candidates, one group per proposed sheet piece (``remove[i] ->
        keep[i]`` for every edge, all towards one side), ``kind`` = SHEET_KIND.
    sheet_edges : (m,) int64 edge id (``topology.edges`` order) of each candidate.
    n_classes : classes of edges with at least one quad face (the sheets).
    n_pieces : pieces of the structured region (after dropping the edges of
        tetrahedra, pyramids and triangles).
    n_split : classes that lost edges to unstructured cells or fell into several pieces.
    n_moebius : pieces whose sides cannot be separated (one side component,
        or a point on both sides).
    n_inactive : pieces with an end outside ``active``.
    n_no_side : pieces neither side of which can be removed.
    n_too_long : pieces dropped by ``max_length``.
    n_eligible : pieces left for the independent set.
    n_proposed : pieces proposed (groups in ``candidates``).
    n_capped : independent pieces dropped by ``max_fraction``.
    """

    candidates: Candidates
    sheet_edges: np.ndarray
    n_classes: int
    n_pieces: int
    n_split: int
    n_moebius: int
    n_inactive: int
    n_no_side: int
    n_too_long: int
    n_eligible: int
    n_proposed: int
    n_capped: int

    def stats(self) -> dict:
        """The counts as a plain dict (for reports)."""
        return {k: getattr(self, k) for k in ("n_classes", "n_pieces", "n_split", "n_moebius", "n_inactive",
                                             "n_no_side", "n_too_long", "n_eligible", "n_proposed", "n_capped")}


def _check_opts(mesh, active, max_fraction, metric, protect, max_length):
    n = mesh.n_points
    if active is None:
        active = np.ones(n, bool)
    else:
        active = np.asarray(active, dtype=bool)
        if active.shape != (n,):
            raise ParameterError(f"active must have shape ({n},) (one flag per point), got {active.shape}")
    if protect is not None:
        protect = np.asarray(protect, dtype=bool)
        if protect.shape != (n,):
            raise ParameterError(f"protect must have shape ({n},) (one flag per point), got {protect.shape}")
    mf = float(max_fraction)
    if not (0.0 < mf <= 1.0):
        raise ParameterError(f"max_fraction must be in (0, 1], got {max_fraction!r}")
    if metric is not None:
        metric = np.asarray(metric, dtype=np.float64)
        if metric.ndim != 3 or metric.shape[0] != n or metric.shape[1] != metric.shape[2]:
            raise ParameterError(f"metric must have shape ({n}, d, d), got {metric.shape}")
    if max_length is not None:
        if metric is None:
            raise ParameterError("max_length needs a metric")
        if not (np.isfinite(max_length) and max_length > 0):
            raise ParameterError(f"max_length must be a finite number > 0, got {max_length!r}")
    return active, mf, metric, protect


def _first_per_group(g: np.ndarray, *keys) -> np.ndarray:
    """Index of the first element of every group value in ``g`` under lexsort by keys."""
    if len(g) == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort(tuple(keys[::-1]) + (g,)) if keys else np.argsort(g, kind="stable")
    s = g[order]
    first = np.r_[True, s[1:] != s[:-1]]
    return order[first]


def _split_classes(mesh, has_q, elig, pe, piece, P):
    """(classes with a quad face, classes that lost edges to ``~elig`` or fell
    into several pieces) for the pieces ``piece`` (m,) of the eligible edges
    ``pe`` (m,) (a piece lies in one class)."""
    cls = edge_classes(mesh)
    _, _, lab_all = _quad_topology(mesh)
    n_classes = int(_sheets_jit.rank_ends(lab_all, np.flatnonzero(has_q))[1])
    cls_e = cls[pe]
    ncls = int(cls.max()) + 1
    cls_of_piece = np.zeros(P, np.int64)
    cls_of_piece[piece] = cls_e
    pieces_per_class = np.bincount(cls_of_piece, minlength=ncls)
    lost = np.zeros(ncls, bool)
    lost[cls[has_q & ~elig]] = True
    has_el = np.zeros(ncls, bool)
    has_el[cls_e] = True
    return n_classes, int(((pieces_per_class > 1) | (lost & has_el)).sum())


def plan_sheets(mesh, *, active=None, max_fraction: float = 0.5, metric=None, seed: int = 0,
                protect=None, max_length: float | None = None, feature_angle: float = 45.0,
                turning_angle: float = 30.0, edge_mask=None) -> SheetPlan:
    """Choose sheet (3D) / chord (2D) collapses of the structured region.

    Parameters (keyword-only after ``mesh``)
    ----------------------------------------
    active : (N,) bool, optional; only pieces whose every edge has both ends
        active are proposed (default: all points).
    max_fraction : float in (0, 1]; the proposed pieces remove at most this
        fraction of the points (highest priority first).
    metric : (N, d, d) float64, optional, the coarsened point metric: pieces
        whose edges are short in it (finer than the target) go first.
    seed : seed of the deterministic tie-breaking hash.
    protect : (N, ) bool, optional, extra points never removed.
    max_length : float, optional (needs ``metric``): pieces whose mean metric
        edge length exceeds it are not proposed.
    feature_angle, turning_angle : degrees, see :func:`sheet_protect`.
    edge_mask : (E,) bool, optional, over ``topology.edges(mesh)``: only these
        edges may be collapsed (e.g. the classes that run along the thin
        direction); the others are treated like edges of unstructured cells.

    Returns a :class:`SheetPlan` (candidates for
    ``collapse(mesh, c.remove, c.keep, group=c.group, priority=c.priority,
    protect=sheet_protect(mesh))`` and counts).
    """
    active, mf, metric, protect = _check_opts(mesh, active, max_fraction, metric, protect, max_length)
    n = mesh.n_points
    E = T.edges(mesh)
    nE = len(E)
    ei = T.edge_index(mesh)
    # edges of a quad face; their ends are linked across the faces
    Qall, qe_all, lab_all = _quad_topology(mesh)
    has_q, cross = _quad_edges(mesh)
    # 1. structured edges: in no tetrahedron, pyramid or triangle, in a quad face
    elig = has_q.copy()
    if edge_mask is not None:
        edge_mask = np.asarray(edge_mask, bool)
        if edge_mask.shape != (nE,):
            raise ParameterError(f"edge_mask must have shape ({nE},) (one flag per edge), got {edge_mask.shape}")
        elig &= edge_mask
    slot = _pyramid_slots(mesh)
    ape_e, ape_c = [], []
    for b, ce, sl in zip(mesh.cells, ei.cell_edges, slot):
        if b.type in UNSTRUCTURED_TYPES and len(b):
            elig[ce[~sl].ravel()] = False
        if sl.any():
            ape_e.append(ce[sl][:, :4].ravel())  # the base edges 0-1, 1-2, 2-3, 3-0
            ape_c.append(np.repeat(b.data[sl][:, 4], 4))
    ape_e = np.concatenate(ape_e) if ape_e else np.zeros(0, np.int64)
    ape_c = np.concatenate(ape_c) if ape_c else np.zeros(0, np.int64)
    whole = bool((elig == has_q).all())
    lab = lab_all if whole else _end_components(nE, Qall, qe_all, elig)
    # pieces of the eligible edges, numbered 0..P-1 by their (sorted) pair of end components
    pe = np.flatnonzero(elig)  # edge of each eligible entry
    piece, P = _sheets_jit.rank_ends(lab, pe)
    P = int(P)
    if whole:
        # nothing dropped: the pieces are the classes of the quad faces' edges
        n_classes, n_split = P, 0
    else:
        n_classes, n_split = _split_classes(mesh, has_q, elig, pe, piece, P)
    empty = SheetPlan(Candidates.empty(), np.zeros(0, np.int64), n_classes, P, n_split, 0, 0, 0, 0, 0, 0, 0)
    if P == 0:
        return empty
    # 2. sides: A = the end component of end 0 of the piece's first edge; bad:
    # Moebius pieces and points on both sides; multiA/B: a point used by two
    # edges of one side (that side cannot be removed)
    a_pt, b_pt, bad, multiA, multiB = _sheets_jit.piece_sides(piece, pe, lab, E, P, n)
    n_moebius = int(bad.sum())
    # inactive pieces and the removal rules of each side
    R = _rules(mesh, protect=protect, feature_angle=feature_angle, turning_angle=turning_angle)
    inact, canA, canB, nbA, nbB, minA, minB = _sheets_jit.side_rules(
        piece, pe, a_pt, b_pt, multiA, multiB, np.ascontiguousarray(active), P, n,
        R.hard, R.bnd, R.bedge, R.curve, R.fedge, R.pz, R.ez, R.pcz, R.ecz)
    inact &= ~bad
    no_side = ~(canA | canB) & ~bad & ~inact
    ok = ~bad & ~inact & (canA | canB)
    # metric length
    too_long = np.zeros(P, bool)
    # mean edge length per piece, in the metric or (without one) Euclidean: the
    # shortest sheets (finest direction) go first
    if metric is not None:
        L = metric_edge_length(mesh.points, metric, E[pe])
    else:
        L = np.linalg.norm(mesh.points[E[pe, 1]] - mesh.points[E[pe, 0]], axis=1)
    Lm = np.bincount(piece, weights=L, minlength=P) / np.maximum(np.bincount(piece, minlength=P), 1)
    if max_length is not None:
        too_long = ok & (Lm > max_length)
        ok &= ~too_long
    # rank by length (ties: equal rank), in (0, 1]: 1 for the shortest
    uL, rk = np.unique(np.round(Lm / max(float(Lm.max()), 1e-300), 9), return_inverse=True)
    score = 1.0 - rk.ravel() / max(len(uL), 1)
    cand = np.flatnonzero(ok)
    n_el = len(cand)
    base = dict(n_classes=n_classes, n_pieces=P, n_split=n_split, n_moebius=n_moebius,
                n_inactive=int(inact.sum()), n_no_side=int(no_side.sum()), n_too_long=int(too_long.sum()),
                n_eligible=n_el)
    if n_el == 0:
        return SheetPlan(Candidates.empty(), np.zeros(0, np.int64), n_proposed=0, n_capped=0, **base)
    # 3. piece graph among the eligible pieces: touching (a shared point) and crossing (a shared quad face)
    loc = np.full(P, -1, np.int64)
    loc[cand] = np.arange(n_el)
    ent = ok[piece]
    pl = loc[piece[ent]]
    # touching pairs (ti < tj) and, per pair, whether each one's A / B side touches the other
    ti, tj, uA, uB, vA, vB = _sheets_jit.piece_graph(pl, a_pt[ent], b_pt[ent], n_el, n)
    # crossings: the two opposite-edge pairs of one quad face in two eligible pieces
    pe_loc = np.full(nE, -1, np.int64)
    pe_loc[pe] = loc[piece]
    is_cross = _sheets_jit.crossing_flags(cross, pe_loc, n_el, ti, tj)
    # parity of the breadth-first level in the parallel graph, rooted at a family's end
    par = ~is_cross
    pi, pj = ti[par], tj[par]
    Gp = sp.csr_matrix((np.ones(len(pi)), (pi, pj)), shape=(n_el, n_el))
    Gp = Gp + Gp.T
    ncomp, comp = connected_components(Gp, directed=False)
    deg = np.diff(Gp.indptr)
    h = hash_priority(n_el, seed)
    roots = _first_per_group(comp, deg, h)
    lev = dijkstra(Gp, directed=False, unweighted=True, indices=roots, min_only=True)
    lev = np.where(np.isfinite(lev), lev, 0).astype(np.int64)
    pri = 2.0 * (lev % 2 == 0) + 0.9 * score[cand] + 0.1 * h
    sel = luby_mis(n_el, np.c_[ti, tj], pri, active=np.ones(n_el, bool), forced=np.zeros(n_el, bool))
    chosen = np.flatnonzero(sel)
    # cap: at most max_fraction of the points removed, highest priority first
    size = np.bincount(pl, minlength=n_el).astype(np.int64)
    order = chosen[np.argsort(-pri[chosen], kind="stable")]
    allow = int(np.floor(mf * n))
    fits = np.cumsum(size[order]) <= allow
    n_capped = int((~fits).sum())
    chosen = np.sort(order[fits])
    take = np.zeros(n_el, bool)
    take[chosen] = True
    m = take[pl]
    # side to remove: the one with fewer boundary points; ties: the side facing the
    # parallel neighbours of higher level (away from the family's root), so that in a
    # block every kept layer absorbs exactly one removed layer; then the larger min id
    tA, tB = np.zeros(P), np.zeros(P)
    if len(pi):
        # both directions of every parallel pair, from the chosen piece qi towards qj
        qi, qj = np.r_[pi, pj], np.r_[pj, pi]
        hitA, hitB = np.r_[uA[par], vA[par]], np.r_[uB[par], vB[par]]
        keep_pair = take[qi]
        qi, qj, hitA, hitB = qi[keep_pair], qj[keep_pair], hitA[keep_pair], hitB[keep_pair]
    if len(pi) and len(qi):
        d = np.sign(lev[qj] - lev[qi]).astype(np.float64)
        np.add.at(tA, cand[qi], d * hitA)
        np.add.at(tB, cand[qi], d * hitB)
    prefer_A = (nbA < nbB) | ((nbA == nbB) & ((tA > tB) | ((tA == tB) & (minA > minB))))
    remove_A = canA & (prefer_A | ~canB)
    grp_of = np.full(n_el, -1, np.int64)
    grp_of[chosen] = np.arange(len(chosen))
    pieces_m = piece[ent][m]
    rA = remove_A[pieces_m]
    am, bm = a_pt[ent][m], b_pt[ent][m]
    rem = np.where(rA, am, bm).astype(np.int64)
    kp = np.where(rA, bm, am).astype(np.int64)
    grp = grp_of[pl[m]]
    order = np.lexsort((rem, grp))
    rem, kp, grp = rem[order], kp[order], grp[order]
    sedges = pe[ent][m][order]
    if len(ape_e):
        # pyramid slots crossed by a chosen piece: the apex goes to the slot's
        # smallest kept corner, so that all six pyramids vanish with the layer
        e_grp = np.full(nE, -1, np.int64)
        e_keep = np.full(nE, -1, np.int64)
        e_grp[sedges] = grp
        e_keep[sedges] = kp
        hit = e_grp[ape_e] >= 0
        if hit.any():
            cc, gg, kk = ape_c[hit], e_grp[ape_e[hit]], e_keep[ape_e[hit]]
            kmin = np.full(n, n, np.int64)
            gmin = np.full(n, np.iinfo(np.int64).max)
            gmax = np.full(n, -1, np.int64)
            np.minimum.at(kmin, cc, kk)
            np.minimum.at(gmin, cc, gg)
            np.maximum.at(gmax, cc, gg)
            ap = np.unique(cc)
            ap = ap[(gmin[ap] == gmax[ap]) & active[ap]]
            eid = _edge_lookup(mesh, ap, kmin[ap])
            ok_ap = (eid >= 0)
            ok_ap[ok_ap] &= _removable(R, eid[ok_ap], ap[ok_ap])
            ap, eid = ap[ok_ap], eid[ok_ap]
            rem = np.r_[rem, ap]
            kp = np.r_[kp, kmin[ap]]
            grp = np.r_[grp, gmax[ap]]
            sedges = np.r_[sedges, eid]
            o2 = np.lexsort((rem, grp))
            rem, kp, grp, sedges = rem[o2], kp[o2], grp[o2], sedges[o2]
    prio = pri[chosen][grp]
    cands = Candidates(rem, kp, grp, prio, np.full(len(rem), SHEET_KIND, np.int8))
    return SheetPlan(cands, sedges, n_proposed=len(chosen), n_capped=n_capped, **base)


def sheet_candidates(mesh, *, active=None, max_fraction: float = 0.5, metric=None, seed: int = 0,
                     protect=None, max_length: float | None = None, edge_mask=None) -> Candidates:
    """The candidates of :func:`plan_sheets` (one group per chosen sheet piece;
    ``remove[i] -> keep[i]`` for every edge of the piece, all towards one side)."""
    return plan_sheets(mesh, active=active, max_fraction=max_fraction, metric=metric, seed=seed,
                       protect=protect, max_length=max_length, edge_mask=edge_mask).candidates


# --------------------------------------------------------------------------- driver
@dataclass(frozen=True, eq=False)
class SheetCollapseResult:
    """Result of :func:`collapse_sheets`.

    mesh : the coarsened HybridMesh.
    fine_to_coarse : (n_fine,) int64 coarse point of every input point.
    point_parent : (n_coarse,) int64 input index of every surviving point.
    passes : list of dicts, per pass: the plan's counts, ``accepted_sheets``,
        ``points_removed``, ``cells``.
    """

    mesh: object
    fine_to_coarse: np.ndarray
    point_parent: np.ndarray
    passes: list = field(default_factory=list)


def collapse_sheets(mesh, *, passes: int = 3, active=None, metric=None, protect=None, seed: int = 0,
                    max_fraction: float = 0.5, max_length: float | None = None, min_quality: float = 0.05,
                    orientation: float | None = None) -> SheetCollapseResult:
    """Plan and collapse sheets for up to ``passes`` passes (each pass mostly
    one direction of each structured block; 3 passes: every direction in 3D).

    ``active`` / ``metric`` / ``protect`` are arrays of the input mesh, carried
    to each pass's mesh through the surviving points. Stops early when a pass
    accepts nothing. The collapses use ``protect | sheet_protect(mesh)``.
    """
    from .collapse import collapse
    from ..model import geometry as G

    if int(passes) < 1:
        raise ParameterError(f"passes must be >= 1, got {passes!r}")
    n0 = mesh.n_points
    active, _, metric, protect = _check_opts(mesh, active, max_fraction, metric, protect, max_length)
    if orientation is None:
        orientation = G.mesh_orientation(mesh)
    cur = mesh
    f2c = np.arange(n0, dtype=np.int64)
    pp = np.arange(n0, dtype=np.int64)
    log = []
    for k in range(int(passes)):
        prot = protect[pp] if protect is not None else None
        plan = plan_sheets(cur, active=active[pp], max_fraction=max_fraction,
                           metric=None if metric is None else metric[pp], seed=seed + k, protect=prot,
                           max_length=max_length)
        c = plan.candidates
        st = plan.stats()
        if len(c) == 0:
            st.update(accepted_sheets=0, points_removed=0, cells=cur.n_cells)
            log.append(st)
            break
        hard = sheet_protect(cur)
        if prot is not None:
            hard = hard | prot
        res = collapse(cur, c.remove, c.keep, group=c.group, priority=c.priority, protect=hard,
                       min_quality=min_quality, orientation=orientation)
        acc = np.asarray(res.accepted)
        st.update(accepted_sheets=int(len(np.unique(c.group[acc]))), points_removed=int(acc.sum()),
                  cells=res.mesh.n_cells)
        log.append(st)
        f2c = res.fine_to_coarse[f2c]
        pp = pp[res.point_parent]
        cur = res.mesh
        if not acc.any():
            break
    return SheetCollapseResult(cur, f2c, pp, log)
