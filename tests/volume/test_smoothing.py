"""volume.smoothing: a smoothing move never makes a cell worse than both the
quality floor and its old self, the rule edge collapses obey."""

import numpy as np
import pytest

from builders import orient, quad_lattice
from conftest import shared_mesh
from helpers import coarsen_quietly
from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology as T
from metriccoarsen.model.mesh import HybridMesh
from metriccoarsen.volume.smoothing import smooth


def _jittered_triangles(n=12, amp=0.3, seed=5):
    """n x n unit squares cut into triangles, interior points moved by up to
    ``amp`` of the spacing: many cells far from the smoothed shape."""
    x = np.linspace(0.0, 1.0, n + 1)
    pts, _, q = quad_lattice(x, x)
    rng = np.random.default_rng(seed)
    inner = (pts > 0).all(axis=1) & (pts < 1).all(axis=1)
    pts[inner] += rng.uniform(-amp, amp, (inner.sum(), 2)) / n
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return HybridMesh(points=pts, cells=[("triangle", orient(pts, "triangle", tris))])


@pytest.mark.parametrize("floor", [0.0, 0.3, 0.6])
def test_no_cell_ends_below_floor_and_old_value(floor):
    m = _jittered_triangles()
    free = ~T.boundary_points(m)
    old = G.scaled_jacobian(m.points, "triangle", m.cells[0].data)
    out, moved = smooth(m, free=free, passes=3, min_quality=floor)
    new = G.scaled_jacobian(out.points, "triangle", out.cells[0].data)
    assert moved.sum() > 0.5 * free.sum()  # the guard holds moves back, it does not freeze the mesh
    assert (new >= np.minimum(floor, old)).all()
    assert np.array_equal(out.points[~moved], m.points[~moved])


def test_floor_holds_back_the_moves_that_break_it():
    # floor 0.8 (above most cells' value): without the floor the pass takes
    # some cells below min(0.8, old); with it those moves are undone and the
    # other moves still made
    m = _jittered_triangles()
    free = ~T.boundary_points(m)
    conn = m.cells[0].data
    old = G.scaled_jacobian(m.points, "triangle", conn)
    bound = np.minimum(0.8, old)
    loose, moved_loose = smooth(m, free=free, passes=1, min_quality=0.0)
    assert (G.scaled_jacobian(loose.points, "triangle", conn) < bound).sum() > 5
    strict, moved = smooth(m, free=free, passes=1, min_quality=0.8)
    assert (G.scaled_jacobian(strict.points, "triangle", conn) >= bound).all()
    assert 0.25 * moved_loose.sum() < moved.sum() < moved_loose.sum()


def _min_sj(mesh):
    return min(float(G.scaled_jacobian(mesh.points, b.type, b.data).min()) for b in mesh.cells if len(b))


@pytest.mark.shared
def test_brick_tets_level_keeps_the_collapse_floor():
    # smoothing took the level's worst tetrahedron from the collapses' 0.05 to
    # 0.004. (Later levels also see chord collapses of the layers the analysis
    # finds there, which are held to validity, not to the floor.)
    fine, res = coarsen_quietly(shared_mesh("su2_testcases/brick_tets__mesh_brick_tets_ffd.su2"), levels=1)
    assert _min_sj(fine) > 0.2
    assert _min_sj(res.meshes[0]) >= 0.05 - 1e-12


@pytest.mark.shared
def test_mixed_hex_wedge_pyramid_levels_have_no_flat_cell():
    # sheets in anisotropic regions left hexahedra and pyramids of scaled
    # Jacobian 2e-16: flat cells that counted as valid
    _, res = coarsen_quietly(shared_mesh("su2_testcases/MixElemsKnowles__mesh.su2"), levels=2, reorient=True)
    assert [_min_sj(m) > 1e-3 for m in res.meshes] == [True, True]
