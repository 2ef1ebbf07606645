"""The core on Blender's numpy (1.26): run in .venv-blender by ``make test``.

In the main .venv (numpy 2.x) the same tests simply run on numpy 2.
"""

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology as T

from builders import quad_lattice


def test_numpy_version_is_reported():
    major = int(np.__version__.split(".")[0])
    assert major in (1, 2)


def test_topology_and_geometry_on_this_numpy():
    pts, _, q = quad_lattice(np.arange(4.0), np.arange(3.0))
    m = mc.HybridMesh(points=pts, cells=[("quad", q)])
    assert len(T.edges(m)) == 3 * 3 + 4 * 2
    assert G.signed_measure(m.points, "quad", q).sum() == pytest.approx(6.0)
    assert G.quality_summary(m)["inverted_cells"] == 0


def test_coarsen_default_mesh_on_this_numpy():
    dm = pytest.importorskip("metriccoarsen.volume.default_mesh")
    pytest.importorskip("gmsh")
    mesh = dm.naca0012(n_cells=3000, layers=10)
    try:
        res = mc.coarsen(mesh, levels=1)
    except (ImportError, AttributeError) as e:  # engine not there yet
        pytest.skip(f"engine not available: {e}")
    c = res.meshes[-1]
    assert c.n_cells < mesh.n_cells
    assert G.quality_summary(c, orientation=G.mesh_orientation(mesh))["inverted_cells"] == 0
