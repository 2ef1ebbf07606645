"""The multigrid sequence of meshes: analysis + selection + contraction +
smoothing per level, parent maps and reports (CONTRACT.md, ``mc.coarsen``).

One level (paper, "The proposed algorithm, in brief"):

1. analysis of the current mesh (:func:`metriccoarsen.volume.analysis.analyse`):
   point metric, H-shock, coarsened metric, anisotropy classes, layers;
2. boundary-layer/wake chords (every other layer merged towards the wall),
   as compound collapses;
3. semi-coarsening of the anisotropic points outside the layers, along their
   smallest size;
4. full coarsening of the isotropic points (spacing criterion, maximal
   independent set), with a second try towards the next-nearest kept point for
   collapses the validity checks refused;
5. smoothing of the free interior points.

Each stage recomputes its candidates on the mesh the previous stage left, so a
candidate never points at a vanished point.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from . import _hierarchy_jit
from ..model import geometry as G
from ..model import topology as T
from ..model.errors import ParameterError


#: an edge class is collapsed as a sheet when its mean length in the coarsened
#: metric is below this (an edge of the target size has length 1; with C_cf = 2
#: the fine edges measure about 0.5, the ones already coarsened about 1)
SHEET_MAX_LENGTH = 0.75


@dataclass(frozen=True)
class CoarsenOptions:
    """Validated options of :func:`coarsen` (see its docstring)."""

    levels: int = 1
    cf: float = 2.0
    beta: float | None = None
    aniso_threshold: float | None = None
    smooth: int = 1
    hshock: float | None = None
    target_ratio: float | None = None
    isotropic: bool = False
    min_quality: float = 0.05
    min_removed_fraction: float = 0.05
    seed: int = 0
    turning_angle: float = 30.0
    feature_angle: float = 45.0

    def __post_init__(self):
        def bad(name, value, why):
            raise ParameterError(f"{name}={value!r}: {why}")

        if not isinstance(self.levels, (int, np.integer)) or isinstance(self.levels, bool) or self.levels < 1:
            bad("levels", self.levels, "must be an integer >= 1")
        if not (isinstance(self.cf, (int, float)) and math.isfinite(self.cf) and self.cf > 1.0):
            bad("cf", self.cf, "the coarsening factor must be a finite number > 1")
        if self.beta is not None and not (math.isfinite(self.beta) and self.beta > 0):
            bad("beta", self.beta, "must be a finite number > 0")
        if self.aniso_threshold is not None and not (math.isfinite(self.aniso_threshold) and self.aniso_threshold > 1):
            bad("aniso_threshold", self.aniso_threshold, "must be a finite number > 1")
        if not isinstance(self.smooth, (int, np.integer)) or self.smooth < 0:
            bad("smooth", self.smooth, "must be an integer >= 0")
        if self.hshock is not None and not (math.isfinite(self.hshock) and self.hshock > 1):
            bad("hshock", self.hshock, "must be a finite number > 1")
        if self.target_ratio is not None and not (0 < self.target_ratio <= 1):
            bad("target_ratio", self.target_ratio, "must be in (0, 1]")
        if not (0 <= self.min_quality < 1):
            bad("min_quality", self.min_quality, "must be in [0, 1)")


@dataclass(frozen=True)
class CoarsenResult:
    """Result of :func:`coarsen`.

    meshes : list of HybridMesh, finest-but-one to coarsest (level 1 .. n).
    reports : list of dicts (CONTRACT.md ``coarsen --report`` level keys).
    point_parent : per level, (n_coarse,) int64 index of each coarse point in the finer mesh.
    fine_to_coarse : per level, (n_fine,) int64 coarse point each fine point merged into.
    input_report : the ``info`` dict of the input.
    """

    meshes: list
    reports: list
    point_parent: list
    fine_to_coarse: list
    input_report: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The whole ``--report`` JSON object."""
        return {"input": self.input_report, "levels": self.reports}


def coarsen(mesh, *, levels: int = 1, cf: float = 2.0, beta: float | None = None,
            aniso_threshold: float | None = None, smooth: int = 1, hshock: float | None = None,
            target_ratio: float | None = None, isotropic: bool = False, min_quality: float = 0.05,
            seed: int = 0, progress=None, **extra) -> CoarsenResult:
    """Coarsen ``mesh`` into ``levels`` successively coarser meshes.

    Parameters (keyword-only)
    -------------------------
    levels : number of coarse levels (>= 1).
    cf : metric coarsening factor C_cf (> 1; default 2).
    beta : spacing factor of the isotropic criterion (default sqrt(2) in 2D, sqrt(3) in 3D).
    aniso_threshold : h_max / h_min above which a point is anisotropic (analysis default).
    smooth : smoothing passes per level (default 1).
    hshock : H-shock gradation bound (analysis default).
    target_ratio : surfaces: fraction of faces kept; volumes: the lowest
        fraction of points a level may keep (caps the reduction).
    isotropic : ignore anisotropy (plain isotropic coarsening; for comparison).
    min_quality : floor of the new cells' scaled Jacobian relative to the old.
    seed : seed of the deterministic tie-breaking hash.
    progress : optional callable(fraction) or None; a tqdm bar is shown by the CLI.

    The input is never modified. Returns a :class:`CoarsenResult`.
    """
    from .report import mesh_info

    if mesh.is_surface:  # surface mode (graphics): metriccoarsen.surface
        return _coarsen_surface(mesh, levels=levels, target_ratio=target_ratio, smooth=smooth, extra=extra)
    if extra:
        raise ParameterError(f"unknown option(s): {', '.join(sorted(extra))}")
    opts = CoarsenOptions(levels=levels, cf=cf, beta=beta, aniso_threshold=aniso_threshold, smooth=smooth,
                          hshock=hshock, target_ratio=target_ratio, isotropic=isotropic,
                          min_quality=min_quality, seed=seed)
    orientation = G.mesh_orientation(mesh)
    input_info = mesh_info(mesh, orientation=orientation)
    # mirrored cells (all corners negative: a file written with the other
    # orientation, which SU2 itself accepts and flips) are flipped first, so
    # that every level can be held to zero inverted cells
    mesh, flipped = G.reorient_mirrored(mesh, orientation)
    if flipped:
        warnings.warn(f"{flipped} mirrored cells of the input were re-oriented before coarsening", stacklevel=2)
    meshes, reports, parents, f2cs = [], [], [], []
    cur = mesh
    analysis = None
    for lev in range(opts.levels):
        t0 = time.perf_counter()
        coarse, f2c, pp, rep, analysis = coarsen_level(cur, opts, orientation=orientation, analysis=analysis,
                                                       classes_only=lev == opts.levels - 1)
        removed = cur.n_points - coarse.n_points
        rep["time_s"] = round(time.perf_counter() - t0, 4)
        meshes.append(coarse)
        reports.append(rep)
        parents.append(pp)
        f2cs.append(f2c)
        if progress is not None:
            progress((lev + 1) / opts.levels)
        if removed < opts.min_removed_fraction * cur.n_points:
            warnings.warn(
                f"level {lev + 1} removed only {removed} of {cur.n_points} points "
                f"(< {opts.min_removed_fraction:.0%}); stopping after {lev + 1} level(s)",
                stacklevel=2,
            )
            break
        cur = coarse
    if flipped:
        input_info["reoriented_cells"] = flipped
    return CoarsenResult(meshes, reports, parents, f2cs, input_info)


def _coarsen_surface(mesh, *, levels, target_ratio, smooth, extra):
    from ..surface import coarsen_surface_mesh

    meshes, reports, parents, f2cs = [], [], [], []
    cur = mesh
    from .report import mesh_info

    for _ in range(levels):
        t0 = time.perf_counter()
        out, rep, f2c, pp = coarsen_surface_mesh(cur, target_ratio=0.5 if target_ratio is None else target_ratio,
                                                 smooth_iter=smooth, **extra)
        rep = dict(rep)
        rep.setdefault("time_s", round(time.perf_counter() - t0, 4))
        for k, v in _surface_level_keys(cur, out, pp).items():
            rep.setdefault(k, v)
        meshes.append(out)
        reports.append(rep)
        parents.append(pp)
        f2cs.append(f2c)
        cur = out
    return CoarsenResult(meshes, reports, parents, f2cs, mesh_info(mesh))


def _surface_level_keys(fine, coarse, pp) -> dict:
    """The contract's level keys for a surface level: no layers or anisotropy
    classes on a graphics surface; the lost "volume" is the change of the
    enclosed volume (closed surfaces, divergence theorem) or of the area (open
    ones); boundary figures count border points."""

    def border(m):
        e = np.concatenate([np.sort(b.data[:, np.c_[np.arange(b.data.shape[1]), np.roll(np.arange(b.data.shape[1]), -1)]]
                                    .reshape(-1, 2), axis=1) for b in m.cells if len(b)])
        u, cnt = np.unique(e[:, 0] * m.n_points + e[:, 1], return_counts=True)
        pts = np.zeros(m.n_points, bool)
        b1 = u[cnt == 1]
        pts[b1 // m.n_points] = True
        pts[b1 % m.n_points] = True
        return pts

    def enclosed(m):
        vol = 0.0
        for b in m.cells:
            p = m.points[b.data]
            c = p.mean(axis=1, keepdims=True)
            vol += float((np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1) * c[:, 0]).sum()) / 6.0
        return abs(vol)

    bf = border(fine)
    removed = np.ones(fine.n_points, bool)
    removed[pp] = False
    if bf.any():
        vf, vc = total_measure(fine), total_measure(coarse)
    else:
        vf, vc = enclosed(fine), enclosed(coarse)
    return {"anisotropic_points": 0, "layers": 0, "classes": [],
            "lost_volume": abs(vf - vc) / vf if vf > 0 else 0.0,
            "boundary_points_removed": int((removed & bf).sum()),
            "max_boundary_points_removable": int(bf.sum()) // 2}


def _compose(f2c_a, pp_a, f2c_b, pp_b):
    """Compose two contractions a then b: returns (fine_to_coarse, point_parent)."""
    return f2c_b[f2c_a], pp_a[pp_b]


def coarsen_level(mesh, opts: CoarsenOptions, *, orientation: float, analysis=None, classes_only: bool = False):
    """One level; returns (coarse, fine_to_coarse, point_parent, report, analysis).

    ``analysis`` is the coarse mesh's analysis (the next level's input); with
    ``classes_only`` (the last level: no next level) only the coarse mesh's
    anisotropy classes are computed for the report
    (:func:`metriccoarsen.volume.analysis.point_classes`, the same values) and the
    returned analysis is None.
    """
    from .analysis import analyse, point_classes
    from .collapse import collapse
    from . import selection as S
    from . import sheets as SH
    from .report import mesh_info
    from .smoothing import smooth as smooth_mesh

    a = analysis if analysis is not None else analyse(
        mesh, cf=opts.cf, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold)
    n0 = mesh.n_points
    aniso = np.asarray(a.anisotropic, bool).copy()
    layer = np.asarray(a.layer).copy()
    if opts.isotropic:
        aniso[:] = False
        layer[:] = -1
    else:
        layer = S.structured_layers(mesh, layer, wake=np.asarray(a.wake_layer, bool))
    protect0 = S.corner_points(mesh, turning_angle=opts.turning_angle, feature_angle=opts.feature_angle)
    hdir0 = a.directions[:, :, 0]  # smallest-size direction (column 0: ascending sizes)
    beta = opts.beta if opts.beta is not None else (math.sqrt(2.0) if mesh.dim == 2 else math.sqrt(3.0))

    cur = mesh
    f2c = np.arange(n0, dtype=np.int64)
    pp = np.arange(n0, dtype=np.int64)
    stage_counts = {}

    used = [None]  # the candidates the last run() passed to collapse (after the cap)
    min_points = int(math.ceil(opts.target_ratio * n0)) if opts.target_ratio is not None else 0

    def run(cands, name, protect, min_quality=opts.min_quality):
        nonlocal cur, f2c, pp
        if opts.target_ratio is not None:
            # --target-ratio caps the reduction of the level: never propose more
            # removals than the points above target_ratio * n_input
            cands = _cap(cands, cur.n_points, min_points)
        used[0] = cands
        if len(cands) == 0:
            stage_counts[name] = 0
            return None
        res = collapse(cur, cands.remove, cands.keep, group=cands.group, priority=cands.priority,
                       protect=protect, min_quality=min_quality, orientation=orientation)
        stage_counts[name] = int(np.asarray(res.accepted).sum())
        f2c, pp = _compose(f2c, pp, res.fine_to_coarse, res.point_parent)
        cur = res.mesh
        return res

    # per-point arrays of the current mesh, through pp (index into the level's input)
    def cur_arr(x):
        return x[pp]

    # 1. chords / sheets of the layered regions (boundary layer and wake)
    if not opts.isotropic and (layer > 0).any():
        # (refused chords are not retried as single collapses: those turn the
        # layer's quads into triangles and hexahedra into pyramids; whatever
        # structured part they leave is taken by the sheet stage below)
        c = S.chord_candidates(cur, cur_arr(layer), cur_arr(hdir0), anisotropic=cur_arr(aniso))
        c = S.prune_candidates(cur, c, orientation=orientation, min_quality=0.0)
        # inside a boundary layer cells are thin by design: a chord is held
        # to validity (no inverted cell, conforming, boundary kept), not to
        # the Euclidean quality floor, which every stretched cell fails
        run(c, "chords", cur_arr(protect0), min_quality=0.0)

    # layered points next to a merged row are done for this level (their thin
    # direction was coarsened); the others (layers the chords could not take,
    # e.g. a trailing-edge fan whose rings run along the wake) fall to the
    # sheet and anisotropic stages below
    layered0 = layer > 0
    e0 = T.edges(mesh)
    removed0 = np.ones(n0, bool)
    removed0[pp] = False
    near = removed0.copy()
    near[e0[removed0[e0[:, 0]], 1]] = True
    near[e0[removed0[e0[:, 1]], 0]] = True
    done0 = layered0 & near
    todo_layer = np.where(done0, layer, -1)  # layer index of points still to be handled by layers

    # 2. structured parts outside the done layers: whole sheets (3D) / chords
    # (2D) whose edges are short in the coarsened metric (the spacing
    # criterion, applied to an edge class at a time). This removes every other
    # z-layer of an extruded mesh whose thinnest size is z (the paper's Tables
    # 9 and 13), every other column of an extruded triangle mesh, and every
    # other sheet of an isotropic hex block, keeping cell types. Edges of the
    # done layers along their thin direction are left out, so a boundary layer
    # is not semi-coarsened twice in one level. One direction family per pass.
    hdir0c = np.ascontiguousarray(hdir0, dtype=np.float64)  # (N0, d)
    done0c = np.ascontiguousarray(todo_layer > 0)  # (N0,) points of the done layers
    for sweep in range(2 * mesh.dim):
        e = T.edges(cur)
        # edges along the thin direction of a done end are left out; the
        # unit edge vectors only for the edges with a done end (compiled,
        # the numpy form in _thin_edge_mask_numpy)
        mask = _hierarchy_jit.thin_edge_mask(e, cur.points, pp, hdir0c, done0c, 0.7)
        c = SH.sheet_candidates(cur, active=None, metric=cur_arr(a.coarse_metric), max_length=SHEET_MAX_LENGTH,
                                seed=opts.seed + sweep, protect=SH.sheet_protect(cur), edge_mask=mask)
        c = _drop_lone_hex_edges(cur, c)
        res = run(c, f"sheets{sweep}", SH.sheet_protect(cur), min_quality=0.0 if not opts.isotropic else opts.min_quality)
        if res is None or not np.asarray(res.accepted).any():
            break

    # 2b. partial sheets along the thin direction: where a sheet crosses both
    # regions whose thin direction it follows and regions where it does not
    # (an extruded mesh whose z spacing is the thinnest size only far from the
    # wall), the piece along the thin direction goes on its own; the cells on
    # its rim become pyramids / tetrahedra through the transition table
    if not opts.isotropic:
        cmetric0 = np.ascontiguousarray(a.coarse_metric, dtype=np.float64)
        for sweep in range(2):
            e = T.edges(cur)
            an = cur_arr(aniso) & (cur_arr(todo_layer) <= 0)
            if not an.any():
                break
            # short edges between free anisotropic points along both ends'
            # thin direction; lengths and vectors only for the edges between
            # two such points (compiled, the numpy form in
            # _aligned_edge_mask_numpy)
            mask = _hierarchy_jit.aligned_edge_mask(e, cur.points, pp, hdir0c, an, cmetric0, SHEET_MAX_LENGTH, 0.8)
            if not mask.any():
                break
            c = SH.sheet_candidates(cur, active=None, metric=cur_arr(a.coarse_metric), seed=opts.seed + 11 + sweep,
                                    protect=SH.sheet_protect(cur), edge_mask=mask)
            c = _drop_lone_hex_edges(cur, c)
            res = run(c, f"aligned_pieces{sweep}", SH.sheet_protect(cur), min_quality=0.0)
            if res is None or not np.asarray(res.accepted).any():
                break

    # 3. unstructured anisotropic points outside the layers: single collapses
    # along their smallest size
    if not opts.isotropic:
        act = cur_arr(aniso) & (cur_arr(todo_layer) <= 0) & ~_structured_only(cur)
        if act.any():
            e = T.edges(cur)
            Mc = cur_arr(a.coarse_metric)
            conf, L = S.spacing_conflicts(cur, Mc, beta=beta, e=e)
            conf &= S.aligned_conflicts(cur, cur_arr(hdir0), e=e)
            pr = S.hash_priority(cur.n_points, opts.seed)
            c = S.mis_candidates(cur, conflict=conf, length=L, active=act, protect=cur_arr(protect0),
                                 priority=pr, kind=1, e=e)
            run(c, "anisotropic", cur_arr(protect0))

    # 4. unstructured isotropic points: spacing criterion, maximal independent set. The
    # set is chosen once; the collapses the validity checks refused get up to
    # two more tries on the updated mesh (nearest, then second-nearest kept
    # neighbour), with the kept set frozen so no extra points go.
    act = ~cur_arr(aniso) & (cur_arr(layer) <= 0) & ~_structured_only(cur)
    if act.any():
        e = T.edges(cur)
        Mc = cur_arr(a.coarse_metric)
        conf, L = S.spacing_conflicts(cur, Mc, beta=beta, e=e)
        prot = cur_arr(protect0)
        pr = S.hash_priority(cur.n_points, opts.seed) + 2.0 * prot + 1.0 * T.boundary_points(cur)
        c = S.mis_candidates(cur, conflict=conf, length=L, active=act, protect=prot, priority=pr, kind=2, e=e)
        kept = act.copy()
        kept[c.remove] = False
        res = run(c, "isotropic", prot)
        c = used[0]
        kept = act.copy()
        kept[c.remove] = False
        for rank in (0, 1):
            if res is None or np.asarray(res.accepted).all():
                break
            left = res.fine_to_coarse[c.remove[~np.asarray(res.accepted)]]
            kept = _moved_mask(kept, res.fine_to_coarse, cur.n_points)
            todo = np.zeros(cur.n_points, bool)
            todo[left] = True
            e = T.edges(cur)
            Mc = cur_arr(a.coarse_metric)
            conf, L = S.spacing_conflicts(cur, Mc, beta=beta, e=e)
            rem, tgt = S.nearest_target(todo, kept, e[conf], L[conf], rank=rank)
            # boundary points only along their boundary edges
            bnd = T.boundary_points(cur)
            be = S.boundary_edge_mask(cur, e)
            okb = ~bnd[rem] | _is_boundary_edge(rem, tgt, e[be], cur.n_points)
            rem, tgt = rem[okb], tgt[okb]
            c = S.Candidates(rem, tgt, np.arange(len(rem), dtype=np.int64), np.ones(len(rem)),
                             np.full(len(rem), 2, np.int8))
            res = run(c, f"isotropic_retry{rank}", cur_arr(protect0))

    # 5. smoothing of free interior points
    if opts.smooth > 0:
        # only points of the unstructured part move (all their cells triangles or
        # tetrahedra): structured rows and extruded layers keep their planes
        free = ~cur_arr(aniso) & (cur_arr(layer) <= 0) & ~cur_arr(protect0) & _simplex_only(cur)
        cur, _ = smooth_mesh(cur, free=free, passes=opts.smooth, metric=cur_arr(a.coarse_metric),
                             orientation=orientation)

    rep = mesh_info(cur, orientation=orientation)
    if classes_only:
        ccls, _ = point_classes(cur, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold,
                                class_edges=a.class_edges)
        ac = None
        coarse_classes = SimpleNamespace(aniso_class=ccls)
    else:
        ac = analyse(cur, cf=opts.cf, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold,
                     class_edges=a.class_edges)
        coarse_classes = ac
    rep.update(level_report(mesh, cur, a, f2c, pp, orientation=orientation, protect=protect0,
                            coarse_analysis=coarse_classes))
    rep["stages"] = stage_counts
    return cur, f2c, pp, rep, ac


def _thin_edge_mask_numpy(cur, e, hd, dn):
    """Reference form of :func:`metriccoarsen.volume._akernels.thin_edge_mask`: e
    (E, 2) edges of ``cur``, hd (N, d) thin directions and dn (N,) bool done
    points of the current points -> (E,) bool."""
    d = hd.shape[1]
    v = (cur.points[e[:, 1]] - cur.points[e[:, 0]])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    mask = np.ones(len(e), bool)
    for j in (0, 1):
        mask &= ~(dn[e[:, j]] & (np.abs((v * hd[e[:, j]]).sum(1)) >= 0.7))
    return mask


def _aligned_edge_mask_numpy(cur, e, hd, an, Mc):
    """Reference form of :func:`metriccoarsen.volume._akernels.aligned_edge_mask`:
    hd (N, d), an (N,) bool, Mc (N, d, d) of the current points -> (E,) bool."""
    from . import selection as S

    d = hd.shape[1]
    v = (cur.points[e[:, 1]] - cur.points[e[:, 0]])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    L = S.metric_edge_length(cur.points, Mc, e)
    mask = L < SHEET_MAX_LENGTH
    for j in (0, 1):
        mask &= an[e[:, j]] & (np.abs((v * hd[e[:, j]]).sum(1)) >= 0.8)
    return mask


def _drop_lone_hex_edges(mesh, c):
    """Leave out the groups that collapse a single edge of a hexahedron: a
    hexahedron with one collapsed edge is a 7-node cell, ILLEGAL in the
    transition table, so the mechanism would only spend rounds refusing it."""
    hexes = [b.data for b in mesh.cells if b.type == "hexahedron" and len(b)]
    if not hexes or len(c) == 0:
        return c
    from ..model import cells as C
    from . import selection as S

    n = mesh.n_points
    size = np.bincount(c.group)
    lone = np.flatnonzero(size[c.group] == 1)
    if not len(lone):
        return c
    # only the hexahedra touching a lone candidate's removed point can hold its edge
    mark = np.zeros(n, bool)
    mark[c.remove[lone]] = True
    he = np.concatenate([h[mark[h].any(axis=1)][:, C.EDGES["hexahedron"]].reshape(-1, 2) for h in hexes])
    hk = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
    ck = np.minimum(c.remove[lone], c.keep[lone]) * n + np.maximum(c.remove[lone], c.keep[lone])
    bad = np.zeros(len(c), bool)
    bad[lone[np.isin(ck, hk)]] = True
    if not bad.any():
        return c
    k = ~bad
    return S.Candidates(c.remove[k], c.keep[k], c.group[k], c.priority[k], c.kind[k])


def _structured_only(mesh) -> np.ndarray:
    """(N,) bool: points all of whose cells are quads, hexahedra or wedges (the
    inside of structured regions, coarsened by sheets, never by single collapses)."""
    ok = np.ones(mesh.n_points, bool)
    for b in mesh.cells:
        if b.type not in ("quad", "hexahedron", "wedge") and len(b):
            ok[b.data.ravel()] = False
    return ok


def _simplex_only(mesh) -> np.ndarray:
    """(N,) bool: points all of whose cells are triangles or tetrahedra."""
    ok = np.ones(mesh.n_points, bool)
    for b in mesh.cells:
        if b.type not in ("triangle", "tetra") and len(b):
            ok[b.data.ravel()] = False
    return ok


def _moved_mask(mask, f2c, n_new):
    """A point mask carried through a contraction (the masked points must survive)."""
    out = np.zeros(n_new, bool)
    out[f2c[np.flatnonzero(mask)]] = True
    return out


def _is_boundary_edge(a, b, be, n):
    """(m,) bool: (a[i], b[i]) is one of the edges ``be`` (Eb, 2, sorted)."""
    k = np.minimum(a, b) * n + np.maximum(a, b)
    return np.isin(k, be[:, 0] * n + be[:, 1])


def _cap(c, n_points, min_points):
    """Keep whole groups, highest priority first, while they remove at most
    ``n_points - min_points`` points."""
    allow = max(n_points - min_points, 0)
    if len(c) <= allow:
        return c
    size = np.bincount(c.group)
    gp = np.full(len(size), -np.inf)
    np.maximum.at(gp, c.group, c.priority)
    groups = np.flatnonzero(size > 0)
    order = groups[np.lexsort((groups, -gp[groups]))]
    ok = np.zeros(len(size), bool)
    ok[order[np.cumsum(size[order]) <= allow]] = True
    sel = np.flatnonzero(ok[c.group])
    return type(c)(c.remove[sel], c.keep[sel], c.group[sel], c.priority[sel], c.kind[sel])


def total_measure(mesh) -> float:
    """Sum of the cells' absolute areas / volumes (block by block; once per mesh
    object, shared with ``geometry.mesh_orientation``)."""
    return float(sum(a for _, a in G.block_measure_sums(mesh)))


def level_report(fine, coarse, a, f2c, pp, *, orientation, protect, coarse_analysis) -> dict:
    """The level keys of the report besides ``info``'s: anisotropic points,
    layers, the classes table (paper Table 2), lost volume, boundary figures."""
    n_fine = fine.n_points
    removed = np.ones(n_fine, bool)
    removed[pp] = False
    cls = np.asarray(a.aniso_class)
    ncls = int(cls.max()) if len(cls) else 0
    # classes on the coarse mesh: the coarse points' own stretching, binned with
    # the fine level's class edges (the analysis of the coarse mesh, which the
    # next level reuses)
    ccls = np.asarray(coarse_analysis.aniso_class)
    table = []
    fine_n = [int((cls == k).sum()) for k in range(1, ncls + 1)]
    rem_n = [int((removed & (cls == k)).sum()) for k in range(1, ncls + 1)]
    coarse_n = [int((ccls == k).sum()) for k in range(1, ncls + 1)]
    for k in range(1, ncls + 1):
        i = k - 1
        # survivors of class k plus survivors of higher classes that moved down to lower classes
        inflow = sum(fine_n[j] - rem_n[j] - coarse_n[j] for j in range(i + 1, ncls))
        table.append({"class": f"C{k}", "fine": fine_n[i], "removed": rem_n[i], "coarse": coarse_n[i],
                      "max_allowed": fine_n[i] - rem_n[i] + max(inflow, 0)})
    vf = total_measure(fine)
    vc = total_measure(coarse)
    bnd = np.asarray(T.point_zones(fine).sum(axis=1)).ravel() > 0
    n_b = int(bnd.sum())
    apex = int((protect & bnd).sum())
    max_cb = max((n_b - apex) // 2, 0)
    lost_each = boundary_point_lost_measure(fine, bnd & ~protect)
    max_lost = float(np.sort(lost_each)[::-1][:max_cb].sum()) / vf if vf > 0 else 0.0
    return {
        "max_lost_volume": max_lost,
        "anisotropic_points": int(np.asarray(a.anisotropic).sum()),
        "layers": int(a.n_layers),
        "classes": table,
        "lost_volume": abs(vf - vc) / vf if vf > 0 else 0.0,
        "boundary_points_removed": int((removed & bnd).sum()),
        "max_boundary_points_removable": max_cb,
        "points_removed": int(removed.sum()),
    }


def boundary_point_lost_measure(mesh, mask) -> np.ndarray:
    """(N,) area (2D) or volume (3D) lost by removing each masked boundary point
    (paper, ``lostAppexesVol``): 2D, the triangle (previous, point, next) along
    its boundary curve; 3D, the cone between the point and its flattened
    umbrella of boundary faces, ``|sum_f (p - c) . n_f A_f| / 3`` with ``c`` the
    mean of the umbrella's other nodes. 0 elsewhere."""
    n = mesh.n_points
    out = np.zeros(n)
    if mesh.dim == 2:
        f = np.concatenate([b.data for b in mesh.facets if len(b)]) if mesh.n_facets else np.zeros((0, 2), int)
        if not len(f):
            return out
        P = mesh.points[:, :2]
        nxt = np.full(n, -1)
        prv = np.full(n, -1)
        nxt[f[:, 0]] = f[:, 1]
        prv[f[:, 1]] = f[:, 0]
        ok = mask & (nxt >= 0) & (prv >= 0)
        i = np.flatnonzero(ok)
        u = P[prv[i]] - P[i]
        v = P[nxt[i]] - P[i]
        out[i] = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        return out
    acc = np.zeros((n, 3))
    ring = np.zeros((n, 3))
    cnt = np.zeros(n)
    for f in T.boundary_faces(mesh).values():
        p = mesh.points[f]
        c = p.mean(axis=1, keepdims=True)
        an = 0.5 * np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1)  # area-weighted normal
        k = f.shape[1]
        ps = p.sum(axis=1)
        for j in range(k):
            # np.add.at's sums, compiled (rows added in face order)
            fj = np.ascontiguousarray(f[:, j], dtype=np.int64)
            _hierarchy_jit.add_rows_at(acc, fj, np.ascontiguousarray(an))
            others = (ps - p[:, j]) / (k - 1)
            _hierarchy_jit.add_rows_at(ring, fj, others)
            cnt += np.bincount(fj, minlength=n)
    ok = mask & (cnt > 0)
    c = ring[ok] / cnt[ok, None]
    out[ok] = np.abs(((mesh.points[ok] - c) * acc[ok]).sum(1)) / 3.0
    return out
