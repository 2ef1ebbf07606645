"""The fast paths of one coarsening level equal their reference formulations:

* the edge table (:func:`metriccoarsen.model.topology.edge_index`: one compiled
  bucket pass) equals the key-column build grouped by the counting sort
  ``lex_group`` (``reference.topology.edge_index_keys``);
* the sheet sweeps' edge masks (``_hierarchy_jit.thin_edge_mask``,
  ``_hierarchy_jit.aligned_edge_mask``: vectors and lengths only where an edge can
  pass) equal the numpy forms over all edges (``reference.hierarchy.thin_edge_mask``,
  ``reference.hierarchy.aligned_edge_mask``);
* the chord pairs (``_selection_jit.chord_pairs``) equal the numpy filter of the
  directed edges (``reference.selection.chord_pairs``), and ``add_rows_at``
  (the lost-measure sums) equals ``np.add.at``.
"""

import numpy as np
import pytest

from metriccoarsen.volume import _hierarchy_jit
from metriccoarsen.volume import _selection_jit
from metriccoarsen.volume import hierarchy as H
from metriccoarsen.model import topology as T
from metriccoarsen.volume.analysis import analyse
from metriccoarsen.volume.default_mesh import naca0012_3d, structured_hybrid
from metriccoarsen.model.mesh import CellBlock, HybridMesh
from reference import hierarchy as ref_hierarchy
from reference import selection as ref_selection
from reference import topology as ref_topology


def _same_edges(mesh):
    a = T.edge_index(mesh)
    b = ref_topology.edge_index_keys(mesh)
    assert a.edges.dtype == b.edges.dtype and a.edges.shape == b.edges.shape
    assert np.array_equal(a.edges, b.edges)
    assert len(a.cell_edges) == len(b.cell_edges)
    for x, y in zip(a.cell_edges, b.cell_edges):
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


def test_edge_table_matches_keys_naca_3d():
    _same_edges(naca0012_3d(n_cells=2000, nz=2))


@pytest.mark.parametrize("seed", [0, 1])
def test_tables_random_soups(seed):
    # few points: buckets of more than 32 rows (the sorted fallback) and
    # faces of many cells; more points: the small-bucket paths
    for n_points in (9, 40, 400):
        m = _soup(n_points, {"tetra": 60, "pyramid": 25, "wedge": 30, "hexahedron": 20}, seed)
        _same_edges(m)
    

def test_tables_empty_and_single_blocks():
    rng = np.random.default_rng(3)
    pts = rng.random((12, 3))
    hexes = np.array([[0, 1, 2, 3, 4, 5, 6, 7], [4, 5, 6, 7, 8, 9, 10, 11]], np.int64)
    m = HybridMesh(pts, [CellBlock("tetra", np.zeros((0, 4), np.int64)), CellBlock("hexahedron", hexes)])
    _same_edges(m)
    m = HybridMesh(pts, [CellBlock("hexahedron", hexes), CellBlock("wedge", np.zeros((0, 6), np.int64)),
                         CellBlock("tetra", np.array([[0, 1, 2, 11]], np.int64))])
    _same_edges(m)


@pytest.mark.parametrize("dim", [2, 3])
def test_sweep_masks_match_numpy(dim):
    m0 = structured_hybrid(3000, dim=dim)
    a = analyse(m0)
    rng = np.random.default_rng(dim)
    hdir = np.ascontiguousarray(a.directions[:, :, 0])
    Mc = np.ascontiguousarray(a.coarse_metric)
    for trial in range(3):
        # a sub-mesh's worth of points: the current points through pp
        pp = np.sort(rng.choice(m0.n_points, m0.n_points - 7 * trial, replace=False)).astype(np.int64)
        pts = m0.points[pp]
        from metriccoarsen.model.mesh import HybridMesh as HM
        cur = HM(pts, [CellBlock(b.type, np.searchsorted(pp, b.data[np.isin(b.data, pp).all(axis=1)]))
                       for b in m0.cells])
        e = T.edges(cur)
        done0 = rng.random(m0.n_points) < 0.4
        if trial == 2:
            done0[:] = True
        # random directions too: |cos| across the whole range of the bounds
        hd0 = hdir if trial == 0 else rng.standard_normal(hdir.shape)
        hd0 = np.ascontiguousarray(hd0 / np.linalg.norm(hd0, axis=1, keepdims=True))
        got = _hierarchy_jit.thin_edge_mask(e, cur.points, pp, hd0, done0, 0.7)
        assert np.array_equal(got, ref_hierarchy.thin_edge_mask(cur, e, hd0[pp], done0[pp]))
        an = (rng.random(cur.n_points) < 0.7) | (trial == 2)
        got = _hierarchy_jit.aligned_edge_mask(e, cur.points, pp, hd0, an, Mc, H.SHEET_MAX_LENGTH, 0.8)
        ref = ref_hierarchy.aligned_edge_mask(cur, e, hd0[pp], an, Mc[pp])
        assert np.array_equal(got, ref)
        # the edge vectors themselves as direction: every edge is aligned
        v = (cur.points[e[:, 1]] - cur.points[e[:, 0]])[:, : hd0.shape[1]]
        hd1 = hd0.copy()
        hd1[pp[e[:, 0]]] = v / np.linalg.norm(v, axis=1, keepdims=True)
        got = _hierarchy_jit.aligned_edge_mask(e, cur.points, pp, hd1, an, Mc * 40.0, H.SHEET_MAX_LENGTH, 0.8)
        assert np.array_equal(got, ref_hierarchy.aligned_edge_mask(cur, e, hd1[pp], an, (Mc * 40.0)[pp]))
        assert np.array_equal(_hierarchy_jit.thin_edge_mask(e, cur.points, pp, hd1, done0, 0.7),
                              ref_hierarchy.thin_edge_mask(cur, e, hd1[pp], done0[pp]))


def test_chord_pairs_match_numpy():
    from metriccoarsen.volume import selection as S

    m = structured_hybrid(3000, dim=2)
    e = T.edges(m)
    rng = np.random.default_rng(5)
    for layer in (rng.integers(-1, 7, m.n_points), np.asarray(analyse(m).layer)):
        layer = np.ascontiguousarray(layer, dtype=np.int64)
        a, b = _selection_jit.chord_pairs(e, layer)
        ra, rb = ref_selection.chord_pairs(e, layer)
        assert len(ra) > 0
        assert np.array_equal(a, ra) and np.array_equal(b, rb)


def test_add_rows_at_matches_numpy():
    rng = np.random.default_rng(6)
    acc = rng.standard_normal((50, 3))
    idx = rng.integers(0, 50, 1000).astype(np.int64)
    vals = rng.standard_normal((1000, 3)) * 10.0 ** rng.integers(-8, 8, (1000, 1))
    ref = acc.copy()
    np.add.at(ref, idx, vals)
    _hierarchy_jit.add_rows_at(acc, idx, vals)
    assert np.array_equal(acc, ref)
