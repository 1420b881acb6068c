"""An export (factorization, solves and files) in a child process, in step with its caller.

CHOLMOD's factorization is one call that keeps the interpreter locked for seconds at a million
triangles: the viewer's export dialog, which runs the export on a worker thread, froze its window
during it, and a cancel could not act inside it.  :func:`export_in_child` runs the whole export,
:meth:`Transfer.prepare <dtviewer.core.transfer.Transfer.prepare>` and
:func:`~dtviewer.core.transfer_export.export_transfer_iter` (so the same files, byte for byte, as
the command line), in a spawned child process; the caller's generator relays the child's progress.

The child never runs ahead of what the caller knows.  It sends each progress item and waits for
the caller's answer before it goes on; it says when it is about to move the files into place (the
commit: :meth:`StagedOutput.commit <dtviewer.core.atomic.StagedOutput.commit>`) and waits for
the go-ahead, and says when the commit is done.  So the caller always knows which of three states
the output folder is in:

- **staging** (before the go-ahead of the commit): nothing is in place.  Closing the generator (a
  cancel) kills the child at once, wherever it is (inside CHOLMOD too), then removes what it left:
  its lock and staging folder, and the folders it made for the output (the output folder as it
  was).  A child that dies (killed, out of memory) is cleaned up the same way and raises
  :class:`ExportProcessError` saying that nothing was written.
- **commit** (go-ahead given): the files are being moved in.  The generator yields nothing more,
  so a cancel cannot come between the decision and its outcome: the export ends written, and
  returns its files.  A child that dies during the commit raises :class:`ExportProcessError` with
  what is in place (a complete export, when the manifest, moved last, is; else how many files).
- **written** (the child said the commit is done): the export is complete; the files are returned
  even if the child dies before its last message.

The export's warnings (the float32 precision warning, the files of a replaced export left in the
folder, ...) are not lost on the child's stderr: the child records them and sends them before its
next message, and the generator raises each again (``warnings.warn_explicit``: same text,
category, file and line) on the thread that runs it, as an export in this process raises them
there, so the caller collects them the same way for both (the export dialog does, and shows them).

While the child works between two messages (its start, the factorization, a batch of solves), the
generator yields the last item again about every :data:`POLL_SECONDS`, so a cancel acts within
that time.

The inputs reach the child without their big arrays pickled: the poses (and a rig's basis) are
written to a private folder, in memory where there is one, and so are the other inputs' arrays of
:data:`FILE_ABOVE` bytes or more (the meshes' vertices and faces, the correspondence's pairs and
deformed source: 110 MB at 1.1 M + 1.1 M triangles), each once, as ``.npy`` files the child maps
(``np.load(..., allow_pickle=False)``); what is pickled into the child's start is the rest
(:func:`_pack`), kilobytes.  The folder is removed when the export ends (done, failed, cancelled,
or the child killed) and, left by a killed caller, at the next export's start.

The child dies with its caller: a viewer killed (SIGKILL, a crash, the out-of-memory killer)
does not leave it computing and holding the output folder's lock.  On Linux the kernel kills it
(``PR_SET_PDEATHSIG``, as :mod:`dtviewer.commands._calls` does for its child), inside CHOLMOD's
call too; elsewhere a thread of the child polls ``os.getppid()`` (it acts between two steps that
release the interpreter).  What a killed child leaves -- the output folder's lock (``flock``: no
longer held), its staging folder, and the private folder of the poses -- is removed by the next
export into that folder (:class:`~dtviewer.core.atomic.StagedOutput` takes over a lock nobody
holds and removes the leftovers of killed runs; the private folders of dead callers are removed
at the next export's start).  The parent-death signal is tied to the thread that started the
child: the thread that runs :func:`export_in_child`, which outlives the child (the generator ends
it).

``$DTVIEWER_TEST_EXPORT_HOLD`` (tests only), ``STEP@FOLDER``: the child stops before sending the
message of ``STEP`` (``commit``, ``committed``, or ``PHASE:DONE`` of a progress item, e.g.
``export:1``), writes ``FOLDER/held`` (``PID STEP``) and waits until ``FOLDER/release`` exists.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .atomic import OutputBusy, StagedOutput, missing_folders, remove_made_folders
from .errors import child_error_message
from .progress import Progress, Work

#: seconds between two items while the child works (how soon a cancel acts)
POLL_SECONDS = 0.05
#: seconds a child is given to end after its last message
_JOIN_SECONDS = 10.0
#: see the module docstring
HOLD_ENV = "DTVIEWER_TEST_EXPORT_HOLD"
#: the progress phase of the items about the child itself (its start, the commit)
PHASE = "process"
#: the private folder of the poses handed to the child (followed by the caller's pid)
_PREFIX = "dtviewer-export-"
#: prctl's option: the signal this process gets when its parent ends (Linux)
_PR_SET_PDEATHSIG = 1
#: seconds between two looks at the parent, where the kernel cannot watch it (not Linux)
_PARENT_POLL_SECONDS = 0.5
#: bytes from which an array of the inputs (the meshes' vertices and faces, the correspondence's
#: pairs and deformed source, ...) goes to the child as a ``.npy`` file of the private folder,
#: mapped there, instead of pickled into the child's start (see :func:`_pack`)
FILE_ABOVE = 1 << 16


class ExportProcessError(RuntimeError):
    """The export's process ended before it finished; the message says what was written."""


class FramePositions:
    """The pins' positions of each frame, computed beforehand (``positions``: one ``(c, 3)``
    array per frame, in order): ``constraint_positions`` for
    :func:`~dtviewer.core.transfer_export.export_transfer_iter`, which asks once per frame, in
    order.  Plain arrays, so it travels to a child process where the viewer's callable would not."""

    def __init__(self, positions: Sequence[np.ndarray | None]) -> None:
        self.positions = list(positions)
        self._next = 0

    def __call__(self, pose: np.ndarray) -> np.ndarray | None:
        if self._next >= len(self.positions):
            raise RuntimeError(f"FramePositions: asked for a frame beyond its {len(self.positions)}")
        self._next += 1
        return self.positions[self._next - 1]


# ---------------------------------------------------------------------------
# the inputs handed over


class _Packer(pickle.Pickler):
    """Pickles the inputs with each plain array of :data:`FILE_ABOVE` bytes or more left out, as
    its place in :attr:`arrays` (each array once, however often it is referred to)."""

    def __init__(self, fh) -> None:
        super().__init__(fh, protocol=pickle.HIGHEST_PROTOCOL)
        self.arrays: list[np.ndarray] = []
        self._places: dict[int, int] = {}

    def persistent_id(self, obj):
        if type(obj) is not np.ndarray or obj.dtype.hasobject or obj.nbytes < FILE_ABOVE:
            return None
        place = self._places.get(id(obj))
        if place is None:
            place = self._places[id(obj)] = len(self.arrays)
            self.arrays.append(obj)            # kept: the id stays this array's while pickling
        return ("array", place)


def _pack(inputs) -> tuple[bytes, list[np.ndarray]]:
    """``inputs`` pickled without their big arrays, and those arrays (see :class:`_Packer`): the
    child's start carries kilobytes, not the meshes and the correspondence (70 MB at 1.1 M
    triangles), which the caller's interpreter copied into the pickle and the child out of it."""
    import io

    fh = io.BytesIO()
    packer = _Packer(fh)
    packer.dump(inputs)
    return fh.getvalue(), packer.arrays


def _array_path(folder: Path, place: int) -> Path:
    return folder / f"input-{place}.npy"


class _Unpacker(pickle.Unpickler):
    """:func:`_pack`'s inputs again, each array left out mapped from its ``.npy`` file in
    ``folder`` (copy on write: the export may change its inputs' arrays as in the caller)."""

    def __init__(self, fh, folder: Path) -> None:
        super().__init__(fh)
        self.folder = folder

    def persistent_load(self, pid):
        kind, place = pid
        if kind != "array":
            raise pickle.UnpicklingError(f"unknown input {pid!r}")
        return np.load(_array_path(self.folder, place), mmap_mode="c", allow_pickle=False)


def _unpack(packed: bytes, folder: str):
    import io

    return _Unpacker(io.BytesIO(packed), Path(folder)).load()


# ---------------------------------------------------------------------------
# the child


def _die_with(parent: int) -> None:
    """End this process when ``parent`` (the caller's pid) ends: the kernel's SIGKILL on Linux,
    else a daemon thread that polls ``os.getppid()``."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ok = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent:          # the caller died before the line above
                os._exit(128 + signal.SIGKILL)
            return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_PARENT_POLL_SECONDS)
        os._exit(128 + signal.SIGKILL)

    if os.getppid() != parent:
        os._exit(128 + signal.SIGKILL)
    threading.Thread(target=watch, name="dtviewer-export-parent", daemon=True).start()


class _Stopped(BaseException):
    """The caller said stop, or is gone: the child leaves without committing."""


def _hold(step: str) -> None:
    """Wait at ``step`` when ``$DTVIEWER_TEST_EXPORT_HOLD`` names it (see the module docstring)."""
    spec = os.environ.get(HOLD_ENV, "")
    if "@" not in spec:
        return
    wanted, folder = spec.split("@", 1)
    if wanted != step:
        return
    from .atomic import atomic_write_bytes

    atomic_write_bytes(Path(folder) / "held", f"{os.getpid()} {step}\n".encode())
    while not (Path(folder) / "release").exists():
        time.sleep(0.01)


def _relay_warnings(conn, caught: list) -> None:
    """Send the warnings ``caught`` since the last message (``("warnings", [(text, category,
    filename, lineno), ...])``, no answer awaited) and forget them; a category the caller could
    not unpickle travels as ``UserWarning``."""
    import pickle

    if not caught:
        return
    told = []
    for w in caught:
        category = w.category
        try:
            pickle.loads(pickle.dumps(category))
        except Exception:  # noqa: BLE001 - a class defined where the caller cannot import it
            category = UserWarning
        told.append((str(w.message), category, w.filename, w.lineno))
    caught.clear()
    conn.send(("warnings", told))


class _Told:
    """The child's side of the conversation: the warnings raised since the last message
    (``caught``), the message, then the caller's answer."""

    def __init__(self, conn, caught: list) -> None:
        self.conn = conn
        self.caught = caught

    def __call__(self, step: str, kind: str, value) -> None:
        _hold(step)
        _relay_warnings(self.conn, self.caught)
        self.conn.send((kind, value))
        try:
            answer = self.conn.recv()
        except (EOFError, OSError):
            answer = None
        if answer != "go":
            raise _Stopped()


class _StepOutput(StagedOutput):
    """A :class:`StagedOutput` whose commit is told: before it (the caller's go-ahead awaited) and
    after it."""

    def __init__(self, *args, told: _Told, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._told = told

    def commit(self, manifest: dict | None = None) -> list[Path]:
        order = {n: i for i, n in enumerate(self.names)}         # the order commit() returns them in
        names = sorted(self.staged(), key=lambda n: (order.get(n, len(order)), n))
        self._told("commit", "commit", {"staging": str(self.staging), "names": names, "manifest": self.manifest})
        files = super().commit(manifest)
        self._told("committed", "committed", [str(p) for p in files] + [str(self.final(self.manifest))])
        return files


def _rig_work(staged, target, poses, frame_names, rig_job: dict, kwargs: dict, folder: str):
    """The rig-mode export's work into ``staged`` (:func:`~dtviewer.core.rig_export.solve_rig_export_iter`),
    the rig's basis mapped from the private ``folder``."""
    from .rig_export import solve_rig_export_iter
    from .subspace import TargetBasis

    job = dict(rig_job)
    basis_name, neutral, names, path = job.pop("rig")
    rig = TargetBasis(neutral, np.load(Path(folder) / basis_name, mmap_mode="r", allow_pickle=False), names, path)
    return solve_rig_export_iter(staged, target, job["source"], job["pairs"], rig, job["settings"], poses,
                                 job["indices"], frame_names, poses_offset=job["indices"][0], **kwargs)


def _planned(frame_names, rig_job: dict | None, kwargs: dict) -> list[str]:
    """The files the child's export writes besides the manifest."""
    from .transfer_export import planned_names

    fmt, markers, corr = kwargs.get("fmt", "obj"), kwargs.get("markers") is not None, \
        kwargs.get("correspondence") is not None
    if rig_job is None:
        return planned_names(frame_names, fmt, markers=markers, correspondence=corr)
    from .rig_export import solve_rig_planned_names

    return solve_rig_planned_names(frame_names, fmt, fit=kwargs.get("fit") is not None, markers=markers,
                                   correspondence=corr)


def _child_main(conn, out: str, packed: bytes, folder: str, frame_names, parent: int) -> None:
    """The child: the export of :func:`export_in_child`, each item told (see the module docstring),
    its inputs ``(target, prepare, kwargs, rig_job)`` unpacked from ``packed`` (:func:`_pack`:
    their big arrays mapped from the private ``folder``), the poses mapped from
    ``folder/poses.npy``; ends with ``("done", files)``,
    ``("error", exception or None, traceback, summary)`` or, told to stop, nothing; it dies with
    ``parent`` (the caller's pid).  The warnings the export raises are recorded (under the
    commands' filters: every one, each time) and sent before the next message, so the caller
    raises them in its own thread (:func:`export_in_child`)."""
    import warnings

    _die_with(parent)
    from .errors import warning_filters

    with warnings.catch_warnings(record=True) as caught:
        warning_filters()
        _child_work(conn, _Told(conn, caught), out, packed, folder, frame_names)


def _child_work(conn, told: _Told, out, packed: bytes, folder: str, frame_names) -> None:
    """:func:`_child_main`'s export, its warnings recorded into ``told.caught``."""
    from . import export
    from .transfer import Transfer
    from .transfer_export import export_transfer_iter

    try:
        target, prepare, kwargs, rig_job = _unpack(packed, folder)
        poses = np.load(Path(folder) / "poses.npy", mmap_mode="r", allow_pickle=False)
        kwargs = dict(kwargs)
        force = kwargs.pop("force", False)
        planned = _planned(frame_names, rig_job, kwargs)
        with _StepOutput(out, planned, force=force, manifest=export.MANIFEST, error=export.ExportError,
                         told=told) as staged:
            if rig_job is not None:
                work = _rig_work(staged, target, poses, frame_names, rig_job, kwargs, folder)
            else:
                args, kw = prepare
                work = export_transfer_iter(staged, target, poses, frame_names,
                                            transfer=Transfer.prepare(*args, **kw), **kwargs)
            while True:
                try:
                    item = next(work)
                except StopIteration as stop:
                    done = stop.value
                    break
                told(f"{item.phase}:{item.done}", "item", item)
        files = done if rig_job is not None else done.files      # the rig export returns its list
        _relay_warnings(conn, told.caught)
        conn.send(("done", [str(p) for p in files]))
    except _Stopped:
        pass
    except BaseException as exc:  # noqa: BLE001 - handed to the caller
        try:
            _relay_warnings(conn, told.caught)
            conn.send(child_error_message(exc))
        except OSError:
            pass
    finally:
        conn.close()


#: the child's entry point (a module-level function: a spawned child imports it by name)
CHILD = _child_main


# ---------------------------------------------------------------------------
# the caller


def _tidy(folder: Path, made: list[Path]) -> None:
    """Remove what a killed export left in ``folder`` (its lock, staging folder), then the folders
    of ``made`` (:func:`~dtviewer.core.atomic.missing_folders` before it started) it left empty:
    :class:`~dtviewer.core.atomic.StagedOutput`'s own leaving, as for an export in this process."""
    if not folder.is_dir():                  # the killed export had not made its folder
        remove_made_folders(made)
        return
    try:
        with StagedOutput(folder, [], force=True, manifest=None, made=made):
            pass
    except OutputBusy:          # another writer holds it (not this export: it has ended)
        return


def _exit_words(proc) -> str:
    code = proc.exitcode
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def export_in_child(out: str | os.PathLike, target, poses: np.ndarray, frame_names: Sequence[str], *,
                    prepare: tuple | None = None, rig_job: dict | None = None, **kwargs) -> Work[list[Path]]:
    """:func:`~dtviewer.core.transfer_export.export_transfer_iter` into ``out`` with
    ``transfer=Transfer.prepare(*args, **kw)`` for ``prepare = (args, kw)``, run in a child process
    in step with this generator (see the module docstring); ``kwargs`` as there, picklable
    (``constraint_positions``: a :class:`FramePositions`).

    With ``rig_job`` (``source``, ``pairs``, ``rig``: a
    :class:`~dtviewer.core.subspace.TargetBasis`, ``settings``: picklable, with ``objective``,
    ``bounds``, ``tikhonov``; ``indices``: the frames' indices in the sequence, a range, whose poses
    are ``poses``) the child runs the rig-mode export instead,
    :func:`~dtviewer.core.rig_export.solve_rig_export_iter` (the subspace precompute, the weights'
    solves and the files; ``kwargs`` as there), in the same steps; the rig's basis goes through
    the private folder as the poses do.  Yields the export's items (and
    ``Progress("process", ...)`` about the child) and returns the files written, the manifest
    last.  Closing it before the commit kills the child and leaves ``out`` as it was; raises
    :class:`ExportProcessError` when the child dies, the export's own errors as they are; the
    export's warnings are raised again here, as they come (see the module docstring)."""
    import multiprocessing as mp
    import shutil
    import tempfile
    import warnings

    from .factor_process import _remove_stale, _save, _temp_root

    folder = Path(out)
    made = missing_folders(folder)
    ctx = mp.get_context("spawn")              # the caller has threads (and Qt): never fork
    conn, child_end = ctx.Pipe(duplex=True)
    state = "staging"
    ended = False                              # the child said its last word ("done" or "error")
    commit = written = None
    proc = arrays = None
    t0 = time.perf_counter()
    try:
        # the poses (the biggest input: 630 MB for 48 frames of 550 k vertices) go through a private
        # file, in memory where there is one, that the child maps: pickled, they would hold this
        # process's interpreter for their copy (0.6 s there) and take their size twice
        poses = np.asarray(poses, np.float64)
        rig = rig_job["rig"] if rig_job is not None else None
        if rig is not None:               # the basis (K x the poses' size) mapped, not pickled
            rig_job = {**rig_job, "rig": ("basis.npy", rig.neutral, list(rig.names), rig.path)}
        # the other inputs pickled without their big arrays, which go through the same folder
        packed, inputs = _pack((target, prepare, kwargs, rig_job))
        size = poses.nbytes + (rig.basis.nbytes if rig is not None else 0) + sum(a.nbytes for a in inputs)
        root = _temp_root(size)                  # the system's temporary folder when that has no room
        for stale_root in {root, _temp_root(0), tempfile.gettempdir()}:
            _remove_stale(stale_root, _PREFIX)
        arrays = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=root))     # mode 0700
        _save(arrays, "poses", poses)
        if rig is not None:
            _save(arrays, "basis", rig.basis)
        for place, a in enumerate(inputs):
            _save(arrays, _array_path(arrays, place).stem, a)
        del inputs
        proc = ctx.Process(target=CHILD, args=(child_end, str(folder), packed, str(arrays), list(frame_names),
                                               os.getpid()), daemon=True, name="dtviewer-export")
        try:
            proc.start()
        finally:
            child_end.close()
        last = Progress(PHASE, 0, 0, "starting the export's process")
        while True:
            msg = None
            while msg is None:
                if conn.poll(POLL_SECONDS):
                    try:
                        msg = conn.recv()
                    except (EOFError, OSError):
                        msg = ("gone",)
                elif not proc.is_alive() and not conn.poll():
                    msg = ("gone",)
                elif state == "staging":       # nothing in place: a cancel may act here
                    yield Progress(last.phase, last.done, last.total, last.message,
                                   {**(last.data or {}), "pid": proc.pid, "elapsed": time.perf_counter() - t0})
            kind = msg[0]
            if kind == "warnings":             # raised here, as an export in this process raises them
                for text, category, filename, lineno in msg[1]:
                    warnings.warn_explicit(text, category, filename, lineno)
            elif kind == "item":
                last = msg[1]
                yield last
                _answer(conn)
            elif kind == "commit":
                commit = msg[1]
                # the last moment a cancel leaves nothing written: after the go-ahead nothing is
                # yielded, so the caller's decision and the outcome cannot cross
                yield Progress(PHASE, 0, 0, "moving the files into place", {"pid": proc.pid})
                state = "commit"
                _answer(conn)
            elif kind == "committed":
                state, written = "written", [Path(p) for p in msg[1]]
                _answer(conn)
            elif kind == "done":
                ended = True
                return [Path(p) for p in msg[1]]
            elif kind == "error":
                ended = True
                _, exc, tb, summary = msg
                if exc is None:
                    exc = ExportProcessError(summary)
                exc.add_note(f"in the export's process:\n{tb}")
                raise exc
            else:                              # the child is gone without its last word
                proc.join(_JOIN_SECONDS)
                if state == "written":
                    return written
                if state == "commit":
                    return _died_in_commit(proc, folder, commit)
                raise ExportProcessError(f"the export's process ended unexpectedly ({_exit_words(proc)}; it may "
                                         f"have run out of memory): nothing was written ({folder} is as it was)")
    finally:
        conn.close()
        if proc is not None and proc.pid is not None:      # started
            if ended or state != "staging":
                proc.join(_JOIN_SECONDS)
            if proc.is_alive():
                proc.kill()                    # before the commit (a cancel): nothing is in place
            proc.join(_JOIN_SECONDS)
            if not ended:
                _tidy(folder, made if state == "staging" else [])
        if arrays is not None:
            shutil.rmtree(arrays, ignore_errors=True)


def _answer(conn) -> None:
    try:
        conn.send("go")
    except OSError:            # the child is gone: its end of the pipe is read next
        pass


def _died_in_commit(proc, folder: Path, commit: dict) -> list[Path]:
    """What a child that died while moving the files in left: the files when the manifest (moved
    last) is in place, else :class:`ExportProcessError` saying how many are."""
    staging = Path(commit["staging"])
    names, manifest = commit["names"], commit["manifest"]
    moved = [n for n in names if not (staging / n).exists()]
    # the new manifest is written into the staging folder first and moved in after every file: in
    # place with every file moved and none in the staging folder, it is the new one
    if len(moved) == len(names) and (folder / manifest).is_file() and not (staging / manifest).exists():
        return [folder / n for n in names] + [folder / manifest]
    raise ExportProcessError(f"the export's process ended while moving the files into {folder} "
                             f"({_exit_words(proc)}): {len(moved)} of its {len(names)} files are in place, "
                             f"without {manifest}, so the folder does not hold a complete export; export again")
