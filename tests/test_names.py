"""Names taken from files become one harmless path component (or a USD identifier)."""

from __future__ import annotations

import pytest

from dtviewer.core.names import MAX_LENGTH, safe_name, unique_identifiers, unique_names, usd_identifier


@pytest.mark.parametrize("name,expected", [
    ("walk", "walk"), ("Walk-2.v3", "Walk-2.v3"), ("été", "été"),
    ("../../etc/passwd", "_.._etc_passwd"), ("/abs", "_abs"), ("a\\b", "a_b"), ("C:x", "C_x"),
    ("..", "unnamed"), (".hidden", "hidden"), ("-rf", "rf"), ("a b\tc\n", "a_b_c_"), ("", "unnamed"),
    ("con", "_con"), ("NUL.txt", "_NUL.txt"), ("trailing.", "trailing"), ("e\u0301", "é"),
])
def test_safe_name(name, expected):
    assert safe_name(name) == expected


def test_safe_name_is_one_component_within_bounds():
    for name in ["x" * 1000, "é" * 300, "/" * 50, "a/" * 100]:
        s = safe_name(name)
        assert "/" not in s and "\\" not in s and s not in (".", "..") and 0 < len(s) <= MAX_LENGTH
    assert safe_name("x" * 200 + "a") != safe_name("x" * 200 + "b")


def test_unique_names_are_distinct_ignoring_case():
    assert unique_names(["Walk", "walk", "a/b", "a:b", "run"]) == ["Walk", "walk-2", "a_b", "a_b-2", "run"]


def test_usd_identifiers():
    assert usd_identifier("1 jaw open!") == "_1_jaw_open_"
    assert usd_identifier("mâchoire") == "machoire"
    assert usd_identifier("") == "unnamed"
    assert unique_identifiers(["a b", "a_b", "a-b"]) == ["a_b", "a_b_2", "a_b_3"]
