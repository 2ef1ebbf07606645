import numpy as np

from metriccoarsen.volume import selection as S
from metriccoarsen.model import topology as T
from metriccoarsen.model.mesh import HybridMesh

from builders import lattice_sides, quad_lattice


def grid(nx, ny, hy=1.0):
    pts, idx, q = quad_lattice(np.arange(nx + 1.0), np.arange(ny + 1.0) * hy)
    side = lattice_sides(idx)
    bottom, right, top, left = side["bottom"], side["right"], side["top"], side["left"]
    lines = np.r_[bottom, right, top, left]
    zf = np.r_[np.full(len(bottom), 1), np.full(len(right) + len(top) + len(left), 2)]
    from metriccoarsen.model.mesh import Zone

    zones = (Zone("fluid", "cell", 0), Zone("wall", "boundary", 1), Zone("outer", "boundary", 2))
    m = HybridMesh(points=pts, cells=[("quad", q)], facets=[("line", lines)], cell_zone=(np.zeros(len(q), int),),
                   facet_zone=(zf,), zones=zones)
    return m, idx


def test_luby_mis_is_maximal_independent_and_deterministic():
    m, _ = grid(12, 9)
    e = T.edges(m)
    n = m.n_points
    pr = S.hash_priority(n, 3)
    forced = np.zeros(n, bool)
    forced[0] = True
    s = S.luby_mis(n, e, pr, active=np.ones(n, bool), forced=forced)
    assert s[0]
    assert not (s[e[:, 0]] & s[e[:, 1]]).any()  # independent
    covered = s.copy()
    covered[e[s[e[:, 1]], 0]] = True
    covered[e[s[e[:, 0]], 1]] = True
    assert covered.all()  # maximal: every point is in the set or next to it
    assert (S.luby_mis(n, e, pr, active=np.ones(n, bool), forced=forced) == s).all()


def test_nearest_target_picks_closest_kept_neighbour():
    e = np.array([[0, 1], [0, 2], [0, 3]])
    L = np.array([3.0, 1.0, 2.0])
    rem = np.array([True, False, False, False])
    keep = np.array([False, True, True, True])
    r, t = S.nearest_target(rem, keep, e, L)
    assert r.tolist() == [0] and t.tolist() == [2]
    r, t = S.nearest_target(rem, keep, e, L, rank=1)
    assert t.tolist() == [3]


def test_corners_of_a_rectangle():
    m, idx = grid(6, 4)
    c = S.corner_points(m)
    # the four corners (junction of wall and outer at the bottom ones; 90 degree turns at the top)
    assert set(np.flatnonzero(c).tolist()) == {idx[0, 0], idx[-1, 0], idx[0, -1], idx[-1, -1]}


def test_chords_of_even_layers_one_group_each():
    m, idx = grid(5, 6)
    layer = np.tile(np.arange(1, 8), 6)  # layer = row index + 1 (1 at the wall y = 0)
    hdir = np.tile([0.0, 1.0], (m.n_points, 1))
    c = S.chord_candidates(m, layer, hdir)
    assert len(c) == 6 * 3  # layers 2, 4, 6 x 6 columns
    assert (layer[c.keep] == layer[c.remove] - 1).all()
    assert (m.points[c.keep, 0] == m.points[c.remove, 0]).all()  # straight down the column
    assert len(np.unique(c.group)) == 3


def test_spacing_conflicts_uniform_grid():
    m, _ = grid(4, 4)
    M = np.tile(np.eye(2) / 4.0, (m.n_points, 1, 1))  # coarsened metric of a unit grid (cf = 2)
    conf, L = S.spacing_conflicts(m, M, beta=np.sqrt(2))
    assert np.allclose(L, 0.5) and conf.all()
