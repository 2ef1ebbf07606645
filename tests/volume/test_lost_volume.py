"""max_lost_volume: a level's boundary collapses change the domain's area
(3D: volume) by at most the budget, priced by the exact change of the
enclosed measure when one boundary point moves."""

import warnings

import numpy as np
import pytest

import metriccoarsen as mc
from builders import hybrid_3d
from conftest import shared_mesh
from helpers import assert_cli_error
from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology as T
from metriccoarsen.volume.default_mesh import naca0012
from metriccoarsen.volume.hierarchy import _measure_gradient


def _signed(mesh):
    return sum(float(G.signed_measure(mesh.points, b.type, b.data).sum()) for b in mesh.cells)


def _moved(mesh, p, q):
    pts = mesh.points.copy()
    pts[p] = q
    return mesh.replace(points=pts)


@pytest.mark.parametrize("make", [lambda: naca0012(), lambda: hybrid_3d(3)])
def test_gradient_gives_the_exact_change_of_the_enclosed_measure(make):
    m = make()
    if m.dim == 3:  # a curved boundary: bulge the box's points outwards
        c = m.points.mean(axis=0)
        m = _moved(m, np.arange(m.n_points), c + (m.points - c) * (1 + 0.1 * np.sin(7 * m.points[:, [1, 2, 0]])))
    g = _measure_gradient(m)
    bnd = np.flatnonzero(T.boundary_points(m))
    assert np.abs(g[~T.boundary_points(m)]).max() == 0
    rng = np.random.default_rng(0)
    v0 = _signed(m)
    h = np.abs(v0 / m.n_cells) ** (1 / m.dim)
    for p in rng.choice(bnd, 20, replace=False):
        q = m.points[p] + rng.normal(0, h, m.dim)
        dv = _signed(_moved(m, p, q)) - v0
        assert dv == pytest.approx(float((q - m.points[p]) @ g[p]), rel=1e-9, abs=1e-15 * abs(v0))


def _zone_measures(m):
    out = {}
    for b, z in zip(m.facets, m.facet_zone):
        p = m.points[b.data]
        if b.type == "line":
            v = np.linalg.norm(p[:, 1] - p[:, 0], axis=1)
        elif b.type == "triangle":
            v = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        else:
            v = 0.5 * np.linalg.norm(np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1]), axis=1)
        for zid in np.unique(z):
            out[int(zid)] = out.get(int(zid), 0.0) + float(v[z == zid].sum())
    return out


def _changes(mesh, levels=2, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = mc.coarsen(mesh, levels=levels, **kw)
    rows, prev = [], mesh
    for c in res.meshes:
        v0, v1 = abs(G.total_measure(prev)), abs(G.total_measure(c))
        z0, z1 = _zone_measures(prev), _zone_measures(c)
        rows.append((abs(v1 - v0) / v0, max(abs(z1[k] - z0[k]) / z0[k] for k in z0), c.n_cells))
        prev = c
    return rows


def test_default_airfoil_levels_keep_area_and_walls():
    rows = _changes(naca0012())
    assert all(dv <= 0.005 and dz <= 0.005 for dv, dz, _ in rows), rows
    # no budget: the far field loses more than the bound allows
    loose = _changes(naca0012(), levels=1, max_lost_volume=1.0)
    assert loose[0][0] > 0.005 and loose[0][2] < rows[0][2]


@pytest.mark.shared
@pytest.mark.parametrize("rel", ["su2_testcases/rae2822__mesh_RAE2822_turb.su2",
                                 "su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2",
                                 "su2_testcases/sphere__slice_2syms.su2"])
def test_shared_levels_keep_the_domain(rel):
    # rae2822 lost 1.8 % of its area in level 1 without the budget
    rows = _changes(mc.read(shared_mesh(rel)))
    assert all(dv <= 0.005 for dv, _, _ in rows), rows


def test_cli_refuses_a_budget_out_of_range(tmp_path):
    src = tmp_path / "in.su2"
    mc.write(naca0012(), src)
    assert_cli_error("coarsen", "--max-lost-volume", "2", str(src), str(tmp_path / "o.su2"),
                     contains="max_lost_volume")
    assert not (tmp_path / "o.su2").exists()
