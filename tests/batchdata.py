"""A small synthetic clip library for the batch tests and benchmarks: one source tube, two
characters (one of the same topology, one of another, with markers), three clips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder

SOURCE = dict(n_around=16, n_along=12, radius=0.3, length=2.0)
FAT = dict(n_around=20, n_along=14, radius=0.45, length=2.4)


def _ring_vertex(n_around: int, i: int, j: int) -> int:
    return i * n_around + j


def markers(src=SOURCE, tgt=FAT) -> list[dict]:
    """Marker pairs at the same (along, around) fractions of both tubes, plus the two cap centres."""
    out = []
    for fa in (0.0, 0.25, 0.5, 0.75, 1.0):
        for fr in (0.0, 0.25, 0.5, 0.75):
            s = _ring_vertex(src["n_around"], round(fa * src["n_along"]), round(fr * src["n_around"]))
            t = _ring_vertex(tgt["n_around"], round(fa * tgt["n_along"]), round(fr * tgt["n_around"]))
            out.append({"source": s, "target": t})
    ns = (src["n_along"] + 1) * src["n_around"]
    nt = (tgt["n_along"] + 1) * tgt["n_around"]
    out += [{"source": ns, "target": nt}, {"source": ns + 1, "target": nt + 1}]
    return out


def write_library(root: Path, frames: tuple[int, int, int] = (4, 5, 3), bad_clip: bool = False) -> dict:
    """Write meshes, markers, poses and a job file under ``root``; returns the paths."""
    root = Path(root)
    data = root / "data"
    (data / "bend").mkdir(parents=True, exist_ok=True)
    V, F = cylinder(**SOURCE)
    write_obj(data / "tube.obj", V, F)
    write_obj(data / "stretched.obj", V * np.array([1.5, 0.8, 0.8]) + np.array([0.0, 1.0, 0.0]), F)
    Vf, Ff = cylinder(**FAT)
    write_obj(data / "fat.obj", Vf, Ff)
    (data / "tube-fat.json").write_text(json.dumps({"format": "dtviewer-markers", "version": 1,
                                                    "markers": markers()}))
    for k in range(frames[0]):
        write_obj(data / "bend" / f"bend-{k + 1}.obj", bend_twist(V, bend=0.25 * (k + 1), twist=0.0), F)
    twist = np.stack([bend_twist(V, bend=0.1, twist=0.3 * (k + 1)) for k in range(frames[1])])
    np.savez(data / "twist.npz", vertices=twist, names=np.asarray([f"twist-{k + 1}" for k in range(frames[1])]))
    for k in range(frames[2]):
        W = V.copy()
        W[:, 1] += 0.1 * np.sin(3 * W[:, 0] + k)
        write_obj(data / f"wave-{k + 1}.obj", W, F)
    clips = """
[[clips]]
name = "bend"
source = "tube"
poses = "data/bend"

[[clips]]
name = "twist"
source = "tube"
poses = "data/twist.npz"
fps = 30

[[clips]]
name = "wave"
source = "tube"
poses = ["data/wave-*.obj"]
"""
    if bad_clip:
        Vb, Fb = cylinder(n_around=10, n_along=4)
        write_obj(data / "broken-1.obj", Vb, Fb)    # not a pose of the tube: other vertex count
        clips += """
[[clips]]
name = "broken"
source = "tube"
poses = "data/broken-1.obj"
"""
    job = root / "job.toml"
    job.write_text(f"""# two characters, three clips of one source
version = 1

[options]
format = "obj"
normals = true

[sources]
tube = "data/tube.obj"

[[characters]]
name = "stretched"
target = "data/stretched.obj"

[[characters]]
name = "fat"
target = "data/fat.obj"
markers = {{ tube = "data/tube-fat.json" }}
{clips}""")
    return {"job": job, "data": data, "source": data / "tube.obj", "targets": {"stretched": data / "stretched.obj",
                                                                             "fat": data / "fat.obj"},
            "markers": data / "tube-fat.json"}


def slit_job(root: Path, clips=("talk",), options: str = "", character: str = "") -> Path:
    """``root/job.toml`` for the slit grid's tests (test_transfer_cuts.slit_grid): the source
    ``face`` and the character ``lips`` both ``face.obj``, one clip per name in ``clips`` with the
    poses ``<name>.npz``, the output NPZ; ``options`` and ``character``: more lines for the
    ``[options]`` and the ``[[characters]]`` tables.  Returns the job's path."""
    lines = ["version = 1", "[options]", 'format = "npz"', options, "[sources]", 'face = "face.obj"',
             "[[characters]]", 'name = "lips"', 'target = "face.obj"', character]
    for clip in clips:
        lines += ["[[clips]]", f'name = "{clip}"', 'source = "face"', f'poses = "{clip}.npz"']
    job = root / "job.toml"
    job.write_text("\n".join(line for line in lines if line) + "\n")
    return job
