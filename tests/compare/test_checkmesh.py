"""OpenFOAM's checkMesh as the judge of coarse levels (compare.checkmesh).

The parser is pinned on a log in checkMesh's own wording; the pipeline (Gmsh
2.2 -> gmshToFoam -> checkMesh, 2D meshes extruded one cell thick) on a grid
whose figures are known in closed form; then levels of the default airfoil
and of real shared meshes must keep checkMesh's verdict.
"""

import math

import numpy as np
import pytest

import metriccoarsen as mc
from builders import orient, quad_lattice
from conftest import shared_mesh
from helpers import coarsen_quietly, vtk_min_scaled_jacobian
from metriccoarsen.compare import checkmesh
from metriccoarsen.volume.default_mesh import naca0012
from metriccoarsen.multigrid.grids import _with_boundary

needs_openfoam = pytest.mark.skipif(not checkmesh.available(),
                                    reason="checkMesh / gmshToFoam absent (apt-get install -y openfoam)")

LOG = """Mesh stats
    points:           40
    faces:            73
    internal faces:   23
    cells:            18
Checking geometry...
    Max aspect ratio = 1234.5 OK.
    Min volume = -2.5e-07. Max volume = 0.05.  Total volume = 0.59999.  Cell volumes OK.
 ***Zero or negative cell volume detected.  Minimum negative volume: -2.5e-07, Number of negative volume cells: 3
    Mesh non-orthogonality Max: 88.25 average: 12.5
   *Number of severely non-orthogonal (> 70 degrees) faces: 17.
 ***Error in face pyramids: 6 faces are incorrectly oriented.
  ***Max skewness = 4.75e+01, 2 highly skew faces detected which may impair the quality of the results
  *High aspect ratio cells found, Max aspect ratio: 1234.5, number of cells 9
Failed 3 mesh checks.
"""


def test_parse_reads_every_figure_of_a_failing_log():
    r = checkmesh.parse_check_mesh(LOG)
    assert r == {"cells": 18, "failed": 3, "negative": 3, "wrong_oriented": 6, "nonortho_max": 88.25,
                 "nonortho_mean": 12.5, "severe": 17, "skew_max": 47.5, "total_volume": 0.59999,
                 "high_aspect": 9}


def test_parse_mesh_ok_and_unreadable_log():
    assert checkmesh.parse_check_mesh("    cells:            5\nMesh OK.\n")["failed"] == 0
    assert checkmesh.parse_check_mesh("FOAM FATAL ERROR")["failed"] == -1


def _half_triangulated_4x3():
    """4 x 3 unit squares: quads left of x = 2, each square right of it cut
    into two triangles by its (0, 2) diagonal; 6 quads + 12 triangles."""
    pts, _, q = quad_lattice(np.arange(5.0), np.arange(4.0))
    xc = pts[q].mean(axis=1)[:, 0]
    t = q[xc > 2]
    tris = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 2, 3]]])
    return _with_boundary(pts, [("triangle", orient(pts, "triangle", tris)), ("quad", q[xc < 2])])


def test_extrude_2d_counts_and_zones():
    m = _half_triangulated_4x3()
    e = checkmesh.extrude_2d(m)
    assert e.dim == 3 and len(e.points) == 2 * len(m.points)
    assert {b.type: len(b.data) for b in e.cells} == {"wedge": 12, "hexahedron": 6}
    assert "frontAndBack" in [z.name for z in e.zones]
    dz = 0.01 * math.hypot(4.0, 3.0)
    assert np.allclose(np.unique(e.points[:, 2]), [0.0, dz])


@needs_openfoam
def test_check_mesh_figures_in_closed_form():
    # two triangles of neighbouring squares: centroids (2/3, 1/3) and (4/3, 2/3)
    # across the face x = 1, normal (1, 0): non-orthogonality atan(1/2)
    r = checkmesh.check_mesh(_half_triangulated_4x3())
    dz = 0.01 * math.hypot(4.0, 3.0)
    assert r["cells"] == 18 and r["failed"] == 0 and r["negative"] == 0
    assert r["total_volume"] == pytest.approx(12 * dz, rel=1e-6)
    assert r["nonortho_max"] == pytest.approx(math.degrees(math.atan(0.5)), abs=1e-3)
    assert r["severe"] == 0


def _levels(path, levels=2):
    fine, res = coarsen_quietly(path, levels=levels, reorient=True)
    return [fine] + list(res.meshes)


@needs_openfoam
def test_default_airfoil_levels_stay_valid_and_no_worse(tmp_path):
    fine = naca0012()
    res = mc.coarsen(fine, levels=2)
    figs = [checkmesh.check_mesh(m, tmp_path) for m in [fine] + list(res.meshes)]
    assert [f["negative"] for f in figs] == [0, 0, 0]
    assert [f["wrong_oriented"] for f in figs] == [0, 0, 0]
    assert all(f["severe"] <= figs[0]["severe"] for f in figs[1:]), [f["severe"] for f in figs]


@needs_openfoam
@pytest.mark.parametrize("rel", ["su2_testcases/MixElemsKnowles__mesh.su2", "su2_testcases/sphere__slice_2syms.su2",
                                 "su2_testcases/brick_hex__mesh_brick_hex_ffd.su2",
                                 "openfoam13/mesh-test-2.4.1-small.msh"])
def test_shared_3d_levels_pass_every_check(rel, tmp_path):
    meshes = _levels(shared_mesh(rel))
    figs = [checkmesh.check_mesh(m, tmp_path) for m in meshes]
    assert [f.get("failed") for f in figs] == [0] * len(meshes), figs
    assert all(f["negative"] == 0 and f["wrong_oriented"] == 0 for f in figs)
    if "brick_hex" in rel:
        # a tensor block coarsens into a tensor block: hexahedra only, orthogonal
        assert all({b.type for b in m.cells} == {"hexahedron"} for m in meshes)
        assert [f["nonortho_max"] for f in figs] == [0.0] * len(meshes)


def _accepted(fine, level):
    """The CFD-levels issue's acceptance of one level against its fine mesh
    (checkMesh figures and the VTK scaled Jacobian): the list of what fails."""
    bad = []
    # checks failed other than the aspect-ratio one (thin layers by design)
    f0 = fine["failed"] - (fine["high_aspect"] > 0)
    f1 = level["failed"] - (level["high_aspect"] > 0)
    if f1 > f0:
        bad.append(f"failed checks {f0} -> {f1}")
    if level["severe"] > fine["severe"]:
        bad.append(f"severe faces {fine['severe']} -> {level['severe']}")
    if level["nonortho_max"] > max(fine["nonortho_max"] + 10, 65):
        bad.append(f"non-orthogonality {fine['nonortho_max']} -> {level['nonortho_max']}")
    if level["skew_max"] > max(2 * fine["skew_max"], 4):
        bad.append(f"skewness {fine['skew_max']} -> {level['skew_max']}")
    if level["sj"] < min(0.1, 0.5 * fine["sj"]):
        bad.append(f"scaled Jacobian {fine['sj']:.3g} -> {level['sj']:.3g}")
    return bad


def _short(reason):
    return pytest.mark.xfail(strict=True, reason=reason)


LEVEL_CASES = [
    pytest.param("su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2",
                 marks=_short("scaled Jacobian 0.429 -> 0.0725 on level 2 (bound 0.1; the collapse floor is 0.05)")),
    pytest.param("su2_testcases/rae2822__mesh_RAE2822_turb.su2",
                 marks=_short("chord rings through the blunt trailing edge: 32 / 20 faces > 70 deg (fine 0)")),
    pytest.param("su2_testcases/naca0012__n0012_113-33.su2",
                 marks=_short("pure-quad C-grid turned partly into triangles: 654 / 313 faces > 70 deg (fine 166)")),
    pytest.param("su2_testcases/incomp_rans__mesh_NACA0012_turb_449x129.su2",
                 marks=_short("pure-quad C-grid turned partly into triangles: 2475 / 888 faces > 70 deg (fine 170)")),
    pytest.param("su2_testcases/cavity__mesh_cavity_stretch.su2",
                 marks=_short("pure-quad cavity gets triangles: non-orthogonality 0 -> 45 / 68 deg")),
    pytest.param("su2_testcases/MixElemsKnowles__mesh.su2",
                 marks=_short("non-orthogonality 26.6 -> 64.7 / 67.1 deg (bound 65)")),
    "su2_testcases/sphere__slice_2syms.su2",
    "su2_testcases/brick_hex__mesh_brick_hex_ffd.su2",
    pytest.param("su2_testcases/brick_tets__mesh_brick_tets_ffd.su2",
                 marks=_short("non-orthogonality 54.7 -> 70.0 / 70.7 deg (bound 65), 1 face > 70 deg on level 2")),
    "openfoam13/mesh-test-2.4.1-small.msh",
    "foamextend4/rotateSphere.msh",
]


@needs_openfoam
@pytest.mark.parametrize("rel", LEVEL_CASES)
def test_levels_pass_the_finite_volume_acceptance(rel, tmp_path):
    pytest.importorskip("vtk")
    meshes = _levels(shared_mesh(rel))
    figs = []
    for m in meshes:
        f = checkmesh.check_mesh(m, tmp_path)
        f["sj"] = vtk_min_scaled_jacobian(m)
        figs.append(f)
    bad = {lv: _accepted(figs[0], figs[lv]) for lv in (1, 2)}
    assert bad == {1: [], 2: []}
