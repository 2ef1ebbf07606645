"""model.orientation: mirrored cells (node order of the other hand) are told
from folded ones (a node pushed through) by their neighbours."""

import numpy as np

from builders import fold_cells, hex_grid, tri_quad_grid
from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology
from metriccoarsen.model.mesh import CellBlock
from metriccoarsen.model.orientation import mirrored_cells, same_hand_pairs


def _mirror(mesh, block, rows):
    b = mesh.cells[block]
    d = b.data.copy()
    d[rows] = d[rows][:, G.MIRROR[b.type]]
    cells = list(mesh.cells)
    cells[block] = CellBlock(b.type, d)
    return mesh.replace(cells=tuple(cells))


def test_every_interior_face_of_a_valid_mesh_joins_same_hand_cells():
    for m in (tri_quad_grid(6), hex_grid(3, 3, 3)):
        interior = sum(int((c == 2).sum()) for c in topology.face_index(m).count.values())
        assert len(same_hand_pairs(m)) == interior
        assert not any(f.any() for f in mirrored_cells(m))


def test_mirrored_cells_and_a_mirrored_block_are_found():
    m = tri_quad_grid(8)
    tb = [b.type for b in m.cells].index("triangle")
    rows = np.arange(0, len(m.cells[tb]), 3)
    bent = _mirror(m, tb, rows)
    flip = mirrored_cells(bent)
    assert np.array_equal(np.flatnonzero(flip[tb]), rows)
    assert not flip[1 - tb].any()
    fixed, n = G.reorient_mirrored(bent)
    assert n == len(rows) and all(np.array_equal(a.data, b.data) for a, b in zip(fixed.cells, m.cells))
    # a whole region of the other hand (a block written with the other convention)
    h = hex_grid(4, 4, 4)
    half = np.flatnonzero(h.points[h.cells[0].data].mean(axis=1)[:, 0] < 0.5)
    fixed, n = G.reorient_mirrored(_mirror(h, 0, half))
    assert n == len(half) and np.array_equal(fixed.cells[0].data, h.cells[0].data)


def test_folded_cells_are_not_flipped():
    # a point pushed through its cell folds the cells around it; flipping them
    # would only hide the overlap
    for m in (tri_quad_grid(10), hex_grid(5, 5, 5)):
        bad, moved = fold_cells(m, 3, seed=1)
        o = G.mesh_orientation(bad)
        folded = sum(int(G.inverted_mask(bad.points, b.type, b.data, o).sum()) for b in bad.cells)
        assert folded >= 3
        assert not any(f.any() for f in mirrored_cells(bad, o))
        same, n = G.reorient_mirrored(bad, o)
        assert n == 0 and same is bad
