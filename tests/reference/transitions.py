"""Reference helpers of the transition-table tests: the partition a set of
collapsed local edges produces, and the table row of a partition."""

from __future__ import annotations

import numpy as np

from metriccoarsen.model import cells as C
from metriccoarsen.volume.transitions import MAX_NODES


def labels_from_edges(cell_type: str, edge_ids) -> tuple[int, ...]:
    """Canonical partition produced by collapsing the given local edges
    (indices into ``cells.EDGES[cell_type]``): label[i] = smallest local node
    merged with i."""
    k = C.NUM_NODES[cell_type]
    parent = list(range(k))

    def find(a):
        while parent[a] != a:
            a = parent[a]
        return a

    E = [(int(a), int(b)) for a, b in C.EDGES[cell_type]]
    for e in edge_ids:
        a, b = find(E[e][0]), find(E[e][1])
        if a != b:
            parent[max(a, b)] = min(a, b)
    return tuple(find(i) for i in range(k))


def row_of_labels(tab, labels) -> int:
    """Row index in the TransitionTable ``tab`` of one partition given as a
    label sequence (KeyError when it is not a canonical partition)."""
    code = int(sum(int(l) * MAX_NODES**i for i, l in enumerate(labels)))
    r = int(np.searchsorted(tab.codes, code))
    if r >= len(tab.codes) or tab.codes[r] != code:
        raise KeyError(f"{tab.cell_type}: {tuple(labels)} is not a canonical partition")
    return r
