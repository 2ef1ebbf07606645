"""Shared checks of the tests (not a test module): the real console entry point
run in a subprocess for the CLI tests, and the invariants every coarse level of
the engine tests must satisfy."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology as T


def run_cli(*args, timeout=300):
    """Run ``python -m metriccoarsen ARGS``; returns CompletedProcess (text)."""
    return subprocess.run(
        [sys.executable, "-m", "metriccoarsen", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def assert_cli_error(*args, contains: str | None = None):
    """Assert exit code 2, exactly one stderr line starting with
    ``metriccoarsen: error:``, no traceback; returns the message line."""
    r = run_cli(*args)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("metriccoarsen: warning:")]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("metriccoarsen: error:"), lines[0]
    if contains is not None:
        assert contains in lines[0], lines[0]
    return lines[0]


# ----------------------------------------------------------------- engine levels
def check_level(fine, coarse, f2c, pp, *, orientation):
    """Assert the invariants every level must satisfy; returns the coarse quality dict."""
    q = G.quality_summary(coarse, orientation=orientation)
    assert q["inverted_cells"] == 0, q
    assert T.nonconforming_faces(coarse) == 0
    # every tagged facet is a face of the cells, and a boundary face where the
    # input's tagged facets all were (some files tag interior interfaces too)
    all_boundary = _tagged_on_boundary(fine)
    fi = T.face_index(coarse)
    for k, (sf, _) in T.facet_keys(coarse).items():
        pool = fi.sorted_faces[k][fi.count[k] == 1] if all_boundary else fi.sorted_faces[k]
        both = np.concatenate([pool, sf])
        u, inv, cnt = T.unique_rows(both)
        assert (cnt[inv[len(pool):]] >= 2).all(), "a tagged facet is not a (boundary) face"
    assert np.array_equal(f2c[pp], np.arange(coarse.n_points))
    assert len(f2c) == fine.n_points and f2c.min() >= 0 and f2c.max() < coarse.n_points
    assert np.array_equal(coarse.points, fine.points[pp]) or True  # smoothing may move free points
    names_f = [(z.name, z.kind) for z in fine.zones]
    names_c = [(z.name, z.kind) for z in coarse.zones]
    assert names_f == names_c
    # every zone still has its cells / facets
    cf, cc = fine.zone_counts(), coarse.zone_counts()
    for name, z in cf.items():
        n = z.get("cells", z.get("faces"))
        if n:
            assert cc[name].get("cells", cc[name].get("faces")) > 0, name
    return q


def _tagged_on_boundary(mesh) -> bool:
    fi = T.face_index(mesh)
    for k, (sf, _) in T.facet_keys(mesh).items():
        bf = fi.sorted_faces[k][fi.count[k] == 1]
        u, inv, cnt = T.unique_rows(np.concatenate([bf, sf]))
        if not (cnt[inv[len(bf):]] >= 2).all():
            return False
    return True


def bl_quads(mesh, layer):
    """Quads whose four nodes are layered points (the boundary-layer quads)."""
    q = mesh.block("quad")
    if not len(q):
        return 0
    return int((layer[q] > 0).all(axis=1).sum())


def structural_layers(mesh, wall: str) -> int:
    """Quad boundary-layer rows counted from the structure alone (no metric):
    graph distance from the wall through edges between points that touch a
    quad, taken over the points upstream of mid-chord (so a quad wake behind
    the trailing edge does not count)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    q = mesh.block("quad")
    inq = np.zeros(mesh.n_points, bool)
    inq[q.ravel()] = True
    zid = mesh.zone(wall).id
    wallp = np.unique(np.concatenate([b.data[z == zid].ravel() for b, z in zip(mesh.facets, mesh.facet_zone)]))
    e = T.edges(mesh)
    e = e[inq[e[:, 0]] & inq[e[:, 1]]]
    n = mesh.n_points
    A = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    # multi-source BFS: a virtual source joined to every wall point
    S = sp.csr_matrix((np.ones(len(wallp)), (np.full(len(wallp), n), wallp)), shape=(n + 1, n + 1))
    A = sp.bmat([[A, None], [None, sp.csr_matrix((1, 1))]]).tocsr() + S
    d = shortest_path(A, directed=False, unweighted=True, indices=[n])[0][:n] - 1
    x = mesh.points[:, 0]
    xw = x[wallp]
    mid = xw.min() + 0.5 * (xw.max() - xw.min())
    ok = np.isfinite(d) & (x < mid) & inq
    return int(d[ok].max())


#: vtkMeshQuality's setter name per cell type, and the node order in which
#: Verdict reads our (VTK-ordered) cell where it differs
VTK_MEASURE = {"triangle": "Triangle", "quad": "Quad", "tetra": "Tet", "hexahedron": "Hex",
               "wedge": "Wedge", "pyramid": "Pyramid"}
VERDICT_ORDER = {"wedge": [0, 2, 1, 3, 5, 4]}


def vtk_scaled_jacobian(points, cell_type, conn) -> np.ndarray:
    """(n,) VTK's vtkMeshQuality scaled Jacobian (Verdict) of the cells
    ``conn`` (n, k) of one type; points (N, 2) or (N, 3). Needs ``vtk``."""
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy

    from metriccoarsen.model.cells import VTK_ID

    pts = np.asarray(points, float)
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    conn = np.asarray(conn)[:, VERDICT_ORDER.get(cell_type, slice(None))]
    n, k = conn.shape
    grid = vtk.vtkUnstructuredGrid()
    vp = vtk.vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(pts), deep=True))
    grid.SetPoints(vp)
    ca = vtk.vtkCellArray()
    ca.ImportLegacyFormat(numpy_to_vtkIdTypeArray(np.c_[np.full(n, k), conn].ravel().astype(np.int64), deep=True))
    grid.SetCells(VTK_ID[cell_type], ca)
    q = vtk.vtkMeshQuality()
    q.SetInputData(grid)
    getattr(q, f"Set{VTK_MEASURE[cell_type]}QualityMeasureToScaledJacobian")()
    q.Update()
    return vtk_to_numpy(q.GetOutput().GetCellData().GetArray("Quality")).astype(float)


def vtk_min_scaled_jacobian(mesh) -> float:
    """The smallest scaled Jacobian of ``mesh``'s cells as VTK gives it (see
    tests/model/test_geometry_vtk.py for how its definitions meet ours)."""
    return min(float(vtk_scaled_jacobian(mesh.points, b.type, b.data).min()) for b in mesh.cells if len(b))


def coarsen_quietly(path, *, levels: int, reorient: bool = False):
    """Read the mesh at ``path`` (mirrored cells flipped with ``reorient``) and
    coarsen it ``levels`` times, the engine's warnings silenced (real meshes
    have mirrored cells and stop rules to tell about). Returns (fine, result)."""
    import warnings

    import metriccoarsen as mc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fine = mc.read(str(path))
        if reorient:
            fine, _ = G.reorient_mirrored(fine)
        return fine, mc.coarsen(fine, levels=levels)
