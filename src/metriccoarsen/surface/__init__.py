"""Coarsening of surface meshes for graphics (triangles and quads in 3D).

>>> from metriccoarsen.surface import coarsen_surface
>>> res = coarsen_surface(points, faces, target_ratio=0.5)      # doctest: +SKIP
>>> res.points, res.faces['triangle'], res.faces['quad']         # doctest: +SKIP

Method (see :mod:`.coarsen` for the triangle engine, :mod:`._coarsen_jit` for the metric and the kernels):

* target metric = tangent-plane mesh metric (scaled by the coarsening factor)
  intersected with the curvature metric ``h_i <= sqrt(8 tol / |kappa_i|)``,
  ``tol = geom_tol x bounding-box diagonal``;
* triangles: cheapest-first edge collapses from a bucket priority queue (a
  compiled sequential sweep; the edges of each new star are pushed again),
  placement and cost from per-vertex quadrics (QEM) plus the metric length of the
  edge (face shape); checks: link condition, normal turn < 60 deg, no degenerate
  face, smallest angle not below ``min(before, 10 deg)``; then a repair of the
  faces left below the angle floor, tangential smoothing around them and edge
  flips;
* borders, edges with dihedral angle > ``feature_angle`` and user ``feature_edges``
  are curves: their points move only along them (collapse onto a neighbour on the
  same curve), corners (1 or >= 3 curve edges, non-manifold points) never move;
* quads (``keep_quads=True``): poly-chord, quad-diagonal and triangle-pair edge
  collapses (:mod:`.chords`, batched: independent sets by Luby rounds), relaxing
  the weakest creases when they stall; only when those still stop above 105 % of
  the target: split into triangle pairs, coarsen the triangles, recombine into
  quads by a maximal matching on the dual graph (:mod:`.quads`), the triangle
  target adjusted until the *face* count lands on the target. Then faces that
  fold against the input (normal more than 90 deg from the 4 input faces nearest
  their centroid, under both diagonal splits of every quad, since the host picks
  one) are repaired (:mod:`.folding`): their free points relax, and a quad
  folding under one split becomes the two triangles of the other.
* exactly doubled input faces (same point set) are dropped (with a warning).
* point data: mean over the merged fine points (:mod:`.attributes`).

Modules, in pipeline order:

* ``__init__`` -- input checks, the triangle or the quad path, result and stats
* :mod:`.chords` -- quad engine: poly-chord, quad-diagonal and triangle-edge collapses
* :mod:`.coarsen` -- triangle engine: analysis, queue sweep, repair, smoothing, flips
* :mod:`._coarsen_jit` -- compiled kernels of the triangle engine (fields, queue, collapses)
* :mod:`._coarsen_flips_jit` -- compiled edge flips of the triangle engine's clean-up
* :mod:`.quads` -- quads split into triangle pairs and recombined (the quad path's fallback)
* :mod:`.folding` -- repair of faces folding against the input (quad path)
* :mod:`.attributes` -- point data carried to the coarse points
* :mod:`.quality` -- measures: angles, non-manifold edges, folded faces, summary
* :mod:`._topo` -- small vectorised helpers: edge table, packed keys, normals
* :mod:`.levels` -- surface levels of ``metriccoarsen.coarsen``: one coarsening per
  level, the contract's level keys (enclosed volume or area, border points)
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..model.errors import InvalidMeshError, ParameterError
from .attributes import transfer_point_data
from .coarsen import TriOptions, _diagonal, coarsen_triangles
from .chords import coarsen_quads
from .quads import recombine, split_quads
from .quality import summary
from .folding import unfold

__all__ = ["coarsen_surface", "SurfaceResult", "coarsen_surface_mesh", "normalize_faces"]


@dataclass(frozen=True)
class SurfaceResult:
    """Result of :func:`coarsen_surface`.

    points : (n, 3) float64
    faces : dict {'triangle': (F3, 3) int64, 'quad': (F4, 4) int64}
    fine_to_coarse : (N,) int64, coarse point each input point merged into (-1: the
        input point was not used by any face)
    point_parent : (n,) int64, input index of each coarse point
    feature_edges : (K, 2) int64 coarse edges kept as curves (borders, creases, user)
    point_data : dict of transferred point arrays
    stats : dict (faces_before, faces_after, triangles, quads, quad_fraction,
        min_angle_deg, frac_angle_below_10, passes, collapses, feature_edges_in,
        feature_edges_out, time_s, stalled, unfold_moved, unfold_split, unfold_paired, folded_faces
        (faces turned more than 90 deg from the input near them, quads under either
        diagonal split, left after the repair; -1: not measured, i.e. the triangle
        path, or no face more than 80 deg from the input normals at its corners))
    """

    points: np.ndarray
    faces: dict
    fine_to_coarse: np.ndarray
    point_parent: np.ndarray
    feature_edges: np.ndarray
    point_data: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)


def _fan(poly: np.ndarray) -> np.ndarray:
    k = poly.shape[1]
    return np.concatenate([poly[:, [0, i, i + 1]] for i in range(1, k - 1)])


def normalize_faces(faces, n_points: int) -> dict:
    """Faces as ``{'triangle': (F3, 3), 'quad': (F4, 4)}`` int64.

    Accepts an (F, 3) or (F, 4) int array, a dict with keys ``'triangle'``/``'quad'``
    (other polygon keys are fan-triangulated), or a list of faces of any length >= 3
    (polygons with more than 4 points are fan-triangulated). Raises
    :class:`InvalidMeshError` naming the bad face."""
    groups: dict[int, list] = {}
    if isinstance(faces, dict):
        items = [np.asarray(v, np.int64) for v in faces.values()]
        for name, v in zip(faces, items):
            if v.size == 0:
                continue
            if v.ndim != 2 or v.shape[1] < 3:
                raise InvalidMeshError(f"faces[{name!r}] must have shape (F, k>=3), got {v.shape}")
            groups.setdefault(v.shape[1], []).append(v)
    elif isinstance(faces, np.ndarray) and faces.dtype != object:
        if faces.ndim != 2 or faces.shape[1] < 3:
            raise InvalidMeshError(f"faces must have shape (F, 3) or (F, 4), got {faces.shape}")
        groups[faces.shape[1]] = [faces.astype(np.int64)]
    else:
        lst = list(faces)
        lens = np.fromiter((len(f) for f in lst), np.int64, len(lst))
        if len(lst) and lens.min() < 3:
            i = int(np.argmin(lens))
            raise InvalidMeshError(f"face {i} has {int(lens[i])} points (need >= 3): {list(lst[i])}")
        for k in np.unique(lens):
            sel = np.flatnonzero(lens == k)
            groups[int(k)] = [np.array([lst[i] for i in sel], np.int64).reshape(-1, int(k))]
    tri = [np.concatenate(groups.pop(3))] if 3 in groups else []
    quad = np.concatenate(groups.pop(4)) if 4 in groups else np.zeros((0, 4), np.int64)
    for k, g in groups.items():
        tri.append(_fan(np.concatenate(g)))
    tri = np.concatenate(tri) if tri else np.zeros((0, 3), np.int64)
    out = {"triangle": tri.astype(np.int64), "quad": quad.astype(np.int64)}
    for name, f in out.items():
        if len(f) == 0:
            continue
        bad = (f < 0) | (f >= n_points)
        if bad.any():
            i = int(np.flatnonzero(bad.any(1))[0])
            raise InvalidMeshError(f"{name} {i} has a point index out of range [0, {n_points}): {f[i].tolist()}")
        k = f.shape[1]
        rep = np.zeros(len(f), bool)
        for i in range(k):  # pairwise: cheaper than a row sort for 3 or 4 columns
            for j in range(i + 1, k):
                rep |= f[:, i] == f[:, j]
        if rep.any():
            i = int(np.flatnonzero(rep)[0])
            raise InvalidMeshError(f"{name} {i} has a repeated point: {f[i].tolist()}")
    if len(out["triangle"]) + len(out["quad"]) == 0:
        raise InvalidMeshError("surface has no faces")
    return out


def _finish_on_triangles(P, Q4, T3, Ft, fedges, locked, opts: TriOptions, progress):
    """Triangulate -> coarsen triangles -> recombine (the fallback when quad operators
    stall); the triangle target (``opts`` with another target_faces) is raised until
    the face count lands on ``Ft``."""
    cur_P = P
    cur_T = np.concatenate([T3, split_quads(P, Q4)]) if len(Q4) else T3
    cur_fe, cur_lock = fedges, locked
    m_all = np.arange(len(P))
    par_all = np.arange(len(P))
    passes = collapses = 0
    tri_target = min(len(cur_T), 2 * Ft - len(T3))
    out = {"triangle": T3, "quad": Q4}
    info = {"stalled": False}
    for step in range(6):
        prog = None
        if progress is not None:
            prog = lambda x, s=step: progress(min(1.0, 0.9 + 0.1 * (s + x) / (s + 2)))  # noqa: E731
        Pn, Tn, m, par, info = coarsen_triangles(cur_P, cur_T, options=replace(opts, target_faces=int(tri_target)),
                                                 extra_feature_edges=cur_fe, locked=cur_lock, progress=prog)
        m_all = np.where(m_all >= 0, m[np.maximum(m_all, 0)], -1)
        par_all = par_all[par]
        passes += info["passes"]
        collapses += info["collapses"]
        fk = info["feature_edges"]
        keys = np.unique(np.minimum(fk[:, 0], fk[:, 1]) * len(Pn) + np.maximum(fk[:, 0], fk[:, 1]))
        out = recombine(Pn, Tn, feature_keys=keys)
        nf = len(out["triangle"]) + len(out["quad"])
        cur_P, cur_T, cur_fe, cur_lock = Pn, Tn, fk, info["locked"]
        if nf <= 1.03 * Ft or info["stalled"] or len(Tn) <= Ft:
            break
        r = 1.0 - nf / len(Tn)
        tri_target = max(Ft, int(round(Ft / max(1.0 - r, 0.5))))
        tri_target = min(tri_target, len(Tn) - 2)
    return cur_P, out, m_all, par_all, cur_fe, dict(info, passes=passes, collapses=collapses)


def _drop_doubled_faces(fd: dict) -> dict:
    """Keep one copy of faces that repeat the same point set (a doubled face makes its
    edges non-manifold and cannot be coarsened); warns with the count dropped."""
    out = {}
    dropped = 0
    for name, f in fd.items():
        if len(f) < 2:
            out[name] = f
            continue
        srt = np.sort(f, axis=1)
        o = np.lexsort(srt.T[::-1])
        so = srt[o]
        rep = np.zeros(len(f), bool)
        rep[o[1:]] = (so[1:] == so[:-1]).all(axis=1)  # a later copy of the previous row
        dropped += int(rep.sum())
        out[name] = f[~rep] if rep.any() else f
    if dropped:
        warnings.warn(f"dropped {dropped} doubled face(s) (same points as another face)", RuntimeWarning,
                      stacklevel=4)  # the caller of coarsen_surface
    return out


def _check(name, value, lo, hi, *, lo_open=False):
    ok = np.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        lb = "(" if lo_open else "["
        raise ParameterError(f"{name} must be in {lb}{lo}, {hi}], got {value!r}")


def _checked_input(points, faces, *, target_ratio, target_faces, geom_tol, feature_angle, feature_edges, smooth_iter,
                   progress):
    """Validated inputs of :func:`coarsen_surface`: (P (N, 3) float64, faces dict,
    input face count, target face count, feature edges (K, 2) int64 or None)."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidMeshError(f"points must have shape (N, 3), got {P.shape}")
    if not np.isfinite(P).all():
        i = int(np.flatnonzero(~np.isfinite(P).all(1))[0])
        raise InvalidMeshError(f"point {i} has a non-finite coordinate {P[i].tolist()}")
    fd = normalize_faces(faces, len(P))
    F0 = len(fd["triangle"]) + len(fd["quad"])
    if len(fd["quad"]):
        fd = _drop_doubled_faces(fd)  # (triangle-only input: the engine drops them)
    if target_faces is not None:
        if isinstance(target_faces, bool) or not isinstance(target_faces, (int, np.integer)):
            raise ParameterError(f"target_faces must be an int, got {target_faces!r}")
        _check("target_faces", int(target_faces), 1, F0)
        Ft = int(target_faces)
    else:
        _check("target_ratio", float(target_ratio), 0.0, 1.0, lo_open=True)
        Ft = max(1, int(round(target_ratio * F0)))
    _check("geom_tol", float(geom_tol), 0.0, 1.0, lo_open=True)
    _check("feature_angle", float(feature_angle), 0.0, 180.0)
    if isinstance(smooth_iter, bool) or not isinstance(smooth_iter, (int, np.integer)) or smooth_iter < 0:
        raise ParameterError(f"smooth_iter must be an int >= 0, got {smooth_iter!r}")
    fe = None
    if feature_edges is not None:
        fe = np.asarray(feature_edges, np.int64)
        if fe.size and (fe.ndim != 2 or fe.shape[1] != 2):
            raise ParameterError(f"feature_edges must have shape (K, 2), got {fe.shape}")
        fe = fe.reshape(-1, 2)
        if fe.size and (fe.min() < 0 or fe.max() >= len(P)):
            raise ParameterError(f"feature_edges has a point index out of range [0, {len(P)})")
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable, got {progress!r}")
    return P, fd, F0, Ft, fe


@dataclass
class _Coarse:
    """What either path of :func:`coarsen_surface` leaves: points (n, 3), faces
    dict, fine_to_coarse (N,), point_parent (n,), feature_edges (K, 2), the
    engine's info dict, passes, collapses, stalled, and the fold repair's info."""

    points: np.ndarray
    faces: dict
    fine_to_coarse: np.ndarray
    point_parent: np.ndarray
    feature_edges: np.ndarray
    info: dict
    passes: int
    collapses: int
    stalled: bool
    unfold: dict = field(default_factory=lambda: {"moved": 0, "split": 0, "folded_after": -1, "paired": 0})


def _quad_path(P, fd, Ft, fe, opts: TriOptions, progress) -> _Coarse:
    """Quads kept: the quad engine, the triangle fallback when it stalls above 105 %
    of the target, then the repair of the faces folding against the input."""
    Pc, Q4, T3, f2c, parent, info = coarsen_quads(
        P, fd["quad"], fd["triangle"], target_faces=Ft, tol=opts.tol, preserve_boundary=opts.preserve_boundary,
        preserve_features=opts.preserve_features, feature_angle=opts.feature_angle, extra_feature_edges=fe,
        progress=(lambda x: progress(0.9 * x)) if progress is not None else None)
    passes, collapses = info["passes"], info["collapses"]
    faces_out = {"triangle": T3, "quad": Q4}
    feat_out = info["feature_edges"]
    locked_out = info["locked"]
    if len(Q4) + len(T3) > 1.05 * Ft:
        # the quad operators stalled (features): finish on triangles, then recombine
        with warnings.catch_warnings():  # its triangle counts are not the user's: warned below
            warnings.filterwarnings("ignore", message="surface coarsening stopped at", category=RuntimeWarning)
            Pc, faces_out, m2, par2, feat_out, inf2 = _finish_on_triangles(
                Pc, Q4, T3, Ft, feat_out, info["locked"], opts, progress)
        f2c = np.where(f2c >= 0, m2[np.maximum(f2c, 0)], -1)
        parent = parent[par2]
        passes += inf2["passes"]
        collapses += inf2["collapses"]
        info = dict(info, stalled=inf2["stalled"])
        locked_out = inf2["locked"]
    # faces folding against the input (checked under both splits of every quad, output
    # and input): relax their free points, then split quads folding under one split.
    # Quad path only: the triangle engine checks every step against the faces before
    # it, and is measured (tests) to leave none folded; on large triangle meshes the
    # input normals and the screen would be a noticeable part of the run.
    fv = np.bincount(np.asarray(feat_out, np.int64).ravel(), minlength=len(Pc))
    movable = (fv == 0) & ~np.asarray(locked_out, bool)
    Pc, q4, t3, uinfo = unfold(Pc, faces_out["quad"], faces_out["triangle"], P, fd["triangle"], fd["quad"],
                               movable, parent, target_faces=Ft, feature_edges=feat_out)
    nf = len(q4) + len(t3)
    stalled = nf > 1.05 * Ft
    if stalled:
        warnings.warn(f"surface coarsening stopped at {nf} faces (target {Ft}): no further valid collapse"
                      + (f" ({uinfo['split']} folding quads split into triangle pairs)" if uinfo["split"] else ""),
                      RuntimeWarning, stacklevel=3)
    return _Coarse(Pc, {"triangle": t3, "quad": q4}, f2c, parent, feat_out, info, passes, collapses, stalled, uinfo)


def _stats(c: _Coarse, F0, Ft, t0) -> dict:
    """The ``stats`` dict of :class:`SurfaceResult`."""
    st = summary(c.points, c.faces)
    return {
        "faces_before": int(F0),
        "target_faces": int(Ft),
        "faces_after": st["faces"],
        "triangles": int(len(c.faces["triangle"])),
        "quads": int(len(c.faces["quad"])),
        "quad_fraction": st["quad_fraction"],
        "min_angle_deg": st["min_angle_deg"],
        "frac_angle_below_10": st["frac_angle_below_10"],
        "nonmanifold_edges": st["nonmanifold_edges"],
        "passes": int(c.passes),
        "collapses": int(c.collapses),
        "repair_collapses": int(c.info.get("repaired", 0)),
        "flips": int(c.info.get("flips", 0)),
        "feature_edges_in": int(c.info["feature_edges_in"]),
        "feature_edges_out": int(len(c.feature_edges)),
        "stalled": bool(c.stalled),
        "unfold_moved": int(c.unfold["moved"]),
        "unfold_split": int(c.unfold["split"]),
        "unfold_paired": int(c.unfold.get("paired", 0)),
        "folded_faces": int(c.unfold["folded_after"]),
        "time_s": time.perf_counter() - t0,
    }


def coarsen_surface(points, faces, *, target_ratio=0.5, target_faces=None, geom_tol=1e-3,
                    preserve_boundary=True, preserve_features=True, feature_angle=60.0,
                    feature_edges=None, keep_quads=True, smooth_iter=1, point_data=None,
                    progress=None) -> SurfaceResult:
    """Coarsen a triangle / quad surface in 3D.

    Parameters
    ----------
    points : (N, 3) float64
    faces : (F, 3) or (F, 4) int array, dict {'triangle', 'quad'}, or list of faces
    target_ratio : float in (0, 1], fraction of faces KEPT (ignored when target_faces given)
    target_faces : int, absolute face count of the result
    geom_tol : float > 0, geometric tolerance as a fraction of the bounding-box diagonal
        (sets the curvature metric's sizes)
    preserve_boundary, preserve_features : keep borders / edges with dihedral angle
        > feature_angle (degrees) as curves
    feature_edges : (K, 2) int, extra edges kept as curves (sharp edges, UV seams)
    keep_quads : recombine triangles into quads when the input has quads
    smooth_iter : int >= 0, tangential relaxation steps around faces below 10 deg
    point_data : dict name -> (N, ...) array, carried to the coarse points (mean)
    progress : callable(fraction in [0, 1]) or None

    Returns
    -------
    SurfaceResult
    """
    t0 = time.perf_counter()
    P, fd, F0, Ft, fe = _checked_input(points, faces, target_ratio=target_ratio, target_faces=target_faces,
                                       geom_tol=geom_tol, feature_angle=feature_angle, feature_edges=feature_edges,
                                       smooth_iter=smooth_iter, progress=progress)
    tol = float(geom_tol) * max(_diagonal(P), 1e-300)
    opts = TriOptions(target_faces=int(Ft), tol=tol, preserve_boundary=preserve_boundary,
                      preserve_features=preserve_features, feature_angle=float(feature_angle),
                      smooth_iter=int(smooth_iter))
    if len(fd["quad"]) and keep_quads:
        c = _quad_path(P, fd, Ft, fe, opts, progress)
    else:
        tris = fd["triangle"]
        if len(fd["quad"]):
            tris = np.concatenate([tris, split_quads(P, fd["quad"])])
        Pc, Tc, f2c, parent, info = coarsen_triangles(P, tris, options=opts, extra_feature_edges=fe,
                                                      progress=progress)
        c = _Coarse(Pc, {"triangle": Tc, "quad": np.zeros((0, 4), np.int64)}, f2c, parent, info["feature_edges"],
                    info, info["passes"], info["collapses"], info["stalled"])
    pdata = transfer_point_data(point_data, c.fine_to_coarse, len(c.points)) if point_data else {}
    stats = _stats(c, F0, Ft, t0)
    if progress is not None:
        progress(1.0)
    return SurfaceResult(points=c.points, faces=c.faces, fine_to_coarse=c.fine_to_coarse, point_parent=c.point_parent,
                         feature_edges=np.asarray(c.feature_edges, np.int64).reshape(-1, 2), point_data=pdata,
                         stats=stats)


_SURFACE_OPTIONS = {"target_ratio", "target_faces", "geom_tol", "preserve_boundary", "preserve_features",
                    "feature_angle", "feature_edges", "keep_quads", "smooth_iter", "progress"}


def coarsen_surface_mesh(mesh, **options):
    """Coarsen a surface :class:`~metriccoarsen.model.mesh.HybridMesh` (triangles/quads in 3D).

    Options are those of :func:`coarsen_surface` (others are ignored, so the
    hierarchy can pass its own). Point data is carried (mean over merged points).

    Returns
    -------
    (HybridMesh, report dict, fine_to_coarse (N,) int64, point_parent (n,) int64)
    """
    from ..model.mesh import HybridMesh
    from ..volume.report import mesh_info

    if mesh.dim != 2 or mesh.gdim != 3:
        raise InvalidMeshError(f"coarsen_surface_mesh needs 2D cells in 3D, got dim={mesh.dim}, gdim={mesh.gdim}")
    kw = {k: v for k, v in options.items() if k in _SURFACE_OPTIONS}
    if kw.get("target_ratio") is None:
        kw.pop("target_ratio", None)
    faces = {"triangle": mesh.block("triangle"), "quad": mesh.block("quad")}
    pd = {k: v for k, v in mesh.point_data.items() if np.issubdtype(np.asarray(v).dtype, np.number)}
    res = coarsen_surface(mesh.points, faces, point_data=pd, **kw)
    cz = [z.id for z in mesh.zones if z.kind == "cell"][0]
    cells = [(t, f) for t, f in res.faces.items() if len(f)]
    zones = tuple(z for z in mesh.zones if z.kind == "cell")
    out = HybridMesh(points=res.points, cells=cells, cell_zone=[np.full(len(f), cz, np.int64) for _, f in cells],
                     zones=zones, point_data=res.point_data)
    report = dict(mesh_info(out))
    report.update({k: v for k, v in res.stats.items() if k not in report})
    return out, report, res.fine_to_coarse, res.point_parent
