"""SU2 native mesh format (ASCII ``.su2``), read and write.

Layout of a single-zone file (keys case-insensitive, ``%`` starts a comment,
sections in any order)::

    NDIME= 2
    NELEM= 3                  % then one element per line:
    5 0 1 2 0                 %   VTK type id, node indices, optional element index
    9 1 3 4 2 1
    ...
    NPOIN= 5                  % may carry a second number (domain points)
    0.0 0.0 0                 % NDIME coordinates, optional trailing index
    ...
    NMARK= 2
    MARKER_TAG= airfoil
    MARKER_ELEMS= 2
    3 0 1                     % boundary elements: type id + nodes
    ...

A multi-zone file starts with ``NZONE= k`` and has ``k`` blocks, each opened by
``IZONE= i`` with its own NDIME/NELEM/NPOIN/NMARK, node indices local to the
zone. Sections this module does not use (``FFD_*``, ``NPERIODIC``,
``PERIODIC_INDEX``, ...) are skipped.

Mapping to :class:`~metriccoarsen.model.mesh.HybridMesh`:

* one CellBlock per element type, in ``cells.TYPE_ORDER``, rows in file order;
  ``cell_data["su2:index"]`` (int64) holds each cell's position in the file's
  element list (zones concatenated), so the writer can restore the original
  order;
* one cell zone, ``fluid`` (id 0); with NZONE > 1 one cell zone ``zone_<i>``
  per IZONE block (ids M+1 ... M+k, M = total markers), points and cells of the
  zones concatenated in file order with the point indices offset;
* one boundary zone per marker, named by its MARKER_TAG, ids 1..M in file
  order, ``meta={"su2_marker": index in its zone's marker list}`` (plus
  ``"su2_zone"`` in multi-zone files); facets grouped per type, rows ordered
  by marker then by file order.

Node order: SU2 uses VTK's type ids *and* VTK's local node order, which is
ours (:mod:`metriccoarsen.model.cells`), so connectivity is taken as is. In
particular SU2's prism face table (``CPrismConnectivity::Faces`` in SU2's
``CPrism.hpp``: ``{3,4,1,0}, {5,2,1,4}, {2,5,3,0}, {0,1,2}, {5,4,3}``) lists the
same faces with the same rotational sense as ``cells.FACES["wedge"]`` (each a
cyclic shift of ours), and likewise its hexahedron table equals ours, so SU2's
prisms have VTK's orientation (base 0,1,2 clockwise seen from the top), not
Gmsh's. The real SU2 test meshes agree: all 7758 prisms of
sphere__slice_2syms.su2 and all 4128 of MixElemsKnowles__mesh.su2 are positive
in our convention. Individual elements may still be mirrored in the data:
SU2 accepts that because it re-orients negative-volume elements on loading
(``CPhysicalGeometry::Check_IntElem_Orientation``, option
``REORIENT_ELEMENTS``). MixElemsKnowles__mesh.su2 has all 3680 hexahedra and
2624 of 3936 pyramids mirrored (every corner Jacobian negative), and
cylinder__mesh_cylinder.su2 mixes clockwise and counter-clockwise quads (1843 /
722). ``read`` keeps the file's node order; ``read(path, reorient=True)`` does
what SU2 does and flips mirrored elements (all corner Jacobians negative, in
2D: clockwise) so that all become positive; folded elements with mixed signs
are left as they are.

Parsing is in bulk: the file is read once as bytes, line and token boundaries
are found with numpy on the byte array, and each section is converted by one
``np.fromstring`` call; Python loops run over sections only (a slow, exact
scan runs only to locate a bad token for the error message).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..model import cells as C
from ..model.errors import InvalidMeshError, MeshFormatError
from ..model.mesh import CellBlock, HybridMesh, Zone

__all__ = ["read", "write", "reorient"]

# --------------------------------------------------------------------------- tables
_NN = np.full(256, -1, np.int64)  # VTK id -> number of nodes (-1 unknown)
for _name, _vid in C.VTK_ID.items():
    if _name != "vertex":
        _NN[_vid] = C.NUM_NODES[_name]
_KEY_RE = re.compile(r"[A-Z_][A-Z0-9_]*")


def _fromstring(buf: bytes, dtype) -> np.ndarray | None:
    """All whitespace-separated numbers of ``buf``, or None if one does not parse
    (numpy >= 2.? raises; numpy 1.26 warns and returns a prefix: both -> None,
    callers compare the count)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return np.fromstring(buf, dtype=dtype, sep=" ")
    except ValueError:
        return None


class _Text:
    """The file as bytes, with per-line token counts and keyword lines.

    Attributes (L = number of lines):
    ``start``/``end`` : (L,) int64 byte offsets of each line;
    ``ntok`` : (L,) int64 tokens per line (comments removed);
    ``nonblank`` : (B,) int64 indices of lines with a token;
    ``is_kw`` : (L,) bool, the line contains ``=``.
    """

    def __init__(self, data: bytes, path: str):
        self.path = path
        if b"%" in data:
            data = re.sub(rb"%[^\n]*", b"", data)  # keeps the newlines: line numbers hold
        self.data = data
        u = np.frombuffer(data, np.uint8)
        nl = np.flatnonzero(u == 10)
        self.start = np.concatenate([[0], nl + 1]).astype(np.int64)
        self.end = np.concatenate([nl, [len(u)]]).astype(np.int64)
        # token starts: a non-blank byte after a blank one (bytes <= 32 are blanks:
        # space, tab, CR, LF, VT, FF; other control bytes then fail in the number parser)
        ws = u <= 32
        st = ~ws
        st[1:] &= ws[:-1]
        # tokens per line = token starts between consecutive line starts
        ts = np.flatnonzero(st)
        k = np.searchsorted(ts, self.start)
        ntok = np.diff(np.append(k, len(ts))).astype(np.int64)
        self.ntok = ntok
        self.nonblank = np.flatnonzero(self.ntok > 0)
        kw = np.unique(np.searchsorted(nl, np.flatnonzero(u == 61)))
        self.is_kw = np.zeros(len(self.start), bool)
        self.is_kw[kw] = True
        self.kw_lines = kw

    def line(self, i: int) -> str:
        return self.data[self.start[i]:self.end[i]].decode("latin-1").strip()

    def err(self, msg: str, line_index: int | None = None) -> MeshFormatError:
        return MeshFormatError(msg, path=self.path, line=None if line_index is None else int(line_index) + 1)

    # ---------------------------------------------------------------- sections
    def rows(self, kw_line: int, n: int, what: str) -> np.ndarray:
        """Indices of the ``n`` non-blank lines after keyword line ``kw_line``."""
        p = int(np.searchsorted(self.nonblank, kw_line, side="right"))
        rows = self.nonblank[p:p + n]
        hit = self.is_kw[rows]
        if hit.any():
            k = int(np.argmax(hit))
            raise self.err(
                f"truncated {what} section: {n} lines announced, but line {int(rows[k]) + 1} "
                f"({self.line(rows[k])!r}) starts another section after {k}",
                rows[k],
            )
        if len(rows) < n:
            raise self.err(
                f"truncated {what} section: {n} lines announced, only {len(rows)} before the end of the file",
                self.nonblank[-1],
            )
        if p + n < len(self.nonblank) and not self.is_kw[self.nonblank[p + n]]:
            nxt = int(self.nonblank[p + n])
            warnings.warn(
                f"{self.path}:{nxt + 1}: data line {self.line(nxt)!r} after the {n} lines of the {what} "
                f"section (line {kw_line + 1}) is ignored: is the announced count too small?",
                stacklevel=4,
            )
        return rows

    def numbers(self, rows: np.ndarray, dtype, what: str) -> np.ndarray:
        """The numbers on lines ``rows`` (consecutive non-blank lines), flat."""
        if len(rows) == 0:
            return np.zeros(0, dtype)
        buf = self.data[self.start[rows[0]]:self.end[rows[-1]]]
        want = int(self.ntok[rows].sum())
        v = _fromstring(buf, dtype)
        if v is not None and len(v) == want:
            return v
        self._bad_token(rows, dtype, what)

    def _bad_token(self, rows, dtype, what):
        is_int = np.dtype(dtype).kind == "i"
        for r in rows:  # error path only: locate the offending token exactly
            for tok in self.line(r).split():
                if not _token_ok(tok, is_int):
                    kind = "an integer" if is_int else "a number"
                    raise self.err(f"{what}: {tok!r} is not {kind}", r)
        raise self.err(f"{what}: cannot parse the numbers of this section", rows[0])


def _token_ok(tok: str, is_int: bool) -> bool:
    if "_" in tok:
        return False
    if is_int:
        return re.fullmatch(r"[+-]?[0-9]+", tok) is not None and abs(int(tok)) < 2**63
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _first_int(t: _Text, i: int, key: str, val: str) -> int:
    tok = val.split()
    try:
        n = int(tok[0])
    except (IndexError, ValueError):
        raise t.err(f"{key}= needs a non-negative integer, got {val!r}", i) from None
    if n < 0:
        raise t.err(f"{key}= needs a non-negative integer, got {n}", i)
    return n


def _elements(t: _Text, rows: np.ndarray, what: str):
    """Parse element lines: ``{type: (conn (n,k) int64, pos (n,) int64)}``,
    pos = position in the section; also returns ``types`` (m,) VTK ids."""
    v = t.numbers(rows, np.int64, what)
    cnt = t.ntok[rows]
    off = np.cumsum(cnt) - cnt
    vid = v[off]
    bad = (vid < 0) | (vid > 255)
    k = np.where(bad, -1, _NN[np.clip(vid, 0, 255)])
    bad = k < 0
    if bad.any():
        i = int(np.argmax(bad))
        raise t.err(
            f"{what}: unknown element type id {int(vid[i])} (known VTK ids: "
            f"{', '.join(f'{C.VTK_ID[n]} {n}' for n in C.TYPE_ORDER)})",
            rows[i],
        )
    extra = cnt - 1 - k
    bad = (extra != 0) & (extra != 1)  # 1 = trailing element index
    if bad.any():
        i = int(np.argmax(bad))
        name = C.VTK_NAME[int(vid[i])]
        raise t.err(
            f"{what}: {name} (type {int(vid[i])}) needs {int(k[i])} node indices "
            f"(+ optional index), line has {int(cnt[i]) - 1} numbers after the type",
            rows[i],
        )
    out = {}
    for name in C.TYPE_ORDER:
        sel = np.flatnonzero(vid == C.VTK_ID[name])
        if len(sel):
            kk = C.NUM_NODES[name]
            out[name] = (v[off[sel, None] + 1 + np.arange(kk)], sel)
    return out, vid


def _points(t: _Text, rows: np.ndarray, ndim: int, what: str) -> np.ndarray:
    v = t.numbers(rows, np.float64, what)
    cnt = t.ntok[rows]
    bad = (cnt < ndim) | (cnt > ndim + 2)  # x y [z] [index] (rae2822: x y 0 index)
    if bad.any():
        i = int(np.argmax(bad))
        raise t.err(f"{what}: NDIME={ndim} needs {ndim} coordinates (+ optional index), line has {int(cnt[i])} numbers", rows[i])
    if len(cnt) and (cnt == cnt[0]).all():
        p = v.reshape(len(cnt), int(cnt[0]))[:, :ndim]
    else:
        off = np.cumsum(cnt) - cnt
        p = v[off[:, None] + np.arange(ndim)]
    p = np.ascontiguousarray(p)
    fin = np.isfinite(p).all(axis=1)
    if not fin.all():
        i = int(np.argmin(fin))
        raise t.err(f"{what}: point {i} has a non-finite coordinate {p[i].tolist()}", rows[i])
    return p


class _Zone:
    def __init__(self, label, line):
        self.label = label
        self.line = line
        self.ndime = None
        self.nelem = None  # (kw line, rows)
        self.npoin = None
        self.nmark = None
        self.markers = []  # [name, kw line, rows or None]

    @property
    def empty(self):
        return self.nelem is None and self.npoin is None and self.nmark is None and not self.markers


def _scan(t: _Text):
    """Walk the keyword lines; returns (zones, nzone, global ndime)."""
    zones = [_Zone(None, 0)]
    nzone = None
    gdime = None
    for i in t.kw_lines.tolist():
        s = t.line(i)
        key, _, val = s.partition("=")
        key = key.strip().upper()
        val = val.strip()
        z = zones[-1]
        if key == "NDIME":
            n = _first_int(t, i, key, val)
            if n not in (2, 3):
                raise t.err(f"NDIME= must be 2 or 3, got {n}", i)
            if z.empty and len(zones) == 1 and z.label is None:
                gdime = n
            z.ndime = n
        elif key == "NZONE":
            nzone = _first_int(t, i, key, val)
        elif key == "IZONE":
            label = _first_int(t, i, key, val)
            if z.empty and z.label is None:
                zones[-1] = _Zone(label, i)
                zones[-1].ndime = z.ndime
            else:
                zones.append(_Zone(label, i))
        elif key == "NELEM":
            if z.nelem is not None:
                raise t.err(f"second NELEM= section in {'zone ' + str(z.label) if z.label is not None else 'the file'} (first at line {z.nelem[0] + 1})", i)
            z.nelem = (i, t.rows(i, _first_int(t, i, key, val), "NELEM"))
        elif key == "NPOIN":
            if z.npoin is not None:
                raise t.err(f"second NPOIN= section (first at line {z.npoin[0] + 1})", i)
            z.npoin = (i, t.rows(i, _first_int(t, i, key, val), "NPOIN"))
        elif key == "NMARK":
            z.nmark = (i, _first_int(t, i, key, val))
        elif key == "MARKER_TAG":
            if not val:
                raise t.err("MARKER_TAG= without a name", i)
            z.markers.append([val, i, None])
        elif key == "MARKER_ELEMS":
            if not z.markers or z.markers[-1][2] is not None:
                raise t.err("MARKER_ELEMS= without a preceding MARKER_TAG=", i)
            n = _first_int(t, i, key, val)
            z.markers[-1][2] = t.rows(i, n, f"MARKER_ELEMS of marker {z.markers[-1][0]!r}")
        elif not _KEY_RE.fullmatch(key):
            raise t.err(f"malformed keyword line {s!r}", i)
        # other keys (FFD_*, NPERIODIC, PERIODIC_INDEX, ...): ignored with their data
    return zones, nzone, gdime


from ..model.geometry import MIRROR as _MIRROR  # noqa: E402  node permutation reversing a cell's orientation


def reorient(mesh: HybridMesh) -> HybridMesh:
    """Flip mirrored cells, as SU2 does on loading (REORIENT_ELEMENTS).

    A cell is mirrored when *all* its corner Jacobians are negative (2D:
    clockwise); its nodes are permuted with ``_MIRROR``, so that afterwards
    every unfolded cell is positive (2D: counter-clockwise), as in SU2. Cells
    with mixed signs (folded) and surface meshes are left unchanged.
    Returns a new mesh (the same object if nothing is flipped); rows, zones
    and cell data keep their positions.
    """
    from ..model.geometry import corner_dets

    if mesh.dim == 2 and mesh.gdim == 3:
        return mesh
    blocks, changed = [], False
    for b in mesh.cells:
        d = b.data
        if len(d):
            flip = (corner_dets(mesh.points, b.type, d) < 0).all(axis=1)
            if flip.any():
                d = d.copy()
                d[flip] = d[flip][:, _MIRROR[b.type]]
                changed = True
        blocks.append(CellBlock(b.type, d))
    return mesh.replace(cells=tuple(blocks)) if changed else mesh


def read(path, *, reorient: bool = False) -> HybridMesh:
    """Read an ASCII SU2 mesh.

    ``reorient=True`` flips mirrored elements after reading (see
    :func:`reorient`); the default keeps the file's node order.

    Returns a HybridMesh with (N, NDIME) float64 points, one int64 CellBlock per
    element type, boundary facets from the markers and the zones described in
    the module docstring. Raises MeshFormatError (file and line) for any
    malformed input: missing NDIME/NELEM/NPOIN, truncated sections, bad tokens,
    unknown type ids, wrong node counts, out-of-range indices, repeated nodes,
    non-finite coordinates, boundary elements of the wrong dimension.
    """
    path = str(path)
    data = Path(path).read_bytes()
    t = _Text(data, path)
    if len(t.nonblank) == 0:
        raise t.err("empty file: not an SU2 mesh")
    zones, nzone, gdime = _scan(t)
    multi = nzone is not None and nzone > 1
    if multi:
        if any(z.label is None for z in zones) or len(zones) != nzone:
            raise t.err(
                f"NZONE= {nzone} but {sum(z.label is not None for z in zones)} IZONE= blocks"
                + (" and data before the first IZONE=" if zones[0].label is None and not zones[0].empty else "")
            )
    elif len(zones) > 1:
        raise t.err(f"{len(zones)} IZONE= blocks without NZONE= (or NZONE= 1)", zones[1].line)

    pts_all, cells_by, facets_by = [], {}, {}
    names_zone = []  # (name, kind, meta) in id order after the cell zones
    n_pt = 0
    n_el = 0
    mk_total = sum(len(z.markers) for z in zones)
    cell_zone_ids = []
    for zi, z in enumerate(zones):
        where = f"zone {z.label} (IZONE at line {z.line + 1})" if multi else "the file"
        ndime = z.ndime or gdime
        if ndime is None:
            raise t.err(f"no NDIME= in {where}")
        if z.nelem is None:
            raise t.err(f"no NELEM= section in {where}")
        if z.npoin is None:
            raise t.err(f"no NPOIN= section in {where}")
        pts = _points(t, z.npoin[1], ndime, "NPOIN")
        npz = len(pts)
        if multi and pts_all and pts.shape[1] != pts_all[0].shape[1]:
            raise t.err(f"zone {z.label}: NDIME={ndime} differs from the first zone's", z.line)
        els, vid = _elements(t, z.nelem[1], "NELEM")
        if not els:
            raise t.err(f"NELEM= 0 in {where}: no elements", z.nelem[0])
        dims = {C.CELL_DIM[n] for n in els}
        rows = z.nelem[1]
        if max(dims) > ndime:
            name = next(n for n in els if C.CELL_DIM[n] > ndime)
            raise t.err(f"NELEM: {name} element in an NDIME={ndime} file", rows[els[name][1][0]])
        if len(dims) > 1 or min(dims) < 2:
            # minority dimension is the culprit
            name = min(els, key=lambda n: (len(els[n][1]), C.TYPE_ORDER.index(n)))
            raise t.err(
                f"NELEM: {name} element among {'/'.join(sorted(els))} elements: volume elements must all be "
                f"{'2D' if ndime == 2 else '2D or all 3D'}",
                rows[els[name][1][0]],
            )
        dim = dims.pop()
        cz = (mk_total + zi + 1) if multi else 0
        cell_zone_ids.append((f"zone_{z.label}" if multi else "fluid", cz, {"su2_zone": z.label} if multi else {}))
        for name, (conn, sel) in els.items():
            _check_nodes(t, conn, npz, rows[sel], "NELEM", name)
            cells_by.setdefault(name, []).append((conn + n_pt, sel + n_el, np.full(len(sel), cz, np.int64)))
        # markers
        if z.nmark is not None and z.nmark[1] != len(z.markers):
            raise t.err(f"NMARK= {z.nmark[1]} but {len(z.markers)} MARKER_TAG= in {where}", z.nmark[0])
        for mi, (mname, mline, mrows) in enumerate(z.markers):
            if mrows is None:
                raise t.err(f"marker {mname!r} has no MARKER_ELEMS=", mline)
            what = f"marker {mname!r}"
            if len(mrows):
                fels, _ = _elements(t, mrows, what)
            else:
                fels = {}
            zid = len(names_zone) + 1
            meta = {"su2_marker": mi}
            if multi:
                meta["su2_zone"] = z.label
            names_zone.append((mname, zid, meta))
            for name, (conn, sel) in fels.items():
                if C.CELL_DIM[name] != dim - 1:
                    raise t.err(
                        f"{what}: {name} boundary element in a mesh of {dim}D cells "
                        f"(boundary elements must be {dim - 1}D: {'line' if dim == 2 else 'triangle/quad'})",
                        mrows[sel[0]],
                    )
                _check_nodes(t, conn, npz, mrows[sel], what, name)
                facets_by.setdefault(name, []).append((conn + n_pt, np.full(len(sel), zid, np.int64)))
        pts_all.append(pts)
        n_pt += npz
        n_el += len(rows)

    # unique zone names (duplicates: suffix, original tag kept in meta)
    names = [n for n, _, _ in names_zone] + [n for n, _, _ in cell_zone_ids]
    dup = {n for n in names if names.count(n) > 1}
    zlist = []
    for cname, cid, cmeta in cell_zone_ids:
        zlist.append(Zone(cname, "cell", cid, cmeta))
    for mname, zid, meta in names_zone:
        if mname in dup:
            meta = dict(meta, su2_tag=mname)
            mname = f"{mname}_z{meta['su2_zone']}" if multi else f"{mname}_{zid}"
        zlist.append(Zone(mname, "boundary", zid, meta))

    cells, czs, idx = [], [], []
    for name in C.TYPE_ORDER:
        if name in cells_by:
            parts = cells_by[name]
            cells.append(CellBlock(name, np.concatenate([p[0] for p in parts])))
            idx.append(np.concatenate([p[1] for p in parts]))
            czs.append(np.concatenate([p[2] for p in parts]))
    facets, fzs = [], []
    for name in C.TYPE_ORDER:
        if name in facets_by:
            parts = facets_by[name]
            facets.append(CellBlock(name, np.concatenate([p[0] for p in parts])))
            fzs.append(np.concatenate([p[1] for p in parts]))
    try:
        mesh = HybridMesh(
            points=np.concatenate(pts_all) if len(pts_all) > 1 else pts_all[0],
            cells=tuple(cells),
            facets=tuple(facets),
            cell_zone=tuple(czs),
            facet_zone=tuple(fzs),
            zones=tuple(zlist),
            cell_data={"su2:index": tuple(idx)},
        )
    except InvalidMeshError as e:
        raise MeshFormatError(str(e), path=path) from e
    return _reorient(mesh) if reorient else mesh


def _check_nodes(t: _Text, conn: np.ndarray, n: int, rows: np.ndarray, what: str, name: str):
    """Index range and repeated nodes, with the line of the first offender."""
    bad = ((conn < 0) | (conn >= n)).any(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise t.err(f"{what}: {name} has node index out of range [0, {n}): {conn[i].tolist()}", rows[i])
    s = np.sort(conn, axis=1)
    rep = (s[:, 1:] == s[:, :-1]).any(axis=1)
    if rep.any():
        i = int(np.argmax(rep))
        raise t.err(f"{what}: {name} has a repeated node: {conn[i].tolist()}", rows[i])


# =========================================================================== writer
_CHUNK = 50_000


def _format_rows(rowfmt: str, arr: np.ndarray) -> list[str]:
    """``rowfmt % row`` for every row of ``arr`` (2D), in chunks; returns the
    chunk strings (each ends with a newline)."""
    out = []
    for i in range(0, len(arr), _CHUNK):
        c = arr[i:i + _CHUNK]
        out.append((rowfmt * len(c)) % tuple(c.ravel().tolist()))
    return out


def _elem_lines(blocks, order_idx, with_index: bool) -> str:
    """Element lines of ``blocks`` [(type, conn)], written at positions
    ``order_idx`` [(n,) int64 per block, a permutation of 0..total-1] or in block
    order when None."""
    per = []
    total = sum(len(c) for _, c in blocks)
    if order_idx is None:
        pos, o = [], 0
        for _, c in blocks:
            pos.append(np.arange(o, o + len(c)))
            o += len(c)
    else:
        pos = order_idx
    for (name, conn), p in zip(blocks, pos):
        if not len(conn):
            continue
        k = conn.shape[1]
        fmt = f"{C.VTK_ID[name]}" + " %d" * k + (" %d\n" if with_index else "\n")
        arr = np.column_stack([conn, p]) if with_index else conn
        per.append((p, _format_rows(fmt, arr)))
    if order_idx is None:
        return "".join(s for _, ch in per for s in ch)
    lines = np.empty(total, dtype=object)
    for p, ch in per:
        rows = "".join(ch).split("\n")[:-1]
        lines[p] = rows
    return "\n".join(lines.tolist()) + ("\n" if total else "")


def _point_lines(p: np.ndarray) -> str:
    k = p.shape[1]
    fmt = " ".join(["%.17g"] * k) + " %d\n"
    arr = np.column_stack([p, np.arange(len(p), dtype=np.float64)])
    return "".join(_format_rows(fmt, arr))


def _tag(name: str) -> str:
    s = "_".join(str(name).replace("%", "_").replace("=", "_").split())
    if s != name:
        warnings.warn(f"SU2 marker name {name!r} written as {s!r} (no spaces, '%' or '=' allowed)", stacklevel=3)
    return s or "marker"


def _zone_text(mesh: HybridMesh, cell_sel, pt_ids, bzones, ndime: int, order) -> str:
    """NDIME/NELEM/NPOIN/NMARK text of one zone.

    cell_sel : per cell block, (n_b,) bool of the cells written; pt_ids : (n,)
    int64 global ids of the zone's points (local id = position); bzones : the
    boundary Zone objects of this zone; order : per block local positions or None.
    """
    local = np.full(mesh.n_points, -1, np.int64)
    local[pt_ids] = np.arange(len(pt_ids))
    blocks = [(b.type, local[b.data[s]]) for b, s in zip(mesh.cells, cell_sel)]
    nelem = sum(len(c) for _, c in blocks)
    parts = [f"NDIME= {ndime}\n", f"NELEM= {nelem}\n", _elem_lines(blocks, order, True)]
    parts += [f"NPOIN= {len(pt_ids)}\n", _point_lines(mesh.points[pt_ids][:, :ndime])]
    parts.append(f"NMARK= {len(bzones)}\n")
    for z in bzones:
        fb = []
        for b, fz in zip(mesh.facets, mesh.facet_zone):
            m = fz == z.id
            if m.any():
                fb.append((b.type, local[b.data[m]]))
        name = z.meta.get("su2_tag", z.name)
        parts.append(f"MARKER_TAG= {_tag(name)}\n")
        parts.append(f"MARKER_ELEMS= {sum(len(c) for _, c in fb)}\n")
        parts.append(_elem_lines(fb, None, False))
    return "".join(parts)


def _order(mesh: HybridMesh, cell_sel):
    """Per block, local write positions from cell_data["su2:index"] when it is a
    valid ordering of the selected cells, else None (block order)."""
    idx = mesh.cell_data.get("su2:index")
    if idx is None:
        return None
    try:
        sel_idx = [np.asarray(a)[s].astype(np.int64) for a, s in zip(idx, cell_sel)]
    except (IndexError, ValueError, TypeError):
        return None
    allv = np.concatenate(sel_idx) if sel_idx else np.zeros(0, np.int64)
    if len(allv) == 0 or len(np.unique(allv)) != len(allv):
        return None
    rank = np.empty(len(allv), np.int64)
    rank[np.argsort(allv, kind="stable")] = np.arange(len(allv))
    out, o = [], 0
    for a in sel_idx:
        out.append(rank[o:o + len(a)])
        o += len(a)
    return out


def write(mesh: HybridMesh, path) -> None:
    """Write ``mesh`` as ASCII SU2.

    NDIME is 2 for 2D cells whose points are 2D or have z == 0 everywhere
    (then 2 coordinates are written), else 3. Elements get their VTK type id and
    a trailing index (original order restored from ``cell_data["su2:index"]``
    when present); points are written with ``%.17g`` (exact round trip) and a
    trailing index; each boundary zone becomes a marker (MARKER_TAG = zone name)
    in the order of ``mesh.zones``.

    Several cell zones: if they share no point, an NZONE layout (one IZONE
    block per cell zone, markers assigned to the cell zone whose points they
    use); if they share points (one conforming domain), SU2 cannot keep them
    apart: one zone is written and a warning names the merged zones.
    """
    path = str(path)
    if mesh.dim == 2 and (mesh.gdim == 2 or not np.any(mesh.points[:, 2])):
        ndime = 2
    else:
        ndime = 3
    czones = [z for z in mesh.zones if z.kind == "cell"
              and any((a == z.id).any() for a in mesh.cell_zone)]
    bzones = [z for z in mesh.zones if z.kind == "boundary"]
    text = None
    if len(czones) > 1:
        text = _multizone_text(mesh, czones, bzones, ndime)
        if text is None:
            warnings.warn(
                f"{path}: cell zones {[z.name for z in czones]} share points; SU2 single-zone "
                "output merges them into one zone (their names are lost)",
                stacklevel=2,
            )
    if text is None:
        sel = [np.ones(len(b), bool) for b in mesh.cells]
        text = _zone_text(mesh, sel, np.arange(mesh.n_points), bzones, ndime, _order(mesh, sel))
    with open(path, "w", newline="\n") as f:
        f.write(text)


def _multizone_text(mesh, czones, bzones, ndime):
    """NZONE text, or None when the cell zones share points."""
    n = mesh.n_points
    pz = np.full(n, -1, np.int64)
    for k, z in enumerate(czones):
        for b, cz in zip(mesh.cells, mesh.cell_zone):
            used = np.unique(b.data[cz == z.id])
            if ((pz[used] >= 0) & (pz[used] != k)).any():
                return None  # a point used by two cell zones: one conforming domain
            pz[used] = k
    # orphan points: the zone of the previous point (leading ones: the first zone)
    orphan = pz < 0
    if orphan.any():
        last = np.maximum.accumulate(np.where(orphan, -1, np.arange(n)))
        pz = np.where(last >= 0, pz[np.maximum(last, 0)], 0)
    # boundary zone -> cell zone: from meta su2_zone, else from its facets' points
    bz_of = {k: [] for k in range(len(czones))}
    label_to_k = {z.meta.get("su2_zone"): k for k, z in enumerate(czones) if "su2_zone" in z.meta}
    for bz in bzones:
        ks = set()
        for b, fz in zip(mesh.facets, mesh.facet_zone):
            m = fz == bz.id
            if m.any():
                ks |= set(np.unique(pz[b.data[m]]).tolist())
        if len(ks) > 1:
            raise MeshFormatError(
                f"boundary zone {bz.name!r} touches cell zones {[czones[k].name for k in sorted(ks)]}: "
                "an SU2 marker belongs to one zone"
            )
        if not ks:
            ks = {label_to_k.get(bz.meta.get("su2_zone"), 0)}
        bz_of[ks.pop()].append(bz)
    parts = [f"NZONE= {len(czones)}\n"]
    for k, z in enumerate(czones):
        sel = [cz == z.id for cz in mesh.cell_zone]
        parts.append(f"\nIZONE= {k + 1}\n")
        parts.append(_zone_text(mesh, sel, np.flatnonzero(pz == k), bz_of[k], ndime, _order(mesh, sel)))
    return "".join(parts)


_reorient = reorient  # read() has a parameter of the same name
