"""Faces folding against the input surface, and their repair (surface.folding)."""

from __future__ import annotations

import numpy as np
import pytest

from metriccoarsen.surface.folding import _Reference, folded_faces, unfold

from builders import quad_lattice


def _quad_grid(n):
    """Flat (n x n)-quad grid on [0, 1]^2 at z = 0: points ((n+1)^2, 3), quads (n^2, 4)
    counter-clockwise seen from +z."""
    x = np.linspace(0.0, 1.0, n + 1)
    xy, _, Q = quad_lattice(x, x)
    return np.c_[xy, np.zeros(len(xy))], Q


def _normals_z(P, T):
    X = P[T]
    return np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])[:, 2]


def test_folded_faces_measures_both_splits():
    # unit square, point 2 pulled inside triangle (0, 1, 3): the quad is reflex at 2;
    # split 0-2 gives two faces up (+z), split 1-3 gives (1, 2, 3) facing down
    P0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    ref = _Reference(P0, np.array([[0, 1, 2], [0, 2, 3]]))
    P = P0.copy()
    P[2] = [0.2, 0.2, 0.0]
    bt, bq = folded_faces(P, np.array([[0, 1, 2, 3]]), np.zeros((0, 3), np.int64), ref)
    assert bt.shape == (0,)
    assert bq.tolist() == [[False, True]]
    # a triangle facing down against an upward input folds, one facing up does not
    bt, _ = folded_faces(P0, np.zeros((0, 4), np.int64), np.array([[0, 2, 1], [0, 1, 2]]), ref)
    assert bt.tolist() == [True, False]


def test_quad_folding_under_one_split_becomes_two_triangles():
    P0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    P = P0.copy()
    P[2] = [0.2, 0.2, 0.0]
    Pn, q, t, info = unfold(P, np.array([[0, 1, 2, 3]]), np.zeros((0, 3), np.int64), P0,
                            np.zeros((0, 3), np.int64), np.array([[0, 1, 2, 3]]), np.zeros(4, bool), np.arange(4))
    assert info == {"folded_before": 1, "moved": 0, "split": 1, "folded_after": 0, "paired": 0}
    assert len(q) == 0
    assert sorted(map(tuple, t.tolist())) == [(0, 1, 2), (0, 2, 3)]
    assert (_normals_z(Pn, t) > 0).all()
    assert np.array_equal(Pn, P)  # nothing movable: no point moved


def test_free_point_dragged_across_neighbours_is_relaxed_back():
    P0, Q = _quad_grid(6)
    c = 3 * 7 + 3  # interior point (0.5, 0.5)
    P = P0.copy()
    P[c] = [0.5 + 0.3, 0.5 + 0.3, 0.0]  # beyond its upper-right neighbour: its quads invert
    movable = np.zeros(len(P), bool)
    movable[c] = True
    ref_tris = np.zeros((0, 3), np.int64)
    ids = np.arange(len(P))
    Pn, q, t, info = unfold(P, Q, ref_tris, P0, ref_tris, Q, movable, ids)
    assert info["folded_before"] > 0
    assert info["moved"] >= 1 and info["split"] == 0 and info["folded_after"] == 0
    assert len(q) == len(Q) and len(t) == 0
    # the point went back to the centroid of its 4 neighbours, on the input plane
    assert np.allclose(Pn[c], [0.5, 0.5, 0.0])
    others = np.arange(len(P)) != c
    assert np.array_equal(Pn[others], P[others])
    for split in ([0, 1, 2], [0, 2, 3], [1, 2, 3], [1, 3, 0]):
        assert (_normals_z(Pn, q[:, split]) > 0).all()


def test_nothing_to_do_leaves_mesh_unchanged():
    # the screen (corner normals against the input normals at the parents) passes:
    # nothing is measured, reported as -1
    P0, Q = _quad_grid(4)
    e = np.zeros((0, 3), np.int64)
    ids = np.arange(len(P0))
    Pn, q, t, info = unfold(P0, Q, e, P0, e, Q, np.ones(len(P0), bool), ids)
    assert info == {"folded_before": -1, "moved": 0, "split": 0, "folded_after": -1, "paired": 0}
    assert np.array_equal(Pn, P0) and np.array_equal(q, Q) and len(t) == 0


def _tri_grid_half(n):
    """The quad grid with its left half split into triangles (0-2 diagonals)."""
    P, Q = _quad_grid(n)
    left = (np.arange(len(Q)) // n) < n // 2  # quads with i < n / 2 (x < 0.5)
    T = np.concatenate([Q[left][:, [0, 1, 2]], Q[left][:, [0, 2, 3]]])
    return P, Q[~left], T


def test_two_neighbouring_points_on_a_mixed_mesh_are_relaxed_in_turn():
    # two adjacent free points, one on the triangle half, one on the seam with the quad
    # half, dragged 1.6 cells apart so that faces around them fold; they share faces, so
    # a round moves at most one of them
    n = 8
    P0, Q, T = _tri_grid_half(n)
    a, b = 3 * (n + 1) + 4, 4 * (n + 1) + 4  # x = 0.375 (triangles) and x = 0.5 (seam), y = 0.5
    P = P0.copy()
    P[a] += [0.0, 0.2, 0.0]
    P[b] += [0.0, -0.2, 0.0]
    movable = np.zeros(len(P), bool)
    movable[[a, b]] = True
    ids = np.arange(len(P))
    Pn, q, t, info = unfold(P, Q, T, P0, T, Q, movable, ids)
    assert info["folded_before"] > 0 and info["folded_after"] == 0
    assert info["moved"] >= 2 and info["split"] == 0
    # moves stop once nothing folds: each point within a quarter of a cell (0.125) of its
    # grid position (the centroid of neighbours that have moved too)
    assert np.linalg.norm(Pn[[a, b]] - P0[[a, b]], axis=1).max() < 0.25 * 0.125
    assert len(q) == len(Q) and len(t) == len(T)
    for F in [t] + [q[:, c] for c in ([0, 1, 2], [0, 2, 3], [1, 2, 3], [1, 3, 0])]:
        assert (_normals_z(Pn, F) > 0).all()


def test_no_split_along_a_diagonal_that_is_already_an_edge():
    # the reflex quad of the first test, plus a triangle on its good diagonal 0-2 (a
    # flap): splitting would give edge 0-2 a third face, so the quad stays, counted
    P0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1.0]], float)
    P = P0.copy()
    P[2] = [0.2, 0.2, 0.0]
    quad = np.array([[0, 1, 2, 3]])
    flap = np.array([[0, 2, 4]])
    Pn, q, t, info = unfold(P, quad, flap, P0, np.zeros((0, 3), np.int64), quad, np.zeros(5, bool),
                            np.arange(5))
    assert info["split"] == 0 and len(q) == 1 and np.array_equal(t, flap)
    assert info["folded_after"] >= 1


def test_reference_needs_both_splits_of_a_bent_input_quad():
    # input quad bent by 120 deg along its diagonal 0-2: its split 1-3 has triangles
    # whose normals differ from the 0-2 split's; a face is judged against both
    P0 = np.array([[0, 0, 0], [1, 0, 1.5], [1, 1, 0], [0, 1, 1.5]], float)
    Qin = np.array([[0, 1, 2, 3]])
    ref = _Reference(P0, np.zeros((0, 3), np.int64), Qin)
    # the output triangle (1, 2, 3) equals a triangle of split 1-3 but faces away from split 0-2
    t = np.array([[1, 2, 3]])
    X = P0[t[0]]
    n = np.cross(X[1] - X[0], X[2] - X[0])
    n /= np.linalg.norm(n)
    X2 = P0[[0, 1, 2]]
    n02 = np.cross(X2[1] - X2[0], X2[2] - X2[0])
    n02 /= np.linalg.norm(n02)
    X3 = P0[[0, 2, 3]]
    n03 = np.cross(X3[1] - X3[0], X3[2] - X3[0])
    n03 /= np.linalg.norm(n03)
    assert np.isclose(ref.best_cos(P0, t)[0], max(n @ n02, n @ n03))


def test_flipped_polygons_counts_reversed_polygons_whatever_the_split():
    from metriccoarsen.surface.quality import flipped_polygons

    P0, Q = _quad_grid(4)
    faces0 = {"quad": Q}
    assert flipped_polygons(P0, faces0, P0, faces0) == 0
    # three quads reversed, and the same quads given as triangles of either split
    R = Q.copy()
    R[[0, 5, 9]] = R[[0, 5, 9], ::-1]
    assert flipped_polygons(P0, {"quad": R}, P0, faces0) == 3
    tri = np.concatenate([R[:, [0, 1, 2]], R[:, [0, 2, 3]]])
    assert flipped_polygons(P0, {"triangle": tri}, P0, faces0) == 6
    # a bent quad (one corner lifted by 2 cells): its Newell normal still faces up
    P = P0.copy()
    P[6, 2] = 0.5
    assert flipped_polygons(P, faces0, P0, faces0) == 0
    assert flipped_polygons(P0, {"quad": np.zeros((0, 4), np.int64)}, P0, faces0) == 0
    with pytest.raises(ValueError, match="no faces"):
        flipped_polygons(P0, faces0, P0, {"quad": np.zeros((0, 4), np.int64)})


def test_split_triangles_pair_with_neighbours_when_over_the_target():
    # left square a quad bent at corner 3 (pulled to (0.8, 0.2)): split 0-2 folds, so it
    # becomes (1, 4, 3) + (1, 3, 0); right square two triangles. Over the target, the
    # best pair is merged: the right square itself; with its diagonal 1-5 a feature edge,
    # (1, 4, 3) + (1, 5, 4) into the convex quad 3-1-5-4 (corners 121, 90, 45, 104 deg);
    # with 1-4 a feature edge too, nothing (1-3 was just split: never merged back)
    P0 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
    quad = np.array([[0, 1, 4, 3]])
    tris = np.array([[1, 2, 5], [1, 5, 4]])
    P = P0.copy()
    P[3] = [0.8, 0.2, 0.0]
    args = (P, quad, tris, P0, tris, quad, np.zeros(6, bool), np.arange(6))
    _, q, t, info = unfold(*args)  # no target: split only
    assert info["split"] == 1 and info["paired"] == 0 and len(q) == 0 and len(t) == 4

    def faces(q, t):
        return sorted(map(lambda f: tuple(sorted(f)), q.tolist())), sorted(map(lambda f: tuple(sorted(f)), t.tolist()))

    for fe, quads, tris_left in ((None, [(1, 2, 4, 5)], [(0, 1, 3), (1, 3, 4)]),
                                 ([[1, 5]], [(1, 3, 4, 5)], [(0, 1, 3), (1, 2, 5)])):
        _, q, t, info = unfold(*args, target_faces=3, feature_edges=fe)
        assert info["split"] == 1 and info["paired"] == 1 and info["folded_after"] == 0
        assert faces(q, t) == (quads, tris_left)
        for F in [t] + [q[:, c] for c in ([0, 1, 2], [0, 2, 3], [1, 2, 3], [1, 3, 0])]:
            assert (_normals_z(P, F) > 0).all()
    _, q, t, info = unfold(*args, target_faces=3, feature_edges=np.array([[1, 5], [4, 1]]))
    assert info["paired"] == 0 and len(q) == 0 and len(t) == 4
