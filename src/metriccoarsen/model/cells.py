"""Per cell type: node count, dimension, local edges and faces (VTK/meshio order).

Local numbering (VTK, which meshio and SU2 use)::

    triangle        quad            tetra             pyramid
      2             3 ----- 2          3                  4
      | \\           |       |         /|\\               /| \\
      |  \\          |       |        / | \\             / |  \\
      0---1         0 ----- 1       0--|--2          3--|----2
                                      \\ | /           |  |    |
                                       \\|/            0-------1
                                        1
    hexahedron                      wedge (VTK: 0,1,2 is clockwise seen from 3,4,5)
        7 ------- 6                      5
       /|        /|                     /|\\
      4 ------- 5 |                    3 --- 4
      | 3 ------|-2                    | 2   |
      |/        |/                     |/  \\ |
      0 ------- 1                      0 --- 1     (with 1 and 2 swapped in the
                                                    drawing for a clockwise base)

Positive orientation: triangle/quad counter-clockwise (2D, oriented as the
input); tetra ``det(p1-p0, p2-p0, p3-p0) > 0``; hexahedron and pyramid base
counter-clockwise seen from the top/apex; wedge base ``0,1,2`` *clockwise* seen
from the top triangle (VTK's convention: the base's right-hand normal points
away from the top face). Gmsh's prism has the other orientation; readers
permute it into this one.

Faces are listed with outward right-hand normals.
"""

from __future__ import annotations

import numpy as np

#: topological dimension per meshio cell type
CELL_DIM = {
    "vertex": 0,
    "line": 1,
    "triangle": 2,
    "quad": 2,
    "tetra": 3,
    "pyramid": 3,
    "wedge": 3,
    "hexahedron": 3,
}

#: nodes per cell type
NUM_NODES = {
    "vertex": 1,
    "line": 2,
    "triangle": 3,
    "quad": 4,
    "tetra": 4,
    "pyramid": 5,
    "wedge": 6,
    "hexahedron": 8,
}

#: VTK cell type ids (SU2 uses the same numbers)
VTK_ID = {
    "vertex": 1,
    "line": 3,
    "triangle": 5,
    "quad": 9,
    "tetra": 10,
    "hexahedron": 12,
    "wedge": 13,
    "pyramid": 14,
}
VTK_NAME = {v: k for k, v in VTK_ID.items()}

#: canonical order of cell blocks in a HybridMesh
TYPE_ORDER = ("line", "triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron")
#: the int code of each type (its index in TYPE_ORDER), as padded cell tables store it
TYPE_CODE = {t: i for i, t in enumerate(TYPE_ORDER)}

#: local edges (pairs of local node indices)
EDGES = {
    "line": np.array([[0, 1]]),
    "triangle": np.array([[0, 1], [1, 2], [2, 0]]),
    "quad": np.array([[0, 1], [1, 2], [2, 3], [3, 0]]),
    "tetra": np.array([[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]]),
    "pyramid": np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 4], [1, 4], [2, 4], [3, 4]]),
    "wedge": np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3], [0, 3], [1, 4], [2, 5]]),
    "hexahedron": np.array(
        [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]]
    ),
}

#: local faces with outward normals (lists, since faces mix triangles and quads)
FACES = {
    "triangle": [(0, 1), (1, 2), (2, 0)],
    "quad": [(0, 1), (1, 2), (2, 3), (3, 0)],
    "tetra": [(0, 1, 3), (1, 2, 3), (2, 0, 3), (0, 2, 1)],
    "pyramid": [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
    "wedge": [(0, 1, 2), (3, 5, 4), (0, 3, 4, 1), (1, 4, 5, 2), (2, 5, 3, 0)],
    "hexahedron": [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
}

#: corners used for corner Jacobians: (corner, a, b, c) with det(a-k, b-k, c-k) > 0
#: for a valid cell. 2D cells use (corner, next, prev).
CORNERS = {
    "triangle": np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1]]),
    "quad": np.array([[0, 1, 3], [1, 2, 0], [2, 3, 1], [3, 0, 2]]),
    "tetra": np.array([[0, 1, 2, 3], [1, 2, 0, 3], [2, 0, 1, 3], [3, 0, 2, 1]]),
    "hexahedron": np.array(
        [
            [0, 1, 3, 4], [1, 2, 0, 5], [2, 3, 1, 6], [3, 0, 2, 7],
            [4, 7, 5, 0], [5, 4, 6, 1], [6, 5, 7, 2], [7, 6, 4, 3],
        ]
    ),
    # VTK wedge: base 0,1,2 clockwise seen from the top, so (1-0) x (2-0) points down
    "wedge": np.array(
        [[0, 2, 1, 3], [1, 0, 2, 4], [2, 1, 0, 5], [3, 4, 5, 0], [4, 5, 3, 1], [5, 3, 4, 2]]
    ),
    # base corners with the apex; the apex itself is covered by the 4 base corners
    "pyramid": np.array([[0, 1, 3, 4], [1, 2, 0, 4], [2, 3, 1, 4], [3, 0, 2, 4]]),
}

#: facet (boundary face) type of each face size
FACET_TYPE = {2: "line", 3: "triangle", 4: "quad"}


def check_type(cell_type: str) -> str:
    """Return ``cell_type`` if it is a known meshio name, else raise InvalidMeshError."""
    if cell_type not in NUM_NODES or cell_type == "vertex":
        from .errors import InvalidMeshError

        raise InvalidMeshError(f"unknown cell type {cell_type!r}; known: {', '.join(TYPE_ORDER)}")
    return cell_type
