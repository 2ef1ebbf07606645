"""Fluent/ANSYS ASCII mesh files (``.msh``) and the mesh part of ASCII case files (``.cas``).

Our own reader and writer (meshio's reader returns faces only, without volume
cells or zones).

File structure
--------------
A Fluent file is a sequence of parenthesised sections ``(index ...)``; the index
is decimal, every other number in a mesh section is hexadecimal::

    (0 "comment")                        ignored
    (1 "header")                         ignored
    (2 dim)                              2 or 3
    (10 (zone first last type [nd]) (    nodes: nd coordinates per line (decimal floats);
      x y z ...))                        zone 0 = declaration only (total count)
    (12 (zone first last type [elem]))   cells; elem 1 tri, 2 tet, 3 quad, 4 hex,
                                         5 pyramid, 6 wedge, 0 = mixed (a body of
                                         per-cell types may follow)
    (13 (zone first last bc [ftype]) (   faces: per line the face's nodes, then the
      n0 n1 ... c0 c1 ...))              cells c0 (right) and c1 (left), 0 = none;
                                         ftype 0 = mixed: each line starts with its
                                         node count
    (39|45 (id type name)(...))          zone types and names (id decimal)
    (18 ...)                             periodic shadow faces: ignored (warning)

Any other section (case-file settings, data) is skipped as a balanced
parenthesised expression; ``"strings"`` may contain parentheses. Binary
sections (``20xx``/``30xx``) raise :class:`MeshFormatError`.

Orientation
-----------
Fluent's convention, checked on the real files: in 3D the face's right-hand
normal ``(n1 - n0) x (n2 - n0)`` points into ``c0`` (``foamextend4/rotateSphere.msh``:
all 1664 rebuilt hexahedra have positive volume with this rule, all negative with
the opposite one). In 2D ``c0`` lies to the *left* of ``n0 -> n1``, i.e. the
normal ``z x (n1 - n0)`` points into ``c0`` (``openfoam13/elbow.msh``: the
centroid of ``c0`` is on the left of every face checked, and with this rule all
918 rebuilt triangles are counter-clockwise). The reader swaps the two nodes of
2D faces and then applies the 3D rule; the writer does the inverse. The tests
also check the total area/volume against the divergence-theorem sum over the
boundary faces.

Cells are rebuilt from the faces, vectorised per cell type: the incidences
(face, cell) are sorted by cell (triangle faces before quads), each face is
oriented outward for its cell, a base face gives the first nodes and the side
faces' directed edges give the rest (VTK local order of :mod:`metriccoarsen.model.cells`).

Zones
-----
* cell zones: one :class:`Zone` (kind ``'cell'``) per ``(12 ...)`` section;
  ``meta = {"fluent_type": "fluid" | "solid" | ..., "fluent_bc": header type}``.
* boundary zones: one Zone (kind ``'boundary'``) per ``(13 ...)`` section whose
  bc type is not interior (2); its faces become tagged facets (lines in 2D,
  triangles/quads in 3D), stored with their normal pointing away from ``c0``
  (outward), ``meta = {"fluent_type": "wall" | ..., "fluent_bc": bc}``.
* interior face zones (bc 2) are kept as Zone(kind ``'boundary'``, meta
  ``{"fluent_type": "interior", "fluent_bc": 2}``) *without* facets (the interior
  faces are derived from the cells), so their names and ids survive a round
  trip; ``info`` lists them with 0 faces.

Names come from the ``(45 ...)``/``(39 ...)`` sections, else ``zone_<id>``.
Nodes and cells are renumbered compactly in the order of their file index
(ranges may leave gaps and come in any order).
"""

from __future__ import annotations

import dataclasses
import re
import warnings

import numpy as np

from ..model import cells as C
from ..model.errors import InvalidMeshError, MeshFormatError
from ..model.mesh import CellBlock, HybridMesh, Zone, merge_blocks

# --------------------------------------------------------------------- tables
#: Fluent element type code -> meshio name
ELEM_TYPE = {1: "triangle", 2: "tetra", 3: "quad", 4: "hexahedron", 5: "pyramid", 6: "wedge"}
ELEM_CODE = {v: k for k, v in ELEM_TYPE.items()}

#: Fluent face-zone bc type name -> code (first name per code is the default)
BC_CODE = {
    "interior": 2,
    "wall": 3,
    "pressure-inlet": 4,
    "inlet-vent": 4,
    "intake-fan": 4,
    "pressure-outlet": 5,
    "exhaust-fan": 5,
    "outlet-vent": 5,
    "symmetry": 7,
    "periodic-shadow": 8,
    "pressure-far-field": 9,
    "velocity-inlet": 10,
    "periodic": 12,
    "fan": 14,
    "porous-jump": 14,
    "radiator": 14,
    "mass-flow-inlet": 20,
    "interface": 24,
    "parent": 31,
    "outflow": 36,
    "axis": 37,
}
BC_NAME: dict[int, str] = {}
for _n, _c in BC_CODE.items():
    BC_NAME.setdefault(_c, _n)

from ..model.geometry import MIRROR as _MIRROR  # node permutation reversing a cell's orientation

#: face counts (line, triangle, quad) of each cell type
_SIGNATURE = {
    "triangle": (3, 0, 0),
    "quad": (4, 0, 0),
    "tetra": (0, 4, 0),
    "hexahedron": (0, 0, 6),
    "wedge": (0, 2, 3),
    "pyramid": (0, 4, 1),
}

# hex digit lookup: value 0..15, -2 whitespace, -1 anything else
_HEX = np.full(256, -1, np.int8)
for _i, _ch in enumerate(b"0123456789abcdef"):
    _HEX[_ch] = _i
for _i, _ch in enumerate(b"ABCDEF"):
    _HEX[_ch] = 10 + _i
for _ch in b" \t\r\n\f\v":
    _HEX[_ch] = -2
# gather tables for digit accumulation: a bad character is -1 (all bits set), which
# keeps the accumulated token negative (sign bit survives the <= 14 later shifts by 4)
_LUT32 = np.where(_HEX >= 0, _HEX, -1).astype(np.int32)
_LUT64 = _LUT32.astype(np.int64)


# --------------------------------------------------------------------- low level
class _Src:
    """The file's bytes plus helpers for error locations."""

    def __init__(self, path: str, data: bytes):
        self.path = path
        self.data = data

    def line(self, offset: int) -> int:
        return self.data.count(b"\n", 0, max(int(offset), 0)) + 1

    def error(self, msg: str, offset: int | None = None) -> MeshFormatError:
        return MeshFormatError(msg, path=self.path, line=None if offset is None else self.line(offset))


def _hex_tokens(src: _Src, lo: int, hi: int):
    """Parse the whitespace-separated hexadecimal tokens of ``data[lo:hi]``.

    Returns (values (T,) int64, starts (T,) int64 absolute byte offsets of the
    tokens). Vectorised over bytes: tokens lie between separators (bytes <= 32);
    tokens of equal length are accumulated digit by digit (a Python loop over
    lengths and digit positions only).
    """
    b = np.frombuffer(src.data, np.uint8, count=hi - lo, offset=lo)
    sep = np.flatnonzero(b <= 32)
    bounds = np.empty(len(sep) + 2, np.int64)
    bounds[0] = -1
    bounds[1:-1] = sep
    bounds[-1] = len(b)
    starts = bounds[:-1] + 1
    lens = bounds[1:] - starts
    keep = lens > 0
    starts, lens = starts[keep], lens[keep]
    vals = np.zeros(len(starts), np.int64)
    if not len(starts):
        return vals, starts + lo
    if lens.max() > 15:
        i = int(np.argmax(lens))
        raise src.error(f"hexadecimal number too long: {bytes(b[starts[i]:starts[i] + 40])!r}", lo + int(starts[i]))
    lut = _HEX.astype(np.int64)
    uniq = np.unique(lens).tolist()
    for L in uniq:
        sel = None if len(uniq) == 1 else np.flatnonzero(lens == L)
        st = starts if sel is None else starts[sel]
        acc = np.zeros(len(st), np.int64)
        for j in range(L):
            d = lut[b[st + j]]
            if d.min() < 0:
                i = int(st[np.argmax(d < 0)])
                raise src.error(f"bad hexadecimal token {bytes(b[i:i + L]).decode('latin-1')!r}", lo + i)
            acc = (acc << 4) | d
        if sel is None:
            vals = acc
        else:
            vals[sel] = acc
    return vals, starts + lo


def _scan(src: _Src):
    """Top-level sections: list of (index, open offset, close offset) and the
    parenthesis events (offsets (P,), depth after each event (P,))."""
    data = src.data
    b = np.frombuffer(data, np.uint8)
    q = np.flatnonzero(b == 34)
    if len(q) % 2:
        raise src.error("unterminated string (odd number of '\"')", int(q[-1]))
    op = np.flatnonzero(b == 40)
    cl = np.flatnonzero(b == 41)
    if len(q):
        op = op[np.searchsorted(q, op) % 2 == 0]
        cl = cl[np.searchsorted(q, cl) % 2 == 0]
    pos = np.concatenate([op, cl])
    step = np.concatenate([np.ones(len(op), np.int64), -np.ones(len(cl), np.int64)])
    order = np.argsort(pos, kind="stable")
    pos, step = pos[order], step[order]
    depth = np.cumsum(step)
    neg = np.flatnonzero(depth < 0)
    if len(neg):
        raise src.error("unbalanced parentheses: ')' without '('", int(pos[neg[0]]))
    starts = np.flatnonzero((step == 1) & (depth == 1))
    ends = np.flatnonzero((step == -1) & (depth == 0))
    if len(depth) and depth[-1] != 0:
        o = int(pos[starts[-1]]) if len(starts) > len(ends) else int(pos[-1])
        raise src.error(
            f"truncated file or unbalanced parentheses: the section opened here is never closed "
            f"({int(depth[-1])} unclosed '(')",
            o,
        )
    # text outside sections must be blank
    prev = 0
    secs = []
    for s, e in zip(starts, ends):
        so, eo = int(pos[s]), int(pos[e])
        if data[prev:so].strip():
            raise src.error(f"unexpected text outside a section: {data[prev:so].strip()[:40]!r}", prev + (len(data[prev:so]) - len(data[prev:so].lstrip())))
        m = re.match(rb"\s*([^\s()]+)", data[so + 1 : min(eo, so + 64)])
        if not m:
            raise src.error("section without an index", so)
        try:
            idx = int(m.group(1))
        except ValueError:
            raise src.error(f"bad section index {m.group(1).decode('latin-1')!r}", so) from None
        secs.append((idx, so, eo, int(s), int(e)))
        prev = eo + 1
    if data[prev:].strip():
        raise src.error(f"unexpected text after the last section: {data[prev:].strip()[:40]!r}", prev)
    return secs, pos, depth


def _children(pos, depth, s_ev: int, e_ev: int):
    """(open, close) offsets of the direct children of the section whose events are s_ev..e_ev."""
    ps = pos[s_ev + 1 : e_ev]
    ds = depth[s_ev + 1 : e_ev]
    opens = ps[ds == 2]
    # closes back to depth 1 after an event at depth 2
    st = np.diff(np.concatenate([[1], ds]))
    closes = ps[(ds == 1) & (st == -1)]
    return list(zip(opens.tolist(), closes.tolist()))


def _check_binary(src: _Src):
    """Raise MeshFormatError at the first top-level binary section (20xx/30xx).

    Binary bodies hold arbitrary bytes (also parentheses and quotes), so this
    runs before the parenthesis scan, on the ASCII text before the match."""
    for m in re.finditer(rb"\(\s*([23]0\d\d)[\s(]", src.data):
        pre = np.frombuffer(src.data, np.uint8, count=m.start())
        q = np.flatnonzero(pre == 34)
        if len(q) % 2:
            continue  # inside a string
        op = np.flatnonzero(pre == 40)
        cl = np.flatnonzero(pre == 41)
        if len(q):
            op = op[np.searchsorted(q, op) % 2 == 0]
            cl = cl[np.searchsorted(q, cl) % 2 == 0]
        if len(op) == len(cl):
            raise src.error(
                f"binary Fluent section ({m.group(1).decode()} ...) is not supported: "
                "write the mesh/case as ASCII (in Fluent: file/binary-files? no)",
                m.start(),
            )


# --------------------------------------------------------------------- reader
def read(path) -> HybridMesh:
    """Read a Fluent ASCII mesh (``.msh``) or the mesh part of an ASCII case (``.cas``).

    Returns a HybridMesh with points (N, dim) float64, volume cells rebuilt from
    the faces (VTK order, positive orientation), tagged boundary facets per
    non-interior face zone and zones as described in the module docstring.
    Raises MeshFormatError (file and line) for malformed or binary files.
    """
    path = str(path)
    with open(path, "rb") as f:
        data = f.read()
    src = _Src(path, data)
    _check_binary(src)
    secs, pos, depth = _scan(src)

    dim = None
    node_blocks = []  # (first, last, coords (n, nd), offset)
    cell_secs = []  # (zone, first, last, type, elem, types (n,) or None, offset)
    face_secs = []  # (zone, first, last, bc, faces (n, 4) -1 padded, sizes (n,), c0, c1, offset, line_starts)
    names: dict[int, tuple[str, str]] = {}
    n_periodic = 0
    for idx, so, eo, s_ev, e_ev in secs:
        if idx in (0, 1):
            continue
        if idx == 2:
            txt = data[so + 1 : eo].split()
            try:
                dim = int(txt[1])
            except (IndexError, ValueError):
                raise src.error(f"bad dimension section {data[so:eo + 1][:40]!r}", so) from None
            if dim not in (2, 3):
                raise src.error(f"dimension must be 2 or 3, got {dim}", so)
            continue
        if idx in (39, 45):
            ch = _children(pos, depth, s_ev, e_ev)
            if not ch:
                continue
            a, b_ = ch[0]
            tok = data[a + 1 : b_].split()
            if len(tok) < 3:
                continue
            try:
                zid = int(tok[0])
            except ValueError:
                try:
                    zid = int(tok[0], 16)
                except ValueError:
                    raise src.error(f"bad zone id {tok[0]!r} in section {idx}", a) from None
            names[zid] = (tok[1].decode("latin-1"), tok[2].decode("latin-1"))
            continue
        if idx == 18:
            n_periodic += 1
            continue
        if idx not in (10, 12, 13):
            continue  # settings, data, anything else: skipped as a balanced expression
        ch = _children(pos, depth, s_ev, e_ev)
        if not ch:
            raise src.error(f"section {idx} has no header", so)
        ha, hb = ch[0]
        head, _ = _hex_tokens(src, ha + 1, hb)
        if len(head) < 4:
            raise src.error(f"section {idx} header needs at least 4 numbers, got {len(head)}", ha)
        zone, first, last, typ = (int(x) for x in head[:4])
        extra = int(head[4]) if len(head) > 4 else None
        body = ch[1] if len(ch) > 1 else None
        if idx == 10:
            if zone == 0 or body is None:
                continue
            nd = extra if extra is not None else dim
            if nd is None:
                raise src.error("node section before the dimension section (2 dim) and without nd", ha)
            n = last - first + 1
            txt = data[body[0] + 1 : body[1]].split()
            if len(txt) != n * nd:
                raise src.error(
                    f"node zone {zone}: expected {n} nodes x {nd} coordinates = {n * nd} numbers, got {len(txt)}"
                    + (" (truncated section?)" if len(txt) < n * nd else ""),
                    body[1],
                )
            try:
                xyz = np.array(txt, dtype=np.float64).reshape(n, nd)
            except ValueError:
                bad = next(t for t in txt if not _is_float(t))
                raise src.error(f"node zone {zone}: bad coordinate {bad.decode('latin-1')!r}", body[0] + data[body[0]:body[1]].find(bad)) from None
            node_blocks.append((first, last, xyz, ha))
        elif idx == 12:
            if zone == 0:
                continue
            n = last - first + 1
            types = None
            if extra == 0 and body is not None:
                vals, starts = _hex_tokens(src, body[0] + 1, body[1])
                if len(vals) != n:
                    raise src.error(f"cell zone {zone}: expected {n} cell types, got {len(vals)}", body[1])
                types = vals
                if (types == 7).any():
                    raise src.error(f"cell zone {zone}: polyhedral cells (type 7) are not supported", int(starts[np.argmax(types == 7)]))
            if extra == 7:
                raise src.error(f"cell zone {zone}: polyhedral cells (type 7) are not supported", ha)
            if extra is not None and extra not in ELEM_TYPE and extra != 0:
                raise src.error(f"cell zone {zone}: unknown element type {extra}", ha)
            cell_secs.append((zone, first, last, typ, extra, types, ha))
        else:  # 13
            if zone == 0:
                continue
            if body is None:
                raise src.error(f"face zone {zone}: no face list", hb)
            n = last - first + 1
            ftype = extra if extra is not None else 0
            vals, starts = _hex_tokens(src, body[0] + 1, body[1])
            faces, sizes, c0, c1, tok0 = _split_faces(src, vals, starts, n, ftype, dim, zone, body)
            face_secs.append((zone, first, last, typ, faces, sizes, c0, c1, ha, starts[tok0]))
    if n_periodic:
        warnings.warn(f"{path}: {n_periodic} periodic shadow section(s) (18 ...) ignored", stacklevel=2)
    if dim is None:
        dim = 3 if any(b[2].shape[1] == 3 for b in node_blocks) else 2
    if not node_blocks:
        raise src.error("no nodes (no (10 ...) section with coordinates)")
    if not face_secs:
        raise src.error("no faces (no (13 ...) section), so no cells can be built")

    # ---- nodes: compact map file index -> row, in file-index order
    node_blocks.sort(key=lambda t: t[0])
    maxn = max(b[1] for b in node_blocks)
    nmap = np.full(maxn + 1, -1, np.int64)
    defined = np.zeros(maxn + 1, bool)
    for first, last, xyz, off in node_blocks:
        if defined[first : last + 1].any():
            raise src.error(f"node range {first:x}-{last:x} overlaps another node zone", off)
        defined[first : last + 1] = True
    nmap[defined] = np.arange(int(defined.sum()))
    pts = np.concatenate([b[2] for b in node_blocks])  # sorted by first == file-index order
    if pts.shape[1] > dim:
        pts = pts[:, :dim]

    # ---- faces: global arrays, node indices mapped and checked
    F = np.concatenate([s[4] for s in face_secs])
    S = np.concatenate([s[5] for s in face_secs])
    c0 = np.concatenate([s[6] for s in face_secs])
    c1 = np.concatenate([s[7] for s in face_secs])
    fzone = np.concatenate([np.full(len(s[4]), s[0], np.int64) for s in face_secs])
    fline = np.concatenate([s[9] for s in face_secs])
    valid = F >= 0
    badn = valid & ((F > maxn) | (F < 1))
    badn[valid & ~badn] = ~defined[F[valid & ~badn]]
    if badn.any():
        j = int(np.flatnonzero(badn.any(axis=1))[0])
        node = int(F[j][badn[j]][0])
        raise src.error(f"face node {node:x} (hex) out of range: no node zone defines it (nodes 1..{maxn:x})", int(fline[j]))
    Fm = np.where(valid, nmap[np.where(valid, F, 0)], -1)
    if dim == 2:
        # 2D files put c0 on the *left* of n0 -> n1 (checked on elbow.msh); swapping the
        # two nodes gives the 3D rule (right-hand normal, here (dy, -dx), points into c0)
        Fm[:, :2] = Fm[:, 1::-1]

    # ---- cells: ids from (12) sections
    if cell_secs:
        maxc = max(s[2] for s in cell_secs)
    else:
        maxc = int(max(c0.max(initial=0), c1.max(initial=0)))
    ref = max(int(c0.max(initial=0)), int(c1.max(initial=0)))
    if ref == 0:
        raise src.error("no cells at all: no face has a cell on either side")
    if ref > maxc:
        j = int(np.flatnonzero(np.maximum(c0, c1) > maxc)[0])
        raise src.error(f"face refers to cell {max(c0[j], c1[j]):x} (hex) beyond the last declared cell {maxc:x}", int(fline[j]))
    none = (c0 == 0) & (c1 == 0)
    if none.any():
        j = int(np.flatnonzero(none)[0])
        raise src.error("face with no cell on either side (c0 = c1 = 0)", int(fline[j]))
    cdefined = np.zeros(maxc + 1, bool)
    czone = np.zeros(maxc + 1, np.int64)
    cdecl = np.zeros(maxc + 1, np.int64)  # declared element code, 0 unknown
    zone_info = []
    if cell_secs:
        for zone, first, last, typ, extra, types, off in cell_secs:
            if cdefined[first : last + 1].any():
                raise src.error(f"cell range {first:x}-{last:x} overlaps another cell zone", off)
            cdefined[first : last + 1] = True
            czone[first : last + 1] = zone
            if types is not None:
                cdecl[first : last + 1] = types
            elif extra:
                cdecl[first : last + 1] = extra
            zone_info.append((zone, typ, off))
        used = np.zeros(maxc + 1, bool)
        used[c0] = True
        used[c1] = True
        used[0] = False
        undeclared = used & ~cdefined
        if undeclared.any():
            c = int(np.flatnonzero(undeclared)[0])
            raise src.error(f"cell {c:x} (hex) is used by a face but lies in no cell zone", None)
    else:
        cdefined[1:] = True
        zid = max([s[0] for s in face_secs] + [0]) + 1
        czone[:] = zid
        zone_info.append((zid, 1, None))
    cmap = np.full(maxc + 1, -1, np.int64)
    cmap[cdefined] = np.arange(int(cdefined.sum()))
    ncell = int(cdefined.sum())
    cz = czone[cdefined]
    cdecl = cdecl[cdefined]

    cfile = np.flatnonzero(cdefined)
    sec_lo = sorted((sec[1], sec[6]) for sec in cell_secs) or [(1, None)]
    sec_first = np.array([t[0] for t in sec_lo], np.int64)

    def where(c):  # file id of compact cell c (hex text) and the offset of its (12) section
        fid = int(cfile[c])
        i = max(int(np.searchsorted(sec_first, fid, side="right")) - 1, 0)
        return f"{fid:x}", sec_lo[i][1]

    blocks, bzones = _build_cells(src, pts, Fm, S, cmap[c0], cmap[c1], ncell, cz, cdecl, dim, where)

    # ---- zones
    zones = []
    for zone, typ, off in zone_info:
        t, nm = names.get(zone, ("fluid", f"zone_{zone}"))
        zones.append(Zone(nm, "cell", zone, {"fluent_type": t, "fluent_bc": typ}))
    fblocks, fzs = [], []
    for s in face_secs:
        zone, bc = s[0], s[3]
        t, nm = names.get(zone, (BC_NAME.get(bc, "wall"), f"zone_{zone}"))
        zones.append(Zone(nm, "boundary", zone, {"fluent_type": t, "fluent_bc": bc}))
    bmask = np.zeros(len(F), bool)
    bcs = {s[0]: s[3] for s in face_secs}
    for zone, bc in bcs.items():
        if bc != 2:
            bmask |= fzone == zone
    if bmask.any():
        # stored outward: normal away from c0 (reverse the file's order), or as in the file when c0 = 0
        rev = c0[bmask] > 0
        Fb, Sb, zb = Fm[bmask], S[bmask], fzone[bmask]
        for k in np.unique(Sb):
            sel = Sb == k
            a = Fb[sel, :k]
            r = rev[sel]
            a = np.where(r[:, None], a[:, ::-1], a)
            fblocks.append(CellBlock(C.FACET_TYPE[int(k)], a))
            fzs.append(zb[sel])
    seen: dict[str, int] = {}
    for z in zones:
        seen[z.name] = seen.get(z.name, 0) + 1
    zones = [dataclasses.replace(z, name=f"{z.name}_{z.id}") if seen[z.name] > 1 else z for z in zones]
    cells, czs = merge_blocks(blocks, bzones)
    facets, fz = merge_blocks(fblocks, fzs) if fblocks else ((), ())
    try:
        return HybridMesh(points=pts, cells=cells, cell_zone=czs, facets=facets, facet_zone=fz, zones=tuple(zones))
    except InvalidMeshError as e:
        raise MeshFormatError(str(e), path=path) from None


def _is_float(t: bytes) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def _split_faces(src, vals, starts, n, ftype, dim, zone, body):
    """Face rows of one (13) section: (faces (n, 4) int64 -1 padded, sizes (n,),
    c0 (n,), c1 (n,), index of each face's first token (n,))."""
    if ftype in (2, 3, 4):
        k = ftype
        w = k + 2
        if len(vals) < n * w:
            raise src.error(
                f"face zone {zone}: {n} faces announced, but the section holds {len(vals) // w} "
                f"({len(vals)} numbers for {k}-node faces)",
                body[1],
            )
        if len(vals) > n * w:
            raise src.error(f"face zone {zone}: {len(vals) - n * w} numbers more than the {n} announced faces", int(starts[n * w]))
        a = vals.reshape(n, w)
        faces = np.full((n, 4), -1, np.int64)
        faces[:, :k] = a[:, :k]
        return faces, np.full(n, k, np.int64), a[:, k], a[:, k + 1], np.arange(n) * w
    if ftype not in (0, 5):
        raise src.error(f"face zone {zone}: unknown face type {ftype}", body[0])
    if ftype == 5:
        raise src.error(f"face zone {zone}: polygonal faces (type 5) are not supported", body[0])
    # mixed: each face is 'x n0 .. n(x-1) c0 c1'; follow the chain by pointer doubling
    T = len(vals)
    if n == 0:
        return np.zeros((0, 4), np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    nxt = np.minimum(np.arange(T) + np.minimum(vals, T) + 3, T)
    nxt = np.append(nxt, T)
    p = np.zeros(n, np.int64)
    j = np.arange(n)
    J = nxt
    k = 0
    while (1 << k) < n:
        m = ((j >> k) & 1).astype(bool)
        p[m] = J[p[m]]
        J = J[J]
        k += 1
    if (p >= T).any():
        got = int(np.argmax(p >= T))
        raise src.error(f"face zone {zone}: {n} faces announced, but the section holds {got}", body[1])
    x = vals[p]
    end = p + x + 3
    if end[-1] < T:
        raise src.error(f"face zone {zone}: numbers left after the {n} announced faces", int(starts[end[-1]]))
    if end[-1] > T:
        raise src.error(f"face zone {zone}: {n} faces announced, but the last one is cut short", body[1])
    lo, hi = (2, 2) if dim == 2 else (3, 4)
    badx = (x < lo) | (x > hi)
    if badx.any():
        i = int(np.flatnonzero(badx)[0])
        raise src.error(f"face zone {zone}: face with {int(x[i])} nodes in a {dim}D mesh (polygonal faces are not supported)", int(starts[p[i]]))
    faces = np.full((n, 4), -1, np.int64)
    for kk in range(lo, hi + 1):
        sel = np.flatnonzero(x == kk)
        if len(sel):
            faces[sel, :kk] = vals[p[sel, None] + 1 + np.arange(kk)]
    return faces, x, vals[p + x + 1], vals[p + x + 2], p


def _build_cells(src, pts, F, S, c0, c1, ncell, cz, cdecl, dim, where):
    """Volume cells from face-cell incidences, vectorised per cell type.

    F : (nf, 4) int64 compact node ids (-1 padded); S : (nf,) face sizes;
    c0, c1 : (nf,) compact cell ids (-1 none). Returns blocks and zone arrays.
    """
    # incidences: c0 sees the face's normal pointing in -> reverse to outward; c1 sees it outward
    m0 = c0 >= 0
    m1 = c1 >= 0
    icell = np.concatenate([c0[m0], c1[m1]])
    iface = np.concatenate([np.flatnonzero(m0), np.flatnonzero(m1)])
    irev = np.concatenate([np.ones(int(m0.sum()), bool), np.zeros(int(m1.sum()), bool)])
    isz = S[iface]
    order = np.argsort(icell * 8 + isz, kind="stable")  # by cell, triangles (and lines) before quads
    icell, iface, irev, isz = icell[order], iface[order], irev[order], isz[order]
    start = np.searchsorted(icell, np.arange(ncell + 1))
    cnt = [np.bincount(icell[isz == k], minlength=ncell) for k in (2, 3, 4)]
    ctype = np.full(ncell, -1, np.int64)
    names = list(_SIGNATURE)
    for t, sig in enumerate(_SIGNATURE.values()):
        ctype[(cnt[0] == sig[0]) & (cnt[1] == sig[1]) & (cnt[2] == sig[2])] = t
    if dim == 2:
        ctype[ctype >= 2] = -1
    else:
        ctype[ctype < 2] = -1
    bad = np.flatnonzero(ctype < 0)
    if len(bad):
        c = int(bad[0])
        fid, off = where(c)
        raise src.error(
            f"cell {fid} (hex) has {cnt[0][c]} edge, {cnt[1][c]} triangle and {cnt[2][c]} quad faces: "
            f"no {dim}D cell type matches ({len(bad)} such cells)",
            off,
        )
    decl = cdecl > 0
    if decl.any():
        dcode = np.array([ELEM_CODE[n] for n in names])[ctype]
        mism = decl & (cdecl != dcode)
        if mism.any():
            c = int(np.flatnonzero(mism)[0])
            fid, off = where(c)
            raise src.error(
                f"cell {fid} (hex): declared element type {int(cdecl[c])} ({ELEM_TYPE.get(int(cdecl[c]), 'unknown')}) but its faces "
                f"make a {names[ctype[c]]} ({int(mism.sum())} such cells)",
                off,
            )
    blocks, zs = [], []
    for t, name in enumerate(names):
        idx = np.flatnonzero(ctype == t)
        if not len(idx):
            continue
        nfc = sum(_SIGNATURE[name])
        inc = start[idx][:, None] + np.arange(nfc)  # (m, nfc) incidence positions
        fid = iface[inc]
        rv = irev[inc]
        sz = isz[inc]
        conn = _assemble(src, name, F[fid], sz, rv, idx, where)
        blocks.append(CellBlock(name, conn))
        zs.append(cz[idx])
    return blocks, zs


def _orient(fn, k, rv):
    """(m, k) face nodes oriented outward: reversed where rv."""
    a = fn[:, :k]
    return np.where(rv[:, None], a[:, ::-1], a)


def _next_node(edges_from, edges_to, node, mask=None):
    """For each row, the end of the directed edge (edges_from (m, e) -> edges_to
    (m, e)) starting at node (m,), among the edges where mask (m, e) is True;
    returns (m,) node ids and a (m,) found mask."""
    hit = edges_from == node[:, None]
    if mask is not None:
        hit &= mask
    j = np.argmax(hit, axis=1)
    return edges_to[np.arange(len(node)), j], hit.any(axis=1)


def _assemble(src, name, fn, sz, rv, idx, where):
    """Cell connectivity (m, k) in VTK order from its faces.

    fn : (m, nf, 4) face nodes, sz : (m, nf) sizes (sorted: small first),
    rv : (m, nf) True where the face must be reversed to point outward.
    """
    m = len(idx)
    faces = [_orient(fn[:, j], int(sz[0, j]), rv[:, j]) for j in range(fn.shape[1])]
    ok = np.ones(m, bool)
    if name in ("triangle", "quad"):
        # outward edges chain counter-clockwise: a->b, b->c, ...
        e = np.stack(faces, axis=1)  # (m, ne, 2)
        a, b = e[:, 0, 0], e[:, 0, 1]
        if name == "triangle":
            c, f1 = _next_node(e[:, :, 0], e[:, :, 1], b)
            conn = np.stack([a, b, c], axis=1)
            ok &= f1
        else:
            c, f1 = _next_node(e[:, :, 0], e[:, :, 1], b)
            d, f2 = _next_node(e[:, :, 1], e[:, :, 0], a)  # edge ending at a starts at d
            conn = np.stack([a, b, c, d], axis=1)
            ok &= f1 & f2
    elif name in ("tetra", "pyramid"):
        # base outward (tet: face (0,2,1); pyramid: quad (0,3,2,1)); apex = node of another face not in base
        if name == "tetra":
            base = faces[0]
            other = faces[1]
        else:
            base = faces[4]
            other = faces[0]
        notin = ~(other[:, :, None] == base[:, None, :]).any(axis=2)
        ok &= notin.sum(axis=1) == 1
        apex = other[np.arange(m), np.argmax(notin, axis=1)]
        if name == "tetra":
            conn = np.stack([base[:, 0], base[:, 2], base[:, 1], apex], axis=1)
        else:
            conn = np.stack([base[:, 0], base[:, 3], base[:, 2], base[:, 1], apex], axis=1)
    else:
        # wedge: base triangle outward = VTK (0,1,2); hex: base quad outward = (0,3,2,1)
        if name == "wedge":
            base = faces[0]
            bottom = base
            sides = faces[2:]
        else:
            base = faces[0]
            bottom = base[:, [0, 3, 2, 1]]
            sides = faces[1:]
        # directed edges of the side faces; from each bottom node one goes up (end not in base)
        ef = np.concatenate([s for s in sides], axis=1)
        et = np.concatenate([np.roll(s, -1, axis=1) for s in sides], axis=1)
        up = ~(et[:, :, None] == bottom[:, None, :]).any(axis=2)  # edge ends off the base
        tops = []
        for i in range(bottom.shape[1]):
            t, f = _next_node(ef, et, bottom[:, i], mask=up)
            tops.append(t)
            ok &= f
        conn = np.concatenate([bottom, np.stack(tops, axis=1)], axis=1)
    if not ok.all():
        fid, off = where(int(idx[np.flatnonzero(~ok)[0]]))
        raise src.error(f"cell {fid} (hex, {name}): its faces do not close up consistently ({int((~ok).sum())} such cells)", off)
    return conn


# --------------------------------------------------------------------- writer
def _fmt_rows(fmt: str, a: np.ndarray, chunk: int = 200_000):
    """Yield text chunks of rows of ``a`` formatted with the per-row ``fmt``."""
    for s in range(0, len(a), chunk):
        part = a[s : s + chunk]
        yield (fmt * len(part)) % tuple(part.ravel().tolist())


def _same_orientation(f, g):
    """(T,) bool: rows of f (T, k) are cyclic rotations of rows of g (T, k) (same node set)."""
    k = f.shape[1]
    if k == 2:
        return f[:, 0] == g[:, 0]
    p = np.argmax(g == f[:, :1], axis=1)
    return f[:, 1] == g[np.arange(len(f)), (p + 1) % k]


def _safe_name(s: str) -> str:
    return re.sub(r"[\s()\"]+", "_", str(s)) or "zone"


def write(mesh: HybridMesh, path) -> None:
    """Write ``mesh`` as a Fluent ASCII mesh (also used for ``.cas``).

    Nodes in one zone; cells per cell zone (element types, mixed zones with a
    type body); faces: the interior faces in one interior zone (named after the
    mesh's first interior zone, else ``interior``), tagged facets per boundary
    zone, untagged boundary faces in ``default_boundary``; (45 ...) names and
    types (``Zone.meta['fluent_type']``, else ``wall`` / ``fluid``). Face lines
    are ``n0 .. c0 c1`` with the normal pointing into c0 (c1 = 0 on the boundary).

    Details: zone ids are kept when all are positive (else all are shifted to
    start at 1); the node zone and new zones take the next free ids. Cells are
    numbered zone by zone (stable), so a multi-zone mesh may come back with
    cells reordered inside a type block. Tagged facets keep their order and
    orientation (a facet shared by two cells, e.g. a baffle, keeps both cells);
    all interior faces go into the first interior zone (further interior zones
    are dropped). Names are written with whitespace and parentheses replaced by
    ``_``. Cells with a negative signed area/volume are written mirrored
(a warning in 3D or when only some 2D cells are clockwise); a surface mesh (2D cells
    in non-planar 3D) raises InvalidMeshError, as does a face shared by more
    than two cells or a tagged facet that is no cell face.
    """
    path = str(path)
    dim = mesh.dim
    pts = np.asarray(mesh.points)
    if dim == 2:
        if mesh.gdim == 3:
            if mesh.is_surface:
                raise InvalidMeshError(f"{path}: Fluent files cannot hold a surface mesh (2D cells in 3D)")
            pts = pts[:, :2]
    from ..model.geometry import signed_measure

    # Fluent's face orientation cannot express a mirrored cell: write cells with a
    # negative signed area/volume in their mirrored node order (2D: clockwise ->
    # counter-clockwise)
    blocks, nflip, ntot = [], 0, 0
    for b in mesh.cells:
        neg = signed_measure(pts, b.type, b.data) < 0
        d = b.data
        if neg.any():
            d = d.copy()
            d[neg] = d[neg][:, _MIRROR[b.type]]
        nflip += int(neg.sum())
        ntot += len(d)
        blocks.append(CellBlock(b.type, d))
    if nflip and (dim == 3 or nflip < ntot):
        warnings.warn(
            f"{path}: {nflip} of {ntot} cells have a negative signed {'volume' if dim == 3 else 'area'}; "
            "they are written mirrored (Fluent faces cannot express inverted cells)",
            stacklevel=3,
        )
    # ---- zone ids: keep the mesh's where positive
    ids = [z.id for z in mesh.zones]
    shift = 0 if not ids or min(ids) >= 1 else 1 - min(ids)
    nextid = (max(ids) + shift + 1) if ids else 1
    node_zone = nextid
    nextid += 1
    zid = {z.id: z.id + shift for z in mesh.zones}
    # ---- cells: file numbering grouped by zone (stable)
    gz = np.concatenate([np.asarray(z) for z in mesh.cell_zone])
    gt = np.concatenate([np.full(len(b), ELEM_CODE[b.type], np.int64) for b in blocks])
    nc = len(gz)
    czones = [z for z in mesh.zones if z.kind == "cell"]
    cids = np.array([z.id for z in czones], np.int64)
    srt_ids = np.argsort(cids, kind="stable")
    zp = srt_ids[np.searchsorted(cids[srt_ids], gz)]  # position of each cell's zone in czones
    corder = np.lexsort((np.arange(nc), zp))
    cfile = np.empty(nc, np.int64)
    cfile[corder] = np.arange(1, nc + 1)
    # ---- all cell faces (outward), per size
    off = np.concatenate([[0], np.cumsum([len(b) for b in blocks])])
    by_k: dict[int, list] = {}
    own_k: dict[int, list] = {}
    for bi, b in enumerate(blocks):
        gid = np.arange(off[bi], off[bi + 1])
        for f in C.FACES[b.type]:
            by_k.setdefault(len(f), []).append(b.data[:, list(f)])
            own_k.setdefault(len(f), []).append(gid)
    fac_k: dict[int, list] = {}
    fz_k: dict[int, list] = {}
    for b, z in zip(mesh.facets, mesh.facet_zone):
        fac_k.setdefault(b.data.shape[1], []).append(b.data)
        fz_k.setdefault(b.data.shape[1], []).append(np.asarray(z))
    from ..model.topology import unique_rows

    interior_zone = next((z for z in mesh.zones if z.kind == "boundary" and z.meta.get("fluent_type") == "interior"), None)
    INT, DEF = -1, -2  # pseudo zone ids for interior / default boundary
    out_nodes, out_c0, out_c1, out_zone, out_k, out_key = [], [], [], [], [], []
    for k, parts in by_k.items():
        a = np.concatenate(parts)
        o = np.concatenate(own_k[k])
        M = len(a)
        f = np.concatenate(fac_k[k]) if k in fac_k else np.zeros((0, k), np.int64)
        fz = np.concatenate(fz_k[k]) if k in fz_k else np.zeros(0, np.int64)
        u, inv, _ = unique_rows(np.sort(np.concatenate([a, f]), axis=1))
        U = len(u)
        ia, ifc = inv[:M], inv[M:]
        ncells = np.bincount(ia, minlength=U)
        if (ncells > 2).any():
            g = int(np.flatnonzero(ncells > 2)[0])
            raise InvalidMeshError(f"{path}: face {u[g].tolist()} is shared by {int(ncells[g])} cells (non-conforming mesh)")
        if len(ifc) and (ncells[ifc] == 0).any():
            j = int(np.flatnonzero(ncells[ifc] == 0)[0])
            raise InvalidMeshError(f"{path}: tagged facet {f[j].tolist()} is not a face of any cell")
        srt = np.argsort(ia, kind="stable")
        gstart = np.searchsorted(ia[srt], np.arange(U))
        first = srt[gstart]
        second = np.where(ncells == 2, srt[np.minimum(gstart + 1, M - 1)], -1)
        A = o[first]
        B = np.where(second >= 0, o[np.maximum(second, 0)], -1)
        nodes = a[first].copy()  # outward of A: normal points into B
        cc0 = B.copy()
        cc1 = A.copy()
        bnd = ncells == 1
        nodes[bnd] = nodes[bnd, ::-1]  # into A
        cc0[bnd] = A[bnd]
        cc1[bnd] = -1
        zone = np.where(bnd, DEF, INT)
        okey = np.arange(U)  # order inside a zone: tagged facets keep their order
        okey[ifc] = np.arange(len(ifc))
        if len(ifc):
            g = ifc
            same = _same_orientation(f, a[first[g]])
            fb = bnd[g]
            # reversed(facet) points into the cell the facet is outward of
            nodes[g] = np.where((same | ~fb)[:, None], f[:, ::-1], f)
            X = np.where(same, A[g], B[g])
            Y = np.where(same, B[g], A[g])
            cc0[g] = np.where(fb, A[g], X)
            cc1[g] = np.where(fb, -1, Y)
            zone[g] = fz
        if dim == 2:
            nodes = nodes[:, ::-1]  # 2D files: c0 on the left of n0 -> n1 (see read)
        out_nodes.append(nodes)
        out_c0.append(cc0)
        out_c1.append(cc1)
        out_zone.append(zone)
        out_k.append(np.full(U, k, np.int64))
        out_key.append(okey)
    # ---- face zone order: interior, mesh boundary zones, default
    bzones = [z for z in mesh.zones if z.kind == "boundary" and z is not interior_zone]
    seq = [(INT, interior_zone)] + [(z.id, z) for z in bzones] + [(DEF, None)]
    used_names = {_safe_name(z.name) for z in mesh.zones}
    lines = []
    lines.append('(0 "metriccoarsen Fluent ASCII mesh")\n')
    lines.append(f"({2} {dim})\n")
    N = len(pts)
    allz = np.concatenate(out_zone)
    NF = len(allz)
    lines.append(f"(10 (0 1 {N:x} 0 {dim}))\n")
    lines.append(f"(12 (0 1 {nc:x} 0 0))\n")
    lines.append(f"(13 (0 1 {NF:x} 0 0))\n")
    lines.append(f"(10 ({node_zone:x} 1 {N:x} 1 {dim})(\n")
    lines.extend(_fmt_rows(" ".join(["%r"] * dim) + "\n", pts.astype(np.float64)))
    lines.append("))\n")
    zone_decl = []
    for z in czones:
        sel = np.sort(cfile[gz == z.id])
        if not len(sel):
            continue
        types = gt[corder][sel - 1]
        t = z.meta.get("fluent_type", "fluid")
        bc = int(z.meta.get("fluent_bc", 1))
        lo, hi = int(sel[0]), int(sel[-1])
        if (types == types[0]).all():
            lines.append(f"(12 ({zid[z.id]:x} {lo:x} {hi:x} {bc:x} {int(types[0]):x}))\n")
        else:
            lines.append(f"(12 ({zid[z.id]:x} {lo:x} {hi:x} {bc:x} 0)(\n")
            lines.extend(_fmt_rows("%x\n", types[:, None]))
            lines.append("))\n")
        zone_decl.append((zid[z.id], t, _safe_name(z.name)))
    fstart = 1
    for key, z in seq:
        parts = []
        for nodes, cc0, cc1, zz, kk, ok in zip(out_nodes, out_c0, out_c1, out_zone, out_k, out_key):
            sel = np.flatnonzero(zz == key)
            sel = sel[np.argsort(ok[sel], kind="stable")]
            if len(sel):
                parts.append((int(kk[0]), nodes[sel], cfile[cc0[sel]], np.where(cc1[sel] >= 0, cfile[np.maximum(cc1[sel], 0)], 0)))
        n = sum(len(p[1]) for p in parts)
        if z is not None and n == 0 and key != INT:
            continue
        if n == 0 and key in (INT, DEF):
            continue
        if key == INT:
            if z is not None:
                fid, name = zid[z.id], _safe_name(z.name)
            else:
                fid, name = nextid, "interior"
                nextid += 1
                while name in used_names:
                    name += "_"
            t, bc = "interior", 2
        elif key == DEF:
            fid, name = nextid, "default_boundary"
            nextid += 1
            while name in used_names:
                name += "_"
            t, bc = "wall", 3
        else:
            fid, name = zid[z.id], _safe_name(z.name)
            t = z.meta.get("fluent_type", "wall")
            bc = int(z.meta.get("fluent_bc", BC_CODE.get(t, 3)))
        mixed = len(parts) > 1
        ftype = 0 if mixed else (parts[0][0] if dim == 3 else 2)
        lines.append(f"(13 ({fid:x} {fstart:x} {fstart + n - 1:x} {bc:x} {ftype:x})(\n")
        for k, nodes, a0, a1 in parts:
            cols = [nodes + 1, a0[:, None], a1[:, None]]
            if mixed:
                cols.insert(0, np.full((len(nodes), 1), k, np.int64))
            rows = np.concatenate(cols, axis=1)
            lines.extend(_fmt_rows(" ".join(["%x"] * rows.shape[1]) + "\n", rows))
        lines.append("))\n")
        fstart += n
        zone_decl.append((fid, t, name))
    for fid, t, name in zone_decl:
        lines.append(f"(45 ({fid} {t} {name})())\n")
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.writelines(lines)
