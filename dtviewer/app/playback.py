"""Qt-free playback model: the transfer session, its frame cache, pins and the solver loop.

:class:`TransferSession` owns one :class:`dtviewer.core.transfer.Transfer`
(built from the target reference, the correspondence's triangle map, the
source reference and the pinned target vertices) and a frame cache
``{pose index: (n_t, 3)}``.  Frames are solved on demand (:meth:`compute`)
or by the cancellable background pass :meth:`precompute_iter`; changing
frames never refactorizes (pins change the right-hand side only, through
the core's positional constraints).  Changing the *set* of pinned vertices
changes the factorization, so it means a new session.

:class:`SolverLoop` serves one session on a single worker thread with the
policy *latest request wins*: a request replaces any request not yet
started, and a result is delivered only if no newer request was made
meanwhile (request ids).  Between requests it advances the precompute pass
one frame at a time, so scrubbing always has priority over the cache fill.
The loop only calls back; the Qt layer (:mod:`dtviewer.app.timeline`) turns
the callbacks into queued signals and does all rendering on the GUI thread.

Pins
----
A :class:`Pin` holds target vertex ``vertex`` in one of two modes:

- ``"reference"``: at its position in the target reference, in every frame;
- ``"follow"``: it follows its matched source vertex ``s`` (the vertex of the
  correspondence's deformed source nearest to the pinned target vertex),
  scaled to the target: ``x_v = target_ref[v] + scale * (P[s] - source_ref[s])``
  with ``P`` the source pose and ``scale`` the ratio of the references'
  bounding-box diagonals (target / source).  Without a correspondence the
  nearest source reference vertex is used.
"""

from __future__ import annotations

import threading
import time
import traceback
import types
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from dtviewer.core.align import map_orientation, turn_points
from dtviewer.core.meshio import Mesh, VertexNormals, bbox_diagonal, surface_points
from dtviewer.core.progress import Progress, Work

from .state import PIN_MODES, Pin, PinList  # noqa: F401 - the pins live in the document model


def follow_sources(vertices: Sequence[int], target_reference: np.ndarray,
                   matched: np.ndarray) -> np.ndarray:
    """Source vertex followed by each pinned target vertex: the nearest row of ``matched``.

    ``vertices (c,)`` target vertex ids, ``target_reference (n_t, 3)``,
    ``matched (n_s, 3)`` source vertices in the target's frame (the
    correspondence's deformed source). Returns ``(c,)`` source vertex ids.
    """
    from scipy.spatial import cKDTree

    idx = np.asarray(list(vertices), np.int64)
    if idx.size == 0:
        return idx
    return cKDTree(np.asarray(matched, np.float64)).query(np.asarray(target_reference)[idx])[1].astype(np.int64)


def map_turn(source: Mesh, target: Mesh, pairs) -> np.ndarray | None:
    """The axis rotation a :class:`~dtviewer.core.transfer.Transfer` of ``source`` onto ``target``
    through the triangle map ``pairs`` (None: the identity map) carries the deformation through
    (its ``orientation.turn``), or None."""
    P = (np.repeat(np.arange(target.n_faces)[:, None], 2, axis=1) if pairs is None
         else np.asarray(pairs, np.int64))
    return map_orientation(source, target, P).turn if len(P) else None


class PinPositions:
    """``pose (n_s, 3) -> (c, 3)``: the positions of ``pins`` (target vertices) for a source pose
    (see the module docstring; None without pins). ``deformed (n_s, 3)``: the correspondence's
    deformed source, which "follow" pins match against (default the source reference). ``turn``:
    the axis rotation the transfer carries the deformation through (``Transfer.orientation.turn``:
    a target turned relative to the source, Z-up vs Y-up), by which a followed source vertex's
    movement is turned too; None: as it is."""

    def __init__(self, pins: Sequence[Pin], source: Mesh, target: Mesh, deformed: np.ndarray | None = None,
                 turn: np.ndarray | None = None) -> None:
        self.source, self.target = source, target
        self.turn = turn
        self.scale = bbox_diagonal(surface_points(target)) / max(bbox_diagonal(surface_points(source)), 1e-300)
        self.vertices = np.array([p.vertex for p in pins], np.int64)
        self.follow = np.array([p.mode == "follow" for p in pins], bool)
        self.follow_source = np.zeros(len(self.vertices), np.int64)
        if self.follow.any():
            matched = deformed if deformed is not None else turn_points(source.vertices, turn)
            self.follow_source[self.follow] = follow_sources(self.vertices[self.follow], target.vertices, matched)

    def followed_source_vertices(self) -> np.ndarray:
        return self.follow_source.copy()

    def __call__(self, pose: np.ndarray) -> np.ndarray | None:
        if not len(self.vertices):
            return None
        X = self.target.vertices[self.vertices].copy()
        if self.follow.any():
            s = self.follow_source[self.follow]
            X[self.follow] += self.scale * turn_points(np.asarray(pose)[s] - self.source.vertices[s], self.turn)
        return X


# ---------------------------------------------------------------------------
# the session


class TransferSession:
    """A factorized transfer of ``poses`` onto ``target`` with a frame cache.

    Parameters
    ----------
    source, target : Mesh, the references
    pairs : (k, 2) triangle map (the correspondence's ``pairs``), None for identity
    poses : (frames, n_s, 3) source poses
    pins : Pin objects (target vertices held, see the module docstring)
    deformed : (n_s, 3) the correspondence's deformed source (for "follow" pins)

    factorize : how the factorization is made (``Transfer.prepare``'s ``factorize``: None in this
        process, :func:`dtviewer.core.factor_process.factorize_in_child` in a child process)

    Building factorizes once (:attr:`factor`); every frame reuses it.  :meth:`prepare` builds it as
    long work (the transfer's progress items; a cancel between them, or at once while a child
    factorizes).
    """

    def __init__(self, source: Mesh, target: Mesh, pairs, poses: np.ndarray, **kwargs) -> None:
        """Keyword arguments as :meth:`_prepare`'s."""
        from dtviewer.core.progress import run

        run(self._prepare(source, target, pairs, poses, **kwargs))

    @classmethod
    def prepare(cls, source: Mesh, target: Mesh, pairs, poses: np.ndarray, **kwargs) -> Work["TransferSession"]:
        """The session as long work: yields the transfer's ``Progress("factorize", ...)`` items and
        returns the session.  Cancel with ``.close()``.  Same arguments as the constructor."""
        self = cls.__new__(cls)
        yield from self._prepare(source, target, pairs, poses, **kwargs)
        return self

    def _prepare(self, source: Mesh, target: Mesh, pairs, poses: np.ndarray, *,
                 pins: Sequence[Pin] = (), deformed: np.ndarray | None = None,
                 unmatched_weight: float | None = None, keep_cuts: bool = False, backend: str = "auto",
                 factorize=None) -> Work[None]:
        from dtviewer.core.transfer import UNMATCHED_WEIGHT, Transfer

        self.source, self.target = source, target
        self.poses = np.asarray(poses, np.float64)
        if self.poses.ndim != 3 or self.poses.shape[1:] != source.vertices.shape:
            raise ValueError(f"source poses have shape {self.poses.shape}; expected (frames, "
                             f"{source.n_vertices}, 3)")
        self.pins = tuple(pins)
        for p in self.pins:
            if not 0 <= p.vertex < target.n_vertices:
                raise ValueError(f"pinned target vertex {p.vertex} is out of range "
                                 f"(the target has {target.n_vertices} vertices); unpin it")
        self.pairs = None if pairs is None else np.asarray(pairs, np.int64)
        self.deformed = deformed
        self.backend = backend
        t0 = time.perf_counter()
        self.unmatched_weight = UNMATCHED_WEIGHT if unmatched_weight is None else float(unmatched_weight)
        self.transfer = yield from Transfer.prepare(target, self.pairs, source=source, backend=backend,
                                                    constraints=[p.vertex for p in self.pins] or None,
                                                    unmatched_weight=self.unmatched_weight,
                                                    keep_cuts=keep_cuts, factorize=factorize)
        # a source cut that opens in a pose while the target's are joined (the timeline says so)
        self.opening_cut = self.transfer.opening_cut(self.poses)
        self.build_seconds = time.perf_counter() - t0
        orientation = self.transfer.orientation
        self.pin_positions = PinPositions(self.pins, source, target, deformed,
                                          turn=orientation.turn if orientation is not None else None)
        self.cache: dict[int, np.ndarray] = {}
        # smooth shading's vertex normals of each solved frame, (target (n_t, 3), source pose
        # (n_s, 3)) float32, computed on the worker with the frame: playback only uploads them
        self.want_normals = True
        self.normals: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._target_normals = VertexNormals(target.faces, target.n_vertices)
        self._source_normals = VertexNormals(source.faces, source.n_vertices)
        self.solves = 0                      # frames actually solved (not served from the cache)
        self._lock = threading.Lock()

    # -- inputs -------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return len(self.poses)

    @property
    def factor(self):
        """The sparse factorization (the same object for every frame)."""
        return self.transfer._factor

    def followed_source_vertices(self) -> np.ndarray:
        """``(c,)`` source vertex followed by each pin (meaningful for "follow" pins)."""
        return self.pin_positions.followed_source_vertices()

    def constraint_positions(self, pose: np.ndarray) -> np.ndarray | None:
        """Positions ``(c, 3)`` of the pinned vertices for source ``pose (n_s, 3)``; None without pins."""
        return self.pin_positions(pose)

    # -- the proxy-level preview (big targets) ---------------------------------
    proxy_transfer = None        # a ProxyTransfer onto the view's interaction proxy, when built
    proxy_key = None             # the proxy (faces, vertex map arrays) it was built for

    def proxy_transfer_iter(self, faces: np.ndarray, vertex_map: np.ndarray) -> Work:
        """Build the transfer onto the interaction proxy ``faces (k, 3)`` over ``vertex_map (p,)``
        (:class:`dtviewer.core.proxy_transfer.ProxyTransfer`, long work on a worker) and return it;
        the caller attaches it with :meth:`set_proxy_transfer`.  It is built from this session's
        transfer (its pairs, pins, settings), so a session of other inputs builds its own."""
        from dtviewer.core.proxy_transfer import ProxyTransfer

        return (yield from ProxyTransfer.prepare(self.transfer, faces, vertex_map))

    def set_proxy_transfer(self, key, proxy_transfer) -> None:
        self.proxy_key, self.proxy_transfer = key, proxy_transfer

    def has_proxy_transfer(self, key) -> bool:
        return self.proxy_transfer is not None and self.proxy_key is key

    def proxy_frame(self, index: int) -> np.ndarray:
        """The proxy-level approximation ``(p, 3)`` of frame ``index`` at the proxy's vertices (a few
        milliseconds; never cached, exported or picked from: it is drawn while the full frame is
        solved)."""
        index = self._check(index)
        P = self.poses[index]
        return self.proxy_transfer.pose(P, self.constraint_positions(P))

    # -- frames -------------------------------------------------------------
    def _check(self, index: int) -> int:
        index = int(index)
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame {index} out of range (0..{self.n_frames - 1})")
        return index

    def cached(self, index: int) -> np.ndarray | None:
        return self.cache.get(int(index))

    def frame_normals(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(target, source pose) vertex normals of frame ``index`` when computed, else None."""
        return self.normals.get(int(index))

    def _add_normals(self, index: int, X: np.ndarray) -> None:
        if self.want_normals and index not in self.normals:
            pair = (self._target_normals(X).astype(np.float32), self._source_normals(self.poses[index]).astype(np.float32))
            for a in pair:
                a.setflags(write=False)
            self.normals[index] = pair

    def compute(self, index: int) -> np.ndarray:
        """Transferred frame ``index`` ``(n_t, 3)`` (solved once, then cached)."""
        index = self._check(index)
        X = self.cache.get(index)
        if X is not None:
            return X
        with self._lock:           # one solve at a time on the shared factorization
            X = self.cache.get(index)
            if X is None:
                P = self.poses[index]
                X = self.transfer.pose(P, self.constraint_positions(P))
                X.setflags(write=False)
                self._add_normals(index, X)        # before the frame shows up in the cache
                self.cache[index] = X
                self.solves += 1
        return X

    def precompute_iter(self, order: Iterable[int] | None = None) -> Work[int]:
        """Solve every frame not cached yet; yields ``Progress("cache", done, total, data={"index"})``
        per frame (done counts cached frames) and returns how many it solved. Cancel: ``close()``."""
        order = list(range(self.n_frames)) if order is None else [self._check(i) for i in order]
        total = self.n_frames
        solved = 0
        for i in order:
            if i in self.cache:
                continue
            self.compute(i)
            solved += 1
            yield Progress("cache", len(self.cache), total, f"cached {len(self.cache)}/{total}", {"index": i})
        return solved


# ---------------------------------------------------------------------------
# the solver loop (one worker thread, latest request wins)


class SolverLoop:
    """Serve a :class:`TransferSession`: frames on request (newest only), the cache when idle.

    The loop is the generator :meth:`serve`: ``build()`` runs first (the factorization; a
    ``build`` that returns a generator -- :meth:`TransferSession.prepare` -- is run item by item,
    each relayed as ``("build", Progress)``, so a cancel acts between them), then it
    solves requested frames (a request replaces any not yet started; a result is delivered only if
    no newer request was made meanwhile) and, when idle, advances the precompute pass one frame at
    a time, so scrubbing always has priority over the cache fill.  It yields

    - ``("build", Progress)`` while a generator ``build`` runs,
    - ``("ready", session)`` after the build,
    - ``("preview", request_id, index, proxy_vertices)`` first, for a request made with
      ``preview=True`` of a session with a ``preview_frame(index)`` (rig mode on a big target: the
      frame at the interaction proxy's vertices, or None for nothing to preview); a request made
      with ``preview_only=True`` stops there, and a request superseded meanwhile is not solved
      further,
    - ``("frame", request_id, index, vertices)`` for a request that is still the newest,
    - ``("cache", Progress)`` per precomputed frame and ``("cached", solved)`` at the end,
    - ``("error", exception, request_id, index)`` for a requested frame that could not be solved,
      ``("error", exception)`` for a precomputed one (the loop goes on).

    The viewer runs :meth:`serve` as a :class:`dtviewer.app.worker.LatestJob` (the one worker
    policy: a new session supersedes the old one, ``close`` is its cancel hook, the window joins
    it at shutdown).  Without Qt, :meth:`start` runs it on a thread of its own and calls back
    ``on_ready(session)``, ``on_frame(request_id, index, vertices)``, ``on_progress(Progress)``,
    ``on_cached(solved)`` and ``on_error(message)`` from that thread.
    """

    def __init__(self, build: Callable[[], TransferSession], *, on_ready=None, on_frame=None,
                 on_progress=None, on_cached=None, on_error=None) -> None:
        self._build = build
        self.on_ready = on_ready or (lambda s: None)
        self.on_frame = on_frame or (lambda r, i, X: None)
        self.on_progress = on_progress or (lambda p: None)
        self.on_cached = on_cached or (lambda n: None)
        self.on_error = on_error or (lambda msg: None)
        self.session: TransferSession | None = None
        self._cond = threading.Condition()
        self._pending: tuple[int, int, bool, bool] | None = None   # (id, index, preview, preview only)
        self._latest = 0
        self._precompute = False
        self._gen = None
        self._closed = False
        self.dropped = 0                 # requests superseded before or while being solved
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Run :meth:`serve` on a thread of its own, dispatching to the callbacks."""
        self._thread = threading.Thread(target=self._run, name="dtviewer-playback", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for item in self.serve():
                kind = item[0]
                if kind == "ready":
                    self.on_ready(item[1])
                elif kind == "frame":
                    self.on_frame(*item[1:])
                elif kind == "cache":
                    self.on_progress(item[1])
                elif kind == "cached":
                    self.on_cached(item[1])
                elif kind == "error":
                    self.on_error(str(item[1]) or type(item[1]).__name__)
        except Exception as exc:  # noqa: BLE001 - reported, never raised on the worker
            if not isinstance(exc, (ValueError, OSError)):
                traceback.print_exc()
            self.on_error(str(exc) or type(exc).__name__)

    @property
    def latest(self) -> int:
        return self._latest

    def request(self, index: int, preview: bool = False, preview_only: bool = False) -> int:
        """Ask for frame ``index``; returns the request id (newer ids supersede older ones).
        ``preview``: the session's preview of it first (see the class docstring); ``preview_only``:
        that alone."""
        with self._cond:
            if self._pending is not None:
                self.dropped += 1
            self._latest += 1
            self._pending = (self._latest, int(index), bool(preview or preview_only), bool(preview_only))
            self._cond.notify()
            return self._latest

    def supersede(self) -> int:
        """Invalidate every outstanding request (e.g. a cached frame was shown instead)."""
        with self._cond:
            if self._pending is not None:
                self.dropped += 1
            self._latest += 1
            self._pending = None
            return self._latest

    def is_latest(self, request_id: int) -> bool:
        return request_id == self._latest

    def precompute(self, on: bool = True) -> None:
        """Start (or stop) the background pass over every uncached frame."""
        with self._cond:
            self._precompute = bool(on)
            self._cond.notify()

    def close(self, wait: float = 10.0) -> None:
        """End the loop after its current step (the cancel hook); waits for a :meth:`start` thread."""
        with self._cond:
            self._closed = True
            self._pending = None
            self._cond.notify()
        t = self._thread
        if t is not None and t.is_alive() and threading.current_thread() is not t:
            t.join(wait)

    def serve(self):
        """The loop, as a generator (see the class docstring)."""
        session = self._build()
        if isinstance(session, types.GeneratorType):
            work = session
            try:
                while True:
                    with self._cond:
                        if self._closed:
                            return
                    try:
                        item = next(work)
                    except StopIteration as stop:
                        session = stop.value
                        break
                    yield ("build", item)
            finally:
                work.close()         # closed here (a cancel): a child factorizing ends now
        with self._cond:
            if self._closed:
                return
            self.session = session
        yield ("ready", session)
        try:
            while True:
                with self._cond:
                    while not self._closed and self._pending is None and not (self._precompute and
                                                                              self._gen is not False):
                        self._cond.wait()
                    if self._closed:
                        break
                    job, self._pending = self._pending, None
                    if job is None and self._gen is None:
                        self._gen = session.precompute_iter()
                    gen = self._gen
                try:
                    if job is not None:
                        rid, index, preview, preview_only = job
                        try:
                            P = session.preview_frame(index) if preview and hasattr(session, "preview_frame") \
                                else None
                            if P is not None:
                                if rid == self._latest:
                                    yield ("preview", rid, index, P)
                                if preview_only or rid != self._latest:
                                    continue          # only the preview was asked for, or a newer request came
                            X = session.compute(index)
                        except (ValueError, OSError, IndexError) as exc:
                            yield ("error", exc, rid, index)     # the request that failed
                            continue
                        if rid == self._latest:
                            yield ("frame", rid, index, X)
                        else:
                            self.dropped += 1
                        continue
                    try:
                        item = next(gen)
                    except StopIteration as stop:
                        with self._cond:
                            self._gen = False          # done: nothing left to precompute
                        yield ("cached", stop.value)
                    else:
                        yield ("cache", item)
                except (ValueError, OSError, IndexError) as exc:
                    yield ("error", exc)
        finally:
            if self._gen:
                self._gen.close()
