"""``dtviewer batch``: 2 characters x 3 clips run locally, on a Dask LocalCluster and on a scheduler +
two workers started as processes, with identical outputs; resume after a kill; per-pair failures;
changed inputs and options; the job file's checks; names made safe."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.names import safe_name

import batchdata

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PAIRS = [(c, k) for c in ("stretched", "fat") for k in ("bend", "twist", "wave")]


def _batch(job, out, *extra) -> int:
    return main(["batch", str(job), "-o", str(out), "-q", *extra])


def _report(out) -> dict:
    return json.loads((Path(out) / "batch-report.json").read_text())


def _status(out) -> dict:
    return {(r["character"], r["clip"]): r["status"] for r in _report(out)["pairs"]}


def tree(out) -> dict[str, bytes]:
    """Every output file's bytes by relative path; correspondences by their arrays (their report
    holds timings), the batch report left out (timings, workers)."""
    out = Path(out)
    files = {}
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if p.is_dir() or rel == "batch-report.json":
            continue
        if p.suffix == ".npz" and p.parent.name == "correspondences":
            with np.load(p, allow_pickle=False) as z:
                files[rel] = z["pairs"].tobytes() + z["deformed"].tobytes()
        else:
            files[rel] = p.read_bytes()
    return files


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Read only: tests that change inputs write their own."""
    return batchdata.write_library(tmp_path_factory.mktemp("library"), frames=FRAMES)


FRAMES = (12, 12, 12)     # enough frames that a kill lands while pairs remain


@pytest.fixture(scope="module")
def local_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "out"
    assert _batch(library["job"], out, "--workers", "2") == 0
    return out


def test_local_pool_writes_every_pair_like_transfer(library, local_run, tmp_path):
    report = _report(local_run)
    assert _status(local_run) == {p: "done" for p in PAIRS}
    assert report["scheduler"] == "local" and report["workers"] == 2
    # one correspondence for (tube, fat), reused by fat's three clips; none for the same-topology character
    assert [(c["character"], c["source"], c["status"]) for c in report["correspondences"]] == [("fat", "tube", "computed")]
    # each character factorized at most once per worker, and at least once
    per_character = {c: sum(r["factorized"] for r in report["pairs"] if r["character"] == c) for c in ("stretched", "fat")}
    assert all(1 <= n <= 2 for n in per_character.values()), per_character
    workers = {r["worker"] for r in report["pairs"]}
    assert report["factorizations"] <= 2 * len(workers)
    frames = dict(zip(("bend", "twist", "wave"), FRAMES))
    corr = local_run / "fat" / "correspondences" / "tube.npz"
    for character, clip in PAIRS:
        pair_dir = local_run / character / clip
        manifest = json.loads((pair_dir / "manifest.json").read_text())
        assert len(manifest["frames"]) == frames[clip]
        assert manifest["batch"]["character"] == character and manifest["batch"]["clip"] == clip
        assert manifest["fps"] == (30.0 if clip == "twist" else 24.0)          # a clip option
        # the same files `dtviewer transfer` writes for this pair
        ref = tmp_path / character / clip
        args = ["transfer", "--source", str(library["source"]), "--target", str(library["targets"][character]),
                "--poses", *_poses(library, clip), "-o", str(ref), "-q", "--normals",
                "--fps", str(manifest["fps"])]
        if character == "fat":
            args += ["--correspondence", str(corr)]
        assert main(args) == 0
        ref_manifest = json.loads((ref / "manifest.json").read_text())
        assert [f["output"] for f in ref_manifest["frames"]] == [f["output"] for f in manifest["frames"]]
        for f in ref_manifest["frames"]:
            assert (pair_dir / f["output"]).read_bytes() == (ref / f["output"]).read_bytes()


def _poses(library, clip):
    data = library["data"]
    return {"bend": [str(data / "bend")], "twist": [str(data / "twist.npz")], "wave": [str(data / "wave-*.obj")]}[clip]


def test_rerun_skips_finished_pairs_and_force_redoes_them(library, local_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(local_run, out)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*.obj")}
    assert _batch(library["job"], out, "--workers", "1") == 0
    assert _status(out) == {p: "skipped" for p in PAIRS}
    assert [c["status"] for c in _report(out)["correspondences"]] == ["reused"]
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.obj")} == before       # nothing rewritten
    assert _batch(library["job"], out, "--workers", "1", "--force") == 0
    assert _status(out) == {p: "done" for p in PAIRS}
    assert tree(out) == tree(local_run)


def test_dask_local_cluster_gives_identical_outputs(library, local_run, tmp_path):
    import distributed   # CI installs the [cluster] extra: this test runs there, never skips
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  host="127.0.0.1") as cluster:
        out = tmp_path / "out"
        assert _batch(library["job"], out, "--scheduler", cluster.scheduler_address) == 0
    report = _report(out)
    assert report["scheduler"] == cluster.scheduler_address and report["workers"] == 2
    assert _status(out) == {p: "done" for p in PAIRS}
    assert tree(out) == tree(local_run)


@pytest.fixture
def dask_processes(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1; yields (scheduler address, worker
    processes)."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    log = open(tmp_path / "dask.log", "w")
    try:
        procs.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(sched_file)],
                                      stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (tmp_path / "dask.log").read_text()
            time.sleep(0.2)
        for _ in range(2):
            procs.append(subprocess.Popen([str(BIN / "dask"), "worker", "--scheduler-file", str(sched_file),
                                           "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard"],
                                          stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        address = json.loads(sched_file.read_text())["address"]
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, procs[1:]
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()


def test_dask_scheduler_and_worker_processes_give_identical_outputs(library, local_run, tmp_path, dask_processes):
    address, _ = dask_processes
    out = tmp_path / "out"
    env = {**os.environ, "DASK_SCHEDULER_ADDRESS": address}       # the address from the environment
    proc = subprocess.run([str(BIN / "dtviewer"), "batch", str(library["job"]), "-o", str(out), "--json"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["scheduler"] == address and summary["workers"] == 2
    assert (summary["done"], summary["skipped"], summary["failed"]) == (6, 0, 0)
    # per-pair lines in the log
    for character, clip in PAIRS:
        assert f"batch: {character}/{clip}: done" in proc.stderr
    report = _report(out)
    assert len({r["worker"] for r in report["pairs"]}) == 2                          # both workers served
    assert tree(out) == tree(local_run)


def test_a_lost_dask_worker_s_task_is_run_again(library, local_run, tmp_path, dask_processes):
    address, workers = dask_processes
    lib = library
    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "dtviewer"), "batch", str(lib["job"]), "-o", str(out), "--scheduler", address,
                             "-q", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not list(out.glob("*/*/manifest.json")):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.killpg(workers[0].pid, signal.SIGKILL)            # a worker (and its nanny) lost mid-batch
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    # a task the lost worker had finished (manifest written, result not delivered) is re-run as a skip
    assert summary["done"] + summary["skipped"] == 6 and summary["failed"] == 0, summary
    assert tree(out) == tree(local_run)


def test_resume_after_kill_redoes_only_unfinished_pairs(library, local_run, tmp_path):
    lib = library
    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "dtviewer"), "batch", str(lib["job"]), "-o", str(out), "--workers", "1", "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while not list(out.glob("*/*/manifest.json")):
            assert proc.poll() is None, "the batch ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)              # the batch and its worker, mid-run
        proc.wait()
    time.sleep(0.5)
    finished = {(p.parent.parent.name, p.parent.name) for p in out.glob("*/*/manifest.json")}
    assert 1 <= len(finished) < 6, finished
    assert not (out / "batch-report.json").exists()
    unfinished = sorted(set(PAIRS) - finished)[0]
    partial = out.joinpath(*unfinished) / f".{unfinished[1]}-1.obj.k1ll3d.part"   # a write the kill cut short
    partial.parent.mkdir(parents=True, exist_ok=True)
    partial.write_bytes(b"v 1 2")
    assert _batch(lib["job"], out, "--workers", "2") == 0
    status = _status(out)
    assert {p for p, s in status.items() if s == "skipped"} == finished
    assert {p for p, s in status.items() if s == "done"} == set(PAIRS) - finished
    assert tree(out) == tree(local_run)          # also: the partial file is gone
    assert not list(out.rglob(".*.part"))                  # no temp file of the killed run is left


def test_changed_input_or_option_reruns_only_that_pair(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib")
    out = tmp_path / "out"
    assert _batch(lib["job"], out, "--workers", "1") == 0
    job = lib["job"]
    # an option of one clip: format obj -> usd re-runs its two pairs; their OBJ files are removed
    job.write_text(job.read_text().replace('fps = 30\n', 'fps = 30\nformat = "usd"\n'))
    assert _batch(job, out, "--workers", "1") == 0
    assert _status(out) == {p: "done" if p[1] == "twist" else "skipped" for p in PAIRS}
    for character in ("stretched", "fat"):
        names = sorted(p.name for p in (out / character / "twist").iterdir())
        assert names == ["manifest.json", "sequence.usdc"]
    # a pose file of one clip
    wave = lib["data"] / "wave-2.obj"
    wave.write_text(wave.read_text().replace("v 0 ", "v 0.01 ", 1))
    assert _batch(job, out, "--workers", "1") == 0
    assert _status(out) == {p: "done" if p[1] == "wave" else "skipped" for p in PAIRS}
    # the markers of one character: its correspondence is recomputed and its pairs re-run
    markers = json.loads(lib["markers"].read_text())
    markers["markers"] = markers["markers"][:-1]
    lib["markers"].write_text(json.dumps(markers))
    assert _batch(job, out, "--workers", "1") == 0
    assert _status(out) == {p: "done" if p[0] == "fat" else "skipped" for p in PAIRS}
    assert [c["status"] for c in _report(out)["correspondences"]] == ["computed"]
    # a deleted output makes its pair incomplete
    (out / "stretched" / "bend" / "bend-2.obj").unlink()
    assert _batch(job, out, "--workers", "1") == 0
    assert _status(out) == {p: "done" if p == ("stretched", "bend") else "skipped" for p in PAIRS}


def test_a_bad_clip_fails_alone_with_the_transfer_message(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path / "lib", bad_clip=True)
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "--workers", "2", "--json"]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert (summary["done"], summary["skipped"], summary["failed"]) == (6, 0, 2)
    # the message `dtviewer transfer` prints for the same clip
    assert main(["transfer", "--source", str(lib["source"]), "--target", str(lib["targets"]["fat"]),
                 "--poses", str(lib["data"] / "broken-1.obj"), "-o", str(tmp_path / "t"), "-q"]) == 2
    message = capsys.readouterr().err.strip().removeprefix("dtviewer: error: ")
    assert "52 vertices" in message
    report = _report(out)
    failed = [r for r in report["pairs"] if r["status"] == "failed"]
    assert [(r["character"], r["clip"]) for r in failed] == [("stretched", "broken"), ("fat", "broken")]
    assert all(r["error"] == message for r in failed)
    assert summary["failures"] == [{"pair": f"{c}/broken", "error": message} for c in ("stretched", "fat")]
    assert f"batch: fat/broken: failed: {message}" in captured.err
    for character, clip in PAIRS:
        assert (out / character / clip / "manifest.json").exists()
    assert not (out / "fat" / "broken" / "manifest.json").exists()
    assert {k: v for k, v in report["summary"].items()} == {"done": 6, "skipped": 0, "failed": 2}


def test_a_failed_correspondence_fails_its_pairs_only(tmp_path, monkeypatch, capsys):
    lib = batchdata.write_library(tmp_path / "lib")
    lib["markers"].write_text(json.dumps({"format": "dtviewer-markers", "version": 1,
                                          "markers": [{"source": 0, "target": 0}, {"source": 1, "target": 1}]}))
    out = tmp_path / "out"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9")
    assert _batch(lib["job"], out, "--workers", "1") == 2        # --workers with a scheduler in the environment
    assert "--scheduler local" in capsys.readouterr().err
    assert _batch(lib["job"], out, "--workers", "1", "--scheduler", "local") == 1
    report = _report(out)
    (corr,) = report["correspondences"]
    assert corr["status"] == "failed" and str(lib["markers"]) in corr["error"]
    assert _status(out) == {p: "failed" if p[0] == "fat" else "done" for p in PAIRS}
    assert all(r["error"] == f"correspondence failed: {corr['error']}" for r in report["pairs"] if r["character"] == "fat")


def _job(tmp_path, text: str) -> Path:
    lib = batchdata.write_library(tmp_path / "lib")
    job = lib["job"]
    job.write_text(text.format(data=lib["data"]))
    return job


@pytest.mark.parametrize("text,expect", [
    ("this is = not toml [", "not a valid TOML"),
    ('colour = "red"\n', "unknown top-level key"),
    ('[[characters]]\ntarget = "{data}/fat.obj"\nfps = -1\n[[clips]]\nsource = "{data}/tube.obj"\nposes = "{data}/bend"\n',
     "fps = -1 must be a positive number"),
    ('[[characters]]\ntarget = "{data}/fat.obj"\nformt = "obj"\n[[clips]]\nsource = "{data}/tube.obj"\nposes = "{data}/bend"\n',
     "unknown option 'formt'"),
    ('[options]\nformat = "fbx"\n[[characters]]\ntarget = "{data}/fat.obj"\n[[clips]]\nsource = "{data}/tube.obj"\n'
     'poses = "{data}/bend"\n', "format 'fbx'"),
    ('[[characters]]\nname = "A"\ntarget = "{data}/fat.obj"\n[[characters]]\nname = "a"\ntarget = "{data}/fat.obj"\n'
     '[[clips]]\nsource = "{data}/tube.obj"\nposes = "{data}/bend"\n', "would share the folder"),
    ('[[characters]]\nname = "x/y"\ntarget = "{data}/fat.obj"\n[[characters]]\nname = "x:y"\ntarget = "{data}/fat.obj"\n'
     '[[clips]]\nsource = "{data}/tube.obj"\nposes = "{data}/bend"\n', "would share the folder 'x_y'"),
    ('[[characters]]\ntarget = "{data}/fat.obj"\n[[clips]]\nsource = "{data}/tube.obj"\nposes = "{data}/bend"\n'
     'characters = ["camel"]\n', "lists character 'camel'"),
    ('[[characters]]\ntarget = "{data}/fat.obj"\n', "at least one [[characters]] and one [[clips]]"),
    ('[[characters]]\ntarget = "{data}/fat.obj"\nbounded = true\n[[clips]]\nsource = "{data}/tube.obj"\n'
     'poses = "{data}/bend"\n', "need target_basis"),
])
def test_bad_job_files_exit_2_naming_the_file(tmp_path, capsys, text, expect):
    job = _job(tmp_path, text)
    assert _batch(job, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(job) in err and expect in err, err
    assert not (tmp_path / "out").exists()


def test_names_from_the_job_file_cannot_steer_outputs(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib")
    job = lib["job"]
    text = job.read_text().replace('name = "stretched"', 'name = "../../escaped"').replace(
        'name = "bend"', 'name = "/etc/bend"')
    job.write_text(text)
    out = tmp_path / "deep" / "out"
    assert _batch(job, out, "--workers", "1") == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(["batch-report.json", safe_name("../../escaped"), "fat"])
    assert safe_name("../../escaped") == "_.._escaped"
    assert safe_name("/etc/bend") == "_etc_bend"
    assert (out / "_.._escaped" / "_etc_bend" / "manifest.json").exists()
    assert sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["out"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep", "lib"]


def test_missing_cluster_extra_names_it(library, tmp_path, monkeypatch, capsys):
    for name in [m for m in sys.modules if m == "distributed" or m.startswith("distributed.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert _batch(library["job"], tmp_path / "out", "--scheduler", "tcp://127.0.0.1:8786") == 2
    err = capsys.readouterr().err.strip()
    assert "[cluster]" in err and "pip install 'dtviewer[cluster]'" in err and err.count("\n") == 0


def test_unreachable_scheduler_is_a_one_line_error(library, tmp_path, capsys):
    import socket

    with socket.socket() as s:            # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    from dtviewer.core import batch

    monkey_timeout = batch.connect_dask.__defaults__
    batch.connect_dask.__defaults__ = (3.0,)
    try:
        assert _batch(library["job"], tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}") == 2
    finally:
        batch.connect_dask.__defaults__ = monkey_timeout
    err = capsys.readouterr().err.strip()
    assert f"tcp://127.0.0.1:{port}" in err and "cannot reach a Dask scheduler" in err


def test_rig_character_writes_what_transfer_target_basis_writes(tmp_path):
    from dtviewer.core.meshio import load_mesh
    from dtviewer.core.subspace import TargetBasis

    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    target = load_mesh(lib["targets"]["stretched"])
    V = target.vertices
    basis = np.stack([np.where(V[:, :1] > 1.5, [0.0, 0.3, 0.0], 0.0), 0.1 * (V - V.mean(axis=0))])
    TargetBasis(V, basis, ["tip up", "grow"]).save(lib["data"] / "rig.npz")
    job = lib["job"]
    job.write_text(job.read_text().replace('target = "data/stretched.obj"\n',
                                           'target = "data/stretched.obj"\ntarget_basis = "data/rig.npz"\n'
                                           'bounded = true\n'))
    out = tmp_path / "out"
    assert _batch(job, out, "--workers", "1") == 0
    pair = out / "stretched" / "bend"
    ref = tmp_path / "ref"
    assert main(["transfer", "--source", str(lib["source"]), "--target", str(lib["targets"]["stretched"]),
                 "--poses", str(lib["data"] / "bend"), "-o", str(ref), "-q", "--normals",
                 "--target-basis", str(lib["data"] / "rig.npz"), "--bounded"]) == 0
    names = sorted(p.name for p in ref.iterdir())
    assert names == sorted(p.name for p in pair.iterdir())
    assert {"weights.csv", "animation.glb"} <= set(names)
    for name in names:
        if name != "manifest.json":
            assert (pair / name).read_bytes() == (ref / name).read_bytes(), name
    manifest = json.loads((pair / "manifest.json").read_text())
    assert manifest["mode"] == "subspace" and manifest["bounded"] is True and manifest["blendshapes"] == ["tip up", "grow"]


def test_a_writer_killed_after_its_commit_leaves_nothing_after_the_rerun(library, local_run, tmp_path):
    """A pair's folder that was committed (its manifest complete) by a worker killed before it
    released the folder: the rerun skips the pair and removes the lock and staging it left."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(local_run, out)
    folder = out / "stretched" / "bend"
    (folder / ".dtviewer.lock").write_text("pid 999999, since 00:00:00: dask worker\n")
    staging = folder / ".dtviewer-staging-dead"
    staging.mkdir()
    (staging / "bend-01.obj").write_text("half written\n")
    assert _batch(library["job"], out, "--workers", "1") == 0
    assert set(_status(out).values()) == {"skipped"}
    assert tree(out) == tree(local_run)


def test_a_rig_pair_honours_unmatched_weight_as_transfer_does(tmp_path):
    """A rig character whose map leaves part of the target unmatched: the batch pair with
    ``unmatched_weight`` is the single command's ``--unmatched-weight`` output, byte for byte."""
    from dtviewer.core.correspondence import Correspondence, markers_hash, mesh_hash
    from dtviewer.core.meshio import load_mesh
    from dtviewer.core.subspace import TargetBasis

    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    source, target = load_mesh(lib["source"]), load_mesh(lib["targets"]["stretched"])
    V = target.vertices
    # the identity map without the triangles of the target's far end (about a fifth of them)
    centroid_x = V[target.faces].mean(axis=1)[:, 0]
    kept = np.flatnonzero(centroid_x < np.quantile(centroid_x, 0.8))
    Correspondence(pairs=np.stack([kept, kept], axis=1), deformed=source.vertices, params={},
                   source_hash=mesh_hash(source.vertices, source.faces), target_hash=mesh_hash(V, target.faces),
                   markers_hash=markers_hash(np.zeros((0, 2), np.int64))).save(lib["data"] / "partial.npz")
    basis = np.stack([np.where(V[:, :1] > 1.5, [0.0, 0.3, 0.0], 0.0), 0.1 * (V - V.mean(axis=0))])
    TargetBasis(V, basis, ["tip up", "grow"]).save(lib["data"] / "rig.npz")
    job = lib["job"]
    job.write_text(job.read_text().replace('target = "data/stretched.obj"\n',
                                           'target = "data/stretched.obj"\ntarget_basis = "data/rig.npz"\n'
                                           'correspondence = "data/partial.npz"\n')
                   .replace("normals = true\n", "normals = true\nunmatched_weight = 3.0\n"))
    out = tmp_path / "out"
    assert _batch(job, out, "--workers", "1") == 0
    pair = out / "stretched" / "bend"
    outputs = {}
    for weight in ("3", "0.1"):
        ref = outputs[weight] = tmp_path / f"ref-{weight}"
        assert main(["transfer", "--source", str(lib["source"]), "--target", str(lib["targets"]["stretched"]),
                     "--poses", str(lib["data"] / "bend"), "-o", str(ref), "-q", "--normals",
                     "--correspondence", str(lib["data"] / "partial.npz"), "--unmatched-weight", weight,
                     "--target-basis", str(lib["data"] / "rig.npz")]) == 0
    names = sorted(p.name for p in outputs["3"].iterdir() if p.name != "manifest.json")
    assert names == sorted(p.name for p in pair.iterdir() if p.name != "manifest.json")
    assert (outputs["3"] / "weights.csv").read_bytes() != (outputs["0.1"] / "weights.csv").read_bytes()
    for name in names:
        assert (pair / name).read_bytes() == (outputs["3"] / name).read_bytes(), name
    manifest = json.loads((pair / "manifest.json").read_text())
    single = json.loads((outputs["3"] / "manifest.json").read_text())
    assert manifest["unmatched_weight"] == single["unmatched_weight"] == 3.0
    assert manifest["target_unmatched"] == single["target_unmatched"] > 0.1
