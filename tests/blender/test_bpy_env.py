"""The Blender environment itself: bpy imports headless and takes numpy meshes."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def test_bpy_headless_mesh_from_numpy():
    assert int(np.__version__.split(".")[0]) == 1  # bpy 5.0 pins numpy < 2
    me = bpy.data.meshes.new("grid")
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    me.vertices.add(4)
    me.vertices.foreach_set("co", verts.ravel())
    me.loops.add(4)
    me.loops.foreach_set("vertex_index", np.arange(4, dtype=np.int32))
    me.polygons.add(1)
    me.polygons.foreach_set("loop_start", np.array([0], np.int32))
    me.polygons.foreach_set("loop_total", np.array([4], np.int32))
    me.update(calc_edges=True)
    assert len(me.polygons) == 1 and len(me.edges) == 4
    co = np.empty(12, np.float32)
    me.vertices.foreach_get("co", co)
    assert np.allclose(co.reshape(4, 3), verts)
