import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model import geometry as G
from metriccoarsen.model.mesh import HybridMesh

from builders import unit_hex_points


def unit_cells():
    hexp = unit_hex_points()
    wed = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1]], float)
    pyr = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], float)
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    return {"hexahedron": (hexp, 1.0), "wedge": (wed, 0.5), "pyramid": (pyr, 1 / 3), "tetra": (tet, 1 / 6)}


@pytest.mark.parametrize("ct", ["hexahedron", "wedge", "pyramid", "tetra"])
def test_unit_volumes_and_orientation(ct):
    p, vol = unit_cells()[ct]
    conn = np.arange(len(p))[None]
    assert G.signed_measure(p, ct, conn)[0] == pytest.approx(vol)
    assert (G.corner_dets(p, ct, conn) > 0).all()
    assert not G.inverted_mask(p, ct, conn)[0]
    # mirrored cell is inverted
    q = p * np.array([1, 1, -1.0])
    assert G.signed_measure(q, ct, conn)[0] == pytest.approx(-vol)
    assert G.inverted_mask(q, ct, conn)[0]


def test_arrays_read_only_and_input_not_frozen():
    pts = np.random.default_rng(0).random((4, 2))
    tri = np.array([[0, 1, 2], [1, 3, 2]])
    m = HybridMesh(points=pts, cells=[("triangle", tri)])
    assert not m.points.flags.writeable and not m.cells[0].data.flags.writeable
    pts[0, 0] = 5.0  # the caller's array stays writeable and independent
    assert m.points[0, 0] != 5.0
    assert m.zone_counts() == {"fluid": {"kind": "cell", "cells": 2}}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(points=np.zeros((0, 2)), cells=[("triangle", np.zeros((0, 3), int))]), "empty"),
        (dict(points=[[0, 0], [1, 0], [np.nan, 1]], cells=[("triangle", [[0, 1, 2]])]), "non-finite"),
        (dict(points=[[0, 0], [1, 0], [0, 1]], cells=[("triangle", [[0, 1, 3]])]), "out of range"),
        (dict(points=[[0, 0], [1, 0], [0, 1]], cells=[("triangle", [[0, 1, 1]])]), "repeated"),
        (dict(points=[[0, 0], [1, 0], [0, 1]], cells=[("hexagon", [[0, 1, 2]])]), "unknown cell type"),
    ],
)
def test_invalid_meshes_raise(kwargs, match):
    with pytest.raises(mc.InvalidMeshError, match=match):
        HybridMesh(**kwargs)


@pytest.mark.parametrize("k", [3, 4, 5, 6, 8])
def test_repeated_node_kernel_matches_pairwise_columns(k):
    from metriccoarsen.model import mesh as M
    from metriccoarsen.model._mesh_jit import repeated_node_rows

    rng = np.random.default_rng(k)
    data = rng.integers(0, 3 * k, size=(5000, k)).astype(np.int64)
    rep, count = repeated_node_rows(data)
    s = np.sort(data, axis=1)
    ref = (s[:, 1:] == s[:, :-1]).any(axis=1)
    assert np.array_equal(rep, ref) and count == int(ref.sum())
    small = M._repeated_node_rows(data)  # below the kernel threshold: numpy columns
    assert np.array_equal(small, ref)
    clean = np.arange(5000 * k, dtype=np.int64).reshape(5000, k)
    assert repeated_node_rows(clean)[1] == 0 and M._repeated_node_rows(clean) is None


def test_repeated_node_error_on_a_large_block():
    from metriccoarsen.model.errors import InvalidMeshError
    from metriccoarsen.model.mesh import HybridMesh, _KERNEL_MIN_ROWS

    m = _KERNEL_MIN_ROWS + 10
    tri = np.arange(3 * m, dtype=np.int64).reshape(m, 3)
    tri[m - 5, 2] = tri[m - 5, 0]
    pts = np.random.default_rng(0).random((3 * m, 2))
    with pytest.raises(InvalidMeshError, match=rf"triangle cell {m - 5} has a repeated node.*\(1 such\)"):
        HybridMesh(pts, [("triangle", tri)])
