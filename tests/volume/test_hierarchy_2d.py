"""The coarsening engine on 2D hybrid meshes: the figures of the engine issue."""

from __future__ import annotations

import math

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model import geometry as G
from metriccoarsen.volume.analysis import analyse

from conftest import shared_mesh
from helpers import bl_quads, check_level, structural_layers

dm = pytest.importorskip("metriccoarsen.volume.default_mesh")


@pytest.fixture(scope="module")
def airfoil():
    return dm.naca0012(layers=30)


def run_levels(mesh, levels, wall="airfoil"):
    orient = G.mesh_orientation(mesh)
    res = mc.coarsen(mesh, levels=levels)
    rows = []
    fine = mesh
    a_f = analyse(fine)
    for c, f2c, pp, rep in zip(res.meshes, res.fine_to_coarse, res.point_parent, res.reports):
        check_level(fine, c, f2c, pp, orientation=orient)
        a_c = analyse(c)
        rows.append(dict(
            cells_f=fine.n_cells, cells_c=c.n_cells,
            tri_f=fine.cell_counts().get("triangle", 0), tri_c=c.cell_counts().get("triangle", 0),
            layers_f=structural_layers(fine, wall), layers_c=structural_layers(c, wall),
            detected_f=a_f.n_layers, detected_c=a_c.n_layers,
            wall_f=fine.zone_counts()[wall]["faces"], wall_c=c.zone_counts()[wall]["faces"],
            blq_f=bl_quads(fine, a_f.layer), quads_c=c.cell_counts().get("quad", 0),
            lost=rep["lost_volume"],
        ))
        fine, a_f = c, a_c
    for i, r in enumerate(rows, 1):
        print(f"level {i}: cells {r['cells_f']} -> {r['cells_c']} ({r['cells_f'] / r['cells_c']:.2f}x), "
              f"triangles {r['tri_f']} -> {r['tri_c']}, layers {r['layers_f']} -> {r['layers_c']} "
              f"(detected {r['detected_f']} -> {r['detected_c']}), "
              f"wall facets {r['wall_f']} -> {r['wall_c']}, BL quads {r['blq_f']} -> quads {r['quads_c']}, "
              f"lost volume {r['lost']:.2e}")
    return res, rows


def assert_bl_figures(rows):
    for r in rows:
        ratio = r["cells_f"] / r["cells_c"]
        assert 1.8 <= ratio <= 4.0, r
        assert r["tri_f"] / max(r["tri_c"], 1) >= 2.0, r
        assert abs(r["layers_c"] - math.ceil(r["layers_f"] / 2)) <= 1, r
        assert abs(r["wall_c"] - r["wall_f"]) <= 0.05 * r["wall_f"], r
        # quads in the boundary layer stay quads: at least 90% of the expected
        # number of BL quads (half the layers remain) are still quads
        expected = r["blq_f"] * math.ceil(r["layers_f"] / 2) / r["layers_f"]
        assert r["quads_c"] >= 0.9 * expected, r


def test_default_airfoil_two_levels(airfoil):
    res, rows = run_levels(airfoil, 2)
    assert_bl_figures(rows)


@pytest.mark.shared
@pytest.mark.parametrize("rel, wall", [
    ("su2_testcases/rae2822__mesh_RAE2822_turb.su2", "AIRFOIL"),
    ("su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2", "airfoil"),
])
def test_real_2d_hybrid(rel, wall):
    mesh = mc.read(shared_mesh(rel))
    res, rows = run_levels(mesh, 2, wall=wall)
    assert_bl_figures(rows)


def test_parent_maps_determinism_and_input_unchanged(airfoil, tmp_path):
    fp = airfoil.fingerprint()
    r1 = mc.coarsen(airfoil, levels=2)
    r2 = mc.coarsen(airfoil, levels=2)
    assert airfoil.fingerprint() == fp
    for a, b in zip(r1.meshes, r2.meshes):
        assert a.fingerprint() == b.fingerprint()
    for f2c, pp in zip(r1.fine_to_coarse, r1.point_parent):
        assert np.array_equal(f2c[pp], np.arange(len(pp)))
    p1, p2 = tmp_path / "a.su2", tmp_path / "b.su2"
    mc.write(r1.meshes[-1], p1)
    mc.write(r2.meshes[-1], p2)
    assert p1.read_bytes() == p2.read_bytes()


def test_lost_volume_within_paper_bound(airfoil):
    res = mc.coarsen(airfoil, levels=1)
    rep = res.reports[0]
    assert 0 <= rep["lost_volume"] <= rep["max_lost_volume"]
    assert rep["boundary_points_removed"] <= rep["max_boundary_points_removable"]


def test_classes_table_paper_bound(airfoil):
    rep = mc.coarsen(airfoil, levels=1).reports[0]
    assert rep["classes"], rep
    for row in rep["classes"]:
        assert set(row) == {"class", "fine", "removed", "coarse", "max_allowed"}
        assert row["coarse"] <= row["max_allowed"], row


def test_bad_options_raise():
    mesh = dm.naca0012(n_cells=2000, layers=6)
    for kw in ({"cf": 0.5}, {"levels": 0}, {"beta": -1.0}, {"smooth": -1}, {"target_ratio": 1.5}):
        with pytest.raises(mc.ParameterError, match=next(iter(kw))):
            mc.coarsen(mesh, **kw)
