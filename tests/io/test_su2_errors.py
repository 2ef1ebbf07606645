"""Broken SU2 inputs: the library raises MeshFormatError naming file and line,
the CLI exits 2 with one error line and no traceback."""

from __future__ import annotations

import pytest

from metriccoarsen.model.errors import InvalidMeshError, MeshFormatError
from metriccoarsen.io import su2

from helpers import assert_cli_error

GOOD = [
    "NDIME= 2",          # 1
    "NELEM= 2",          # 2
    "5 0 1 2 0",         # 3
    "5 0 2 3 1",         # 4
    "NPOIN= 4",          # 5
    "0 0 0",             # 6
    "1 0 1",             # 7
    "1 1 2",             # 8
    "0 1 3",             # 9
    "NMARK= 1",          # 10
    "MARKER_TAG= wall",  # 11
    "MARKER_ELEMS= 4",   # 12
    "3 0 1",             # 13
    "3 1 2",             # 14
    "3 2 3",             # 15
    "3 3 0",             # 16
]


def _edit(**repl):
    """GOOD with line numbers (1-based) replaced; value None drops the line."""
    out = []
    for i, ln in enumerate(GOOD, 1):
        v = repl.get(f"l{i}", ln)
        if v is not None:
            out.append(v)
    return "\n".join(out) + "\n"


# name -> (file text, substring of the message, line number in the message or None)
CASES = {
    "truncated_nelem": (_edit(l2="NELEM= 3"), "truncated NELEM section", 5),
    "truncated_npoin_at_eof": ("\n".join(GOOD[:4] + ["NPOIN= 6"] + GOOD[5:9]) + "\n", "only 4 before the end", 9),
    "bad_token_element": (_edit(l4="5 0 x 3 1"), "'x' is not an integer", 4),
    "float_in_element": (_edit(l3="5 0 1.5 2 0"), "'1.5' is not an integer", 3),
    "bad_token_coordinate": (_edit(l8="1 1,0 2"), "'1,0' is not a number", 8),
    "unknown_type_99": (_edit(l4="99 0 2 3 1"), "unknown element type id 99", 4),
    "index_out_of_range": (_edit(l4="5 0 2 7 1"), "out of range [0, 4)", 4),
    "negative_index": (_edit(l14="3 -1 2"), "out of range [0, 4)", 14),
    "nan_coordinate": (_edit(l7="nan 0 1"), "non-finite coordinate", 7),
    "inf_coordinate": (_edit(l9="0 inf 3"), "non-finite coordinate", 9),
    "missing_ndime": (_edit(l1=None), "no NDIME=", None),
    "missing_nelem": (_edit(l2=None, l3=None, l4=None), "no NELEM=", None),
    "missing_npoin": (_edit(l5=None, l6=None, l7=None, l8=None, l9=None), "no NPOIN=", None),
    "empty_file": ("", "empty file", None),
    "blank_and_comment_only": ("% nothing\n\n   \n", "empty file", None),
    "wrong_node_count": (_edit(l3="5 0 1"), "needs 3 node indices", 3),
    "too_many_numbers": (_edit(l3="5 0 1 2 0 9 9"), "needs 3 node indices", 3),
    "marker_wrong_dimension": (_edit(l15="5 1 2 3"), "boundary elements must be 1D", 15),
    "volume_element_too_high_dim": (_edit(l4="10 0 1 2 3 1"), "tetra element in an NDIME=2 file", 4),
    "repeated_node": (_edit(l4="5 0 2 2 1"), "repeated node", 4),
    "too_few_coordinates": (_edit(l7="1"), "needs 2 coordinates", 7),
    "nmark_mismatch": (_edit(l10="NMARK= 2"), "NMARK= 2 but 1 MARKER_TAG=", 10),
    "marker_elems_without_tag": (_edit(l11=None), "without a preceding MARKER_TAG", 11),
    "bad_count": (_edit(l2="NELEM= two"), "needs a non-negative integer", 2),
    "bad_ndime": (_edit(l1="NDIME= 4"), "NDIME= must be 2 or 3", 1),
    "truncated_marker": (_edit(l12="MARKER_ELEMS= 5"), "only 4 before the end", 16),
    "no_elements": ("NDIME= 2\nNELEM= 0\n" + "\n".join(GOOD[4:9]) + "\n", "no elements", 2),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_broken_library(name, tmp_path):
    text, msg, line = CASES[name]
    p = tmp_path / f"{name}.su2"
    p.write_text(text)
    with pytest.raises((MeshFormatError, InvalidMeshError)) as ei:
        su2.read(p)
    e = ei.value
    assert isinstance(e, MeshFormatError)
    assert msg in str(e), str(e)
    assert str(e).startswith(str(p))
    assert e.path == str(p)
    if line is not None:
        assert e.line == line, str(e)
        assert f"{p}:{line}: " in str(e)


# the CLI: exit 2, one line, no traceback (a subset, each case costs a subprocess)
CLI_CASES = [
    "truncated_nelem", "truncated_npoin_at_eof", "bad_token_element", "unknown_type_99",
    "index_out_of_range", "nan_coordinate", "missing_ndime", "empty_file", "wrong_node_count",
    "marker_wrong_dimension",
]


@pytest.mark.parametrize("name", CLI_CASES)
def test_broken_cli(name, tmp_path):
    text, msg, line = CASES[name]
    p = tmp_path / f"{name}.su2"
    p.write_text(text)
    before = p.read_bytes()
    err = assert_cli_error("info", p, contains=msg)
    assert str(p) in err
    if line is not None:
        assert f":{line}:" in err
    assert p.read_bytes() == before


def test_good_base_reads(tmp_path):
    p = tmp_path / "good.su2"
    p.write_text(_edit())
    m = su2.read(p)
    assert m.cell_counts() == {"triangle": 2}
    assert m.zone_counts()["wall"] == {"kind": "boundary", "faces": 4}


def test_truncated_real_file(tmp_path):
    from conftest import shared_mesh

    src = shared_mesh("su2_testcases/rae2822__mesh_RAE2822_turb.su2")
    data = src.read_bytes()
    p = tmp_path / "cut.su2"
    p.write_bytes(data[: int(len(data) * 0.8)])  # cut inside NELEM (NPOIN comes first there)
    with pytest.raises(MeshFormatError, match="truncated NELEM section"):
        su2.read(p)
    assert_cli_error("info", p, contains="truncated NELEM")


def test_extra_lines_after_a_section_warn(tmp_path):
    text = _edit(l2="NELEM= 1")  # the second triangle (line 4) is outside the section
    p = tmp_path / "extra.su2"
    p.write_text(text)
    with pytest.warns(UserWarning, match=r"extra\.su2:4: data line '5 0 2 3 1' after the 1 lines of the NELEM"):
        m = su2.read(p)
    assert m.cell_counts() == {"triangle": 1}
