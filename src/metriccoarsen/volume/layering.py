"""Anisotropy classes and boundary-layer / wake layering (paper: "Mesh
Layering", Table 1).

Every step is a graph sweep over the point adjacency (CSR rows of the current
front only); the Python loops run over layers and sweeps, never over points.

Table 1 of the paper, as implemented here:

1. *Stretched points*: ``anisotropic = h_max / h_min > threshold`` (analysis).
2. *Seeds* (layer 1): on each boundary zone, the points that are anisotropic and
   whose small-size direction is normal to the wall (every incident facet edge
   makes ``|cos| < 0.5`` with the h_min direction) are candidates; every
   connected piece of a zone (through facet edges) whose points are at least
   half candidates is a wall, and all its points are seeds. Several walls
   (multi-element airfoils) give several seeded pieces. A far field or a
   symmetry plane crossed by the boundary layer is not a wall: there the h_min
   direction lies in the boundary.
3. *Initial layering*: a breadth-first sweep from the seeds. ``dist`` is the
   plain graph distance to the seeds (+1), the layer index; a point joins the
   layering at ``dist = k + 1`` when an *anisotropic* layered point at
   ``dist = k`` reaches it through an edge *aligned* with its h_min direction —
   cosine measured in the source point's metric space,
   ``|x.v_min| / h_min / |x|_M > cos_threshold`` (default 0.8; in metric space a
   normal edge of a stretched quad or an offset edge of a stretched-triangle
   layer scores ~0.9-1, an along-layer edge ~0) — and, if the target is
   anisotropic too, its h_min direction is within ~45 degrees of the source's
   (``|v_min . v_min'| > 0.7``; this stops the sweep from turning into the wake,
   whose thin direction is perpendicular). An isotropic target joins but does not
   propagate ("one step beyond").
4. *Remove discrete layers*: a layer index held by fewer than
   ``min_layer_fraction`` x (number of seeds) points is dropped, and then, sweep by
   sweep, every point of layer k > 1 without a neighbour in layer k - 1.
5. *Correction (complete the rings)*: an unlayered point at ``dist = i``, i within
   the detected layers, adjacent to a point of layer i - 1, joins layer i
   (repeated until no change): isotropic points of the trailing-edge fan or a
   corner complete their ring.
6. *Re-seed for the wake*: the anisotropic points still unlayered form
   connected components (through edges); in each component of at least
   ``min_wake_points`` points the seeds are the points whose h_min is not larger
   (within 1e-3, relative) than that of any aligned neighbour in the component:
   the wake centreline, where the wake's thin cells are thinnest.
7. *Layer the wake* from these seeds as in step 3 (restricted to unlayered
   points), layer 1 on the centreline.
8. *Cleanup again* (step 4, relative to the wake seed count).

Anisotropy classes: see :func:`aniso_classes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from . import _layering_jit
from ..model import cells as C
from ..model import topology as T
from ..model.errors import ParameterError

DEFAULT_ANISO_THRESHOLD = 4.0


# ------------------------------------------------------------------ classes
def aniso_classes(ratio: np.ndarray, *, threshold: float = DEFAULT_ANISO_THRESHOLD, n_classes: int = 3,
                  edges: np.ndarray | None = None):
    """Anisotropy classes C1..Cn of the stretching ratio ``r = h_max / h_min``.

    Class 1 holds the isotropic points (``r <= threshold``) and, when
    ``n_classes == 1``, everything. Classes 2..n are ``n - 1`` log-spaced bins of
    r between ``threshold`` and the largest ratio of the mesh: bin edges
    ``edges[k] = threshold * (r_max / threshold) ** ((k - 1) / (n - 1))`` for
    k = 1..n, ``edges[0] = 1`` (class c holds ``edges[c-1] < r <= edges[c]``, the
    maximum in class n). Pass the ``edges`` of a finer level to classify a
    coarser mesh on the same scale (ratios above the last edge go to class n).

    Parameters
    ----------
    ratio : (N,) float64 >= 1.
    threshold, n_classes : as in :func:`metriccoarsen.volume.analysis.analyse`.
    edges : (n_classes + 1,) optional bin edges.

    Returns
    -------
    cls : (N,) int64 in 1..n_classes (1 least stretched).
    edges : (n_classes + 1,) float64 bin edges used.
    """
    r = np.asarray(ratio, dtype=np.float64)
    n = int(n_classes)
    if edges is None:
        rmax = float(r.max()) if r.size else threshold
        rmax = max(rmax, threshold * (1 + 1e-12))
        edges = np.empty(n + 1)
        edges[0] = 1.0
        if n == 1:
            edges[1] = rmax
        else:
            edges[1:] = threshold * (rmax / threshold) ** (np.arange(n) / (n - 1))
            edges[1] = threshold
    edges = np.asarray(edges, np.float64)
    cls = np.searchsorted(edges[1:-1], r, side="left") + 1
    return np.clip(cls, 1, n).astype(np.int64), edges


# ------------------------------------------------------------------ layering
@dataclass(frozen=True)
class Layering:
    """Result of :func:`layer_points`.

    layer : (N,) int64, 1 at the wall (or on the wake centreline), -1 unlayered.
    n_layers : int, number of boundary-layer layer indices (max layer of the
        points layered from the walls).
    seeds : (S,) int64 point ids of the wall seeds (layer 1).
    wake_layer : (N,) bool, points layered by the wake pass.
    wake_seeds : (W,) int64 point ids of the wake seeds.
    """

    layer: np.ndarray
    n_layers: int
    seeds: np.ndarray
    wake_layer: np.ndarray
    wake_seeds: np.ndarray


def _directed(mesh):
    """CSR (N, N) with data = directed-edge id, and (src, dst) of each id."""
    E = T.edges(mesh)
    n = mesh.n_points
    src = np.r_[E[:, 0], E[:, 1]]
    dst = np.r_[E[:, 1], E[:, 0]]
    # E is sorted (E[:, 0] < E[:, 1], lexicographic): the upper triangle is a
    # CSR as it stands, the lower one its transpose (a linear conversion), and
    # their sum merges the sorted rows; the matrix the COO triplets give
    m = len(E)
    if m and bool((E[:, 0] < E[:, 1]).all()):
        # one compiled counting pass (lower neighbours then upper ones per
        # row): the same matrix as the sum below, without the sparse sum
        it = np.int32 if max(2 * m, n + 1) < 2**31 - 1 else np.int64
        indptr = np.empty(n + 1, it)
        indices = np.empty(2 * m, it)
        data = np.empty(2 * m, np.int64)
        _layering_jit.directed_csr(np.ascontiguousarray(E, dtype=np.int64), n, indptr, indices, data)
        A = sp.csr_matrix((data, indices, indptr), shape=(n, n))
        A.has_sorted_indices = True
        return A, src, dst
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(E[:, 0], minlength=n), out=ptr[1:])
    ids = np.arange(1, 2 * m + 1, dtype=np.int64)
    U = sp.csr_matrix((ids[:m], E[:, 1], ptr), shape=(n, n))
    L = sp.csr_matrix((ids[m:], E[:, 1], ptr), shape=(n, n)).T.tocsr()
    A = (U + L).tocsr()
    A.sort_indices()
    return A, src, dst


def _rows(A, ids):
    """(row point, column point, edge id) of the CSR rows ``ids``."""
    ptr = A.indptr
    cnt = ptr[ids + 1] - ptr[ids]
    if cnt.sum() == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    start = np.repeat(ptr[ids] - np.cumsum(np.r_[0, cnt[:-1]]), cnt)
    pos = start + np.arange(int(cnt.sum()))
    return np.repeat(ids, cnt), A.indices[pos].astype(np.int64), A.data[pos] - 1


def _alignment(pts, src, dst, hmin_dir, sizes, V, eids):
    """Metric-space |cos| between edge src->dst and the h_min direction of src."""
    s, t = src[eids], dst[eids]
    x = pts[t] - pts[s]
    Vs = V[s]
    comp = np.einsum("ei,eik->ek", x, Vs) / sizes[s]
    num = np.abs(comp[:, 0])
    den = np.sqrt(np.sum(comp * comp, axis=1))
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def _sweep(A, pts, src, dst, sizes, V, aniso, seeds, allowed, *, cos_threshold, dir_threshold):
    """Steps 3 / 7: breadth-first layering from ``seeds`` over ``allowed`` points.

    ``dist`` = graph distance to the seeds + 1 (plain BFS over all edges). A
    point at ``dist = k + 1`` joins layer k + 1 when an anisotropic point of
    layer k reaches it through an aligned edge (and, for an anisotropic target,
    with a consistent h_min direction). The sweep stops when a level adds no
    member. Returns (layer, dist), (N,) int64 each, -1 unlayered / unreached.
    """
    n = len(pts)
    layer = np.full(n, -1, np.int64)
    dist = np.full(n, -1, np.int64)
    seeds = seeds[allowed[seeds]]
    layer[seeds] = 1
    dist[seeds] = 1
    front = seeds
    k = 1
    vmin = V[:, :, 0]
    while len(front):
        r, c, eid = _rows(A, front)
        new = (dist[c] < 0) & allowed[c]
        if not new.any():
            break
        nxt = np.unique(c[new])
        dist[nxt] = k + 1
        m = new & (layer[r] == k) & aniso[r]
        if m.any():
            rr, cc, ee = r[m], c[m], eid[m]
            ok = _alignment(pts, src, dst, None, sizes, V, ee) > cos_threshold
            same = np.abs(np.sum(vmin[rr] * vmin[cc], axis=1)) > dir_threshold
            ok &= ~aniso[cc] | same
            layer[cc[ok]] = k + 1
        if not (layer[nxt] == k + 1).any():
            break
        front = nxt
        k += 1
    return layer, dist


def _cleanup(A, layer, n_seeds, *, min_layer_fraction, mask=None):
    """Steps 4 / 8: drop sparse layer indices, then points of layer k > 1 with
    no neighbour in layer k - 1 (sweep until stable). ``mask`` limits the
    cleanup to some points (the wake pass)."""
    layer = layer.copy()
    sel = layer > 0 if mask is None else (layer > 0) & mask
    if not sel.any():
        return layer
    cnt = np.bincount(layer[sel])
    sparse_ids = np.flatnonzero((cnt > 0) & (cnt < min_layer_fraction * max(n_seeds, 1)))
    sparse_ids = sparse_ids[sparse_ids > 1]
    if len(sparse_ids):
        drop = sel & np.isin(layer, sparse_ids)
        layer[drop] = -1
    while True:
        sel = (layer > 1) if mask is None else (layer > 1) & mask
        ids = np.flatnonzero(sel)
        if not len(ids):
            break
        r, c, _ = _rows(A, ids)
        has = np.zeros(len(layer), bool)
        hit = layer[c] == layer[r] - 1
        has[r[hit]] = True
        bad = ids[~has[ids]]
        if not len(bad):
            break
        layer[bad] = -1
    return layer


def _complete(A, layer, dist, n_layers):
    """Step 5: an unlayered point at ``dist = i <= n_layers`` next to a point of
    layer i - 1 joins layer i (repeated until no change): completes the rings
    where the sweep missed isotropic points (trailing-edge fans, corners)."""
    layer = layer.copy()
    for _ in range(max(n_layers, 1) + 2):
        cand = np.flatnonzero((layer < 0) & (dist >= 2) & (dist <= n_layers))
        if not len(cand):
            break
        r, c, _ = _rows(A, cand)
        hit = (layer[c] > 0) & (layer[c] == dist[r] - 1)
        join = np.unique(r[hit])
        if not len(join):
            break
        layer[join] = dist[join]
    return layer


def wall_seeds(mesh, sizes, V, aniso, *, walls=None, normal_cos=0.5, min_fraction=0.5) -> np.ndarray:
    """Step 2: seed points (layer 1) on the walls, (S,) int64 sorted.

    ``walls``: optional iterable of boundary zone names taken as walls (all their
    points are seeds, no test); otherwise walls are detected as described in the
    module docstring.
    """
    n = mesh.n_points
    pts = mesh.points[:, : V.shape[1]]
    seeds = np.zeros(n, bool)
    names = None if walls is None else set(walls)
    if names is not None:
        known = {z.name for z in mesh.zones if z.kind == "boundary"}
        missing = names - known
        if missing:
            raise ParameterError(f"walls: unknown boundary zones {sorted(missing)}; known: {sorted(known)}")
    for z in mesh.zones:
        if z.kind != "boundary":
            continue
        if names is not None and z.name not in names:
            continue
        fe = []
        for b, fz in zip(mesh.facets, mesh.facet_zone):
            sel = fz == z.id
            if not sel.any():
                continue
            data = b.data[sel]
            le = C.EDGES[b.type]
            fe.append(data[:, le].reshape(-1, 2))
        if not fe:
            continue
        fe = np.concatenate(fe)
        if names is not None:
            seeds[fe.ravel()] = True
            continue
        # candidates: anisotropic points whose facet edges are all ~normal to v_min
        x = pts[fe[:, 1]] - pts[fe[:, 0]]
        L = np.linalg.norm(x, axis=1)
        L[L == 0] = 1.0
        cmax = np.zeros(n)
        for end in (0, 1):
            p = fe[:, end]
            cs = np.abs(np.sum(x * V[p, :, 0], axis=1)) / L
            np.maximum.at(cmax, p, cs)
        on = np.zeros(n, bool)
        on[fe.ravel()] = True
        cand = on & aniso & (cmax < normal_cos)
        if not cand.any():
            continue
        graph = sp.coo_matrix((np.ones(len(fe)), (fe[:, 0], fe[:, 1])), shape=(n, n))
        ncomp, lab = csgraph.connected_components(graph, directed=False)
        lab_on = lab[on]
        tot = np.bincount(lab_on, minlength=ncomp)
        good = np.bincount(lab[cand], minlength=ncomp)
        wall = (tot > 0) & (good >= min_fraction * np.maximum(tot, 1))
        seeds[on & wall[lab]] = True
    return np.flatnonzero(seeds)


def layer_points(mesh, sizes, directions, anisotropic, *, walls=None, cos_threshold: float = 0.8,
                 dir_threshold: float = 0.7, min_layer_fraction: float = 0.05,
                 min_wake_points: int = 10, wake: bool = True) -> Layering:
    """Boundary-layer and wake layering, the 8 steps of the paper's Table 1
    (see the module docstring).

    Parameters
    ----------
    mesh : HybridMesh
    sizes : (N, d) float64 ascending sizes of the point metric.
    directions : (N, d, d) float64 unit directions as columns (column 0 = h_min).
    anisotropic : (N,) bool.
    walls : optional boundary zone names to use as walls (default: detected).
    cos_threshold : metric-space alignment bound of step 3 (0 < . < 1).
    dir_threshold : |cos| bound between the h_min directions of neighbours.
    min_layer_fraction : step 4, layers held by fewer points than this fraction
        of the seeds are removed.
    min_wake_points : smallest unlayered anisotropic component layered as a wake.
    wake : run steps 6-8.

    Returns
    -------
    Layering
    """
    for name, v in (("cos_threshold", cos_threshold), ("dir_threshold", dir_threshold)):
        if not 0 < float(v) < 1:
            raise ParameterError(f"{name} must be in (0, 1), got {v}")
    n = mesh.n_points
    sizes = np.asarray(sizes, np.float64)
    V = np.asarray(directions, np.float64)
    aniso = np.asarray(anisotropic, bool)
    pts = np.ascontiguousarray(mesh.points[:, : V.shape[1]])
    A, src, dst = _directed(mesh)
    kw = dict(cos_threshold=cos_threshold, dir_threshold=dir_threshold)

    # 1-3
    seeds = wall_seeds(mesh, sizes, V, aniso, walls=walls)
    everywhere = np.ones(n, bool)
    if len(seeds):
        layer, dist = _sweep(A, pts, src, dst, sizes, V, aniso, seeds, everywhere, **kw)
        # 4
        layer = _cleanup(A, layer, len(seeds), min_layer_fraction=min_layer_fraction)
        # 5: complete the rings within the detected layers
        n_bl = int(layer.max()) if (layer > 0).any() else 0
        layer = _complete(A, layer, dist, n_bl)
        layer = _cleanup(A, layer, len(seeds), min_layer_fraction=min_layer_fraction)
    else:
        layer = np.full(n, -1, np.int64)
    n_layers = int(layer.max()) if (layer > 0).any() else 0

    wake_mask = np.zeros(n, bool)
    wseeds = np.zeros(0, np.int64)
    if wake:
        # 6: re-seed on the centreline of each unlayered anisotropic component
        free = aniso & (layer < 0)
        if free.sum() >= min_wake_points:
            ids = np.flatnonzero(free)
            r, c, eid = _rows(A, ids)
            inside = free[c]
            r, c, eid = r[inside], c[inside], eid[inside]
            graph = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n))
            ncomp, lab = csgraph.connected_components(graph, directed=False)
            size = np.bincount(lab[ids], minlength=ncomp)
            big = free & (size[lab] >= min_wake_points)
            al = _alignment(pts, src, dst, None, sizes, V, eid) > cos_threshold
            # a point is a seed when no aligned neighbour in its component is thinner
            hmin = sizes[:, 0]
            thinner = al & (hmin[c] < hmin[r] * (1 - 1e-3))
            has_thinner = np.zeros(n, bool)
            has_thinner[r[thinner]] = True
            wseeds = np.flatnonzero(big & ~has_thinner)
            if len(wseeds):
                allowed = layer < 0
                # 7
                wl, _ = _sweep(A, pts, src, dst, sizes, V, aniso, wseeds, allowed, **kw)
                wl[~allowed] = -1
                # 8
                wmask = wl > 0
                wl = _cleanup(A, wl, len(wseeds), min_layer_fraction=min_layer_fraction, mask=wmask)
                wake_mask = wl > 0
                layer = np.where(wake_mask, wl, layer)
    return Layering(layer=layer, n_layers=n_layers, seeds=seeds, wake_layer=wake_mask,
                    wake_seeds=wseeds)
