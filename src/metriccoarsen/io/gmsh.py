"""Gmsh ``.msh`` reader (ASCII 2.x and 4.1) and writer (ASCII 2.2).

Reader
------
Our own parser (meshio 5.3.5 fails on real 4.1 files with mixed element types
in one entity or with physical tags). Every section is parsed in bulk: the
section's bytes go through ``np.fromstring`` once, records are then sliced out
with numpy (2.x: one element per line, the per-line token counts locate the
records; 4.1: one Python step per entity *block*, never per element).

* Element types: 1 line, 2 triangle, 3 quad, 4 tetra, 5 hexahedron, 6 prism,
  7 pyramid; 15 (point) is ignored; any other type (second-order elements, ...)
  raises :class:`MeshFormatError`.
* Elements of the top dimension are the volume cells; elements of dimension
  top-1 are the tagged boundary facets; lower-dimensional elements are ignored.
* Node order is VTK's, except the prism: Gmsh's base 0,1,2 is counter-clockwise
  seen from the top face, VTK's (ours, :mod:`metriccoarsen.model.cells`) clockwise, so
  local nodes 1<->2 and 4<->5 are swapped on reading and on writing.
* Zones are physical groups ``(dim, tag)``: top-dim groups become cell zones,
  (top-1)-dim groups boundary zones, named from ``$PhysicalNames`` or
  ``zone_<tag>``; ``Zone.meta = {"gmsh_dim": dim, "gmsh_tag": tag}``. The zone id
  is the physical tag, except when the same tag is used in both dimensions:
  the cell zone keeps the tag, the boundary zone gets the next free id.
  Cells outside any physical group go to a default cell zone (id 0, named
  ``fluid``, meta ``gmsh_tag`` 0). **Facets outside any physical group are
  kept** when they lie on the boundary of the cells, one unnamed zone per Gmsh
  entity (``boundary_0``, ``boundary_1``, ... in entity order; meta without
  ``gmsh_tag``); those inside the domain and those repeating another facet
  (files saved with ``Mesh.SaveAll`` carry every line of every entity, often
  twice) are dropped with a warning. A file with no boundary elements at all
  gets the free faces of its cells as facets, in one unnamed zone
  (``boundary_0``). In 4.1 files an entity in several physical groups is
  assigned to the first one, with a warning.
* Node tags may be non-contiguous; they are renumbered in file order. Nodes not
  used by any element are kept (no cleaning).
* 2D meshes (top dimension 2, all z == 0) get (N, 2) points.
* Binary files and version 4.0 raise :class:`MeshFormatError` (re-save them
  with Gmsh as ASCII 4.1 or 2.2).

Writer
------
Gmsh 2.2 ASCII (``$MeshFormat 2.2 0 8``), written by us: ``$PhysicalNames``
for every zone, ``$Nodes`` with 17 significant digits (exact float round
trip), ``$Elements`` facets first, then cells, each element carrying two tags
(physical, elementary = physical, or 1 for the default zone written with
physical 0). The physical tag of a zone is its ``meta['gmsh_tag']`` when that is
usable, else its id when positive and free, else a fresh tag, so that a file we
read is written back with the same tags, names and ids. Point and cell data are
not written.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..model.errors import MeshFormatError
from ..model.mesh import CellBlock, HybridMesh, Zone

#: Gmsh element type id -> (meshio name, nodes)
GMSH_TYPES = {
    1: ("line", 2),
    2: ("triangle", 3),
    3: ("quad", 4),
    4: ("tetra", 4),
    5: ("hexahedron", 8),
    6: ("wedge", 6),
    7: ("pyramid", 5),
    15: ("vertex", 1),
}
GMSH_ID = {v[0]: k for k, v in GMSH_TYPES.items()}
_DIM = {"vertex": 0, "line": 1, "triangle": 2, "quad": 2, "tetra": 3, "hexahedron": 3, "wedge": 3, "pyramid": 3}
#: prism <-> VTK wedge (an involution)
WEDGE_PERM = np.array([0, 2, 1, 3, 5, 4])
_TYPE_ORDER = ("line", "triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron")

# lookup table of nodes per type id (0 = unknown)
_NN = np.zeros(64, np.int64)
for _k, (_n, _m) in GMSH_TYPES.items():
    _NN[_k] = _m
# other known Gmsh types, for a clearer error message
_HIGHER_ORDER = {8: "3-node line", 9: "6-node triangle", 10: "9-node quad", 11: "10-node tetra",
                 12: "27-node hexahedron", 13: "18-node prism", 14: "14-node pyramid",
                 16: "8-node quad", 17: "20-node hexahedron", 18: "15-node prism", 19: "13-node pyramid"}


# ----------------------------------------------------------------- helpers
class _Src:
    """The file's bytes with line-number lookup."""

    def __init__(self, path: str, data: bytes):
        self.path = path
        self.data = data
        self._nl = None

    def line_of(self, offset: int) -> int:
        if self._nl is None:
            self._nl = np.flatnonzero(np.frombuffer(self.data, np.uint8) == 10)
        return int(np.searchsorted(self._nl, offset, side="left")) + 1

    def error(self, msg: str, offset: int | None = None, line: int | None = None) -> MeshFormatError:
        if line is None and offset is not None:
            line = self.line_of(offset)
        return MeshFormatError(msg, path=self.path, line=line)


_SECTION = re.compile(rb"^\$(\w+)[ \t]*\r?$", re.M)


def _sections(src: _Src) -> dict[str, list[tuple[int, int]]]:
    """name -> list of (body_start, body_end) byte offsets."""
    out: dict[str, list[tuple[int, int]]] = {}
    opened: tuple[str, int, int] | None = None
    for m in _SECTION.finditer(src.data):
        name = m.group(1).decode("ascii", "replace")
        if opened is None:
            if name.startswith("End"):
                raise src.error(f"${name} without a matching ${name[3:]}", m.start())
            body = m.end() + 1 if m.end() < len(src.data) else m.end()
            opened = (name, m.start(), body)
        elif name == "End" + opened[0]:
            out.setdefault(opened[0], []).append((opened[2], m.start()))
            opened = None
        # other $Words inside a section (e.g. in $Comments) are ignored
    if opened is not None:
        raise src.error(f"section ${opened[0]} is not terminated by $End{opened[0]} (truncated file?)", opened[1])
    return out


def _first_line(src: _Src, start: int, end: int) -> tuple[bytes, int]:
    """(first line of the body, offset of the next line)."""
    nl = src.data.find(b"\n", start, end)
    if nl < 0:
        nl = end
    return src.data[start:nl], min(nl + 1, end)


def _bad_token_line(src: _Src, start: int, end: int, kind) -> tuple[int, str]:
    """Slow path for error messages only: the first line whose tokens do not parse."""
    lineno = src.line_of(start)
    for i, ln in enumerate(src.data[start:end].split(b"\n")):
        for tok in ln.split():
            try:
                kind(tok)
            except ValueError:
                return lineno + i, tok.decode("ascii", "replace")
    return lineno, ""


def _numbers(src: _Src, start: int, end: int, dtype, what: str) -> np.ndarray:
    """All whitespace-separated numbers of data[start:end] as a flat array."""
    buf = src.data[start:end]
    if not buf.strip():
        return np.zeros(0, dtype)
    ok = True
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy 1.x warns, 2.x raises on unmatched data
            arr = np.fromstring(buf, dtype=dtype, sep=" ")
    except (ValueError, DeprecationWarning):
        ok = False
    if ok and dtype is np.int64:
        # fromstring accepts '1.5' as far as the '.', and a lone '-' as 0: check the characters
        b = np.frombuffer(buf, np.uint8)
        allowed = np.zeros(256, bool)
        allowed[list(b"0123456789+- \t\r\n")] = True
        if not allowed[b].all():
            ok = False
    if not ok:
        conv = int if dtype is np.int64 else float
        line, tok = _bad_token_line(src, start, end, conv)
        raise src.error(f"bad token {tok!r} in {what} (expected {'an integer' if conv is int else 'a number'})",
                        line=line)
    return arr


def _line_token_counts(buf: bytes) -> np.ndarray:
    """Number of whitespace-separated tokens on each line of ``buf``, (lines,) int64."""
    b = np.frombuffer(buf, np.uint8)
    ws = (b == 32) | (b == 9) | (b == 10) | (b == 13)
    start = ~ws
    start[1:] &= ws[:-1]
    nl = np.flatnonzero(b == 10)
    line_of = np.searchsorted(nl, np.flatnonzero(start))
    return np.bincount(line_of, minlength=len(nl) + 1)


def _parse_physical_names(src: _Src, secs) -> dict[tuple[int, int], str]:
    names: dict[tuple[int, int], str] = {}
    for start, end in secs.get("PhysicalNames", []):
        lines = src.data[start:end].split(b"\n")
        first = src.line_of(start)
        try:
            n = int(lines[0])
        except (ValueError, IndexError):
            raise src.error("bad count in $PhysicalNames", line=first) from None
        rows = [ln for ln in lines[1:] if ln.strip()]
        if len(rows) < n:
            raise src.error(f"$PhysicalNames declares {n} names, found {len(rows)}", line=first)
        for i, ln in enumerate(rows[:n]):
            m = re.match(rb'\s*(\d+)\s+(\d+)\s+"(.*)"\s*$', ln)
            if not m:
                raise src.error(f"bad physical name line {ln.decode('latin-1').strip()!r}", line=first + 1 + i)
            names[(int(m.group(1)), int(m.group(2)))] = m.group(3).decode("utf-8", "replace")
    return names


# ------------------------------------------------------------ format 2.x
def _read_v2(src: _Src, secs):
    (ns, ne), = secs["Nodes"][:1] if "Nodes" in secs else [(None, None)]
    if ns is None:
        raise src.error("no $Nodes section")
    head, body = _first_line(src, ns, ne)
    try:
        n_nodes = int(head)
    except ValueError:
        raise src.error(f"bad node count {head.decode('latin-1').strip()!r}", ns) from None
    vals = _numbers(src, body, ne, np.float64, "$Nodes")
    if vals.size != 4 * n_nodes:
        raise src.error(f"$Nodes declares {n_nodes} nodes but holds {vals.size} numbers "
                        f"(expected {4 * n_nodes}: tag x y z per node)", ns)
    vals = vals.reshape(n_nodes, 4)
    node_tags = vals[:, 0].astype(np.int64)
    coords = vals[:, 1:]

    if "Elements" not in secs:
        raise src.error("no $Elements section")
    es, ee = secs["Elements"][0]
    head, body = _first_line(src, es, ee)
    try:
        n_el = int(head)
    except ValueError:
        raise src.error(f"bad element count {head.decode('latin-1').strip()!r}", es) from None
    counts = _line_token_counts(src.data[body:ee])
    ev = _numbers(src, body, ee, np.int64, "$Elements")
    if ev.size != counts.sum():
        raise src.error("could not parse $Elements", es)
    lines = np.flatnonzero(counts)
    first_line = src.line_of(body)
    if len(lines) != n_el:
        raise src.error(f"$Elements declares {n_el} elements, found {len(lines)} element lines", es)
    cnt = counts[lines]
    off = np.concatenate([[0], np.cumsum(cnt)[:-1]]).astype(np.int64)
    short = cnt < 3
    if short.any():
        i = int(np.flatnonzero(short)[0])
        raise src.error("element line with fewer than 3 numbers", line=first_line + int(lines[i]))
    etype = ev[off + 1]
    ntags = ev[off + 2]
    bad = (etype < 0) | (etype >= len(_NN))
    bad[~bad] = _NN[etype[~bad]] == 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        t = int(etype[i])
        what = _HIGHER_ORDER.get(t, "unknown")
        raise src.error(f"unsupported Gmsh element type {t} ({what}) for element {int(ev[off[i]])}",
                        line=first_line + int(lines[i]))
    expect = 3 + ntags + _NN[etype]
    bad = (expect != cnt) | (ntags < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise src.error(f"element {int(ev[off[i]])} of type {int(etype[i])} has {int(cnt[i])} numbers, "
                        f"expected {int(expect[i])}", line=first_line + int(lines[i]))
    phys = np.where(ntags >= 1, ev[np.minimum(off + 3, ev.size - 1)], 0)
    # outside any physical group: -(elementary entity + 1), so that the
    # assembly can keep such facets in one unnamed zone per entity
    entity = np.where(ntags >= 2, ev[np.minimum(off + 4, ev.size - 1)], 0)
    phys = np.where(phys == 0, -(np.abs(entity) + 1), phys)
    groups = []
    for t in np.unique(etype):
        name, k = GMSH_TYPES[int(t)]
        sel = np.flatnonzero(etype == t)
        start = off[sel] + 3 + ntags[sel]
        conn = ev[start[:, None] + np.arange(k)]
        groups.append((name, conn, phys[sel], ev[off[sel]], first_line + lines[sel]))
    return node_tags, coords, groups, {}


# ------------------------------------------------------------ format 4.1
def _read_entities_41(src: _Src, secs):
    """(dim, entity tag) -> list of physical tags."""
    out: dict[tuple[int, int], list[int]] = {}
    if "Entities" not in secs:
        return out
    s, e = secs["Entities"][0]
    v = _numbers(src, s, e, np.float64, "$Entities")
    try:
        counts = v[:4].astype(int)
        p = 4
        for dim in range(4):
            for _ in range(int(counts[dim])):
                tag = int(v[p])
                p += 4 if dim == 0 else 7
                nph = int(v[p])
                out[(dim, tag)] = [int(x) for x in v[p + 1 : p + 1 + nph]]
                if len(out[(dim, tag)]) != nph:
                    raise IndexError
                p += 1 + nph
                if dim > 0:
                    p += 1 + int(v[p])
        if p > v.size:
            raise IndexError
    except (IndexError, ValueError):
        raise src.error("truncated or malformed $Entities", s) from None
    return out


def _read_v41(src: _Src, secs):
    entities = _read_entities_41(src, secs)
    if "Nodes" not in secs:
        raise src.error("no $Nodes section")
    ns, ne = secs["Nodes"][0]
    v = _numbers(src, ns, ne, np.float64, "$Nodes")
    tags_l, xyz_l = [], []
    try:
        nblocks, n_nodes = int(v[0]), int(v[1])
        p = 4
        for _ in range(nblocks):
            dim, _tag, par, n = (int(x) for x in v[p : p + 4])
            p += 4
            tags_l.append(v[p : p + n])
            p += n
            nc = 3 + (dim if par else 0)
            blk = v[p : p + n * nc]
            if blk.size != n * nc:
                raise IndexError
            xyz_l.append(blk.reshape(n, nc)[:, :3])
            p += n * nc
        if p != v.size:
            raise IndexError
    except (IndexError, ValueError):
        raise src.error("truncated or malformed $Nodes (node blocks do not match the counts)", ns) from None
    node_tags = np.concatenate(tags_l).astype(np.int64) if tags_l else np.zeros(0, np.int64)
    coords = np.concatenate(xyz_l) if xyz_l else np.zeros((0, 3))
    if len(node_tags) != n_nodes:
        raise src.error(f"$Nodes declares {n_nodes} nodes, the blocks hold {len(node_tags)}", ns)

    if "Elements" not in secs:
        raise src.error("no $Elements section")
    es, ee = secs["Elements"][0]
    ev = _numbers(src, es, ee, np.int64, "$Elements")
    by_type: dict[str, list] = {}
    multi = []
    try:
        nblocks, n_el = int(ev[0]), int(ev[1])
        p = 4
        total = 0
        for _ in range(nblocks):
            dim, etag, t, n = (int(x) for x in ev[p : p + 4])
            if p + 4 > ev.size:
                raise IndexError
            p += 4
            if t not in GMSH_TYPES:
                raise src.error(f"unsupported Gmsh element type {t} ({_HIGHER_ORDER.get(t, 'unknown')}) "
                                f"in entity ({dim}, {etag})", es)
            name, k = GMSH_TYPES[t]
            blk = ev[p : p + n * (1 + k)]
            if blk.size != n * (1 + k):
                raise IndexError
            blk = blk.reshape(n, 1 + k)
            p += n * (1 + k)
            total += n
            ph = entities.get((dim, etag), [])
            if len(ph) > 1:
                multi.append((dim, etag, ph))
            by_type.setdefault(name, []).append((blk[:, 1:], np.full(n, ph[0] if ph else -(abs(etag) + 1), np.int64), blk[:, 0]))
        if p != ev.size:
            raise IndexError
    except (IndexError, ValueError):
        raise src.error("truncated or malformed $Elements (element blocks do not match the counts)", es) from None
    if total != n_el:
        raise src.error(f"$Elements declares {n_el} elements, the blocks hold {total}", es)
    if multi:
        warnings.warn(f"{src.path}: {len(multi)} entities belong to several physical groups "
                      f"(e.g. entity {multi[0][:2]} in {multi[0][2]}); each uses its first group", stacklevel=3)
    groups = []
    for name, parts in by_type.items():
        groups.append((name, np.concatenate([a for a, _, _ in parts]), np.concatenate([b for _, b, _ in parts]),
                       np.concatenate([c for _, _, c in parts]), None))
    return node_tags, coords, groups, {}


# ------------------------------------------------------------ assemble
def _renumber(src: _Src, node_tags: np.ndarray, groups):
    n = len(node_tags)
    if n == 0:
        raise src.error("the mesh has no nodes")
    if node_tags.min() < 0:
        raise src.error(f"negative node tag {int(node_tags.min())}")
    mx = int(node_tags.max())
    if mx <= 4 * n + 1024:
        lut = np.full(mx + 1, -1, np.int64)
        lut[node_tags] = np.arange(n)
        if (lut >= 0).sum() != n:
            raise src.error(f"duplicate node tags in $Nodes ({n - int((lut >= 0).sum())} repeated)")

        def look(t):
            out = np.full(t.shape, -1, np.int64)
            ok = (t >= 0) & (t <= mx)
            out[ok] = lut[t[ok]]
            return out
    else:
        order = np.argsort(node_tags, kind="stable")
        st = node_tags[order]
        if (st[1:] == st[:-1]).any():
            raise src.error("duplicate node tags in $Nodes")

        def look(t):
            i = np.clip(np.searchsorted(st, t), 0, n - 1)
            return np.where(st[i] == t, order[i], -1)

    out = []
    for name, conn, phys, etags, lines in groups:
        idx = look(conn)
        if (idx < 0).any():
            r = int(np.flatnonzero((idx < 0).any(axis=1))[0])
            bad = int(conn[r][idx[r] < 0][0])
            raise src.error(f"element {int(etags[r])} ({name}) references undefined node {bad}",
                            line=None if lines is None else int(lines[r]))
        out.append((name, idx, phys))
    return out


def _unnamed_facets(src: _Src, coords, top: int, cells: dict, facets: dict) -> dict:
    """Facets outside any physical group (tag -(entity + 1)) are kept when they
    lie on the boundary of the cells and no physical facet has their nodes;
    those inside the domain and repeats are dropped (with a warning). A file
    with no boundary elements at all gets the free faces of its cells, in one
    unnamed zone."""
    from ..model import topology

    pts = coords[:, :2] if top == 2 and not np.any(coords[:, 2]) else coords
    free = topology.boundary_faces(HybridMesh(points=pts, cells=[(t, c) for t, (c, _) in cells.items()]))
    ftype = {2: "line", 3: "triangle", 4: "quad"}
    if not facets:
        return {ftype[k]: (f, np.full(len(f), -1, np.int64)) for k, f in free.items() if len(f)}
    dropped = 0
    out = {}
    for t, (c, p) in facets.items():
        k = c.shape[1]
        faces = free.get(k, np.zeros((0, k), np.int64))
        # physical facets first, then the unnamed ones in entity order: the
        # first facet with a node set is the one kept
        order = np.lexsort((np.where(p > 0, 0, -p), p <= 0))
        back = np.argsort(order, kind="stable")
        cs, ps = c[order], p[order]
        _, inv, _ = topology.unique_rows(np.sort(np.concatenate([cs, faces]), axis=1))
        first = np.full(int(inv.max()) + 1, len(inv), np.int64)
        np.minimum.at(first, inv, np.arange(len(inv)))  # first row of every node set
        on_bnd = np.zeros(len(first), bool)
        on_bnd[inv[len(cs):]] = True
        mine = inv[:len(cs)]
        keep = ((ps > 0) | ((first[mine] == np.arange(len(cs))) & on_bnd[mine]))[back]
        dropped += int((~keep).sum())
        if keep.any():
            out[t] = (c[keep], p[keep])
    if dropped:
        warnings.warn(f"{src.path}: {dropped} boundary elements without a physical group were dropped "
                      "(inside the domain, or repeating another element)", stacklevel=4)
    return out


def _assemble(src: _Src, node_tags, coords, groups, names) -> HybridMesh:
    groups = _renumber(src, node_tags, groups)
    dims = [_DIM[g[0]] for g in groups if len(g[1]) and g[0] != "vertex"]
    if not dims or max(dims) < 2:
        raise src.error("no 2D or 3D elements (the mesh has no cells)")
    top = max(dims)
    cells = {t: (c, p) for t, c, p in groups if _DIM[t] == top}
    facets = {t: (c, p) for t, c, p in groups if _DIM[t] == top - 1}
    if "wedge" in cells:
        c, p = cells["wedge"]
        cells["wedge"] = (c[:, WEDGE_PERM], p)
    for t in list(cells):  # cells outside any physical group: the default zone 0
        c, p = cells[t]
        cells[t] = (c, np.maximum(p, 0))
    facets = _unnamed_facets(src, coords, top, cells, facets)
    # zones: (dim, tag) -> id
    ctags = sorted(set(np.unique(np.concatenate([p for _, p in cells.values()])).tolist()))
    ftags = sorted(set(np.unique(np.concatenate([p for _, p in facets.values()])).tolist())) if facets else []
    used: set[int] = set()
    zones = []
    idmap: dict[tuple[int, int], int] = {}
    taken_names: set[str] = set()
    fresh = max([0] + ctags + ftags) + 1
    unnamed = sorted((t for t in ftags if t < 0), reverse=True)  # entity order
    named = [t for t in ftags if t > 0]
    for dim, tags, kind in ((top, ctags, "cell"), (top - 1, named + unnamed, "boundary")):
        for tag in tags:
            if tag == 0:
                name = "fluid"
            elif tag < 0:
                name = f"boundary_{unnamed.index(tag)}"
            else:
                name = names.get((dim, tag), f"zone_{tag}")
            if name in taken_names:
                name = f"{name}_{dim}d"
                k = 2
                while name in taken_names:
                    name = f"{name}_{k}"
                    k += 1
            taken_names.add(name)
            zid = tag
            if zid in used or zid < 0:
                zid = fresh
                fresh += 1
            used.add(zid)
            idmap[(dim, tag)] = zid
            meta = {"gmsh_dim": dim, "gmsh_tag": int(tag)} if tag >= 0 else {"gmsh_dim": dim}
            zones.append(Zone(name, kind, int(zid), meta))

    def ids(dim, p):
        lut_t = np.array(sorted(t for d, t in idmap if d == dim), np.int64)
        lut_i = np.array([idmap[(dim, int(t))] for t in lut_t], np.int64)
        return lut_i[np.searchsorted(lut_t, p)]

    cb, cz, fb, fz = [], [], [], []
    for t in _TYPE_ORDER:
        if t in cells:
            cb.append(CellBlock(t, cells[t][0]))
            cz.append(ids(top, cells[t][1]))
        if t in facets:
            fb.append(CellBlock(t, facets[t][0]))
            fz.append(ids(top - 1, facets[t][1]))
    pts = coords
    if top == 2 and not np.any(coords[:, 2]):
        pts = coords[:, :2]
    return HybridMesh(points=pts, cells=tuple(cb), facets=tuple(fb), cell_zone=tuple(cz),
                      facet_zone=tuple(fz), zones=tuple(zones))


def read(path) -> HybridMesh:
    """Read a Gmsh ``.msh`` file (ASCII 2.0/2.1/2.2 or 4.1) into a HybridMesh.

    See the module docstring for the zone, facet and node-order rules. Raises
    :class:`MeshFormatError` (with file and line) for malformed, truncated,
    binary or unsupported-version files and unknown element types.
    """
    path = str(path)
    data = Path(path).read_bytes()
    src = _Src(path, data)
    m = re.search(rb"\$MeshFormat[ \t]*\r?\n([^\n]*)\n", data[:4096])
    if not m:
        raise src.error("not a Gmsh file: no $MeshFormat header", line=1)
    parts = m.group(1).split()
    if len(parts) < 3:
        raise src.error(f"bad $MeshFormat line {m.group(1).decode('latin-1').strip()!r}", line=2)
    version = parts[0].decode("latin-1")
    if parts[1] != b"0":
        raise src.error(f"binary Gmsh files are not supported (version {version}); "
                        "re-save as ASCII 4.1 or 2.2", line=2)
    secs = _sections(src)
    names = _parse_physical_names(src, secs)
    if version.startswith("2"):
        node_tags, coords, groups, _ = _read_v2(src, secs)
    elif version.startswith("4.1"):
        node_tags, coords, groups, _ = _read_v41(src, secs)
    else:
        raise src.error(f"unsupported Gmsh format version {version} (supported: 2.x, 4.1)", line=2)
    return _assemble(src, node_tags, coords, groups, names)


# ------------------------------------------------------------------ writer
def _format_rows(arr: np.ndarray, fmt: str) -> str:
    """Rows of a 2D array as text lines, one C-level % per call (no per-row Python)."""
    if arr.size == 0:
        return ""
    n, k = arr.shape
    line = " ".join([fmt] * k) + "\n"
    return (line * n) % tuple(arr.ravel().tolist())


def physical_tags(mesh: HybridMesh) -> dict[int, int]:
    """zone id -> the physical tag the writer uses (0 = no physical group).

    A zone's ``meta['gmsh_tag']`` is kept when it is free in the zone's dimension
    (0 only for cell zones); otherwise the zone id if positive and free; otherwise
    a fresh tag.
    """
    out: dict[int, int] = {}
    used: dict[int, set] = {mesh.dim: set(), mesh.dim - 1: set()}
    pending = []
    for z in mesh.zones:
        dim = mesh.dim if z.kind == "cell" else mesh.dim - 1
        t = z.meta.get("gmsh_tag") if z.meta.get("gmsh_dim", dim) == dim else None
        if isinstance(t, (int, np.integer)) and (t > 0 or (t == 0 and z.kind == "cell")) and t not in used[dim]:
            out[z.id] = int(t)
            used[dim].add(int(t))
        else:
            pending.append((z, dim))
    for z, dim in pending:
        t = z.id if z.id > 0 and z.id not in used[dim] else None
        if t is None:
            t = max(used[mesh.dim] | used[mesh.dim - 1] | {z.id for z in mesh.zones} | {0}) + 1
        out[z.id] = int(t)
        used[dim].add(int(t))
    return out


def write(mesh: HybridMesh, path) -> None:
    """Write ``mesh`` as Gmsh 2.2 ASCII (see the module docstring for the tag rules)."""
    tags = physical_tags(mesh)
    out = ["$MeshFormat\n2.2 0 8\n$EndMeshFormat\n"]
    named = []
    for z in mesh.zones:
        dim = mesh.dim if z.kind == "cell" else mesh.dim - 1
        if tags[z.id] > 0:
            named.append(f'{dim} {tags[z.id]} "{z.name.replace(chr(34), chr(39))}"\n')
    if named:
        out.append(f"$PhysicalNames\n{len(named)}\n" + "".join(named) + "$EndPhysicalNames\n")
    pts = mesh.points
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    n = len(pts)
    out.append(f"$Nodes\n{n}\n")
    out.append(_nodes_text(pts))
    out.append("$EndNodes\n")
    total = mesh.n_facets + mesh.n_cells
    out.append(f"$Elements\n{total}\n")
    k0 = 1
    lut_ids = np.array(sorted(tags), np.int64)
    lut_tag = np.array([tags[i] for i in lut_ids], np.int64)
    for blocks, zs in ((mesh.facets, mesh.facet_zone), (mesh.cells, mesh.cell_zone)):
        for b, z in zip(blocks, zs):
            m = len(b)
            if not m:
                continue
            conn = b.data[:, WEDGE_PERM] if b.type == "wedge" else b.data
            ph = lut_tag[np.searchsorted(lut_ids, z)]
            rows = np.column_stack([np.arange(k0, k0 + m), np.full(m, GMSH_ID[b.type]), np.full(m, 2),
                                    ph, np.where(ph > 0, ph, 1), conn + 1])
            out.append(_format_rows(rows, "%d"))
            k0 += m
    out.append("$EndElements\n")
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write("".join(out))


def _nodes_text(pts: np.ndarray) -> str:
    n = len(pts)
    line = "%d %.17g %.17g %.17g\n"
    flat = np.empty((n, 4), dtype=object)
    flat[:, 0] = np.arange(1, n + 1).tolist()
    flat[:, 1:] = pts.tolist()
    return (line * n) % tuple(flat.ravel().tolist())
