"""The viewer's one worker policy: "latest job wins", on a worker thread.

Long work is a core generator yielding :class:`~dtviewer.core.progress.Progress`.  :class:`Job`
runs one on its own ``QThread`` (the generator is closed between items when cancelled) and
re-emits ``progress(Progress)``, ``finished(result)``, ``failed(Failure)`` and ``cancelled()``
on the GUI thread (queued connections): the worker never touches a widget or VTK.

:class:`LatestJob` is what the viewer uses for every kind of background work -- the
correspondence solve, the neutral-pose check, the fit distances, the export and the timeline's
transfer -- with one policy:

- **generation counter**: ``start()`` supersedes the running job of that kind (it is cancelled, and
  whatever it still emits is dropped); only the newest job's signals reach the slots;
- **cancel**: ``cancel()`` stops the newest job between two steps (its ``cancelled`` is delivered);
- **one session**: a job whose result lands in the model (``LatestJob(..., session=state)``) belongs
  to the session it was started in; when the model starts another one (another project or the demo
  opened: ``state.events.new_session``), the job is cancelled and silenced at once (its
  ``cancelled`` is delivered then, nothing after it), so nothing the previous session started
  lands in the next;
- **join at shutdown**: every job started is kept until its thread ends, and
  :meth:`Job.shutdown_all` (or :meth:`LatestJob.shutdown`) cancels and joins them when the window
  closes; a ``LatestJob`` shut down starts nothing any more;
- **one error path**: a failure arrives as a :class:`Failure` carrying the exception and its
  traceback; :mod:`dtviewer.app.errors` shows a user-facing error's one line, or the internal-error
  dialog.

A long-lived job (the timeline's frame server) passes ``on_cancel``: called from ``cancel()`` so a
worker waiting for requests wakes up and ends.

Usage::

    solver = LatestJob("solve")
    solver.progress.connect(...); solver.finished.connect(...); solver.failed.connect(...)
    solver.start(lambda: correspond_iter(source, target, markers))
"""

from __future__ import annotations

import threading
import traceback
from dataclasses import dataclass
from typing import Callable

from PySide6 import QtCore
from PySide6.QtCore import Signal, Slot

from dtviewer.core.errors import child_error_message, is_user_error, user_message


@dataclass
class Failure:
    """An exception raised by a job (or a slot): the exception, its traceback text, and whether it
    is a user-facing error (bad input: its one-line message is for the user)."""

    exc: BaseException
    details: str

    @property
    def user(self) -> bool:
        return is_user_error(self.exc)

    @property
    def message(self) -> str:
        return user_message(self.exc) if self.user else f"{type(self.exc).__name__}: {self.exc}"

    def __str__(self) -> str:
        return self.message

    @classmethod
    def of(cls, exc: BaseException) -> "Failure":
        return cls(exc, "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))


@dataclass
class InProcess:
    """Work for a child process: ``function(*args, **kwargs)``, a core generator (a module-level
    function and picklable arguments), run where it cannot hold this process's interpreter.  A
    factory returning one (instead of a generator) makes its :class:`Job` run the generator in a
    child: the GUI stays responsive while a long C call (CHOLMOD's factorization, which keeps the
    interpreter locked for tens of seconds at a million triangles) runs, and a cancel ends the
    child at once instead of after that call.  Each item and the result come back pickled, so the
    results are the ones the same generator gives on a thread."""

    function: Callable
    args: tuple = ()
    kwargs: dict | None = None


#: triangles (source + target) from which the solves the viewer can move to a child process do so
#: (below, a child's start -- importing numpy, SciPy and the core, about a second -- costs more
#: than the interpreter lock it frees)
PROCESS_ABOVE = 200_000


def in_process_above(triangles: int) -> bool:
    """Whether work on meshes of ``triangles`` (source + target) goes to a child process: above
    ``$DTVIEWER_PROCESS_ABOVE``, default :data:`PROCESS_ABOVE`."""
    import os

    env = os.environ.get("DTVIEWER_PROCESS_ABOVE")
    return triangles > (int(env) if env else PROCESS_ABOVE)


def sized_work(triangles: int, function: Callable, *args, **kwargs):
    """``function(*args, **kwargs)``'s generator, as :class:`InProcess` work when the meshes
    (``triangles``, source + target) are big enough for a child process (:func:`in_process_above`):
    what a :class:`LatestJob` factory returns."""
    if in_process_above(triangles):
        return InProcess(function, args, kwargs)
    return function(*args, **kwargs)


def _child_main(conn, spec: InProcess) -> None:
    """A child process: run ``spec``'s generator, send ``("item", x)`` per item, then ``("done",
    result)`` or ``("error", exception or None, traceback text, summary)``."""
    try:
        gen = spec.function(*spec.args, **(spec.kwargs or {}))
        while True:
            try:
                item = next(gen)
            except StopIteration as stop:
                conn.send(("done", stop.value))
                return
            conn.send(("item", item))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent
        conn.send(child_error_message(exc))
    finally:
        conn.close()


class ChildFailed(RuntimeError):
    """An exception of a child process that could not be sent back as itself."""


def _ended(proc) -> str:
    return (f"the worker process ended unexpectedly (exit code {proc.exitcode}); it may have run out of "
            "memory")


def _receive(parent, proc) -> tuple[str, object]:
    """The child's next message from ``parent`` (its end of the pipe): ``("item", item)`` or
    ``("done", result)``; its failure raised (its exception, or :class:`ChildFailed` when it could
    not be sent, with the child's traceback as a note), and :class:`ChildFailed` when the pipe
    closed without an answer (the child died)."""
    try:
        msg = parent.recv()
    except EOFError:
        raise ChildFailed(_ended(proc)) from None
    if msg[0] in ("item", "done"):
        return msg[0], msg[1]
    _, exc, tb, summary = msg
    if exc is None:
        exc = ChildFailed(summary)
    exc.add_note(f"in the worker process:\n{tb}")
    raise exc


def _run_in_child(spec: InProcess, cancel: threading.Event, emit_item) -> tuple[str, object]:
    """Run ``spec`` in a child process (spawned: the parent has threads and Qt); ``emit_item`` per
    item.  Returns ``("done", result)``, ``("cancelled", None)`` or raises the child's exception
    (with the child's traceback as its note)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_main, args=(child, spec), daemon=True, name="dtviewer-work")
    proc.start()
    child.close()
    try:
        while True:
            if cancel.is_set():
                proc.terminate()
                return "cancelled", None
            if not parent.poll(0.05):
                if not proc.is_alive() and not parent.poll():
                    raise ChildFailed(_ended(proc))
                continue
            kind, value = _receive(parent, proc)
            if kind == "item":
                emit_item(value)
            else:
                return "done", value
    finally:
        parent.close()
        proc.join(5)
        if proc.is_alive():
            proc.kill()
            proc.join(5)


def child_iter(spec: InProcess, beat: float = 0.05):
    """``spec``'s generator run in a child process (as :func:`_run_in_child`), as a generator of
    this thread: the child's items yielded as they come, and its last item yielded again every
    ``beat`` seconds while the child is inside a long step, so that a job running this between
    other steps (the export's pose check before its files) is cancelled at once, not at the
    child's next item; its result returned.  Closing it (a cancel) terminates the child."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_main, args=(child, spec), daemon=True, name="dtviewer-work")
    proc.start()
    child.close()
    last = None
    try:
        while True:
            if not parent.poll(beat):
                if not proc.is_alive() and not parent.poll():
                    raise ChildFailed(_ended(proc))
                if last is not None:
                    yield last
                continue
            kind, value = _receive(parent, proc)
            if kind == "item":
                last = value
                yield last
            else:
                return value
    finally:
        parent.close()
        if proc.is_alive():
            proc.terminate()
        proc.join(5)
        if proc.is_alive():
            proc.kill()
            proc.join(5)


class GeneratorWorker(QtCore.QObject):
    progress = Signal(object)
    finished = Signal(object)
    failed = Signal(object)    # Failure
    cancelled = Signal()
    done = Signal()            # after any of finished / failed / cancelled

    def __init__(self, factory: Callable[[], object]) -> None:
        super().__init__()
        self._factory = factory
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    @Slot()
    def run(self) -> None:
        gen = None
        try:
            if self._cancel.is_set():
                self.cancelled.emit()
                return
            gen = self._factory()
            if isinstance(gen, InProcess):
                kind, value = _run_in_child(gen, self._cancel, self.progress.emit)
                if kind == "cancelled":
                    self.cancelled.emit()
                else:
                    self.finished.emit(value)
                return
            while True:
                if self._cancel.is_set():
                    gen.close()
                    self.cancelled.emit()
                    return
                try:
                    item = next(gen)
                except StopIteration as stop:
                    self.finished.emit(stop.value)
                    return
                self.progress.emit(item)
        except Exception as exc:  # noqa: BLE001 - reported through ``failed``, never raised into Qt
            self.failed.emit(Failure.of(exc))
        finally:
            self.done.emit()


class Job(QtCore.QObject):
    """A generator running on its own thread. Re-emits the worker's signals.

    Every started job is kept in :attr:`running` until its thread has ended, so that a job
    superseded by a newer one is never destroyed while its thread runs, and
    :meth:`shutdown_all` can cancel and join them all when the window closes.
    """

    running: set["Job"] = set()

    progress = Signal(object)
    finished = Signal(object)
    failed = Signal(object)
    cancelled = Signal()
    done = Signal()

    def __init__(self, factory: Callable[[], object], parent=None, on_cancel: Callable[[], None] | None = None
                 ) -> None:
        super().__init__(parent)
        self.thread = QtCore.QThread()
        self.worker = GeneratorWorker(factory)
        self.worker.moveToThread(self.thread)
        self._on_cancel = on_cancel
        queued = QtCore.Qt.ConnectionType.QueuedConnection
        self.worker.progress.connect(self.progress, queued)
        self.worker.finished.connect(self.finished, queued)
        self.worker.failed.connect(self.failed, queued)
        self.worker.cancelled.connect(self.cancelled, queued)
        # direct: QThread.quit is thread-safe, and a GUI thread blocked in wait() could not run a
        # queued quit
        self.worker.done.connect(self.thread.quit, QtCore.Qt.ConnectionType.DirectConnection)
        self.thread.finished.connect(lambda: Job.running.discard(self))
        self.worker.done.connect(self.done, queued)
        self.thread.started.connect(self.worker.run)
        self._started = False

    def start(self) -> None:
        self._started = True
        Job.running.add(self)
        self.thread.start()

    def cancel(self) -> None:
        self.worker.cancel()
        if self._on_cancel is not None:
            self._on_cancel()

    def is_running(self) -> bool:
        return self._started and self.thread.isRunning()

    def wait(self, ms: int = 30000) -> bool:
        """Block until the thread ends (for shutdown and tests)."""
        return self.thread.wait(ms) if self._started else True

    @classmethod
    def shutdown_all(cls, ms: int = 30000) -> None:
        """Cancel every running job and wait for its thread (window closing, test teardown)."""
        for job in list(cls.running):
            job.cancel()
        for job in list(cls.running):
            job.thread.quit()
            job.thread.wait(ms)
            cls.running.discard(job)


class LatestJob(QtCore.QObject):
    """One kind of background work under the latest-job policy (see the module docstring).

    Signals carry only the newest job's items: ``progress(Progress)``, ``finished(result)``,
    ``failed(Failure)``, ``cancelled()``; ``busyChanged(bool)`` when a job starts or the newest ends.
    """

    progress = Signal(object)
    finished = Signal(object)
    failed = Signal(object)
    cancelled = Signal()
    busyChanged = Signal(bool)

    def __init__(self, name: str, parent=None, session=None) -> None:
        super().__init__(parent)
        self.name = name
        self.generation = 0
        self.job: Job | None = None
        self.started = 0                  # jobs started (tests, benchmarks)
        # the model the results land in (an AppState: ``session_id``, ``events.new_session``), or None
        self._session = session
        self._started_in = None           # the session_id the newest job was started in
        self._closed = False              # shut down: nothing starts any more
        if session is not None:
            session.events.new_session.connect(self._new_session)

    @property
    def busy(self) -> bool:
        """True from ``start()`` until the newest job's last signal has been delivered."""
        return self.job is not None

    def start(self, factory: Callable[[], object], on_cancel: Callable[[], None] | None = None) -> int:
        """Run ``factory()``'s generator; supersedes (cancels, silences) the running job. Returns the
        new generation.  After :meth:`shutdown` nothing starts (the window is closing: a thread
        started now would outlive the join)."""
        old = self.job
        self.generation += 1
        gen = self.generation
        if self._closed:
            return gen
        if old is not None:
            old.cancel()
        job = Job(factory, self, on_cancel)
        sid = self._started_in = self._session.session_id if self._session is not None else None
        job.progress.connect(lambda p, g=gen, s=sid: self._live(g, s) and self.progress.emit(p))
        job.finished.connect(lambda r, g=gen, s=sid: self._live(g, s) and self.finished.emit(r))
        job.failed.connect(lambda f, g=gen, s=sid: self._live(g, s) and self.failed.emit(f))
        job.cancelled.connect(lambda g=gen, s=sid: self._live(g, s) and self.cancelled.emit())
        job.done.connect(lambda g=gen, j=job: self._done(g, j))
        self.job = job
        self.started += 1
        job.start()
        if old is None:
            self.busyChanged.emit(True)
        return gen

    def _live(self, gen: int, sid) -> bool:
        """Whether a signal of the job of generation ``gen``, started in session ``sid``, is delivered:
        it is the newest job's, of the model's current session."""
        return gen == self.generation and (self._session is None or sid == self._session.session_id)

    def _new_session(self) -> None:
        """The model started another session: the job of the previous one is cancelled and silenced,
        its ``cancelled`` delivered now (nothing of it lands in the new session)."""
        if self.job is not None and self._started_in != self._session.session_id:
            self.drop()
            self.cancelled.emit()

    def cancel(self) -> None:
        """Stop the newest job between two steps (``cancelled`` follows)."""
        if self.job is not None:
            self.job.cancel()

    def drop(self) -> None:
        """Cancel the newest job and silence it (its inputs are gone)."""
        if self.job is not None:
            self.generation += 1
            self.job.cancel()
            self.job = None
            self.busyChanged.emit(False)

    def _done(self, gen: int, job: Job) -> None:
        job.wait(5000)
        if gen == self.generation and self.job is job:
            self.job = None
            self.busyChanged.emit(False)

    def wait(self, timeout_ms: int = 60000) -> bool:
        """Spin the event loop until no job of this kind runs (tests, scripts)."""
        from PySide6 import QtWidgets

        timer = QtCore.QElapsedTimer()
        timer.start()
        while self.job is not None and timer.elapsed() < timeout_ms:
            QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        return self.job is None

    def shutdown(self, ms: int = 30000) -> None:
        """Cancel and join the newest job (superseded ones are joined by :meth:`Job.shutdown_all`);
        no job starts after it."""
        self._closed = True
        job, self.job = self.job, None
        self.generation += 1
        if job is not None:
            job.cancel()
            job.thread.quit()
            job.wait(ms)
