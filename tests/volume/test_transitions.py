"""Collapse transition tables: required rows and exhaustive consistency."""

import itertools

import numpy as np
import pytest

from metriccoarsen.model import cells as C
from metriccoarsen.model import geometry as G
from metriccoarsen.volume.transitions import (
    ILLEGAL,
    STANDARD,
    VANISH,
    TYPE_CODE,
    transition_table,
)
from reference import transitions as ref

# unit reference cells in VTK order with positive orientation
REF = {
    "line": np.array([[0.0, 0], [1, 0]]),
    "triangle": np.array([[0.0, 0], [1, 0], [0, 1]]),
    "quad": np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]]),
    "tetra": np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]),
    "pyramid": np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]]),
    # VTK wedge: base 0,1,2 clockwise seen from the top triangle
    "wedge": np.array([[0.0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1]]),
    "hexahedron": np.array(
        [[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
    ),
}
TYPES = ["line", "triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron"]
VOLUME = ["triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron"]


def edge_id(t, a, b):
    E = C.EDGES[t]
    for i, (x, y) in enumerate(E):
        if {int(x), int(y)} == {a, b}:
            return i
    raise KeyError((t, a, b))


def row_for(t, pairs):
    tab = transition_table(t)
    lab = ref.labels_from_edges(t, [edge_id(t, a, b) for a, b in pairs])
    return tab, ref.row_of_labels(tab, lab)


REQUIRED = [
    ("line", [(0, 1)], VANISH, None),
    ("triangle", [(0, 1)], VANISH, None),
    ("triangle", [(1, 2)], VANISH, None),
    ("quad", [(0, 1)], STANDARD, "triangle"),
    ("quad", [(2, 3)], STANDARD, "triangle"),
    ("quad", [(0, 1), (2, 3)], VANISH, None),
    ("quad", [(1, 2), (3, 0)], VANISH, None),
    ("quad", [(0, 1), (1, 2)], VANISH, None),
    ("tetra", [(0, 1)], VANISH, None),
    ("tetra", [(2, 3)], VANISH, None),
    ("wedge", [(0, 3)], STANDARD, "pyramid"),
    ("wedge", [(2, 5)], STANDARD, "pyramid"),
    ("wedge", [(0, 3), (1, 4)], STANDARD, "tetra"),
    ("wedge", [(0, 3), (1, 4), (2, 5)], VANISH, None),
    ("wedge", [(0, 1)], ILLEGAL, None),
    ("wedge", [(4, 5)], ILLEGAL, None),
    ("wedge", [(0, 1), (3, 4)], VANISH, None),
    ("wedge", [(0, 1), (1, 2)], STANDARD, "tetra"),
    ("hexahedron", [(0, 1)], ILLEGAL, None),
    ("hexahedron", [(0, 4)], ILLEGAL, None),
    ("hexahedron", [(0, 4), (1, 5)], STANDARD, "wedge"),
    ("hexahedron", [(0, 1), (2, 3)], STANDARD, "wedge"),
    ("hexahedron", [(0, 1), (6, 7)], ILLEGAL, None),
    ("hexahedron", [(0, 4), (1, 5), (2, 6), (3, 7)], VANISH, None),
    ("hexahedron", [(0, 1), (3, 2), (4, 5), (7, 6)], VANISH, None),
    ("hexahedron", [(0, 1), (1, 2), (2, 3)], STANDARD, "pyramid"),
    ("pyramid", [(0, 1)], STANDARD, "tetra"),
    ("pyramid", [(0, 4)], VANISH, None),
    ("pyramid", [(2, 4)], VANISH, None),
    ("pyramid", [(0, 1), (2, 3)], VANISH, None),
]


@pytest.mark.parametrize("t,pairs,kind,new", REQUIRED, ids=[f"{r[0]}-{r[1]}" for r in REQUIRED])
def test_required_rows(t, pairs, kind, new):
    tab, r = row_for(t, pairs)
    assert tab.kind[r] == kind, tab.notes[r]
    if new is None:
        assert tab.new_type[r] == -1 and (tab.order[r] == -1).all()
    else:
        assert C.TYPE_ORDER[tab.new_type[r]] == new
        k2 = C.NUM_NODES[new]
        o = tab.order[r, :k2]
        lab = tab.partitions[r]
        # every merged block appears exactly once
        assert sorted(o.tolist()) == sorted(set(lab.tolist()))
        # moving the removed nodes onto the kept (smallest) ones: a valid positive cell
        assert (G.corner_dets(REF[t], new, o[None, :]) > 1e-12).all()
        if C.CELL_DIM[new] == 3 and new != "tetra":
            assert (G.sub_tet_volumes(REF[t], new, o[None, :]) > 0).all()


def test_specific_orders():
    # quad 0-1 -> triangle (0=1, 2, 3)
    tab, r = row_for("quad", [(0, 1)])
    assert tab.order[r, :3].tolist() == [0, 2, 3]
    # wedge 0-3 -> pyramid with base 1,2,5,4 (a cyclic order of the quad face) and apex 0=3
    tab, r = row_for("wedge", [(0, 3)])
    o = tab.order[r, :5].tolist()
    assert o[4] == 0 and set(o[:4]) == {1, 2, 4, 5}
    # hex face 0,1,5,4 -> line: wedge whose triangles are (0=4, 3, 7) and (1=5, 2, 6)
    tab, r = row_for("hexahedron", [(0, 4), (1, 5)])
    o = tab.order[r, :6].tolist()
    assert {frozenset(o[:3]), frozenset(o[3:])} == {frozenset({0, 3, 7}), frozenset({1, 2, 6})}


def table_counts(t):
    tab = transition_table(t)
    return [int((tab.kind == k).sum()) for k in (STANDARD, VANISH, ILLEGAL)]


def test_table_sizes_are_bell_numbers():
    bell = {2: 2, 3: 5, 4: 15, 5: 52, 6: 203, 8: 4140}
    for t in TYPES:
        tab = transition_table(t)
        assert len(tab.codes) == bell[C.NUM_NODES[t]]
        assert (np.diff(tab.codes) > 0).all()
    # quad: identity + 4 single edges are standard; 3 diagonal merges are illegal
    assert table_counts("quad") == [5, 7, 3]
    assert table_counts("triangle") == [1, 4, 0]
    assert table_counts("tetra") == [1, 14, 0]


def _rank(p):
    p = p - p.mean(axis=0)
    return np.linalg.matrix_rank(p, tol=1e-9)


@pytest.mark.parametrize("t", TYPES)
def test_exhaustive_rows(t):
    tab = transition_table(t)
    k = C.NUM_NODES[t]
    ref = REF[t]
    dim = C.CELL_DIM[t]
    faces = [] if t == "line" else [tuple(f) for f in C.FACES[t]]
    rng = np.random.default_rng(0)
    positive_generic = []
    for r in range(len(tab.codes)):
        lab = tab.partitions[r]
        blocks = sorted(set(lab.tolist()))
        # lookup of a concrete remapped cell gives back this row
        ids = rng.permutation(100)[: len(blocks)] + 7
        conn = np.array([[ids[blocks.index(l)] for l in lab]])
        assert tab.lookup(conn)[0] == r
        # the edge mask is the set of degenerate edges
        for e, (a, b) in enumerate(C.EDGES[t]):
            assert bool(tab.edge_mask[r] >> e & 1) == (lab[a] == lab[b])
        if tab.kind[r] == STANDARD:
            nt = C.TYPE_ORDER[tab.new_type[r]]
            k2 = C.NUM_NODES[nt]
            o = tab.order[r, :k2]
            assert sorted(o.tolist()) == blocks and (tab.order[r, k2:] == -1).all()
            assert C.CELL_DIM[nt] == dim
            if dim >= 2:
                # geometry: move every merged node onto its block's smallest
                # (or largest) node: never inverted, positive measure
                big = {b: max(i for i in range(k) if lab[i] == b) for b in blocks}
                o2 = np.array([big[b] for b in o])
                for oo in (o, o2):
                    d = G.corner_dets(ref, nt, oo[None, :])
                    assert (d > -1e-12).all(), (t, lab.tolist(), nt, oo.tolist(), d)
                    assert G.signed_measure(ref, nt, oo[None, :])[0] > -1e-12
                    if dim == 3 and nt != "tetra":
                        assert (G.sub_tet_volumes(ref, nt, oo[None, :]) > -1e-12).all()
                # a generic placement inside each block's hull: all corners strictly positive
                w = rng.random(k) + 0.5
                pos = np.zeros((k, ref.shape[1]))
                for b in blocks:
                    mem = [i for i in range(k) if lab[i] == b]
                    pos[b] = (w[mem, None] * ref[mem]).sum(0) / w[mem].sum()
                assert G.signed_measure(pos, nt, o[None, :])[0] > 1e-9, (t, lab.tolist(), nt)
                positive_generic.append(bool((G.corner_dets(pos, nt, o[None, :]) > 1e-12).all()))
        elif tab.kind[r] == VANISH:
            # flat: fewer than dim + 1 points, or every block has a node on one face
            if len(blocks) > dim:
                on_face = [f for f in faces if {int(lab[n]) for n in f} == set(blocks)]
                assert on_face, (t, lab.tolist())
                # the reference positions of that face's nodes span less than dim
                assert _rank(ref[list(on_face[0])]) < dim
        else:
            assert tab.kind[r] == ILLEGAL
            # never the identity, never fewer than dim + 1 blocks with edge-connected blocks
            assert len(blocks) < k
    if positive_generic:
        # with generic merge positions nearly every standard result is strictly valid
        assert np.mean(positive_generic) > 0.9


@pytest.mark.parametrize("t", VOLUME)
def test_every_edge_bitmask_is_covered(t):
    tab = transition_table(t)
    ne = len(C.EDGES[t])
    seen = set()
    for mask in range(1 << ne):
        edges = [e for e in range(ne) if mask >> e & 1]
        lab = ref.labels_from_edges(t, edges)
        r = ref.row_of_labels(tab, lab)  # raises if missing
        seen.add(r)
        # edge-connected partitions are never illegal for lack of edges
        if tab.kind[r] == ILLEGAL:
            assert "not joined" not in tab.notes[r]
    # partitions not reachable by edge contraction are exactly the "not joined" ones
    for r in range(len(tab.codes)):
        if r not in seen:
            assert tab.kind[r] == ILLEGAL and "not joined" in tab.notes[r]


def test_hexahedron_single_edges_all_illegal_and_pairs():
    tab = transition_table("hexahedron")
    for e in range(12):
        r = ref.row_of_labels(tab, ref.labels_from_edges("hexahedron", [e]))
        assert tab.kind[r] == ILLEGAL
    # two parallel edges of one face -> wedge, for each of the 12 such pairs (6 faces x 2)
    n_wedge = 0
    for e1, e2 in itertools.combinations(range(12), 2):
        r = ref.row_of_labels(tab, ref.labels_from_edges("hexahedron", [e1, e2]))
        if tab.kind[r] == STANDARD:
            assert C.TYPE_ORDER[tab.new_type[r]] == "wedge"
            n_wedge += 1
    assert n_wedge == 12


def test_type_codes_match_cells():
    for t, c in TYPE_CODE.items():
        assert C.TYPE_ORDER[c] == t


# --------------------------------------------------------------------------- disk cache, fast matching
import metriccoarsen.volume.transitions as TR  # noqa: E402


def _same_table(a, b):
    for k in TR._ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and np.array_equal(x, y), k
        assert not y.flags.writeable
    assert a.notes == b.notes and a.cell_type == b.cell_type


def _classify_reference(cell_type, labels):
    """classify() with the former whole-list comparison of every permutation."""
    kd, t, o, note = TR.classify(cell_type, labels)
    # only the search over standard types (rules 3 and 4) changed: the other
    # outcomes are taken as they are
    if not (note.startswith("becomes") or note.startswith("non-standard")):
        return kd, t, o, note
    dim = C.CELL_DIM[cell_type]
    blocks = sorted(set(labels))
    m = len(blocks)
    coll = [s for s in (TR._collapse_face(f, labels) for f in TR._faces(cell_type)) if len(s) >= dim]
    target = sorted(TR._canon_cycle(s) for s in coll)
    sizes = sorted(len(s) for s in coll)
    for t2 in C.TYPE_ORDER:
        if C.CELL_DIM[t2] != dim or C.NUM_NODES[t2] != m or t2 == "line":
            continue
        tf, tsizes = TR._standard_face_sets(t2)
        if tsizes != sizes:
            continue
        for perm in itertools.permutations(blocks):
            if sorted(TR._canon_cycle([perm[n] for n in f]) for f in tf) == target:
                return STANDARD, t2, tuple(perm), f"becomes {t2}"
    return ILLEGAL, None, (), f"non-standard {m}-node cell ({len(coll)} faces of sizes {sizes})"


@pytest.mark.parametrize("t", TYPES)
def test_classify_matches_whole_list_reference(t):
    tab = TR.build_table(t)
    for r, p in enumerate(tab.partitions):
        lab = tuple(int(x) for x in p)
        assert TR.classify(t, lab) == _classify_reference(t, lab)


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(TR, "_CACHE_DIR", str(tmp_path))
    TR.transition_table.cache_clear()
    yield tmp_path
    TR.transition_table.cache_clear()


@pytest.mark.parametrize("t", ["quad", "hexahedron"])
def test_disk_cache_written_then_read(cache_dir, monkeypatch, t):
    ref = TR.build_table(t)
    tab = transition_table(t)  # built and stored
    _same_table(ref, tab)
    files = list(cache_dir.glob(f"transitions.{t}.*.npz"))
    assert len(files) == 1 and TR._source_key() in files[0].name
    TR.transition_table.cache_clear()

    def no_build(_):
        raise AssertionError("the table should come from the disk cache")

    monkeypatch.setattr(TR, "build_table", no_build)
    _same_table(ref, transition_table(t))


def test_disk_cache_other_sources_rebuilt(cache_dir, monkeypatch):
    transition_table("wedge")
    TR.transition_table.cache_clear()
    monkeypatch.setattr(TR, "_source_key", lambda: "0123456789abcdef")  # an edited source
    built = []
    orig = TR.build_table
    monkeypatch.setattr(TR, "build_table", lambda t: built.append(t) or orig(t))
    _same_table(orig("wedge"), transition_table("wedge"))
    assert built == ["wedge"]
    assert len(list(cache_dir.glob("transitions.wedge.*.npz"))) == 2


def test_disk_cache_broken_or_unwritable(cache_dir, monkeypatch):
    ref = TR.build_table("pyramid")
    path = TR._cache_path("pyramid")
    with open(path, "wb") as fh:
        fh.write(b"not a zip file")
    _same_table(ref, transition_table("pyramid"))  # rebuilt (and rewritten)
    TR.transition_table.cache_clear()
    _same_table(ref, TR._load_cached("pyramid"))
    # a cache directory that cannot be created: built, nothing stored, no error
    blocker = cache_dir / "file"
    blocker.write_text("x")
    monkeypatch.setattr(TR, "_CACHE_DIR", str(blocker / "sub"))
    TR.transition_table.cache_clear()
    _same_table(ref, transition_table("pyramid"))
    monkeypatch.setattr(TR, "_CACHE_DIR", None)
    TR.transition_table.cache_clear()
    _same_table(ref, transition_table("pyramid"))
