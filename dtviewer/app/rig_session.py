"""Qt-free rig mode of the timeline: the target's blendshape rig driven per frame (Face2Face).

:class:`RigSettings` are the subspace solve's options (objective, bounded, Tikhonov), saved with
the project; a change makes the rig results out of date.

:class:`RigSession` serves the frames of a pose sequence in rig mode.  It wraps the timeline's
:class:`~dtviewer.app.playback.TransferSession` (the free transfer: factorized once, frame cache,
pins) and a :class:`~dtviewer.core.subspace.SubspaceTransfer` onto the rig (precomputed once), and
keeps per frame

- the solved weights ``(K,)`` and the rig's result ``v(d) = neutral + sum_k d_k B_k`` (the frame
  drawn in rig mode),
- the free transfer's frame (the ghost in "both" mode, and the reference of the fit error),
- the rig fit error (mean and max %, :func:`dtviewer.core.subspace.rig_fit_error`).

:attr:`RigSession.opening_cut` is rig mode's counterpart of the free transfer's opening-cut
warning: a source cut (closed lips) that opens in a pose while the rig cannot open the target's
(no blendshape opens it: a rig built with the cuts joined, the default, opens none), or, when the
rig opens them, while the free transfer (ghost, fit error) joins them.

It has the interface the timeline's :class:`~dtviewer.app.playback.SolverLoop` serves
(``compute``, ``cached``, ``precompute_iter``, ``frame_normals``, ``cache``, ``n_frames``,
``build_seconds``): a requested frame solves only what the display needs (the rig alone in rig
mode: one ``K``-row product and a ``K x K`` back-substitution; the free frame too when
:attr:`RigSession.need_free`), and the background pass completes every frame's weights, free
frame and fit error.

On a big target (one with an interaction proxy) :meth:`RigSession.preview_frame` gives a frame's
first picture: its weights solved exactly (and kept, so the full frame reuses them) applied to the
proxy's rows of the rig only -- the rig's result at the proxy's vertices, without evaluating the
whole rig or its normals.  The solver loop draws it on the proxy before the full frame; it is never
cached, exported or picked from.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from dtviewer.core.errors import DtviewerError
from dtviewer.core.meshio import VertexNormals
from dtviewer.core.progress import Progress, Work, run
from dtviewer.core.subspace import OBJECTIVES, RIG_JOINED, SubspaceTransfer, TargetBasis, rig_fit_error
from dtviewer.core.transfer import UNMATCHED_WEIGHT
from dtviewer.core.weld import OpeningCut

DISPLAY_MODES = ("rig", "free", "both")


@dataclass(frozen=True)
class RigSettings:
    """The subspace solve's options (as ``dtviewer transfer --objective/--bounded/--tikhonov``)."""

    objective: str = "edge"
    bounded: bool = False
    tikhonov: float = 0.0

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise DtviewerError(f"rig objective {self.objective!r}: choose one of {', '.join(OBJECTIVES)}")
        t = float(self.tikhonov)
        if not (t >= 0 and np.isfinite(t)):
            raise DtviewerError(f"rig Tikhonov {self.tikhonov!r}: must be a finite number >= 0")
        object.__setattr__(self, "tikhonov", t)
        object.__setattr__(self, "bounded", bool(self.bounded))

    @property
    def bounds(self) -> tuple[float, float] | None:
        return (0.0, 1.0) if self.bounded else None

    def to_dict(self) -> dict:
        return {"objective": self.objective, "bounded": self.bounded, "tikhonov": self.tikhonov}

    @classmethod
    def from_dict(cls, data, where: str = "project") -> "RigSettings":
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise DtviewerError(f"{where}: the rig settings must be an object with objective, bounded and "
                                f"tikhonov, got {data!r}")
        try:
            return cls(str(data.get("objective", "edge")), bool(data.get("bounded", False)),
                       float(data.get("tikhonov", 0.0)))
        except (TypeError, ValueError) as exc:
            raise DtviewerError(f"{where}: rig settings {data!r}: {exc}") from None


#: the fix the rig-mode warning names when the rig cannot open the target's cut
RIG_FIX = "build the rig with 'Keep cuts open' ticked, or load one whose blendshapes open them,"
#: what it says when the rig opens them but the free transfer (the ghost, the fit error) joins them
FREE_JOINED = "the free transfer (the ghost and the rig fit error) joins the target's cuts"


@dataclass(frozen=True)
class RigOpeningCut:
    """A source cut that opens (:class:`~dtviewer.core.weld.OpeningCut`) and what rig mode says
    of it: ``joined`` (what keeps the target's cuts shut) and ``fix``."""

    cut: OpeningCut
    joined: str
    fix: str

    @property
    def pose(self) -> int:
        return self.cut.pose

    @property
    def vertices(self) -> np.ndarray:
        return self.cut.vertices

    def message(self, pose_name: str | None = None, fix: str | None = None) -> str:
        """The warning; its fix is rig mode's own (a ``fix`` given for the free transfer, such as
        the timeline's, does not apply to the rig)."""
        return self.cut.message(pose_name, self.fix, joined=self.joined)


#: the command line's fixes in the rig's warnings, and the Rig dock's options that are the same fixes
_CLI_FIXES = (("pass --bounded or --tikhonov 1e-6", "tick 'bounded [0, 1]' or set Tikhonov to 1e-6"),
              ("pass --bounded (weights in [0, 1]) or --tikhonov 1e-6",
               "tick 'bounded [0, 1]' (weights in [0, 1]) or set Tikhonov to 1e-6"))


def viewer_fixes(text: str) -> str:
    """A rig warning of the core (:class:`~dtviewer.core.subspace.RigWarning`) with the command
    line's fixes (--bounded, --tikhonov) said as the Rig dock's options."""
    for cli, dock in _CLI_FIXES:
        text = text.replace(cli, dock)
    return text


class RigSession:
    """Rig-mode frames of ``free``'s pose sequence (see the module docstring).

    Parameters
    ----------
    free : the timeline's :class:`~dtviewer.app.playback.TransferSession` (source, target, map,
        poses, pins)
    rig : the target's rig (its neutral is the target reference)
    settings : objective, bounded, Tikhonov
    """

    def __init__(self, free, rig: TargetBasis, settings: RigSettings = RigSettings(), *,
                 _solver: SubspaceTransfer | None = None, _started: float | None = None) -> None:
        t0 = time.perf_counter() if _started is None else _started
        self.free = free
        self.rig = rig
        self.settings = settings
        self.solver = _solver if _solver is not None else run(self._solver_work(free, rig, settings))
        self.build_seconds = getattr(free, "build_seconds", 0.0) + time.perf_counter() - t0
        n, K = free.n_frames, rig.K
        self.weights = np.full((n, K), np.nan)
        self.fit = np.full((n, 2), np.nan)
        self.cache: dict[int, np.ndarray] = {}         # rig vertices v(d) per frame
        self.normals: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.want_normals = getattr(free, "want_normals", True)
        self._target_normals = VertexNormals(free.target.faces, free.target.n_vertices)
        self._source_normals = getattr(free, "_source_normals", None) or \
            VertexNormals(free.source.faces, free.source.n_vertices)
        self.display = "rig"            # what compute() returns: "rig", "free" or "both" (the rig's)
        # (proxy vertex map, the rig's neutral and basis at those vertices): the preview's rows
        self._preview_rows = None
        self.solves = 0
        self._lock = threading.Lock()
        self.opening_cut = self._opening_cut()

    @classmethod
    def prepare(cls, free, rig: TargetBasis, settings: RigSettings = RigSettings()) -> Work["RigSession"]:
        """:class:`RigSession` as long work: the rig's precompute
        (:meth:`~dtviewer.core.subspace.SubspaceTransfer.prepare`) yields its ``Progress("precompute",
        ...)`` items and is cancelled between them (``.close()``); returns the session."""
        t0 = time.perf_counter()
        solver = yield from cls._solver_work(free, rig, settings)
        return cls(free, rig, settings, _solver=solver, _started=t0)

    @staticmethod
    def _solver_work(free, rig: TargetBasis, settings: RigSettings) -> Work[SubspaceTransfer]:
        return SubspaceTransfer.prepare(free.target, rig, free.pairs, source=free.source,
                                        objective=settings.objective, bounds=settings.bounds,
                                        tikhonov=settings.tikhonov,
                                        unmatched_weight=getattr(free, "unmatched_weight", UNMATCHED_WEIGHT),
                                        n_frames=getattr(free, "n_frames", 0))

    def _opening_cut(self) -> RigOpeningCut | None:
        """A source cut that opens in the poses while the rig cannot open the target's
        (:meth:`~dtviewer.core.subspace.SubspaceTransfer.opening_cut`: the rig's frames keep it
        shut), else while the free transfer joins them (the ghost and the fit error), else None."""
        poses = self.free.poses
        cut = self.solver.opening_cut(poses) if len(poses) else None
        if cut is not None:
            return RigOpeningCut(cut, RIG_JOINED, RIG_FIX)
        cut = getattr(self.free, "opening_cut", None)
        return None if cut is None else RigOpeningCut(cut, FREE_JOINED, "tick 'Keep cuts open'")

    # -- the TransferSession interface ----------------------------------------
    @property
    def n_frames(self) -> int:
        return self.free.n_frames

    @property
    def source(self):
        return self.free.source

    @property
    def target(self):
        return self.free.target

    @property
    def poses(self) -> np.ndarray:
        return self.free.poses

    @property
    def pins(self):
        return self.free.pins

    @property
    def need_free(self) -> bool:
        """The display needs the free frame too ("free", or "both": the ghost)."""
        return self.display != "rig"

    @need_free.setter
    def need_free(self, on: bool) -> None:
        self.display = "both" if on else "rig"

    @property
    def names(self) -> list[str]:
        return list(self.rig.names)

    def cached(self, index: int) -> np.ndarray | None:
        """The frame to draw for ``index`` if solved: the rig's (with, when :attr:`need_free`, the
        free frame solved too), or in "free" display the free transfer's."""
        X = self.cache.get(int(index))
        if X is None or (self.need_free and self.free.cached(index) is None):
            return None
        return self.free.cached(index) if self.display == "free" else X

    def frame_normals(self, index: int):
        """(target, source pose) vertex normals of the frame drawn for ``index``, else None."""
        if self.display == "free":
            return self.free.frame_normals(index)
        return self.normals.get(int(index))

    def compute(self, index: int) -> np.ndarray:
        """The frame to draw for ``index`` ``(n_t, 3)``: the rig's, solved once (weights kept), then
        cached; with :attr:`need_free` the free frame is solved too (and then the fit error), and in
        "free" display it is the one returned."""
        index = self.free._check(index)
        X = self._rig_frame(index)
        if self.need_free:
            Y = self.compute_free(index)
            if self.display == "free":
                return Y
        return X

    # -- the proxy-level preview (big targets) ---------------------------------
    def set_preview_proxy(self, vertex_map) -> None:
        """Preview frames at these target vertices (the target view's interaction proxy's
        ``vertex_map (p,)``); None: no preview."""
        if vertex_map is None:
            self._preview_rows = None
            return
        vm = np.asarray(vertex_map, np.int64)
        if self._preview_rows is not None and np.array_equal(self._preview_rows[0], vm):
            return
        self._preview_rows = (vm, self.rig.neutral[vm], self.rig.basis[:, vm].reshape(self.rig.K, -1))

    def has_preview(self) -> bool:
        """Whether :meth:`preview_frame` draws something (a proxy, and the rig displayed)."""
        return self._preview_rows is not None and self.display != "free"

    def preview_frame(self, index: int) -> np.ndarray | None:
        """The rig's result ``(p, 3)`` of frame ``index`` at the proxy's vertices: its weights solved
        (kept for the full frame) and applied to the proxy's rows of the rig.  None when there is
        nothing to preview: no proxy, the free transfer displayed, or the frame already solved."""
        rows = self._preview_rows
        index = self.free._check(index)
        if rows is None or self.display == "free" or self.cached(index) is not None:
            return None
        with self._lock:
            d = self._weights(index)
        _, neutral, basis = rows
        return neutral + (d @ basis).reshape(neutral.shape)

    def _weights(self, index: int) -> np.ndarray:
        """Frame ``index``'s weights, solved once (the caller holds the lock)."""
        d = self.weights[index]
        if not np.isfinite(d).all():
            d = self.weights[index] = self.solver.weights(self.poses[index])
        return d

    def _rig_frame(self, index: int) -> np.ndarray:
        X = self.cache.get(index)
        if X is None:
            with self._lock:
                X = self.cache.get(index)
                if X is None:
                    d = self._weights(index)
                    X = self.rig.evaluate(d)
                    X.setflags(write=False)
                    if self.want_normals and index not in self.normals:
                        src = self.free.frame_normals(index)
                        pair = (self._target_normals(X).astype(np.float32),
                                src[1] if src is not None else
                                self._source_normals(self.poses[index]).astype(np.float32))
                        for a in pair:
                            a.setflags(write=False)
                        self.normals[index] = pair
                    self.cache[index] = X
                    self.solves += 1
        return X

    def compute_free(self, index: int) -> np.ndarray:
        """The free transfer's frame ``index`` (the ghost), and the fit error once both exist."""
        Y = self.free.compute(index)
        X = self.cache.get(int(index))
        if X is not None and not np.isfinite(self.fit[index, 0]):
            self.fit[index] = rig_fit_error(X, Y, self.target.vertices)
        return Y

    def frame(self, index: int) -> dict:
        """Everything about frame ``index`` (solving what is missing): weights, rig and free
        vertices, fit error."""
        X = self._rig_frame(self.free._check(index))
        Y = self.compute_free(index)
        return {"weights": self.weights[index].copy(), "vertices": X, "free": Y,
                "mean_pct": float(self.fit[index, 0]), "max_pct": float(self.fit[index, 1])}

    def warnings(self, frame_names=None) -> list[str]:
        """What the command line warns of this rig's solve, in the viewer's words (the Rig dock's
        options as the fixes): the K x K system badly conditioned
        (:attr:`~dtviewer.core.subspace.SubspaceTransfer.ill_conditioned`), and weights beyond
        +-:data:`~dtviewer.core.subspace.WEIGHT_LIMIT` among the frames solved so far
        (:meth:`~dtviewer.core.subspace.SubspaceTransfer.exploded`, the worst frame named by
        ``frame_names``)."""
        said = [getattr(self.solver, "ill_conditioned", None)]
        solved = np.flatnonzero(np.isfinite(self.weights).all(axis=1))
        if solved.size:
            names = [frame_names[i] for i in solved] if frame_names is not None else [str(i) for i in solved]
            said.append(self.solver.exploded(self.weights[solved], names))
        return [viewer_fixes(text) for text in said if text]

    def complete(self, index: int) -> bool:
        return bool(np.isfinite(self.fit[int(index), 0]))

    def precompute_iter(self, order=None) -> Work[int]:
        """Complete every frame (weights, rig frame, free frame, fit error); yields
        ``Progress("cache", done, total, data={"index", "weights", "mean_pct", "max_pct"})`` per frame
        (done counts complete frames) and returns how many frames it completed.  Cancel: ``close()``."""
        order = list(range(self.n_frames)) if order is None else [self.free._check(i) for i in order]
        total = self.n_frames
        done = 0
        for i in order:
            if self.complete(i):
                continue
            self._rig_frame(i)
            self.compute_free(i)
            done += 1
            n_complete = int(np.isfinite(self.fit[:, 0]).sum())
            yield Progress("cache", n_complete, total, f"cached {n_complete}/{total}",
                           {"index": i, "weights": self.weights[i].copy(), "mean_pct": float(self.fit[i, 0]),
                            "max_pct": float(self.fit[i, 1])})
        return done
