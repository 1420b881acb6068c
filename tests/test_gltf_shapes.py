"""A .gltf whose JSON is not shaped as glTF says (a number where an object belongs, a list for a
buffer, a number for a URI) is bad input: one line naming the file, never an internal error."""

from __future__ import annotations

import json

import pytest

from dtviewer.core.errors import DtviewerError
from dtviewer.core.meshio import load_mesh

_TRIANGLE = {"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
             "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
             "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
             "bufferViews": [{"buffer": 0, "byteLength": 36}]}

SHAPES = [0, [], "x", {"buffers": 3}, {"buffers": [1]}, {"extensionsRequired": 5},
          {"nodes": [{"mesh": "a"}], "meshes": 3}, dict(_TRIANGLE, buffers=[{"byteLength": 36, "uri": 7}]),
          dict(_TRIANGLE, accessors=[{"bufferView": "0", "componentType": 5126, "count": 3}])]


@pytest.mark.parametrize("doc", SHAPES, ids=[f"shape{i}" for i in range(len(SHAPES))])
def test_a_badly_shaped_gltf_is_bad_input_naming_the_file(tmp_path, doc):
    path = tmp_path / "bad.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(DtviewerError, match="bad.gltf"):
        load_mesh(path)
