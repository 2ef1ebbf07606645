"""Which cells are mirrored and which are folded, told apart by their neighbours.

A cell of negative measure (area times the mesh's orientation in 2D, volume in
3D) is one of two things:

* **mirrored**: its nodes are listed in the other hand's order (a file written
  with the opposite convention, or one block of it). Listing them the other
  way round makes it a valid cell; SU2 does this on loading.
* **folded** (tangled): a node has been pushed through the opposite side. No
  node order makes it valid; flipping it would only hide an overlap.

Two cells whose node orders have the same hand traverse the face they share in
opposite directions (each sees its outward normal). The faces traversed that
way join the cells into components of one hand; a component's hand is the
sign of its total signed measure (a fold is small against the cells around
it). Every cell of a component whose total is negative is mirrored; a cell of
negative measure in a positive component is folded.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from . import cells as C
from . import geometry as G
from . import topology as T


def same_hand_pairs(mesh) -> np.ndarray:
    """(P, 2) int64 global cell ids (``topology.cell_offsets`` order) of the
    neighbours whose shared face the two cells traverse in opposite
    directions: node orders of the same hand."""
    off = T.cell_offsets(mesh)
    by_size: dict[int, tuple[list, list]] = {}
    for bi, b in enumerate(mesh.cells):
        if not len(b):
            continue
        ids = off[bi] + np.arange(len(b), dtype=np.int64)
        for f in C.FACES[b.type]:
            rows, owners = by_size.setdefault(len(f), ([], []))
            rows.append(b.data[:, list(f)])
            owners.append(ids)
    pairs = []
    for k, (rows, owners) in by_size.items():
        R = np.concatenate(rows).astype(np.int64)
        own = np.concatenate(owners)
        _, inv, cnt = T.unique_rows(np.sort(R, axis=1))
        two = cnt[inv] == 2  # faces of exactly two cells (conforming, manifold)
        idx = np.flatnonzero(two)
        order = idx[np.argsort(inv[idx], kind="stable")]
        a, b = order[0::2], order[1::2]
        if k == 2:
            # an edge of two 2D cells: opposite directions when a's start is b's end
            same = R[a, 0] == R[b, 1]
        else:
            # rotate each row to start at its smallest node; opposite directions
            # when a's second node is b's last
            ra = np.take_along_axis(R[a], (np.argmin(R[a], axis=1)[:, None] + np.arange(k)) % k, axis=1)
            rb = np.take_along_axis(R[b], (np.argmin(R[b], axis=1)[:, None] + np.arange(k)) % k, axis=1)
            same = ra[:, 1] == rb[:, k - 1]
        pairs.append(np.c_[own[a][same], own[b][same]])
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)


def mirrored_cells(mesh, orientation: float = 1.0) -> tuple:
    """Per cell block, (n_b,) bool: the mirrored cells (module docstring).

    ``orientation`` is the sign a valid planar 2D cell has (1 in 3D). All
    False when no cell has a negative measure.
    """
    signed = [G.signed_measure(mesh.points, b.type, b.data) * orientation if len(b) else np.zeros(0)
              for b in mesh.cells]
    if not any((s < 0).any() for s in signed):
        return tuple(np.zeros(len(b), bool) for b in mesh.cells)
    n = int(sum(len(b) for b in mesh.cells))
    p = same_hand_pairs(mesh)
    g = sp.coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    total = np.bincount(comp, weights=np.concatenate(signed))
    flip = total[comp] < 0
    off = T.cell_offsets(mesh)
    return tuple(flip[off[i]:off[i] + len(b)] for i, b in enumerate(mesh.cells))

