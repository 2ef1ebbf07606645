"""Scenarios run inside real Blender (the PyPI ``bpy`` module) in a subprocess,
one per call, with a temporary Blender user folder so the installed extension
never touches the real one. Prints one JSON line ``RESULT {...}``.

    python blender_scenarios.py ZIP SCENARIO
"""

import json
import math
import sys
import time

import bpy
import numpy as np


def install(zip_path):
    r = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    assert r == {"FINISHED"}, r
    assert "bl_ext.user_default.metriccoarsen" in bpy.context.preferences.addons.keys()


def counts(obj):
    sizes = np.empty(len(obj.data.polygons), np.int32)
    obj.data.polygons.foreach_get("loop_total", sizes)
    return int(len(sizes)), float((sizes == 4).mean()) if len(sizes) else 0.0


def evaluated_counts(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    sizes = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    ev.to_mesh_clear()
    return int(len(sizes)), float((sizes == 4).mean()) if len(sizes) else 0.0


def uv_range(obj):
    me = obj.data
    if not me.uv_layers:
        return None
    a = np.empty(len(me.loops) * 2, np.float32)
    me.uv_layers[0].data.foreach_get("uv", a)
    a = a.reshape(-1, 2)
    return [a.min(0).tolist(), a.max(0).tolist()]


def decimate(obj, ratio):
    """Blender's Decimate (Collapse) on a copy; returns (faces, quad fraction, seconds)."""
    cp = obj.copy()
    cp.data = obj.data.copy()
    bpy.context.collection.objects.link(cp)
    mod = cp.modifiers.new("dec", "DECIMATE")
    mod.decimate_type = "COLLAPSE"
    mod.ratio = ratio
    t0 = time.perf_counter()
    f, q = evaluated_counts(cp)
    dt = time.perf_counter() - t0
    bpy.data.objects.remove(cp)
    return f, q, dt


def select_only(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def scenario_suzanne():
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    f0, q0 = counts(obj)
    uv0 = uv_range(obj)
    df, dq, _ = decimate(obj, 0.5)
    select_only(obj)
    r = bpy.ops.mesh.metric_coarsen(ratio=0.5)
    f1, q1 = counts(obj)
    return {"ret": sorted(r), "faces_before": f0, "quad_before": q0, "faces_after": f1, "quad_after": q1,
            "uv_before": uv0, "uv_after": uv_range(obj), "uv_layers": len(obj.data.uv_layers),
            "decimate_faces": df, "decimate_quads": dq}


def scenario_uvgrid():
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=40, size=2.0, calc_uvs=True)
    obj = bpy.context.active_object
    vg = obj.vertex_groups.new(name="left")
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    left = np.flatnonzero(co.reshape(-1, 3)[:, 0] < 0)
    vg.add(left.tolist(), 1.0, "REPLACE")
    mat = bpy.data.materials.new("m0")
    obj.data.materials.append(mat)
    f0, q0 = counts(obj)
    uv0 = uv_range(obj)
    select_only(obj)
    r = bpy.ops.mesh.metric_coarsen(ratio=0.25)
    f1, q1 = counts(obj)
    return {"ret": sorted(r), "faces_before": f0, "faces_after": f1, "quad_after": q1, "uv_before": uv0,
            "uv_after": uv_range(obj), "groups": [g.name for g in obj.vertex_groups],
            "materials": [m.name for m in obj.data.materials]}


def scenario_big():
    # ~200k faces: a UV sphere (quads + pole fans) vs Decimate at ratio 0.1. The two
    # tools alternate, three runs each on fresh copies, and each one's fastest run
    # counts, so neither a hiccup nor a drift of the shared machine's load decides the
    # comparison (two runs of each, one tool after the other: lost once, 2.63 against
    # 2.37 s, with another job on the machine).
    bpy.ops.mesh.primitive_uv_sphere_add(segments=512, ring_count=400, radius=1.0)
    src = bpy.context.active_object
    f0, _ = counts(src)
    runs_dec, runs_ours = [], []
    for _ in range(3):
        df, dq, dt_dec = decimate(src, 0.1)
        runs_dec.append(dt_dec)
        obj = src.copy()
        obj.data = src.data.copy()
        bpy.context.collection.objects.link(obj)
        select_only(obj)
        t0 = time.perf_counter()
        r = bpy.ops.mesh.metric_coarsen(ratio=0.1)
        runs_ours.append(time.perf_counter() - t0)
        f1, q1 = counts(obj)
    return {"ret": sorted(r), "faces_before": f0, "faces_after": f1, "quad_after": q1, "time_s": min(runs_ours),
            "decimate_faces": df, "decimate_time_s": min(runs_dec), "runs_ours": runs_ours, "runs_decimate": runs_dec}


def scenario_undo():
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    f0, _ = counts(obj)
    select_only(obj)
    opts = bpy.ops.mesh.metric_coarsen.get_rna_type()
    r = bpy.ops.mesh.metric_coarsen(ratio=0.5)
    f1, _ = counts(obj)
    can_undo = bool(bpy.ops.ed.undo.poll())
    f2 = None
    if can_undo:
        bpy.ops.ed.undo()
        f2, _ = counts(bpy.context.active_object)
    from bl_ext.user_default.metriccoarsen.operators import MESH_OT_metric_coarsen

    return {"ret": sorted(r), "faces_before": f0, "faces_after": f1, "undo_poll": can_undo,
            "faces_after_undo": f2, "bl_options": sorted(MESH_OT_metric_coarsen.bl_options),
            "background": bool(bpy.app.background), "windows": len(bpy.context.window_manager.windows)}


def scenario_errors():
    out = {}
    bpy.ops.object.camera_add()
    out["poll_camera"] = bool(bpy.ops.mesh.metric_coarsen.poll())
    me = bpy.data.meshes.new("empty")
    obj = bpy.data.objects.new("empty", me)
    bpy.context.collection.objects.link(obj)
    select_only(obj)
    try:
        r = bpy.ops.mesh.metric_coarsen(ratio=0.5)
        out["empty_ret"] = sorted(r)
    except RuntimeError as e:  # an operator returning CANCELLED with an ERROR report raises here
        out["empty_error"] = str(e).strip()
    return out


def scenario_register_cycle():
    import addon_utils

    mod = "bl_ext.user_default.metriccoarsen"
    addon_utils.disable(mod, default_set=True)
    gone = not hasattr(bpy.types, "MESH_OT_metric_coarsen")
    addon_utils.enable(mod, default_set=True)
    back = hasattr(bpy.types, "MESH_OT_metric_coarsen") or hasattr(bpy.ops.mesh, "metric_coarsen")
    return {"unregistered": gone, "registered_again": back,
            "panel": hasattr(bpy.types, "VIEW3D_PT_metric_coarsen")}


if __name__ == "__main__":
    zip_path, name = sys.argv[-2], sys.argv[-1]
    install(zip_path)
    res = globals()["scenario_" + name]()
    print("RESULT " + json.dumps(res), flush=True)
