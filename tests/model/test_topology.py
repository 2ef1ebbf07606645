"""Topology tables: edges, boundary faces and points, point-cell incidence and
conformity on small grids; the fast face index (2D: from the edge index; 3D:
keys only, oriented rows read back for the first occurrences) equals the
reference build that writes every oriented row and groups the sorted rows
with np.unique."""

import numpy as np
import pytest

from metriccoarsen.model import cells as C
from metriccoarsen.model import topology as T
from metriccoarsen.volume.default_mesh import structured_hybrid
from metriccoarsen.model.mesh import CellBlock, HybridMesh

from builders import quad_lattice


def test_grid_edges_faces_boundary():
    pts, _, q = quad_lattice(np.arange(4.0), np.arange(3.0))
    m = HybridMesh(points=pts, cells=[("quad", q)])
    e = T.edges(m)
    assert len(e) == 3 * 3 + 4 * 2  # horizontal + vertical edges
    assert (e[:, 0] < e[:, 1]).all()
    bf = T.boundary_faces(m)[2]
    assert len(bf) == 2 * (3 + 2)
    assert T.boundary_points(m).sum() == 2 * (3 + 2)
    assert T.nonconforming_faces(m) == 0
    pc = T.point_cells(m)
    assert pc.shape == (12, 6) and pc.sum() == 24
    ce = T.edge_index(m).cell_edges[0]
    assert ce.shape == (6, 4) and len(np.unique(ce)) == len(e)


def test_nonconforming_detected():
    pts = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [-1, 0.5]], float)
    tri = np.array([[0, 1, 2], [1, 3, 2], [0, 2, 4], [0, 1, 3]])  # edge 0-1 in three... (0,1) in cells 0 and 3
    m = HybridMesh(points=pts, cells=[("triangle", tri)])
    # edge (1,3) in cells 1 and 3, edge (0,1) in 0 and 3 -> no face in three cells; add one more
    tri2 = np.vstack([tri, [[0, 1, 4]]])
    m2 = HybridMesh(points=pts, cells=[("triangle", tri2)])
    assert T.nonconforming_faces(m) == 0
    assert T.nonconforming_faces(m2) == 1


def test_unique_rows_lexsort_path():
    a = np.array([[5, 1, 2, 3], [0, 1, 2, 3], [5, 1, 2, 3]])
    u, inv, cnt = T.unique_rows(a)
    assert u.tolist() == [[0, 1, 2, 3], [5, 1, 2, 3]]
    assert inv.tolist() == [1, 0, 1] and cnt.tolist() == [1, 2]


# ----------------------------------------------------------------- face index
def _ref_face_index(mesh):
    """Rows block by block, face by face (face-major, then cells); unique sorted rows."""
    off = T.cell_offsets(mesh)
    rows: dict[int, list] = {}
    owners: dict[int, list] = {}
    for bi, b in enumerate(mesh.cells):
        for f in C.FACES[b.type]:
            rows.setdefault(len(f), []).append(b.data[:, list(f)])
            owners.setdefault(len(f), []).append(off[bi] + np.arange(len(b)))
    out = {}
    for k in rows:
        a = np.concatenate(rows[k])
        own = np.concatenate(owners[k])
        s = np.sort(a, axis=1)
        u, first, cnt = np.unique(s, axis=0, return_index=True, return_counts=True)
        out[k] = (a[first], u, cnt, own[first])
    return out


def _check(mesh):
    fi = T.face_index(mesh)
    ref = _ref_face_index(mesh)
    assert list(fi.faces) == list(ref)
    for k, (faces, sfaces, cnt, own) in ref.items():
        assert np.array_equal(fi.faces[k], faces)
        assert np.array_equal(fi.sorted_faces[k], sfaces)
        assert np.array_equal(fi.count[k], cnt)
        assert np.array_equal(fi.owner[k], own)
    bf = T.boundary_faces(mesh)
    for k in ref:
        assert np.array_equal(bf[k], ref[k][0][ref[k][2] == 1])
    bp = np.zeros(mesh.n_points, bool)
    for f in bf.values():
        bp[f.ravel()] = True
    assert np.array_equal(T.boundary_points(mesh), bp)


@pytest.mark.parametrize("dim", [2, 3])
def test_face_index_matches_reference(dim):
    _check(structured_hybrid(4000, dim=dim))


def test_face_index_2d_shared_edges_face_major():
    # two blocks whose shared edges are met first through a later local face
    # of a lower cell: the face-major order decides the orientation and owner
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 0], [2, 1], [0.5, 2.0]], float)
    quads = np.array([[0, 1, 2, 3], [1, 4, 5, 2]])
    tris = np.array([[3, 2, 6], [2, 5, 6]])
    m = HybridMesh(pts, [CellBlock("triangle", tris), CellBlock("quad", quads)])
    _check(m)
    m2 = HybridMesh(pts, [CellBlock("quad", quads), CellBlock("triangle", tris)])
    _check(m2)


def test_boundary_faces_cached_copy():
    m = structured_hybrid(2000, dim=2)
    a = T.boundary_faces(m)
    a.pop(2)
    assert 2 in T.boundary_faces(m)
