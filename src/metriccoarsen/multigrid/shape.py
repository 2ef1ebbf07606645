"""Reference elements, shape functions and quadrature for P1/Q1 cells.

Each cell type has a reference domain and nodal shape functions in the VTK
local node order of :mod:`metriccoarsen.model.cells`::

    triangle  (r, s):    nodes (0,0) (1,0) (0,1)                N = 1-r-s, r, s
    quad      (r, s):    nodes (0,0) (1,0) (1,1) (0,1)          bilinear on [0,1]^2
    tetra     (r, s, t): nodes (0,0,0) (1,0,0) (0,1,0) (0,0,1)  N = 1-r-s-t, r, s, t
    hexahedron:          quad(r, s) * (1-t) for nodes 0-3, quad(r, s) * t for 4-7
    wedge:               triangle(r, s) * (1-t) for 0-2, triangle(r, s) * t for 3-5
    pyramid:             a collapsed hexahedron: quad(r, s) * (1-t) for the base 0-3,
                         t for the apex 4 (on each triangular face the functions are
                         the face's barycentric coordinates, so the pyramid is
                         conforming with tetrahedra; on the base it is bilinear,
                         conforming with hexahedra and wedges)

The map from reference to physical space is isoparametric, x = sum_i N_i x_i,
and sum_i N_i = 1, so every element reproduces linear functions exactly.
Orientation does not matter here: measures use |det J|.
"""

from __future__ import annotations

import numpy as np

TYPES_2D = ("triangle", "quad")
TYPES_3D = ("tetra", "pyramid", "wedge", "hexahedron")

#: reference centroid (starting point of the inverse-map Newton iteration)
REF_CENTER = {
    "triangle": np.array([1 / 3, 1 / 3]),
    "quad": np.array([0.5, 0.5]),
    "tetra": np.array([0.25, 0.25, 0.25]),
    "hexahedron": np.array([0.5, 0.5, 0.5]),
    "wedge": np.array([1 / 3, 1 / 3, 0.5]),
    "pyramid": np.array([0.5, 0.5, 0.25]),
}

#: True for types whose map is affine (one Newton step is exact)
AFFINE = {"triangle": True, "tetra": True, "quad": False, "hexahedron": False, "wedge": False, "pyramid": False}


def _quad2(r, s):
    N = np.stack([(1 - r) * (1 - s), r * (1 - s), r * s, (1 - r) * s], axis=-1)
    dr = np.stack([-(1 - s), (1 - s), s, -s], axis=-1)
    ds = np.stack([-(1 - r), -r, r, (1 - r)], axis=-1)
    return N, dr, ds


def _tri2(r, s):
    one = np.ones_like(r)
    zero = np.zeros_like(r)
    N = np.stack([1 - r - s, r, s], axis=-1)
    dr = np.stack([-one, one, zero], axis=-1)
    ds = np.stack([-one, zero, one], axis=-1)
    return N, dr, ds


def shape(cell_type: str, xi: np.ndarray):
    """Shape functions and their reference gradients.

    Parameters
    ----------
    cell_type : meshio name.
    xi : (m, d) float64 reference coordinates (d = 2 or 3).

    Returns
    -------
    N : (m, k) float64, k nodes of the type.
    dN : (m, k, d) float64, dN[:, i, j] = dN_i / dxi_j.
    """
    xi = np.asarray(xi, dtype=np.float64)
    if cell_type == "triangle":
        N, dr, ds = _tri2(xi[:, 0], xi[:, 1])
        return N, np.stack([dr, ds], axis=-1)
    if cell_type == "quad":
        N, dr, ds = _quad2(xi[:, 0], xi[:, 1])
        return N, np.stack([dr, ds], axis=-1)
    r, s, t = xi[:, 0], xi[:, 1], xi[:, 2]
    if cell_type == "tetra":
        one = np.ones_like(r)
        zero = np.zeros_like(r)
        N = np.stack([1 - r - s - t, r, s, t], axis=-1)
        dN = np.stack(
            [
                np.stack([-one, one, zero, zero], axis=-1),
                np.stack([-one, zero, one, zero], axis=-1),
                np.stack([-one, zero, zero, one], axis=-1),
            ],
            axis=-1,
        )
        return N, dN
    if cell_type in ("hexahedron", "wedge"):
        N2, dr, ds = (_quad2 if cell_type == "hexahedron" else _tri2)(r, s)
        a, b = (1 - t)[:, None], t[:, None]
        N = np.concatenate([N2 * a, N2 * b], axis=1)
        dNr = np.concatenate([dr * a, dr * b], axis=1)
        dNs = np.concatenate([ds * a, ds * b], axis=1)
        dNt = np.concatenate([-N2, N2], axis=1)
        return N, np.stack([dNr, dNs, dNt], axis=-1)
    if cell_type == "pyramid":
        N2, dr, ds = _quad2(r, s)
        a = (1 - t)[:, None]
        zero = np.zeros((len(r), 1))
        one = np.ones((len(r), 1))
        N = np.concatenate([N2 * a, t[:, None]], axis=1)
        dNr = np.concatenate([dr * a, zero], axis=1)
        dNs = np.concatenate([ds * a, zero], axis=1)
        dNt = np.concatenate([-N2, one], axis=1)
        return N, np.stack([dNr, dNs, dNt], axis=-1)
    raise ValueError(f"no shape functions for cell type {cell_type!r}")


def outside_distance(cell_type: str, xi: np.ndarray) -> np.ndarray:
    """(m,) how far reference points lie outside the reference domain (0 inside),
    in reference units (max violation of the domain's inequalities)."""
    xi = np.asarray(xi, dtype=np.float64)
    if cell_type in ("triangle", "tetra"):
        viol = np.concatenate([-xi, (xi.sum(axis=1) - 1)[:, None]], axis=1)
    elif cell_type in ("quad", "hexahedron", "pyramid"):
        viol = np.concatenate([-xi, xi - 1], axis=1)
    elif cell_type == "wedge":
        r, s, t = xi[:, 0], xi[:, 1], xi[:, 2]
        viol = np.stack([-r, -s, r + s - 1, -t, t - 1], axis=1)
    else:
        raise ValueError(f"unknown cell type {cell_type!r}")
    return np.maximum(viol.max(axis=1), 0.0)


def clip_reference(cell_type: str, xi: np.ndarray) -> np.ndarray:
    """(m, d) reference points moved into the closed reference domain (a copy)."""
    xi = np.array(xi, dtype=np.float64, copy=True)
    if cell_type in ("quad", "hexahedron", "pyramid"):
        return np.clip(xi, 0.0, 1.0)
    if cell_type == "wedge":
        xi[:, 2] = np.clip(xi[:, 2], 0.0, 1.0)
        xi[:, :2] = clip_reference("triangle", xi[:, :2])
        return xi
    # simplex: clip negatives, then scale back onto the slanted face
    xi = np.maximum(xi, 0.0)
    s = xi.sum(axis=1)
    over = s > 1.0
    xi[over] /= s[over, None]
    return xi


def _gauss01(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1), 0.5 * w


def quadrature(cell_type: str):
    """Quadrature rule on the reference domain: (points (q, d), weights (q,)).

    Triangles/tetrahedra: degree-2 rules; quads/hexahedra: 2-point Gauss per
    direction (exact for Q1 stiffness on affine cells); wedges: 3-point triangle
    times 2-point Gauss; pyramids (collapsed hexahedron): 3x3x3 Gauss, which
    integrates the collapsed map's Jacobian factors."""
    if cell_type == "triangle":
        p = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])
        return p, np.full(3, 1 / 6)
    if cell_type == "tetra":
        a, b = 0.5854101966249685, 0.1381966011250105
        p = np.array([[b, b, b], [a, b, b], [b, a, b], [b, b, a]])
        return p, np.full(4, 1 / 24)
    if cell_type in ("quad", "hexahedron", "pyramid"):
        n = 3 if cell_type == "pyramid" else 2
        x, w = _gauss01(n)
        d = 2 if cell_type == "quad" else 3
        grids = np.meshgrid(*([x] * d), indexing="ij")
        wg = np.meshgrid(*([w] * d), indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1), np.prod([g.ravel() for g in wg], axis=0)
    if cell_type == "wedge":
        pt, wt = quadrature("triangle")
        x, w = _gauss01(2)
        p = np.array([[a[0], a[1], z] for z in x for a in pt])
        ww = np.array([u * v for v in w for u in wt])
        return p, ww
    raise ValueError(f"no quadrature for cell type {cell_type!r}")


def inv_small(J: np.ndarray):
    """Batched inverse and determinant of (m, d, d) matrices, d = 2 or 3,
    by the adjugate; singular matrices get det replaced by a tiny value of
    the same sign so the result stays finite. Returns (Jinv, det)."""
    d = J.shape[-1]
    if d == 2:
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        adj = np.empty_like(J)
        adj[:, 0, 0] = J[:, 1, 1]
        adj[:, 1, 1] = J[:, 0, 0]
        adj[:, 0, 1] = -J[:, 0, 1]
        adj[:, 1, 0] = -J[:, 1, 0]
    else:
        c0 = np.cross(J[:, :, 1], J[:, :, 2])
        c1 = np.cross(J[:, :, 2], J[:, :, 0])
        c2 = np.cross(J[:, :, 0], J[:, :, 1])
        det = np.einsum("mi,mi->m", J[:, :, 0], c0)
        adj = np.stack([c0, c1, c2], axis=1)  # rows of the inverse times det
    scale = np.abs(J).reshape(len(J), -1).max(axis=1) ** d if len(J) else np.zeros(0)
    tiny = 1e-300 + 1e-14 * scale
    safe = np.where(np.abs(det) < tiny, np.where(det < 0, -tiny, tiny), det)
    return adj / safe[:, None, None], det
