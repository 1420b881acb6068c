"""float32 outputs (obj, ply, glb, usd) of a mesh far from the origin for its size lose precision:
the export says so, and npz (float64) keeps it."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from dtviewer.core import export
from dtviewer.core.errors import DtviewerWarning
from meshes import bend_twist, cylinder


def write_obj64(path, V, F):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(V).tolist())
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(F).tolist()))


def scene(tmp_path, offset):
    V, F = cylinder(12, 8)
    write_obj64(tmp_path / "src.obj", V + offset, F)
    write_obj64(tmp_path / "tgt.obj", V * [1.0, 1.5, 1.5] + offset, F)
    for i, a in enumerate((0.2, 0.5), start=1):
        write_obj64(tmp_path / "poses" / f"walk-{i}.obj", bend_twist(V, a, a / 2) + offset, F)
    return tmp_path


def run(tmp_path, fmt):
    return subprocess.run([sys.executable, "-m", "dtviewer", "transfer", "--source", tmp_path / "src.obj",
                           "--target", tmp_path / "tgt.obj", "--poses", tmp_path / "poses", "-o",
                           tmp_path / f"out-{fmt}", "--format", fmt, "-q"], capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "default"})


@pytest.mark.parametrize("fmt", ["obj", "glb"])
def test_far_from_the_origin_float32_output_warns(tmp_path, fmt):
    r = run(scene(tmp_path, np.array([1e6, 0.0, 0.0])), fmt)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "stores float32" in ln]
    assert len(lines) == 1 and "--format npz" in lines[0] and f"{fmt} output" in lines[0]


def test_near_the_origin_and_npz_do_not_warn(tmp_path):
    near = run(scene(tmp_path, np.zeros(3)), "obj")
    assert near.returncode == 0 and "float32" not in near.stderr
    far = scene(tmp_path / "far", np.array([1e6, 0.0, 0.0]))
    r = run(far, "npz")
    assert r.returncode == 0 and "float32" not in r.stderr


def test_warn_precision_threshold():
    V, _ = cylinder(12, 8)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    # float32 rounds 2**k by 2**(k - 24) (half a spacing): pick the offsets either side of the threshold
    k_over = int(np.ceil(np.log2(export.PRECISION_WARNING * diag))) + 24
    for k, expected in ((k_over, 1), (k_over - 2, 0)):
        X = (V + [2.0 ** k, 0, 0])[None]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            export.warn_precision(X, ["f"], "ply")
            export.warn_precision(X, ["f"], "npz")
        assert len([w for w in caught if issubclass(w.category, DtviewerWarning)]) == expected, k


@pytest.mark.parametrize("via", ["check_frames", "FrameWriter"])
def test_the_range_checks_hand_their_largest_coordinates_to_the_precision_warning(tmp_path, monkeypatch, via):
    """check_frames and FrameWriter.submit compute each frame's largest |coordinate| for the float32
    range check; the precision warning takes those (no second pass over the frames) and says the same
    as when it computes them itself."""
    from dtviewer.core.atomic import StagedOutput

    V, F = cylinder(12, 8)
    frames = np.stack([V + [2.0 ** k, -3.0, 0.0] for k in (1, 30, 12)])
    names = ["a", "b", "c"]
    with warnings.catch_warnings(record=True) as alone:
        warnings.simplefilter("always")
        export.warn_precision(frames, names, "obj")
    assert len(alone) == 1 and "pose 'b'" in str(alone[0].message)
    handed, real = [], export.warn_precision

    def spy(V, names, fmt, largest=None, **kwargs):
        handed.append(largest)
        return real(V, names, fmt, largest, **kwargs)

    monkeypatch.setattr(export, "warn_precision", spy)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if via == "check_frames":
            export.check_frames(frames, names, "obj")
        else:
            with StagedOutput(tmp_path / "out", [f"{n}.obj" for n in names]) as out:
                writer = export.FrameWriter(out, names, F, "obj", len(V))
                writer._frame.write = lambda path, X: None    # noqa: SLF001
                try:
                    for i, X in enumerate(frames):
                        writer.submit(i, X)
                    for _ in writer.finish(frames):
                        pass
                finally:
                    writer.close()
    assert len(handed) == 1 and handed[0] is not None
    assert np.array_equal(handed[0], np.abs(frames).max(axis=(1, 2)))
    assert [str(w.message) for w in caught if issubclass(w.category, DtviewerWarning)] == \
        [str(w.message) for w in alone]


def _warning_texts(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn()
    return [str(w.message) for w in caught if issubclass(w.category, DtviewerWarning)]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_precision_check_with_a_stray_vertex_does_not_copy_the_frames(dtype, monkeypatch):
    """With a vertex no face uses, the check measured the used vertices of a copy of every frame
    (V[:, used]): the poses' size again at the export's peak. It now takes them a few frames at a
    time; the warning is the one measured on the used vertices alone."""
    import tracemalloc

    monkeypatch.setattr(export, "_BOX_CHUNK", 1 << 21, raising=False)   # 2 MiB a time: many chunks, the last short
    V, F = cylinder(60, 40)                        # 2 460 vertices
    frames = 1200
    shrink = np.linspace(1.0, 0.02, frames)        # the last frame the smallest: the one the warning names
    P = np.empty((frames, len(V) + 1, 3), dtype)
    P[:, :-1] = V[None] * shrink[:, None, None] + 3.0e3
    P[:, -1] = 1.0e9                               # no face uses it
    names = [f"f{i}" for i in range(frames)]
    used = np.arange(len(V))
    expected = _warning_texts(lambda: export.warn_precision(P[:, used], names, "obj"))
    assert len(expected) == 1 and f"pose 'f{frames - 1}'" in expected[0]
    tracemalloc.start()
    try:
        got = _warning_texts(lambda: export.warn_precision(P, names, "obj", faces=F))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert got == expected
    assert P.nbytes > 4 * export._BOX_CHUNK
    assert peak < 3 * export._BOX_CHUNK < P.nbytes / 4, (peak, P.nbytes)   # before: more than P.nbytes
    # near the origin no frame warns, with the stray vertex or without
    Q = P.copy()
    Q[:, :-1] -= 3.0e3
    assert _warning_texts(lambda: export.warn_precision(Q, names, "obj", faces=F)) == [] == \
        _warning_texts(lambda: export.warn_precision(Q[:, used], names, "obj"))
