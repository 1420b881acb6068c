"""The README's picture of marker editing: the creature demo solved, the fit heatmap with its colour
bar on both meshes, one marker selected and another hovered (their names boxed), the verdict and the
worst regions.  Run under a display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python resources/make_editing_screenshot.py [OUT.png] [--size WxH]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", type=Path, default=HERE / "screenshot-editing.png")
    ap.add_argument("--size", default="1400x820")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))

    from PySide6 import QtCore, QtWidgets
    from PySide6.QtTest import QTest

    from dtviewer.app.main_window import MainWindow
    from dtviewer.app.screenshot import save_screenshot, wait_rendered
    from dtviewer.commands.gui import solve_and_wait, wait_for

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    window = MainWindow(state_dir=tempfile.mkdtemp(prefix="dtviewer-shot-"))
    window.ask_on_close = False
    window.resize(w, h)
    window.show()
    window.open_demo("creature")
    wait_rendered(app)
    solve_and_wait(window)
    window.set_color_mode("heatmap")
    st = window.state
    wait_for(lambda: st.result("distances") is not None)
    wait_rendered(app)
    by_name = {m.name: m for m in st.markers}
    # select a marker by clicking it, as an artist does, then hover another one
    left = window.left
    for name, press in (("ear tip L", True), ("knee front L", False)):
        m = by_name[name]
        left.canvas.draw()
        pt = left.from_world(left.poly.points[m.source])
        if press:
            QTest.mouseClick(left.widget, QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.KeyboardModifier.NoModifier, pt)
        else:
            QTest.mouseMove(left.widget, pt)
        wait_rendered(app)
    assert st.selected == by_name["ear tip L"].id, st.selected
    wait_rendered(app, 6)
    save_screenshot(window, args.out)
    print(f"wrote {args.out} ({w}x{h}): {window.corr_panel.verdict.text()}")
    window.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
