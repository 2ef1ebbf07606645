"""Small structured and hybrid meshes for multigrid tests and benchmarks.

All builders return a :class:`~metriccoarsen.model.mesh.HybridMesh` whose cells are
positively oriented (VTK conventions of :mod:`metriccoarsen.model.cells`) and whose
boundary facets are tagged in one zone ``wall``.
"""

from __future__ import annotations

import numpy as np

from ..model import geometry
from ..model import topology
from ..model.mesh import HybridMesh, Zone


def _axis(n, length, stretch):
    """(n+1,) node coordinates on [0, length]; stretch > 1 grades towards 0
    geometrically (ratio per cell = stretch)."""
    if stretch == 1.0:
        return np.linspace(0.0, length, n + 1)
    w = stretch ** np.arange(n)
    return np.concatenate([[0.0], np.cumsum(w)]) / w.sum() * length


def _with_boundary(points, blocks):
    """Mesh with every boundary face tagged in zone 'wall' (id 1), cells in 'fluid' (0)."""
    m = HybridMesh(points=points, cells=blocks)
    bf = topology.boundary_faces(m)
    ftype = {2: "line", 3: "triangle", 4: "quad"}
    facets = [(ftype[k], f) for k, f in sorted(bf.items()) if len(f)]
    zones = (Zone("fluid", "cell", 0), Zone("wall", "boundary", 1))
    return HybridMesh(
        points=points,
        cells=m.cells,
        facets=facets,
        cell_zone=tuple(np.zeros(len(b), np.int64) for b in m.cells),
        facet_zone=tuple(np.ones(len(f), np.int64) for _, f in facets),
        zones=zones,
    )


def _orient(points, cell_type, conn):
    """Fix orientation by swapping nodes where the signed measure is negative."""
    conn = np.array(conn, dtype=np.int64, copy=True)
    neg = geometry.signed_measure(points, cell_type, conn) < 0
    if neg.any():
        swap = {"triangle": [0, 2, 1], "quad": [0, 3, 2, 1], "tetra": [0, 2, 1, 3],
                "pyramid": [0, 3, 2, 1, 4], "wedge": [0, 2, 1, 3, 5, 4],
                "hexahedron": [0, 3, 2, 1, 4, 7, 6, 5]}[cell_type]
        conn[neg] = conn[neg][:, swap]
    return conn


def grid_points(shape, lengths=None, stretch=None):
    """(prod(n_i + 1), d) points of a tensor grid with ``shape`` cells, x fastest."""
    d = len(shape)
    lengths = lengths or (1.0,) * d
    stretch = stretch or (1.0,) * d
    axes = [_axis(n, L, s) for n, L, s in zip(shape, lengths, stretch)]
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([a.ravel(order="F") for a in g], axis=1)


def _grid_index(shape):
    dims = [n + 1 for n in shape]
    return np.arange(int(np.prod(dims))).reshape(dims, order="F")


def quad_grid(nx, ny, *, lengths=(1.0, 1.0), stretch=(1.0, 1.0)) -> HybridMesh:
    """nx x ny quads on [0, Lx] x [0, Ly]."""
    pts = grid_points((nx, ny), lengths, stretch)
    I = _grid_index((nx, ny))
    c = np.stack([I[:-1, :-1].ravel("F"), I[1:, :-1].ravel("F"), I[1:, 1:].ravel("F"), I[:-1, 1:].ravel("F")], axis=1)
    return _with_boundary(pts, [("quad", c)])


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
    return _with_boundary(pts, [("triangle", _orient(pts, "triangle", tris)), ("quad", q[left])])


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
    from ..model.cells import FACES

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
    blocks = [("tetra", _orient(pts, "tetra", tets)), ("pyramid", _orient(pts, "pyramid", pyr)),
              ("wedge", _orient(pts, "wedge", wedges)), ("hexahedron", hexes)]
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
        blocks.append((t, _orient(pts, t, conn)))
    return _with_boundary(pts, blocks)
