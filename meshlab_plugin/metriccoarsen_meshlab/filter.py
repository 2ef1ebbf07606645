"""The filter ``meshing_decimation_metric_coarsening`` (see the package docstring)."""

from __future__ import annotations

import time

import numpy as np

try:  # PyMeshLab's own exception type when it can be subclassed from Python
    import pymeshlab as _pml

    _Base = _pml.PyMeshLabException
except Exception:  # pragma: no cover - pymeshlab missing
    _pml = None
    _Base = Exception


class MetricCoarseningParameterError(_Base, ValueError):
    """A bad filter parameter (a :class:`pymeshlab.PyMeshLabException` and a ValueError);
    the message names the parameter and the value."""


def _length(value, diag, name):
    """PercentageValue -> percent of the bbox diagonal; PureValue -> absolute; float -> percent."""
    cls = type(value).__name__
    if cls == "PercentageValue":
        v = float(value.value()) / 100.0 * diag
    elif cls == "PureValue":
        v = float(value.value())
    elif isinstance(value, (int, float, np.floating)) and not isinstance(value, bool):
        v = float(value) / 100.0 * diag
    else:
        raise MetricCoarseningParameterError(
            f"parameter {name!r}: expected pymeshlab.PercentageValue or PureValue, got {value!r}")
    if not np.isfinite(v) or v <= 0:
        raise MetricCoarseningParameterError(f"parameter {name!r} must be > 0, got {value!r} ({v})")
    return v


def _polygons(m):
    """Faces of a PyMeshLab mesh as a list of (k,) int64 arrays: its polygons (triangles
    and quads from ``polygonal_face_list``), and for every polygon of more than 4
    points the triangles of ``face_matrix`` that no triangle / quad covers.

    PyMeshLab rebuilds polygons from its triangles' faux edges; where its own
    triangulation of a quad took a diagonal that is already an edge elsewhere
    (Suzanne: a flap around edge 70-138), the rebuilt polygon has 8 points and
    visits some twice, and fan-triangulating it would double faces. Its
    triangles are the mesh PyMeshLab actually holds.
    """
    polys = [np.asarray(f, np.int64) for f in m.polygonal_face_list()]
    if all(len(f) <= 4 for f in polys):
        return polys
    small = [f for f in polys if len(f) <= 4]
    tri = np.array([f for f in small if len(f) == 3], np.int64).reshape(-1, 3)
    quad = np.array([f for f in small if len(f) == 4], np.int64).reshape(-1, 4)
    # every triangle a quad can be split into (both diagonals), and the triangles
    sub = np.concatenate([tri] + [quad[:, c] for c in ((0, 1, 2), (0, 2, 3), (0, 1, 3), (1, 2, 3))])
    n = int(m.vertex_number())
    def key(t):
        t = np.sort(t, axis=1)
        return (t[:, 0] * n + t[:, 1]) * n + t[:, 2]
    T = np.asarray(m.face_matrix(), np.int64)
    left = T[~np.isin(key(T), key(sub))]
    return small + list(left)


def meshing_decimation_metric_coarsening(ms, targetfacenum: int = 0, targetperc: float = 0.5,
                                         geomtol=None, preserveboundary: bool = True,
                                         preservefeatures: bool = True, featureangle: float = 60.0,
                                         smoothiter: int = 1, keepquads: bool = True,
                                         preservecolor: bool = True, computehausdorff: bool = True):
    """Metric coarsening of the current mesh of ``ms`` (a :class:`pymeshlab.MeshSet`).

    Parameters (PyMeshLab style)
    ----------------------------
    targetfacenum : int, target face count (0: use targetperc)
    targetperc : float in (0, 1], fraction of the faces KEPT
    geomtol : PercentageValue (default 0.1 % of the bbox diagonal) or PureValue
    preserveboundary, preservefeatures : keep borders / creases (dihedral > featureangle deg)
    smoothiter : int >= 0, relaxation steps around badly shaped faces
    keepquads : keep polygonal (quad) faces quads (reads ``polygonal_face_list()``)
    preservecolor : carry vertex colours (mean over merged vertices)
    computehausdorff : measure the result with ``ms.get_hausdorff_distance`` both ways

    The result is added as a new mesh ``<name>_coarsened`` and made current; the input
    mesh is left unchanged.

    Returns
    -------
    dict: faces_before, faces_after, target_faces, vertices_before, vertices_after,
    quad_fraction, min_angle_deg, frac_angle_below_10, folded_faces (faces turned more
    than 90 deg from the input near them, quads under either split; -1: not measured,
    i.e. no quads in the input, or no face more than 80 deg from the input normals at
    its corners), hausdorff_max, hausdorff_mean
    (absolute), hausdorff_max_rel, hausdorff_mean_rel (/ bbox diagonal), time_s,
    mesh_id, mesh_name
    """
    import pymeshlab

    from metriccoarsen.model.errors import InputError
    from metriccoarsen.surface import coarsen_surface

    if not isinstance(ms, pymeshlab.MeshSet):
        raise MetricCoarseningParameterError(f"parameter 'ms' must be a pymeshlab.MeshSet, got {type(ms).__name__}")
    if ms.mesh_number() == 0:
        raise MetricCoarseningParameterError("the MeshSet has no current mesh")
    if geomtol is None:
        geomtol = pymeshlab.PercentageValue(0.1)
    for name, v in (("targetfacenum", targetfacenum), ("smoothiter", smoothiter)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise MetricCoarseningParameterError(f"parameter {name!r} must be an int >= 0, got {v!r}")
    if not (isinstance(targetperc, (int, float)) and not isinstance(targetperc, bool) and 0 < targetperc <= 1):
        raise MetricCoarseningParameterError(f"parameter 'targetperc' must be in (0, 1], got {targetperc!r}")
    if not (isinstance(featureangle, (int, float)) and 0 <= featureangle <= 180):
        raise MetricCoarseningParameterError(f"parameter 'featureangle' must be in [0, 180], got {featureangle!r}")

    t0 = time.perf_counter()
    src_id = ms.current_mesh_id()
    m = ms.current_mesh()
    name = m.label() or f"mesh_{src_id}"
    P = np.asarray(m.vertex_matrix(), np.float64)
    diag = float(m.bounding_box().diagonal())
    tol = _length(geomtol, diag, "geomtol")
    if keepquads:
        faces = _polygons(m)
        nbefore = len(faces)
    else:
        faces = np.asarray(m.face_matrix(), np.int64)
        nbefore = len(faces)
    if nbefore == 0:
        raise MetricCoarseningParameterError(f"mesh {name!r} has no faces")
    if targetfacenum and targetfacenum > nbefore:
        raise MetricCoarseningParameterError(
            f"parameter 'targetfacenum' ({targetfacenum}) exceeds the face count {nbefore}")
    pdata = {}
    if preservecolor and m.has_vertex_color():
        pdata["color"] = np.asarray(m.vertex_color_matrix(), np.float64)
    try:
        res = coarsen_surface(P, faces, target_ratio=float(targetperc),
                              target_faces=int(targetfacenum) if targetfacenum else None,
                              geom_tol=tol / max(diag, 1e-300), preserve_boundary=bool(preserveboundary),
                              preserve_features=bool(preservefeatures), feature_angle=float(featureangle),
                              keep_quads=bool(keepquads), smooth_iter=int(smoothiter), point_data=pdata)
    except InputError as e:
        raise MetricCoarseningParameterError(str(e)) from e
    tri, quad = res.faces["triangle"], res.faces["quad"]
    kw = {}
    if "color" in res.point_data:
        kw["v_color_matrix"] = np.clip(res.point_data["color"], 0.0, 1.0)
    if len(quad):
        # start every quad at its smallest point, so that doubled quads are given alike
        # whatever their rotation (PyMeshLab splits each polygon along its shorter
        # diagonal, measured: the rotation does not choose the diagonal)
        r = np.argmin(quad, axis=1)
        quad = quad[np.arange(len(quad))[:, None], (r[:, None] + np.arange(4)) % 4]
        lst = [np.asarray(f, np.uint32) for f in quad] + [np.asarray(f, np.uint32) for f in tri]
        out = pymeshlab.Mesh(res.points, lst, **kw)
    else:
        out = pymeshlab.Mesh(vertex_matrix=res.points, face_matrix=tri.astype(np.int32), **kw)
    new_name = f"{name}_coarsened"
    ms.add_mesh(out, mesh_name=new_name, set_as_current=True)
    new_id = ms.current_mesh_id()
    t1 = time.perf_counter() - t0
    stats = {
        "faces_before": int(nbefore),
        "target_faces": int(res.stats["target_faces"]),
        "faces_after": int(res.stats["faces_after"]),
        "vertices_before": int(len(P)),
        "vertices_after": int(len(res.points)),
        "quad_fraction": res.stats["quad_fraction"],
        "min_angle_deg": res.stats["min_angle_deg"],
        "frac_angle_below_10": res.stats["frac_angle_below_10"],
        "folded_faces": res.stats["folded_faces"],
        "time_s": t1,
        "mesh_id": int(new_id),
        "mesh_name": new_name,
    }
    if computehausdorff:
        h = hausdorff(ms, src_id, new_id)
        stats.update(h)
        stats["hausdorff_max_rel"] = h["hausdorff_max"] / diag
        stats["hausdorff_mean_rel"] = h["hausdorff_mean"] / diag
        ms.set_current_mesh(new_id)
    return stats


def hausdorff(ms, a_id: int, b_id: int, *, samplenum: int | None = None) -> dict:
    """Symmetric Hausdorff distance between meshes ``a_id`` and ``b_id`` of ``ms`` with
    PyMeshLab's ``get_hausdorff_distance`` (vertex + face sampling, both directions):
    {'hausdorff_max', 'hausdorff_mean'} (absolute lengths; mean = max of the two means)."""
    nf = max(ms.mesh(a_id).face_number(), ms.mesh(b_id).face_number())
    n = int(samplenum or 2 * nf)
    cur = ms.current_mesh_id()
    r1 = ms.get_hausdorff_distance(sampledmesh=a_id, targetmesh=b_id, samplevert=True, sampleface=True,
                                   samplenum=n)
    r2 = ms.get_hausdorff_distance(sampledmesh=b_id, targetmesh=a_id, samplevert=True, sampleface=True,
                                   samplenum=n)
    ms.set_current_mesh(cur)
    return {"hausdorff_max": float(max(r1["max"], r2["max"])), "hausdorff_mean": float(max(r1["mean"], r2["mean"]))}
