"""geometry.scaled_jacobian against VTK's vtkMeshQuality (Verdict), a peer
measured in the same test on the same perturbed cells.

Triangles, quads, tetrahedra and hexahedra agree to rounding. Two types are
defined differently by Verdict, pinned here as found:

* wedges: Verdict divides by the equilateral corner's value, so its figure is
  ours x 2 / sqrt(3) (ours gives 1 to the right-angled corner of the
  box-shaped wedge, as for hexahedra); Verdict also reads the wedge's nodes in
  the order opposite to the VTK cell order meshio and we use;
* pyramids: Verdict measures the four apex tetrahedra of the base, we the
  base and apex corners; only the sign (valid or inverted) agrees.
"""

import numpy as np
import pytest

from helpers import vtk_scaled_jacobian as _vtk_scaled_jacobian
from metriccoarsen.model import geometry

pytest.importorskip("vtk")

REFERENCE = {
    "triangle": [(0, 0, 0), (1, 0, 0), (0.5, 0.8, 0)],
    "quad": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)],
    "tetra": [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
    "hexahedron": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    # VTK wedge: base 0, 1, 2 clockwise seen from the top 3, 4, 5
    "wedge": [(0, 0, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1), (0, 1, 1), (1, 0, 1)],
    "pyramid": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 0.8)],
}


def _cells(cell_type, n=300, amp=0.2, seed=3):
    """n copies of the reference cell, nodes moved by up to ``amp``; planar
    cells stay in z = 0. Returns points (n k, 3), conn (n, k)."""
    rng = np.random.default_rng(seed)
    ref = np.asarray(REFERENCE[cell_type], float)
    k = len(ref)
    pts = ref[None] + rng.uniform(-amp, amp, (n, k, 3))
    if cell_type in ("triangle", "quad"):
        pts[..., 2] = 0.0
    return pts.reshape(-1, 3), np.arange(n * k).reshape(n, k)


@pytest.mark.parametrize("cell_type", ["triangle", "quad", "tetra", "hexahedron"])
def test_scaled_jacobian_equals_verdict(cell_type):
    pts, conn = _cells(cell_type)
    ours = geometry.scaled_jacobian(pts, cell_type, conn)
    assert (ours > 0).all()  # the perturbation keeps every cell valid
    np.testing.assert_allclose(ours, _vtk_scaled_jacobian(pts, cell_type, conn), rtol=0, atol=1e-12)


def test_wedge_differs_from_verdict_by_its_normalisation():
    pts, conn = _cells("wedge")
    ours = geometry.scaled_jacobian(pts, "wedge", conn)
    assert (ours > 0).all()
    np.testing.assert_allclose(_vtk_scaled_jacobian(pts, "wedge", conn), ours * 2 / np.sqrt(3), rtol=1e-12)


def test_pyramid_agrees_with_verdict_on_validity():
    pts, conn = _cells("pyramid", amp=0.45)
    ours = geometry.scaled_jacobian(pts, "pyramid", conn)
    theirs = _vtk_scaled_jacobian(pts, "pyramid", conn)
    decided = np.abs(ours) > 1e-9
    assert (ours < 0).any() and (ours > 0).any()  # the sample holds both kinds
    assert np.array_equal(ours[decided] > 0, theirs[decided] > 0)
