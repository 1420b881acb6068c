"""``dtviewer --screenshot`` with a bad input prints its one error line and nothing else: Qt's offscreen
platform (used when there is no display) printed "This plugin does not support propagateSizeHints()"
and VTK a warning about the X server besides it."""

from __future__ import annotations

import os
import subprocess
import sys

from dtviewer.core.meshio import write_obj

from meshes import cylinder


def test_a_screenshot_with_a_bad_input_prints_the_error_line_only(tmp_path):
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "good.obj", V, F)
    (tmp_path / "bad.obj").write_text("garbage\n")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    proc = subprocess.run([sys.executable, "-m", "dtviewer", "--source", str(tmp_path / "bad.obj"), "--target",
                           str(tmp_path / "good.obj"), "--screenshot", str(tmp_path / "out.png")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env={**env, "DTVIEWER_STATE_DIR": str(tmp_path / "state")})
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f"dtviewer: error: {tmp_path / 'bad.obj'}: the file holds no triangle mesh (no vertices and no faces: "
        "no 'v' or 'f' lines); the file has 1 'garbage' line, keywords OBJ does not have; check that the file "
        "is an OBJ mesh (faces are 'f' lines, vertices 'v' lines)."]
    assert not (tmp_path / "out.png").exists()
