"""The compiled paths of the sheet policy (metriccoarsen.volume._sheets_jit) give the
same answers as the numpy / scipy formulations they replace.

The reference functions below are the former implementation of
metriccoarsen.volume.sheets (packed-key ``searchsorted`` edge lookups, scipy
``connected_components`` over the end links, ``np.unique`` class and piece
numbering, sort-based duplicate detection, sparse piece-point products),
kept here to pin the fast path: every kernel is compared on random inputs,
and ``plan_sheets`` as a whole on meshes with hexahedra, wedges, pyramids
(including a pyramid slot), tetrahedra, quads and triangles, with edge masks,
``active``, ``protect`` and metrics.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from metriccoarsen.volume import _sheets_jit as K
from metriccoarsen.volume import selection as S
from metriccoarsen.volume import sheets as SH
from metriccoarsen.model import topology as T
from metriccoarsen.volume.default_mesh import naca0012, structured_hybrid
from metriccoarsen.model.mesh import HybridMesh, Zone
from metriccoarsen.volume.selection import Candidates, hash_priority, luby_mis, metric_edge_length

from builders import hex_lattice
from conftest import shared_mesh


# ----------------------------------------------------------------------------- reference formulations
def ref_edge_lookup(E, n, a, b):
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    ek = E[:, 0] * n + E[:, 1]
    k = lo * n + hi
    pos = np.minimum(np.searchsorted(ek, k), len(ek) - 1)
    return np.where(ek[pos] == k, pos, -1)


def ref_face_edge_ids(E, n, Q):
    if not len(Q):
        return np.zeros((0, 4), np.int64)
    return ref_edge_lookup(E, n, Q.ravel(), np.roll(Q, -1, axis=1).ravel()).reshape(len(Q), 4)


def ref_side_links(E, n, Q, eligible=None, *, qe=None):
    f0, f1, f2, f3 = (Q[:, i] for i in range(4))
    if qe is None:
        qe = ref_face_edge_ids(E, n, Q)
    e01, e12, e23, e30 = (qe[:, i] for i in range(4))
    ok = (e01 >= 0) & (e12 >= 0) & (e23 >= 0) & (e30 >= 0)
    rows, cols = [], []
    for ea, eb, xa, xb, ya, yb in ((e01, e23, f0, f1, f3, f2), (e12, e30, f1, f2, f0, f3)):
        m = ok if eligible is None else ok & eligible[np.maximum(ea, 0)] & eligible[np.maximum(eb, 0)]
        ea_, eb_ = ea[m], eb[m]
        sa = (xa[m] > xb[m]).astype(np.int64)
        sb = (ya[m] > yb[m]).astype(np.int64)
        rows += [2 * ea_ + sa, 2 * ea_ + 1 - sa]
        cols += [2 * eb_ + sb, 2 * eb_ + 1 - sb]
    cross = np.c_[e01[ok], e12[ok]]
    return np.concatenate(rows), np.concatenate(cols), cross


def ref_end_components(nE, rows, cols):
    nn = 2 * nE
    G = sp.csr_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(nn, nn))
    return connected_components(G, directed=False)[1].astype(np.int64)


def ref_classes_from_ends(lab):
    c0, c1 = lab[0::2], lab[1::2]
    lo, hi = np.minimum(c0, c1), np.maximum(c0, c1)
    key = lo * (int(lab.max()) + 1 if len(lab) else 1) + hi
    _, ids = np.unique(key, return_inverse=True)
    ids = ids.ravel().astype(np.int64)
    return ids, (int(ids.max()) + 1 if len(ids) else 0), c0 == c1


def ref_first_per_group(g, *keys):
    if len(g) == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort(tuple(keys[::-1]) + (g,)) if keys else np.argsort(g, kind="stable")
    s = g[order]
    return order[np.r_[True, s[1:] != s[:-1]]]


def ref_removable(R, e, p):
    ok = ~R.hard[p]
    ok &= ~R.bnd[p] | R.bedge[e]
    ok &= ~R.curve[p] | R.fedge[e]
    ok &= ((R.pz[p] & ~R.ez[e]) == 0).all(axis=1)
    ok &= ((R.pcz[p] & ~R.ecz[e]) == 0).all(axis=1)
    return ok


def ref_zone_bits(n_rows, masks):
    masks = list(masks)
    ncol = max((c for c, _ in masks), default=-1) + 1
    W = max((ncol + 63) // 64, 1)
    bits = np.zeros((n_rows, W), np.uint64)
    for c, rows in masks:
        m = np.zeros(n_rows, bool)
        m[rows] = True
        bits[m, c // 64] |= np.uint64(1) << np.uint64(c % 64)
    return bits


def ref_sides(piece, pe, lab, E, P, n):
    """Sides, Moebius / both-sides pieces and (piece, point) keys met twice."""
    moeb_e = lab[0::2] == lab[1::2]
    ref = np.full(P, -1, np.int64)
    firstpos = ref_first_per_group(piece)
    ref[piece[firstpos]] = lab[2 * pe[firstpos]]
    sA = np.where(lab[2 * pe] == ref[piece], 0, 1)
    a_pt = E[pe, sA]
    b_pt = E[pe, 1 - sA]
    bad = np.zeros(P, bool)
    bad[piece[moeb_e[pe]]] = True
    kA = piece * n + a_pt
    kB = piece * n + b_pt
    Ks = np.sort(np.r_[kA, kB])
    dk = np.unique(Ks[1:][Ks[1:] == Ks[:-1]])
    multiA = np.zeros(len(pe), bool)
    multiB = np.zeros(len(pe), bool)
    if len(dk):
        iA = np.flatnonzero(np.isin(kA, dk))
        iB = np.flatnonzero(np.isin(kB, dk))
        both = np.intersect1d(kA[iA], kB[iB])
        bad[np.asarray(both // n, np.int64)] = True
        uA, cA = np.unique(kA[iA], return_counts=True)
        uB, cB = np.unique(kB[iB], return_counts=True)
        multiA[iA] = np.isin(kA[iA], uA[cA > 1])
        multiB[iB] = np.isin(kB[iB], uB[cB > 1])
    return a_pt, b_pt, bad, multiA, multiB


def ref_plan_sheets(mesh, *, active=None, max_fraction=0.5, metric=None, seed=0, protect=None, max_length=None,
                    feature_angle=45.0, turning_angle=30.0, edge_mask=None):
    """The former plan_sheets, operation for operation (rules: SH._rules)."""
    active, mf, metric, protect = SH._check_opts(mesh, active, max_fraction, metric, protect, max_length)
    n = mesh.n_points
    E = T.edges(mesh)
    nE = len(E)
    ei = T.edge_index(mesh)
    Qall = SH._quad_faces(mesh)
    qe_all = ref_face_edge_ids(E, n, Qall)
    r, c, _ = ref_side_links(E, n, Qall, qe=qe_all)
    lab_all = ref_end_components(nE, r, c)
    cls = ref_classes_from_ends(lab_all)[0]
    has_q = np.zeros(nE, bool)
    has_q[qe_all[qe_all >= 0]] = True
    n_classes = int(len(np.unique(cls[has_q])))
    elig = has_q.copy()
    if edge_mask is not None:
        elig &= np.asarray(edge_mask, bool)
    slot = SH._find_pyramid_slots(mesh)
    ape_e, ape_c = [], []
    for b, ce, sl in zip(mesh.cells, ei.cell_edges, slot):
        if b.type in SH.UNSTRUCTURED_TYPES and len(b):
            elig[ce[~sl].ravel()] = False
        if sl.any():
            ape_e.append(ce[sl][:, :4].ravel())
            ape_c.append(np.repeat(b.data[sl][:, 4], 4))
    ape_e = np.concatenate(ape_e) if ape_e else np.zeros(0, np.int64)
    ape_c = np.concatenate(ape_c) if ape_c else np.zeros(0, np.int64)
    if (elig == has_q).all():
        lab = lab_all
        cross = qe_all[(qe_all >= 0).all(axis=1)][:, :2]
    else:
        r, c, cross = ref_side_links(E, n, Qall, elig, qe=qe_all)
        lab = ref_end_components(nE, r, c)
    piece_all, _, _ = ref_classes_from_ends(lab)
    ue, piece = np.unique(piece_all[elig], return_inverse=True)
    piece = piece.ravel().astype(np.int64)
    P = len(ue)
    pe = np.flatnonzero(elig)
    cls_e = cls[pe]
    ppc = np.bincount(cls_e[ref_first_per_group(piece, cls_e)], minlength=int(cls.max()) + 1)
    lost = np.zeros(int(cls.max()) + 1, bool)
    lost[cls[has_q & ~elig]] = True
    has_el = np.zeros(len(lost), bool)
    has_el[cls_e] = True
    n_split = int(((ppc > 1) | (lost & has_el)).sum())
    if P == 0:
        return SH.SheetPlan(Candidates.empty(), np.zeros(0, np.int64), n_classes, P, n_split, 0, 0, 0, 0, 0, 0, 0)
    a_pt, b_pt, bad, multiA, multiB = ref_sides(piece, pe, lab, E, P, n)
    n_moebius = int(bad.sum())
    inact = np.zeros(P, bool)
    inact[piece[~(active[a_pt] & active[b_pt])]] = True
    inact &= ~bad
    R = SH._rules(mesh, protect=protect, feature_angle=feature_angle, turning_angle=turning_angle)
    okA = ref_removable(R, pe, a_pt) & ~multiA
    okB = ref_removable(R, pe, b_pt) & ~multiB
    canA = np.bincount(piece, weights=~okA, minlength=P) == 0
    canB = np.bincount(piece, weights=~okB, minlength=P) == 0
    nbA = np.bincount(piece, weights=R.bnd[a_pt], minlength=P)
    nbB = np.bincount(piece, weights=R.bnd[b_pt], minlength=P)
    minA = np.full(P, n, np.int64)
    minB = np.full(P, n, np.int64)
    np.minimum.at(minA, piece, a_pt)
    np.minimum.at(minB, piece, b_pt)
    no_side = ~(canA | canB) & ~bad & ~inact
    ok = ~bad & ~inact & (canA | canB)
    too_long = np.zeros(P, bool)
    if metric is not None:
        L = metric_edge_length(mesh.points, metric, E[pe])
    else:
        L = np.linalg.norm(mesh.points[E[pe, 1]] - mesh.points[E[pe, 0]], axis=1)
    Lm = np.bincount(piece, weights=L, minlength=P) / np.maximum(np.bincount(piece, minlength=P), 1)
    if max_length is not None:
        too_long = ok & (Lm > max_length)
        ok &= ~too_long
    uL, rk = np.unique(np.round(Lm / max(float(Lm.max()), 1e-300), 9), return_inverse=True)
    score = 1.0 - rk.ravel() / max(len(uL), 1)
    cand = np.flatnonzero(ok)
    n_el = len(cand)
    base = dict(n_classes=n_classes, n_pieces=P, n_split=n_split, n_moebius=n_moebius,
                n_inactive=int(inact.sum()), n_no_side=int(no_side.sum()), n_too_long=int(too_long.sum()),
                n_eligible=n_el)
    if n_el == 0:
        return SH.SheetPlan(Candidates.empty(), np.zeros(0, np.int64), n_proposed=0, n_capped=0, **base)
    loc = np.full(P, -1, np.int64)
    loc[cand] = np.arange(n_el)
    ent = ok[piece]
    pl = loc[piece[ent]]
    pts = np.r_[a_pt[ent], b_pt[ent]]
    SP = sp.csr_matrix((np.ones(len(pts), np.float32), (np.r_[pl, pl], pts)), shape=(n_el, n))
    SP.sum_duplicates()
    SP.data[:] = 1.0
    A = (SP @ SP.T).tocoo()
    off = A.row < A.col
    ti, tj = A.row[off].astype(np.int64), A.col[off].astype(np.int64)
    pe_loc = np.full(nE, -1, np.int64)
    pe_loc[pe] = loc[piece]
    cx = pe_loc[cross]
    cx = cx[(cx[:, 0] >= 0) & (cx[:, 1] >= 0) & (cx[:, 0] != cx[:, 1])]
    cmin, cmax = np.minimum(cx[:, 0], cx[:, 1]), np.maximum(cx[:, 0], cx[:, 1])
    is_cross = np.isin(ti * n_el + tj, np.unique(cmin * n_el + cmax))
    pi, pj = ti[~is_cross], tj[~is_cross]
    Gp = sp.csr_matrix((np.ones(len(pi)), (pi, pj)), shape=(n_el, n_el))
    Gp = Gp + Gp.T
    _, comp = connected_components(Gp, directed=False)
    deg = np.diff(Gp.indptr)
    h = hash_priority(n_el, seed)
    roots = ref_first_per_group(comp, deg, h)
    lev = dijkstra(Gp, directed=False, unweighted=True, indices=roots, min_only=True)
    lev = np.where(np.isfinite(lev), lev, 0).astype(np.int64)
    pri = 2.0 * (lev % 2 == 0) + 0.9 * score[cand] + 0.1 * h
    sel = luby_mis(n_el, np.c_[ti, tj], pri, active=np.ones(n_el, bool), forced=np.zeros(n_el, bool))
    chosen = np.flatnonzero(sel)
    size = np.bincount(pl, minlength=n_el).astype(np.int64)
    order = chosen[np.argsort(-pri[chosen], kind="stable")]
    fits = np.cumsum(size[order]) <= int(np.floor(mf * n))
    n_capped = int((~fits).sum())
    chosen = np.sort(order[fits])
    take = np.zeros(n_el, bool)
    take[chosen] = True
    m = take[pl]
    tA, tB = np.zeros(P), np.zeros(P)
    if len(pi):
        ent_m = np.flatnonzero(ent)[m]
        rows = loc[piece[ent_m]]
        SA = sp.csr_matrix((np.ones(len(rows), np.float32), (rows, a_pt[ent_m])), shape=(n_el, n))
        SB = sp.csr_matrix((np.ones(len(rows), np.float32), (rows, b_pt[ent_m])), shape=(n_el, n))
        MA = (SA @ SP.T).tocsr()
        MB = (SB @ SP.T).tocsr()
        qi, qj = np.r_[pi, pj], np.r_[pj, pi]
        keep_pair = take[qi]
        qi, qj = qi[keep_pair], qj[keep_pair]
    if len(pi) and len(qi):
        d = np.sign(lev[qj] - lev[qi]).astype(np.float64)
        np.add.at(tA, cand[qi], d * (np.asarray(MA[qi, qj]).ravel() > 0))
        np.add.at(tB, cand[qi], d * (np.asarray(MB[qi, qj]).ravel() > 0))
    prefer_A = (nbA < nbB) | ((nbA == nbB) & ((tA > tB) | ((tA == tB) & (minA > minB))))
    remove_A = canA & (prefer_A | ~canB)
    grp_of = np.full(n_el, -1, np.int64)
    grp_of[chosen] = np.arange(len(chosen))
    rA = remove_A[piece[ent][m]]
    am, bm = a_pt[ent][m], b_pt[ent][m]
    rem = np.where(rA, am, bm).astype(np.int64)
    kp = np.where(rA, bm, am).astype(np.int64)
    grp = grp_of[pl[m]]
    order = np.lexsort((rem, grp))
    rem, kp, grp = rem[order], kp[order], grp[order]
    sedges = pe[ent][m][order]
    if len(ape_e):
        e_grp = np.full(nE, -1, np.int64)
        e_keep = np.full(nE, -1, np.int64)
        e_grp[sedges] = grp
        e_keep[sedges] = kp
        hit = e_grp[ape_e] >= 0
        if hit.any():
            cc, gg, kk = ape_c[hit], e_grp[ape_e[hit]], e_keep[ape_e[hit]]
            kmin = np.full(n, n, np.int64)
            gmin = np.full(n, np.iinfo(np.int64).max)
            gmax = np.full(n, -1, np.int64)
            np.minimum.at(kmin, cc, kk)
            np.minimum.at(gmin, cc, gg)
            np.maximum.at(gmax, cc, gg)
            ap = np.unique(cc)
            ap = ap[(gmin[ap] == gmax[ap]) & active[ap]]
            eid = ref_edge_lookup(E, n, ap, kmin[ap])
            ok_ap = eid >= 0
            ok_ap[ok_ap] &= ref_removable(R, eid[ok_ap], ap[ok_ap])
            ap, eid = ap[ok_ap], eid[ok_ap]
            rem = np.r_[rem, ap]
            kp = np.r_[kp, kmin[ap]]
            grp = np.r_[grp, gmax[ap]]
            sedges = np.r_[sedges, eid]
            o2 = np.lexsort((rem, grp))
            rem, kp, grp, sedges = rem[o2], kp[o2], grp[o2], sedges[o2]
    prio = pri[chosen][grp]
    cands = Candidates(rem, kp, grp, prio, np.full(len(rem), SH.SHEET_KIND, np.int8))
    return SH.SheetPlan(cands, sedges, n_proposed=len(chosen), n_capped=n_capped, **base)


def ref_build_rules(mesh, *, feature_angle=45.0, turning_angle=30.0):
    """The former sheets._build_rules, operation for operation."""
    n = mesh.n_points
    E = T.edges(mesh)
    nE = len(E)
    bnd = T.boundary_points(mesh).copy()
    bf = T.boundary_faces(mesh)
    # boundary edges with the normals of their boundary faces (3D) / the faces themselves (2D)
    be_ids, be_nrm = [], []
    for k, f in bf.items():
        if not len(f):
            continue
        if k == 2:
            be_ids.append(ref_edge_lookup(E, n, f[:, 0], f[:, 1]))
            continue
        p = mesh.points[f]
        c = p.mean(axis=1, keepdims=True)
        nrm = np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        nxt = np.roll(np.arange(k), -1)
        be_ids.append(ref_edge_lookup(E, n, f.ravel(), f[:, nxt].ravel()))
        be_nrm.append(np.repeat(nrm, k, axis=0))
    bedge = np.zeros(nE, bool)
    ids = np.concatenate(be_ids) if be_ids else np.zeros(0, np.int64)
    bedge[ids[ids >= 0]] = True
    # boundary zones: points (topology.point_zones columns) and edges (an edge of a facet of the zone)
    bzone_cols = {z.id: j for j, z in enumerate(mesh.zones)}
    pmask, emask = [], []
    for b, fz in zip(mesh.facets, mesh.facet_zone):
        if not len(b):
            continue
        k = b.data.shape[1]
        nxt = np.roll(np.arange(k), -1)
        eid = ref_edge_lookup(E, n, b.data.ravel(), b.data[:, nxt].ravel()).reshape(len(b), k)
        for zid in np.unique(fz):
            sel = fz == zid
            col = bzone_cols[int(zid)]
            pmask.append((col, b.data[sel].ravel()))
            e_ = eid[sel].ravel() if k > 2 else eid[sel][:, 0]
            emask.append((col, e_[e_ >= 0]))
    pz = ref_zone_bits(n, pmask)
    ez = ref_zone_bits(nE, emask)
    if pz.shape[1] != ez.shape[1]:
        W = max(pz.shape[1], ez.shape[1])
        pz = np.pad(pz, ((0, 0), (0, W - pz.shape[1])))
        ez = np.pad(ez, ((0, 0), (0, W - ez.shape[1])))
    # cell zones
    ei = T.edge_index(mesh)
    czids = np.unique(np.concatenate([np.asarray(z) for z in mesh.cell_zone])) if mesh.cell_zone else np.zeros(0)
    if len(czids) > 1:
        ccol = {int(z): j for j, z in enumerate(czids)}
        pm, em = [], []
        for b, cz, ce in zip(mesh.cells, mesh.cell_zone, ei.cell_edges):
            for zid in np.unique(cz):
                sel = cz == zid
                pm.append((ccol[int(zid)], b.data[sel].ravel()))
                em.append((ccol[int(zid)], ce[sel].ravel()))
        pcz = ref_zone_bits(n, pm)
        ecz = ref_zone_bits(nE, em)
    else:
        pcz = np.zeros((n, 1), np.uint64)
        ecz = np.zeros((nE, 1), np.uint64)
    # features and hard points
    fedge = np.zeros(nE, bool)
    if mesh.dim == 2:
        hard = S.corner_points(mesh, turning_angle=turning_angle).copy()
        curve = np.zeros(n, bool)
    else:
        if be_nrm:
            ids3 = ids  # 3D: every boundary face has a normal
            nr = np.concatenate(be_nrm)
            okk = ids3 >= 0
            ids3, nr = ids3[okk], nr[okk]
            order = np.argsort(ids3, kind="stable")
            s = ids3[order]
            cnt = np.bincount(s, minlength=nE)
            first = np.r_[True, s[1:] != s[:-1]] if len(s) else np.zeros(0, bool)
            fi_ = np.flatnonzero(first)
            two = cnt[s[fi_]] == 2
            i0, i1 = order[fi_[two]], order[fi_[two] + 1]
            cos = (nr[i0] * nr[i1]).sum(1)
            fedge[s[fi_[two]][cos < np.cos(np.radians(feature_angle))]] = True
            fedge |= bedge & (cnt != 2)  # non-manifold boundary edges
        # zone junction edges: in facets of two or more boundary zones
        nz_e = np.zeros(nE, np.int64)
        for _, e_ in emask:
            m = np.zeros(nE, bool)
            m[e_] = True
            nz_e += m
        fedge |= nz_e >= 2
        fe = E[fedge]
        deg = np.bincount(fe.ravel(), minlength=n)
        # straightness of the curve at degree-2 points: sum of unit tangents away from p
        d = mesh.points[fe[:, 1]] - mesh.points[fe[:, 0]]
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        tsum = np.zeros((n, 3))
        np.add.at(tsum, fe[:, 0], d)
        np.add.at(tsum, fe[:, 1], -d)
        # |u1 + u2| = 2 cos(theta / 2), theta the angle between the two edges at p
        half = np.clip(np.linalg.norm(tsum, axis=1) / 2.0, 0.0, 1.0)
        turn = 180.0 - 2.0 * np.degrees(np.arccos(half))
        hard = (deg >= 1) & ((deg != 2) | (turn > turning_angle))
        # three or more boundary zones meet at a point
        nzp = np.zeros(n, np.int64)
        for _, p_ in pmask:
            m = np.zeros(n, bool)
            m[p_] = True
            nzp += m
        hard |= nzp >= 3
        curve = (deg == 2) & ~hard
    return SH._Rules(hard, curve, bnd, bedge, fedge, pz, ez, pcz, ecz)


# ----------------------------------------------------------------------------- meshes
def slotted_block():
    """4 x 4 x 3 hex block: an inner hexahedron split into six pyramids around
    its centre (a pyramid slot), a corner one into five tetrahedra (an
    unstructured spot); the boundary faces tagged in two zones."""
    pts, _, hexes = hex_lattice(np.arange(5.0), np.arange(5.0), np.arange(4.0))
    n0 = len(pts)
    slot, tet_hex = 1 * 12 + 1 * 3 + 1, 0  # hexahedron (i, j, k) = (1, 1, 1); (0, 0, 0)
    h = hexes[slot]
    centre = pts[h].mean(axis=0)
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    pyr = np.array([[h[a], h[b], h[c], h[d], n0] for a, b, c, d in faces], np.int64)
    t = hexes[tet_hex]
    tets = np.array([[t[0], t[1], t[3], t[4]], [t[1], t[2], t[3], t[6]], [t[1], t[4], t[5], t[6]],
                     [t[3], t[4], t[6], t[7]], [t[1], t[3], t[4], t[6]]], np.int64)
    keep = np.ones(len(hexes), bool)
    keep[[slot, tet_hex]] = False
    P = np.r_[pts, centre[None]]
    cells = [("hexahedron", hexes[keep]), ("pyramid", pyr), ("tetra", tets)]
    # two cell zones: x below / above 2.5 (the zone interface crosses the sheets along x)
    cz = tuple((P[c[1]].mean(axis=1)[:, 0] > 2.5).astype(np.int64) for c in cells)
    m0 = HybridMesh(points=P, cells=cells, facets=[], cell_zone=cz, facet_zone=(),
                    zones=[Zone("left", "cell", 0), Zone("right", "cell", 1)])
    bf = T.boundary_faces(m0)
    quads, tris = bf[4], bf[3]
    zq = (P[quads].mean(axis=1)[:, 0] > 2.0).astype(np.int64) + 2
    zones = [Zone("left", "cell", 0), Zone("right", "cell", 1), Zone("a", "boundary", 2), Zone("b", "boundary", 3)]
    return HybridMesh(points=P, cells=cells, facets=[("quad", quads), ("triangle", tris)],
                      cell_zone=cz, facet_zone=(zq, np.full(len(tris), 2, np.int64)), zones=zones)


def moebius():
    """A quad strip whose ends are glued with a half twist (2D) plus a plain strip."""
    k = 6
    top = np.arange(k)
    bot = np.arange(k, 2 * k)
    quads = [[top[i], top[i + 1], bot[i + 1], bot[i]] for i in range(k - 1)]
    quads.append([top[k - 1], bot[0], top[0], bot[k - 1]])  # the twist
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    pts = np.r_[np.c_[np.cos(ang), np.sin(ang)], 0.5 * np.c_[np.cos(ang), np.sin(ang)]]
    q = np.array(quads, np.int64)
    grid = np.arange(2 * k, 2 * k + 12).reshape(3, 4)
    q2 = np.c_[grid[:-1, :-1].ravel(), grid[:-1, 1:].ravel(), grid[1:, 1:].ravel(), grid[1:, :-1].ravel()]
    gx, gy = np.meshgrid(np.arange(4.0), np.arange(3.0))
    pts = np.r_[pts, np.c_[gx.ravel() + 3, gy.ravel()]]
    cells = [("quad", np.r_[q, q2])]
    return HybridMesh(points=pts, cells=cells, facets=[], cell_zone=(np.zeros(len(cells[0][1]), np.int64),),
                      facet_zone=(), zones=[Zone("fluid", "cell", 0)])


def _meshes():
    out = {"h3": structured_hybrid(6000, dim=3), "h2": structured_hybrid(4000, dim=2), "naca2d": naca0012(),
           "slot": slotted_block(), "moebius": moebius()}
    return out


MESHES = _meshes()


# ----------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("name", list(MESHES))
def test_topology_kernels_match_reference(name):
    mesh = MESHES[name]
    E = T.edges(mesh)
    n = mesh.n_points
    rng = np.random.default_rng(1)
    a = rng.integers(0, n, 3000)
    b = rng.integers(0, n, 3000)
    e = E[rng.integers(0, len(E), 3000)]
    a = np.r_[a, e[:, 0], e[:, 1], e[:50, 0]]
    b = np.r_[b, e[:, 1], e[:, 0], e[:50, 0]]  # reversed pairs and (p, p)
    np.testing.assert_array_equal(SH._edge_lookup(mesh, a, b), ref_edge_lookup(E, n, a, b))
    Q = SH._quad_faces(mesh)
    qe = SH._quad_topology(mesh)[1]
    np.testing.assert_array_equal(qe, ref_face_edge_ids(E, n, Q))
    for elig in (None, rng.random(len(E)) < 0.8):
        r, c, cross = ref_side_links(E, n, Q, elig, qe=qe)
        ref = ref_end_components(len(E), r, c)
        got = SH._end_components(len(E), Q, qe, elig)
        np.testing.assert_array_equal(got, ref)
        ids, k, moeb = ref_classes_from_ends(ref)
        gi, gk, gm = SH._classes_from_ends(got)
        np.testing.assert_array_equal(gi, ids)
        assert gk == k
        np.testing.assert_array_equal(gm, moeb)
        sub = np.flatnonzero(rng.random(len(E)) < 0.5)
        u, inv = np.unique(ids[sub], return_inverse=True)
        pid, pk = K.rank_ends(got, sub)
        np.testing.assert_array_equal(pid, inv.ravel())
        assert pk == len(u)
    np.testing.assert_array_equal(SH.edge_classes(mesh), ref_classes_from_ends(
        ref_end_components(len(E), *ref_side_links(E, n, Q, qe=qe)[:2]))[0])
    # the one-pass quad topology (cached) against the separate formulations
    Q2, qe2, lab2 = SH._quad_topology(mesh)
    np.testing.assert_array_equal(Q2, Q)
    np.testing.assert_array_equal(qe2, qe)
    np.testing.assert_array_equal(lab2, ref_end_components(len(E), *ref_side_links(E, n, Q, qe=qe)[:2]))
    has_q, cross = SH._quad_edges(mesh)
    ref_has = np.zeros(len(E), bool)
    ref_has[qe[qe >= 0]] = True
    np.testing.assert_array_equal(has_q, ref_has)
    np.testing.assert_array_equal(cross, ref_side_links(E, n, Q, qe=qe)[2])


@pytest.mark.parametrize("name", list(MESHES))
def test_rules_match_reference(name):
    mesh = MESHES[name]
    for fa, ta in ((45.0, 30.0), (20.0, 5.0)):
        got = SH._build_rules(mesh, feature_angle=fa, turning_angle=ta)
        ref = ref_build_rules(mesh, feature_angle=fa, turning_angle=ta)
        for f in ("hard", "curve", "bnd", "bedge", "fedge", "pz", "ez", "pcz", "ecz"):
            np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    if name == "slot":
        assert got.pcz.any() and got.hard.any() and got.fedge.any()


@pytest.mark.parametrize("seed", range(4))
def test_rank_kernels_on_arbitrary_labels(seed):
    """rank_pairs (and rank_ends' fallback, labels with several partners) is
    np.unique over the packed (min, max) keys."""
    rng = np.random.default_rng(seed)
    K_ = int(rng.integers(2, 50))
    lab = rng.integers(0, K_, 2 * int(rng.integers(1, 400)))
    ids, k, moeb = ref_classes_from_ends(lab)
    got, gk = K.rank_pairs(lab[0::2].copy(), lab[1::2].copy(), K_)
    np.testing.assert_array_equal(got, ids)
    assert gk == k
    got, gk = K.rank_ends(lab, np.arange(len(lab) // 2))
    np.testing.assert_array_equal(got, ids)
    assert gk == k


@pytest.mark.parametrize("seed", range(6))
def test_piece_sides_match_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 60))
    nE = int(rng.integers(1, 120))
    E = np.sort(rng.choice(n, size=(nE, 2)), axis=1)
    E = E[E[:, 0] < E[:, 1]]
    nE = len(E)
    if nE == 0:
        return
    lab = rng.integers(0, max(2, nE // 3), 2 * nE)
    pe = np.flatnonzero(rng.random(nE) < 0.7)
    P = int(rng.integers(1, 8))
    piece = rng.integers(0, P, len(pe))
    piece[:P] = np.arange(min(P, len(pe)))
    P = int(piece.max()) + 1 if len(piece) else 0
    if P == 0:
        return
    ref = ref_sides(piece, pe, lab, E, P, n)
    got = K.piece_sides(piece, pe, lab, E, P, n)
    for x, y in zip(got, ref):
        np.testing.assert_array_equal(x, y)


def _random_rules(rng, n, nE, W):
    def bits(m):
        return rng.integers(0, 1 << 8, (m, W)).astype(np.uint64) * (rng.random((m, 1)) < 0.4)

    return SH._Rules(rng.random(n) < 0.1, rng.random(n) < 0.2, rng.random(n) < 0.3, rng.random(nE) < 0.5,
                     rng.random(nE) < 0.5, bits(n), bits(nE) | rng.integers(0, 1 << 8, (nE, W)).astype(np.uint64),
                     bits(n), bits(nE))


@pytest.mark.parametrize("seed", range(4))
def test_side_rules_match_reference(seed):
    rng = np.random.default_rng(seed)
    n, nE, P = 80, 200, 12
    R = _random_rules(rng, n, nE, int(rng.integers(1, 3)))
    m = 300
    pe = rng.integers(0, nE, m)
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    piece = rng.integers(0, P, m)
    piece[:P] = np.arange(P)
    mA, mB = rng.random(m) < 0.05, rng.random(m) < 0.05
    active = rng.random(n) < 0.95
    np.testing.assert_array_equal(SH._removable(R, pe, a), ref_removable(R, pe, a))
    got = K.side_rules(piece, pe, a, b, mA, mB, active, P, n, R.hard, R.bnd, R.bedge, R.curve, R.fedge,
                       R.pz, R.ez, R.pcz, R.ecz)
    inact = np.zeros(P, bool)
    inact[piece[~(active[a] & active[b])]] = True
    okA = ref_removable(R, pe, a) & ~mA
    okB = ref_removable(R, pe, b) & ~mB
    minA = np.full(P, n, np.int64)
    minB = np.full(P, n, np.int64)
    np.minimum.at(minA, piece, a)
    np.minimum.at(minB, piece, b)
    ref = (inact, np.bincount(piece, weights=~okA, minlength=P) == 0, np.bincount(piece, weights=~okB, minlength=P) == 0,
           np.bincount(piece, weights=R.bnd[a], minlength=P), np.bincount(piece, weights=R.bnd[b], minlength=P),
           minA, minB)
    for x, y in zip(got, ref):
        np.testing.assert_array_equal(x, y)
    masks = [(int(rng.integers(0, 70)), rng.integers(0, n, 30)) for _ in range(5)]
    np.testing.assert_array_equal(SH._zone_bits(n, masks), ref_zone_bits(n, masks))


@pytest.mark.parametrize("seed", range(6))
def test_piece_graph_and_crossings_match_sparse_products(seed):
    rng = np.random.default_rng(seed)
    n, n_el = int(rng.integers(5, 80)), int(rng.integers(1, 20))
    m = int(rng.integers(1, 150))
    pl = rng.integers(0, n_el, m)
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    ti, tj, uA, uB, vA, vB = K.piece_graph(pl, a, b, n_el, n)
    SP = sp.csr_matrix((np.ones(2 * m, np.float32), (np.r_[pl, pl], np.r_[a, b])), shape=(n_el, n))
    SP.sum_duplicates()
    SP.data[:] = 1.0
    A = (SP @ SP.T).tocoo()
    off = A.row < A.col
    rt, rj = A.row[off].astype(np.int64), A.col[off].astype(np.int64)
    o1, o2 = np.lexsort((tj, ti)), np.lexsort((rj, rt))
    np.testing.assert_array_equal(ti[o1], rt[o2])
    np.testing.assert_array_equal(tj[o1], rj[o2])
    assert (np.diff(ti) >= 0).all() and (ti < tj).all()
    SA = sp.csr_matrix((np.ones(m, np.float32), (pl, a)), shape=(n_el, n))
    SB = sp.csr_matrix((np.ones(m, np.float32), (pl, b)), shape=(n_el, n))
    MA, MB = (SA @ SP.T).tocsr(), (SB @ SP.T).tocsr()
    for got, M, r, c in ((uA, MA, ti, tj), (uB, MB, ti, tj), (vA, MA, tj, ti), (vB, MB, tj, ti)):
        np.testing.assert_array_equal(got, np.asarray(M[r, c]).ravel() > 0)
    # crossings
    nE = 60
    pe_loc = np.where(rng.random(nE) < 0.6, rng.integers(0, n_el, nE), -1)
    cross = rng.integers(0, nE, (int(rng.integers(0, 200)), 2))
    cx = pe_loc[cross]
    cx = cx[(cx[:, 0] >= 0) & (cx[:, 1] >= 0) & (cx[:, 0] != cx[:, 1])]
    cmin, cmax = np.minimum(cx[:, 0], cx[:, 1]), np.maximum(cx[:, 0], cx[:, 1])
    ref = np.isin(ti * n_el + tj, np.unique(cmin * n_el + cmax))
    np.testing.assert_array_equal(K.crossing_flags(cross, pe_loc, n_el, ti, tj), ref)


# ----------------------------------------------------------------------------- plan_sheets end to end
def _same_plan(a, b):
    assert a.stats() == b.stats()
    for f in ("remove", "keep", "group", "priority", "kind"):
        np.testing.assert_array_equal(getattr(a.candidates, f), getattr(b.candidates, f))
    np.testing.assert_array_equal(a.sheet_edges, b.sheet_edges)


def _options(mesh, rng):
    n = mesh.n_points
    nE = len(T.edges(mesh))
    d = mesh.dim
    M = np.einsum("ij,n->nij", np.eye(d), rng.uniform(0.5, 4.0, n))
    yield {}
    yield dict(edge_mask=rng.random(nE) < 0.85, seed=3)
    yield dict(active=rng.random(n) < 0.97, protect=rng.random(n) < 0.02, max_fraction=0.2)
    yield dict(metric=M, max_length=1.5, seed=1)


@pytest.mark.parametrize("name", list(MESHES))
def test_plan_sheets_matches_reference(name):
    mesh = MESHES[name]
    rng = np.random.default_rng(7)
    for opts in _options(mesh, rng):
        _same_plan(SH.plan_sheets(mesh, **opts), ref_plan_sheets(mesh, **opts))


def test_plan_sheets_pyramid_slot_is_crossed():
    mesh = MESHES["slot"]
    assert sum(int(s.sum()) for s in SH._pyramid_slots(mesh)) == 6
    apex = mesh.n_points - 1
    for seed in range(4):
        plan = SH.plan_sheets(mesh, seed=seed)
        assert plan.n_proposed > 0
        _same_plan(plan, ref_plan_sheets(mesh, seed=seed))
        if apex in plan.candidates.remove:
            break
    else:
        pytest.fail("no plan crossed the pyramid slot")
    assert SH.plan_sheets(MESHES["moebius"]).n_moebius >= 1


@pytest.mark.parametrize("rel", ["su2_testcases/MixElemsKnowles__mesh.su2", "openfoam13/mesh-test-2.4.1-small.msh"])
def test_plan_sheets_matches_reference_real(rel):
    import metriccoarsen as mc

    mesh = mc.read(shared_mesh(rel))
    got, ref = SH._build_rules(mesh, feature_angle=45.0, turning_angle=30.0), ref_build_rules(mesh)
    for f in ("hard", "curve", "bnd", "bedge", "fedge", "pz", "ez", "pcz", "ecz"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    rng = np.random.default_rng(2)
    for opts in _options(mesh, rng):
        _same_plan(SH.plan_sheets(mesh, **opts), ref_plan_sheets(mesh, **opts))


# ------------------------------------------------------------- sheet rules cache
def test_sheet_rules_cached_and_protect_added():
    from metriccoarsen.volume import sheets as SH
    from metriccoarsen.volume.default_mesh import structured_hybrid

    mesh = structured_hybrid(2000, dim=3)
    R0 = SH._rules(mesh, protect=None, feature_angle=45.0, turning_angle=30.0)
    assert SH._rules(mesh, protect=None, feature_angle=45.0, turning_angle=30.0) is R0
    fresh = SH._build_rules(mesh, feature_angle=45.0, turning_angle=30.0)
    for name in ("hard", "curve", "bnd", "bedge", "fedge", "pz", "ez", "pcz", "ecz"):
        np.testing.assert_array_equal(getattr(R0, name), getattr(fresh, name))
    prot = np.zeros(mesh.n_points, bool)
    prot[::7] = True
    R1 = SH._rules(mesh, protect=prot, feature_angle=45.0, turning_angle=30.0)
    np.testing.assert_array_equal(R1.hard, R0.hard | prot)
    assert not R0.hard[::7].all() or R0.hard.all()  # the cached rules are not changed
    np.testing.assert_array_equal(SH.sheet_protect(mesh), R0.hard)
