"""Run every tool on the same surface at the same output size and score the
outputs with :mod:`.measures` (one implementation for all tools).

Target normalisation (also written into compare.md): for a kept fraction
``ratio`` of an input with ``F3`` triangles and ``F4`` quads,

* tools that need triangles get the triangulated input (each quad split into
  two triangles along its (0, 2) diagonal, ``F3 + 2 F4`` triangles) and the
  target ``round(ratio x (F3 + 2 F4))`` triangles;
* metriccoarsen gets the quads and the target ``round(ratio x (F3 + F4))`` faces;
* fast-simplification / trimesh take ``target_reduction`` / ``percent`` =
  ``1 - target / triangles`` (fraction removed), PyMeshLab ``targetfacenum`` =
  target, Blender's Decimate ``ratio`` = target / triangles (fraction kept).

Times: each tool is run ``repeats`` times in this process and the median is
reported (Blender: the median of the runs inside its subprocess, start-up and
data transfer excluded).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..model.errors import InputError, ParameterError
from . import measures
from .tools import get_tools

__all__ = ["REQUIRED_KEYS", "parse_ratios", "targets", "run_compare", "surface_arrays"]

#: keys every compare.json row has (CONTRACT.md)
REQUIRED_KEYS = ("tool", "ratio", "faces", "time_s", "hausdorff_max", "hausdorff_mean", "min_angle_deg",
                 "frac_angle_below_10", "quad_fraction", "nonmanifold_edges", "flipped_faces")


def parse_ratios(spec) -> list[float]:
    """``"0.5,0.1"`` (or a sequence) -> [0.5, 0.1]; each in (0, 1]."""
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = []
    for s in items:
        if isinstance(s, str) and not s.strip():
            continue
        try:
            r = float(s)
        except (TypeError, ValueError):
            raise ParameterError(f"--ratios: {s!r} is not a number (expected e.g. 0.5,0.1)") from None
        if not (np.isfinite(r) and 0.0 < r <= 1.0):
            raise ParameterError(f"--ratios: each ratio is the fraction of faces kept, in (0, 1], got {s!r}")
        out.append(r)
    if not out:
        raise ParameterError(f"--ratios: no ratio given ({spec!r})")
    return out


def targets(n_tri: int, n_quad: int, ratio: float) -> dict:
    """Face targets: ``{'faces': for metriccoarsen, 'triangles': for QEM tools}``."""
    return {"faces": max(1, int(round(ratio * (n_tri + n_quad)))),
            "triangles": max(1, int(round(ratio * (n_tri + 2 * n_quad))))}


def surface_arrays(mesh, path: str = "input"):
    """(points (N, 3) float64, faces dict) of a surface HybridMesh (2D cells;
    planar meshes get z = 0). Raises InputError for volume meshes."""
    if mesh.dim != 2:
        raise InputError(f"{path}: compare needs a surface mesh (triangles/quads), got {mesh.dim}D cells "
                         f"{mesh.cell_counts()}")
    P = np.asarray(mesh.points, np.float64)
    if P.shape[1] == 2:
        P = np.column_stack([P, np.zeros(len(P))])
    faces = {"triangle": np.asarray(mesh.block("triangle"), np.int64).reshape(-1, 3),
             "quad": np.asarray(mesh.block("quad"), np.int64).reshape(-1, 4)}
    return P, faces


def run_compare(points, faces, *, tools=None, ratios=(0.5, 0.1), repeats: int = 3, n_samples: int = 50_000,
                progress=None):
    """Run and score the tools.

    Parameters
    ----------
    points : (N, 3) float64; faces : dict {'triangle': (F3, 3), 'quad': (F4, 4)}
    tools : comma string / None (all default tools) / list of Tool
    ratios : fractions of faces kept, each in (0, 1]
    repeats : timed runs per tool and ratio (median reported)
    n_samples : area-weighted samples per surface for the Hausdorff distance

    Returns
    -------
    dict with ``rows`` (list of dicts, REQUIRED_KEYS plus ``target_faces``,
    ``triangles``, ``quads``, ``points``, ``border_length_ratio``,
    ``feature_kept``, ``version``, ``input``), ``notes`` (list of str: skipped
    tools, failures), ``outputs`` {(tool, ratio): (points, faces)},
    ``input`` (counts), ``tools`` {name: (version, description)}.
    """
    tl = tools if isinstance(tools, list) else get_tools(tools)
    ratios = parse_ratios(ratios) if isinstance(ratios, str) else [float(r) for r in ratios]
    if isinstance(repeats, bool) or int(repeats) < 1:
        raise ParameterError(f"repeats must be an int >= 1, got {repeats!r}")
    P = np.asarray(points, np.float64)
    F = {"triangle": np.asarray(faces.get("triangle", np.zeros((0, 3))), np.int64).reshape(-1, 3),
         "quad": np.asarray(faces.get("quad", np.zeros((0, 4))), np.int64).reshape(-1, 4)}
    F_tri = {"triangle": measures.triangulate(F), "quad": np.zeros((0, 4), np.int64)}
    nt, nq = len(F["triangle"]), len(F["quad"])
    cache: dict = {}
    rows, notes, outputs, info = [], [], {}, {}
    for tool in tl:
        why = tool.missing()
        if why is not None:
            msg = f"{tool.name}: not installed, skipped ({why})"
            notes.append(msg)
            warnings.warn(msg, stacklevel=2)
            continue
        info[tool.name] = (tool.version(), tool.description)
        for ratio in ratios:
            tg = targets(nt, nq, ratio)
            target = tg["triangles"] if tool.needs_triangles else tg["faces"]
            src = F_tri if tool.needs_triangles else F
            times = []
            try:
                for _ in range(int(repeats)):
                    t0 = time.perf_counter()
                    Po, Fo, inner = tool.run(P, src, target)
                    times.append(inner if inner is not None else time.perf_counter() - t0)
                    if inner is not None:  # the subprocess repeats itself
                        break
            except Exception as e:  # noqa: BLE001 - a failing third-party tool is reported, not fatal
                msg = f"{tool.name} failed at ratio {ratio:g}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                notes.append(msg)
                warnings.warn(msg, stacklevel=2)
                continue
            m = measures.measure_all(P, F, Po, Fo, n_samples=n_samples, cache=cache)
            row = {"tool": tool.name, "ratio": ratio, "faces": m["faces"], "time_s": float(np.median(times))}
            row.update({k: m[k] for k in REQUIRED_KEYS if k not in row})
            row.update({"target_faces": int(target), "triangles": m["triangles"], "quads": m["quads"],
                        "points": m["points"], "border_length_ratio": m["border_length_ratio"],
                        "feature_kept": m["feature_kept"], "version": info[tool.name][0],
                        "input": "triangulated" if (tool.needs_triangles and nq) else "as is"})
            rows.append(row)
            outputs[(tool.name, ratio)] = (Po, Fo)
            if progress is not None:
                progress(tool.name, ratio)
    return {"rows": rows, "notes": notes, "outputs": outputs, "tools": info,
            "input": {"points": int(len(P)), "triangles": nt, "quads": nq, "faces": nt + nq,
                      "triangulated_faces": nt + 2 * nq, "diagonal": measures.bbox_diagonal(P)}}
