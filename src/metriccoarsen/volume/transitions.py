"""Collapse transition tables: what a cell becomes when some of its nodes merge.

When points merge (``remap[u] = v``) every cell containing ``u`` sees some of
its local nodes coincide. Which local nodes coincide is a *set partition* of
the cell's local nodes; the table, built once per cell type from
:mod:`metriccoarsen.model.cells`, maps every partition to one of

* a standard cell type and a local node order (VTK order, positive
  orientation): ``new_conn = remapped_conn[:, order]``;
* ``VANISH``: the cell flattens onto one of its faces (or onto fewer than
  dim + 1 points) and disappears;
* ``ILLEGAL``: a non-standard cell (7 nodes, two quads sharing three nodes,
  a fold), or nodes merged that are not joined by edges of the cell.

Keying by the partition (not only by the bitmask of degenerate edges) covers
compound collapses, where a group merges several edges of one cell at once, or
two nodes of a cell move onto a common point outside it. ``edge_mask`` (bit
``e`` set when local edge ``e`` of ``cells.EDGES`` is degenerate) is kept for
every row for documentation; for edge-connected partitions it determines the
partition.

Derivation (plain Python over at most Bell(8) = 4140 partitions; the tables
are cached per process and on disk next to numba's cache, keyed by a hash of
this module's and cells.py's sources, so a process's first call reads a
file): apply the partition to every outward face of the cell, drop
consecutive repeated nodes; faces with fewer than ``dim`` distinct nodes are
gone. Then

1. a block of merged nodes not connected by edges of the cell, or a face with
   a non-consecutive repeat (a fold)              -> ILLEGAL
2. at most ``dim`` distinct nodes left, or one collapsed face carries every
   remaining node (the cell is flat on that face) -> VANISH
3. the oriented collapsed faces are exactly the oriented faces of a standard
   type under some node bijection                  -> that type, that order
   (outward faces stay outward, so the orientation is positive)
4. anything else                                   -> ILLEGAL

Rows worth knowing (local numbering of :mod:`metriccoarsen.model.cells`)::

    triangle, any edge            -> VANISH (a line)
    quad, edge 0-1                -> triangle (0=1, 2, 3)
        3 --- 2        3 --- 2
        |     |  ->    |   /
        0 --- 1        0=1
    quad, edges 0-1 and 2-3       -> VANISH (a line 0=1 -- 2=3)
    quad, diagonal 0~2            -> ILLEGAL (folded, and not an edge)
    tetra, any edge               -> VANISH (a triangle)

    wedge, lateral edge 0-3       -> pyramid, base 1,2,5,4, apex 0=3
        5              5
       /|\\            /|\\
      3-+-4   ->     / | 4
      | 2 |         0=3-+-|
      |/ \\|           \\ 2 |
      0---1             \\|/ 1   (the quad face 1,4,5,2 is the base, listed 1,2,5,4)
    wedge, lateral edges 0-3, 1-4 -> tetra (0=3, 1=4, 2, 5)
    wedge, all lateral edges      -> VANISH (flat on triangle 0,1,2)
    wedge, triangle edge 0-1      -> ILLEGAL: the quads 0,3,4,1 and 1,4,5,2
        become triangle 0,3,4 and quad 0,4,5,2, which shares three nodes
        (0, 2, 5) with quad 2,5,3,0: two triangles + two quads on 5 nodes is
        no standard cell (a pyramid has one quad and four triangles)
    wedge, edges 0-1 and 3-4      -> VANISH (quad face 0,1,4,3 -> line:
        flat on quad 2,5,3,0)
    wedge, edges 0-1, 1-2 (a triangle face to a point) -> tetra

    hexahedron, one edge          -> ILLEGAL (a 7-node cell)
    hexahedron, edges 0-4, 1-5 (two parallel edges of face 0,1,5,4)
                                  -> wedge (face 0,1,5,4 -> a line)
        7 ----- 6           7 ----- 6
       /|      /|          /|      /|
      4 ----- 5 |   ->    / |     / |
      | 3 ----|-2        / 3 ----/--2
      |/      |/        //      //
      0 ----- 1        0=4 --- 1=5
    hexahedron, two opposite (non co-facial) parallel edges, e.g. 0-1, 6-7
                                  -> ILLEGAL (4 triangles + 2 quads)
    hexahedron, the four parallel edges of one direction -> VANISH (flat)
    hexahedron, one face to a point (edges 0-1, 1-2, 2-3) -> pyramid

    pyramid, base edge 0-1        -> tetra (0=1, 2, 3, 4)
    pyramid, lateral edge 0-4     -> VANISH (apex on the base plane: flat on
        the base quad; the neighbours then see two triangles against one
        quad, which the conformity check of collapse() rejects)
    pyramid, opposite base edges 0-1, 2-3 -> VANISH (3 nodes)

Facet types (``line``, ``triangle``, ``quad`` boundary facets) use the same
tables: a line whose two nodes merge vanishes, a triangle with a merged edge
vanishes, a quad with one merged edge becomes a triangle.
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass
from itertools import permutations

import numpy as np

from ..model import cells as C

#: ``kind`` codes of a table row
STANDARD = 0
VANISH = 1
ILLEGAL = 2
KIND_NAMES = {STANDARD: "standard", VANISH: "vanish", ILLEGAL: "illegal"}

#: type codes: position in cells.TYPE_ORDER
TYPE_CODE = C.TYPE_CODE

MAX_NODES = 8


def _set_partitions(k: int):
    """All set partitions of range(k) as canonical label tuples
    (label[i] = smallest local node in i's block)."""
    out = []

    def rec(i, labels, blocks_min):
        if i == k:
            out.append(tuple(labels))
            return
        for b in blocks_min:  # join an existing block
            labels.append(b)
            rec(i + 1, labels, blocks_min)
            labels.pop()
        labels.append(i)  # open a new block
        blocks_min.append(i)
        rec(i + 1, labels, blocks_min)
        blocks_min.pop()
        labels.pop()

    rec(0, [], [])
    return out


@functools.lru_cache(maxsize=None)
def _faces(cell_type: str):
    """Outward faces of a type as a tuple of local-node tuples (none for ``line``; cached)."""
    if cell_type == "line":
        return ()
    return tuple(tuple(int(x) for x in f) for f in C.FACES[cell_type])


@functools.lru_cache(maxsize=None)
def _edges(cell_type: str):
    """Local edges of a type as a tuple of (a, b) int pairs (cached: read once per partition)."""
    return tuple(tuple(int(x) for x in e) for e in C.EDGES[cell_type])


def _canon_cycle(seq):
    """Rotate a cyclic sequence so that its smallest entry comes first."""
    i = seq.index(min(seq))
    return tuple(seq[i:] + seq[:i])


def _collapse_face(face, labels):
    """Face under the partition with consecutive (cyclic) repeats removed."""
    seq = [labels[n] for n in face]
    out = []
    for x in seq:
        if not out or out[-1] != x:
            out.append(x)
    while len(out) > 1 and out[0] == out[-1]:
        out.pop()
    return out


def _edge_connected(cell_type, labels) -> bool:
    """Every block of merged nodes is connected through edges of the cell."""
    k = len(labels)
    parent = list(range(k))

    def find(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for a, b in _edges(cell_type):
        if labels[a] == labels[b]:
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    roots = {}
    for i in range(k):
        roots.setdefault(labels[i], set()).add(find(i))
    return all(len(r) == 1 for r in roots.values())


@functools.lru_cache(maxsize=None)
def _standard_face_sets(cell_type: str):
    """Oriented faces of a type as canonical cycles, and the sorted face sizes."""
    faces = _faces(cell_type)
    return faces, sorted(len(f) for f in faces)


def classify(cell_type: str, labels) -> tuple[int, str | None, tuple[int, ...], str]:
    """Classify one partition of a cell's local nodes (the derivation in the
    module docstring).

    Parameters
    ----------
    cell_type : str, a type of ``cells.TYPE_ORDER``.
    labels : sequence of k ints (k nodes of the type), label[i] = smallest
        local node merged with i.

    Returns
    -------
    kind : int, STANDARD / VANISH / ILLEGAL.
    new_type : str or None, the new type of a STANDARD row.
    order : tuple of ints, ``order[j]`` the local node of the old cell whose
        (remapped) point becomes node j of the new cell (empty unless STANDARD).
    note : str, why.
    """
    labels = tuple(int(x) for x in labels)
    k = len(labels)
    dim = C.CELL_DIM[cell_type]
    blocks = sorted(set(labels))
    m = len(blocks)
    if m == k:
        return STANDARD, cell_type, tuple(range(k)), "unchanged"
    if not _edge_connected(cell_type, labels):
        return ILLEGAL, None, (), "merged nodes not joined by cell edges"
    if dim == 1:
        return VANISH, None, (), "line collapsed to a point"
    coll = []
    for f in _faces(cell_type):
        s = _collapse_face(f, labels)
        if len(set(s)) != len(s):
            return ILLEGAL, None, (), "a face folds onto itself"
        if len(s) >= dim:
            coll.append(s)
    if m <= dim:
        return VANISH, None, (), f"only {m} distinct nodes left"
    if any(len(s) == m for s in coll):
        return VANISH, None, (), "flat on one collapsed face"
    target = sorted(_canon_cycle(s) for s in coll)
    sizes = sorted(len(s) for s in coll)
    # The faces of a standard type are distinct, and so are their images
    # under a bijection: a target with a repeated cycle matches nothing, and
    # otherwise the images equal the target (as sorted lists) exactly when
    # every image is in it (same count). So each permutation stops at its
    # first face outside the target; the permutations are tried in the same
    # order, and the first match is the same as with whole sorted lists.
    tset = set(target)
    distinct = len(tset) == len(target)
    for t in C.TYPE_ORDER:
        if C.CELL_DIM[t] != dim or C.NUM_NODES[t] != m or t == "line":
            continue
        tf, tsizes = _standard_face_sets(t)
        if tsizes != sizes or not distinct:
            continue
        for perm in permutations(blocks):
            if all(_canon_cycle([perm[n] for n in f]) in tset for f in tf):
                return STANDARD, t, tuple(perm), f"becomes {t}"
    return ILLEGAL, None, (), f"non-standard {m}-node cell ({len(coll)} faces of sizes {sizes})"


@dataclass(frozen=True, eq=False)
class TransitionTable:
    """Transition table of one cell type.

    cell_type : str
    partitions : (P, k) int64 canonical labels of every set partition of the k nodes
    codes : (P,) int64 sorted packed partition keys (``sum labels[i] * 8**i``)
    kind : (P,) int8 STANDARD / VANISH / ILLEGAL
    new_type : (P,) int8 code (index in cells.TYPE_ORDER) of the new type, -1 if none
    order : (P, 8) int64 old local node of each new local node, -1 padded
    edge_mask : (P,) int64 bitmask of the degenerate local edges
    notes : tuple of P str
    """

    cell_type: str
    partitions: np.ndarray
    codes: np.ndarray
    kind: np.ndarray
    new_type: np.ndarray
    order: np.ndarray
    edge_mask: np.ndarray
    notes: tuple

    def lookup(self, conn: np.ndarray) -> np.ndarray:
        """Row index of each cell's partition.

        Parameters
        ----------
        conn : (n, k) int64 *remapped* node ids of n cells of this type.

        Returns
        -------
        (n,) int64 rows into this table.
        """
        conn = np.asarray(conn)
        n, k = conn.shape
        eq = conn[:, :, None] == conn[:, None, :]
        lab = eq.argmax(axis=2).astype(np.int64)  # first equal node = smallest in block
        code = lab @ (MAX_NODES ** np.arange(k, dtype=np.int64))
        return np.searchsorted(self.codes, code)


def edge_mask_of(cell_type: str, labels) -> int:
    """Bitmask of the local edges whose two ends carry the same label.

    Parameters
    ----------
    cell_type : str; labels : sequence of k ints, a partition as in :func:`classify`.

    Returns
    -------
    int, bit e set when local edge e of ``cells.EDGES[cell_type]`` is degenerate.
    """
    m = 0
    for e, (a, b) in enumerate(_edges(cell_type)):
        if labels[a] == labels[b]:
            m |= 1 << e
    return m


#: the table arrays of a TransitionTable, as stored in the disk cache
_ARRAYS = ("partitions", "codes", "kind", "new_type", "order", "edge_mask")

#: directory of the disk cache of the tables (next to numba's cache of the
#: package's kernels); None: no disk cache
_CACHE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")


@functools.lru_cache(maxsize=None)
def _source_key() -> str:
    """Hash of the sources the tables derive from (this module and cells.py):
    a cached table of other sources is never read."""
    h = hashlib.sha256()
    for mod in (__file__, C.__file__):
        with open(mod, "rb") as fh:
            h.update(fh.read())
    h.update(np.__version__.split(".")[0].encode())
    return h.hexdigest()[:16]


def _cache_path(cell_type: str) -> str | None:
    if _CACHE_DIR is None:
        return None
    try:
        key = _source_key()
    except OSError:
        return None
    return os.path.join(_CACHE_DIR, f"transitions.{cell_type}.{key}.npz")


def _load_cached(cell_type: str):
    """The table from the disk cache, or None (absent, unreadable or malformed)."""
    path = _cache_path(cell_type)
    if path is None or not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrs = {k: np.array(z[k]) for k in _ARRAYS}
            notes = tuple(str(x) for x in z["notes"])
    except Exception:  # noqa: BLE001 - a broken cache file is rebuilt
        return None
    P = len(arrs["codes"])
    if any(len(a) != P for a in arrs.values()) or len(notes) != P:
        return None
    return _table(cell_type, arrs, notes)


def _store_cached(tab: "TransitionTable") -> None:
    """Write a table to the disk cache (atomically; silently skipped when the
    directory is not writable)."""
    path = _cache_path(tab.cell_type)
    if path is None:
        return
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(tmp, "wb") as fh:
            np.savez(fh, notes=np.array(tab.notes, dtype=str), **{k: getattr(tab, k) for k in _ARRAYS})
        os.replace(tmp, path)
    except OSError:
        try:
            os.remove(tmp)
        except OSError:
            pass


def _table(cell_type: str, arrs: dict, notes: tuple) -> "TransitionTable":
    for a in arrs.values():
        a.flags.writeable = False
    return TransitionTable(cell_type=cell_type, notes=tuple(notes), **arrs)


def build_table(cell_type: str) -> "TransitionTable":
    """Classify every partition of a type's nodes (``classify``; no cache).
    At most Bell(8) = 4140 partitions (hexahedron).

    Parameters
    ----------
    cell_type : str, a type of ``cells.TYPE_ORDER``.

    Returns
    -------
    TransitionTable, P rows (one per set partition of the type's k nodes),
    sorted by packed partition code.
    """
    C.check_type(cell_type)
    k = C.NUM_NODES[cell_type]
    parts = _set_partitions(k)
    codes = np.array([sum(l * MAX_NODES**i for i, l in enumerate(p)) for p in parts], np.int64)
    srt = np.argsort(codes, kind="stable")
    parts = [parts[i] for i in srt]
    kind = np.empty(len(parts), np.int8)
    new_type = np.full(len(parts), -1, np.int8)
    order = np.full((len(parts), MAX_NODES), -1, np.int64)
    emask = np.empty(len(parts), np.int64)
    notes = []
    for r, p in enumerate(parts):
        kd, t, o, note = classify(cell_type, p)
        kind[r] = kd
        if t is not None:
            new_type[r] = TYPE_CODE[t]
            order[r, : len(o)] = o
        emask[r] = edge_mask_of(cell_type, p)
        notes.append(note)
    arrs = dict(
        partitions=np.array(parts, np.int64).reshape(len(parts), k),
        codes=codes[srt],
        kind=kind,
        new_type=new_type,
        order=order,
        edge_mask=emask,
    )
    return _table(cell_type, arrs, tuple(notes))


@functools.lru_cache(maxsize=None)
def transition_table(cell_type: str) -> TransitionTable:
    """The (cached) transition table of a cell type (volume or facet type).

    Cached per process and on disk (``_CACHE_DIR``, one .npz per type named
    by a hash of this module's and cells.py's sources, so an edit of either
    rebuilds it): the first call of a process reads the file instead of
    classifying the partitions (``build_table``).

    Parameters
    ----------
    cell_type : str, a type of ``cells.TYPE_ORDER``.

    Returns
    -------
    TransitionTable, read-only arrays.
    """
    C.check_type(cell_type)
    tab = _load_cached(cell_type)
    if tab is None:
        tab = build_table(cell_type)
        _store_cached(tab)
    return tab
