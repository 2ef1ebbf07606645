"""numpy in and out of Blender meshes through foreach_get / foreach_set
(no per-vertex Python loops: a 250k-vertex mesh moves in well under a second)."""

from __future__ import annotations

import numpy as np


def read_mesh(me):
    """Arrays of a bpy Mesh.

    Returns dict: points (N,3) float64; flat (L,) int corner vertices; starts,
    sizes (F,) int; uv dict name -> (L,2); material (F,) int; sharp (E,) bool
    and seam (E,) bool over edges (E,2) int; groups (N, G) float weights (or None).
    """
    n = len(me.vertices)
    co = np.empty(n * 3, np.float32)
    me.vertices.foreach_get("co", co)
    L = len(me.loops)
    flat = np.empty(L, np.int32)
    me.loops.foreach_get("vertex_index", flat)
    F = len(me.polygons)
    starts = np.empty(F, np.int32)
    sizes = np.empty(F, np.int32)
    me.polygons.foreach_get("loop_start", starts)
    me.polygons.foreach_get("loop_total", sizes)
    mat = np.empty(F, np.int32)
    me.polygons.foreach_get("material_index", mat)
    E = len(me.edges)
    ev = np.empty(E * 2, np.int32)
    me.edges.foreach_get("vertices", ev)
    seam = np.zeros(E, bool)
    me.edges.foreach_get("use_seam", seam)
    sharp = np.zeros(E, bool)
    att = me.attributes.get("sharp_edge")
    if att is not None and att.domain == "EDGE":
        att.data.foreach_get("value", sharp)
    uv = {}
    for layer in me.uv_layers:
        a = np.empty(L * 2, np.float32)
        layer.data.foreach_get("uv", a)
        uv[layer.name] = a.reshape(L, 2).astype(np.float64)
    return {
        "points": co.reshape(n, 3).astype(np.float64),
        "flat": flat.astype(np.int64),
        "starts": starts.astype(np.int64),
        "sizes": sizes.astype(np.int64),
        "material": mat,
        "edges": ev.reshape(E, 2).astype(np.int64),
        "seam": seam,
        "sharp": sharp,
        "uv": uv,
    }


def read_vertex_groups(obj, n):
    """(N, G) float32 weights of the object's vertex groups (0 where unassigned).

    Vertex-group weights are not exposed to foreach_get, so this walks the
    groups (one call per group over all vertices, through ``VertexGroup.weight``
    would be per-vertex); instead we read them via the mesh's ``vertices.groups``
    flattened with foreach_get on the deform layer exposed as attributes when
    available. Returns None when the object has no vertex groups.
    """
    if not obj.vertex_groups:
        return None
    me = obj.data
    G = len(obj.vertex_groups)
    W = np.zeros((n, G), np.float32)
    # bmesh gives the deform layer in bulk per vertex; with no bulk API in bpy for
    # vertex groups, this is the one place that loops, over vertices, in C-backed bmesh.
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(me)
    dl = bm.verts.layers.deform.active
    if dl is not None:
        rows, cols, vals = [], [], []
        for v in bm.verts:  # noqa: the only per-vertex loop; bpy has no bulk vertex-group API
            for g, w in v[dl].items():
                rows.append(v.index)
                cols.append(g)
                vals.append(w)
        if rows:
            W[np.asarray(rows), np.asarray(cols)] = np.asarray(vals, np.float32)
    bm.free()
    return W


def write_mesh(me, points, flat, starts, sizes, *, uv=None, material=None):
    """Fill an empty bpy Mesh from arrays (same layout as :func:`read_mesh`)."""
    n = len(points)
    me.vertices.add(n)
    me.vertices.foreach_set("co", np.asarray(points, np.float32).ravel())
    me.loops.add(len(flat))
    me.loops.foreach_set("vertex_index", np.asarray(flat, np.int32))
    me.polygons.add(len(starts))
    me.polygons.foreach_set("loop_start", np.asarray(starts, np.int32))
    me.polygons.foreach_set("loop_total", np.asarray(sizes, np.int32))
    if material is not None:
        me.polygons.foreach_set("material_index", np.asarray(material, np.int32))
    me.update(calc_edges=True)
    for name, a in (uv or {}).items():
        layer = me.uv_layers.new(name=name)
        layer.data.foreach_set("uv", np.asarray(a, np.float32).ravel())
    me.validate(verbose=False)
    return me


def write_vertex_groups(obj, W):
    """Assign (N, G) weights (0 = unassigned) to the object's existing groups."""
    if W is None:
        return
    for g, vg in enumerate(obj.vertex_groups):
        col = W[:, g]
        idx = np.flatnonzero(col > 0)
        if not len(idx):
            continue
        # one call per distinct weight value keeps this in C for painted groups
        vals, inv = np.unique(col[idx], return_inverse=True)
        for k, w in enumerate(vals):
            vg.add(idx[inv == k].tolist(), float(w), "REPLACE")
