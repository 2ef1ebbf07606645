"""The comparison measures: one implementation, applied to every tool's output.

Surfaces are ``points (N, 3) float64`` plus ``faces`` = dict
``{'triangle': (F3, 3) int64, 'quad': (F4, 4) int64}``. Quads are split along
their (0, 2) diagonal wherever a triangle is needed (distances, normals,
sampling); angles are measured on the quads' own four corners.

All distances are *exact* point-to-triangle (or point-to-segment) distances.
The candidate search goes through a ``cKDTree`` of triangle centroids: with
``r_t`` the largest centroid-to-corner distance of triangle ``t``, every
triangle not among a point's ``k`` nearest centroids is at distance
``>= d_k - r_max``, so the search widens ``k`` until ``d_k - r_max`` exceeds the
best exact distance found. Triangles much larger than the median (which would
inflate ``r_max``) are tested against every point directly.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "triangulate",
    "closest_point_triangle",
    "point_segment_distance",
    "distance_to_surface",
    "sample_surface",
    "hausdorff",
    "corner_angles",
    "min_angles",
    "edge_table",
    "nonmanifold_edges",
    "border_edges",
    "feature_edges",
    "feature_kept",
    "border_length",
    "flipped_faces",
    "bbox_diagonal",
    "measure_all",
]

_EMPTY3 = np.zeros((0, 3), np.int64)
_EMPTY4 = np.zeros((0, 4), np.int64)


def _faces(faces) -> dict:
    if isinstance(faces, np.ndarray):
        faces = {"triangle": faces} if faces.shape[1] == 3 else {"quad": faces}
    return {"triangle": np.asarray(faces.get("triangle", _EMPTY3), np.int64).reshape(-1, 3),
            "quad": np.asarray(faces.get("quad", _EMPTY4), np.int64).reshape(-1, 4)}


def triangulate(faces) -> np.ndarray:
    """(T, 3) int64: triangles as given, then each quad as (0,1,2), (0,2,3)."""
    f = _faces(faces)
    q = f["quad"]
    return np.concatenate([f["triangle"], q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def point_segment_distance(p, a, b) -> np.ndarray:
    """(M,) distances of points p (M, 3) to segments [a, b] (M, 3) each."""
    ab = b - a
    L2 = _dot(ab, ab)
    t = np.clip(_dot(p - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def closest_point_triangle(p, a, b, c) -> np.ndarray:
    """(M, 3) closest points on triangles (a, b, c) to points p, all (M, 3).

    Region tests on the barycentric side conditions (vertex, edge, interior
    Voronoi regions), first match wins; degenerate triangles fall back to the
    closest of their three edges."""
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        out = a + ab * (vb / den)[:, None] + ac * (vc / den)[:, None]  # interior
        e_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        e_ac = d2 / (d2 - d6)
        e_ab = d1 / (d1 - d3)
    regions = [  # reverse priority: later assignments win
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), lambda: b + e_bc[:, None] * (c - b)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), lambda: a + e_ac[:, None] * ac),
        ((d6 >= 0) & (d5 <= d6), lambda: c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), lambda: a + e_ab[:, None] * ab),
        ((d3 >= 0) & (d4 <= d3), lambda: b),
        ((d1 <= 0) & (d2 <= 0), lambda: a),
    ]
    for mask, val in regions:
        if mask.any():
            v = val()
            out[mask] = v[mask]
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():  # degenerate (zero-area) triangle: closest of its edges
        pb, ab_, bb, cb = p[bad], a[bad], b[bad], c[bad]
        cand = []
        for u, w in ((ab_, bb), (bb, cb), (cb, ab_)):
            uw = w - u
            L2 = _dot(uw, uw)
            t = np.clip(_dot(pb - u, uw) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
            cand.append(u + t[:, None] * uw)
        cand = np.stack(cand)  # (3, m, 3)
        k = np.argmin(np.linalg.norm(cand - pb[None], axis=2), axis=0)
        out[bad] = cand[k, np.arange(len(k))]
    return out


def _pair_dist(q, P, T, t):
    """Exact distances of points q (m, 3) to triangles t (m,) of (P, T): (m,)."""
    tt = T[t]
    cp = closest_point_triangle(q, P[tt[:, 0]], P[tt[:, 1]], P[tt[:, 2]])
    return np.linalg.norm(q - cp, axis=1)


def _split_big(P, T, r, thr):
    """Midpoint-subdivide triangles whose centroid radius exceeds ``thr`` (search
    only). Returns points (N', 3), pieces (T', 3), owner (T',) original index."""
    lev = np.zeros(len(T), np.int64)
    big = r > thr
    lev[big] = np.ceil(np.log2(r[big] / thr)).astype(np.int64)
    lev = np.minimum(lev, 6)
    Ps, Ts, Os = [P], [T[lev == 0]], [np.flatnonzero(lev == 0)]
    n = len(P)
    for L in np.unique(lev[lev > 0]):
        ids = np.flatnonzero(lev == L)
        # barycentric grid of 2^L subdivisions: points (i, j) with i + j <= m
        m = 2 ** int(L)
        ii, jj = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
        keep = ii + jj <= m
        ii, jj = ii[keep], jj[keep]
        g = np.full((m + 1, m + 1), -1, np.int64)
        g[ii, jj] = np.arange(len(ii))
        up = (ii + jj < m)
        i0, j0 = ii[up], jj[up]
        sub = [np.stack([g[i0, j0], g[i0 + 1, j0], g[i0, j0 + 1]], 1)]
        dn = (ii + jj < m - 1)
        i1, j1 = ii[dn], jj[dn]
        sub.append(np.stack([g[i1 + 1, j1], g[i1 + 1, j1 + 1], g[i1, j1 + 1]], 1))
        sub = np.concatenate(sub)  # (4^L, 3) local grid indices
        a, b, c = P[T[ids, 0]], P[T[ids, 1]], P[T[ids, 2]]
        u, v = ii / m, jj / m
        pts = a[:, None] + u[None, :, None] * (b - a)[:, None] + v[None, :, None] * (c - a)[:, None]
        Ps.append(pts.reshape(-1, 3))
        Ts.append((n + np.arange(len(ids))[:, None, None] * len(ii) + sub[None]).reshape(-1, 3))
        Os.append(np.repeat(ids, len(sub)))
        n += len(ids) * len(ii)
    return np.concatenate(Ps), np.concatenate(Ts), np.concatenate(Os)


def distance_to_surface(query, points, tris, *, chunk: int = 100_000):
    """Exact distance from each query point to a triangle soup.

    Parameters
    ----------
    query : (M, 3) float64
    points : (N, 3) float64; tris : (T, 3) int64

    Returns
    -------
    dist : (M,) float64, nearest : (M,) int64 index of a closest triangle

    Search: cKDTree of centroids; the lower bound ``|q - c_t| - r_t`` skips
    exact tests and ends the widening (``d_k - r_max >= best``). Triangles much
    larger than the median are subdivided for the search (the distance to a
    triangle is the smallest distance to its pieces, so it stays exact)."""
    Q = np.asarray(query, np.float64)
    P = np.asarray(points, np.float64)
    T = np.asarray(tris, np.int64).reshape(-1, 3)
    M = len(Q)
    dist = np.full(M, np.inf)
    near = np.zeros(M, np.int64)
    if M == 0 or len(T) == 0:
        return dist, near
    cen = P[T].mean(axis=1)
    r = np.linalg.norm(P[T] - cen[:, None, :], axis=2).max(axis=1)
    thr = 2.0 * float(np.median(r))
    owner = np.arange(len(T))
    if thr > 0 and (r > thr).any():
        P, T, owner = _split_big(P, T, r, thr)
        cen = P[T].mean(axis=1)
        r = np.linalg.norm(P[T] - cen[:, None, :], axis=2).max(axis=1)
    tree = cKDTree(cen)
    rmax = float(r.max())
    nt = len(T)
    for s in range(0, M, chunk):
        q = Q[s:s + chunk]
        d = np.full(len(q), np.inf)
        nb = np.zeros(len(q), np.int64)
        todo = np.arange(len(q))
        k = min(16, nt)
        while len(todo):
            dc, ic = tree.query(q[todo], k=k)
            dc, ic = dc.reshape(len(todo), k), ic.reshape(len(todo), k)
            vals = np.full((len(todo), k), np.inf)
            vals[:, :2] = _pair_dist(np.repeat(q[todo], min(2, k), axis=0), P, T,
                                     ic[:, :2].ravel()).reshape(len(todo), -1)
            ub = np.minimum(vals[:, :2].min(axis=1), d[todo])
            m = (dc - r[ic] < ub[:, None])
            m[:, :2] = False
            rr, cc = np.nonzero(m)
            if len(rr):
                vals[rr, cc] = _pair_dist(q[todo[rr]], P, T, ic[rr, cc])
            j = np.argmin(vals, axis=1)
            best = vals[np.arange(len(todo)), j]
            upd = best < d[todo]
            d[todo[upd]] = best[upd]
            nb[todo[upd]] = ic[upd, j[upd]]
            if k == nt:
                break
            todo = todo[dc[:, -1] - rmax < d[todo]]
            k = min(4 * k, nt)
        dist[s:s + chunk] = d
        near[s:s + chunk] = owner[nb]
    return dist, near


def sample_surface(points, tris, n: int, *, seed: int = 0) -> np.ndarray:
    """(n + N_used, 3): ``n`` area-weighted uniform samples on the triangles plus
    the vertices used by them (deterministic for a given ``seed``)."""
    P = np.asarray(points, np.float64)
    T = np.asarray(tris, np.int64).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    verts = P[np.unique(T)]
    if n <= 0 or area.sum() <= 0:
        return verts
    t = rng.choice(len(T), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    s = a[t] + u[:, None] * (b[t] - a[t]) + v[:, None] * (c[t] - a[t])
    return np.concatenate([s, verts])


def bbox_diagonal(points) -> float:
    P = np.asarray(points, np.float64)
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))


def hausdorff(points_a, faces_a, points_b, faces_b, *, n_samples: int = 50_000, seed: int = 0,
              diagonal: float | None = None) -> tuple[float, float]:
    """Symmetric sampled Hausdorff distance between surfaces A and B.

    Samples ``n_samples`` area-weighted points (plus the vertices) on each
    surface and takes exact distances to the other surface.

    Returns
    -------
    (max, mean) relative to ``diagonal`` (default: A's bounding-box diagonal).
    ``max`` = the largest distance in either direction; ``mean`` = the mean of
    the two directions' mean distances."""
    Ta, Tb = triangulate(faces_a), triangulate(faces_b)
    diag = bbox_diagonal(points_a) if diagonal is None else float(diagonal)
    diag = diag if diag > 0 else 1.0
    sa = sample_surface(points_a, Ta, n_samples, seed=seed)
    sb = sample_surface(points_b, Tb, n_samples, seed=seed + 1)
    dab, _ = distance_to_surface(sa, points_b, Tb)
    dba, _ = distance_to_surface(sb, points_a, Ta)
    return float(max(dab.max(), dba.max()) / diag), float(0.5 * (dab.mean() + dba.mean()) / diag)


def corner_angles(points, poly) -> np.ndarray:
    """(F, k) interior corner angles in degrees of polygons poly (F, k)."""
    p = np.asarray(points, np.float64)[np.asarray(poly, np.int64)]
    prev = np.roll(p, 1, axis=1) - p
    nxt = np.roll(p, -1, axis=1) - p
    cr = np.linalg.norm(np.cross(prev, nxt), axis=2)
    return np.degrees(np.arctan2(cr, np.einsum("fki,fki->fk", prev, nxt)))


def min_angles(points, faces) -> np.ndarray:
    """(F,) smallest corner angle of each face in degrees (triangles, then quads)."""
    f = _faces(faces)
    parts = [corner_angles(points, x).min(axis=1) for x in f.values() if len(x)]
    return np.concatenate(parts) if parts else np.zeros(0)


def edge_table(faces):
    """Undirected polygon edges.

    Returns
    -------
    edges : (E, 2) int64 (sorted endpoints), count : (E,) faces per edge,
    inverse : (S,) edge of each face side, side_face : (S,) face of each side
    (faces numbered triangles first, then quads).
    """
    f = _faces(faces)
    rows, owner, off = [], [], 0
    for x in f.values():
        if len(x):
            k = x.shape[1]
            rows.append(np.stack([x, np.roll(x, -1, axis=1)], axis=2).reshape(-1, 2))
            owner.append(np.repeat(np.arange(off, off + len(x)), k))
        off += len(x)
    if not rows:
        z = np.zeros(0, np.int64)
        return np.zeros((0, 2), np.int64), z, z, z
    e = np.sort(np.concatenate(rows), axis=1)
    n = int(e.max()) + 1
    u, inv, cnt = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True, return_counts=True)
    return np.stack([u // n, u % n], axis=1), cnt, inv.ravel(), np.concatenate(owner)


def nonmanifold_edges(faces) -> int:
    """Number of edges shared by more than two faces."""
    _, c, _, _ = edge_table(faces)
    return int((c > 2).sum())


def border_edges(faces) -> np.ndarray:
    """(B, 2) int64 edges used by exactly one face."""
    e, c, _, _ = edge_table(faces)
    return e[c == 1]


def border_length(points, faces) -> float:
    e = border_edges(faces)
    P = np.asarray(points, np.float64)
    return float(np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1).sum())


def face_normals(points, faces) -> np.ndarray:
    """(F, 3) unit normals (Newell's for quads), triangles then quads."""
    f = _faces(faces)
    P = np.asarray(points, np.float64)
    out = []
    for x in f.values():
        if len(x):
            p = P[x]
            n = np.cross(p, np.roll(p, -1, axis=1)).sum(axis=1)
            out.append(n)
    n = np.concatenate(out) if out else np.zeros((0, 3))
    L = np.linalg.norm(n, axis=1)
    return n / np.where(L > 0, L, 1.0)[:, None]


def feature_edges(points, faces, *, angle_deg: float = 60.0) -> np.ndarray:
    """(K, 2) int64 manifold edges whose dihedral angle (between the normals of
    their two faces) exceeds ``angle_deg``."""
    e, c, inv, owner = edge_table(faces)
    if len(e) == 0:
        return e
    n = face_normals(points, faces)
    order = np.argsort(inv, kind="stable")
    start = np.concatenate([[0], np.cumsum(c)[:-1]])
    two = np.flatnonzero(c == 2)
    f0 = owner[order[start[two]]]
    f1 = owner[order[start[two] + 1]]
    cosang = np.einsum("ij,ij->i", n[f0], n[f1])
    return e[two[cosang < np.cos(np.radians(angle_deg))]]


def _segment_distance(query, P, segs):
    """Exact distance of query points (M, 3) to segments segs (S, 2) of P: (M,)."""
    M = len(query)
    if len(segs) == 0:
        return np.full(M, np.inf)
    a, b = P[segs[:, 0]], P[segs[:, 1]]
    mid = 0.5 * (a + b)
    rmax = float(0.5 * np.linalg.norm(b - a, axis=1).max())
    tree = cKDTree(mid)
    d = np.full(M, np.inf)
    todo = np.arange(M)
    k = min(8, len(segs))
    while len(todo):
        dc, ic = tree.query(query[todo], k=k)
        dc, ic = dc.reshape(len(todo), k), ic.reshape(len(todo), k)
        q = np.repeat(query[todo], k, axis=0)
        dd = point_segment_distance(q, a[ic.ravel()], b[ic.ravel()]).reshape(len(todo), k)
        d[todo] = np.minimum(d[todo], dd.min(axis=1))
        if k == len(segs):
            break
        todo = todo[dc[:, -1] - rmax < d[todo]]
        k = min(2 * k, len(segs))
    return d


def feature_kept(points_in, feats_in, points_out, feats_out, *, tol: float) -> float:
    """Fraction of the input feature-edge length lying within ``tol`` (absolute)
    of the output feature edges (4 samples per input edge, length-weighted).
    1.0 when the input has no feature edges."""
    Pi = np.asarray(points_in, np.float64)
    if len(feats_in) == 0:
        return 1.0
    a, b = Pi[feats_in[:, 0]], Pi[feats_in[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    ts = np.array([0.125, 0.375, 0.625, 0.875])
    q = (a[:, None, :] + ts[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    d = _segment_distance(q, np.asarray(points_out, np.float64), np.asarray(feats_out, np.int64).reshape(-1, 2))
    ok = (d <= tol).reshape(-1, 4).mean(axis=1)
    return float((ok * L).sum() / L.sum()) if L.sum() > 0 else 1.0


def flipped_faces(points_out, faces_out, points_in, faces_in, *, max_deg: float = 90.0) -> int:
    """Output faces whose normal turns by more than ``max_deg`` from the normal of
    the nearest input triangle, at each of four points of the face (centroid and
    three points towards its corners); a face counts only if all four disagree
    (so a face lying across a crease is not taken for a flipped one)."""
    Po = np.asarray(points_out, np.float64)
    Pi = np.asarray(points_in, np.float64)
    Ti = triangulate(faces_in)
    ni = face_normals(Pi, {"triangle": Ti})
    f = _faces(faces_out)
    no = face_normals(Po, f)
    cens = []
    for x in f.values():
        if len(x):
            p = Po[x]
            c = p.mean(axis=1)
            cens.append(np.stack([c] + [0.5 * (c + p[:, j]) for j in range(3)], axis=1))
    if not cens:
        return 0
    S = np.concatenate(cens)  # (F, 4, 3)
    _, near = distance_to_surface(S.reshape(-1, 3), Pi, Ti)
    dots = np.einsum("fki,fi->fk", ni[near].reshape(len(S), 4, 3), no)
    return int((dots < np.cos(np.radians(max_deg))).all(axis=1).sum())


def measure_all(points_in, faces_in, points_out, faces_out, *, n_samples: int = 50_000,
                feature_angle: float = 60.0, feature_tol: float = 5e-3, seed: int = 0,
                cache: dict | None = None) -> dict:
    """Every comparison measure of an output surface against its input.

    Returns a dict with ``faces``, ``triangles``, ``quads``, ``points``,
    ``hausdorff_max``, ``hausdorff_mean`` (relative to the input bounding-box
    diagonal), ``min_angle_deg``, ``frac_angle_below_10`` (fraction of faces),
    ``quad_fraction``, ``border_length_ratio`` (output / input border length;
    for a closed input 1 + output border length / diagonal, so a new hole shows
    as > 1), ``feature_kept`` (fraction of input feature-edge length within
    ``feature_tol`` x diagonal of an output feature edge), ``flipped_faces``,
    ``nonmanifold_edges``. ``cache`` (optional dict) keeps input-side data
    between calls with the same input."""
    Pi = np.asarray(points_in, np.float64)
    Po = np.asarray(points_out, np.float64)
    fi, fo = _faces(faces_in), _faces(faces_out)
    cache = {} if cache is None else cache
    if "diag" not in cache:
        cache["diag"] = bbox_diagonal(Pi)
        cache["border"] = border_length(Pi, fi)
        cache["feats"] = feature_edges(Pi, fi, angle_deg=feature_angle)
    diag = cache["diag"] if cache["diag"] > 0 else 1.0
    nt, nq = len(fo["triangle"]), len(fo["quad"])
    nf = nt + nq
    ang = min_angles(Po, fo)
    hmax, hmean = hausdorff(Pi, fi, Po, fo, n_samples=n_samples, seed=seed, diagonal=diag)
    bo = border_length(Po, fo)
    bi = cache["border"]
    fk = feature_kept(Pi, cache["feats"], Po, feature_edges(Po, fo, angle_deg=feature_angle),
                      tol=feature_tol * diag)
    return {
        "faces": int(nf),
        "triangles": int(nt),
        "quads": int(nq),
        "points": int(len(np.unique(np.concatenate([fo["triangle"].ravel(), fo["quad"].ravel()])))),
        "hausdorff_max": hmax,
        "hausdorff_mean": hmean,
        "min_angle_deg": float(ang.min()) if len(ang) else 0.0,
        "frac_angle_below_10": float(np.mean(ang < 10.0)) if len(ang) else 0.0,
        "quad_fraction": float(nq / nf) if nf else 0.0,
        "border_length_ratio": float(bo / bi) if bi > 0 else float(1.0 + bo / diag),
        "feature_kept": fk,
        "flipped_faces": flipped_faces(Po, fo, Pi, fi),
        "nonmanifold_edges": nonmanifold_edges(fo),
    }
