"""Derived topology of a HybridMesh: edges, faces, incidence, boundary.

Everything is computed vectorised over all cells at once and cached on the
mesh (``mesh.cache``), which is safe because mesh arrays are read-only.

Global cell index = position in the concatenation of ``mesh.cells`` blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import _topology_jit
from . import cells as C


def _cached(mesh, key, fn):
    c = mesh.cache
    if key not in c:
        c[key] = fn()
    return c[key]


def unique_rows(a: np.ndarray):
    """Unique rows of an (m, k) int array, order-independent of the row's entries
    only if the caller sorted them.

    Returns (uniq (u, k), inverse (m,), counts (u,)). Two columns are packed into
    one int64 key (a 1-D ``np.unique`` instead of ``np.unique(axis=0)``); more columns use a
    lexsort.
    """
    u, inv, cnt, _ = _group_rows(a)
    return u, inv, cnt


def _group_rows(a: np.ndarray):
    """:func:`unique_rows` plus ``first`` (u,) int64, the index of the first
    occurrence of every distinct row.

    Non-negative entries below ``2 m + 1024`` (node ids) go through a numba
    counting sort (``_topology_jit.lex_group``, O(m)); other
    inputs use packed int64 keys or a lexsort.
    """
    a = np.asarray(a, dtype=np.int64)
    m, k = a.shape
    if m == 0:
        z = np.zeros(0, np.int64)
        return a.reshape(0, k), z, z.copy(), z.copy()
    lo, hi = int(a.min()), int(a.max()) + 1
    if lo >= 0 and hi <= 2 * m + 1024 and k <= 4 and hi < 3_000_000_000:
        # bucket column 0, pack columns 1-2 and 3 into two keys (monotone);
        # int32 where it fits halves the memory traffic of the sort
        small = m < 2**31 - 1 and hi < 2**31 - 1
        it = np.int32 if small else np.int64
        c0 = a[:, 0].astype(it)
        if k == 1:
            k1 = np.zeros(m, it)
        elif k == 2:
            k1 = a[:, 1].astype(it)
        else:
            k1 = a[:, 1] * hi + a[:, 2]
            if small and hi * hi < 2**31 - 1:
                k1 = k1.astype(np.int32)
        k2 = a[:, 3].astype(it) if k == 4 else np.zeros(0, it)
        order, inv, starts = _topology_jit.lex_group(c0, k1, k2, hi)
        first = order[starts[:-1]].astype(np.int64)
        return a[first], inv, np.diff(starts), first
    if k == 1:
        u, first, inv, cnt = np.unique(a[:, 0], return_index=True, return_inverse=True, return_counts=True)
        return u[:, None], inv.ravel(), cnt, first
    if k == 2 or (k == 3 and hi < 2_000_000):
        key = a[:, 0]
        for j in range(1, k):
            key = key * hi + a[:, j]
        u, first, inv, cnt = np.unique(key, return_index=True, return_inverse=True, return_counts=True)
        return a[first], inv.ravel(), cnt, first
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(m, bool)
    new[1:] = (s[1:] != s[:-1]).any(axis=1)
    gid = np.cumsum(new) - 1
    inv = np.empty(m, np.int64)
    inv[order] = gid
    cnt = np.bincount(gid)
    return s[new], inv, cnt, order[new]


@dataclass(frozen=True)
class EdgeIndex:
    """Unique edges and the edges of every cell.

    edges : (E, 2) int64, sorted node pairs (edges[:, 0] < edges[:, 1]).
    cell_edges : tuple of (n_b, e_t) int64 per cell block: edge id of each local edge.
    """

    edges: np.ndarray
    cell_edges: tuple


def _blocks_tuple(mesh, local):
    """The non-empty cell blocks as the compiled tables take them:
    (datas, locals, blocks) with datas a tuple of (n_b, nv_b) int64
    C-contiguous node arrays, locals a tuple of ``local(b)`` as (l_b, k)
    int64 arrays, blocks the list of (block index, block)."""
    sel = [(bi, b) for bi, b in enumerate(mesh.cells) if len(b) and len(local(b))]
    datas = tuple(np.ascontiguousarray(b.data, dtype=np.int64) for _, b in sel)
    locs = tuple(np.ascontiguousarray(local(b), dtype=np.int64) for _, b in sel)
    return datas, locs, sel


def edge_index(mesh) -> EdgeIndex:
    """Unique edges of the volume cells (cached)."""

    def build():
        # one compiled pass: the cell edges bucketed by their smaller node,
        # the distinct larger nodes of each bucket found by a stamp array and
        # numbered (the sorted unique rows and the inverse of unique_rows on
        # the sorted node pairs; the key-column build in
        # tests/reference/topology.py)
        hi = max(int(mesh.n_points), 1)
        sizes = [(len(b), len(C.EDGES[b.type])) for b in mesh.cells]
        m = int(sum(n * ne for n, ne in sizes))
        datas, locs, sel = _blocks_tuple(mesh, lambda b: C.EDGES[b.type])
        if not datas:
            uniq, inv = np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
        else:
            ro = np.concatenate([[0], np.cumsum([n * ne for n, ne in sizes])]).astype(np.int64)
            offs = np.array([ro[bi] for bi, _ in sel], np.int64)
            it = np.int32 if max(m, hi) < 2**31 - 1 else np.int64
            uniq, inv = _topology_jit.edge_table(datas, locs, offs, hi, np.empty(m, it), np.empty(m, it))
        ce, o = [], 0
        for n, ne in sizes:
            ce.append(inv[o : o + n * ne].reshape(n, ne))
            o += n * ne
        return EdgeIndex(uniq, tuple(ce))

    return _cached(mesh, "edge_index", build)


def edges(mesh) -> np.ndarray:
    """(E, 2) int64 unique sorted edges."""
    return edge_index(mesh).edges


def cell_offsets(mesh) -> np.ndarray:
    """(n_blocks + 1,) start of each block in the global cell index."""
    return np.concatenate([[0], np.cumsum([len(b) for b in mesh.cells])]).astype(np.int64)


def point_cells(mesh) -> sp.csr_matrix:
    """(N, n_cells) CSR incidence: entry (i, c) = 1 when point i is a node of cell c."""

    def build():
        # the transpose (cells x points) is a CSR by construction; its
        # transpose-conversion (a linear counting sort) gives rows with sorted
        # column indices, the canonical matrix scipy builds from COO triplets
        n_cells = sum(len(b) for b in mesh.cells)
        idx = [b.data.ravel() for b in mesh.cells if len(b)]
        kk = [np.full(len(b), b.data.shape[1], np.int64) for b in mesh.cells if len(b)]
        nnz = int(sum(len(i) for i in idx))
        itype = np.int32 if max(nnz, n_cells, mesh.n_points) < 2**31 - 1 else np.int64
        ind = np.concatenate(idx).astype(itype) if idx else np.zeros(0, itype)
        ptr = np.zeros(n_cells + 1, itype)
        if kk:
            np.cumsum(np.concatenate(kk), out=ptr[1:])
        Pt = sp.csr_matrix((np.ones(nnz, np.int8), ind, ptr), shape=(n_cells, mesh.n_points))
        P = Pt.T.tocsr()
        P.has_sorted_indices = True
        ii, pp = P.indices, P.indptr
        if len(ii) > 1:  # repeated node in a cell: sum the duplicates like COO does
            same = ii[1:] == ii[:-1]
            same[pp[1:-1][(pp[1:-1] > 0) & (pp[1:-1] < len(ii))] - 1] = False
            if same.any():
                P.sum_duplicates()
        return P

    return _cached(mesh, "point_cells", build)


def point_adjacency(mesh) -> sp.csr_matrix:
    """(N, N) symmetric CSR adjacency of points through cell edges."""

    def build():
        e = edges(mesh)
        n = mesh.n_points
        A = sp.coo_matrix((np.ones(2 * len(e), np.int8), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
        return A.tocsr()

    return _cached(mesh, "point_adjacency", build)


@dataclass(frozen=True)
class FaceIndex:
    """Unique faces (cell facets: edges in 2D, triangles/quads in 3D).

    faces : dict face-size -> (F_k, k) int64 node lists in the orientation of
        their first cell (outward for that cell).
    sorted_faces : dict face-size -> (F_k, k) int64 sorted node lists (keys).
    count : dict face-size -> (F_k,) number of cells sharing the face (1 = boundary).
    owner : dict face-size -> (F_k,) global index of the first cell having the face.
    """

    faces: dict
    sorted_faces: dict
    count: dict
    owner: dict


def _edge_faces(mesh) -> bool:
    """True when every block's faces are its edges, in the same order (2D cells)."""
    for b in mesh.cells:
        F = C.FACES.get(b.type)
        if F is None or b.dim != 2 or not np.array_equal(np.asarray(F), C.EDGES[b.type]):
            return False
    return len(mesh.cells) > 0


def _face_index_from_edges(mesh) -> FaceIndex:
    """2D: the faces are the edges; their grouping is the edge index's (the
    same sorted unique rows), first occurrences taken face-major per block as
    the general build orders its rows."""
    ei = edge_index(mesh)
    E = len(ei.edges)
    off = cell_offsets(mesh)
    seen = np.zeros(E, bool)
    faces = np.empty((E, 2), np.int64)
    owner = np.empty(E, np.int64)
    cnt = np.zeros(E, np.int64)
    for bi, (b, ce) in enumerate(zip(mesh.cells, ei.cell_edges)):
        if not len(b):
            continue
        ce = np.ascontiguousarray(ce, dtype=np.int64)
        _topology_jit.face_firsts(ce, np.ascontiguousarray(b.data), np.ascontiguousarray(C.EDGES[b.type], dtype=np.int64),
                      int(off[bi]), seen, faces, owner)
        cnt += np.bincount(ce.ravel(), minlength=E)
    return FaceIndex({2: faces}, {2: ei.edges.copy()}, {2: cnt}, {2: owner})


def face_index(mesh) -> FaceIndex:
    """Unique faces of the volume cells with their cell counts (cached)."""

    def build():
        if _edge_faces(mesh):
            return _face_index_from_edges(mesh)
        # one compiled pass per block and face size writes the sorted rows'
        # grouping keys (the rows in the order of concatenating
        # ``b.data[:, f]`` block by block, face by face); the stable counting
        # sort of _group_rows groups them: the same unique rows, first
        # occurrences and counts as _group_rows on the sorted rows. The
        # oriented rows and owners are read back for the first occurrences only
        hi = max(int(mesh.n_points), 1)
        off = cell_offsets(mesh)
        plan: dict[int, list] = {}
        for bi, b in enumerate(mesh.cells):
            by_k: dict[int, list] = {}
            for f in C.FACES[b.type]:
                by_k.setdefault(len(f), []).append(list(f))
            for k, fl in by_k.items():
                plan.setdefault(k, []).append((b, np.array(fl, dtype=np.int64), int(off[bi])))
        faces, sfaces, count, owner = {}, {}, {}, {}
        for k in plan:  # sizes in order of first appearance, as before
            m = int(sum(len(b) * len(F) for b, F, _ in plan[k]))
            it = np.int32 if max(m, hi) < 2**31 - 1 else np.int64
            c0 = np.empty(m, it)
            k1 = np.empty(m, it if k == 2 else np.int64)
            k2 = np.empty(m if k == 4 else 0, it)
            o = 0
            for b, F, g0 in plan[k]:
                _topology_jit.face_key_cols(np.ascontiguousarray(b.data), F, o, hi, c0, k1, k2)
                o += len(b) * len(F)
            order, inv, starts = _topology_jit.lex_group(c0, k1, k2, hi)
            first = order[starts[:-1]].astype(np.int64)
            u = _topology_jit.face_sorted_rows(first, c0, k1, k2, hi, k)
            # oriented nodes and owner of every first occurrence: row r of a
            # block's range is face (r - o) // n of cell (r - o) % n
            fk = np.empty((len(first), k), np.int64)
            ow = np.empty(len(first), np.int64)
            o = 0
            for b, F, g0 in plan[k]:
                if len(b):
                    _topology_jit.face_rows(first, np.ascontiguousarray(b.data), F, o, g0, fk, ow)
                o += len(b) * len(F)
            faces[k] = fk
            sfaces[k] = u
            count[k] = np.diff(starts)
            owner[k] = ow
        return FaceIndex(faces, sfaces, count, owner)

    return _cached(mesh, "face_index", build)


def boundary_faces(mesh) -> dict:
    """dict face-size -> (F_k, k) outward boundary faces (faces of exactly one cell)."""
    def build():
        fi = face_index(mesh)
        return {k: fi.faces[k][fi.count[k] == 1] for k in fi.faces}

    # cached; a new dict each call (the arrays are shared, read them only)
    return dict(_cached(mesh, "boundary_faces", build))


def boundary_points(mesh) -> np.ndarray:
    """(N,) bool: points on a boundary face of the volume cells."""

    def build():
        m = np.zeros(mesh.n_points, bool)
        for f in boundary_faces(mesh).values():
            m[f.ravel()] = True
        return m

    return _cached(mesh, "boundary_points", build)


def nonconforming_faces(mesh) -> int:
    """Number of faces shared by more than two cells, plus (3D) boundary
    triangles lying inside a boundary quad (a hanging hybrid interface)."""
    fi = face_index(mesh)
    bad = sum(int((c > 2).sum()) for c in fi.count.values())
    if mesh.dim == 3 and 3 in fi.faces and 4 in fi.faces:
        bt = fi.sorted_faces[3][fi.count[3] == 1]
        bq = fi.sorted_faces[4][fi.count[4] == 1]
        if len(bt) and len(bq):
            # a triangle is inside a quad when its 3 nodes are 3 of the quad's 4
            trip = np.concatenate([bq[:, [0, 1, 2]], bq[:, [0, 1, 3]], bq[:, [0, 2, 3]], bq[:, [1, 2, 3]]])
            u, inv, cnt = unique_rows(np.concatenate([bt, trip]))
            hit = cnt[inv[: len(bt)]] > 1
            bad += int(hit.sum())
    return bad


def facet_keys(mesh):
    """Sorted node lists of the tagged boundary facets, per facet size:
    dict k -> ((F_k, k) sorted nodes, (F_k,) zone id)."""
    out: dict[int, tuple[list, list]] = {}
    for b, z in zip(mesh.facets, mesh.facet_zone):
        k = b.data.shape[1]
        out.setdefault(k, ([], []))
        out[k][0].append(np.sort(b.data, axis=1))
        out[k][1].append(z)
    return {k: (np.concatenate(v[0]), np.concatenate(v[1])) for k, v in out.items()}


def point_zones(mesh) -> sp.csr_matrix:
    """(N, n_zone_ids) CSR: entry (i, j) = 1 when point i lies on a facet of
    boundary zone ``mesh.zones``-index j (the column is the position of the zone
    in ``mesh.zones``)."""

    def build():
        pos = {z.id: j for j, z in enumerate(mesh.zones)}
        rows, cols = [], []
        for b, z in zip(mesh.facets, mesh.facet_zone):
            if not len(b):
                continue
            zp = np.vectorize(pos.get, otypes=[np.int64])(z) if len(z) else z
            rows.append(b.data.ravel())
            cols.append(np.repeat(zp, b.data.shape[1]))
        n = mesh.n_points
        if not rows:
            return sp.csr_matrix((n, len(mesh.zones)), dtype=np.int8)
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        M = sp.csr_matrix((np.ones(len(r), np.int8), (r, c)), shape=(n, len(mesh.zones)))
        M.data[:] = 1
        return M

    return _cached(mesh, "point_zones", build)
