"""Defective inputs: folded cells are counted, warned about, kept as they are
with their neighbours, and the rest of the mesh is coarsened."""

import warnings

import numpy as np
import pytest

import metriccoarsen as mc
from builders import fold_cells
from conftest import shared_mesh
from metriccoarsen.model import geometry as G
from metriccoarsen.volume.default_mesh import naca0012
from metriccoarsen.volume.hierarchy import frozen_points


def _folded(mesh, o):
    return sum(int(G.inverted_mask(mesh.points, b.type, b.data, o).sum()) for b in mesh.cells if len(b))


def _check(mesh, min_ratio):
    o = G.mesh_orientation(mesh)
    n_bad = _folded(mesh, o)
    frozen = frozen_points(mesh, o)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = mc.coarsen(mesh, levels=1)
    said = [str(x.message) for x in w if "folded" in str(x.message)]
    assert said == [f"{n_bad} folded (inverted or degenerate) input cells are kept as they are, frozen with "
                    "their neighbours; the rest of the mesh is coarsened around them"]
    assert res.input_report["folded_cells"] == n_bad
    c, f2c, pp = res.meshes[0], res.fine_to_coarse[0], res.point_parent[0]
    assert mesh.n_cells / c.n_cells >= min_ratio
    # the frozen points are all kept, in place, and the folds are the input's
    assert np.array_equal(pp[f2c[frozen]], np.flatnonzero(frozen))
    assert np.array_equal(c.points[f2c[frozen]], mesh.points[frozen])
    assert _folded(c, o) == n_bad
    return n_bad


def test_default_airfoil_with_one_percent_folded_cells():
    m = naca0012()
    bad, _ = fold_cells(m, m.n_cells // 140, seed=2)
    n = _check(bad, 2.0)
    assert 0.005 * m.n_cells < n < 0.02 * m.n_cells


@pytest.mark.shared
def test_brick_tets_with_one_percent_folded_cells():
    m = mc.read(shared_mesh("su2_testcases/brick_tets__mesh_brick_tets_ffd.su2"))
    bad, _ = fold_cells(m, m.n_cells // 500, seed=0)
    n = _check(bad, 1.5)
    assert 0.005 * m.n_cells < n < 0.02 * m.n_cells
