"""Structured quad grids for the multigrid benchmark (semi- vs full coarsening).

:func:`quad_grid` returns a :class:`~metriccoarsen.model.mesh.HybridMesh` whose
quads are positively oriented (VTK conventions of :mod:`metriccoarsen.model.cells`)
and whose boundary facets are tagged in one zone ``wall``.
"""

from __future__ import annotations

import numpy as np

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
    """nx x ny quads on [0, Lx] x [0, Ly].

    Parameters
    ----------
    nx, ny : int
        Number of cells along x and y.
    lengths : (2,) float
        Box lengths (Lx, Ly).
    stretch : (2,) float
        Geometric grading ratio per cell along x and y (1: uniform).

    Returns
    -------
    HybridMesh
        (nx + 1)(ny + 1) points (x fastest), nx ny quads, the boundary lines in zone ``wall``.
    """
    pts = grid_points((nx, ny), lengths, stretch)
    I = _grid_index((nx, ny))
    c = np.stack([I[:-1, :-1].ravel("F"), I[1:, :-1].ravel("F"), I[1:, 1:].ravel("F"), I[:-1, 1:].ravel("F")], axis=1)
    return _with_boundary(pts, [("quad", c)])
