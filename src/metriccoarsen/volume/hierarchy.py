"""The multigrid sequence of meshes: analysis + selection + contraction +
smoothing per level, parent maps and reports (CONTRACT.md, ``mc.coarsen``).

One level (paper, "The proposed algorithm, in brief"):

1. analysis of the current mesh (:func:`metriccoarsen.volume.analysis.analyse`):
   point metric, H-shock, coarsened metric, anisotropy classes, layers;
2. boundary-layer/wake chords (every other layer merged towards the wall),
   as compound collapses;
3. sheets (3D) / chords (2D) of the structured parts outside the done layers
   whose edges are short in the coarsened metric, then the pieces of sheets
   that run along the thin direction;
4. semi-coarsening of the anisotropic points outside the layers, along their
   smallest size;
5. full coarsening of the isotropic points (spacing criterion, maximal
   independent set), with two more tries towards the nearest, then the
   second-nearest kept point for collapses the validity checks refused;
6. smoothing of the free interior points;
7. the level's report and the analysis of the coarse mesh (the next level's).

:func:`coarsen_level` reads as these stages; a small :class:`_Level` carries
the current mesh and its maps to the level's input between them. Each stage
recomputes its candidates on the mesh the previous stage left, so a candidate
never points at a vanished point.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from . import _hierarchy_jit
from . import selection
from . import sheets
from .analysis import analyse, point_classes
from .collapse import collapse
from .report import mesh_info
from .smoothing import smooth as smooth_mesh
from ..model import cells as C
from ..model import geometry as G
from ..model import topology as T
from ..model.errors import ParameterError
from ..surface import levels as surface_levels


#: scaled Jacobian floor of the stages that lift the Euclidean floor (chords,
#: sheets and aligned pieces of layered, anisotropic regions): a cell there may
#: be thin (a thin box's corners stay right angles, scaled Jacobian 1) but never
#: flat (a zero corner determinant: a cell a finite-volume code rejects)
FLAT_QUALITY = 1e-3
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
    max_lost_volume: float = 0.005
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
        if not (isinstance(self.max_lost_volume, (int, float)) and 0 <= self.max_lost_volume <= 1):
            bad("max_lost_volume", self.max_lost_volume, "must be a fraction of the domain in [0, 1]")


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
            max_lost_volume: float = 0.005, seed: int = 0, progress=None, **extra) -> CoarsenResult:
    """Coarsen ``mesh`` into ``levels`` successively coarser meshes.

    Parameters
    ----------
    mesh : HybridMesh, a 2D / 3D volume mesh or a graphics surface (2D cells
        in 3D, coarsened by :mod:`metriccoarsen.surface`).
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
    max_lost_volume : the most area (3D: volume) a level's boundary collapses
        may take from the domain, as a fraction of it (default 0.005).
    seed : seed of the deterministic tie-breaking hash.
    progress : optional callable(fraction) or None; a tqdm bar is shown by the CLI.
    **extra : surfaces only, the other options of
        :func:`metriccoarsen.surface.coarsen_surface`.

    All options are keyword-only. The input is never modified.

    Returns
    -------
    CoarsenResult
        ``meshes`` level 1 .. n (n <= ``levels``: a volume level that removes
        less than ``min_removed_fraction`` of its points is the last),
        per level ``point_parent`` (n_coarse,) int64 and ``fine_to_coarse``
        (n_fine,) int64, the reports and the input's ``info``.
    """
    if mesh.is_surface:  # surface mode (graphics): metriccoarsen.surface
        meshes, reports, parents, f2cs = surface_levels.coarsen_levels(
            mesh, levels=levels, target_ratio=target_ratio, smooth=smooth, options=extra)
        return CoarsenResult(meshes, reports, parents, f2cs, mesh_info(mesh))
    if extra:
        raise ParameterError(f"unknown option(s): {', '.join(sorted(extra))}")
    opts = CoarsenOptions(levels=levels, cf=cf, beta=beta, aniso_threshold=aniso_threshold, smooth=smooth,
                          hshock=hshock, target_ratio=target_ratio, isotropic=isotropic,
                          min_quality=min_quality, max_lost_volume=max_lost_volume, seed=seed)
    orientation = G.mesh_orientation(mesh)
    input_info = mesh_info(mesh, orientation=orientation)
    # mirrored cells (all corners negative: a file written with the other
    # orientation, which SU2 itself accepts and flips) are flipped first, so
    # that every level can be held to zero inverted cells
    mesh, flipped = G.reorient_mirrored(mesh, orientation)
    if flipped:
        warnings.warn(f"{flipped} mirrored cells of the input were re-oriented before coarsening", stacklevel=2)
    # folded cells (no node order makes them valid) stay as they are, frozen
    # with their neighbours (frozen_points); the rest of the mesh is coarsened
    folded = (sum(int(G.inverted_mask(mesh.points, b.type, b.data, orientation).sum()) for b in mesh.cells if len(b))
              if flipped else int(input_info["inverted_cells"]))
    if folded:
        warnings.warn(f"{folded} folded (inverted or degenerate) input cells are kept as they are, frozen with "
                      "their neighbours; the rest of the mesh is coarsened around them", stacklevel=2)
    meshes, reports, parents, f2cs = [], [], [], []
    cur = mesh
    analysis = None
    for lev in range(opts.levels):
        t0 = time.perf_counter()
        coarse, f2c, pp, rep, analysis = coarsen_level(cur, opts, orientation=orientation, analysis=analysis,
                                                       folded=folded > 0,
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
    if folded:
        input_info["folded_cells"] = folded
    return CoarsenResult(meshes, reports, parents, f2cs, input_info)


@dataclass
class _Level:
    """What the stages of one level share.

    Fixed for the level: its input ``mesh`` (N0 points), ``opts``,
    ``orientation``, the input's analysis ``a`` and the per-input-point arrays
    ``aniso`` (N0,) bool, ``layer`` (N0,) int (the structured layers, -1
    none), ``protect`` (N0,) bool corner points and frozen points,
    ``frozen`` (N0,) bool the points of folded input cells and of their
    neighbours (:func:`frozen_points`), ``hdir`` (N0, d) float64
    smallest-size directions; ``beta`` the spacing factor and ``min_points``
    the floor of the target ratio. Updated by :meth:`collapse`: the current
    mesh ``cur``, ``f2c`` (N0,) int64 the current point of each input point,
    ``pp`` (n_cur,) int64 the input point of each current point, and
    ``stages`` the accepted collapses per stage name.
    """

    mesh: object
    opts: CoarsenOptions
    orientation: float
    a: object
    aniso: np.ndarray
    layer: np.ndarray
    protect: np.ndarray
    frozen: np.ndarray
    hdir: np.ndarray
    beta: float
    min_points: int
    cur: object
    f2c: np.ndarray
    pp: np.ndarray
    measure: float = 0.0
    stages: dict = field(default_factory=dict)

    def at(self, x: np.ndarray) -> np.ndarray:
        """A per-point array of the input at the current points (``x[pp]``)."""
        return x[self.pp]

    def collapse(self, cands, name: str, protect: np.ndarray, *, min_quality: float, orthogonality: bool = True):
        """Collapse ``cands`` on the current mesh and carry the maps through.

        With ``target_ratio`` the candidates are first capped (whole groups,
        highest priority first) so the level never goes below ``min_points``.
        Records the accepted count under ``name``.

        Returns
        -------
        res : the :func:`metriccoarsen.volume.collapse.collapse` result, or
            None when no candidate is left.
        cands : the candidates passed (after the cap).
        """
        if self.opts.target_ratio is not None:
            cands = _cap(cands, self.cur.n_points, self.min_points)
        cands = _within_lost_volume(self.cur, cands, self.opts.max_lost_volume, self.measure)
        if len(cands) == 0:
            self.stages[name] = 0
            return None, cands
        res = collapse(self.cur, cands.remove, cands.keep, group=cands.group, priority=cands.priority,
                       protect=protect, min_quality=min_quality, orientation=self.orientation,
                       orthogonality=orthogonality)
        self.stages[name] = int(np.asarray(res.accepted).sum())
        self.f2c, self.pp = _compose(self.f2c, self.pp, res.fine_to_coarse, res.point_parent)
        self.cur = res.mesh
        return res, cands


def _compose(f2c_a, pp_a, f2c_b, pp_b):
    """Compose two contractions a then b: returns (fine_to_coarse, point_parent)."""
    return f2c_b[f2c_a], pp_a[pp_b]


def coarsen_level(mesh, opts: CoarsenOptions, *, orientation: float, analysis=None, classes_only: bool = False,
                  folded: bool = True):
    """One level of the hierarchy (the stages of the module docstring).

    Parameters
    ----------
    mesh : HybridMesh, the level's input (N0 points, a volume mesh).
    opts : CoarsenOptions.
    orientation : +1 / -1, the sign of the input's cells (1 in 3D).
    analysis : the :class:`metriccoarsen.volume.analysis.Analysis` of
        ``mesh`` when known (the previous level's), else computed.
    folded : whether the mesh may hold folded cells (False: none is looked
        for; collapses never make one, so no level of an input without them has any).
    classes_only : the last level (no next level): only the coarse mesh's
        anisotropy classes are computed for the report
        (:func:`metriccoarsen.volume.analysis.point_classes`, the same values).

    Returns
    -------
    coarse : HybridMesh (n points).
    fine_to_coarse : (N0,) int64 coarse point of each input point.
    point_parent : (n,) int64 input point of each coarse point.
    report : dict, the level's report (``info`` keys, :func:`level_report`, ``stages``).
    analysis : the coarse mesh's Analysis (the next level's input), or None
        with ``classes_only``.
    """
    lv = _start_level(mesh, opts, orientation, analysis, folded)
    if not opts.isotropic:
        _layer_chords(lv)
    done_layer = _done_layers(lv)
    _sheets(lv, done_layer)
    if not opts.isotropic:
        _aligned_pieces(lv, done_layer)
        _anisotropic_points(lv, done_layer)
    _isotropic_points(lv)
    if opts.smooth > 0:
        _smooth_free_points(lv)
    report, coarse_analysis = _level_result(lv, classes_only)
    return lv.cur, lv.f2c, lv.pp, report, coarse_analysis


def _start_level(mesh, opts, orientation, analysis, folded: bool = True) -> _Level:
    """1. The input's analysis (given or computed), its structured layers (none
    with ``isotropic``, which also drops the anisotropy) and corner points."""
    a = analysis if analysis is not None else analyse(
        mesh, cf=opts.cf, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold)
    n0 = mesh.n_points
    aniso = np.asarray(a.anisotropic, bool).copy()
    layer = np.asarray(a.layer).copy()
    if opts.isotropic:
        aniso[:] = False
        layer[:] = -1
    else:
        layer = selection.structured_layers(mesh, layer, wake=np.asarray(a.wake_layer, bool))
    frozen = frozen_points(mesh, orientation) if folded else np.zeros(n0, bool)
    protect = selection.corner_points(mesh, turning_angle=opts.turning_angle, feature_angle=opts.feature_angle)
    protect |= frozen
    hdir = np.ascontiguousarray(a.directions[:, :, 0], dtype=np.float64)  # column 0: ascending sizes
    beta = opts.beta if opts.beta is not None else (math.sqrt(2.0) if mesh.dim == 2 else math.sqrt(3.0))
    min_points = int(math.ceil(opts.target_ratio * n0)) if opts.target_ratio is not None else 0
    return _Level(mesh=mesh, opts=opts, orientation=orientation, a=a, aniso=aniso, layer=layer, protect=protect,
                  frozen=frozen, hdir=hdir, beta=beta, min_points=min_points, cur=mesh,
                  measure=abs(G.total_measure(mesh)),
                  f2c=np.arange(n0, dtype=np.int64), pp=np.arange(n0, dtype=np.int64))


def frozen_points(mesh, orientation: float) -> np.ndarray:
    """(N,) bool: the points of the folded cells of ``mesh`` (a non-positive
    corner Jacobian or sub-tetrahedron once mirrored cells are flipped) and of
    every cell sharing a point with them. No collapse or smoothing move
    touches them: the fold is left as the input has it, and the rest of the
    mesh is coarsened around it."""
    bad = np.zeros(mesh.n_points, bool)
    for b in mesh.cells:
        if len(b):
            inv = G.inverted_mask(mesh.points, b.type, b.data, orientation)
            bad[b.data[inv].ravel()] = True
    if not bad.any():
        return bad
    out = bad.copy()
    for b in mesh.cells:
        if len(b):
            out[b.data[bad[b.data].any(axis=1)].ravel()] = True
    return out


def _sheet_protect(lv: _Level) -> np.ndarray:
    """The points a sheet of the current mesh never removes: the sheets' own
    rule (:func:`metriccoarsen.volume.sheets.sheet_protect`) and the frozen points."""
    return sheets.sheet_protect(lv.cur) | lv.at(lv.frozen)


def _layer_chords(lv: _Level) -> None:
    """2. Chords / sheets of the layered regions (boundary layer and wake).

    Refused chords are not retried as single collapses: those turn the
    layer's quads into triangles and hexahedra into pyramids; whatever
    structured part they leave is taken by the sheet stage. Inside a boundary
    layer cells are thin by design: a chord is held to validity (no inverted
    cell, conforming, boundary kept), not to the Euclidean quality floor,
    which every stretched cell fails, nor to the face non-orthogonality
    check (neither are sheets and aligned pieces): a ring or sheet merges
    whole or not at all, and one face where the rings of a blunt trailing
    edge bend would hold back the whole layer; the single collapses of
    stages 4 and 5 are held to it.
    """
    if not (lv.layer > 0).any():
        return
    c = selection.chord_candidates(lv.cur, lv.at(lv.layer), lv.at(lv.hdir), anisotropic=lv.at(lv.aniso))
    c = selection.prune_candidates(lv.cur, c, orientation=lv.orientation, min_quality=0.0)
    lv.collapse(c, "chords", lv.at(lv.protect), min_quality=FLAT_QUALITY, orthogonality=False)


def _done_layers(lv: _Level) -> np.ndarray:
    """(N0,) int: the layer index of the layered input points next to a
    merged row, -1 elsewhere.

    Those points are done for this level (their thin direction was
    coarsened); the other layered points (layers the chords could not take,
    e.g. a trailing-edge fan whose rings run along the wake) fall to the
    sheet and anisotropic stages.
    """
    n0 = lv.mesh.n_points
    e0 = T.edges(lv.mesh)
    removed0 = np.ones(n0, bool)
    removed0[lv.pp] = False
    near = removed0.copy()
    near[e0[removed0[e0[:, 0]], 1]] = True
    near[e0[removed0[e0[:, 1]], 0]] = True
    done0 = (lv.layer > 0) & near
    return np.where(done0, lv.layer, -1)


def _sheets(lv: _Level, done_layer: np.ndarray) -> None:
    """3. Structured parts outside the done layers: whole sheets (3D) / chords
    (2D) whose edges are short in the coarsened metric.

    The spacing criterion applied to an edge class at a time. This removes
    every other z-layer of an extruded mesh whose thinnest size is z (the
    paper's Tables 9 and 13), every other column of an extruded triangle
    mesh, and every other sheet of an isotropic hex block, keeping cell
    types. Edges along the thin direction of a done end are left out, so a
    boundary layer is not semi-coarsened twice in one level (compiled mask,
    the unit edge vectors only for the edges with a done end). One direction
    family per sweep, until a sweep accepts nothing.
    """
    done = np.ascontiguousarray(done_layer > 0)  # (N0,) points of the done layers
    min_quality = lv.opts.min_quality if lv.opts.isotropic else FLAT_QUALITY
    for sweep in range(2 * lv.mesh.dim):
        e = T.edges(lv.cur)
        mask = _hierarchy_jit.thin_edge_mask(e, lv.cur.points, lv.pp, lv.hdir, done, 0.7)
        mask &= _thawed_edges(lv, e)
        c = sheets.sheet_candidates(lv.cur, active=None, metric=lv.at(lv.a.coarse_metric),
                                    max_length=SHEET_MAX_LENGTH, seed=lv.opts.seed + sweep,
                                    protect=_sheet_protect(lv), edge_mask=mask)
        c = _drop_lone_hex_edges(lv.cur, c)
        res, _ = lv.collapse(c, f"sheets{sweep}", _sheet_protect(lv), min_quality=min_quality, orthogonality=False)
        if res is None or not np.asarray(res.accepted).any():
            break


def _thawed_edges(lv: _Level, e: np.ndarray) -> np.ndarray:
    """(E,) bool: edges ``e`` (E, 2) of the current mesh with no frozen end, so
    that a sheet through a frozen region falls into pieces on either side."""
    fz = lv.at(lv.frozen)
    return ~(fz[e[:, 0]] | fz[e[:, 1]])


def _aligned_pieces(lv: _Level, done_layer: np.ndarray) -> None:
    """3b. Partial sheets along the thin direction.

    Where a sheet crosses both regions whose thin direction it follows and
    regions where it does not (an extruded mesh whose z spacing is the
    thinnest size only far from the wall), the piece along the thin
    direction goes on its own: short edges between free anisotropic points
    along both ends' thin direction (compiled mask, lengths and vectors only
    for the edges between two such points). The cells on its rim become
    pyramids / tetrahedra through the transition table.
    """
    metric = np.ascontiguousarray(lv.a.coarse_metric, dtype=np.float64)
    for sweep in range(2):
        e = T.edges(lv.cur)
        an = lv.at(lv.aniso) & (lv.at(done_layer) <= 0)
        if not an.any():
            break
        mask = _hierarchy_jit.aligned_edge_mask(e, lv.cur.points, lv.pp, lv.hdir, an, metric, SHEET_MAX_LENGTH, 0.8)
        mask &= _thawed_edges(lv, e)
        if not mask.any():
            break
        c = sheets.sheet_candidates(lv.cur, active=None, metric=lv.at(lv.a.coarse_metric),
                                    seed=lv.opts.seed + 11 + sweep, protect=_sheet_protect(lv),
                                    edge_mask=mask)
        c = _drop_lone_hex_edges(lv.cur, c)
        res, _ = lv.collapse(c, f"aligned_pieces{sweep}", _sheet_protect(lv), min_quality=FLAT_QUALITY,
                             orthogonality=False)
        if res is None or not np.asarray(res.accepted).any():
            break


def _anisotropic_points(lv: _Level, done_layer: np.ndarray) -> None:
    """4. Unstructured anisotropic points outside the done layers: single
    collapses along their smallest size (spacing conflicts aligned with it)."""
    cur = lv.cur
    act = lv.at(lv.aniso) & (lv.at(done_layer) <= 0) & ~_structured_only(cur)
    if not act.any():
        return
    e = T.edges(cur)
    conf, L = selection.spacing_conflicts(cur, lv.at(lv.a.coarse_metric), beta=lv.beta, e=e)
    conf &= selection.aligned_conflicts(cur, lv.at(lv.hdir), e=e)
    pr = selection.hash_priority(cur.n_points, lv.opts.seed)
    c = selection.mis_candidates(cur, conflict=conf, length=L, active=act, protect=lv.at(lv.protect),
                                 priority=pr, kind=1, e=e)
    lv.collapse(c, "anisotropic", lv.at(lv.protect), min_quality=lv.opts.min_quality)


def _isotropic_points(lv: _Level) -> None:
    """5. Unstructured isotropic points: spacing criterion, maximal independent set.

    The set is chosen once; the collapses the validity checks refused get up
    to two more tries on the updated mesh (nearest, then second-nearest kept
    neighbour), with the kept set frozen so no extra points go.
    """
    cur = lv.cur
    act = ~lv.at(lv.aniso) & (lv.at(lv.layer) <= 0) & ~_structured_only(cur)
    if not act.any():
        return
    e = T.edges(cur)
    conf, L = selection.spacing_conflicts(cur, lv.at(lv.a.coarse_metric), beta=lv.beta, e=e)
    prot = lv.at(lv.protect)
    pr = selection.hash_priority(cur.n_points, lv.opts.seed) + 2.0 * prot + 1.0 * T.boundary_points(cur)
    c = selection.mis_candidates(cur, conflict=conf, length=L, active=act, protect=prot, priority=pr, kind=2, e=e)
    res, c = lv.collapse(c, "isotropic", prot, min_quality=lv.opts.min_quality)
    kept = act.copy()
    kept[c.remove] = False
    for rank in (0, 1):
        if res is None or np.asarray(res.accepted).all():
            break
        refused = res.fine_to_coarse[c.remove[~np.asarray(res.accepted)]]
        kept = _moved_mask(kept, res.fine_to_coarse, lv.cur.n_points)
        c = _retry_candidates(lv, refused, kept, rank)
        res, c = lv.collapse(c, f"isotropic_retry{rank}", lv.at(lv.protect), min_quality=lv.opts.min_quality)


def _retry_candidates(lv: _Level, refused: np.ndarray, kept: np.ndarray, rank: int):
    """The refused points (current ids) towards their ``rank``-th nearest
    ``kept`` conflict neighbour; boundary points only along their boundary
    edges. One group per candidate."""
    cur = lv.cur
    todo = np.zeros(cur.n_points, bool)
    todo[refused] = True
    e = T.edges(cur)
    conf, L = selection.spacing_conflicts(cur, lv.at(lv.a.coarse_metric), beta=lv.beta, e=e)
    rem, tgt = selection.nearest_target(todo, kept, e[conf], L[conf], rank=rank)
    bnd = T.boundary_points(cur)
    be = selection.boundary_edge_mask(cur, e)
    okb = ~bnd[rem] | _is_boundary_edge(rem, tgt, e[be], cur.n_points)
    rem, tgt = rem[okb], tgt[okb]
    return selection.Candidates(rem, tgt, np.arange(len(rem), dtype=np.int64), np.ones(len(rem)),
                                np.full(len(rem), 2, np.int8))


def _smooth_free_points(lv: _Level) -> None:
    """6. Smoothing of the free interior points: only points of the
    unstructured part move (all their cells triangles or tetrahedra), so
    structured rows and extruded layers keep their planes."""
    free = ~lv.at(lv.aniso) & (lv.at(lv.layer) <= 0) & ~lv.at(lv.protect) & _simplex_only(lv.cur)
    lv.cur, _ = smooth_mesh(lv.cur, free=free, passes=lv.opts.smooth, metric=lv.at(lv.a.coarse_metric),
                            orientation=lv.orientation, min_quality=lv.opts.min_quality)


def _level_result(lv: _Level, classes_only: bool):
    """7. The level's report and the coarse mesh's analysis (None with
    ``classes_only``: only its classes, for the report)."""
    opts = lv.opts
    rep = mesh_info(lv.cur, orientation=lv.orientation)
    if classes_only:
        ccls, _ = point_classes(lv.cur, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold,
                                class_edges=lv.a.class_edges)
        coarse_analysis = None
        coarse_classes = SimpleNamespace(aniso_class=ccls)
    else:
        coarse_analysis = analyse(lv.cur, cf=opts.cf, hshock=opts.hshock, aniso_threshold=opts.aniso_threshold,
                                  class_edges=lv.a.class_edges)
        coarse_classes = coarse_analysis
    rep.update(level_report(lv.mesh, lv.cur, lv.a, lv.f2c, lv.pp, orientation=lv.orientation, protect=lv.protect,
                            coarse_analysis=coarse_classes))
    rep["stages"] = lv.stages
    return rep, coarse_analysis


def _drop_lone_hex_edges(mesh, c):
    """Leave out the groups that collapse a single edge of a hexahedron: a
    hexahedron with one collapsed edge is a 7-node cell, ILLEGAL in the
    transition table, so the mechanism would only spend rounds refusing it."""
    hexes = [b.data for b in mesh.cells if b.type == "hexahedron" and len(b)]
    if not hexes or len(c) == 0:
        return c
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
    return c.take(~bad)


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


def _within_lost_volume(mesh, c, max_lost: float, measure0: float):
    """The candidates ``c`` whose groups, taken cheapest first, change the
    domain's area (3D: volume) by at most what is left of the level's budget,
    ``max_lost * measure0`` less the change so far from the level's input
    measure ``measure0``.

    A candidate moving a boundary point p to q costs the exact change of the
    enclosed measure, ``|(q - p) . g_p|`` (:func:`_measure_gradient`);
    interior points cost nothing, and groups that cost nothing are all kept,
    as are all candidates while their costs sum to under half the budget.
    Otherwise, of two paying points of different groups next to each other
    on the boundary only the cheaper stays (the other's group goes): a cost
    is exact only while the point's boundary neighbours stay, and the
    collapse's later rounds would otherwise move both.
    """
    if len(c) == 0:
        return c
    on = T.boundary_points(mesh)[c.remove]
    if not on.any():
        return c
    g = _measure_gradient(mesh)
    P = mesh.points[:, :g.shape[1]]
    each = np.abs(np.einsum("ij,ij->i", P[c.keep] - P[c.remove], g[c.remove]))
    each[~on] = 0.0
    budget = max(max_lost * measure0 - abs(measure0 - abs(G.total_measure(mesh))), 0.0)
    if each.sum() <= 0.5 * budget:
        return c  # chains of moves cost at most about twice their sum
    ng = int(c.group.max()) + 1
    cost = np.bincount(c.group, weights=each, minlength=ng)
    lost = np.zeros(mesh.n_points)
    np.maximum.at(lost, c.remove, each)
    paid = lost > 1e-12 * abs(G.total_measure(mesh))  # flat boundary: rounding only
    rank = np.empty(mesh.n_points, np.int64)
    rank[np.lexsort((np.arange(mesh.n_points), lost))] = np.arange(mesh.n_points)
    grp = np.full(mesh.n_points, -1, np.int64)
    grp[c.remove] = c.group
    e = _boundary_edges(mesh)
    both = paid[e[:, 0]] & paid[e[:, 1]] & (grp[e[:, 0]] != grp[e[:, 1]])
    u, v = e[both, 0], e[both, 1]
    loser = np.zeros(mesh.n_points, bool)
    loser[np.where(rank[u] > rank[v], u, v)] = True
    drop = np.zeros(ng, bool)
    drop[c.group[loser[c.remove]]] = True
    left = np.flatnonzero((cost > 0) & ~drop)
    order = left[np.lexsort((left, cost[left]))]
    drop[order[np.cumsum(cost[order]) > budget]] = True
    if not drop.any():
        return c
    sel = np.flatnonzero(~drop[c.group])
    return c.take(sel)


def _measure_gradient(mesh) -> np.ndarray:
    """(N, d) float64 g: the derivative of the domain's area (3D: volume) in
    each boundary point, so that moving boundary point p alone to q changes
    it by ``(q - p) . g_p`` (exact in 2D and on triangle faces, where the
    measure is linear in one vertex; to first order on quad faces).

    2D: half the turned chord from p's previous to its next boundary point.
    3D: the derivative of the face fluxes of ``geometry.signed_measure``,
    ``sum_i m . (f_i x f_i+1) / 6`` with ``m`` the face centroid of k nodes:
    ``(S / k + (f_j+1 - f_j-1) x m) / 6`` for node j, ``S = sum_i f_i x f_i+1``.
    0 for interior points.
    """
    d = mesh.dim
    P = mesh.points[:, :d]
    P = P - 0.5 * (P.min(axis=0) + P.max(axis=0))  # the sum is translation-free; this keeps rounding low
    g = np.zeros((mesh.n_points, d))
    for k, f in T.boundary_faces(mesh).items():
        if not len(f):
            continue
        if d == 2:
            w = P[f[:, 1]] - P[f[:, 0]]
            t = 0.5 * np.c_[w[:, 1], -w[:, 0]]
            _add_rows(g, f[:, 0], t)
            _add_rows(g, f[:, 1], t)
            continue
        x = P[f]  # (F, k, 3)
        m = x.mean(axis=1)
        S = np.cross(x, np.roll(x, -1, axis=1)).sum(axis=1)
        for j in range(k):
            _add_rows(g, f[:, j], (S / k + np.cross(x[:, (j + 1) % k] - x[:, j - 1], m)) / 6.0)
    return g


def _add_rows(g, idx, t):
    """g[idx] += t with repeated indices summed (g (N, d), idx (m,), t (m, d))."""
    for x in range(g.shape[1]):
        g[:, x] += np.bincount(idx, weights=t[:, x], minlength=len(g))


def _boundary_edges(mesh) -> np.ndarray:
    """(E_b, 2) int64 edges of the boundary: the boundary faces themselves in
    2D, the edges of the boundary faces in 3D."""
    faces = T.boundary_faces(mesh)
    if mesh.dim == 2:
        return faces.get(2, np.zeros((0, 2), np.int64))
    e = [np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2) for f in faces.values() if len(f)]
    return np.concatenate(e) if e else np.zeros((0, 2), np.int64)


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
    return c.take(sel)


def level_report(fine, coarse, a, f2c, pp, *, orientation, protect, coarse_analysis) -> dict:
    """The level keys of the report besides ``info``'s: anisotropic points,
    layers, the classes table (paper Table 2), lost volume, boundary figures.

    Parameters
    ----------
    fine, coarse : HybridMesh, the level's input (N points) and output.
    a : Analysis of ``fine``.
    f2c : (N,) int64 coarse point of each fine point.
    pp : (n_coarse,) int64 fine point of each coarse point.
    orientation : +1 / -1 (1 in 3D).
    protect : (N,) bool corner points of ``fine`` (never removed).
    coarse_analysis : an object with ``aniso_class`` (n_coarse,) int, the
        coarse points' classes binned with ``a.class_edges``.

    Returns
    -------
    dict with ``max_lost_volume``, ``anisotropic_points``, ``layers``,
    ``classes`` (one dict per class), ``lost_volume``,
    ``boundary_points_removed``, ``max_boundary_points_removable`` and
    ``points_removed``.
    """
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
    vf = G.total_measure(fine)
    vc = G.total_measure(coarse)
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
    mean of the umbrella's other nodes. 0 elsewhere.

    Parameters
    ----------
    mesh : HybridMesh (N points).
    mask : (N,) bool, the boundary points to measure.

    Returns
    -------
    (N,) float64.
    """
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
