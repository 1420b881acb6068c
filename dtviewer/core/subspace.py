"""Expression transfer in a linear subspace (Face2Face; Sumner & Popovic 2004 restricted to a rig).

The target is a linear model ``v(d) = neutral + sum_k d_k B_k`` (a blendshape
rig: ``K`` deltas ``B (K, n, 3)``).  Instead of free vertices, each frame
solves for the ``K`` coefficients ``d`` of a small dense least-squares problem
``|| A d - b ||^2``.  Two objectives are offered:

``"edge"`` (Face2Face, Thies et al. 2016)
    ``sum_{(s,t) in M} || S_s V_t - Vhat_t(d) ||_F^2`` with ``S_s`` the source
    triangle's deformation gradient (3 x 3, the paper's fourth vertex),
    ``V_t = [v1 - v0, v2 - v0]`` the target triangle's two edges (3 x 2) in
    the neutral and ``Vhat_t(d)`` the same edges of ``v(d)``: 6 rows per pair.

``"full"`` (the deformation-transfer objective restricted to the subspace)
    ``sum_{(s,t) in M} || S_s - T_t(x) ||_F^2`` over ``x = v(d)`` and the free
    fourth vertices, exactly the objective of :class:`~dtviewer.core.transfer.Transfer`.
    The fourth vertices are eliminated as there (projector ``P`` orthogonal to
    ``A4``), leaving ``sum_j || P Av (N_j + B_j d) - P C_j ||^2`` over the three
    coordinates ``j``.  When the rig contains the full transfer's answer, this
    returns exactly that answer.

Precomputation (once per target, rig and triangle map).  Both objectives have
the normal equations ``G d = g`` with a constant Gram matrix ``G (K, K)``
(Cholesky-factored once; plus ``tikhonov * mean(diag G) * I`` if asked) and
a right-hand side linear in the source gradients,
``g_k = sum_s < S_s - I, H_ks >``.  Writing ``S_s = E_s inv(V_s)`` with
``E_s = [x1 - x0, x2 - x0, n_s]`` (two edges, linear in the source vertices,
and the scaled normal ``n_s`` of the fourth vertex) folds every 3 x 3 product
into two dense matrices::

    g = Wv @ (P - P_ref)[used vertices].ravel() + Wn @ (n(P) - n(P_ref))[used triangles].ravel()

so a frame costs the source triangles' scaled normals, two matrix-vector
products of ``K`` rows and one ``K x K`` back-substitution.  Bounds
(``0 <= d <= 1``, artists' weights) are solved by bounded-variable least
squares on the normal equations: :func:`box_qp`, an active-set method on the
``K x K`` problem ``min d^T G d / 2 - g^T d`` (tests check it against
:func:`scipy.optimize.lsq_linear` ``bvls`` on the dense system).

Unmatched target triangles (the map covers only part of the target, e.g. a
face mask driving a head rig): as in the full transfer, each adds
``w_u || T_t(v(d)) - I ||^2`` (edge form: ``w_u || Vhat_t(d) - V_t ||^2``),
``unmatched_weight``.  At ``d = 0`` that residual is zero, so the term only
adds ``w_u G_u`` to the Gram matrix: shapes that move parts the source does
not reach are held back, and a shape that moves only such parts gets weight
0 instead of making ``G`` singular.

Translation: both objectives ignore a translation of the target, so the
placement comes from the rig (the deltas carry it; :func:`build_target_rig`
gives each shape the full transfer's placement).  A rig that contains a pure
translation, or shapes that differ only by one, makes ``G`` singular: this is
reported (naming the shapes) unless ``tikhonov > 0``.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .align import map_orientation, turn_points
from .atomic import FLOAT32_MAX, atomic_save_npz
from .gradients import degenerate_faces, frames, inverse_frames
from .meshio import MESH_SUFFIXES, Mesh, MeshWarning, as_mesh, bbox_diagonal, load_poses, pose_folder_files
from .progress import Progress, Work, run
from .transfer import UNMATCHED_WEIGHT, Transfer, assemble, check_unmatched_weight, identity_mapping, unmatched_triangles
from .errors import DtviewerError, DtviewerWarning
from .memory import check_memory, estimate_subspace_bytes
from .weld import OPENING_TOLERANCE, OpeningCut, apart, coincident_copies, opening_cut

OBJECTIVES = ("edge", "full")

#: relative deviation (of the bounding-box diagonal) allowed between a rig's neutral and the target
NEUTRAL_RTOL = 1e-5


class SubspaceError(DtviewerError):
    """Bad rig or subspace-transfer input; the message names the file and the fix."""


class RigWarning(DtviewerWarning):
    """The rig's weights can be solved but should not be trusted as they are (a badly conditioned
    rig, weights far beyond the artists' range); the message names the rig and the fix."""


#: float64's machine epsilon
EPS = float(np.finfo(np.float64).eps)
#: the weights' relative rounding error, ``cond * EPS``, beyond which the rig is singular
SINGULAR_ACCURACY = 1e-4
#: condition number (of the K x K system scaled to a unit diagonal) beyond which a rig is singular:
#: refused unless ``tikhonov > 0``
SINGULAR_COND = SINGULAR_ACCURACY / EPS
#: condition number beyond which a rig is badly conditioned: warned (unbounded, no Tikhonov), as
#: the part of a frame the rig cannot express reaches the weights amplified by up to ``sqrt(cond)``
ILL_COND = 1e6
#: a solved weight beyond this magnitude (ten times the 0..1 range of artists' weights) is warned
WEIGHT_LIMIT = 10.0


def scaled_condition(G: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(cond, v, C)``: the condition number of the Gram matrix ``G (K, K)`` scaled to a unit
    diagonal (``C = D^-1/2 G D^-1/2``: each blendshape's size does not count, only how far the
    shapes are from dependent), the eigenvector of its smallest eigenvalue and ``C``.  A diagonal
    below ``EPS`` times the largest (a shape that moves no triangle shape, to float64 precision,
    such as a rigid translation) is taken at that floor, which makes it singular; ``inf`` when
    the smallest eigenvalue is not positive."""
    K = len(G)
    if K == 0:
        return 1.0, np.zeros(0), G
    d = np.diag(G).copy()
    top = float(d.max())
    if not top > 0:
        return float("inf"), np.ones(K) / np.sqrt(K), G
    s = 1.0 / np.sqrt(np.maximum(d, EPS * top))
    C = G * s[:, None] * s[None, :]
    w, U = np.linalg.eigh(C)
    cond = float(w[-1] / w[0]) if w[0] > 0 else float("inf")
    return cond, U[:, 0], C


def _ill_conditioned_message(where: str, cond: float, v: np.ndarray, C: np.ndarray, names: list[str]) -> str:
    top = sorted(i for i in np.argsort(-np.abs(v))[:4] if abs(v[i]) > 0.1 * np.abs(v).max())
    R = np.abs(C - np.diag(np.diag(C)))
    i, j = np.unravel_index(int(np.argmax(R)), R.shape)
    i, j = min(i, j), max(i, j)
    rho = float(C[i, j])
    corr = (f"1 - {1 - rho:.2g}" if rho > 0 else f"-1 + {1 + rho:.2g}") if abs(rho) > 0.999 else f"{rho:.4f}"
    return (f"{where}: the rig's {len(C)} x {len(C)} system is badly conditioned (condition number "
            f"{cond:.2g}, above {ILL_COND:.0e}): blendshapes {', '.join(repr(names[k]) for k in top)} are nearly "
            f"dependent as far as triangle shapes go (the closest pair: {names[i]!r} and "
            f"{names[j]!r}, correlation {corr}); a frame the rig cannot express gets huge, opposing weights "
            "on them: pass --bounded or --tikhonov 1e-6, or remove one of them")


# ---------------------------------------------------------------------------
# the rig


@dataclass
class TargetBasis:
    """A linear model ``v(d) = neutral + sum_k d_k basis[k]``.

    Attributes
    ----------
    neutral : (n, 3) float64
    basis : (K, n, 3) float64 deltas (blendshape minus neutral)
    names : list[str] of length K
    path : the file or folder it came from (None when built in memory)
    """

    neutral: np.ndarray
    basis: np.ndarray
    names: list[str] = field(default_factory=list)
    path: Path | None = None

    def __post_init__(self) -> None:
        self.neutral = np.ascontiguousarray(self.neutral, np.float64)
        self.basis = np.ascontiguousarray(self.basis, np.float64)
        if self.basis.ndim != 3 or self.basis.shape[1:] != self.neutral.shape:
            raise SubspaceError(f"{self._where}: basis must be (K, {len(self.neutral)}, 3) deltas, "
                                f"got {self.basis.shape}")
        if not self.names:
            self.names = [f"shape{k:02d}" for k in range(self.K)]
        self.names = [str(s) for s in self.names]
        if len(self.names) != self.K:
            raise SubspaceError(f"{self._where}: {len(self.names)} names for {self.K} blendshapes")

    @property
    def _where(self) -> str:
        return str(self.path) if self.path is not None else "rig"

    @property
    def K(self) -> int:
        return int(self.basis.shape[0])

    def evaluate(self, weights: np.ndarray) -> np.ndarray:
        """Vertices for ``weights (K,)`` -> ``(n, 3)``, or ``(frames, K)`` -> ``(frames, n, 3)``."""
        W = np.asarray(weights, np.float64)
        flat = self.basis.reshape(self.K, -1)
        out = self.neutral.ravel() + W @ flat
        return out.reshape(W.shape[:-1] + self.neutral.shape)

    def shapes(self) -> np.ndarray:
        """The blendshapes themselves ``neutral + basis`` (K, n, 3)."""
        return self.neutral[None] + self.basis

    def save(self, path: str | os.PathLike) -> None:
        """Write ``neutral``, ``basis`` and ``names`` to an ``.npz`` atomically (no pickle)."""
        atomic_save_npz(path, neutral=self.neutral, basis=self.basis, names=np.asarray(self.names, dtype=str))


def neutral_deviation(neutral: np.ndarray, mesh: Mesh) -> tuple[float, float]:
    """``(dev, tol)``: how far the rig's ``neutral (n, 3)`` is from ``mesh``'s vertices at most, and
    how far it may be (:data:`NEUTRAL_RTOL` of the mesh's bounding-box diagonal); same shapes."""
    dev = float(np.abs(neutral - mesh.vertices).max()) if neutral.size else 0.0
    return dev, NEUTRAL_RTOL * max(bbox_diagonal(mesh.vertices), 1e-300)


def _check_neutral(neutral: np.ndarray, mesh: Mesh, where: str, role: str = "target") -> None:
    dev, tol = neutral_deviation(neutral, mesh)
    if dev > tol:
        raise SubspaceError(
            f"{where}: the rig's neutral differs from the {role} reference "
            f"{mesh.path or mesh.name} by up to {dev:.3g} (allowed {tol:.3g}); the rig belongs to "
            f"another mesh, or pass the rig's neutral as the {role} reference.")


#: a blendshape of an ``.npz`` whose ``basis`` entry is closer to the neutral than this fraction of
#: its own size (``|basis_k - neutral| < ABSOLUTE_RTOL * |basis_k|``, Frobenius norms) holds the
#: shape's positions, not its delta (an exporter that wrote ``neutral + delta``); a delta that
#: close to the neutral would be a shape at about twice the neutral's coordinates
ABSOLUTE_RTOL = 0.5


def absolute_shapes(neutral: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(indices, ratios)``: the entries of ``basis (K, n, 3)`` that look like blendshape positions
    rather than deltas (``|basis_k - neutral| / |basis_k| < ABSOLUTE_RTOL``) and that ratio for each."""
    ratio = np.empty(len(basis))
    for k, b in enumerate(basis):                  # shape by shape: no (K, n, 3) temporary
        size = float(np.linalg.norm(b))
        ratio[k] = float(np.linalg.norm(b - neutral)) / size if size > 0 else np.inf
    hit = np.flatnonzero(ratio < ABSOLUTE_RTOL)
    return hit, ratio[hit]


def _check_deltas(neutral: np.ndarray, basis: np.ndarray, names: list[str], p: Path) -> None:
    hit, ratio = absolute_shapes(neutral, basis)
    if not len(hit):
        return
    label = [repr(names[k]) if names else f"{k}" for k in hit]
    shown = ", ".join(label[:4]) + (f" and {len(hit) - 4} more" if len(hit) > 4 else "")
    every = "every blendshape" if len(hit) == len(basis) else f"blendshape{'s' * (len(hit) != 1)} {shown}"
    raise SubspaceError(
        f"{p}: basis holds positions, not deltas: for {every} |basis - neutral| is at most "
        f"{100 * float(ratio.max()):.2g} % of |basis| (the neutral plus a small offset); save basis as "
        "each blendshape minus the neutral (basis = shapes - neutral).")


_RIG_NPZ_HELP = "a rig .npz holds neutral (n, 3), basis (K, n, 3) deltas and optionally names (K,) strings"


def _numeric(a: np.ndarray, key: str, where: Path) -> np.ndarray:
    """``a`` as float64 if it holds real numbers (int, uint or float), else a :class:`SubspaceError`."""
    if a.dtype.kind not in "iuf":
        raise SubspaceError(f"{where}: {key} holds {a.dtype} values, not real numbers; {_RIG_NPZ_HELP}.")
    return np.asarray(a, np.float64)


def _read_rig_npz(p: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``(neutral, basis, names)`` as stored in the rig file ``p`` (no checks against a mesh); the
    archive is checked before loading (:func:`dtviewer.core.reading.load_npz`)."""
    from .reading import load_npz

    data = load_npz(p, SubspaceError, "rig file", "save plain arrays with numpy.savez(path, neutral=..., "
                    "basis=..., names=...)")
    keys = list(data)
    missing = [k for k in ("neutral", "basis") if k not in keys]
    if missing:
        raise SubspaceError(f"{p}: holds arrays {keys} but not {missing}; {_RIG_NPZ_HELP}.")
    neutral = _numeric(data["neutral"], "neutral", p)
    basis = _numeric(data["basis"], "basis", p)
    names: list[str] = []
    if "names" in keys:
        raw = data["names"]
        if raw.ndim != 1 or raw.dtype.kind not in "US":
            raise SubspaceError(f"{p}: names is a {raw.ndim}-d array of {raw.dtype}; it must be a "
                                "1-d array of strings, one per blendshape (or leave it out).")
        names = [s.decode("utf-8", "replace") if isinstance(s, bytes) else str(s) for s in raw.tolist()]
    return neutral, basis, names


def load_target_basis(path_or_dir: str | os.PathLike, target: Mesh, role: str = "target") -> TargetBasis:
    """Load a rig for ``target``: an ``.npz`` or a folder of blendshape meshes.

    ``.npz``: ``neutral (n, 3)``, ``basis (K, n, 3)`` deltas and optional
    ``names (K,)`` strings (loaded without pickle).  Folder: every mesh file
    (natural order) is a blendshape with the target's vertices and faces; its
    delta is ``shape - neutral``.  A file whose stem is ``neutral`` is the
    neutral (else the target reference is).  The neutral must equal the
    target reference (to ``NEUTRAL_RTOL`` of its bounding-box diagonal).  The
    target's own file in the folder, and a mesh equal to the neutral (a delta of
    0 everywhere), are no blendshapes: left out with a warning (a folder of only
    those is refused); so is an ``.npz``'s all-zero delta (named with its index; the
    others keep their names, the default ``shapeKK`` ones their file index).
    ``role`` names the mesh in messages (``"source"`` for a source rig).

    Raises :class:`SubspaceError` (a :class:`~dtviewer.core.errors.DtviewerError`)
    naming the file and the fix; a blendshape mesh that cannot be read raises
    the mesh reader's :class:`~dtviewer.core.meshio.MeshError` naming that file.
    """
    target = as_mesh(target, role)
    p = Path(path_or_dir)
    n = target.n_vertices
    ref = f"the {role} reference {target.path or target.name}"
    if p.is_dir():
        try:   # as a folder of poses: hidden files (._smile.obj) skipped, one file per blendshape
            files, own = pose_folder_files(p, [target], "blendshape", MESH_SUFFIXES)
        except OSError as exc:
            raise SubspaceError(f"{p}: cannot list the folder ({exc.strerror or exc}); make it readable.") from None
        neutral_files = [q for q in files if q.stem.lower() == "neutral"]
        shape_files = [q for q in files if q.stem.lower() != "neutral"]
        if not shape_files and not own:
            raise SubspaceError(f"{p}: the folder holds no blendshape meshes ({', '.join(MESH_SUFFIXES)}); "
                                f"put one mesh per blendshape there, with the {role}'s topology.")
        if len(neutral_files) > 1:
            raise SubspaceError(f"{p}: {len(neutral_files)} neutral files ({', '.join(q.name for q in neutral_files)}); "
                                "keep one.")
        neutral = target.vertices
        if neutral_files:
            neutral = load_poses([neutral_files[0]], target, item="blendshape").vertices[0]
            _check_neutral(neutral, target, str(neutral_files[0]), role)
        # the reference's own file in the folder, and a shape equal to the neutral, move nothing:
        # no blendshapes (a zero one makes the solve singular); left out, with a warning
        shapes = load_poses(shape_files, target, item="blendshape") if shape_files else None   # names a file whose topology differs
        basis = shapes.vertices - neutral[None] if shapes is not None else np.zeros((0, n, 3))
        moves = basis.any(axis=(1, 2))       # a shape equal to the neutral moves nothing
        left = own + [q for q, m in zip(shape_files, moves) if not m]
        if left:
            label = neutral_files[0].name if neutral_files else \
                f"the {role} reference {target.path.name if target.path is not None else target.name}"
            names, are = ", ".join(q.name for q in left), "is" if len(left) == 1 else "are"
            if not moves.any():
                raise SubspaceError(f"{p}: holds no blendshapes: {names} {are} the neutral ({label}) itself; put "
                                    f"the {role}'s blendshapes there (one mesh per shape).")
            warnings.warn(f"{p}: {names} {are} the neutral ({label}) itself, not a blendshape (a shape that moves "
                          f"nothing); {'it was' if len(left) == 1 else 'they were'} left out of the rig",
                          MeshWarning, stacklevel=2)
            basis, shape_files = basis[moves], [q for q, m in zip(shape_files, moves) if m]
        rig = TargetBasis(neutral, basis, [q.stem for q in shape_files], p)
    elif p.suffix.lower() == ".npz":
        if not p.exists():
            raise SubspaceError(f"{p}: no such rig file; pass an .npz with neutral and basis, or a folder "
                                "of blendshape meshes.")
        neutral, basis, names = _read_rig_npz(p)
        if neutral.shape != (n, 3):
            raise SubspaceError(f"{p}: neutral has shape {neutral.shape} but {ref} has {n} vertices: "
                                f"expected ({n}, 3); the rig belongs to another mesh.")
        if basis.ndim != 3 or basis.shape[1:] != (n, 3) or basis.shape[0] == 0:
            raise SubspaceError(f"{p}: basis has shape {basis.shape}; expected (K, {n}, 3) deltas "
                                "(blendshape minus neutral), K >= 1.")
        if names and len(names) != len(basis):
            raise SubspaceError(f"{p}: names has {len(names)} entries for {len(basis)} blendshapes; give "
                                "one name per blendshape or leave names out.")
        if not np.isfinite(neutral).all():
            raise SubspaceError(f"{p}: neutral holds NaN or inf; save a finite neutral.")
        bad = ~np.isfinite(basis).all(axis=(1, 2))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            label = repr(names[k]) if names else f"{k}"
            raise SubspaceError(f"{p}: blendshape {label} holds NaN or inf; fix or remove that blendshape.")
        if max(np.abs(neutral).max(initial=0.0), np.abs(basis).max(initial=0.0)) > FLOAT32_MAX:
            raise SubspaceError(f"{p}: neutral or basis holds values beyond float32's range "
                                f"({FLOAT32_MAX:.3g}); scale the rig down.")
        _check_neutral(neutral, target, str(p), role)
        _check_deltas(neutral, basis, names, p)
        # an all-zero delta (a copy of the neutral) moves nothing: no blendshape (it would make the
        # solve singular); left out with the folder rig's warning, the others keeping their names
        names = names or [f"shape{k:02d}" for k in range(len(basis))]
        moves = basis.any(axis=(1, 2))
        if not moves.all():
            left = [f"{names[k]!r} (index {k})" for k in np.flatnonzero(~moves)]
            shown, are = ", ".join(left[:8]) + (f" and {len(left) - 8} more" if len(left) > 8 else ""), \
                "is" if len(left) == 1 else "are"
            if not moves.any():
                raise SubspaceError(f"{p}: holds no blendshapes: every delta in basis is zero, each shape the "
                                    f"neutral itself; save the {role}'s blendshapes' deltas (shape minus neutral).")
            warnings.warn(f"{p}: blendshape{'s' * (len(left) != 1)} {shown} {are} the neutral itself (a delta of "
                          f"zero everywhere), not a blendshape (a shape that moves nothing); "
                          f"{'it was' if len(left) == 1 else 'they were'} left out of the rig, the others keep "
                          "their names", MeshWarning, stacklevel=2)
            basis, names = basis[moves], [s for s, m in zip(names, moves) if m]
        rig = TargetBasis(neutral, basis, names, p)
    else:
        what = "no such file or folder" if not p.exists() else "neither an .npz nor a folder"
        raise SubspaceError(f"{p}: {what}; a rig is an .npz (neutral, basis, names) or a folder of "
                            "blendshape meshes.")
    empty = [k for k, s in enumerate(rig.names) if not s.strip()]
    if empty:
        raise SubspaceError(f"{p}: blendshape {empty[0]} has an empty name; give every blendshape a name "
                            "(or leave names out to get shape00, shape01, ...).")
    if len(set(rig.names)) != len(rig.names):
        dup = next(s for s in rig.names if rig.names.count(s) > 1)
        raise SubspaceError(f"{p}: blendshape name {dup!r} is used twice; names must be unique.")
    return rig


def rig_shape_count(path_or_dir: str | os.PathLike) -> int | None:
    """How many blendshapes the rig at ``path_or_dir`` holds, read without loading it (an ``.npz``'s
    ``basis`` header; a folder's mesh files other than ``neutral``), or None when that cannot be told
    (:func:`load_target_basis` then says what is wrong)."""
    import zipfile

    p = Path(path_or_dir)
    try:
        if p.is_dir():
            return sum(1 for q in p.iterdir() if q.is_file() and q.suffix.lower() in MESH_SUFFIXES
                       and q.stem.lower() != "neutral") or None
        with zipfile.ZipFile(p) as z, z.open("basis.npy") as fh:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape = read(fh)[0]
        return int(shape[0]) if len(shape) == 3 else None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def memory_subject(shapes: int, n_target: int, pairs: int) -> str:
    """What the memory check's message calls rig mode's work."""
    return f"rig mode ({shapes} blendshapes on the target's {n_target:,} vertices, {pairs:,} triangle pairs)"


def check_rig_memory(path_or_dir, target: Mesh, source: Mesh, pairs: int, objective: str = "edge",
                     n_frames: int = 0) -> None:
    """Refuse (:class:`~dtviewer.core.memory.MemoryBudgetError`) a rig whose rig mode cannot fit
    before the rig is loaded (its blendshapes counted by :func:`rig_shape_count`; the source's
    vertices and triangles taken as all used); nothing when the count cannot be told.
    :class:`SubspaceTransfer` checks again, exactly, before its big allocations."""
    K = rig_shape_count(path_or_dir)
    if K:
        check_memory(estimate_subspace_bytes(target.n_vertices, K, pairs, source.n_vertices, source.n_faces,
                                             objective, n_frames),
                     memory_subject(K, target.n_vertices, pairs))


def save_target_basis(path: str | os.PathLike, rig: TargetBasis) -> None:
    """Write ``rig`` as an ``.npz`` (see :func:`load_target_basis`)."""
    rig.save(path)


# ---------------------------------------------------------------------------
# building a rig by full deformation transfer (the paper's Figure 7)


def build_target_rig_iter(source, source_rig: TargetBasis, target, mapping=None, *,
                          transfer: Transfer | None = None, **transfer_kwargs) -> Work[TargetBasis]:
    """Transfer every source blendshape with the full deformation transfer.

    ``source`` is the source neutral (Mesh or (V, F)), ``source_rig`` its rig
    (``source_rig.neutral`` must be the source's vertices), ``mapping`` the
    triangle map (None: shared topology), ``transfer_kwargs`` go to
    :class:`~dtviewer.core.transfer.Transfer` (anchor, backend, unmatched_weight, keep_cuts: by
    default the target's coincident vertices are joined, so every blendshape keeps a slit such as
    closed lips shut, and the rig cannot open it; ``keep_cuts=True`` builds blendshapes that open it
    as the source's do); or pass an
    already factorized ``transfer`` (built for this source and target) to
    reuse it.  Yields ``Progress("rig", 0, K, "factorized")`` once the
    transfer is ready, then ``Progress("rig", k + 1, K, name, {"index": k})``
    after each blendshape, and returns the target rig (same names).  Closing
    the generator between blendshapes stops the work there.
    """
    source = as_mesh(source, "source")
    target = as_mesh(target, "target")
    if source_rig.neutral.shape != source.vertices.shape:
        raise SubspaceError(f"{source_rig._where}: the source rig has {len(source_rig.neutral)} vertices but the "
                            f"source mesh {source.path or source.name} has {source.n_vertices}; build the "
                            "rig from the source it belongs to.")
    K = source_rig.K
    yield Progress("rig", 0, K, "factorizing the transfer")
    if transfer is None:
        transfer = Transfer(target, mapping, source=source, **transfer_kwargs)
    elif (transfer.source is None or transfer.target.vertices.shape != target.vertices.shape
          or transfer.source.vertices.shape != source.vertices.shape):
        raise SubspaceError("build_target_rig: the given transfer was built for other meshes")
    yield Progress("rig", 0, K, "factorized")
    shapes = source_rig.shapes()
    basis = np.empty((K,) + target.vertices.shape)
    for k in range(K):
        basis[k] = transfer.pose(shapes[k]) - target.vertices
        if not np.isfinite(basis[k]).all():
            raise SubspaceError(f"{source_rig._where}: blendshape {source_rig.names[k]!r} transfers to "
                                "non-finite vertices; check that shape for collapsed or NaN vertices.")
        yield Progress("rig", k + 1, K, source_rig.names[k], {"index": k})
    return TargetBasis(target.vertices.copy(), basis, list(source_rig.names))


def build_target_rig(source, source_rig: TargetBasis, target, mapping=None, callback=None,
                     **transfer_kwargs) -> TargetBasis:
    """Plain-function form of :func:`build_target_rig_iter`."""
    return run(build_target_rig_iter(source, source_rig, target, mapping, **transfer_kwargs), callback)


# ---------------------------------------------------------------------------
# how well the rig reproduces the free transfer

FIT_ALIGN = ("translation", "none")


#: a rig's meshes that stay behind the source's motion as a whole by more than this share of the
#: meshes' bounding-box diagonals (:func:`moved_share`, the source's less the rig's) are warned of by
#: :func:`warn_root_motion`: a rig carries no translation.  Expressions, a bend or a twist leave part
#: of a mesh in place, which keeps the share near 0 (0 on the face demo's expressions, 0.16 % for its
#: rig's meshes).
ROOT_MOTION = 0.05


class RigPlacementWarning(DtviewerWarning):
    """Rig mode cannot carry what places the free transfer's frames: the source's motion as a whole,
    an anchor."""


def moved_share(mesh: Mesh, frames: np.ndarray) -> np.ndarray:
    """Per frame of ``frames (k, n, 3)``, how far ``mesh`` moves as a whole: the distance nine in ten
    of its surface's vertices move at least (the 10th percentile of their displacements from the
    reference), as a share of its bounding-box diagonal.  A translation moves every vertex; an
    expression, a bend or a twist leaves part of the mesh in place (vertices no face uses are left
    out, as every size is measured)."""
    used = np.unique(np.asarray(mesh.faces))
    S = np.asarray(mesh.vertices, np.float64)[used]
    moved = np.linalg.norm(np.asarray(frames, np.float64)[:, used] - S, axis=2)
    return np.percentile(moved, 10, axis=1) / max(bbox_diagonal(S), 1e-300)


def warn_root_motion(source: Mesh, poses: np.ndarray, target: Mesh, result: np.ndarray, names, label,
                     fix: str) -> str | None:
    """Warn (a :class:`RigPlacementWarning`) when the rig's meshes ``result (k, n_t, 3)`` stay behind
    the source poses' motion as a whole by more than :data:`ROOT_MOTION` (each measured by
    :func:`moved_share` on its own mesh): a blendshape rig's meshes, its neutral plus the weighted
    blendshapes, carry no translation, where the free transfer's anchor would move the target with
    the source.  ``label``: the source as the user named it; ``fix``: how to drive the motion
    otherwise.  Returns the warning's text (None: nothing to say)."""
    from .meshio import frame_label

    if not len(poses):
        return None
    src, rig = moved_share(source, poses), moved_share(target, result)
    worst = int((src - rig).argmax())
    if src[worst] - rig[worst] <= ROOT_MOTION:
        return None
    text = (f"{label}: the source poses move as a whole by up to {100 * src[worst]:.0f} % of its size "
            f"({frame_label(worst, names[worst])}; the rig's meshes {100 * rig[worst]:.0f} %): a blendshape rig "
            f"carries no translation, so the rig's meshes stay where its neutral is; {fix}")
    warnings.warn(text, RigPlacementWarning, stacklevel=2)
    return text


def rig_fit_error(rig_vertices: np.ndarray, free_vertices: np.ndarray, reference: np.ndarray, *,
                  align: str = "translation") -> tuple[np.ndarray, np.ndarray]:
    """Distance between the rig's result ``v(d)`` and the free transfer, per frame.

    Where the rig cannot express what the source does, the subspace solve
    has to settle for the nearest thing the rig offers; the free (full
    deformation transfer) result is what the target would do without a rig.
    This measures the gap, per vertex ``|v(d)_i - x_i|``, as a percentage of
    the target reference's bounding-box diagonal.

    Parameters
    ----------
    rig_vertices, free_vertices : (n, 3) or (frames, n, 3)
    reference : (n, 3) the target reference (its bounding-box diagonal is 100 %)
    align : ``"translation"`` (default): the best translation (the mean of
        the differences) is removed first.  Both subspace objectives ignore
        a translation of the target, and the free transfer places it by its
        anchor, so an offset between the two is a placement convention, not
        something the rig fails to express.  ``"none"``: the raw distance.

    Returns
    -------
    ``(mean_pct, max_pct)``: the mean and the largest per-vertex distance,
    each ``(frames,)`` (floats for one frame of ``(n, 3)``).
    """
    R = np.asarray(rig_vertices, np.float64)
    X = np.asarray(free_vertices, np.float64)
    ref = np.asarray(reference, np.float64)
    if align not in FIT_ALIGN:
        raise SubspaceError(f"align {align!r}: choose one of {', '.join(FIT_ALIGN)}")
    if R.shape != X.shape or R.shape[-2:] != ref.shape or ref.ndim != 2 or ref.shape[1] != 3 or R.ndim not in (2, 3):
        raise SubspaceError(f"rig fit error: rig vertices {R.shape}, free vertices {X.shape} and the "
                            f"reference {ref.shape} must be (frames, n, 3), (frames, n, 3) and (n, 3)")
    single = R.ndim == 2
    if single:
        R, X = R[None], X[None]
    diag = bbox_diagonal(ref) if len(ref) else 0.0
    if not diag > 0:
        raise SubspaceError("rig fit error: the target reference has no extent (zero bounding-box diagonal)")
    unit = 100.0 / diag
    mean = np.empty(len(R))
    worst = np.empty(len(R))
    for i in range(len(R)):   # frame by frame: no (frames, n, 3) temporary
        D = R[i] - X[i]
        if align == "translation" and len(D):
            D -= D.mean(axis=0)
        dist = np.sqrt(np.einsum("ij,ij->i", D, D))
        mean[i] = dist.mean() * unit if len(dist) else 0.0
        worst[i] = dist.max() * unit if len(dist) else 0.0
    if single:
        return float(mean[0]), float(worst[0])
    return mean, worst


# ---------------------------------------------------------------------------
# cuts: a slit (closed lips) opens in the rig's result only if a blendshape opens it

#: what the rig-path warning says keeps the target's cuts shut (see :func:`rig_opening_cut`)
RIG_JOINED = "the target's rig has no blendshape that opens the target's cut there, so it stays shut"


def _rig_opened_groups(rig: TargetBasis, tolerance: float = OPENING_TOLERANCE, chunk: int = 16):
    """``(weld of the neutral, has copies (nw,), opened (nw,))``: the welded positions that are
    coincident vertices, and those some blendshape moves apart; None without coincident vertices."""
    cuts = coincident_copies(rig.neutral, tolerance)
    if cuts is None:
        return None
    w, copies, lead, limit = cuts
    has_copies = np.zeros(w.n_welded, bool)
    has_copies[w.inverse[copies]] = True
    opened = np.zeros(w.n_welded, bool)
    for a in range(0, rig.K, chunk):            # the copies share a position: their deltas' difference
        B = rig.basis[a:a + chunk]
        over = apart(B[:, copies], B[:, lead], limit, at=rig.neutral[copies][None]).any(axis=0)
        opened[w.inverse[copies[over]]] = True
    return w, has_copies, opened


def rig_opens_cuts(rig: TargetBasis, tolerance: float = OPENING_TOLERANCE) -> bool | None:
    """Whether some blendshape of ``rig`` moves vertices that share one position in its neutral
    apart (by more than ``tolerance`` times the neutral's bounding-box diagonal, as
    :func:`~dtviewer.core.weld.opening_cut` measures): ``None`` when the neutral has no coincident
    vertices.  The rig's result ``v(d)`` moves them as its blendshapes do, so a rig for which this
    is False keeps every cut of the target shut, whatever the weights (a rig built by the welded
    full transfer is such a rig: each copy gets its position's result)."""
    groups = _rig_opened_groups(rig, tolerance)
    return None if groups is None else bool(groups[2].any())


def _opening_cuts(vertices: np.ndarray, poses: np.ndarray, tolerance: float = OPENING_TOLERANCE,
                  chunk: int = 64):
    """Every cut of a reference that opens in ``poses`` (each position whose copies move apart, as
    :func:`~dtviewer.core.weld.opening_cut` finds the first), in the order that finds them: by the
    first pose it opens in, then by its first copy that opens there."""
    V = np.asarray(vertices, np.float64)
    cuts = coincident_copies(V, tolerance)
    if cuts is None:
        return
    w, copies, lead, limit = cuts
    P = np.asarray(poses)
    P = P[None] if P.ndim == 2 else P
    first = np.full(len(copies), len(P))             # the first pose each copy is apart in
    for start in range(0, len(P), chunk):
        block = np.asarray(P[start:start + chunk], np.float64)
        over = apart(block[:, copies], block[:, lead], limit)
        hit = over.any(axis=0) & (first == len(P))
        first[hit] = start + over[:, hit].argmax(axis=0)
    group_of = w.inverse[copies]
    pose = np.full(w.n_welded, len(P))
    np.minimum.at(pose, group_of, first)                  # the first pose each position opens in
    at = (first < len(P)) & (first == pose[group_of])     # its copies apart in that pose
    groups, k = np.unique(group_of[at], return_index=True)            # and the first of them (file order)
    for i in np.lexsort((copies[at][k], first[at][k])):
        f, members = int(first[at][k[i]]), np.flatnonzero(w.inverse == groups[i])
        here = np.asarray(P[f], np.float64)
        far = float(np.linalg.norm(here[members] - here[members[0]], axis=1).max())
        yield OpeningCut(f, members, far)


def rig_opening_cut(source_vertices: np.ndarray, source_poses: np.ndarray, rig: TargetBasis,
                    pairs: np.ndarray | None = None, source_faces: np.ndarray | None = None,
                    target_faces: np.ndarray | None = None) -> OpeningCut | None:
    """A cut of the source reference ``source_vertices`` that opens in ``source_poses`` (see
    :func:`~dtviewer.core.weld.opening_cut`) while the target's rig cannot open the target's, else
    ``None``: the subspace transfer's counterpart of
    :meth:`~dtviewer.core.transfer.Transfer.opening_cut`.  Its warning:
    ``cut.message(pose_name, fix, joined=RIG_JOINED)``.

    With the triangle map ``pairs`` (source triangle, target triangle) and both meshes' faces, the
    first source cut that opens whose triangles are mapped onto target triangles touching coincident
    target vertices of which the rig opens none (a rig that opens the eyelids but not the lips, and
    a source that opens its lips; or a rig that opens no cut, whose target has a cut where the
    source's lips map): a source cut mapped where the target has no cut (its mouth one surface, a
    UV seam elsewhere) is not one.  Without the map, the first source cut that opens when no
    blendshape opens any cut of the target (:func:`rig_opens_cuts` is False), else ``None``.
    ``None`` when the target has no coincident vertices."""
    groups = _rig_opened_groups(rig)
    if groups is None:
        return None
    w, has_copies, opened = groups
    if pairs is None or source_faces is None or target_faces is None:
        return opening_cut(source_vertices, source_poses) if not opened.any() else None
    SF = np.asarray(source_faces, np.int64)
    incidence = sp.csr_matrix((np.ones(SF.size, bool), (SF.ravel(), np.repeat(np.arange(len(SF)), 3))),
                              shape=(len(source_vertices), len(SF)))
    M = np.asarray(pairs, np.int64)
    M = M[np.argsort(M[:, 0], kind="stable")]
    TF = np.asarray(target_faces, np.int64)
    for cut in _opening_cuts(source_vertices, source_poses):
        faces = np.unique(incidence[cut.vertices].indices)                  # source triangles at the cut
        lo, hi = np.searchsorted(M[:, 0], faces), np.searchsorted(M[:, 0], faces, side="right")
        mapped = M[np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)] or [np.zeros(0, np.int64)]), 1]
        near = w.inverse[np.unique(TF[mapped])]
        near = near[has_copies[near]]                                       # coincident target vertices there
        if len(near) and not opened[near].any():
            return cut
    return None


# ---------------------------------------------------------------------------
# the solver


def _scaled_normals(V: np.ndarray, F: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The fourth-vertex offsets ``(v2-v1)x(v3-v1)/sqrt(|.|)`` (m, 3) (into ``out``); zero for degenerate faces."""
    a = V[F[:, 0]]
    e1 = V[F[:, 1]] - a
    e2 = V[F[:, 2]] - a
    n = np.empty_like(e1) if out is None else out
    n[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    n[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    n[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    length = np.sqrt(np.sqrt(np.einsum("ij,ij->i", n, n)))
    ok = length > 0
    if ok.all():
        n /= length[:, None]
    else:
        n[ok] /= length[ok, None]
        n[~ok] = 0.0
    return n


def box_qp(G: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray | None = None,
           max_iter: int | None = None) -> np.ndarray:
    """``argmin 1/2 x^T G x - g^T x`` subject to ``lo <= x <= hi``, for SPD ``G (K, K)``.

    Primal active-set method (the box-constrained form of Lawson & Hanson's
    NNLS, as in bounded-variable least squares): from a feasible point, solve
    for the free variables with the others at their bounds; step towards that
    solution until a bound is hit (fix that variable), or, once there, free the
    fixed variable whose multiplier has the wrong sign.  The objective
    decreases monotonically; the answer satisfies the KKT conditions to
    rounding.  ``x0`` (feasible) is the start (default ``clip(0)``).
    """
    K = len(g)
    x = np.clip(np.zeros(K) if x0 is None else np.asarray(x0, np.float64), lo, hi)
    free = (x > lo) & (x < hi)
    scale = max(float(np.abs(g).max()), float(np.abs(G).max()) * max(float(np.abs(x).max()), 1.0), 1e-300)
    tol = 1e-12 * scale * K
    for _ in range(max_iter or 10 * K + 10):
        if free.any():
            f = np.flatnonzero(free)
            fx = np.flatnonzero(~free)
            rhs = g[f] - G[np.ix_(f, fx)] @ x[fx]
            z = np.linalg.solve(G[np.ix_(f, f)], rhs)
            below, above = z < lo[f], z > hi[f]
            if below.any() or above.any():
                # step from x[f] towards z until the first bound
                step = z - x[f]
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.where(below, (lo[f] - x[f]) / step, np.where(above, (hi[f] - x[f]) / step, np.inf))
                a = float(np.clip(np.min(ratio), 0.0, 1.0))
                x[f] = np.clip(x[f] + a * step, lo[f], hi[f])
                hit = f[np.argmin(ratio)]
                x[hit] = lo[hit] if z[np.argmin(ratio)] < lo[hit] else hi[hit]
                free[hit] = False
                free &= (x > lo) & (x < hi)
                continue
            x[f] = z
        grad = G @ x - g
        at_lo, at_hi = ~free & (x <= lo), ~free & (x >= hi)
        viol = np.where(at_lo, -grad, 0.0) + np.where(at_hi, grad, 0.0)
        j = int(np.argmax(viol))
        if viol[j] <= tol:
            return x
        free[j] = True
    return x


def _view(a: np.ndarray, shape: tuple) -> np.ndarray:
    """``a`` reshaped without a copy (what is added to the result lands in ``a``)."""
    out = a.reshape(shape)
    if not np.may_share_memory(out, a):
        raise AssertionError("reshape copied")
    return out


class _NormalsWorkspace:
    """:func:`_scaled_normals` of a fixed face list into preallocated buffers (no per-frame
    allocation: large temporaries are page-faulted in afresh on every call otherwise)."""

    def __init__(self, faces: np.ndarray) -> None:
        m = len(faces)
        self.cols = [np.ascontiguousarray(faces[:, i]) for i in range(3)]
        self.a, self.e1, self.e2, self.n = (np.empty((m, 3)) for _ in range(4))
        self.t, self.t2 = np.empty(m), np.empty(m)

    def __call__(self, V: np.ndarray) -> np.ndarray:
        a, e1, e2, n, t, t2 = self.a, self.e1, self.e2, self.n, self.t, self.t2
        np.take(V, self.cols[0], axis=0, out=a)
        np.take(V, self.cols[1], axis=0, out=e1)
        np.take(V, self.cols[2], axis=0, out=e2)
        e1 -= a
        e2 -= a
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            np.multiply(e1[:, j], e2[:, k], out=t)
            np.multiply(e1[:, k], e2[:, j], out=t2)
            np.subtract(t, t2, out=n[:, i])
        np.einsum("ij,ij->i", n, n, out=t)
        np.sqrt(t, out=t)
        np.sqrt(t, out=t)
        t[t == 0] = np.inf            # degenerate: n is zero, stays zero
        n /= t[:, None]
        return n


def _check_finite(P: np.ndarray) -> None:
    """Refuse source poses ``P (frames, n_s, 3)`` holding NaN or inf, naming the first such vertex
    (and its frame, of several): the solve's Cholesky step refused them with SciPy's own
    ``array must not contain infs or NaNs``, where :class:`~dtviewer.core.transfer.Transfer` gives NaN."""
    if np.isfinite(P).all():
        return
    f, v = (int(i) for i in np.argwhere(~np.isfinite(P).all(axis=2))[0])
    frame = f" (frame index {f})" if len(P) > 1 else ""
    raise SubspaceError(f"source pose{frame}: vertex {v} has a non-finite coordinate (NaN or inf) "
                        f"{P[f, v].tolist()}; fix the pose (every coordinate must be a finite number)")


class SubspaceTransfer:
    """Subspace deformation transfer onto one rig, precomputed once.

    Parameters
    ----------
    target : Mesh or (vertices (n, 3), faces (m, 3)): the target reference (the rig's neutral)
    rig : :class:`TargetBasis`, or deltas ``(K, n, 3)``
    mapping : (k, 2) triangle map (source triangle, target triangle), None for the identity
    source : Mesh or (V, F): the source reference (gradients are measured against it)
    objective : ``"edge"`` (Face2Face, default) or ``"full"`` (the full transfer's objective)
    bounds : None (unbounded) or ``(lo, hi)`` (scalars or (K,) arrays), e.g. ``(0, 1)``
    tikhonov : ``lam >= 0``; adds ``lam * mean(diag G) * |d|^2`` (scale-free)
    dtype : storage of the per-frame operator: float64 (default) or float32 (half the memory
        traffic per frame; right-hand side to ~1e-7 relative)
    chunk : pairs (edge) or shapes (full) processed at once while precomputing
    unmatched_weight : weight ``w_u >= 0`` of the identity term on target triangles the map
        does not name (default :data:`~dtviewer.core.transfer.UNMATCHED_WEIGHT`, as the full transfer)
    n_frames : how many poses will be solved (:meth:`sequence` keeps their results): counted by the
        memory check (:func:`~dtviewer.core.memory.estimate_subspace_bytes`), which refuses, before
        the big allocations, a precompute that cannot fit (:class:`~dtviewer.core.memory.MemoryBudgetError`)

    Attributes
    ----------
    pairs : (k, 2) the pairs used (pairs with a degenerate triangle dropped)
    unmatched : (u,) the non-degenerate target triangles no pair names
    gram : (K, K) the normal matrix (with the Tikhonov term)
    precompute_seconds : set-up time
    """

    def __init__(self, target, rig, mapping=None, *, source, objective: str = "edge",
                 bounds=None, tikhonov: float = 0.0, dtype=np.float64, chunk: int | None = None,
                 unmatched_weight: float = UNMATCHED_WEIGHT, n_frames: int = 0) -> None:
        run(self._prepare(target, rig, mapping, source=source, objective=objective, bounds=bounds,
                          tikhonov=tikhonov, dtype=dtype, chunk=chunk, unmatched_weight=unmatched_weight,
                          n_frames=n_frames))

    @classmethod
    def prepare(cls, target, rig, mapping=None, **kwargs) -> Work["SubspaceTransfer"]:
        """:class:`SubspaceTransfer` as long work: yields ``Progress("precompute", done, total,
        message)`` between its steps (checking the map, the memory it needs, each block of triangle
        pairs (edge) or of blendshapes (full) folded into the per-frame operator, the unmatched
        triangles' term, the factorization of the K x K system) and returns the ready object.
        Cancel with ``.close()`` (between steps).  Same arguments as the constructor."""
        self = cls.__new__(cls)
        yield from self._prepare(target, rig, mapping, **kwargs)
        return self

    def _prepare(self, target, rig, mapping=None, *, source, objective: str = "edge",
                 bounds=None, tikhonov: float = 0.0, dtype=np.float64, chunk: int | None = None,
                 unmatched_weight: float = UNMATCHED_WEIGHT, n_frames: int = 0) -> Work[None]:
        t0 = time.perf_counter()
        self.target = as_mesh(target, "target")
        self.source = as_mesh(source, "source")
        if not isinstance(rig, TargetBasis):
            rig = TargetBasis(self.target.vertices, rig)
        if rig.neutral.shape != self.target.vertices.shape:
            raise SubspaceError(f"{rig._where}: the rig has {len(rig.neutral)} vertices but the target "
                                f"{self.target.path or self.target.name} has {self.target.n_vertices}.")
        self.rig = rig
        self.names = list(rig.names)
        if objective not in OBJECTIVES:
            raise SubspaceError(f"objective {objective!r}: choose one of {', '.join(OBJECTIVES)}")
        self.objective = objective
        if tikhonov < 0 or not np.isfinite(tikhonov):
            raise SubspaceError(f"tikhonov must be a finite number >= 0, got {tikhonov}")
        self.tikhonov = float(tikhonov)
        K = rig.K
        self.bounds = None
        if bounds is not None:
            lo, hi = (np.broadcast_to(np.asarray(b, np.float64), (K,)).copy() for b in bounds)
            if (lo > hi).any():
                raise SubspaceError(f"bounds: lower bound above upper bound for blendshape "
                                    f"{self.names[int(np.flatnonzero(lo > hi)[0])]!r}")
            self.bounds = (lo, hi)

        src, tgt = self.source, self.target
        if mapping is None:
            if src.faces.shape != tgt.faces.shape or not np.array_equal(src.faces, tgt.faces):
                raise SubspaceError(
                    f"source ({src.n_vertices} vertices, {src.n_faces} triangles) and target "
                    f"({tgt.n_vertices} vertices, {tgt.n_faces} triangles) do not share topology, so the "
                    "identity map does not apply; compute a correspondence first (dtviewer correspond).")
            mapping = identity_mapping(tgt.n_faces)
        M = np.asarray(mapping)
        if M.ndim != 2 or M.shape[1] != 2 or len(M) == 0 or not np.issubdtype(M.dtype, np.integer):
            raise SubspaceError(f"the triangle map must be a non-empty (k, 2) integer array, got {M.shape}")
        M = M.astype(np.int64)
        if M[:, 0].min() < 0 or M[:, 0].max() >= src.n_faces or M[:, 1].min() < 0 or M[:, 1].max() >= tgt.n_faces:
            raise SubspaceError("the triangle map names triangles the source or target does not have; "
                                "the correspondence belongs to other meshes")
        keep = ~degenerate_faces(tgt.vertices, tgt.faces)[M[:, 1]]
        keep &= ~degenerate_faces(src.vertices, src.faces)[M[:, 0]]
        self.dropped_pairs = int((~keep).sum())
        self.pairs = M[keep]
        if len(self.pairs) == 0:
            raise SubspaceError("every triangle pair involves a degenerate (zero-area) triangle")
        # a target turned by an axis rotation takes the deformation in its axes, as Transfer does
        self.orientation = map_orientation(src, tgt, self.pairs)
        self._turn = self.orientation.turn
        if self._turn is not None:
            src = self.source = Mesh(turn_points(src.vertices, self._turn), src.faces, name=src.name,
                                     path=src.path)
        try:
            self.unmatched_weight = check_unmatched_weight(unmatched_weight)
        except DtviewerError as exc:
            raise SubspaceError(str(exc)) from None
        self.unmatched = unmatched_triangles(tgt.vertices, tgt.faces, self.pairs)

        # source side: the used triangles and vertices, their reference frames and normals
        used, s_of_pair = np.unique(self.pairs[:, 0], return_inverse=True)
        self._src_faces_used = src.faces[used]
        uverts, local = np.unique(self._src_faces_used, return_inverse=True)
        self._src_verts = uverts
        self._src_local_faces = local.reshape(-1, 3)
        self._src_ref_verts = src.vertices[uverts].ravel()
        self._src_ref_normals = _scaled_normals(src.vertices, self._src_faces_used).ravel()
        self._src_used = used
        self._src_inv = inverse_frames(frames(src.vertices, self._src_faces_used))   # (mu, 3, 3)
        mu, k = len(used), len(self.pairs)
        self._agg = sp.csr_matrix((np.ones(k), (s_of_pair, np.arange(k))), shape=(mu, k))
        nu = len(uverts)
        self._inc = [sp.csr_matrix((np.ones(mu), (self._src_local_faces[:, c], np.arange(mu))), shape=(nu, mu))
                     for c in range(3)]

        self._chunk = chunk
        dtype = np.dtype(dtype)
        if dtype not in (np.float64, np.float32):
            raise SubspaceError(f"dtype must be float64 or float32, got {dtype}")
        check_memory(estimate_subspace_bytes(tgt.n_vertices, K, k, nu, mu, objective, n_frames),
                     memory_subject(K, tgt.n_vertices, k))
        n_passes = self._n_passes()
        n_unmatched = self._n_unmatched_blocks() if self.unmatched_weight > 0 else 0
        total = 1 + n_passes + (objective == "full") + n_unmatched + 1
        done = 1
        yield Progress("precompute", done, total, f"rig operator: {K} blendshapes, {k:,} triangle pairs")
        self._W = np.zeros((K, 3 * nu + 3 * mu))     # [Wv | Wn], one matrix-vector product per frame
        self._Wv, self._Wn = self._W[:, :3 * nu], self._W[:, 3 * nu:]
        self._H = None
        G = np.zeros((K, K))
        what = "triangle pairs" if objective == "edge" else "blendshapes"
        for q, Hp, G_part in self._passes():
            self._fold(q, Hp)
            if G_part is not None:
                G += G_part
            done += 1
            yield Progress("precompute", done, total, f"rig operator: {what} block {done - 1}/{n_passes}")
        if objective == "full":
            G = self._full_gram()
            done += 1
            yield Progress("precompute", done, total, "rig operator: the K x K system")
        if self.unmatched_weight > 0 and len(self.unmatched):
            Gu = np.zeros((K, K))
            for i, part in enumerate(self._unmatched_gram_blocks()):
                Gu += part
                done += 1
                yield Progress("precompute", done, total,
                               f"rig operator: unmatched triangles block {i + 1}/{n_unmatched}")
            G = G + self.unmatched_weight * Gu
        if dtype != np.float64:
            self._W = self._W.astype(dtype)
        self._Wv = self._Wn = None
        # per-frame workspaces (so one instance is not for concurrent calls from several threads)
        self._u = np.empty(self._W.shape[1], self._W.dtype)
        self._gather = np.empty((len(self._src_verts), 3))
        self._normals = _NormalsWorkspace(self._src_faces_used)
        G = 0.5 * (G + G.T)
        self._gram_plain = G
        lam = self.tikhonov * float(np.mean(np.diag(G))) if self.tikhonov else 0.0
        self.gram = G + lam * np.eye(K)
        self._factor_gram()
        self.precompute_seconds = time.perf_counter() - t0
        yield Progress("precompute", total, total, "rig operator ready")

    # -- precomputation --------------------------------------------------

    def _passes(self):
        """Yield ``(slice of shapes, H per pair (kc, k, 3, 3), Gram contribution or None)``."""
        tgt, B, pairs = self.target, self.rig.basis, self.pairs
        K = self.rig.K
        t = pairs[:, 1]
        if self.objective == "edge":
            F = tgt.faces[t]
            N = tgt.vertices
            step = self._pass_step()
            for a in range(0, len(pairs), step):
                Fc = F[a:a + step]
                Vt = np.stack([N[Fc[:, 1]] - N[Fc[:, 0]], N[Fc[:, 2]] - N[Fc[:, 0]]], axis=2)   # (kp, 3, 2)
                Bt = np.stack([B[:, Fc[:, 1]] - B[:, Fc[:, 0]], B[:, Fc[:, 2]] - B[:, Fc[:, 0]]], axis=3)
                # Bt (K, kp, 3, 2); H = Bt Vt^T
                H = np.einsum("qpre,pce->qprc", Bt, Vt, optimize=True)
                flat = Bt.reshape(K, -1)
                yield slice(0, K), (a, H), flat @ flat.T
            return
        # full form: Y_k = P Av B_k, H_kp[j, c] = Y_k[3p + c, j]
        Av, A4 = assemble(tgt.vertices, tgt.faces, pairs)
        self._Av, self._A4 = Av, A4
        d = np.asarray(A4.multiply(A4).sum(axis=0)).ravel()
        self._dinv = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)
        A4T = A4.T.tocsr()
        step = self._pass_step()
        n = tgt.n_vertices
        for a in range(0, K, step):
            q = slice(a, min(K, a + step))
            kc = q.stop - q.start
            Bm = B[q].transpose(1, 0, 2).reshape(n, kc * 3)     # column 3i + j: shape i, coordinate j
            Z = Av @ Bm                                          # (3k, 3kc)
            Y = Z - A4 @ (self._dinv[:, None] * (A4T @ Z))
            H = Y.reshape(len(pairs), 3, kc, 3).transpose(2, 0, 3, 1)   # (kc, k, j, c)
            yield q, (0, H), None

    def _fold(self, q: slice, Hp) -> None:
        """Add per-pair ``H`` for shapes ``q`` (pairs from offset ``a``) into ``Wv`` and ``Wn``.

        Only the source triangles the block's pairs name (and their vertices) are computed: the
        temporaries are as big as the block, not the whole source times the blendshapes."""
        a, H = Hp
        kc, kp = H.shape[0], H.shape[1]
        agg = self._agg[:, a:a + kp]
        rows = np.flatnonzero(np.diff(agg.indptr))                         # source triangles in the block
        if len(rows) < agg.shape[0]:
            agg = agg[rows]
        r = len(rows)
        Hs = (agg @ H.transpose(1, 0, 2, 3).reshape(kp, kc * 9)).reshape(r, kc, 3, 3)   # (r, kc, 3, 3)
        mu = self._agg.shape[0]
        if self._H is not None:
            _view(self._H[q], (kc, mu, 9))[:, rows] += Hs.transpose(1, 0, 2, 3).reshape(kc, r, 9)
        J = np.einsum("sqrc,sac->sqra", Hs, self._src_inv[rows], optimize=True)           # (r, kc, 3, 3)
        del Hs
        J0 = J[..., 0].reshape(r, kc * 3)
        J1 = J[..., 1].reshape(r, kc * 3)
        inc = [m[:, rows] if r < mu else m for m in self._inc]                          # (nu, r)
        verts = np.unique(self._src_local_faces[rows]) if r < mu else slice(None)        # their vertices
        inc = [m[verts] for m in inc] if r < mu else inc
        Wv = inc[1] @ J0 + inc[2] @ J1 - inc[0] @ (J0 + J1)                                # (nv, kc*3)
        nv = Wv.shape[0]
        nu = len(self._src_verts)
        _view(self._Wv[q], (kc, nu, 3))[:, verts] += Wv.reshape(nv, kc, 3).transpose(1, 0, 2)
        _view(self._Wn[q], (kc, mu, 3))[:, rows] += J[..., 2].transpose(1, 0, 2)

    def _full_gram(self) -> np.ndarray:
        """``G = sum_j B_j^T Av^T P Av B_j`` for the full form."""
        B = self.rig.basis
        Av, A4 = self._Av, self._A4
        AvT = Av.T.tocsr()
        X = (AvT @ A4).tocsr()
        Kmat = (AvT @ Av - X @ sp.diags(self._dinv) @ X.T).tocsr()      # Av^T P Av (n, n), sparse
        return sum(B[:, :, j] @ (Kmat @ B[:, :, j].T) for j in range(3))

    def _unmatched_rows(self, faces: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Rows ``(r, K)`` of the unmatched term (without ``sqrt(w_u)``) for target triangles ``faces``
        and shapes ``B (K, n, 3)``: edge form, the 6 edge coordinates per triangle; full form, the
        projected gradient rows ``P_u Av_u B_j`` stacked over x, y, z."""
        tgt = self.target
        if self.objective == "edge":
            F = tgt.faces[faces]
            Bt = np.stack([B[:, F[:, 1]] - B[:, F[:, 0]], B[:, F[:, 2]] - B[:, F[:, 0]]], axis=3)
            return Bt.reshape(len(B), -1).T
        Av, A4 = assemble(tgt.vertices, tgt.faces, np.stack([faces, faces], axis=1))
        d = np.asarray(A4.multiply(A4).sum(axis=0)).ravel()
        dinv = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)
        out = []
        for j in range(3):
            Z = Av @ B[:, :, j].T
            out.append(Z - A4 @ (dinv[:, None] * (A4.T @ Z)))
        return np.concatenate(out)

    def _unmatched_step(self) -> int:
        return self._chunk or max(1, int(4e6 // (self.rig.K * 9)))

    def _n_unmatched_blocks(self) -> int:
        return -(-len(self.unmatched) // self._unmatched_step())

    def _unmatched_gram_blocks(self):
        """``G_u (K, K)``, the unmatched triangles' identity term (without ``w_u``), in parts:
        one per block of :meth:`_unmatched_step` triangles."""
        B, U = self.rig.basis, self.unmatched
        step = self._unmatched_step()
        for a in range(0, len(U), step):
            Y = self._unmatched_rows(U[a:a + step], B)
            yield Y.T @ Y

    def _unmatched_gram(self) -> np.ndarray:
        """``G_u (K, K)``: the unmatched triangles' identity term (without ``w_u``)."""
        return sum(self._unmatched_gram_blocks(), np.zeros((self.rig.K, self.rig.K)))

    def _pass_step(self) -> int:
        """Pairs (edge) or shapes (full) per block of :meth:`_passes`."""
        if self.objective == "edge":
            return self._chunk or max(1, int(4e6 // (self.rig.K * 9)))
        return self._chunk or max(1, int(4e6 // (len(self.pairs) * 9)))

    def _n_passes(self) -> int:
        return -(-(len(self.pairs) if self.objective == "edge" else self.rig.K) // self._pass_step())

    def _factor_gram(self) -> None:
        G = self.gram
        cond, v, C = scaled_condition(G)
        self.condition_number = cond
        where = self.rig._where
        if not cond <= SINGULAR_COND:
            top = np.argsort(-np.abs(v))[:3]
            names = [self.names[i] for i in top if abs(v[i]) > 0.1 * np.abs(v).max()]
            raise SubspaceError(
                f"{where}: the rig is singular for this transfer (condition number {cond:.2g}, above "
                f"{SINGULAR_COND:.2g}: its weights would keep fewer than 4 digits in float64): blendshape(s) "
                f"{', '.join(map(repr, names))} are (nearly) a rigid translation, zero, or a combination of the "
                "others as far as triangle shapes go; remove them, or pass a small tikhonov (e.g. --tikhonov 1e-6).")
        # the warning's text, kept for a consumer that shows it elsewhere than stderr (the viewer)
        self.ill_conditioned: str | None = None
        if cond > ILL_COND and self.bounds is None and not self.tikhonov:
            self.ill_conditioned = _ill_conditioned_message(where, cond, v, C, self.names)
            warnings.warn(self.ill_conditioned, RigWarning, stacklevel=4)
        self._chol = sla.cho_factor(G, lower=False)

    def gradient_operator(self) -> np.ndarray:
        """``H (K, 9 mu)`` with ``g = H @ vec(S_used - I)`` (built on first use; memory ``72 K mu`` bytes)."""
        if self._H is None:
            K = self.rig.K
            H = np.zeros((K, 9 * len(self._src_used)))
            nu3 = 3 * len(self._src_verts)
            scratch = np.zeros((K, nu3 + 3 * len(self._src_used)))
            self._H, self._Wv, self._Wn = H, scratch[:, :nu3], scratch[:, nu3:]
            try:
                for q, Hp, _ in self._passes():
                    self._fold(q, Hp)
            except BaseException:
                self._H = None
                raise
            finally:
                self._Wv = self._Wn = None
        return self._H

    # -- per frame -------------------------------------------------------

    def rhs(self, source_pose: np.ndarray) -> np.ndarray:
        """The normal equations' right-hand side ``g (K,)`` for ``source_pose (n_s, 3)``."""
        P = turn_points(np.asarray(source_pose, np.float64), self._turn)
        if P.shape != self.source.vertices.shape:
            raise SubspaceError(f"source pose has shape {P.shape}, the source reference "
                                f"{self.source.vertices.shape}")
        _check_finite(P[None])
        u = self._u
        nv = len(self._src_ref_verts)
        np.take(P, self._src_verts, axis=0, out=self._gather)
        np.subtract(self._gather.ravel(), self._src_ref_verts, out=u[:nv], casting="unsafe")
        n = self._normals(P).ravel()
        np.subtract(n, self._src_ref_normals, out=u[nv:], casting="unsafe")
        return (self._W @ u).astype(np.float64)

    def rhs_many(self, source_poses: np.ndarray) -> np.ndarray:
        """Right-hand sides ``(frames, K)`` for ``source_poses (frames, n_s, 3)``: one matrix-matrix
        product for all frames (the operator is read once, not once per frame)."""
        P = turn_points(np.asarray(source_poses, np.float64), self._turn)
        if P.ndim != 3 or P.shape[1:] != self.source.vertices.shape:
            raise SubspaceError(f"source poses have shape {P.shape}, expected (frames, "
                                f"{self.source.n_vertices}, 3)")
        _check_finite(P)
        nv = len(self._src_ref_verts)
        U = np.empty((len(P), self._W.shape[1]), self._W.dtype)
        U[:, :nv] = P[:, self._src_verts].reshape(len(P), -1) - self._src_ref_verts
        for i, X in enumerate(P):
            np.subtract(self._normals(X).ravel(), self._src_ref_normals, out=U[i, nv:], casting="unsafe")
        return (U @ self._W.T).astype(np.float64)

    def weights_many(self, source_poses: np.ndarray) -> np.ndarray:
        """Solved weights ``(frames, K)`` for ``source_poses (frames, n_s, 3)`` (batched :meth:`weights`)."""
        g = self.rhs_many(source_poses)
        return np.stack([self.solve_rhs(row) for row in g]) if len(g) else np.zeros((0, self.rig.K))

    def rhs_from_gradients(self, S: np.ndarray) -> np.ndarray:
        """``g (K,)`` for source gradients ``S (m_s, 3, 3)`` (any 3x3 fields, not only a pose's)."""
        S = np.asarray(S, np.float64)[self._src_used]
        if self._turn is not None:                  # in the target's axes: R S R^T
            S = self._turn @ S @ self._turn.T
        S = S - np.eye(3)
        return self.gradient_operator() @ S.ravel()

    def solve_rhs(self, g: np.ndarray) -> np.ndarray:
        """Weights ``d (K,)`` from the right-hand side ``g (K,)`` (bounded if the solver has bounds)."""
        d = sla.cho_solve(self._chol, g)
        if self.bounds is None:
            return d
        lo, hi = self.bounds
        if ((d >= lo) & (d <= hi)).all():
            return d
        return box_qp(self.gram, g, lo, hi, np.clip(d, lo, hi))

    def weights(self, source_pose: np.ndarray) -> np.ndarray:
        """Solved weights ``d (K,)`` for ``source_pose (n_s, 3)``."""
        return self.solve_rhs(self.rhs(source_pose))

    def pose(self, source_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(weights (K,), target vertices (n, 3))`` for ``source_pose (n_s, 3)``."""
        d = self.weights(source_pose)
        return d, self.rig.evaluate(d)

    def solve_gradients(self, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(weights, vertices)`` for source gradients ``S (m_s, 3, 3)``."""
        d = self.solve_rhs(self.rhs_from_gradients(S))
        return d, self.rig.evaluate(d)

    def energy(self, d: np.ndarray, g: np.ndarray) -> float:
        """The objective at ``d`` up to a constant: ``d^T G d - 2 g^T d`` (G without the Tikhonov term)."""
        d = np.asarray(d, np.float64)
        return float(d @ self._gram_plain @ d - 2 * g @ d)

    def sequence(self, source_poses: Iterable[np.ndarray], batch: int = 16, names=None
                 ) -> Work[tuple[np.ndarray, np.ndarray]]:
        """Generator over poses: yields ``Progress("pose", i + 1, total, data={"index", "weights",
        "vertices", "seconds"})`` and returns ``(weights (frames, K), vertices (frames, n, 3))``.

        Frames are solved ``batch`` at a time (:meth:`weights_many`: one
        matrix-matrix product per batch); ``seconds`` is the batch's time per
        frame.  Cancel with ``.close()`` (between batches' frames).  Once every frame is
        solved, weights beyond :data:`WEIGHT_LIMIT` are warned once (a :class:`RigWarning` naming the
        worst frame, by ``names`` when given, and how many frames)."""
        poses = np.asarray(source_poses if isinstance(source_poses, np.ndarray) else list(source_poses),
                           np.float64)
        if poses.ndim == 3:
            _check_finite(poses)        # naming the frame in the sequence, not in its batch
        total = len(poses)
        W = np.empty((total, self.rig.K))
        out = np.empty((total,) + self.target.vertices.shape)
        step = max(1, int(batch))
        for a in range(0, total, step):
            t0 = time.perf_counter()
            b = min(total, a + step)
            W[a:b] = self.weights_many(poses[a:b])
            out[a:b] = self.rig.evaluate(W[a:b])
            per = (time.perf_counter() - t0) / (b - a)
            for i in range(a, b):
                yield Progress("pose", i + 1, total, f"pose {i + 1}/{total}",
                               {"index": i, "weights": W[i], "vertices": out[i], "seconds": per})
        text = self.exploded(W, names)
        if text is not None:
            warnings.warn(text, RigWarning, stacklevel=2)
        return W, out

    def exploded(self, weights: np.ndarray, names=None) -> str | None:
        """The warning for solved ``weights (frames, K)`` beyond :data:`WEIGHT_LIMIT` in magnitude
        (None when there are none): the worst frame (``names``, else its index) and weight, how many
        frames, and the fixes."""
        W = np.asarray(weights, np.float64)
        if not W.size:
            return None
        over = np.abs(W).max(axis=1) > WEIGHT_LIMIT
        if not over.any():
            return None
        f, k = np.unravel_index(int(np.argmax(np.abs(W))), W.shape)
        frame = str(names[f]) if names is not None else str(f)
        worse = "" if self.condition_number <= ILL_COND else " (the rig is badly conditioned)"
        return (f"{self.rig._where}: frame {frame}: blendshape {self.names[k]!r} gets weight {W[f, k]:.4g}, "
                f"beyond +-{WEIGHT_LIMIT:g} (ten times the 0..1 range of artists' weights; {int(over.sum())} of "
                f"{len(W)} frames): the rig cannot express that frame{worse}, so its weights are no use for "
                "editing (the meshes still follow the solve); pass --bounded (weights in [0, 1]) or "
                "--tikhonov 1e-6")

    # -- cuts --------------------------------------------------------------

    def opening_cut(self, source_poses: np.ndarray) -> OpeningCut | None:
        """A source cut that opens in ``source_poses`` while the rig cannot open the target's (no
        blendshape opens any, or none of those the map puts it onto; see :func:`rig_opening_cut`),
        or ``None``.  The subspace solve joins no vertices: a rig whose blendshapes open a slit
        opens it as the weights say."""
        return rig_opening_cut(self.source.vertices, source_poses, self.rig, self.pairs, self.source.faces,
                               self.target.faces)

    # -- reference / testing ---------------------------------------------

    def dense_system(self, source_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The explicit least-squares problem ``(A, b)`` whose solution is :meth:`weights` (unbounded,
        no Tikhonov).  Edge form: 6 rows per pair; full form: ``P Av B`` stacked over x, y, z; then the
        unmatched triangles' rows (zero right-hand side).  For tests on small meshes."""
        P = turn_points(np.asarray(source_pose, np.float64), self._turn)
        src, tgt, B = self.source, self.target, self.rig.basis
        S = np.matmul(frames(P, src.faces), inverse_frames(frames(src.vertices, src.faces)))[self.pairs[:, 0]]
        N = tgt.vertices
        if self.objective == "edge":
            F = tgt.faces[self.pairs[:, 1]]
            Vt = np.stack([N[F[:, 1]] - N[F[:, 0]], N[F[:, 2]] - N[F[:, 0]]], axis=2)
            Bt = np.stack([B[:, F[:, 1]] - B[:, F[:, 0]], B[:, F[:, 2]] - B[:, F[:, 0]]], axis=3)
            A = Bt.reshape(len(B), -1).T
            b = (np.matmul(S, Vt) - Vt).ravel()
            return self._with_unmatched_rows(A, b)
        Av, A4 = assemble(N, tgt.faces, self.pairs)
        C = np.ascontiguousarray(S.transpose(0, 2, 1)).reshape(-1, 3)
        d = np.asarray(A4.multiply(A4).sum(axis=0)).ravel()
        dinv = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)

        def proj(Z):
            return Z - A4 @ (dinv[:, None] * (A4.T @ Z))

        A = np.concatenate([proj(Av @ B[:, :, j].T) for j in range(3)])
        b = np.concatenate([proj(C[:, [j]] - Av @ N[:, [j]]).ravel() for j in range(3)])
        return self._with_unmatched_rows(A, b)

    def _with_unmatched_rows(self, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not (self.unmatched_weight > 0 and len(self.unmatched)):
            return A, b
        U = np.sqrt(self.unmatched_weight) * self._unmatched_rows(self.unmatched, self.rig.basis)
        return np.vstack([A, U]), np.concatenate([b, np.zeros(len(U))])


def subspace_transfer(source_reference, source_poses, target_reference, rig, mapping=None,
                      **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """One-shot subspace transfer.

    Parameters
    ----------
    source_reference, target_reference : Mesh or (vertices, faces)
    source_poses : (frames, n_s, 3) or (n_s, 3)
    rig : :class:`TargetBasis` or (K, n_t, 3) deltas
    mapping : (k, 2) triangle map, None for the identity
    **kwargs : objective, bounds, tikhonov, unmatched_weight (see :class:`SubspaceTransfer`)

    Returns
    -------
    ``(weights (frames, K), vertices (frames, n_t, 3))``, or ``((K,), (n_t, 3))`` for one pose.
    """
    T = SubspaceTransfer(target_reference, rig, mapping, source=source_reference, **kwargs)
    P = np.asarray(source_poses, np.float64)
    if P.ndim == 2:
        return T.pose(P)
    return run(T.sequence(P))
