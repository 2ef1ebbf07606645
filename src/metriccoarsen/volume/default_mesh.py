"""The built-in default mesh: a hybrid NACA0012 mesh with an exact boundary layer
and a wake, and a fast structured hybrid mesh for benchmarks.

:func:`naca0012` builds, in 2D::

                      farfield (circle, radius ``farfield`` chords)
            .-------------------------------------------.
           /         triangles (gmsh, Delaunay)          \\
          |      ______________                            |
          |     / quad BL ring \\=====wake quads=====|      |
          |     \\______________/====================|      |
           \\     ``layers`` closed rings      a few chords /
            '-------------------------------------------'

* the wall: the closed-trailing-edge NACA0012 (thickness coefficient
  ``-0.1036``), cosine point spacing, one closed ring of ``n_wall`` points, index
  0 at the trailing edge, counter-clockwise (upper surface first);
* the boundary layer: ``layers`` structured rings of quads built in numpy by
  offsetting the wall ring along its normals by the distances
  ``d_k = h1 (g^k - 1) / (g - 1)`` (``h1 = first_height * chord``,
  ``g = growth``). Near the trailing edge the normals are blended towards
  ``+x`` so the rays fan out around the sharp corner and never cross (the
  airfoil is convex, so the rays diverge everywhere). Every layer is one
  closed ring of ``n_wall`` points;
* the wake: a structured block of stretched quads attached to the outer
  boundary-layer ring around the trailing edge, running ``wake_length`` chords
  downstream, with small heights across the wake line and long cells along it;
* the rest: triangles from gmsh between the outer ring + wake block and the
  far-field circle, sized from the inner boundary spacing with a linear growth.

Zones: ``fluid`` (cell zone, id 0), ``airfoil`` (the wall lines, id 1),
``farfield`` (id 2); in 3D also ``side_zmin`` (id 3) and ``side_zmax`` (id 4).
All 2D cells are counter-clockwise; boundary lines are oriented with the
domain on their left, so 3D boundary faces made from them point outwards.

:func:`extrude` turns any planar 2D HybridMesh into a 3D one (quads ->
hexahedra, triangles -> wedges in the VTK convention of :mod:`.cells`).
:func:`structured_hybrid` is a numpy-only generator of a large hybrid mesh
(quads + triangles, or hex + wedge) for speed tests.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.errors import ParameterError
from ..model.mesh import CellBlock, HybridMesh, Zone

__all__ = ["naca0012", "naca0012_3d", "extrude", "structured_hybrid", "naca0012_wall"]

# Calibration of the cell count against the resolution factor r (measured
# with gmsh 4.15 at r = 1): cells(r) ~= _CELLS_R2 * r**2 + _CELLS_R1 * r, where
# the r-linear part is the boundary layer (n_wall * layers quads).
_BASE_HALF_WALL = 100  # wall points per side at r = 1
_CELLS_R2 = 10900.0  # triangles + wake quads at r = 1 (measured, see _resolution)


def _check_positive(name, value, *, integer=False, minimum=None):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"{name} must be positive, got {value!r}")
    if integer:
        if v != int(v):
            raise ParameterError(f"{name} must be an integer, got {value!r}")
        v = int(v)
    if minimum is not None and v < minimum:
        raise ParameterError(f"{name} must be at least {minimum}, got {value!r}")
    return v


def naca0012_wall(n_wall: int, *, chord: float = 1.0) -> np.ndarray:
    """Closed-trailing-edge NACA0012 wall ring.

    Returns (n_wall, 2) float64: cosine-spaced points, index 0 at the trailing
    edge ``(chord, 0)``, counter-clockwise (upper surface first, leading edge at
    ``n_wall // 2``). ``n_wall`` must be even.
    """
    beta = np.linspace(0.0, 2.0 * np.pi, n_wall, endpoint=False)
    xi = 0.5 * (1.0 + np.cos(beta))
    yt = 5 * 0.12 * (0.2969 * np.sqrt(xi) - 0.1260 * xi - 0.3516 * xi**2 + 0.2843 * xi**3 - 0.1036 * xi**4)
    yt = np.maximum(yt, 0.0)
    sign = np.where(beta <= np.pi, 1.0, -1.0)
    sign[0] = 0.0
    sign[n_wall // 2] = 0.0
    return np.column_stack([xi * chord, sign * yt * chord])


def _ring_normals(wall: np.ndarray, *, blend_radius: float) -> np.ndarray:
    """(n, 2) unit offset directions of a counter-clockwise ring: the outward
    normal of the central difference, blended towards +x within arc length
    ``blend_radius`` of the trailing edge (index 0) so the rays fan out."""
    t = np.roll(wall, -1, axis=0) - np.roll(wall, 1, axis=0)
    n = np.column_stack([t[:, 1], -t[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    seg = np.linalg.norm(np.roll(wall, -1, axis=0) - wall, axis=1)
    s_fwd = np.concatenate([[0.0], np.cumsum(seg[:-1])])
    s = np.minimum(s_fwd, seg.sum() - s_fwd)  # arc distance from the trailing edge
    w = np.clip(1.0 - s / blend_radius, 0.0, 1.0) ** 2
    n = (1.0 - w)[:, None] * n + w[:, None] * np.array([1.0, 0.0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _geometric_steps(first: float, total: float, count: int) -> np.ndarray:
    """(count,) step lengths growing geometrically from ``first`` summing to ``total``."""
    if count * first >= total:
        return np.full(count, total / count)
    lo, hi = 1.0, 2.0
    while first * (hi**count - 1) / (hi - 1) < total:
        hi *= 2
    for _ in range(100):
        q = 0.5 * (lo + hi)
        if first * (q**count - 1) / (q - 1) < total:
            lo = q
        else:
            hi = q
    q = 0.5 * (lo + hi)
    steps = first * q ** np.arange(count)
    return steps * (total / steps.sum())


def _resolution(n_cells: float, layers: int) -> float:
    """Resolution factor r with _CELLS_R2 r^2 + 2*_BASE_HALF_WALL*layers r = n_cells."""
    a = _CELLS_R2
    b = 2.0 * _BASE_HALF_WALL * layers
    return (-b + math.sqrt(b * b + 4 * a * n_cells)) / (2 * a)


def naca0012(
    *,
    n_cells: int = 15000,
    layers: int = 30,
    first_height: float = 1e-4,
    growth: float = 1.15,
    wake: bool = True,
    wake_length: float = 3.0,
    chord: float = 1.0,
    farfield: float = 20.0,
    extrude: float | None = None,
    nz: int | None = None,
    dz: float | None = None,
) -> HybridMesh:
    """The default hybrid mesh around a NACA0012 airfoil.

    Parameters (keyword-only)
    -------------------------
    n_cells : total number of 2D cells wanted (roughly, within ~15%); all mesh
        sizes scale with it (15000 by default, 1e6 works).
    layers : number of structured quad layers of the boundary layer (exact).
    first_height : first cell height at the wall, in chords.
    growth : geometric growth ratio of the layer heights.
    wake : add the structured wake block behind the trailing edge.
    wake_length : wake block length in chords.
    chord : chord length (coordinate units).
    farfield : far-field circle radius in chords, centred at mid-chord.
    extrude : if given, extrude the 2D mesh over this length in z (see
        :func:`extrude`) and return the 3D mesh.
    nz, dz : number of z layers (default 8) or the z spacing (then
        ``nz = round(extrude / dz)``); give at most one.

    Returns
    -------
    HybridMesh with points (N, 2) float64 (2D) or (N, 3) (3D); 2D blocks
    ``triangle`` and ``quad``, facets ``line`` (zones ``airfoil``,
    ``farfield``); see the module docstring for the 3D zones. The ``fluid``
    zone's ``meta`` records the construction (``layers``, ``wall_points``,
    ``wake_rows``, ``wake_stations``, ``first_height``, ``growth``).

    Raises ParameterError for bad values and when gmsh is not installed.
    """
    n_cells = _check_positive("n_cells", n_cells, minimum=500)
    layers = _check_positive("layers", layers, integer=True)
    first_height = _check_positive("first_height", first_height)
    growth = _check_positive("growth", growth)
    if growth < 1.0:
        raise ParameterError(f"growth must be >= 1, got {growth!r}")
    chord = _check_positive("chord", chord)
    farfield = _check_positive("farfield", farfield)
    wake_length = _check_positive("wake_length", wake_length)
    if farfield <= wake_length + 2.0:
        raise ParameterError(f"farfield ({farfield}) must exceed wake_length + 2 ({wake_length + 2})")
    h1 = first_height * chord
    d = h1 * (growth ** np.arange(layers + 1) - 1.0) / (growth - 1.0) if growth > 1 else h1 * np.arange(layers + 1.0)
    thickness = float(d[-1])
    if thickness > 0.3 * chord:
        raise ParameterError(
            f"boundary layer too thick: {layers} layers, first_height {first_height}, growth {growth} "
            f"give {thickness / chord:.3g} chords (at most 0.3)"
        )

    r = _resolution(n_cells, layers)
    half = max(12, int(round(_BASE_HALF_WALL * r)))
    n_wall = 2 * half
    wall = naca0012_wall(n_wall, chord=chord)
    blend = max(1.5 * thickness, 0.02 * chord)
    nrm = _ring_normals(wall, blend_radius=blend)
    # boundary layer points P[k, i] = wall[i] + d_k n_i, index k * n_wall + i
    P = wall[None, :, :] + d[:, None, None] * nrm[None, :, :]
    points = [P.reshape(-1, 2)]
    ring = np.arange(n_wall)
    i0, i1 = ring, np.roll(ring, -1)
    quads = []
    for k in range(layers):  # loop over layers (passes), vectorised over the ring
        a, b = k * n_wall, (k + 1) * n_wall
        quads.append(np.column_stack([a + i1, a + i0, b + i0, b + i1]))
    outer = layers * n_wall + ring  # point ids of the outer ring
    O = P[layers]

    # ---------------------------------------------------------------- wake block
    inner_loop = None
    wake_rows = wake_stations = 0
    wake_size = None
    n_ring = n_wall
    n_pts = (layers + 1) * n_wall
    if wake:
        ang = np.degrees(np.arctan2(nrm[:, 1], nrm[:, 0]))
        ang = (ang + 180.0) % 360.0 - 180.0
        # ring points within +-45 degrees of +x, contiguous around index 0
        m = 1
        while m < half // 2 and abs(ang[m + 1]) <= 45.0 and abs(ang[-(m + 1)]) <= 45.0:
            m += 1
        m = max(m, 3)
        rows = np.arange(-m, m + 1) % n_wall  # ring indices, bottom to top
        R = O[rows]  # (2m+1, 2)
        seg = np.linalg.norm(np.diff(R, axis=0), axis=1)
        dx0 = float(np.median(seg))
        nx = max(8, int(round(40 * r)))
        steps = _geometric_steps(dx0, wake_length * chord, nx)
        X = float(O[0, 0]) + np.concatenate([[0.0], np.cumsum(steps)])
        wake_size = (float(steps[0]), float(steps[1] / steps[0]) - 1.0, float(X[0]))
        xi = (X - X[0]) / (wake_length * chord)
        tau = max(2.0, nx / 15.0)
        bl = 1.0 - np.exp(-np.arange(nx + 1) / tau)  # blend 0 -> 1 along the wake
        Ym = 0.5 * (R[-1, 1] - R[0, 1])
        qw = 1.0 + 1.5 / m
        hw = Ym * (qw - 1.0) / (qw**m - 1.0)
        yw = np.concatenate([[0.0], np.cumsum(hw * qw ** np.arange(m))])
        yw *= Ym / yw[-1]
        yw = np.concatenate([-yw[:0:-1], yw])  # (2m+1,) bottom to top
        spread = 1.0 + 1.0 * xi
        Wy = (1.0 - bl)[:, None] * R[None, :, 1] + bl[:, None] * (yw[None, :] * spread[:, None])
        Wx = X[:, None] + (R[None, :, 0] - X[0]) * (1.0 - bl)[:, None]
        W = np.stack([Wx, Wy], axis=-1)  # (nx+1, 2m+1, 2); station 0 = the ring
        wid = np.empty((nx + 1, 2 * m + 1), np.int64)
        wid[0] = outer[rows]
        wid[1:] = n_pts + np.arange(nx * (2 * m + 1)).reshape(nx, 2 * m + 1)
        points.append(W[1:].reshape(-1, 2))
        n_pts += nx * (2 * m + 1)
        a, b = wid[:-1, :-1], wid[1:, :-1]
        c, e = wid[1:, 1:], wid[:-1, 1:]
        quads.append(np.column_stack([a.ravel(), b.ravel(), c.ravel(), e.ravel()]))
        # boundary of the triangle region: ring from row +m round to row -m,
        # wake bottom edge, end column, wake top edge
        inner_loop = np.concatenate(
            [
                outer[np.arange(m, n_wall - m + 1) % n_wall],
                wid[1:, 0],
                wid[-1, 1:],
                wid[-2:0:-1, -1],
            ]
        )
        wake_rows, wake_stations = 2 * m, nx
        n_ring = n_wall - 2 * m + 1  # loop points on the ring, the rest is the wake block
    else:
        inner_loop = outer.copy()
    pts = np.concatenate(points)

    # ---------------------------------------------------------------- triangles
    seg_len = np.linalg.norm(O[ring] - O[np.roll(ring, -1)], axis=1)
    h0 = float(seg_len.max())  # largest spacing of the outer ring (mid-chord)
    grad = 0.12 / r
    h_far = min(2.0 * farfield * chord * np.pi / 64.0, 3.0 * chord) / r
    tri_pts, tri, far_lines = _gmsh_outer(pts, inner_loop, center=(0.5 * chord, 0.0), radius=farfield * chord,
                                         h0=h0, grad=grad, h_far=h_far, n_ring=n_ring, wake_size=wake_size)
    base = len(pts)
    pts = np.concatenate([pts, tri_pts])
    tri = np.where(tri < 0, -tri - 1, tri + base)  # negative = our points, else new gmsh points
    far_lines = np.where(far_lines < 0, -far_lines - 1, far_lines + base)

    quad = np.concatenate(quads)
    wall_lines = np.column_stack([i1, i0])  # clockwise around the airfoil: domain on the left
    far_lines = np.asarray(far_lines)
    # drop points no cell uses (gmsh returns the far-field circle's centre, which
    # lies inside the airfoil), renumbering every connectivity array
    used = np.zeros(len(pts), bool)
    used[tri.ravel()] = True
    used[quad.ravel()] = True
    if not used.all():
        new_id = np.cumsum(used) - 1
        pts = pts[used]
        tri, quad = new_id[tri], new_id[quad]
        wall_lines, far_lines = new_id[wall_lines], new_id[far_lines]
    zones = (
        Zone("fluid", "cell", 0, meta={"generator": "naca0012", "layers": layers, "wall_points": n_wall,
                                      "wake_rows": wake_rows, "wake_stations": wake_stations,
                                      "first_height": first_height, "growth": growth, "chord": chord}),
        Zone("airfoil", "boundary", 1),
        Zone("farfield", "boundary", 2),
    )
    lines = np.concatenate([wall_lines, far_lines])
    mesh = HybridMesh(
        points=pts,
        cells=(CellBlock("triangle", tri), CellBlock("quad", quad)),
        facets=(CellBlock("line", lines),),
        cell_zone=(np.zeros(len(tri), np.int64), np.zeros(len(quad), np.int64)),
        facet_zone=(np.r_[np.full(len(wall_lines), 1), np.full(len(far_lines), 2)].astype(np.int64),),
        zones=zones,
    )
    if extrude is not None:
        return _extrude_with(mesh, extrude, nz, dz)
    if nz is not None or dz is not None:
        raise ParameterError("nz and dz need extrude=LENGTH")
    return mesh


def _gmsh_outer(pts, loop, *, center, radius, h0, grad, h_far, n_ring, wake_size):
    """Triangulate between the closed polyline ``pts[loop]`` and a circle with gmsh.

    Size field: ``min(h_far, h0 + grad * d_ring, h_wake(x) + grad * d_wake)``
    with d_ring / d_wake the distances to the first ``n_ring`` loop points / the
    others, and ``h_wake(x) = dx0 + (q - 1) (x - x0)`` the local station spacing
    of the geometric wake block (``wake_size = (dx0, q - 1, x0)``).

    Returns (new_points (M, 2) float64, triangles (T, 3) int64, farfield lines
    (F, 2) int64); node ids ``< 0`` are ``-(our index) - 1`` (points of the
    loop), ids ``>= 0`` index new_points. Triangles are counter-clockwise;
    farfield lines are counter-clockwise (domain on the left).
    """
    try:
        import gmsh
    except ImportError as e:  # pragma: no cover - gmsh is in the [gmsh] extra
        raise ParameterError(
            "the default mesh needs the gmsh Python package: pip install 'metriccoarsen[gmsh]'"
        ) from e
    from scipy.spatial import cKDTree

    lp = pts[loop]
    seg = np.linalg.norm(np.roll(lp, -1, axis=0) - lp, axis=1)
    lc = 0.5 * (seg + np.roll(seg, 1))
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("naca0012")
        geo = gmsh.model.geo
        n = len(loop)
        ptags = [geo.addPoint(float(x), float(y), 0.0, float(s)) for (x, y), s in zip(lp, lc)]
        ltags = [geo.addLine(ptags[i], ptags[(i + 1) % n]) for i in range(n)]
        inner = geo.addCurveLoop(ltags)
        cx, cy = center
        c = geo.addPoint(cx, cy, 0.0, h_far)
        fp = [geo.addPoint(cx + radius * math.cos(t), cy + radius * math.sin(t), 0.0, h_far)
              for t in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)]
        arcs = [geo.addCircleArc(fp[i], c, fp[(i + 1) % 4]) for i in range(4)]
        outer = geo.addCurveLoop(arcs)
        surf = geo.addPlaneSurface([outer, inner])
        geo.synchronize()
        for t in ltags:
            gmsh.model.mesh.setTransfiniteCurve(t, 2)
        fld = gmsh.model.mesh.field
        f_d = fld.add("Distance")
        fld.setNumbers(f_d, "PointsList", ptags[:n_ring])
        expr = f"min({h_far!r}, {h0!r} + {grad!r} * F{f_d})"
        if wake_size is not None:
            dx0, q1, x0 = wake_size
            f_w = fld.add("Distance")
            fld.setNumbers(f_w, "PointsList", ptags[n_ring:])
            expr = f"min({expr}, {dx0!r} + {q1!r} * max(x - {x0!r}, 0) + {grad!r} * F{f_w})"
        f_m = fld.add("MathEval")
        fld.setString(f_m, "F", expr)
        fld.setAsBackgroundMesh(f_m)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 5)  # Delaunay: fastest for large meshes
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        xy = coords.reshape(-1, 3)[:, :2]
        _, tri_nodes = gmsh.model.mesh.getElementsByType(2, surf)
        far = [gmsh.model.mesh.getElementsByType(1, a)[1] for a in arcs]
    finally:
        gmsh.finalize()
    tags = tags.astype(np.int64)
    dist, j = cKDTree(lp).query(xy)
    ours = dist <= 1e-12 * max(1.0, radius)
    lookup = np.full(int(tags.max()) + 1, -1, np.int64)
    new_ids = np.cumsum(~ours) - 1
    lookup[tags] = np.where(ours, -loop[j] - 1, new_ids)
    tri = lookup[tri_nodes.astype(np.int64).reshape(-1, 3)]
    lines = lookup[np.concatenate(far).astype(np.int64).reshape(-1, 2)]
    new_xy = xy[~ours]
    # orientation: counter-clockwise triangles
    allp = np.concatenate([pts, new_xy])
    ti = np.where(tri < 0, -tri - 1, tri + len(pts))
    p = allp[ti]
    area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    flip = area2 < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return new_xy, tri, lines


# ------------------------------------------------------------------ extrusion
def _extrude_with(mesh, length, nz, dz):
    length = _check_positive("extrude", length)
    if nz is not None and dz is not None:
        raise ParameterError(f"give nz or dz, not both (nz={nz!r}, dz={dz!r})")
    if dz is not None:
        dz = _check_positive("dz", dz)
        nz = max(1, int(round(length / dz)))
    return extrude(mesh, length=length, nz=8 if nz is None else nz)


def extrude(mesh: HybridMesh, *, length: float = 1.0, nz: int = 8, z: np.ndarray | None = None) -> HybridMesh:
    """Extrude a planar 2D mesh in +z.

    mesh : HybridMesh with points (N, 2) (or (N, 3) with z = 0), counter-
        clockwise triangles and quads, ``line`` facets oriented with the domain
        on their left.
    length, nz : uniform z levels ``linspace(0, length, nz + 1)``; or
    z : (nz + 1,) increasing float64 z levels (overrides length and nz).

    Returns a HybridMesh with points (N (nz+1), 3), index ``k N + i`` for
    point i at level k; quads -> hexahedra, triangles -> wedges (VTK order:
    base 0,1,2 clockwise seen from the top); each line facet zone becomes a
    quad facet zone (outward); the bottom and top caps become the zones
    ``side_zmin`` / ``side_zmax`` (outward triangles and quads). Cell zones and
    zone ids are kept; cell i of a 2D block at layer k is cell ``k n + i`` of
    its 3D block.
    """
    if mesh.dim != 2 or (mesh.gdim == 3 and mesh.is_surface):
        raise ParameterError(f"extrude needs a planar 2D mesh, got {mesh!r}")
    if z is None:
        length = _check_positive("length", length)
        nz = _check_positive("nz", nz, integer=True)
        z = np.linspace(0.0, length, nz + 1)
    else:
        z = np.asarray(z, dtype=np.float64).ravel()
        if len(z) < 2 or not (np.diff(z) > 0).all():
            raise ParameterError(f"z must be at least 2 increasing levels, got {z.tolist()[:6]}")
    nz = len(z) - 1
    xy = mesh.points[:, :2]
    N = len(xy)
    pts = np.column_stack([np.tile(xy, (nz + 1, 1)), np.repeat(z, N)])
    off = (np.arange(nz) * N)[:, None, None]  # (nz, 1, 1)
    cells, czone = [], []
    types = {"quad": "hexahedron", "triangle": "wedge"}
    for b, zz in zip(mesh.cells, mesh.cell_zone):
        if b.type not in types:
            raise ParameterError(f"extrude handles triangles and quads, got {b.type!r}")
        c = b.data if b.type == "quad" else b.data[:, [0, 2, 1]]  # wedge base clockwise from the top
        bot = c[None] + off
        conn = np.concatenate([bot, bot + N], axis=2).reshape(-1, 2 * c.shape[1])
        cells.append(CellBlock(types[b.type], conn))
        czone.append(np.tile(zz, nz))
    facets, fzone = [], []
    for b, zz in zip(mesh.facets, mesh.facet_zone):
        p, q = b.data[:, 0][None] + off[..., 0], b.data[:, 1][None] + off[..., 0]
        quad = np.stack([p, q, q + N, p + N], axis=-1).reshape(-1, 4)
        facets.append(CellBlock("quad", quad))
        fzone.append(np.tile(zz, nz))
    zid = max(zn.id for zn in mesh.zones) + 1
    zmin, zmax = zid, zid + 1
    for b in mesh.cells:
        flip = b.data[:, ::-1]
        facets.append(CellBlock(b.type, flip))
        fzone.append(np.full(len(b), zmin, np.int64))
        facets.append(CellBlock(b.type, b.data + nz * N))
        fzone.append(np.full(len(b), zmax, np.int64))
    from ..model.mesh import merge_blocks

    fb, fz = merge_blocks(facets, fzone)
    cb, cz = merge_blocks(cells, czone)
    zones = tuple(mesh.zones) + (Zone("side_zmin", "boundary", zmin), Zone("side_zmax", "boundary", zmax))
    return HybridMesh(points=pts, cells=cb, facets=fb, cell_zone=cz, facet_zone=fz, zones=zones)


def naca0012_3d(*, length: float = 1.0, nz: int | None = None, dz: float | None = None, **kw) -> HybridMesh:
    """:func:`naca0012` extruded over ``length`` in z (``nz`` layers, default 8,
    or spacing ``dz``). Use a ``dz`` below the in-plane sizes of the
    anisotropic regions for the "least stretching along z" case."""
    return naca0012(extrude=length, nz=nz, dz=dz, **kw)


# ------------------------------------------------------------------ benchmark mesh
def structured_hybrid(n_cells: int = 1_000_000, *, dim: int = 2, first_height: float = 1e-4,
                      quad_fraction: float = 1.0 / 3.0) -> HybridMesh:
    """A large hybrid mesh of the unit square (or cube) from numpy alone.

    The bottom ``quad_fraction`` of the grid rows are quads stretched towards
    y = 0 (a boundary layer with first height ``first_height``), the rest are
    quads split into two triangles each (counter-clockwise). In 3D the square
    is extruded (hexahedra + wedges) with as many z layers as needed.

    Zones: ``fluid``, ``wall`` (y = 0), ``farfield`` (the other sides), and in
    3D ``side_zmin``/``side_zmax``. Cell count within a few % of ``n_cells``.
    Takes about a second per million cells.
    """
    n_cells = _check_positive("n_cells", n_cells, minimum=10)
    if dim not in (2, 3):
        raise ParameterError(f"dim must be 2 or 3, got {dim!r}")
    if not 0.0 < quad_fraction < 1.0:
        raise ParameterError(f"quad_fraction must be in (0, 1), got {quad_fraction!r}")
    f = quad_fraction
    per_column = f + 2.0 * (1.0 - f)  # cells per grid square in a column, relative
    if dim == 2:
        n2, nz = n_cells, 0
    else:
        nz = max(1, int(round((n_cells / per_column) ** (1.0 / 3.0))))
        n2 = n_cells / nz
    n = max(2, int(round(math.sqrt(n2 / per_column))))  # grid squares per side
    nq = max(1, int(round(f * n)))
    ybl = np.concatenate([[0.0], np.cumsum(_geometric_steps(first_height, 0.2, nq))])
    ytop = np.linspace(0.2, 1.0, n - nq + 1)[1:]
    y = np.concatenate([ybl, ytop])
    x = np.linspace(0.0, 1.0, n + 1)
    X, Y = np.meshgrid(x, y)  # (n+1 rows of y, n+1 of x)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    idx = np.arange((n + 1) * (n + 1)).reshape(n + 1, n + 1)  # [row j (y), column i (x)]
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    sq = np.stack([a, b, c, d], axis=-1)  # (n, n, 4) counter-clockwise
    quad = sq[:nq].reshape(-1, 4)
    t = sq[nq:].reshape(-1, 4)
    tri = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 2, 3]]])
    bottom = np.column_stack([idx[0, :-1], idx[0, 1:]])
    right = np.column_stack([idx[:-1, -1], idx[1:, -1]])
    top = np.column_stack([idx[-1, 1:], idx[-1, :-1]])
    left = np.column_stack([idx[1:, 0], idx[:-1, 0]])
    far = np.concatenate([right, top, left])
    mesh = HybridMesh(
        points=pts,
        cells=(CellBlock("triangle", tri), CellBlock("quad", quad)),
        facets=(CellBlock("line", np.concatenate([bottom, far])),),
        cell_zone=(np.zeros(len(tri), np.int64), np.zeros(len(quad), np.int64)),
        facet_zone=(np.r_[np.full(len(bottom), 1), np.full(len(far), 2)].astype(np.int64),),
        zones=(Zone("fluid", "cell", 0), Zone("wall", "boundary", 1), Zone("farfield", "boundary", 2)),
    )
    if dim == 3:
        return extrude(mesh, length=1.0, nz=nz)
    return mesh
