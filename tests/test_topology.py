import numpy as np

from metriccoarsen.model import topology as T
from metriccoarsen.model.mesh import HybridMesh


def grid_quads(nx, ny):
    x, y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel()]
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    q = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    return pts, q


def test_grid_edges_faces_boundary():
    pts, q = grid_quads(3, 2)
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
