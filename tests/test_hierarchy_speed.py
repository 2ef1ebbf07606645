"""The fast paths of one coarsening level equal their reference formulations:

* the edge and face tables (:func:`metriccoarsen.topology.edge_index`,
  :func:`metriccoarsen.topology.face_index`: one compiled bucket pass each)
  equal the key-column builds grouped by the counting sort ``lex_group``
  (``_edge_index_keys``, ``_face_index_keys``);
"""

import numpy as np
import pytest

from metriccoarsen import topology as T
from metriccoarsen.default_mesh import naca0012_3d, structured_hybrid
from metriccoarsen.mesh import CellBlock, HybridMesh


def _same_edges(mesh):
    a = T.edge_index(mesh)
    b = T._edge_index_keys(mesh)
    assert a.edges.dtype == b.edges.dtype and a.edges.shape == b.edges.shape
    assert np.array_equal(a.edges, b.edges)
    assert len(a.cell_edges) == len(b.cell_edges)
    for x, y in zip(a.cell_edges, b.cell_edges):
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def _same_faces(mesh):
    a = T.face_index(mesh)
    b = T._face_index_keys(mesh)
    assert list(a.faces) == list(b.faces)
    for k in b.faces:
        for x, y in ((a.faces[k], b.faces[k]), (a.sorted_faces[k], b.sorted_faces[k]),
                     (a.count[k], b.count[k]), (a.owner[k], b.owner[k])):
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def _soup(n_points, counts, seed):
    """A 3D 'mesh' of random cells (distinct nodes per cell, any overlap):
    large buckets, faces shared by many cells, blocks of every type."""
    rng = np.random.default_rng(seed)
    pts = rng.random((n_points, 3))
    nv = {"tetra": 4, "pyramid": 5, "wedge": 6, "hexahedron": 8}
    blocks = []
    for t, c in counts.items():
        data = np.array([rng.choice(n_points, nv[t], replace=False) for _ in range(c)], np.int64).reshape(c, nv[t])
        blocks.append(CellBlock(t, data))
    return HybridMesh(pts, blocks)


@pytest.mark.parametrize("dim", [2, 3])
def test_edge_table_matches_keys(dim):
    _same_edges(structured_hybrid(3000, dim=dim))


def test_face_table_matches_keys_3d():
    _same_faces(structured_hybrid(3000, dim=3))
    m = naca0012_3d(n_cells=2000, nz=2)
    _same_edges(m)
    _same_faces(m)


@pytest.mark.parametrize("seed", [0, 1])
def test_tables_random_soups(seed):
    # few points: buckets of more than 32 rows (the sorted fallback) and
    # faces of many cells; more points: the small-bucket paths
    for n_points in (9, 40, 400):
        m = _soup(n_points, {"tetra": 60, "pyramid": 25, "wedge": 30, "hexahedron": 20}, seed)
        _same_edges(m)
        _same_faces(m)


def test_tables_empty_and_single_blocks():
    rng = np.random.default_rng(3)
    pts = rng.random((12, 3))
    hexes = np.array([[0, 1, 2, 3, 4, 5, 6, 7], [4, 5, 6, 7, 8, 9, 10, 11]], np.int64)
    m = HybridMesh(pts, [CellBlock("tetra", np.zeros((0, 4), np.int64)), CellBlock("hexahedron", hexes)])
    _same_edges(m)
    _same_faces(m)
    m = HybridMesh(pts, [CellBlock("hexahedron", hexes), CellBlock("wedge", np.zeros((0, 6), np.int64)),
                         CellBlock("tetra", np.array([[0, 1, 2, 11]], np.int64))])
    _same_edges(m)
    _same_faces(m)
