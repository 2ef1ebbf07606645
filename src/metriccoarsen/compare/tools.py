"""One adapter per simplification tool, all with the same signature.

``tool.run(points, faces, target)`` takes ``points (N, 3) float64`` and
``faces`` = ``{'triangle': (F3, 3), 'quad': (F4, 4)}`` int64 and returns
``(points (n, 3) float64, faces dict, inner_time_s or None)``. ``target`` is
the output face count *in the tool's own input*: the harness gives the QEM
tools (``needs_triangles=True``) the triangulated input and a target counted in
its triangles; metriccoarsen gets the quads and a target counted in faces
(see :func:`metriccoarsen.compare.harness.targets`).

Every optional package is imported inside the adapter; ``tool.missing()``
returns None when the tool can run, else the reason it cannot.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Tool", "TOOLS", "DEFAULT_TOOLS", "get_tools", "BLENDER_PYTHON"]

_E3 = np.zeros((0, 3), np.int64)
_E4 = np.zeros((0, 4), np.int64)

def _blender_python() -> str:
    env = os.environ.get("METRICCOARSEN_BLENDER_PYTHON")
    if env:
        return env
    repo = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    for root in (repo, "/work/main"):
        p = os.path.join(root, ".venv-blender", "bin", "python")
        if os.path.exists(p):
            return p
    return os.path.join(repo, ".venv-blender", "bin", "python")


#: the Python of the bpy virtual environment (``.venv-blender`` beside the source tree)
BLENDER_PYTHON = _blender_python()


def _tri(faces):
    return {"triangle": np.asarray(faces, np.int64).reshape(-1, 3), "quad": _E4}


def _compact(points, faces):
    """Drop points used by no face (some tools keep them): same geometry."""
    allf = np.concatenate([faces["triangle"].ravel(), faces["quad"].ravel()])
    used = np.unique(allf)
    if len(used) == len(points):
        return np.asarray(points, np.float64), faces
    remap = np.full(len(points), -1, np.int64)
    remap[used] = np.arange(len(used))
    return np.asarray(points, np.float64)[used], {k: remap[v] for k, v in faces.items()}


@dataclass(frozen=True)
class Tool:
    """A simplifier: ``name``, one-line ``description``, ``needs_triangles``,
    ``missing()`` -> None or a reason, ``version()`` -> str, and
    ``run(points, faces, target)`` (see the module docstring)."""

    name: str
    description: str
    needs_triangles: bool
    _missing: Callable[[], str | None]
    _version: Callable[[], str]
    _run: Callable

    def missing(self) -> str | None:
        return self._missing()

    def version(self) -> str:
        try:
            return self._version()
        except Exception:  # noqa: BLE001 - a version string is informative only
            return "?"

    def run(self, points, faces, target: int):
        # writeable C-contiguous copies: some tools refuse read-only arrays
        faces = {k: np.array(v, np.int64) for k, v in faces.items()}
        out = self._run(np.array(points, np.float64), faces, int(target))
        P, F = out[0], out[1]
        F = {"triangle": np.asarray(F.get("triangle", _E3), np.int64).reshape(-1, 3),
             "quad": np.asarray(F.get("quad", _E4), np.int64).reshape(-1, 4)}
        P, F = _compact(P, F)
        return P, F, (out[2] if len(out) > 2 else None)


def _importable(mod):
    def f():
        try:
            __import__(mod)
        except Exception as e:  # noqa: BLE001 - ImportError, or a broken shared library
            return f"{mod} is not importable ({type(e).__name__}: {e})".split("\n")[0]
        return None
    return f


def _pkg_version(dist):
    def f():
        from importlib.metadata import version
        return version(dist)
    return f


# ------------------------------------------------------------------ metriccoarsen
def _mc_run(points, faces, target):
    from ..surface import coarsen_surface

    res = coarsen_surface(points, faces, target_faces=int(target))
    return res.points, res.faces


def _mc_version():
    from .. import __version__
    return __version__


def _mc_missing():
    try:
        from ..surface import coarsen_surface  # noqa: F401
    except Exception as e:  # noqa: BLE001
        return f"metriccoarsen.surface.coarsen_surface is not importable ({type(e).__name__}: {e})"
    return None


# ------------------------------------------------------------------ fast-simplification
def _fs_run(points, faces, target):
    import fast_simplification

    T = faces["triangle"]
    P, F = fast_simplification.simplify(np.array(points, np.float64), np.array(T, np.int32), target_reduction=1.0 - target / len(T))
    return P, _tri(F)


# ------------------------------------------------------------------ trimesh
def _tm_run(points, faces, target):
    import trimesh

    T = faces["triangle"]
    m = trimesh.Trimesh(vertices=points, faces=T, process=False, validate=False)
    out = m.simplify_quadric_decimation(percent=1.0 - target / len(T))
    return np.asarray(out.vertices), _tri(out.faces)


# ------------------------------------------------------------------ pymeshlab
def _ml_run(points, faces, target):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=points, face_matrix=faces["triangle"].astype(np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(target))
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix()), _tri(m.face_matrix())


# ------------------------------------------------------------------ open3d (optional)
def _o3_run(points, faces, target):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(points),
                                  o3d.utility.Vector3iVector(faces["triangle"].astype(np.int32)))
    out = m.simplify_quadric_decimation(target_number_of_triangles=int(target))
    return np.asarray(out.vertices), _tri(np.asarray(out.triangles))


# ------------------------------------------------------------------ Blender (subprocess)
_BLENDER_SCRIPT = r'''
import sys, json, time
import numpy as np
import bpy
src, dst, ratio, reps = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
d = np.load(src)
P, T = d["points"], d["tris"]
times = []
for rep in range(reps):
    t0 = time.perf_counter()
    me = bpy.data.meshes.new("mc_in")
    me.vertices.add(len(P)); me.vertices.foreach_set("co", P.astype(np.float32).ravel())
    me.loops.add(T.size); me.loops.foreach_set("vertex_index", T.astype(np.int32).ravel())
    me.polygons.add(len(T))
    me.polygons.foreach_set("loop_start", np.arange(0, T.size, 3, dtype=np.int32))
    try:
        me.polygons.foreach_set("loop_total", np.full(len(T), 3, np.int32))
    except (AttributeError, TypeError, RuntimeError):
        pass  # read-only in Blender >= 4 (derived from loop_start)
    me.update(calc_edges=True)
    ob = bpy.data.objects.new("mc_in", me)
    bpy.context.scene.collection.objects.link(ob)
    mod = ob.modifiers.new("dec", "DECIMATE")
    mod.decimate_type = "COLLAPSE"; mod.ratio = ratio; mod.use_collapse_triangulate = True
    dg = bpy.context.evaluated_depsgraph_get()
    out = bpy.data.meshes.new_from_object(ob.evaluated_get(dg))
    n = len(out.vertices)
    V = np.zeros(3 * n, np.float32); out.vertices.foreach_get("co", V)
    tot = np.zeros(len(out.polygons), np.int32); out.polygons.foreach_get("loop_total", tot)
    L = np.zeros(len(out.loops), np.int32); out.loops.foreach_get("vertex_index", L)
    times.append(time.perf_counter() - t0)
    bpy.data.objects.remove(ob); bpy.data.meshes.remove(me); bpy.data.meshes.remove(out)
if (tot != 3).any():
    raise SystemExit("blender returned non-triangles")
np.savez(dst, points=V.reshape(-1, 3).astype(np.float64), tris=L.reshape(-1, 3).astype(np.int64))
print(json.dumps({"times": times, "version": bpy.app.version_string}))
'''


def _bl_missing():
    if not os.path.exists(BLENDER_PYTHON):
        return f"no Blender Python environment at {BLENDER_PYTHON}"
    return None


def _bl_version():
    r = subprocess.run([BLENDER_PYTHON, "-c", "import bpy; print(bpy.app.version_string)"],
                       capture_output=True, text=True, timeout=120)
    return r.stdout.strip().splitlines()[-1] if r.returncode == 0 and r.stdout.strip() else "?"


def _bl_run(points, faces, target, reps: int = 3):
    T = faces["triangle"]
    with tempfile.TemporaryDirectory(prefix="mc-blender-") as d:
        src, dst, scr = (os.path.join(d, x) for x in ("in.npz", "out.npz", "dec.py"))
        np.savez(src, points=points, tris=T)
        with open(scr, "w") as f:
            f.write(_BLENDER_SCRIPT)
        r = subprocess.run([BLENDER_PYTHON, scr, src, dst, repr(target / len(T)), str(reps)],
                           capture_output=True, text=True, timeout=1800)
        if r.returncode != 0:
            tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["?"]
            raise RuntimeError(f"blender-decimate subprocess failed (exit {r.returncode}): {tail[0]}")
        info = json.loads(r.stdout.strip().splitlines()[-1])
        out = np.load(dst)
        return out["points"], _tri(out["tris"]), float(np.median(info["times"]))


# ------------------------------------------------------------------ identity (reference)
def _id_run(points, faces, target):
    return points.copy(), {k: np.array(v) for k, v in faces.items()}


TOOLS: dict[str, Tool] = {
    t.name: t
    for t in [
        Tool("metriccoarsen", "metriccoarsen.surface.coarsen_surface (target_faces, quads kept)", False,
             _mc_missing, _mc_version, _mc_run),
        Tool("fast-simplification", "fast_simplification.simplify (target_reduction = fraction removed)", True,
             _importable("fast_simplification"), _pkg_version("fast-simplification"), _fs_run),
        Tool("trimesh", "trimesh.Trimesh(process=False).simplify_quadric_decimation(percent = fraction removed)",
             True, _importable("trimesh"), _pkg_version("trimesh"), _tm_run),
        Tool("pymeshlab-qem", "pymeshlab meshing_decimation_quadric_edge_collapse(targetfacenum), defaults", True,
             _importable("pymeshlab"), _pkg_version("pymeshlab"), _ml_run),
        Tool("open3d", "open3d simplify_quadric_decimation(target_number_of_triangles)", True,
             _importable("open3d"), _pkg_version("open3d"), _o3_run),
        Tool("blender-decimate", "Blender Decimate modifier, COLLAPSE, ratio = target / triangles (subprocess)",
             True, _bl_missing, _bl_version, _bl_run),
        Tool("identity", "the input unchanged (reference: Hausdorff 0)", False,
             lambda: None, lambda: "-", _id_run),
    ]
}

#: tools run when ``--tools`` is not given (those installed); ``identity`` only on request
DEFAULT_TOOLS = ("metriccoarsen", "fast-simplification", "trimesh", "pymeshlab-qem", "open3d", "blender-decimate")


def get_tools(spec: str | None):
    """Parse ``--tools`` (comma string, None = all default tools) into a list of
    Tool. Raises ParameterError naming an unknown tool and the valid names."""
    from ..model.errors import ParameterError

    if spec is None or not str(spec).strip():
        return [TOOLS[n] for n in DEFAULT_TOOLS]
    names = [s.strip() for s in str(spec).split(",") if s.strip()]
    bad = [n for n in names if n not in TOOLS]
    if bad:
        raise ParameterError(f"unknown tool {bad[0]!r} in --tools; valid names: {', '.join(TOOLS)}")
    seen = []
    for n in names:
        if n not in seen:
            seen.append(n)
    return [TOOLS[n] for n in seen]
