"""Marker-driven correspondence: the triangle map ``M`` (Sumner & Popovic 2004, section 5).

Source and target usually differ in vertex count and connectivity.  A few
marker pairs (source vertex, target vertex) drive a deformation of the source
reference onto the target; triangles that then lie close together (and face
the same way) are paired.

Algorithm
---------
1. **Alignment.**  A similarity (rotation, translation, uniform scale) of the
   target onto the source, fitted to the marker pairs
   (:func:`dtviewer.core.align.fit_similarity`), then both meshes are scaled
   so that the source's size (:func:`source_size`, 3 x its RMS radius, about
   its bounding-box diagonal but rotation-invariant) is ``frame_size`` (2.0).  The solve happens in this
   *work frame*, so the result does not depend on where either mesh sits or on
   its size; results are reported in the target's own frame.
2. **Unknowns.**  The deformed source vertices ``x`` and one auxiliary fourth
   vertex per triangle (the paper's ``v4``).  Each triangle's deformation
   gradient ``T_i = [x2-x1, x3-x1, x4-x1] V_i^-1`` is linear in them.  The
   fourth vertices are kept as unknowns: the smoothness term couples them
   across adjacent triangles, so they cannot be eliminated triangle by
   triangle as in :mod:`dtviewer.core.transfer`.  The source marker vertices
   are hard constraints (each sits exactly on its target marker vertex) and
   are eliminated from the unknowns.
3. **Energy.**  ``w_S E_S + w_I E_I + w_C E_C`` with
   ``E_S = sum_{i~j} ||T_i - T_j||_F^2`` over edge-adjacent triangle pairs,
   ``E_I = sum_i ||T_i - I||_F^2`` and ``E_C = sum_v ||x_v - c_v||^2`` where
   ``c_v`` is the closest *valid* point of the target surface (on its
   triangles): the target triangle's normal is within 90 degrees of the
   deformed source vertex normal, recomputed at every iteration.
   The x, y and z coordinates decouple and share one matrix
   ``K = w_S K_S + w_I K_I + w_C diag(valid)``; only the diagonal changes
   between iterations, so ``K_S``, ``K_I``, the sparsity pattern and the
   right-hand-side operators are built once and each iteration costs one
   closest-point query, one numeric Cholesky factorization and one
   three-column solve.
4. **Schedule.**  First ``w_C = 0`` (markers only), then ``w_C`` raised
   through :attr:`CorrespondenceParams.w_closest`, ``iterations`` solves per
   step, closest points recomputed before each.
5. **Triangle map.**  A source and a target triangle are compatible when the
   deformed source triangle's centroid is within ``map_threshold`` times the
   target's bounding-box diagonal of the target triangle's centroid and their
   normals are within 90 degrees.  Both directions are searched: every
   triangle of either mesh gets its closest compatible partner where one
   exists; the map is the union (duplicates removed).

Connected components of the source without any marker get a vanishing
Tikhonov weight (``1e-8``) toward their current position so the system stays
definite; it only fixes their otherwise free translation.

A source cut at seams is solved on its welded mesh (:mod:`dtviewer.core.weld`):
coincident vertices are one unknown, so the smoothness term crosses the seam and
the source deforms as one surface; the deformed positions are copied back to
every copy, and markers name their welded vertex.
"""

from __future__ import annotations

import hashlib
import os
import time
import warnings
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable, Generator

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .align import (OrientationWarning, Similarity, describe_rotation, fit_similarity, orientation_of,
                    unrelated_text)
from .atomic import atomic_save_npz, json_text
from .closest import SurfaceQuery
from .coarse import carry, decimate, decimation_available, nearest_vertices
from .gradients import degenerate_faces, face_normals, frame_operator_coefficients, frames, inverse_frames
from . import linalg
from .linalg import Factor, cholmod_available, estimate_supernodal_seconds
from .markers import Markers, MarkerError, MarkerWarning
from .memory import check_memory, estimate_correspondence_bytes
from .meshio import Mesh, as_mesh, bbox_diagonal, surface_points, vertex_normals
from .progress import LONG_CALL, Progress, run
from .regions import Region, regions, unmatched_faces
from .errors import DtviewerError, DtviewerWarning
from .weld import weld

#: unmatched regions listed in a report (the largest; the rest are counted)
REPORT_REGIONS = 12

FILE_FORMAT = "dtviewer-correspondence"
FILE_VERSION = 1

#: the largest weight accepted (weights act relative to each other; far larger ones overflow)
MAX_WEIGHT = 1e100

#: Tikhonov weight keeping marker-less source components from drifting
_GAUGE_WEIGHT = 1e-8

#: from this many unknowns on, backend "auto" factorizes with CHOLMOD (supernodal, BLAS) instead of
#: QDLDL (simplicial): QDLDL is faster at the paper's horse (25 k unknowns), CHOLMOD about 3x faster at 100 k
_CHOLMOD_MIN_UNKNOWNS = 60_000


#: the full-mesh solves after the decimated schedule, when they are this many or fewer, are
#: ordered by AMD alone (a full schedule keeps the default): at 1.6 M unknowns
#: CHOLMOD's default analysis (which tries METIS there) takes 4-6x AMD's, for a factor whose
#: numeric factorization is about 30 % faster; that pays off over the full schedule's eight
#: factorizations, not over one
FEW_FACTORIZATIONS = 2

#: the smallest decimated source accepted (CorrespondenceParams.coarse_triangles)
MIN_COARSE_TRIANGLES = 1_000

#: a marker file is said to look 1-based when its pairs, every index less one, fit a rotation and
#: scale with at most this share of the residual they leave as read.  The demos' and the paper's
#: markers written 1-based: 0.10 (the face demo: 0.085 shifted back against 0.835 as read), 0.46
#: (horse -> camel: 0.161 against 0.353), 0.62 (the creature demo: 0.144 against 0.232); their
#: 0-based files with every index less one get worse instead, 1.7 to 9 times, ...
ONE_BASED_RATIO = 0.8
#: ... and leave at least this much of the target markers' spread unexplained as read (markers on
#: two copies of one mesh leave nothing, and a shifted set cannot do better than that)
ONE_BASED_MIN_RESIDUAL = 0.02
#: markers needed for the test (as for "fit no rotation and scale")
ONE_BASED_MIN = 8


def one_based_text(source_vertices: np.ndarray, target_vertices: np.ndarray, pairs: np.ndarray) -> str | None:
    """The warning's words when marker ``pairs (k, 2)`` (0-based indices into ``source_vertices``
    and ``target_vertices``) look like a 1-based file read as 0-based: every index at least 1, and
    the pairs with every index less one fit a rotation and scale far better than as read
    (:data:`ONE_BASED_RATIO`); else None.  Such a file is read without complaint whenever no index
    reaches the vertex count, and each marker then sits on the next vertex: the map comes out
    folded and the pose check blames the pose."""
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    k = len(P)
    if k < ONE_BASED_MIN or P.min() < 1:
        return None
    S, T = np.asarray(source_vertices, np.float64), np.asarray(target_vertices, np.float64)
    try:
        as_read = orientation_of(S[P[:, 0]], T[P[:, 1]]).rotation_residual
        shifted = orientation_of(S[P[:, 0] - 1], T[P[:, 1] - 1]).rotation_residual
    except ValueError:          # the shifted points in a line: no fit to compare
        return None
    if not (as_read >= ONE_BASED_MIN_RESIDUAL and shifted <= ONE_BASED_RATIO * as_read):
        return None
    return (f"the {k} markers look 1-based: with every index less one they fit the meshes with "
            f"{shifted:.0%} of the target markers' spread unexplained, against {as_read:.0%} as read, so each "
            "marker probably sits on the vertex after the one picked (.cons and dtviewer's JSON are 0-based): "
            "subtract 1 from every index in the file")


def _big_source(n_faces: int, params: "CorrespondenceParams") -> bool:
    """True when a source of ``n_faces`` triangles is for the decimated schedule: more than
    ``params.coarse_above`` (> 0) and more than ``params.coarse_triangles`` (it takes it when the
    decimation package is installed, else the full schedule runs)."""
    return 0 < params.coarse_above < n_faces and n_faces > params.coarse_triangles


class CorrespondenceError(DtviewerError):
    """Inputs that cannot give a correspondence, or a correspondence file that does not fit."""


@dataclass
class CorrespondenceParams:
    """Parameters of the correspondence solve (all JSON-able).

    Attributes
    ----------
    w_smooth : weight of the smoothness term E_S (paper: 1.0)
    w_identity : weight of the identity term E_I (paper: 0.001); must be > 0
    w_closest : the closest-point weights w_C, one per step, after the
        markers-only phase (paper: from 1.0 up to 5000.0); the last weight is
        repeated so the closest points settle (default 1, 10, 100, 1000, then
        5000 three times)
    iterations : solves per w_C step (closest points recomputed before each)
    map_threshold : centroid distance for compatible triangles, as a fraction
        of the target's bounding-box diagonal (default 0.05: 5 %).  Each
        triangle takes its *closest* compatible partner, so the threshold only
        decides how far a triangle may reach when nothing closer is compatible.
    frame_size : size of the source in the work frame (default 2.0; the size
        is :func:`source_size`, 3 x the RMS distance of its vertices from their
        centroid, close to the bounding-box diagonal).  E_C is a squared length, so w_C is relative to this
        size; the defaults were tuned with it (the paper's horse has a diagonal
        of 1.4 in its own units).  Larger values fit the target more tightly.
    candidates : candidate triangles tested per closest-point query
    coarse_above : sources of more triangles than this (after welding seams) run the markers-only
        phase and the closest-point schedule on a decimated copy of the source and only the last
        ``fine_iterations`` solves on the full mesh (0: never).  The result differs from the full schedule's by a
        small, measured amount (README "Big meshes"); below the threshold nothing changes
    coarse_triangles : triangles of that decimated copy
    fine_iterations : the schedule's last solves (of ``w_closest`` with its ``iterations``) that
        are solved again on the full mesh after the decimated schedule
    backend : ``"auto"`` (QDLDL for small systems; from 60 k unknowns CHOLMOD supernodal through
        scikit-sparse when installed; both analyze the pattern once and refactor numerically), ``"cholmod"``, ``"qdldl"``, or a
        :mod:`dtviewer.core.linalg` backend (``"cholespy"``, ``"splu"``: a full factorization
        per step)
    """

    w_smooth: float = 1.0
    w_identity: float = 0.001
    w_closest: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 5000.0, 5000.0, 5000.0)
    iterations: int = 1
    map_threshold: float = 0.05
    candidates: int = 8
    frame_size: float = 2.0
    coarse_above: int = 400_000
    coarse_triangles: int = 100_000
    fine_iterations: int = 1
    backend: str = "auto"

    def __post_init__(self) -> None:
        try:
            self.w_closest = tuple(float(w) for w in np.atleast_1d(np.asarray(self.w_closest, np.float64)))
            self.w_smooth = float(self.w_smooth)
            self.w_identity = float(self.w_identity)
            self.map_threshold = float(self.map_threshold)
            self.iterations = int(self.iterations)
            self.candidates = int(self.candidates)
            self.frame_size = float(self.frame_size)
            self.coarse_above = int(self.coarse_above)
            self.coarse_triangles = int(self.coarse_triangles)
            self.fine_iterations = int(self.fine_iterations)
        except (TypeError, ValueError, OverflowError):
            raise CorrespondenceError(f"correspondence parameters must be numbers: {asdict(self)}") from None
        if not isinstance(self.backend, str):
            raise CorrespondenceError(f"backend must be a name, got {self.backend!r}")

    def validate(self) -> "CorrespondenceParams":
        for label, values in (("w_smooth", [self.w_smooth]), ("w_identity", [self.w_identity]),
                              ("w_closest", list(self.w_closest))):
            if any(np.isfinite(w) and w > MAX_WEIGHT for w in values):
                raise CorrespondenceError(
                    f"{label} {max(values):g}: weights above {MAX_WEIGHT:g} overflow the solve; the weights "
                    "act relative to each other, so lower this one (or raise the others) instead.")
        if not (np.isfinite(self.w_smooth) and self.w_smooth >= 0):
            raise CorrespondenceError(f"w_smooth must be >= 0, got {self.w_smooth}")
        if not (np.isfinite(self.w_identity) and self.w_identity > 0):
            raise CorrespondenceError(f"w_identity must be > 0 (it keeps the system definite), "
                                      f"got {self.w_identity}")
        if any(not np.isfinite(w) or w < 0 for w in self.w_closest):
            raise CorrespondenceError(f"w_closest weights must be >= 0, got {list(self.w_closest)}")
        if self.iterations < 1:
            raise CorrespondenceError(f"iterations per step must be >= 1, got {self.iterations}")
        if not (np.isfinite(self.map_threshold) and self.map_threshold > 0):
            raise CorrespondenceError(f"map_threshold must be > 0, got {self.map_threshold}")
        if not (np.isfinite(self.frame_size) and self.frame_size > 0):
            raise CorrespondenceError(f"frame_size must be > 0, got {self.frame_size}")
        if self.candidates < 1:
            raise CorrespondenceError(f"candidates must be >= 1, got {self.candidates}")
        if self.coarse_above < 0:
            raise CorrespondenceError(f"coarse_above must be >= 0 (0: never decimate), got {self.coarse_above}")
        if self.coarse_triangles < MIN_COARSE_TRIANGLES:
            raise CorrespondenceError(f"coarse_triangles must be >= {MIN_COARSE_TRIANGLES:,}, "
                                      f"got {self.coarse_triangles}")
        if self.fine_iterations < 0:
            raise CorrespondenceError(f"fine_iterations must be >= 0, got {self.fine_iterations}")
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["w_closest"] = list(self.w_closest)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CorrespondenceParams":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


# ---------------------------------------------------------------------------
# hashes and the file


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """SHA-256 (hex) of a mesh's vertex coordinates (float64) and faces (int64)."""
    V = np.ascontiguousarray(vertices, dtype="<f8")
    F = np.ascontiguousarray(faces, dtype="<i8")
    h = hashlib.sha256(b"dtviewer-mesh\0")
    h.update(np.asarray(V.shape + F.shape, "<i8").tobytes())
    h.update(V.tobytes())
    h.update(F.tobytes())
    return h.hexdigest()


def markers_hash(markers) -> str:
    """SHA-256 (hex) of the marker pairs (``Markers`` or a ``(k, 2)`` array), names ignored."""
    pairs = markers.pairs if isinstance(markers, Markers) else np.asarray(markers).reshape(-1, 2)
    h = hashlib.sha256(b"dtviewer-markers\0")
    h.update(np.ascontiguousarray(pairs, dtype="<i8").tobytes())
    return h.hexdigest()


@dataclass
class Correspondence:
    """A triangle map and how it was made.

    Attributes
    ----------
    pairs : (k, 2) int64 (source triangle, target triangle): the triangle map M
    deformed : (n_s, 3) deformed source vertices, in the target's own frame
    params : parameters used (JSON-able dict, see :class:`CorrespondenceParams`)
    source_hash, target_hash, markers_hash : see :func:`mesh_hash`, :func:`markers_hash`
    report : quality report (:func:`quality_report`)
    """

    pairs: np.ndarray
    deformed: np.ndarray
    params: dict
    source_hash: str
    target_hash: str
    markers_hash: str
    report: dict = field(default_factory=dict)

    def save(self, path: str | os.PathLike) -> None:
        """Write an ``.npz`` atomically (plain arrays and strings; loadable without pickle; refuses
        NaN or inf in ``deformed``)."""
        atomic_save_npz(
            path,
            format=np.array(FILE_FORMAT), version=np.array(FILE_VERSION),
            pairs=np.asarray(self.pairs, np.int64), deformed=np.asarray(self.deformed, np.float64),
            params=np.array(json_text(self.params, f"{path}: 'params'", sort_keys=True)),
            report=np.array(json_text(self.report, f"{path}: 'report'", sort_keys=True)),
            source_hash=np.array(self.source_hash), target_hash=np.array(self.target_hash),
            markers_hash=np.array(self.markers_hash))


def load_correspondence(path: str | os.PathLike, source, target, markers: Markers | None = None, *,
                        arrays: dict | None = None) -> Correspondence:
    """Read a correspondence file made for ``source`` and ``target`` (Mesh or (V, F)).

    ``arrays``: the file's arrays, when the caller has read them already
    (:func:`~dtviewer.core.reading.load_npz` of ``path``), so that the file is read once.
    Raises :class:`CorrespondenceError` naming the file when it is not a
    correspondence file or was made for other meshes (or other ``markers``).
    """
    from .reading import index_array, load_npz, parse_json, real_array, string_scalar

    path = Path(path)
    src, tgt = as_mesh(source, "source"), as_mesh(target, "target")
    where = str(path)
    if arrays is None and not path.exists():
        raise CorrespondenceError(f"{path}: no such correspondence file; make one with "
                                  "`dtviewer correspond`.")
    data = arrays if arrays is not None else load_npz(path, CorrespondenceError, "correspondence file",
                                                      "make it again with `dtviewer correspond`")
    need = ("pairs", "deformed", "params", "source_hash", "target_hash", "markers_hash")
    fmt = data.get("format")
    if fmt is None or fmt.dtype.kind not in "US" or \
            string_scalar(fmt, where, CorrespondenceError, "format") != FILE_FORMAT:
        raise CorrespondenceError(f"{path}: not a dtviewer correspondence file (make one with "
                                  "`dtviewer correspond`).")
    _check_version(data, where)
    missing = [k for k in need if k not in data]
    if missing:
        raise CorrespondenceError(f"{path}: a dtviewer correspondence file without "
                                  f"{', '.join(repr(k) for k in missing)}; it is damaged: make it again with "
                                  "`dtviewer correspond`.")
    text = {k: string_scalar(data[k], where, CorrespondenceError, k)
            for k in ("params", "source_hash", "target_hash", "markers_hash") + (("report",) if "report" in data
                                                                                 else ())}
    params = parse_json(text["params"], f"{path}: 'params'", CorrespondenceError, "correspondence")
    report = parse_json(text["report"], f"{path}: 'report'", CorrespondenceError, "correspondence") \
        if "report" in text else {}
    if not isinstance(params, dict) or not isinstance(report, dict):
        raise CorrespondenceError(f"{path}: 'params' and 'report' must be JSON objects; the file is damaged: "
                                  "make it again with `dtviewer correspond`.")
    pairs = index_array(data["pairs"], where, CorrespondenceError, "pairs")
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        raise CorrespondenceError(f"{path}: 'pairs' has shape {pairs.shape}; a triangle map is (k, 2) "
                                  "(source triangle, target triangle): make it again with `dtviewer correspond`.")
    deformed = real_array(data["deformed"], where, CorrespondenceError, "deformed")
    if not np.isfinite(deformed).all():
        raise CorrespondenceError(f"{path}: 'deformed' holds NaN or inf; make it again with "
                                  "`dtviewer correspond`.")
    corr = Correspondence(pairs=pairs, deformed=deformed, params=params,
                          source_hash=text["source_hash"], target_hash=text["target_hash"],
                          markers_hash=text["markers_hash"], report=report)
    hashes = mesh_hash(src.vertices, src.faces), mesh_hash(tgt.vertices, tgt.faces)
    if hashes != (corr.source_hash, corr.target_hash) and hashes == (corr.target_hash, corr.source_hash):
        raise CorrespondenceError(
            f"{path}: was made for these meshes the other way round: from {tgt.path or tgt.name} (its "
            f"source) onto {src.path or src.name} (its target); swap the source and the target, or "
            "make a correspondence in this direction with `dtviewer correspond`.")
    for side, mesh, stored in (("source", src, corr.source_hash), ("target", tgt, corr.target_hash)):
        if mesh_hash(mesh.vertices, mesh.faces) != stored:
            label = f" ({mesh.path})" if mesh.path else ""
            raise CorrespondenceError(
                f"{path}: was made for another {side} mesh than this one{label} ({mesh.n_vertices} "
                f"vertices, {mesh.n_faces} triangles); recompute it with `dtviewer correspond`.")
    if markers is not None and markers_hash(markers) != corr.markers_hash:
        raise CorrespondenceError(f"{path}: was made with other markers; recompute it with "
                                  "`dtviewer correspond`.")
    P = corr.pairs
    if len(P) and (P.min() < 0 or P[:, 0].max() >= src.n_faces or P[:, 1].max() >= tgt.n_faces):
        raise CorrespondenceError(f"{path}: triangle indices out of range for these meshes.")
    if corr.deformed.shape != src.vertices.shape:
        raise CorrespondenceError(f"{path}: deformed source has shape {corr.deformed.shape}, "
                                  f"the source {src.vertices.shape}.")
    return corr


def _check_version(data: dict, where: str) -> None:
    """The file's ``version`` is one this code reads (:data:`FILE_VERSION`); a file without one is
    read as version 1 (every version so far wrote it)."""
    v = data.get("version")
    if v is None:
        return
    if v.shape != () or v.dtype.kind not in "iu":
        raise CorrespondenceError(f"{where}: 'version' must be one whole number, got {v.dtype} of shape "
                                  f"{v.shape}; the file is damaged: make it again with `dtviewer correspond`.")
    version = int(v)
    if version > FILE_VERSION:
        raise CorrespondenceError(f"{where}: written by a newer dtviewer (correspondence file version "
                                  f"{version}; this one reads up to {FILE_VERSION}): update dtviewer, or make "
                                  "the file again with this one (`dtviewer correspond`).")
    if version < 1:
        raise CorrespondenceError(f"{where}: correspondence file version {version} does not exist (versions "
                                  f"start at 1); the file is damaged: make it again with `dtviewer correspond`.")


# ---------------------------------------------------------------------------
# geometry helpers


def edge_adjacent_pairs(faces: np.ndarray) -> np.ndarray:
    """Pairs ``(p, 2)`` of face indices sharing an edge (``i < j``), sorted; on a non-manifold edge
    the faces around it are chained in index order."""
    F = np.asarray(faces, np.int64)
    m = len(F)
    if m == 0:
        return np.zeros((0, 2), np.int64)
    e = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)          # face-major: edge k of face f at 3 f + k
    nv = int(F.max()) + 1
    key = np.minimum(e[:, 0], e[:, 1]) * nv + np.maximum(e[:, 0], e[:, 1])
    fid = np.repeat(np.arange(m), 3)
    if nv * nv * m < 2 ** 62:                           # (edge, face) in one integer: a plain sort
        both = key * m + fid
        both.sort()
        key, fid = np.divmod(both, m)
    else:
        order = np.argsort(key, kind="stable")           # equal edges stay in face order
        key, fid = key[order], fid[order]
    same = key[1:] == key[:-1]
    a, b = fid[:-1][same], fid[1:][same]
    keep = a != b
    pair = np.minimum(a, b)[keep] * m + np.maximum(a, b)[keep]
    pair.sort()
    pair = pair[np.concatenate([[True], pair[1:] != pair[:-1]])] if len(pair) else pair
    return np.stack(np.divmod(pair, m), 1)


class WindingWarning(DtviewerWarning):
    """Some faces of a mesh are wound against their neighbours."""


def consistent_winding(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(faces, turned)``: ``faces (m, 3)`` with each edge-connected component wound consistently
    (a face whose shared edges run the same way as its neighbour's is turned, ``a c b``), and the
    indices of the faces turned.  In each component the winding most of its area has is kept, so a
    consistently wound mesh comes back as it is (the same array).  Faces keep their index.  Only
    edges of exactly two faces link faces: around a non-manifold edge the sheets are unknown, so
    parts joined only there are judged each on their own."""
    F = np.asarray(faces, np.int64)
    m = len(F)
    if m == 0:
        return F, np.zeros(0, np.int64)
    e = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    nv = int(F.max()) + 1
    lo, hi = np.minimum(e[:, 0], e[:, 1]), np.maximum(e[:, 0], e[:, 1])
    forward = e[:, 0] < e[:, 1]
    key = lo * nv + hi
    order = np.argsort(key, kind="stable")
    k, fid, fw = key[order], np.repeat(np.arange(m), 3)[order], forward[order]
    # manifold edges only (two faces): around an edge of more, which faces are one sheet is unknown
    starts = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))
    count = np.diff(np.concatenate([starts, [len(k)]]))
    two = starts[count == 2]
    a, b = fid[two], fid[two + 1]
    agree = fw[two] != fw[two + 1]                   # a shared edge runs opposite ways: consistent
    keep = a != b
    a, b, agree = a[keep], b[keep], agree[keep]
    if agree.all():
        return F, np.zeros(0, np.int64)
    # flip parity over a spanning forest: turned[j] = turned[i] xor (the edge runs the same way)
    G = sp.csr_matrix((np.where(agree, 1.0, 2.0), (a, b)), shape=(m, m))
    G = G + G.T
    n_comp, labels = connected_components(G, directed=False)
    turned = _tree_parity(G, np.unique(labels, return_index=True)[1])
    # keep the winding most of each component's area has
    area = np.linalg.norm(face_normals_raw(vertices, F), axis=1)
    flipped_area = np.bincount(labels, weights=area * turned, minlength=n_comp)
    total = np.bincount(labels, weights=area, minlength=n_comp)
    turned ^= (flipped_area > 0.5 * total)[labels]
    idx = np.flatnonzero(turned)
    if idx.size == 0:
        return F, idx
    out = F.copy()
    out[idx] = out[idx][:, [0, 2, 1]]
    return out, idx


def _tree_parity(G: sp.csr_matrix, roots: np.ndarray) -> np.ndarray:
    """``(m,)`` bool: for each node of the symmetric graph ``G`` (edge weights 1 even, 2 odd), the
    parity of the odd edges on its path to its component's root (``roots``, one node each) over a
    breadth-first spanning forest.  One breadth-first walk from an added node joined to every
    root, then pointer jumping (log of the depth vectorized steps): one walk per component took
    time proportional to components x faces (165 s for 8,000 parts of 80 faces)."""
    from scipy.sparse.csgraph import breadth_first_order

    m = G.shape[0]
    joins = sp.csr_matrix((np.ones(len(roots)), (np.full(len(roots), m), roots)), shape=(m + 1, m + 1))
    H = sp.block_diag([G, sp.csr_matrix((1, 1))], format="csr") + joins + joins.T
    nodes, pred = breadth_first_order(H, m, directed=False, return_predecessors=True)
    rows = nodes[1:]
    up = np.full(m + 1, m)                          # each node's parent; the added node its own
    up[rows] = pred[rows]
    par = np.zeros(m + 1, bool)                     # the parity from a node up to (not past) up[node]
    par[rows] = np.asarray(H[rows, pred[rows]]).ravel() == 2.0
    while (up != m).any():
        par ^= par[up]
        up = up[up]
    return par[:m]


def face_normals_raw(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalized face normals (twice the area) ``(m, 3)``."""
    V = np.asarray(vertices, np.float64)
    return np.cross(V[faces[:, 1]] - V[faces[:, 0]], V[faces[:, 2]] - V[faces[:, 0]])


def _wound(mesh: Mesh, role: str) -> tuple[Mesh, int]:
    """``(mesh with its faces wound consistently for the normal tests, how many were turned)``
    (:func:`consistent_winding`), warning once when some were; the same object when none was."""
    faces, turned = consistent_winding(mesh.vertices, mesh.faces)
    if turned.size == 0:
        return mesh, 0
    warnings.warn(f"{mesh.path or mesh.name or role}: {turned.size:,} faces are wound against their neighbours "
                  f"(first face {int(turned[0])}): the correspondence treats them as turned; fix the normals "
                  "in the modeller, e.g. Recalculate Outside", WindingWarning, stacklevel=3)
    return Mesh(mesh.vertices, faces, name=mesh.name, path=mesh.path), int(turned.size)


def triangle_map(source_vertices: np.ndarray, source_faces: np.ndarray, target_vertices: np.ndarray,
                 target_faces: np.ndarray, threshold: float, k: int = 8) -> np.ndarray:
    """Closest compatible triangle pairs, both directions: ``(k, 2)`` (source, target), sorted, unique.

    Compatible: centroid distance ``<= threshold`` (absolute) and normals within
    90 degrees.  ``source_vertices`` is the deformed source, in the same frame
    as the target.  See :func:`closest_compatible` for how each direction is searched.
    """
    return run(_triangle_map_steps(source_vertices, source_faces, target_vertices, target_faces, threshold, k))


def _triangle_map_steps(source_vertices, source_faces, target_vertices, target_faces, threshold, k=8):
    """:func:`triangle_map` as a generator: yields (``None``) between the two directions."""
    cs = np.asarray(source_vertices, np.float64)[source_faces].mean(axis=1)
    ct = np.asarray(target_vertices, np.float64)[target_faces].mean(axis=1)
    ns = face_normals(source_vertices, source_faces)
    nt = face_normals(target_vertices, target_faces)
    s2t = closest_compatible(cs, ns, ct, nt, threshold, k)
    yield
    t2s = closest_compatible(ct, nt, cs, ns, threshold, k)
    si = np.flatnonzero(s2t >= 0)
    ti = np.flatnonzero(t2s >= 0)
    # sorted unique (source, target): one integer per pair, sorted (a row-wise unique sorts rows)
    m_t = max(len(ct), 1)
    key = np.concatenate([si * m_t + s2t[si], t2s[ti] * m_t + ti]).astype(np.int64)
    key.sort()
    if len(key):
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack(np.divmod(key, m_t), 1)


#: candidate entries (points x neighbours) examined at a time by :func:`closest_compatible`
_MAP_BLOCK = 1 << 21

#: normal directions the hard points' search sorts the triangles into (:func:`_closest_by_normal`)
_NORMAL_BINS = 64


def closest_compatible(c_from: np.ndarray, n_from: np.ndarray, c_to: np.ndarray, n_to: np.ndarray,
                       threshold: float, k: int = 8) -> np.ndarray:
    """For each point ``c_from (q, 3)`` with unit normal ``n_from (q, 3)``: the index of the closest
    point of ``c_to (m, 3)`` within ``threshold`` whose unit normal ``n_to`` has a positive dot
    product with it, -1 when there is none.

    The ``k`` nearest points within the threshold are tested first (a k-d tree); that settles nearly
    every point; the rest (all candidates within the threshold but facing away: thin parts, folds)
    are tested with 4 and 16 times as many, and more while the points left times the candidates fit
    in one block of :data:`_MAP_BLOCK` entries.  What remains then is searched exactly among the
    points facing its way (:func:`_closest_by_normal`) instead of with ever more neighbours, which
    at a million triangles meant tens of thousands of candidates for tens of thousands of points
    and gigabytes.  Points are taken :data:`_MAP_BLOCK` candidate entries at a time.
    """
    from scipy.spatial import cKDTree   # imported when needed: scipy.spatial is slow to import

    m = len(c_to)
    best = np.full(len(c_from), -1, np.int64)
    if m == 0 or len(c_from) == 0:
        return best
    tree = cKDTree(c_to)
    kk = min(k, m)
    todo = np.arange(len(c_from))
    rounds = 0
    while True:
        hard = []
        step = max(1, _MAP_BLOCK // kk)
        for lo in range(0, len(todo), step):
            rows = todo[lo:lo + step]
            idx, found, ok = _candidates(tree, c_from[rows], n_from[rows], n_to, kk, threshold)
            has = ok.any(axis=1)
            first = ok.argmax(axis=1)
            best[rows[has]] = idx[has, first[has]]
            hard.append(rows[~has & found[:, -1]])
        todo = np.concatenate(hard)
        rounds += 1
        if kk >= m or todo.size == 0:
            return best
        kk = min(kk * 4, m)
        # after k, 4 k and 16 k neighbours, more only while the rest fits in one block
        if rounds >= 3 and todo.size * kk > _MAP_BLOCK:
            break
    best[todo] = _closest_by_normal(c_from[todo], n_from[todo], c_to, n_to, threshold, k)
    return best


def _workers(entries: int) -> int:
    """k-d tree threads for a query of ``entries`` (points x neighbours): all cores for big ones,
    one for small ones (starting the threads costs more than they save)."""
    return -1 if entries >= 1 << 16 else 1


def _candidates(tree, c, n, n_to, kk, threshold):
    """The ``kk`` nearest points of ``tree`` within ``threshold`` of each ``c (q, 3)``: indices
    ``(q, kk)`` (0 where none), found, and compatible (found and facing the same way as ``n``)."""
    d, idx = tree.query(c, k=kk, distance_upper_bound=threshold, workers=_workers(len(c) * kk))
    d, idx = d.reshape(len(c), -1), idx.reshape(len(c), -1)
    found = np.isfinite(d)
    idx = np.where(found, idx, 0)
    ok = found & (np.einsum("qki,qi->qk", n_to[idx], n) > 0)
    return idx, found, ok


def _closest_by_normal(c: np.ndarray, n: np.ndarray, c_to: np.ndarray, n_to: np.ndarray,
                       threshold: float, k: int) -> np.ndarray:
    """Exact closest compatible point (see :func:`closest_compatible`) of each ``c (h, 3)``.

    The points ``c_to`` are sorted by normal into :data:`_NORMAL_BINS` cones around directions
    spread over the sphere, each with its own k-d tree and its half-angle (the largest angle of a
    member's normal from the direction).  For a query whose normal is within 90 degrees of every
    member of a cone (its angle to the direction plus the half-angle below 90 degrees, with a
    margin), the cone's nearest point is compatible: those cones are searched first, one neighbour
    each.  A cone entirely beyond 90 degrees is skipped.  Only the cones the 90-degree boundary
    crosses are searched with growing neighbour counts and the dot-product test, and only closer
    than the best found so far.  The answer is the closest over the cones (equal distances: the
    lower index).  Points with a zero normal (degenerate triangles) are never compatible.
    """
    from scipy.spatial import cKDTree

    h = len(c)
    best = np.full(h, -1, np.int64)
    best_d = np.full(h, np.inf)
    unit_to = np.flatnonzero(np.einsum("ij,ij->i", n_to, n_to) > 0.5)
    queries = np.flatnonzero(np.einsum("ij,ij->i", n, n) > 0.5)
    if unit_to.size == 0 or queries.size == 0:
        return best
    b = _NORMAL_BINS
    i = np.arange(b) + 0.5                              # Fibonacci sphere: evenly spread directions
    z = 1.0 - 2.0 * i / b
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    D = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    bin_of = np.empty(len(unit_to), np.int64)            # the closest direction of each point's normal
    cos_of = np.empty(len(unit_to))
    step = max(1, _MAP_BLOCK // b)
    for lo in range(0, len(unit_to), step):             # (points, directions) a block at a time
        cos_to = n_to[unit_to[lo:lo + step]] @ D.T
        j = cos_to.argmax(axis=1)
        bin_of[lo:lo + step] = j
        cos_of[lo:lo + step] = cos_to[np.arange(len(j)), j]
    del cos_to
    half = np.zeros(b)
    np.maximum.at(half, bin_of, np.arccos(np.clip(cos_of, -1.0, 1.0)))
    margin = 1e-6
    order = np.argsort(bin_of, kind="stable")
    starts = np.searchsorted(bin_of[order], np.arange(b + 1))
    alpha = np.arccos(np.clip(n[queries] @ D.T, -1.0, 1.0))   # (h', b) query angle to each direction
    bins = []
    for j in range(b):
        members = unit_to[order[starts[j]:starts[j + 1]]]
        near = alpha[:, j] - half[j] <= np.pi / 2 + margin       # some member may face the query's way
        if members.size == 0 or not near.any():
            continue
        every = alpha[:, j] + half[j] < np.pi / 2 - margin         # every member faces its way
        bins.append((members, cKDTree(c_to[members]), queries[near & every], queries[near & ~every]))
    for members, tree, q, _ in bins:                   # cones facing the query's way: the nearest
        if q.size:
            d, idx = tree.query(c[q], k=1, distance_upper_bound=threshold, workers=_workers(len(q)))
            d, idx = np.asarray(d).reshape(-1, 1), np.asarray(idx).reshape(-1, 1)
            found = np.isfinite(d)
            _keep_closer(best, best_d, q, d, np.where(found, idx, 0), found, members)
    for members, tree, _, todo in bins:                # cones the boundary crosses: test normals
        kk = min(k, members.size)
        while todo.size:
            todo = todo[np.argsort(best_d[todo], kind="stable")]
            more = []
            step = max(1, _MAP_BLOCK // kk)
            for lo in range(0, todo.size, step):
                rows = todo[lo:lo + step]
                bound = min(threshold, float(best_d[rows].max()))
                d, idx = tree.query(c[rows], k=kk, distance_upper_bound=bound, workers=_workers(len(rows) * kk))
                d, idx = d.reshape(len(rows), -1), idx.reshape(len(rows), -1)
                found = d <= np.minimum(best_d[rows], threshold)[:, None]    # could still win
                idx = np.where(found, idx, 0)
                ok = found & (np.einsum("qki,qi->qk", n_to[members[idx]], n[rows]) > 0)
                more.append(rows[~ok.any(axis=1) & found[:, -1]])
                _keep_closer(best, best_d, rows, d, idx, ok, members)
            if kk >= members.size:
                break
            todo = np.concatenate(more)
            kk = min(kk * 4, members.size)
    return best


def _keep_closer(best, best_d, rows, d, idx, ok, members):
    """Update ``best``/``best_d`` at ``rows`` with each row's first compatible candidate (columns
    sorted by distance) where it is closer, or as close with a lower index."""
    has = ok.any(axis=1)
    first = ok.argmax(axis=1)
    r = rows[has]
    dist = d[has, first[has]]
    cand = members[idx[has, first[has]]]
    better = (dist < best_d[r]) | ((dist == best_d[r]) & (cand < best[r]))
    best[r[better]] = cand[better]
    best_d[r[better]] = dist[better]


def unmatched_regions(source, target, pairs: np.ndarray) -> dict[str, list[Region]]:
    """``{"source": [...], "target": [...]}``: each mesh's connected regions of triangles that no pair
    of ``pairs (k, 2)`` names (non-degenerate ones), largest first, named by their place in that
    mesh's bounding box (:func:`dtviewer.core.regions.regions`)."""
    src, tgt = as_mesh(source, "source"), as_mesh(target, "target")
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    return {side: regions(mesh.vertices, mesh.faces, unmatched_faces(mesh.vertices, mesh.faces, P[:, col]))
            for side, mesh, col in (("source", src, 0), ("target", tgt, 1))}


def partial_map_report(source, target, pairs: np.ndarray, found: dict | None = None) -> dict:
    """Report fields saying whether (and where) the map is partial.

    For ``side`` in source, target: ``<side>_unmatched`` (fraction of the
    mesh's triangles no pair names, degenerate ones aside),
    ``<side>_unmatched_area`` (fraction of its area), ``<side>_unmatched_regions``
    (the :data:`REPORT_REGIONS` largest connected regions, each ``name``,
    ``triangles``, ``share``, ``area_share``, ``center``) and
    ``<side>_unmatched_region_count`` (all of them).  ``found``: the result of
    :func:`unmatched_regions`, if already computed.
    """
    found = found if found is not None else unmatched_regions(source, target, pairs)
    out: dict = {}
    for side, regs in found.items():
        out[f"{side}_unmatched"] = float(sum(r.share for r in regs))
        out[f"{side}_unmatched_area"] = float(sum(r.area_share for r in regs))
        out[f"{side}_unmatched_regions"] = [r.to_dict() for r in regs[:REPORT_REGIONS]]
        out[f"{side}_unmatched_region_count"] = len(regs)
    return out


def quality_report(source, target, markers: Markers, deformed: np.ndarray, pairs: np.ndarray,
                   surface: dict | None = None) -> dict:
    """Quality figures of a correspondence (``deformed (n_s, 3)`` in the target's frame).

    Keys: ``source_coverage``, ``target_coverage`` (fraction 0..1 of each mesh's
    triangles appearing in ``pairs``); ``mean_distance_pct``,
    ``p95_distance_pct``, ``max_distance_pct`` (distance of the deformed
    source's vertices to the target surface, % of the target's bounding-box
    diagonal); ``marker_residual_max`` (largest marker distance, target units)
    and ``marker_residual_max_pct``; ``flipped`` (deformed source triangles
    whose normal points away, more than 90 degrees, from the target surface
    normal at the point closest to their centroid); ``pairs`` (size of M); and
    the partial-map fields of :func:`partial_map_report` (unmatched share and
    regions of each mesh).  ``surface``: the result of :func:`surface_report`
    when already computed (the correspondence does it with its own closest-point
    structure).
    """
    src, tgt = as_mesh(source, "source"), as_mesh(target, "target")
    X = np.asarray(deformed, np.float64)
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    diag = bbox_diagonal(surface_points(tgt)) or 1.0
    if surface is None:
        surface = surface_report(SurfaceQuery(tgt.vertices, tgt.faces), X, src.faces, X, diag)
    mk = markers.pairs if isinstance(markers, Markers) else np.asarray(markers).reshape(-1, 2)
    resid = np.linalg.norm(X[mk[:, 0]] - tgt.vertices[mk[:, 1]], axis=1) if len(mk) else np.zeros(1)
    return {
        "pairs": int(len(P)),
        "source_coverage": float(len(np.unique(P[:, 0])) / max(src.n_faces, 1)),
        "target_coverage": float(len(np.unique(P[:, 1])) / max(tgt.n_faces, 1)),
        **surface,
        "marker_residual_max": float(resid.max()),
        "marker_residual_max_pct": float(resid.max() / diag * 100.0),
        **partial_map_report(src, tgt, P),
    }


def surface_report(query: SurfaceQuery, points: np.ndarray, faces: np.ndarray, deformed: np.ndarray,
                   diag: float, scale: float = 1.0) -> dict:
    """The distance and flip fields of :func:`quality_report`: ``mean_distance_pct``,
    ``p95_distance_pct``, ``max_distance_pct``, ``distance_certified``, ``flipped``.

    ``query``: the target surface in some frame; ``points (n_s, 3)``: the deformed source in that
    frame, ``faces (m_s, 3)`` its triangles; ``deformed (n_s, 3)``: the same in the target's frame
    (which triangles are degenerate); ``diag``: the target's bounding-box diagonal in its own frame;
    ``scale``: the frame's size relative to the target's (a similarity of that scale maps the
    target into it).
    """
    return run(_surface_report_steps(query, points, faces, deformed, diag, scale))


def _surface_report_steps(query, points, faces, deformed, diag, scale=1.0):
    """:func:`surface_report` as a generator: yields (``None``) between the distances of the
    vertices and the flip test of the triangles."""
    X = np.asarray(points, np.float64)
    used = np.unique(faces)
    res = query.query(X[used], k=16, max_candidates=64)
    d = res.distances / scale / diag * 100.0
    yield
    good = ~degenerate_faces(deformed, faces)
    cen = X[faces[good]].mean(axis=1)
    rc = query.query(cen, k=8, max_candidates=8)
    flipped = int((np.einsum("ij,ij->i", face_normals(X, faces)[good], query.normals[rc.faces]) < 0).sum())
    return {
        "mean_distance_pct": float(d.mean()),
        "p95_distance_pct": float(np.percentile(d, 95)),
        "max_distance_pct": float(d.max()),
        "distance_certified": float(res.certified.mean()),
        "flipped": flipped,
    }


# ---------------------------------------------------------------------------
# the solve


def source_size(vertices: np.ndarray) -> float:
    """Rotation-invariant size of a point set: 3 x the RMS distance of the points from their centroid
    (close to the bounding-box diagonal for compact shapes: 3.2 x for the paper's horse, 2.8 x for
    its camel)."""
    V = np.asarray(vertices, np.float64)
    return 3.0 * float(np.sqrt(np.mean(np.sum((V - V.mean(axis=0)) ** 2, axis=1)))) if len(V) else 0.0


def _check_inputs(source: Mesh, target: Mesh, markers: Markers) -> None:
    if not isinstance(markers, Markers):
        markers = Markers(np.asarray(markers))
    markers.validate(source, target, "markers")
    if len(markers) < 3:
        raise MarkerError(f"markers: {len(markers)} marker pair(s) given; the alignment needs at least 3 "
                          "(not collinear): add markers.")


def _check_welded_markers(ms_file: np.ndarray, ms: np.ndarray, mt: np.ndarray) -> None:
    """Markers on copies of one welded source vertex (``ms_file`` file indices, ``ms`` welded) must
    name one target vertex: the solve holds that vertex at one place."""
    order = np.lexsort((np.arange(len(ms)), ms))
    a, b = order[:-1], order[1:]
    bad = np.flatnonzero((ms[a] == ms[b]) & (mt[a] != mt[b]))
    if bad.size:
        i, j = a[bad[0]], b[bad[0]]
        raise MarkerError(
            f"markers: source vertices {int(ms_file[i])} and {int(ms_file[j])} sit at one position (a mesh "
            f"cut at a seam: they are one vertex in the solve) but are marked to different target vertices "
            f"{int(mt[i])} and {int(mt[j])}; keep one of the two markers")


#: triangles or adjacent pairs whose local blocks :func:`_assemble` makes at a time (bounds its temporaries)
_BLOCK_CHUNK = 1 << 18


def _assemble(G: np.ndarray, cols: np.ndarray, adj: np.ndarray, code: np.ndarray, n_free: int, n_fixed: int,
              diagonal: np.ndarray, w_smooth: float, w_identity: float, lower: bool):
    """The normal matrix ``K = w_S (D A)^T (D A) + w_I A^T A + diag`` from its local blocks, with the
    fixed unknowns eliminated: ``(K_ff, K_fc)``, ``K_ff`` the free block's upper triangle as CSC
    (with ``lower``: its lower triangle, the form CHOLMOD reads), ``K_fc`` the (free rows, fixed
    columns) block as CSR; one COO -> compressed conversion each.

    ``G (m, 4, 3)``: each triangle's frame coefficients (``T_t = X_t G_t`` for its four unknowns
    ``cols (m, 4)``); ``adj (p, 2)``: its edge-adjacent pairs; ``code (N,)``: an unknown's free
    index, or ``-1 - j`` for the ``j``-th fixed unknown; ``diagonal (n_free,)``: added to the free
    diagonal.  ``A^T A`` puts ``B_t = G_t G_t^T`` on each triangle's unknowns; ``(D A)^T (D A)``
    puts, per adjacent pair ``(i, j)``, ``B_i`` and ``B_j`` on theirs and ``-G_i G_j^T`` on the (i's
    unknowns, j's unknowns) block and its transpose.  So a triangle's block weighs ``w_S deg_t +
    w_I`` (``deg_t``: its adjacent pairs) and a pair's ``-w_S``.  Only the upper triangle of each
    symmetric contribution is made.  Entries summing to exactly zero are dropped, as the sparse
    products did.
    """
    m, p = len(G), len(adj)
    ia, ib = np.triu_indices(4)
    size = len(ia) * m + 16 * p + n_free
    itype = np.int32 if max(n_free, n_fixed, size) < 2 ** 31 - 1 else np.int64
    rows, columns, values = np.empty(size, itype), np.empty(size, itype), np.empty(size, np.float64)
    fc_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    at = 0

    def put(a, b, v):
        nonlocal at
        a, b, v = a.ravel(), b.ravel(), v.ravel()
        free = (a >= 0) & (b >= 0)
        af, bf = a[free], b[free]
        k = len(af)
        lo, hi = np.minimum(af, bf), np.maximum(af, bf)
        rows[at:at + k], columns[at:at + k] = (hi, lo) if lower else (lo, hi)
        values[at:at + k] = v[free]
        at += k
        for x, y in ((a, b), (b, a)):                  # one end free, the other fixed
            s = (x >= 0) & (y < 0)
            if s.any():
                fc_parts.append((x[s], -1 - y[s], v[s]))

    weight = w_smooth * np.bincount(adj.ravel(), minlength=m) + w_identity
    for lo in range(0, m, _BLOCK_CHUNK):
        g = G[lo:lo + _BLOCK_CHUNK]
        B = np.matmul(g, g.transpose(0, 2, 1))
        B *= weight[lo:lo + _BLOCK_CHUNK, None, None]
        c = code[cols[lo:lo + _BLOCK_CHUNK]]
        put(c[:, ia], c[:, ib], B[:, ia, ib])
    for lo in range(0, p, _BLOCK_CHUNK):
        i, j = adj[lo:lo + _BLOCK_CHUNK, 0], adj[lo:lo + _BLOCK_CHUNK, 1]
        C = np.matmul(G[i], G[j].transpose(0, 2, 1))
        C *= -w_smooth
        a = np.broadcast_to(code[cols[i]][:, :, None], C.shape)
        b = np.broadcast_to(code[cols[j]][:, None, :], C.shape)
        C[a == b] *= 2.0                                # a shared unknown: the block and its transpose
        put(a, b, C)
    d = np.flatnonzero(diagonal)
    put(d, d, diagonal[d])
    K = sp.csc_matrix((values[:at], (rows[:at], columns[:at])), shape=(n_free, n_free))
    del rows, columns, values
    K.sum_duplicates()
    K.eliminate_zeros()
    if fc_parts:
        fr, fc, fv = (np.concatenate(x) for x in zip(*fc_parts))
    else:
        fr = fc = np.zeros(0, np.int64)
        fv = np.zeros(0)
    K_fc = sp.csr_matrix((fv, (fr, fc)), shape=(n_free, n_fixed))
    K_fc.sum_duplicates()
    K_fc.eliminate_zeros()
    return K, K_fc


class _System:
    """The fixed part of the normal equations, in the work frame.

    Unknown columns: ``n`` source vertices then ``ma`` fourth vertices (active,
    i.e. non-degenerate, triangles only); ``free`` are the unknowns, ``fixed``
    the eliminated vertices (markers, plus vertices in no active triangle).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, fixed: np.ndarray, params: CorrespondenceParams):
        n = len(V)
        active = np.flatnonzero(~degenerate_faces(V, F))
        Fa = F[active]
        ma = len(Fa)
        N = n + ma
        G = frame_operator_coefficients(inverse_frames(frames(V, Fa)))      # (ma, 4, 3)
        cols = np.concatenate([Fa, (n + np.arange(ma))[:, None]], axis=1)   # (ma, 4)
        adj = edge_adjacent_pairs(Fa)
        self.G, self.cols, self.adj = G, cols, adj
        # vertices in no active triangle have no equation: fix them
        in_face = np.zeros(n, bool)
        in_face[Fa.ravel()] = True
        fixed = np.unique(np.concatenate([np.asarray(fixed, np.int64), np.flatnonzero(~in_face)]))
        is_fixed = np.zeros(N, bool)
        is_fixed[fixed] = True
        # components without a fixed vertex: vanishing pull to fix their translation
        adjV = sp.csr_matrix((np.ones(2 * ma), (np.repeat(Fa[:, 0], 2), Fa[:, 1:].ravel())), shape=(n, n))
        _, labels = connected_components(adjV, directed=False)
        anchored = np.zeros(labels.max() + 1, bool)
        anchored[labels[fixed]] = True
        gauge = np.zeros(N)
        gauge[:n] = np.where(anchored[labels] | ~in_face, 0.0, _GAUGE_WEIGHT)
        self.gauge = gauge
        # w_I A^T C_I, C_I the identity gradients: each triangle's coefficients summed per unknown
        flat = cols.ravel()
        b_identity = np.empty((N, 3))
        for d in range(3):
            b_identity[:, d] = np.bincount(flat, weights=G[:, :, d].ravel(), minlength=N)
        self.b_identity = params.w_identity * b_identity                     # (N, 3)
        free = np.flatnonzero(~is_fixed)
        nf = len(free)
        self.n, self.ma, self.N = n, ma, N
        self.free, self.fixed = free, fixed
        self.backend = params.backend
        #: CHOLMOD's ordering (Factor's ``ordering``); :func:`_solve_schedule` picks AMD for the few
        #: full-mesh solves after the decimated schedule, where METIS's long analysis does not pay off
        self.ordering = "default"
        code = np.empty(N, np.int64)
        code[free] = np.arange(nf)
        code[fixed] = -1 - np.arange(len(fixed))
        self.lower = self._reads_lower()
        self.matrix, self.K_fc = _assemble(G, cols, adj, code, nf, len(fixed), gauge[free],
                                           params.w_smooth, params.w_identity, self.lower)
        self.free_vertex = free < n                                          # (nf,)
        # data slot of each free vertex's diagonal entry: first of its column in the lower
        # triangle, last in the upper (canonical CSC: sorted rows)
        ptr = self.matrix.indptr
        slot = ptr[:-1] if self.lower else ptr[1:] - 1
        self.diag_pos = np.asarray(slot[self.free_vertex], np.int64)
        self.free_vertices = free[self.free_vertex]
        self._ldl = None
        self._factor = None
        self.factor_seconds = 0.0
        self.factorizations = 0

    def _reads_lower(self) -> bool:
        """True when :meth:`factor` will use CHOLMOD, which reads the lower triangle."""
        return self.backend in ("auto", "cholmod") and cholmod_available() and not (
            self.backend == "auto" and len(self.free) < _CHOLMOD_MIN_UNKNOWNS)

    def _with_diagonal(self, w_c: np.ndarray) -> sp.csc_matrix:
        """The stored triangle of ``K_ff`` with ``w_c`` added on the free vertices' diagonal (new
        values, the stored pattern arrays shared)."""
        M = self.matrix
        data = M.data.copy()
        data[self.diag_pos] += w_c
        return sp.csc_matrix((data, M.indices, M.indptr), shape=M.shape, copy=False)

    def factor(self, w_c: np.ndarray):
        """Factor ``K_ff + diag(w_c)`` with ``w_c (n_free_vertices,)`` added on the vertex diagonal.

        The sparsity never changes, so the symbolic analysis is done once and every later
        factorization is numeric only.  Backend ``"auto"``: QDLDL for small systems (fewer than
        ``_CHOLMOD_MIN_UNKNOWNS`` unknowns, where its simplicial factorization is faster), else
        CHOLMOD's supernodal factorization (scikit-sparse, the ``[fast]`` extra) when installed.  ``"cholmod"`` and
        ``"qdldl"`` ask for one of them; any other name goes to
        :class:`dtviewer.core.linalg.Factor` with a full factorization each time.
        """
        t0 = time.perf_counter()
        M = self._with_diagonal(w_c)
        backend = self.backend
        if backend == "auto" and len(self.free) < _CHOLMOD_MIN_UNKNOWNS:
            backend = "qdldl"
        if backend in ("auto", "cholmod"):
            if cholmod_available():
                # CHOLMOD reads the lower triangle, the same pattern every time, so the analysis of
                # the first call is reused
                lower = M if self.lower else M.T.tocsc()
                if self._factor is None:
                    # (a big system's ordering kept per pattern, dtviewer.core.ordering_cache: the
                    # same source and markers solve again without CHOLMOD's analysis of it)
                    self._factor = Factor(lower, "cholmod", lower=True, supernodal=True, ordering=self.ordering,
                                          cache=len(self.free) >= linalg.ORDERED_FROM)
                else:
                    self._factor.refactor(lower)
                fac = self._factor
            elif backend == "cholmod":
                raise CorrespondenceError("backend 'cholmod' requested but scikit-sparse is not installed "
                                          "(pip install 'dtviewer[fast]'), use 'auto'")
            else:
                backend = "qdldl"
        if backend == "qdldl":
            try:
                import qdldl
            except ImportError:
                raise CorrespondenceError("backend 'qdldl' requested but the qdldl package is not "
                                          "installed (pip install qdldl), use 'auto'") from None
            if self._ldl is None:                 # the upper triangle (self.lower is CHOLMOD's only)
                self._ldl = qdldl.Solver(M, upper=True)
            else:
                self._ldl.update(M, upper=True)
            fac = _Columns(self._ldl)
        elif backend not in ("auto", "cholmod"):
            fac = Factor(M + sp.triu(M, 1).T, backend)
        self.factor_seconds += time.perf_counter() - t0
        self.factorizations += 1
        return fac

    def estimate_seconds(self, first: bool) -> float:
        """Rough wall time of the next :meth:`factor` (for progress messages): the supernodal
        estimate when CHOLMOD factorizes, 0 for the small systems QDLDL takes."""
        if not self.lower:                        # not CHOLMOD's
            return 0.0
        return estimate_supernodal_seconds(len(self.free), first=first and self._factor is None)

    def solve(self, X: np.ndarray, w_c: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """New unknowns: ``X (N, 3)`` holds the fixed values; ``w_c`` per free vertex and their
        ``targets (n_free_vertices, 3)`` (closest points; ignored where ``w_c == 0``)."""
        fac = self.factor(w_c)
        b = self.b_identity[self.free] - self.K_fc @ X[self.fixed]
        b[self.free_vertex] += w_c[:, None] * targets
        out = X.copy()
        out[self.free] = fac.solve(b)
        return out

    def gradients(self, X: np.ndarray) -> np.ndarray:
        """Deformation gradients ``T (ma, 3, 3)`` of unknowns ``X (N, 3)``: ``T_t = X_t G_t``."""
        return np.matmul(X[self.cols].transpose(0, 2, 1), self.G)

    def energies(self, X: np.ndarray) -> tuple[float, float]:
        """``(E_S, E_I)`` of unknowns ``X (N, 3)``: ``sum ||T_i - T_j||^2`` over adjacent pairs and
        ``sum ||T_t - I||^2``."""
        T = self.gradients(X)
        e_s = 0.0
        for lo in range(0, len(self.adj), _BLOCK_CHUNK):
            P = self.adj[lo:lo + _BLOCK_CHUNK]
            e_s += float(np.sum((T[P[:, 0]] - T[P[:, 1]]) ** 2))
        T -= np.eye(3)
        return e_s, float(np.sum(T * T))


class _Columns:
    """Multi-column solve over a one-column solver."""

    def __init__(self, solver) -> None:
        self._solver = solver

    def solve(self, B: np.ndarray) -> np.ndarray:
        B = np.asarray(B, np.float64)
        return np.stack([self._solver.solve(np.ascontiguousarray(B[:, j])) for j in range(B.shape[1])], 1)


def _schedule(params) -> list[float]:
    """The closest-point weights solved one after the other: each ``w_closest`` ``iterations`` times."""
    return [w for w in params.w_closest for _ in range(params.iterations)]


def _solve_schedule(V, F, ms, Vt, tgt, mt, params, done, total, steps, show, *, start=None,
                    schedule=None, surface=None, first_step=1, prefix="", marker_positions=None):
    """Deform the source ``(V (n, 3), F (m, 3))`` (work frame) onto the target ``Vt`` (work frame,
    faces ``tgt.faces``) with markers ``ms -> mt``: a generator of progress returning
    ``(X (N, 3) unknowns, done, surface, energy, solve statistics)``.

    ``start=None``: the markers-only solve, then ``params.w_closest`` (each ``params.iterations``
    times).  Else ``start (n, 3)`` is the current deformed source and ``schedule`` the weights
    solved from it.  ``show(Y (n, 3))``: the progress reports' ``"vertices"`` (None: left out).
    ``surface``: the target's :class:`SurfaceQuery`, when one exists.  ``marker_positions
    (len(ms), 3)``: where the markers are held (default ``Vt[mt]``).
    """
    def data(**kw):
        out = {"steps": steps, "iteration": 0, "energy": float("nan"), **kw}
        if "vertices" in out:
            out["vertices"] = show(out["vertices"])
            if out["vertices"] is None:
                del out["vertices"]
        return out

    system = _System(V, F, ms, params)
    if start is not None and len(schedule) <= FEW_FACTORIZATIONS:
        system.ordering = "amd"
    X = np.zeros((system.n + system.ma, 3))
    X[: system.n] = V if start is None else start
    X[ms] = Vt[mt] if marker_positions is None else marker_positions
    if surface is None:
        done += 1
        yield Progress("markers", done, total, f"{prefix}closest-point search structure of the target "
                       f"({tgt.n_faces:,} triangles)", data(step=0, vertices=X[: system.n]))
        surface = SurfaceQuery(Vt, tgt.faces)
    # each factorization is one call into CHOLMOD (it holds the interpreter lock until it returns:
    # no progress, no cancel inside), so say how long it may take before a long one
    def note(first: bool) -> tuple[float, str]:
        estimate = system.estimate_seconds(first=first)
        if first:
            text = (f"factorizing {len(system.free):,} unknowns (estimated {estimate:.0f} s; {LONG_CALL})"
                    if estimate >= 2 else
                    f"factorizing {len(system.free):,} unknowns")
        else:
            text = f"refactorizing (estimated {estimate:.0f} s)"
        return estimate, text

    energy = float("nan")
    if start is None:
        estimate, text = note(first=True)
        yield Progress("markers", done, total, prefix + text,
                       data(step=0, estimated_seconds=estimate, vertices=X[: system.n]))
        n_fv = len(system.free_vertices)
        X = system.solve(X, np.zeros(n_fv), np.zeros((n_fv, 3)))
        e_s, e_i = system.energies(X)
        energy = params.w_smooth * e_s + params.w_identity * e_i
        done += 1
        yield Progress("markers", done, total, f"{prefix}markers only: energy {energy:.4g}",
                       data(step=0, energy=energy, vertices=X[: system.n]))
        schedule = _schedule(params)
        labels = [(step, it, f"w_C {w:g} ({step}/{len(params.w_closest)})")
                  for step, w in enumerate(params.w_closest, start=1) for it in range(1, params.iterations + 1)]
    else:
        labels = [(first_step + k, k + 1, f"w_C {w:g} (full mesh {k + 1}/{len(schedule)})")
                  for k, w in enumerate(schedule)]

    fv = system.free_vertices
    for w_c, (step, it, label) in zip(schedule, labels):
        Y = X[: system.n]
        normals = vertex_normals(Y, F)[fv]
        res = surface.query(Y[fv], normals, k=params.candidates, max_candidates=params.candidates)
        w = np.where(res.valid, w_c, 0.0)
        estimate, text = note(first=system.factorizations == 0)
        if estimate >= 1:        # a long factorization follows: report (and let a cancel act) first
            yield Progress("closest", done, total,
                           f"{prefix}{label}: closest points found, {res.valid.mean() * 100:.1f}% valid; {text}",
                           data(step=step, iteration=it, w_closest=w_c, valid_fraction=float(res.valid.mean()),
                                estimated_seconds=estimate))
        X = system.solve(X, w, res.points)
        e_s, e_i = system.energies(X)
        e_c = float(np.sum(res.valid * np.sum((X[fv] - res.points) ** 2, axis=1)))
        energy = params.w_smooth * e_s + params.w_identity * e_i + w_c * e_c
        done += 1
        yield Progress("closest", done, total, f"{prefix}{label}: {res.valid.mean() * 100:.1f}% valid",
                       data(step=step, iteration=it, energy=energy, w_closest=w_c,
                            valid_fraction=float(res.valid.mean()), vertices=X[: system.n]))
    stats = {"factorizations": system.factorizations, "factor_seconds": system.factor_seconds,
             "unknowns": int(len(system.free))}
    return X, done, surface, energy, stats


def _decimated_fit(Vs, F, ms, Vt, tgt, mt, params, done, total, steps, show):
    """The schedule on a decimated copy of the source ``(Vs (n, 3), F)`` (work frame), carried to the
    full source, then ``params.fine_iterations`` last solves on it: a generator of progress
    returning ``(Y (n, 3) the deformed source, done, surface, energy, solve statistics)``.
    Arguments as :func:`_solve_schedule`'s."""
    full = _schedule(params)
    fine = min(params.fine_iterations, len(full))
    yield Progress("markers", done, total, f"decimating the {len(F):,}-triangle source to about "
                   f"{params.coarse_triangles:,} triangles for the closest-point schedule",
                   {"step": 0, "steps": steps, "iteration": 0, "energy": float("nan")})
    Vc, Fc = decimate(Vs, F, params.coarse_triangles)
    # each marker takes the nearest decimated vertex facing its way; two markers there: the first one
    normals = vertex_normals(Vs, F)
    mc_all = nearest_vertices(Vs[ms], Vc, normals[ms], vertex_normals(Vc, Fc))
    _, first = np.unique(mc_all, return_index=True)
    first = np.sort(first)
    mc = mc_all[first]
    # the decimated vertex is held where the marker's target would put it: the target marker moved
    # by the vertex's offset from the marker (holding the vertex on the target marker itself slid
    # the whole decimated fit by that offset, up to a dozen of the full mesh's edges)
    held = Vt[mt[first]] + (Vc[mc] - Vs[ms[first]])
    done += 1
    Xc, done, surface, energy, coarse_stats = yield from _solve_schedule(
        Vc, Fc, mc, Vt, tgt, mt[first], params, done, total, steps, lambda Y: None, prefix="decimated source: ",
        marker_positions=held)
    Y = carry(Vs, Vc, Fc, Xc[: len(Vc)], normals)
    Y[ms] = Vt[mt]
    del Xc
    done += 1
    yield Progress("markers", done, total, f"carried the decimated fit ({len(Fc):,} triangles) to the full source",
                   {"step": len(params.w_closest), "steps": steps, "iteration": params.iterations,
                    "energy": energy, "vertices": show(Y)})
    if fine:
        schedule = full[-fine:]
        X, done, surface, energy, stats = yield from _solve_schedule(
            Vs, F, ms, Vt, tgt, mt, params, done, total, steps, show, start=Y, schedule=schedule,
            surface=surface, first_step=len(params.w_closest) + 1, prefix="full source: ")
        Y = X[: len(Vs)].copy()
        del X
    else:                                         # the carried fit as it is: the decimated solve's figures
        stats = dict(coarse_stats)
    stats["coarse"] = {"triangles": int(len(Fc)), "vertices": int(len(Vc)), "markers": int(len(mc)),
                       "fine_iterations": fine, **coarse_stats}
    stats["schedule"] = f"{len(full)} steps on {len(Fc):,} triangles + {fine} on the full mesh"
    return Y, done, surface, energy, stats


def correspond_iter(source, target, markers: Markers, params: CorrespondenceParams | None = None
                    ) -> Generator[Progress, None, Correspondence]:
    """Compute the triangle map, yielding progress; the :class:`Correspondence` is the return value.

    Yields ``Progress(phase, done, total, message, data)`` with phase ``"align"``,
    ``"markers"``, ``"closest"`` (one per iteration) or ``"map"`` and ``data =
    {"step", "steps", "iteration", "energy", "vertices" (n_s, 3) current deformed source in the
    target's frame}`` ("vertices" where there is a new one: not in the map phase's reports nor in
    the decimated schedule's, whose mesh is not the source's).  Cancel by no longer iterating
    (``.close()``): no work happens between yields.

    A source of more than ``params.coarse_above`` triangles (after welding) runs the markers-only
    phase and the closest-point schedule on a decimated copy of about ``params.coarse_triangles``
    triangles (:mod:`dtviewer.core.coarse`), carries that deformation to the full source and
    runs ``params.fine_iterations`` solves of the last step on the full mesh; the report's
    ``"coarse"`` entry says so.

    Parameters
    ----------
    source, target : Mesh or (vertices, faces): the two reference meshes
    markers : :class:`Markers` (source vertex, target vertex) pairs, at least 3, not collinear
    params : :class:`CorrespondenceParams` (defaults when None)
    """
    params = (params or CorrespondenceParams()).validate()
    src, tgt = as_mesh(source, "source"), as_mesh(target, "target")
    if not isinstance(markers, Markers):
        markers = Markers(np.asarray(markers))
    _check_inputs(src, tgt, markers)
    file_src = src
    # a source cut at seams deforms as one surface: coincident vertices are one unknown (the
    # smoothness term crosses the seam), every reported position is copied back to each copy
    src_weld = weld(src.vertices)
    ms, mt = markers.source, markers.target
    if src_weld is None:
        def expand(Y):
            return Y
    else:
        src = Mesh(src.vertices[src_weld.keep], src_weld.faces(src.faces), name=src.name, path=src.path)
        ms_file, ms = ms, src_weld.inverse[ms]
        _check_welded_markers(ms_file, ms, mt)

        def expand(Y):
            return src_weld.expand(Y)
    # faces wound against their neighbours would fail every normal test (closest valid points, the
    # map's facing): each connected component is wound consistently for the solve, the files' faces
    # stay as they are (triangles keep their index, so the map is the files')
    file_tgt = tgt
    (src, src_rewound), (tgt, tgt_rewound) = _wound(src, "source"), _wound(tgt, "target")
    big = _big_source(src.n_faces, params)
    coarse = big and decimation_available()
    n_steps = len(_schedule(params))
    fine = min(params.fine_iterations, n_steps) if coarse else 0
    steps = len(params.w_closest) + fine          # the progress reports' "step" counts w_C steps
    total = 5 + n_steps + fine + (2 if coarse else 0)
    t_start = time.perf_counter()
    check_memory(estimate_correspondence_bytes(src.n_vertices, src.n_faces, tgt.n_vertices, tgt.n_faces),
                 f"the correspondence of a {src.n_faces:,}-triangle source and a {tgt.n_faces:,}-triangle target")

    # 1. alignment: target onto source, then the work frame (source diagonal 1)
    try:
        sim = fit_similarity(tgt.vertices[mt], src.vertices[ms])
    except ValueError as exc:
        raise MarkerError(f"markers: {exc}") from None
    # turned (Z-up vs Y-up: the transfer carries the deformation so) or mirrored (a reflection fits
    # the markers far better than any rotation: the fit below cannot be right)
    orientation = orientation_of(src.vertices[ms], tgt.vertices[mt])
    unrelated = unrelated_text(src.vertices[ms], tgt.vertices[mt])
    # said of the marker file when it is known ("subtract 1 from every index in the file": the
    # markers', never the target mesh's), else of the target
    said_of = getattr(markers, "path", None) or tgt.path or tgt.name
    one_based = None
    if unrelated is not None:
        warnings.warn(f"{said_of}: {unrelated}", MarkerWarning, stacklevel=2)
    else:
        one_based = one_based_text(as_mesh(source, "source").vertices, file_tgt.vertices, markers.pairs)
        if one_based is not None:
            warnings.warn(f"{said_of}: {one_based}", MarkerWarning, stacklevel=2)
    if orientation.kind == "mirrored":
        warnings.warn(f"{tgt.path or tgt.name}: {orientation.message()}", OrientationWarning, stacklevel=2)
    s_surface = surface_points(src)              # a vertex no face uses is not measured
    s_center = s_surface.mean(axis=0)
    s_diag = (source_size(s_surface) or 1.0) / params.frame_size
    t_diag = bbox_diagonal(surface_points(tgt))
    normalize = Similarity(1.0 / s_diag, np.eye(3), -s_center / s_diag)
    to_work = Similarity(sim.scale / s_diag, sim.rotation, (sim.translation - s_center) / s_diag)
    from_work = to_work.inverse()
    Vs = normalize.apply(src.vertices)
    Vt = to_work.apply(tgt.vertices)
    hint = "; a source this big fits faster on a decimated copy: pip install 'dtviewer[fast]'" if big and not coarse else ""
    yield Progress("align", 1, total, f"aligned target to source (scale {sim.scale:.4g}){hint}",
                   {"step": 0, "steps": steps, "iteration": 0, "energy": float("nan"),
                    "vertices": expand(from_work.apply(Vs))})
    done = 1

    if coarse:
        Y, done, surface, energy, solve_stats = yield from _decimated_fit(
            Vs, src.faces, ms, Vt, tgt, mt, params, done, total, steps, lambda Y: expand(from_work.apply(Y)))
    else:
        X, done, surface, energy, solve_stats = yield from _solve_schedule(
            Vs, src.faces, ms, Vt, tgt, mt, params, done, total, steps, lambda Y: expand(from_work.apply(Y)))
        solve_stats["schedule"] = f"{n_steps} steps on the full mesh"
        Y = X[: src.n_vertices]
        del X

    # 4. triangle map (scale-free: in the work frame, threshold relative to the target diagonal)
    threshold = params.map_threshold * t_diag * to_work.scale
    Y = Y.copy()
    deformed = from_work.apply(Y)
    deformed[ms] = tgt.vertices[mt]          # exact in the target's frame (no round-off)
    deformed_solve, deformed = deformed, expand(deformed)
    def halves(work, first: str, second: str):
        """Run a two-part generator, reporting ``first`` before its first part, ``second`` before
        its second; returns its result."""
        data = {"step": len(params.w_closest), "steps": steps, "iteration": params.iterations, "energy": energy}
        yield Progress("map", total - 1, total, first, data)
        next(work)
        yield Progress("map", total - 1, total, second, dict(data))
        return run(work)

    # the report's distances with the loop's closest-point structure (in the work frame), then
    # free it before the map builds its trees
    surface_fields = yield from halves(
        _surface_report_steps(surface, Y, src.faces, deformed_solve, t_diag or 1.0, to_work.scale),
        "quality report: distances to the target", "quality report: flipped triangles")
    del surface
    pairs = yield from halves(_triangle_map_steps(Y, src.faces, Vt, tgt.faces, threshold),
                              "pairing triangles: source to target", "pairing triangles: target to source")
    seconds = time.perf_counter() - t_start
    yield Progress("map", total - 1, total, f"{len(pairs):,} triangle pairs; quality report",
                   {"step": len(params.w_closest), "steps": steps, "iteration": params.iterations, "energy": energy})
    report = quality_report(file_src, tgt, markers, deformed, pairs, surface=surface_fields)
    report["seconds"] = seconds
    report.update(solve_stats)
    # faces wound against their neighbours, treated as turned (see consistent_winding)
    report.update(source_rewound=src_rewound, target_rewound=tgt_rewound)
    # flat, as the rest of the report (Orientation.to_dict has the whole record)
    report.update(orientation=orientation.kind, orientation_turn=describe_rotation(orientation.nearest),
                  orientation_off_deg=orientation.off_deg, orientation_message=orientation.message())
    report["markers_unrelated"] = unrelated       # the markers fit no similarity (None: they do)
    report["markers_one_based"] = one_based       # the markers look 1-based (None: they do not)
    info = params.to_dict()
    info["alignment"] = {"scale": float(sim.scale), "rotation": sim.rotation.tolist(),
                         "translation": sim.translation.tolist()}
    corr = Correspondence(pairs=pairs, deformed=deformed, params=info,
                          source_hash=mesh_hash(file_src.vertices, file_src.faces),
                          target_hash=mesh_hash(file_tgt.vertices, file_tgt.faces),
                          markers_hash=markers_hash(markers), report=report)
    yield Progress("map", total, total, f"{len(pairs)} triangle pairs",
                   {"step": len(params.w_closest), "steps": steps, "iteration": params.iterations, "energy": energy,
                    "vertices": deformed})
    return corr


def correspond(source, target, markers: Markers, params: CorrespondenceParams | None = None,
               callback: Callable[[Progress], object] | None = None) -> Correspondence:
    """One-shot :func:`correspond_iter`; ``callback`` receives every :class:`Progress`."""
    return run(correspond_iter(source, target, markers, params), callback)
