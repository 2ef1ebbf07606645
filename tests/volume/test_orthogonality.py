"""volume.orthogonality: finite-volume face non-orthogonality, and the
collapses and smoothing moves held to it."""

import math

import numpy as np
import pytest

from builders import hex_grid, orient, quad_lattice
from conftest import shared_mesh
from helpers import coarsen_quietly
from metriccoarsen.compare import checkmesh
from metriccoarsen.model import cells as C
from metriccoarsen.model.mesh import pack_blocks
from metriccoarsen.multigrid.grids import _with_boundary
from metriccoarsen.volume.orthogonality import NONORTH_LIMIT, worst_face_angle


def _table(mesh):
    """(conn (n, W), codes (n,)) of all cells."""
    conn, code, _ = pack_blocks(mesh.cells, mesh.cell_zone, mesh.n_points)
    return conn, code


def per_cell_worst(mesh):
    conn, code = _table(mesh)
    return worst_face_angle(mesh.points, conn, code, np.arange(mesh.n_cells), mesh.n_cells)


def test_closed_form_angles():
    # a Cartesian grid is orthogonal
    assert per_cell_worst(hex_grid(3, 2, 2)).max() == 0.0
    # 4 x 3 squares, triangles right of x = 2 (diagonal (0, 2)): two triangles of
    # neighbouring squares have centroids (2/3, 1/3) and (4/3, 2/3) across x = 1
    pts, _, q = quad_lattice(np.arange(5.0), np.arange(4.0))
    xc = pts[q].mean(axis=1)[:, 0]
    t = q[xc > 2]
    tris = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 2, 3]]])
    m = _with_boundary(pts, [("triangle", orient(pts, "triangle", tris)), ("quad", q[xc < 2])])
    w = per_cell_worst(m)
    assert w.max() == pytest.approx(math.degrees(math.atan(0.5)), abs=1e-12)
    # a group's worst covers only faces with one of its cells
    conn, code = _table(m)
    owner = np.full(m.n_cells, -1)
    quads = np.flatnonzero(code == C.TYPE_ORDER.index("quad"))
    owner[quads[(m.points[conn[quads, 0]][:, 0] == 0)]] = 0  # the left column of quads
    assert worst_face_angle(m.points, conn, code, owner, 1)[0] == 0.0
    if checkmesh.available():
        assert checkmesh.check_mesh(m)["nonortho_max"] == pytest.approx(w.max(), abs=1e-3)


@pytest.mark.shared
def test_isotropic_tet_levels_have_no_severe_face():
    # without the check the first level of brick_tets had 86 severely
    # non-orthogonal faces (checkMesh), the fine mesh none
    fine, res = coarsen_quietly(shared_mesh("su2_testcases/brick_tets__mesh_brick_tets_ffd.su2"), levels=1)
    assert per_cell_worst(fine).max() < NONORTH_LIMIT
    lv = res.meshes[0]
    assert per_cell_worst(lv).max() <= NONORTH_LIMIT + 1e-9
    assert fine.n_cells / lv.n_cells >= 2.5
    if checkmesh.available():
        r = checkmesh.check_mesh(lv)
        assert r["severe"] == 0 and r["failed"] == 0


@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_matches_the_numpy_form(dim):
    from builders import hybrid_3d, tri_quad_grid
    from reference.orthogonality import worst_face_angle as reference

    m = tri_quad_grid(12) if dim == 2 else hybrid_3d(6)
    rng = np.random.default_rng(4)
    pts = m.points + rng.uniform(-0.2, 0.2, m.points.shape) / 12
    conn, code = _table(m)
    owner = rng.integers(-1, 40, m.n_cells)
    got = worst_face_angle(pts, conn, code, owner, 40)
    want = reference(pts, conn, code, owner, 40)
    assert got.max() > 10
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
