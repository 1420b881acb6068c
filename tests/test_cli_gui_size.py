"""``dtviewer gui --size``: a size below the smallest window, or not WIDTHxHEIGHT, is one error line
naming the minimum (200x150) and exit 2, before Qt or a display is needed."""

from __future__ import annotations

import pytest

from dtviewer.cli import main
from dtviewer.commands import gui


@pytest.mark.parametrize("size", ["100x100", "199x150", "200x149", "0x0", "-300x200", "abc", "300x", "1x2x3"])
def test_a_size_below_the_minimum_or_malformed_is_one_line_naming_the_minimum_and_exit_2(size, capsys):
    assert main(["gui", f"--size={size}"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == [
        f"dtviewer: error: --size {size!r}: give WIDTHxHEIGHT of at least 200x150, e.g. 1400x820"]


@pytest.mark.parametrize("size, expected", [("200x150", (200, 150)), ("1400X820", (1400, 820))])
def test_the_minimum_itself_is_taken(size, expected):
    assert gui.MIN_SIZE == (200, 150)
    assert gui._size(size) == expected
