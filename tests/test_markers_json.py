"""JSON marker files: extra fields and unicode names are kept or ignored; a file of another format
or of a newer version is refused rather than read as something it is not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.core.markers import MarkerError, load_markers


def write(tmp_path, doc, name="m.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")
    return p


def test_extra_fields_and_unicode_names(tmp_path):
    doc = {"format": "dtviewer-markers", "version": 1, "author": "x",
           "markers": [{"source": 3, "target": 7, "name": "Nüster 鼻", "colour": "red"}, {"source": 4, "target": 1}]}
    m = load_markers(write(tmp_path, doc, "mark ü.json"))
    np.testing.assert_array_equal(m.pairs, [[3, 7], [4, 1]])
    assert m.names == ["Nüster 鼻", ""]


@pytest.mark.parametrize("field,value,match", [("version", 2, "version 2"), ("version", "1", "version '1'"),
                                               ("format", "dtviewer-transfer", "not a dtviewer marker file")])
def test_other_formats_and_newer_versions_are_refused(tmp_path, field, value, match):
    doc = {"format": "dtviewer-markers", "version": 1, "markers": [{"source": 3, "target": 7}]}
    doc[field] = value
    with pytest.raises(MarkerError, match=match):
        load_markers(write(tmp_path, doc))


def test_a_bare_list_or_an_object_without_format_still_reads(tmp_path):
    for doc in ([{"source": 1, "target": 2}], {"markers": [{"source": 1, "target": 2}]}):
        np.testing.assert_array_equal(load_markers(write(tmp_path, doc)).pairs, [[1, 2]])
