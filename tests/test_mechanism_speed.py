"""Speed-path equivalences of the coarsening mechanism: the compiled row-id
kernel, the cached sheet rules and the one-pass candidate pruning give the
same answers as the plain numpy paths they replace."""

import numpy as np
import pytest

from metriccoarsen.model import topology as T


def _same_partition(ids, ref):
    """Two id arrays split the rows into the same classes."""
    return len(np.unique(np.c_[ids, ref], axis=0)) == len(np.unique(ref)) == len(np.unique(ids))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_row_ids_kernel_matches_unique_rows(k):
    from metriccoarsen.volume._collapse_jit import row_ids

    rng = np.random.default_rng(k)
    base = np.sort(rng.integers(0, 10**12, (700, k)), axis=1)
    rows = base[rng.integers(0, 700, 5000)]
    ids, nu = row_ids(rows)
    _, inv, _ = T.unique_rows(rows)
    assert nu == len(np.unique(inv))
    assert ids.min() == 0 and ids.max() == nu - 1
    assert _same_partition(ids, inv)
    # numbered by first occurrence
    first = np.unique(ids, return_index=True)[1]
    assert (np.diff(first) > 0).all()


def test_row_ids_kernel_edge_cases():
    from metriccoarsen.volume._collapse_jit import row_ids

    ids, nu = row_ids(np.zeros((0, 3), np.int64))
    assert nu == 0 and len(ids) == 0
    ids, nu = row_ids(np.array([[5, 5, 5]] * 4, np.int32))
    assert nu == 1 and ids.tolist() == [0, 0, 0, 0]
    # rows that differ in the last column only
    r = np.array([[1, 2, 3], [1, 2, 4], [1, 2, 3], [1, 2, 4]])
    ids, nu = row_ids(r)
    assert nu == 2 and ids.tolist() == [0, 1, 0, 1]


@pytest.mark.parametrize("k", [3, 4])
def test_ids_kernel_path_matches_numpy_path(monkeypatch, k):
    from metriccoarsen.volume import collapse as CM

    rng = np.random.default_rng(10 + k)
    base = np.sort(rng.integers(0, 10**9, (400, k)), axis=1)  # no packed key
    rows = base[rng.integers(0, 400, 3000)]
    parts = [rows[:1000], rows[1000:2500], rows[2500:]]
    monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", 1 << 62)
    ref, nu_ref = CM._ids(parts)
    monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", 0)
    got, nu = CM._ids(parts)
    assert nu == nu_ref == 400 or nu == nu_ref
    assert [len(g) for g in got] == [1000, 1500, 500]
    assert _same_partition(np.concatenate(got), np.concatenate(ref))


def test_collapse_same_result_with_kernel_ids(monkeypatch):
    """A 3D sheet collapse gives the same mesh with either _ids path."""
    import metriccoarsen as mc
    from metriccoarsen.volume import collapse as CM
    from metriccoarsen.volume.default_mesh import structured_hybrid

    mesh = structured_hybrid(3000, dim=3)
    out = []
    for thr in (1 << 62, 0):
        monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", thr)
        res = mc.coarsen(mesh, levels=1)
        out.append(res)
    a, b = out
    assert a.meshes[0].n_cells < mesh.n_cells
    np.testing.assert_array_equal(a.meshes[0].points, b.meshes[0].points)
    assert [x.type for x in a.meshes[0].cells] == [x.type for x in b.meshes[0].cells]
    for x, y in zip(a.meshes[0].cells, b.meshes[0].cells):
        np.testing.assert_array_equal(x.data, y.data)
    np.testing.assert_array_equal(a.fine_to_coarse[0], b.fine_to_coarse[0])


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


def test_prune_candidates_matches_geometry_reference():
    """prune_candidates drops exactly the candidates whose moved cells fold or
    fall below the floor, computed here with geometry.inverted_mask / scaled_jacobian."""
    from metriccoarsen.model import geometry as G
    from metriccoarsen.volume import selection as S
    from metriccoarsen.volume.default_mesh import naca0012

    mesh = naca0012()
    e = T.edges(mesh)
    rng = np.random.default_rng(3)
    pick = rng.choice(len(e), 400, replace=False)
    rem, kp = e[pick, 0], e[pick, 1]
    c = S.Candidates(rem, kp, np.arange(len(rem)), np.ones(len(rem)), np.ones(len(rem), np.int8))
    orient = G.mesh_orientation(mesh)
    for mq in (0.0, 0.3):
        got = S.prune_candidates(mesh, c, orientation=orient, min_quality=mq, sweeps=1)
        # reference: one dry run
        remap = np.arange(mesh.n_points)
        remap[rem] = kp
        isr = np.zeros(mesh.n_points, bool)
        isr[rem] = True
        bad = np.zeros(mesh.n_points, bool)
        for b in mesh.cells:
            t = isr[b.data].any(axis=1)
            old = b.data[t]
            new = remap[old]
            s = np.sort(new, axis=1)
            full = (s[:, 1:] != s[:, :-1]).all(axis=1)
            old, new = old[full], new[full]
            inv = G.inverted_mask(mesh.points, b.type, new, orient)
            low = G.scaled_jacobian(mesh.points, b.type, new) * orient < np.minimum(
                mq, G.scaled_jacobian(mesh.points, b.type, old) * orient)
            bad[old[inv | low].ravel()] = True
        exp = ~bad[rem]
        assert 0 < len(got) < len(c) or mq == 0.0
        np.testing.assert_array_equal(got.remove, rem[exp])
        np.testing.assert_array_equal(got.keep, kp[exp])
