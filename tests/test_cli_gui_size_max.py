"""``dtviewer gui --size``: the largest size is enforced, exit 2 and one line. Without a display a
screenshot is drawn on Qt's offscreen platform, whose made-up screen bounds nothing: 16384x8192 took
7.6 GB and 100000x100000 crashed (exit 139). Now such a screenshot is at most 7680x4320
(``gui.MAX_OFFSCREEN``), checked before Qt starts; on a screen, an explicit size is at most the
screen's available area (the window frame included), as ``--help`` says; the default size still fits
itself to a smaller screen."""

from __future__ import annotations

import pytest

from dtviewer.cli import main
from dtviewer.commands import gui
from dtviewer.commands._common import InputError


def _offscreen_line(size: str) -> str:
    return (f"dtviewer: error: --size {size!r}: a screenshot without a display is at most 7680x4320; give a "
            "smaller size, e.g. 3840x2160")


@pytest.mark.parametrize("size", ["100000x100000", "16384x8192", "7681x4320", "7680x4321"])
def test_an_offscreen_screenshot_beyond_the_cap_is_one_line_and_exit_2(size, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    out = tmp_path / "big.png"
    assert main(["gui", "--no-demo", f"--size={size}", "--screenshot", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == [_offscreen_line(size)]
    assert not out.exists()


def test_the_cap_itself_is_taken():
    assert gui.MAX_OFFSCREEN == (7680, 4320)
    gui.check_offscreen_size("7680x4320", (7680, 4320))
    with pytest.raises(InputError):
        gui.check_offscreen_size("7680x4321", (7680, 4321))


def test_on_a_screen_the_most_is_its_available_area_less_the_frame():
    gui.check_screen_size("1918x1050", (1918, 1050), (1920, 1080))
    for size in ((1919, 1050), (1918, 1051)):
        with pytest.raises(InputError) as err:
            gui.check_screen_size(f"{size[0]}x{size[1]}", size, (1920, 1080))
        assert str(err.value) == (
            f"--size '{size[0]}x{size[1]}': the screen's available area is 1920x1080, so the window is at most "
            "1918x1050 (its frame included); give at most that, or, for a larger --screenshot, run without a "
            "display (unset DISPLAY; at most 7680x4320)")


@pytest.mark.gui
def test_a_size_beyond_the_real_screen_is_refused(qapp, capsys, tmp_path):
    """Under the test display (Xvfb): the screen's own available area is the limit."""
    avail = qapp.primaryScreen().availableGeometry()
    w, h = avail.width() - 2 + 1, avail.height() - 30
    out = tmp_path / "shot.png"
    assert main(["gui", "--no-demo", f"--size={w}x{h}", "--screenshot", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"dtviewer: error: --size '{w}x{h}': the screen's available area is {avail.width()}x"
                   f"{avail.height()}, so the window is at most {w - 1}x{h} (its frame included); give at most "
                   "that, or, for a larger --screenshot, run without a display (unset DISPLAY; at most 7680x4320)"]
    assert not out.exists()
