"""A PLY or OFF file whose data does not match its header is refused, even when trimesh would
read something from it: a face corner of 1.5 where the header declares integers is not vertex 1."""

from __future__ import annotations

import pytest

from dtviewer.core.meshio import MeshError, load_mesh

VERTICES = ["0 0 0", "1 0 0", "1 1 0", "0 1 0"]


@pytest.mark.parametrize("suffix", [".ply", ".off"])
def test_a_fractional_corner_index_is_refused(tmp_path, suffix):
    faces = ["3 0 1 2", "3 0 1.5 3"]
    if suffix == ".ply":
        head = ["ply", "format ascii 1.0", "element vertex 4", "property float x", "property float y",
                "property float z", "element face 2", "property list uchar int vertex_indices", "end_header"]
    else:
        head = ["OFF", "4 2 0"]
    path = tmp_path / f"m{suffix}"
    path.write_text("\n".join(head + VERTICES + faces) + "\n")
    with pytest.raises(MeshError, match=rf"m\{suffix}: the {suffix[1:].upper()} data does not match its header: "
                                        r"a face.* is not a whole number; the file is truncated or damaged"):
        load_mesh(path)
    # the same file with whole indices reads as written
    path.write_text("\n".join(head + VERTICES + ["3 0 1 2", "3 0 1 3"]) + "\n")
    assert load_mesh(path).faces.tolist() == [[0, 1, 2], [0, 1, 3]]
