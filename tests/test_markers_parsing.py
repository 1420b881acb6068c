"""One parsing rule for both marker formats: a vertex index is a whole number, written ``300`` or
``300.0`` (``300.5`` is refused naming the line or the entry), ``#`` starts a comment to the end of
any ``.cons`` line, and names that repeat in a JSON file are numbered, with a warning naming both
markers.  The paper's horse-camel.cons reads to the pairs its lines hold."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.markers import (Markers, MarkerError, MarkerWarning, load_markers, number_repeated_names,
                                   save_markers)

HORSE_CAMEL = Path("/work/shared/data/horse-camel/horse-camel.cons")


def refused(path) -> str:
    with pytest.raises(MarkerError) as e:
        load_markers(path)
    return str(e.value)


def cons(tmp_path, text, name="m.cons"):
    p = tmp_path / name
    p.write_text(text)
    return p


def jsn(tmp_path, items, name="m.json"):
    p = tmp_path / name
    p.write_text(json.dumps({"format": "dtviewer-markers", "version": 1, "markers": items}))
    return p


# -- whole numbers: accepted as 300 or 300.0 in both formats -------------------------------------

@pytest.mark.parametrize("text", ["2\n300.0, 2\n4, 5e0\n", "2.0\n300, 2.000\n4.0 5\n", "2\n3e2, 2\n4, 5\n"])
def test_cons_whole_numbers_written_as_decimals_read_as_integers(tmp_path, text):
    m = load_markers(cons(tmp_path, text))
    assert m.pairs.dtype == np.int64
    np.testing.assert_array_equal(m.pairs, load_markers(cons(tmp_path, "2\n300, 2\n4, 5\n", "int.cons")).pairs)
    assert m.pairs.tolist() == [[300, 2], [4, 5]]


def test_json_whole_numbers_written_as_decimals_read_as_integers(tmp_path):
    m = load_markers(jsn(tmp_path, [{"source": 50.0, "target": 1}, {"source": 4, "target": 3e2}]))
    assert m.pairs.dtype == np.int64 and m.pairs.tolist() == [[50, 1], [4, 300]]


def test_the_same_pairs_from_both_formats(tmp_path):
    a = load_markers(cons(tmp_path, "2\n50.0, 1\n7, 8.0\n"))
    b = load_markers(jsn(tmp_path, [{"source": 50.0, "target": 1}, {"source": 7, "target": 8.0}]))
    np.testing.assert_array_equal(a.pairs, b.pairs)


def test_cons_fraction_is_refused_naming_the_line_and_the_fix(tmp_path):
    p = cons(tmp_path, "# markers\n2\n1, 2\n300.5, 2\n")
    assert refused(p) == (f"{p}: line 4 '300.5, 2': '300.5' is not a whole number; vertex indices are whole "
                          "numbers (300 or 300.0): correct the line.")


@pytest.mark.parametrize("token", ["nan", "inf", "x", "1/2"])
def test_cons_non_numbers_are_refused_naming_the_token(tmp_path, token):
    p = cons(tmp_path, f"1\n3, {token}\n")
    assert refused(p) == (f"{p}: line 2 '3, {token}': '{token}' is not a whole number; vertex indices are "
                          "whole numbers (300 or 300.0): correct the line.")


def test_cons_fractional_count_is_refused_naming_the_line(tmp_path):
    p = cons(tmp_path, "\n# pairs\n1.5\n3, 4\n")
    assert refused(p) == (f"{p}: line 3 '1.5' should be the number of pairs, a whole number (the first line "
                          "that is not blank or a comment).")


@pytest.mark.parametrize("key, value", [("source", 50.5), ("target", 0.25)])
def test_json_fraction_is_refused_naming_the_entry_and_the_fix(tmp_path, key, value):
    item = {"source": 3, "target": 4}
    item[key] = value
    p = jsn(tmp_path, [{"source": 1, "target": 2}, item])
    assert refused(p) == (f"{p}: marker 1 has {key!r} {value!r}, which is not a whole number; vertex indices "
                          "are whole numbers (300 or 300.0): correct the entry.")


def test_json_non_numbers_are_still_refused(tmp_path):
    p = jsn(tmp_path, [{"source": "3", "target": 4}])
    assert refused(p) == f"{p}: marker 0 needs integer 'source' and 'target' vertex indices."
    p = jsn(tmp_path, [{"source": True, "target": 4}])
    assert refused(p) == f"{p}: marker 0 needs integer 'source' and 'target' vertex indices."


# -- comments: '#' to the end of any .cons line ---------------------------------------------------

def test_cons_end_of_line_comments_are_comments_like_whole_line_ones(tmp_path):
    plain = load_markers(cons(tmp_path, "2\n12, 34\n5 6\n", "plain.cons"))
    for text in ("# horse -> camel\n2\n12, 34\n5 6\n",
                 "2 # pairs\n12, 34 # nose\n5 6# tail\n",
                 "  # indented\n2\n\n12 34   #nose, 99\n# between\n5, 6\n#\n"):
        m = load_markers(cons(tmp_path, text))
        np.testing.assert_array_equal(m.pairs, plain.pairs)
        assert m.names == ["", ""]


def test_cons_errors_name_the_line_of_the_file_after_comments_and_blanks(tmp_path):
    p = cons(tmp_path, "# c\n\n2\n12 34 # nose\n\n1, 2, 3 # three\n")
    assert refused(p) == (f"{p}: line 6 '1, 2, 3 # three' is not 'source, target' (two whole numbers; "
                          "'#' starts a comment).")
    p = cons(tmp_path, "# c\n2\n12 34 # nose\n5\n")
    assert refused(p) == (f"{p}: line 4 '5' is not 'source, target' (two whole numbers; '#' starts a "
                          "comment).")


def test_cons_a_pair_hidden_by_a_comment_is_not_counted(tmp_path):
    p = cons(tmp_path, "2\n12, 34\n# 5, 6\n")
    assert refused(p) == f"{p}: the first line says 2 pairs but 1 follow; fix the count."


def test_cons_only_comments_is_empty(tmp_path):
    p = cons(tmp_path, "# nothing\n   # here\n")
    assert refused(p) == f"{p}: is empty; a .cons file starts with the number of pairs."


# -- repeated names --------------------------------------------------------------------------------

def test_repeated_json_names_are_numbered_with_a_warning_naming_both(tmp_path):
    p = jsn(tmp_path, [{"source": 1, "target": 1, "name": "nose"}, {"source": 2, "target": 2, "name": "ear"},
                       {"source": 3, "target": 3, "name": "nose "}, {"source": 4, "target": 4}, {"source": 5, "target": 5}])
    with pytest.warns(MarkerWarning) as caught:
        m = load_markers(p)
    assert m.names == ["nose", "ear", "nose (2)", "", ""]
    assert len(caught) == 1 and str(caught[0].message) == (
        f"{p}: markers 0 and 2 are both named 'nose': marker 2 is read as 'nose (2)' (names must tell markers "
        "apart: dtviewer check names regions after them); rename them in the file to choose other names.")


def test_unique_names_read_without_a_warning(tmp_path):
    p = jsn(tmp_path, [{"source": 1, "target": 1, "name": "nose"}, {"source": 2, "target": 2, "name": "Nose"},
                       {"source": 3, "target": 3}, {"source": 4, "target": 4, "name": ""}])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_markers(p).names == ["nose", "Nose", "", ""]


def test_numbering_skips_names_the_file_has_and_names_stay_unique():
    names, renamed = number_repeated_names(["p", "p", "p (2)", "p", "", ""])
    assert names == ["p", "p (3)", "p (2)", "p (4)", "", ""]
    assert renamed == [(0, 1, "p (3)"), (0, 3, "p (4)")]
    named = [n for n in names if n]
    assert len(set(named)) == len(named)


def test_more_than_three_repeats_are_counted(tmp_path):
    p = jsn(tmp_path, [{"source": i, "target": i, "name": "x"} for i in range(6)])
    with pytest.warns(MarkerWarning) as caught:
        assert load_markers(p).names == ["x", "x (2)", "x (3)", "x (4)", "x (5)", "x (6)"]
    assert str(caught[0].message).startswith(
        f"{p}: markers 0 and 1 are both named 'x': marker 1 is read as 'x (2)'; markers 0 and 2 are both named "
        "'x': marker 2 is read as 'x (3)'; markers 0 and 3 are both named 'x': marker 3 is read as 'x (4)'; "
        "and 2 more (names")


def test_a_saved_file_with_repeated_names_reads_back(tmp_path):
    """What the viewer saves (names as typed, repeats allowed) reads back: same pairs, numbered names."""
    m = Markers(np.array([[1, 2], [3, 4], [5, 6]]), ["ear L", "ear L", ""])
    save_markers(tmp_path / "s.json", m)
    with pytest.warns(MarkerWarning):
        back = load_markers(tmp_path / "s.json", 10, 10)
    np.testing.assert_array_equal(back.pairs, m.pairs)
    assert back.names == ["ear L", "ear L (2)", ""]


# -- the paper's file ------------------------------------------------------------------------------

@pytest.mark.skipif(not HORSE_CAMEL.exists(), reason="horse-camel data not present")
def test_the_papers_horse_camel_cons_reads_to_its_pairs(tmp_path):
    lines = HORSE_CAMEL.read_text().splitlines()
    expect = np.array([[int(v) for v in ln.split(",")] for ln in lines[1:] if ln.strip()], np.int64)
    assert len(expect) == int(lines[0])
    m = load_markers(HORSE_CAMEL)
    assert m.pairs.dtype == np.int64
    np.testing.assert_array_equal(m.pairs, expect)
    assert m.names == [""] * len(expect)
    save_markers(tmp_path / "again.cons", m)
    np.testing.assert_array_equal(load_markers(tmp_path / "again.cons").pairs, expect)
