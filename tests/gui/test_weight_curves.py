"""The weight-curves widget (dtviewer.app.weight_curves): real window under Xvfb, real clicks."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton
FRAMES = 21
NAMES = ["jaw_open", "smile_L", "smile_R", "brow_up", "blink"]


def _weights():
    """Five curves in separate bands (curve k near 0.15 + 0.17 k), gently waving."""
    t = np.arange(FRAMES)
    return np.stack([0.15 + 0.17 * k + 0.03 * np.sin(t / 3 + k) for k in range(len(NAMES))], axis=1)


def _fit():
    t = np.arange(FRAMES)
    mean = 0.1 + 0.05 * np.cos(t / 4)
    return mean, 3 * mean


@pytest.fixture
def curves(qtbot):
    from dtviewer.app.weight_curves import WeightCurves

    w = WeightCurves()
    qtbot.addWidget(w)
    w.resize(1000, 420)
    w.set_rig(NAMES, FRAMES, [f"f{i:02d}" for i in range(FRAMES)])
    w.set_weights(_weights())
    w.set_fit_error(*_fit())
    w.set_bounds((0.0, 1.0))
    w.show()
    qtbot.waitExposed(w)
    qtbot.wait(50)
    return w


def _click_plot(qtbot, w, plot, x, y):
    pos = w.data_to_widget(plot, x, y)
    QTest.mouseClick(w.graphics.viewport(), LEFT, QtCore.Qt.KeyboardModifier.NoModifier, pos)
    qtbot.wait(20)


def _red_columns(w, y_frac=0.5):
    """Columns of the rendered weights plot where the cursor's red is drawn, at height ``y_frac``."""
    img = w.graphics.grab().toImage()
    top = w.data_to_widget(w.weights_plot, 0, 1.0).y()
    bottom = w.data_to_widget(w.weights_plot, 0, 0.0).y()
    row = int(top + (bottom - top) * y_frac)
    cols = []
    for x in range(img.width()):
        c = QtGui.QColor(img.pixel(x, row))
        if c.red() > 180 and c.green() < 110 and c.blue() < 100:
            cols.append(x)
    return cols


def test_curves_hold_every_blendshape_over_the_frames(curves):
    W = _weights()
    assert curves.names == NAMES and curves.n_frames == FRAMES
    for k in range(len(NAMES)):
        x, y = curves.curve_data(k)
        np.testing.assert_array_equal(x, np.arange(FRAMES) + 1)        # frames counted from 1
        np.testing.assert_array_equal(y, W[:, k])
    x, y = curves.fit_mean_curve.getData()
    np.testing.assert_array_equal(y, _fit()[0])
    np.testing.assert_array_equal(curves.fit_max_curve.getData()[1], _fit()[1])
    assert curves.model.rowCount() == len(NAMES)
    assert [curves.cell_text(k, 0) for k in range(len(NAMES))] == NAMES


def test_cursor_follows_a_connected_signal_and_is_drawn_there(qtbot, curves):
    class Timeline(QtCore.QObject):
        frame_changed = QtCore.Signal(int)

    tl = Timeline()
    tl.frame_changed.connect(curves.set_frame)
    for frame in (7, 15, 0):
        tl.frame_changed.emit(frame)
        qtbot.wait(30)
        assert curves.current_frame == frame
        # the frame axis counts from 1, as the timeline does: frame k (0-based) sits at k + 1
        assert curves.cursor.isVisible() and curves.cursor.value() == frame + 1
        assert curves.fit_cursor.value() == frame + 1
        want = curves.data_to_widget(curves.weights_plot, frame + 1, 0.5).x()
        cols = _red_columns(curves)
        assert cols and min(abs(c - want) for c in cols) <= 2, (frame, want, cols)
        # the table shows that frame's weights, the label its name and fit error (within VALUES_MS)
        W = _weights()
        want = [f"{v:.3f}" for v in W[frame]]
        qtbot.waitUntil(lambda: [curves.cell_text(k, 1) for k in range(len(NAMES))] == want, timeout=1000)
        assert f"frame {frame + 1} of {FRAMES}: f{frame:02d}" in curves.frame_label.text()
        assert f"{_fit()[0][frame]:.3g} %" in curves.frame_label.text()
    tl.frame_changed.emit(-1)      # the reference: no cursor
    qtbot.wait(30)
    assert not curves.cursor.isVisible() and curves.current_frame == -1
    assert not _red_columns(curves)


def test_fast_cursor_moves_update_the_numbers_at_a_bounded_rate_and_end_on_the_last_frame(qtbot, curves):
    W = _weights()
    shown = []
    curves.model.dataChanged.connect(lambda *a: shown.append(curves.cell_text(0, 1)))
    for frame in range(FRAMES):        # much faster than VALUES_MS: the cursor follows every frame
        curves.set_frame(frame)
        assert curves.cursor.value() == frame + 1
    assert len(shown) <= 2
    qtbot.waitUntil(lambda: curves.cell_text(0, 1) == f"{W[FRAMES - 1, 0]:.3f}", timeout=1000)
    assert f"frame {FRAMES} of {FRAMES}:" in curves.frame_label.text()


def test_click_on_a_curve_highlights_it_and_a_second_click_clears(qtbot, curves):
    W = _weights()
    for k, frame in ((3, 6), (0, 12), (4, 18)):
        with qtbot.waitSignal(curves.highlighted, timeout=1000) as sig:
            _click_plot(qtbot, curves, curves.weights_plot, frame + 1, W[frame, k])
        assert sig.args == [k] and curves.highlighted_index == k
        assert curves.curve_pen(k).widthF() == curves.HIGHLIGHT_WIDTH
        others = [j for j in range(len(NAMES)) if j != k]
        assert all(curves.curve_pen(j).color().alpha() == curves.FADE_ALPHA for j in others)
        assert curves.table.selectionModel().selectedRows()[0].row() == k
    with qtbot.waitSignal(curves.highlighted, timeout=1000) as sig:
        _click_plot(qtbot, curves, curves.weights_plot, 18 + 1, W[18, 4])
    assert sig.args == [-1]
    assert all(curves.curve_pen(j).color().alpha() == 255 for j in range(len(NAMES)))


def test_click_on_a_name_highlights_its_curve(qtbot, curves):
    table = curves.table
    for k in (2, 4, 1):
        rect = curves.cell_rect(k)
        with qtbot.waitSignal(curves.highlighted, timeout=1000) as sig:
            QTest.mouseClick(table.viewport(), LEFT, QtCore.Qt.KeyboardModifier.NoModifier, rect.center())
        assert sig.args == [k]
        assert curves.curve_pen(k).widthF() == curves.HIGHLIGHT_WIDTH
        assert curves.drawing_order()[-1] == k      # drawn last: on top


def test_click_on_the_background_or_dragging_the_cursor_asks_for_a_frame(qtbot, curves):
    # below every curve (they start at 0.12), in the weights plot and in the fit plot
    with qtbot.waitSignal(curves.frame_requested, timeout=1000) as sig:
        _click_plot(qtbot, curves, curves.weights_plot, 10.2, 0.03)      # the axis's frame 10
    assert sig.args == [9]
    assert curves.highlighted_index == -1
    mean, worst = _fit()
    with qtbot.waitSignal(curves.frame_requested, timeout=1000) as sig:
        _click_plot(qtbot, curves, curves.fit_plot, 14.8, worst.max() * 1.05)
    assert sig.args == [14]
    # drag the cursor from frame 4 to frame 11; the frames asked for are followed
    curves.frame_requested.connect(curves.set_frame)
    curves.set_frame(4)
    qtbot.wait(30)
    vp = curves.graphics.viewport()
    start = curves.data_to_widget(curves.weights_plot, 4 + 1, 0.06)
    end = curves.data_to_widget(curves.weights_plot, 11 + 1, 0.06)
    asked = []
    curves.frame_requested.connect(asked.append)
    QTest.mousePress(vp, LEFT, QtCore.Qt.KeyboardModifier.NoModifier, start)
    for i in range(1, 11):
        QTest.mouseMove(vp, start + (end - start) * (i / 10))
        qtbot.wait(10)
    QTest.mouseRelease(vp, LEFT, QtCore.Qt.KeyboardModifier.NoModifier, end)
    qtbot.wait(30)
    assert asked and asked[-1] == 11 and asked == sorted(asked)
    assert curves.current_frame == 11 and curves.cursor.value() == 12


def test_bounds_are_drawn_when_bounded_and_the_axis_follows_the_data_when_not(qtbot, curves):
    lo_line, hi_line = curves.bound_lines
    assert lo_line.isVisible() and hi_line.isVisible()
    assert (lo_line.value(), hi_line.value()) == (0.0, 1.0)
    ymin, ymax = curves.weights_plot.vb.viewRange()[1]
    assert -0.1 < ymin < 0 and 1 < ymax < 1.1
    # the dashed bound lines are on screen: dark pixels along y = 1 away from the curves
    img = curves.graphics.grab().toImage()
    p = curves.data_to_widget(curves.weights_plot, 10, 1.0)
    dark = [QtGui.QColor(img.pixel(x, p.y())).lightness() < 128 for x in range(p.x() - 40, p.x() + 40)]
    assert 10 < sum(dark) < 80    # dashed: some dark, not all
    # unbounded, with weights outside [0, 1]: no lines, the axis covers the data
    W = _weights()
    W[5, 2] = 1.7
    W[9, 0] = -0.4
    curves.set_bounds(None)
    curves.set_weights(W)
    qtbot.wait(50)
    assert not lo_line.isVisible() and not hi_line.isVisible()
    ymin, ymax = curves.weights_plot.vb.viewRange()[1]
    assert ymin <= -0.4 and ymax >= 1.7
    curves.set_bounds((0.0, 1.0))
    qtbot.wait(20)
    assert lo_line.isVisible() and curves.weights_plot.vb.viewRange()[1][1] < 1.1


def test_frames_arrive_one_by_one_with_gaps_until_solved(qtbot, curves):
    curves.set_rig(NAMES, FRAMES)
    W = _weights()
    mean, worst = _fit()
    for f in (0, 1, 2, 7):
        curves.set_frame_values(f, W[f], mean[f], worst[f])
    assert not np.isfinite(curves.curve_data(0)[1]).any()    # not drawn at once: within REDRAW_MS
    qtbot.waitUntil(lambda: np.isfinite(curves.curve_data(0)[1]).sum() == 4, timeout=2000)
    y = curves.curve_data(3)[1]
    np.testing.assert_array_equal(np.flatnonzero(np.isfinite(y)), [0, 1, 2, 7])
    np.testing.assert_array_equal(y[[0, 1, 2, 7]], W[[0, 1, 2, 7], 3])
    np.testing.assert_array_equal(np.flatnonzero(np.isfinite(curves.fit_mean_curve.getData()[1])), [0, 1, 2, 7])
    assert "4/21 frames solved" in curves.frame_label.text()
    curves.invalidate()
    assert not np.isfinite(curves.curve_data(3)[1]).any()


def test_filter_hides_the_other_blendshapes(qtbot, curves):
    qtbot.keyClicks(curves.filter, "smile")
    shown = [k for k in range(len(NAMES)) if not curves.table.isRowHidden(k)]
    assert shown == [1, 2]
    assert [k for k in range(len(NAMES)) if curves.curve_visible(k)] == [1, 2] == curves.drawing_order()
    curves.filter.clear()
    assert all(curves.curve_visible(k) for k in range(len(NAMES)))


def test_many_blendshapes_get_distinct_colours(qtbot):
    from dtviewer.app.weight_curves import curve_color

    K = 76
    cols = {curve_color(k, K).name() for k in range(K)}
    assert len(cols) == K


def test_the_frame_axis_counts_from_1_like_the_timeline(qtbot, curves):
    lo, hi = curves.weights_plot.vb.viewRange()[0]
    assert 0.5 < lo <= 1.0 and FRAMES <= hi < FRAMES + 0.5          # frames 1..FRAMES, a little padding
    assert curves.fit_plot.vb.viewRange()[0] == [lo, hi]
    ticks = [v for level in curves.fit_plot.bottom.tickValues(lo, hi, 400) for v in level[1]]
    assert ticks and min(ticks) >= 1
    assert curves.fit_plot.bottom.labelText == "frame"
