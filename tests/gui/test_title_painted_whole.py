"""A view title that measures as fitting is painted whole. The title's style sheet padding gives the
label a frame width, and with one Qt indented the text by half an "x" (3-4 pixels) that the
contents' width did not leave out: at widths up to that much above the text's advance the title
kept its full text and lost its end (the closing parenthesis cut, seen at 150 %: 1366x768, where
the view's width often lands there). Checked by painting: over every width around the text's
advance, a title showing its text paints it as far right as it does with room to spare, at 100 %
here and at 150 % in a process of its own (QT_SCALE_FACTOR)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.gui

ROOT = Path(__file__).resolve().parents[2]

PROBE = r"""
import json, sys
from PySide6 import QtWidgets

app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
from dtviewer.app.layout import FittedLabel


def right_ink(label) -> int:
    # the rightmost device-pixel column holding the text's dark ink, in the label's own picture
    img = label.grab().toImage()
    for x in range(img.width() - 1, -1, -1):
        if any(img.pixelColor(x, y).lightness() < 100 for y in range(img.height())):
            return x
    return -1


def probe(texts):
    host = QtWidgets.QWidget()
    layout = QtWidgets.QVBoxLayout(host)
    layout.setContentsMargins(0, 0, 0, 0)
    label = FittedLabel("x")
    label.setStyleSheet("font-weight: bold; padding: 2px 6px;")     # the view titles' (views.MeshView)
    layout.addWidget(label)
    host.resize(900, 40)
    host.show()
    app.processEvents()
    out = []
    for text in texts:
        label.set_texts(text)
        host.resize(900, 40)
        app.processEvents()
        whole = right_ink(label)
        advance = label.fontMetrics().horizontalAdvance(text)
        extra = label.width() - label.contentsRect().width()
        for room in range(advance - 2, advance + 8):
            host.resize(room + extra, 40)
            app.processEvents()
            if label.text() == text:
                out.append([text, room, right_ink(label), whole])
    host.close()
    return out


TEXTS = ["Source: horse-reference  (16843 triangles)", "Target: camel-reference  (21887 triangles)",
         "Source: src  (7 vertices, 10 triangles)"]
"""


def _check(rows):
    assert rows and {r[0] for r in rows} == {
        "Source: horse-reference  (16843 triangles)", "Target: camel-reference  (21887 triangles)",
        "Source: src  (7 vertices, 10 triangles)"}
    cut = [r for r in rows if r[2] != r[3]]
    assert cut == [], "shown whole but painted cut (text, room, ink's right edge, with room to spare): %s" % cut


def test_a_title_shown_whole_is_painted_whole(qapp):
    space: dict = {}
    exec(PROBE, space)
    _check(space["probe"](space["TEXTS"]))


def test_a_title_shown_whole_is_painted_whole_at_150_percent(tmp_path):
    script = PROBE + "\nprint('RESULT ' + json.dumps(probe(TEXTS)))\n"
    env = {**os.environ, "QT_SCALE_FACTOR": "1.5", "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    line = next((x for x in done.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, done.stderr[-2000:]
    _check(json.loads(line[len("RESULT "):]))
