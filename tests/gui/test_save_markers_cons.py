"""Markers > Save markers as .cons, then Load markers: the names come back (they were dropped)."""

from __future__ import annotations

import pytest

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui


def test_saving_markers_as_cons_keeps_their_names(window, demo, tmp_path, dialogs, monkeypatch):
    from dtviewer.app import files

    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    names = [f"m{m.id} left" if m.id % 3 else "" for m in st.markers]
    for m, name in zip(list(st.markers), names):
        st.rename_marker(m.id, name)
    pairs = [(m.source, m.target) for m in st.markers]
    path = tmp_path / "named.cons"
    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    press(window, "Ctrl+Shift+E")
    assert path.exists() and window.errors == []
    st.set_markers([])
    assert len(st.markers) == 0
    press(window, "Ctrl+Shift+O")
    assert [(m.source, m.target) for m in st.markers] == pairs
    assert [m.name for m in st.markers] == names
    st.clear()
