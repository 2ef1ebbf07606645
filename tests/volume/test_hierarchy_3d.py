"""The coarsening engine on 3D hybrid meshes: the figures of the engine issue."""

from __future__ import annotations

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model import geometry as G

from conftest import shared_mesh
from helpers import check_level

dm = pytest.importorskip("metriccoarsen.volume.default_mesh")


def run_levels(mesh, levels=1, min_drop=1.5):
    fine, flipped = G.reorient_mirrored(mesh)  # the engine re-orients mirrored input cells too
    orient = G.mesh_orientation(fine)
    res = mc.coarsen(mesh, levels=levels)
    for c, f2c, pp in zip(res.meshes, res.fine_to_coarse, res.point_parent):
        check_level(fine, c, f2c, pp, orientation=orient)
        print(f"cells {fine.n_cells} {fine.cell_counts()} -> {c.n_cells} {c.cell_counts()} "
              f"({fine.n_cells / c.n_cells:.2f}x)")
        assert fine.n_cells / c.n_cells >= min_drop
        fine = c
    return res


@pytest.mark.shared
@pytest.mark.parametrize("rel", [
    "su2_testcases/sphere__slice_2syms.su2",
    "su2_testcases/MixElemsKnowles__mesh.su2",
    "su2_testcases/brick_tets__mesh_brick_tets_ffd.su2",
    "openfoam13/mesh-test-2.4.1-small.msh",
])
def test_real_3d_meshes_one_level(rel):
    run_levels(mc.read(shared_mesh(rel)))


def test_extruded_default_mesh_two_levels():
    run_levels(dm.naca0012_3d(n_cells=4000, layers=10, nz=8), levels=2)


def test_extruded_least_stretching_along_z_removes_whole_z_layers():
    # z spacing smaller than every in-plane size outside the wall layer (the paper's Tables 9 and 13)
    mesh = dm.naca0012_3d(n_cells=3000, layers=6, first_height=2e-3, nz=8, length=0.08)
    zs = np.unique(np.round(mesh.points[:, 2], 9))
    res = mc.coarsen(mesh, levels=1)
    c = res.meshes[0]
    zc = np.unique(np.round(c.points[:, 2], 9))
    print(f"z planes {len(zs)} -> {len(zc)}; cells {mesh.cell_counts()} -> {c.cell_counts()}")
    # every coarse point lies on one of the input z planes, and every other plane went
    assert np.isin(zc, zs).all()
    assert len(zc) <= (len(zs) + 1) // 2 + 1
    assert set(c.cell_counts()) <= {"hexahedron", "wedge"}  # whole layers: cells keep their type
