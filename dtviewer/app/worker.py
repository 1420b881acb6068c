"""Run any core ``Progress`` generator on a worker thread.

:class:`Job` owns a ``QThread`` and a :class:`GeneratorWorker`; the worker
iterates the generator and emits ``progress(Progress)`` for every item,
``finished(result)`` with the generator's return value, ``failed(str)`` with
the message of a ValueError/OSError (or an internal error), or
``cancelled()``.  Cancellation is checked between items (the generator is
closed).  Signals cross threads as queued connections, so slots run on the
GUI thread: the worker never touches a widget or VTK.

Usage::

    job = Job(lambda: correspond_iter(source, target, markers))
    job.progress.connect(...); job.finished.connect(...)
    job.start()
    ...
    job.cancel()
"""

from __future__ import annotations

import threading
import traceback
from typing import Callable

from PySide6 import QtCore
from PySide6.QtCore import Signal, Slot


class GeneratorWorker(QtCore.QObject):
    progress = Signal(object)
    finished = Signal(object)
    failed = Signal(str)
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
        except (ValueError, OSError) as exc:
            self.failed.emit(str(exc) or type(exc).__name__)
        except Exception as exc:  # noqa: BLE001 - reported, never raised into Qt
            traceback.print_exc()
            self.failed.emit(f"internal error: {type(exc).__name__}: {exc}")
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
    failed = Signal(str)
    cancelled = Signal()
    done = Signal()

    def __init__(self, factory: Callable[[], object], parent=None) -> None:
        super().__init__(parent)
        self.thread = QtCore.QThread()
        self.worker = GeneratorWorker(factory)
        self.worker.moveToThread(self.thread)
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
