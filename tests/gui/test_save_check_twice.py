"""Two saves at once (Save correspondence chosen again while the first's pose check runs, the window
live): the second's check superseded the first's, and the first save then wrote its file without
the pose check record, as if the check had been stopped by other work, so ``dtviewer transfer
--correspondence`` could not trust a file the viewer had just checked.  Each file gets its record."""

from __future__ import annotations

import pytest

from test_check_record_save import _ask, _gate, _meanwhile, _open

pytestmark = pytest.mark.gui


def test_a_save_chosen_while_another_saves_check_runs_leaves_both_files_their_record(window, demo, tmp_path, dialogs,
                                                                                    qtbot, monkeypatch):
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        entered, gate = _gate(monkeypatch)
        first, second = tmp_path / "first.npz", tmp_path / "second.npz"

        def save_again():
            gate.set()                                     # the checks run freely from now on
            _ask(monkeypatch, second)
            window.act["save_corr"].trigger()

        _ask(monkeypatch, first)
        timer = _meanwhile(qtbot, entered, save_again)
        window.act["save_corr"].trigger()
        timer.stop()
        assert entered.is_set() and second.exists() and first.exists()
        hashes = check_record.hashes_of(st.source, st.target, st.to_markers())
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        for path in (first, second):
            rec, why = check_record.trusted_record(load_correspondence(path, st.source, st.target).report, hashes)
            assert why == "" and rec is not None, path.name
            assert {k: v for k, v in rec.items() if k != "seconds"} == \
                {k: v for k, v in expected.items() if k != "seconds"}
        assert window.statusBar().currentMessage().startswith(
            f"correspondence saved to {first} (pose check: {check_record.verdict_word(expected)})")
    finally:
        gate.set()
        st.clear()
