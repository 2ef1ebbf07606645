import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen import geometry as G
from metriccoarsen.mesh import HybridMesh


def unit_cells():
    hexp = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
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
