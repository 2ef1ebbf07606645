"""The Metric Coarsen operator (``bpy.ops.mesh.metric_coarsen``)."""

from __future__ import annotations

import math
import time

import bpy
import numpy as np

from . import bridge, transfer
from .properties import CoarsenOptions


def _faces_dict(flat, starts, sizes):
    """Triangles and quads as a dict; n-gons fan-triangulated (c0, ci, ci+1).

    Returns the faces dict {'triangle': (T,3), 'quad': (Q,4)}."""
    out = {}
    tri = [flat[starts[sizes == 3, None] + np.arange(3)]]
    big = np.flatnonzero(sizes > 4)
    if len(big):
        m = sizes[big] - 2
        rep = np.repeat(big, m)
        j = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
        s = starts[rep]
        tri.append(np.c_[flat[s], flat[s + j + 1], flat[s + j + 2]])
    tri = np.concatenate(tri)
    if len(tri):
        out["triangle"] = tri
    quad = flat[starts[sizes == 4, None] + np.arange(4)]
    if len(quad):
        out["quad"] = quad
    return out


class MESH_OT_metric_coarsen(CoarsenOptions, bpy.types.Operator):
    """Coarsen the active mesh, keeping quads, borders, sharp edges, seams and UVs"""

    bl_idname = "mesh.metric_coarsen"
    bl_label = "Metric Coarsen"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH" and context.mode in {"OBJECT", "EDIT_MESH"}

    def execute(self, context):
        obj = context.active_object
        was_edit = context.mode == "EDIT_MESH"
        if was_edit:
            bpy.ops.object.mode_set(mode="OBJECT")
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            before, after = self._run(obj, wm)
        except Exception as e:  # user errors (bad mesh) and core errors alike: report, no traceback
            self.report({"ERROR"}, f"Metric Coarsen: {e}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
            if was_edit:
                bpy.ops.object.mode_set(mode="EDIT")
        self.report({"INFO"}, f"Metric Coarsen: {before} -> {after} faces")
        return {"FINISHED"}

    def _run(self, obj, wm):
        me = obj.data
        d = bridge.read_mesh(me)
        if len(d["starts"]) == 0:
            raise ValueError(f"mesh {me.name!r} has no faces")
        from metriccoarsen.surface import coarsen_surface  # the bundled core wheel
        faces = _faces_dict(d["flat"], d["starts"], d["sizes"])
        feat = None
        if self.preserve_sharp:
            m = d["sharp"] | d["seam"]
            feat = d["edges"][m]
        elif d["uv"]:
            feat = d["edges"][d["seam"]]  # seams always bound UV islands
        t0 = time.perf_counter()
        res = coarsen_surface(
            d["points"], faces, target_ratio=float(self.ratio), geom_tol=float(self.geom_tol),
            preserve_boundary=bool(self.preserve_borders), preserve_features=bool(self.preserve_sharp),
            feature_angle=math.degrees(self.feature_angle), feature_edges=feat,
            keep_quads=bool(self.keep_quads), smooth_iter=int(self.smooth_iter),
            progress=lambda f: wm.progress_update(int(100 * f)),
        )
        self._elapsed = time.perf_counter() - t0
        # coarse faces in Blender's layout
        parts = [res.faces[k] for k in ("triangle", "quad") if k in res.faces and len(res.faces[k])]
        cflat = np.concatenate([p.ravel() for p in parts]).astype(np.int64)
        csizes = np.concatenate([np.full(len(p), p.shape[1]) for p in parts]).astype(np.int64)
        cstarts = np.r_[0, np.cumsum(csizes)[:-1]].astype(np.int64)
        f2c = np.asarray(res.fine_to_coarse, np.int64)
        pp = np.asarray(res.point_parent, np.int64)
        parent = transfer.match_parents(d["flat"], d["starts"], d["sizes"], cflat, cstarts, csizes, f2c, pp)
        uv = {name: transfer.transfer_uv(d["flat"], d["starts"], d["sizes"], a, cflat, cstarts, csizes, f2c, pp,
                                         parent_face=parent)
              for name, a in d["uv"].items()}
        W = bridge.read_vertex_groups(obj, len(d["points"]))
        group_names = [g.name for g in obj.vertex_groups]  # stored on the mesh since Blender 3.0
        if W is not None:
            cnt = np.bincount(f2c, minlength=len(pp)).astype(np.float32)
            Wc = np.zeros((len(pp), W.shape[1]), np.float32)
            np.add.at(Wc, f2c, W)
            W = Wc / np.maximum(cnt, 1)[:, None]
        new = bpy.data.meshes.new(me.name)
        bridge.write_mesh(new, res.points, cflat, cstarts, csizes, uv=uv, material=d["material"][parent])
        for mat in me.materials:
            new.materials.append(mat)
        old = obj.data
        obj.data = new
        for name in group_names:
            if obj.vertex_groups.get(name) is None:
                obj.vertex_groups.new(name=name)
        bridge.write_vertex_groups(obj, W)
        if old.users == 0:
            bpy.data.meshes.remove(old)
        return len(d["starts"]), len(cstarts)


_classes = (MESH_OT_metric_coarsen,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
