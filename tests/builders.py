"""Small analytic test meshes shared by the test modules (not a test module).

* structured lattices: :func:`quad_lattice`, :func:`hex_lattice` (points, the
  node index array and the cells), the four sides of a 2D lattice and a mesh
  with one boundary zone per side (:func:`side_zoned`), the unit hexahedron;
* the multigrid meshes: tensor hexahedra (:func:`hex_grid`), quads and
  triangles side by side (:func:`tri_quad_grid`), a slab of every 3D cell type
  (:func:`hybrid_3d`), an extruded hex / wedge slab (:func:`extruded_hex_wedge`),
  all positively oriented with their boundary in one zone ``wall``;
* the unit :func:`icosphere`.
"""

import numpy as np

from metriccoarsen.model import geometry
from metriccoarsen.model.cells import FACES
from metriccoarsen.model.mesh import HybridMesh, Zone
from metriccoarsen.multigrid.grids import _axis, _grid_index, _with_boundary, grid_points, quad_grid


# ----------------------------------------------------------------- lattices
def quad_lattice(x, y, *, order="ij"):
    """Quads of the tensor grid on the node coordinates x (nx+1,), y (ny+1,).

    Returns points ((nx+1)(ny+1), 2), idx (nx+1, ny+1) (``order="ij"``, y
    fastest) or (ny+1, nx+1) (``order="xy"``, x fastest) point ids, and quads
    (nx ny, 4) counter-clockwise from the corner (i, j) of smallest x and y:
    i-major in ``ij`` order, j-major in ``xy`` order.
    """
    X, Y = np.meshgrid(x, y, indexing=order)
    pts = np.c_[X.ravel(), Y.ravel()]
    idx = np.arange(X.size).reshape(X.shape)
    if order == "ij":
        quads = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    else:
        quads = np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    return pts, idx, quads


def hex_lattice(x, y, z):
    """Hexahedra of the tensor grid on the node coordinates x, y, z (ij order):
    points (N, 3) z fastest, idx (nx+1, ny+1, nz+1) point ids, hexes (nx ny nz, 8)
    in VTK order (bottom face counter-clockwise seen from +z, then the top)."""
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    pts = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    idx = np.arange(len(pts)).reshape(X.shape)
    nx, ny, nz = (n - 1 for n in X.shape)

    def c(a, b, d):
        return idx[a:nx + a, b:ny + b, d:nz + d].ravel()

    hexes = np.c_[c(0, 0, 0), c(1, 0, 0), c(1, 1, 0), c(0, 1, 0), c(0, 0, 1), c(1, 0, 1), c(1, 1, 1), c(0, 1, 1)]
    return pts, idx, hexes


def lattice_sides(idx):
    """The four sides of a 2D ``ij`` lattice as line facets, counter-clockwise
    around the box: {'bottom', 'right', 'top', 'left'} -> (n, 2)."""
    return {
        "bottom": np.c_[idx[:-1, 0], idx[1:, 0]],
        "right": np.c_[idx[-1, :-1], idx[-1, 1:]],
        "top": np.c_[idx[1:, -1], idx[:-1, -1]],
        "left": np.c_[idx[0, 1:], idx[0, :-1]],
    }


def side_zoned(pts, cells, idx):
    """HybridMesh of a 2D ``ij`` lattice's cells with one cell zone 'fluid' (0) and
    its sides as line facets in the boundary zones bottom, right, top, left (1-4)."""
    lines = lattice_sides(idx)
    zl = [Zone("fluid", "cell", 0)] + [Zone(n, "boundary", i + 1) for i, n in enumerate(lines)]
    fac = np.concatenate(list(lines.values()))
    fz = np.concatenate([np.full(len(v), i + 1) for i, v in enumerate(lines.values())])
    cz = tuple(np.zeros(len(c[1]), np.int64) for c in cells)
    return HybridMesh(points=pts, cells=cells, facets=[("line", fac)], cell_zone=cz, facet_zone=(fz,), zones=zl)


def unit_hex_points():
    """(8, 3) corners of the unit cube in VTK hexahedron order (a new array)."""
    return np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)


# ----------------------------------------------------------------- multigrid meshes
def orient(points, cell_type, conn):
    """Fix orientation by swapping nodes where the signed measure is negative."""
    conn = np.array(conn, dtype=np.int64, copy=True)
    neg = geometry.signed_measure(points, cell_type, conn) < 0
    if neg.any():
        swap = {"triangle": [0, 2, 1], "quad": [0, 3, 2, 1], "tetra": [0, 2, 1, 3],
                "pyramid": [0, 3, 2, 1, 4], "wedge": [0, 2, 1, 3, 5, 4],
                "hexahedron": [0, 3, 2, 1, 4, 7, 6, 5]}[cell_type]
        conn[neg] = conn[neg][:, swap]
    return conn


def hex_conn(shape):
    I = _grid_index(shape)
    s = (slice(None, -1), slice(1, None))
    a, b = s
    corners = [(a, a, a), (b, a, a), (b, b, a), (a, b, a), (a, a, b), (b, a, b), (b, b, b), (a, b, b)]
    return np.stack([I[cx, cy, cz].ravel("F") for cx, cy, cz in corners], axis=1)


def hex_grid(nx, ny, nz, *, lengths=(1.0, 1.0, 1.0), stretch=(1.0, 1.0, 1.0)) -> HybridMesh:
    """nx x ny x nz hexahedra on a box."""
    pts = grid_points((nx, ny, nz), lengths, stretch)
    return _with_boundary(pts, [("hexahedron", hex_conn((nx, ny, nz)))])


def tri_quad_grid(n, *, lengths=(1.0, 1.0)) -> HybridMesh:
    """n x n grid: quads where the cell centre has x < L/2, two triangles elsewhere."""
    pts = grid_points((n, n), lengths)
    q = quad_grid(n, n, lengths=lengths).cells[0].data
    xc = pts[q].mean(axis=1)[:, 0]
    left = xc < 0.5 * lengths[0]
    t = q[~left]
    tris = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 2, 3]]])
    return _with_boundary(pts, [("triangle", orient(pts, "triangle", tris)), ("quad", q[left])])


def hybrid_3d(n, *, lengths=(1.0, 1.0, 1.0)) -> HybridMesh:
    """n^3 box split in three slabs along x: hexahedra (x < L/3), wedges (two per
    hexahedron, split along the xy diagonal), and for x > 2L/3 six pyramids per
    hexahedron around its centre, each pyramid split into two tetrahedra
    (consistent diagonal through the face's smallest node) unless its base is
    shared with the wedge slab. All interfaces conform. ``n`` must be a multiple of 3."""
    if n % 3:
        raise ValueError(f"hybrid_3d: n must be a multiple of 3, got {n}")
    shape = (n, n, n)
    pts = grid_points(shape, lengths)
    h = hex_conn(shape)
    xc = pts[h].mean(axis=1)[:, 0] / lengths[0]
    A, B, Cm = xc < 1 / 3, (xc >= 1 / 3) & (xc < 2 / 3), xc >= 2 / 3
    hexes = h[A]
    hb = h[B]
    wedges = np.concatenate([hb[:, [0, 1, 2, 4, 5, 6]], hb[:, [0, 2, 3, 4, 6, 7]]])
    hc = h[Cm]
    centres = pts[hc].mean(axis=1)
    cid = len(pts) + np.arange(len(hc))
    pts = np.concatenate([pts, centres])
    pyr, tets = [], []
    xface_min = 2 / 3 * lengths[0]
    for f in FACES["hexahedron"]:
        base = hc[:, list(f)]
        on_b = np.isclose(pts[base][:, :, 0], xface_min).all(axis=1)  # base on the wedge interface
        full = np.concatenate([base, cid[:, None]], axis=1)
        pyr.append(full[on_b])
        rest = full[~on_b]
        # diagonal through the smallest node of the face
        rot = np.argmin(rest[:, :4], axis=1)
        idx = (rot[:, None] + np.arange(4)) % 4
        b4 = np.take_along_axis(rest[:, :4], idx, axis=1)
        ap = rest[:, 4:]
        tets.append(np.concatenate([b4[:, [0, 1, 2]], ap], axis=1))
        tets.append(np.concatenate([b4[:, [0, 2, 3]], ap], axis=1))
    pyr = np.concatenate(pyr)
    tets = np.concatenate(tets)
    blocks = [("tetra", orient(pts, "tetra", tets)), ("pyramid", orient(pts, "pyramid", pyr)),
              ("wedge", orient(pts, "wedge", wedges)), ("hexahedron", hexes)]
    return _with_boundary(pts, blocks)


def extruded_hex_wedge(n, layers, *, height=1.0, stretch=1.0) -> HybridMesh:
    """A 3D hex + wedge slab: an n x n base grid, quads for x < 1/2 and two
    triangles for x >= 1/2, extruded in ``layers`` layers over ``height`` (z
    spacing graded by ``stretch``): hexahedra over the quads, wedges over the
    triangles."""
    base = tri_quad_grid(n)
    p2 = base.points
    z = _axis(layers, height, stretch)
    npt = len(p2)
    pts = np.concatenate([np.column_stack([p2, np.full(npt, zi)]) for zi in z])
    blocks = []
    for b in base.cells:
        c = b.data
        lay = np.arange(layers)[:, None, None] * npt
        bot = (c[None] + lay).reshape(-1, c.shape[1])
        top = bot + npt
        conn = np.concatenate([bot, top], axis=1)
        t = "hexahedron" if b.type == "quad" else "wedge"
        blocks.append((t, orient(pts, t, conn)))
    return _with_boundary(pts, blocks)


# ----------------------------------------------------------------- surfaces
def icosphere(level=4):
    """Unit icosphere: 20 * 4**level triangles; returns (P (N, 3), F (T, 3))."""
    t = (1 + 5**0.5) / 2
    P = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    for _ in range(level):
        e = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        key = e[:, 0] * 10**7 + e[:, 1]
        u, inv = np.unique(key, return_inverse=True)
        mid = 0.5 * (P[u // 10**7] + P[u % 10**7])
        m = inv.reshape(-1, 3) + len(P)
        P = np.concatenate([P, mid])
        a, b, c = F.T
        ab, bc, ca = m.T
        F = np.concatenate([np.stack(x, 1) for x in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return P / np.linalg.norm(P, axis=1, keepdims=True), F


# ----------------------------------------------------------------- defects
def fold_cells(mesh, n_points, seed=0):
    """``mesh`` with ``n_points`` interior points, one in each of as many
    random cells of its largest block, pushed through their cell (reflected
    through its centroid, 1.2 times as far): the cells around them fold.
    Returns (folded mesh, moved point ids (n_points,))."""
    from metriccoarsen.model import topology

    rng = np.random.default_rng(seed)
    inner = ~topology.boundary_points(mesh)
    b = max(mesh.cells, key=len)
    rows = b.data[inner[b.data].any(axis=1)]
    rows = rows[rng.choice(len(rows), n_points, replace=False)]
    first = np.argmax(inner[rows], axis=1)  # one interior point per cell
    p = rows[np.arange(len(rows)), first]
    p, i = np.unique(p, return_index=True)
    cen = mesh.points[rows[i]].mean(axis=1)
    pts = mesh.points.copy()
    pts[p] = cen + 1.2 * (cen - mesh.points[p])
    return mesh.replace(points=pts), p
