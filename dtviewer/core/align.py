"""Similarity alignment (rotation, uniform scale, translation) from point pairs.

Umeyama's closed form (1991): the least-squares ``s, R, t`` minimizing
``sum ||s R p_i + t - q_i||^2`` with ``R`` a proper rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DtviewerError, DtviewerWarning


class AlignmentError(DtviewerError):
    """The point pairs cannot define an alignment (fewer than 3, collinear or coincident)."""


class OrientationWarning(DtviewerWarning):
    """The target is turned relative to the source by no axis rotation, or mirrored."""


@dataclass(frozen=True)
class Similarity:
    """``x -> scale * R @ x + t``.

    Attributes
    ----------
    scale : float
    rotation : (3, 3) proper rotation
    translation : (3,)
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map ``points (..., 3)``."""
        return self.scale * np.asarray(points) @ self.rotation.T + self.translation

    def apply_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Rotate (no scale, no translation) direction vectors ``(..., 3)``."""
        return np.asarray(vectors) @ self.rotation.T

    def inverse(self) -> "Similarity":
        R = self.rotation.T
        return Similarity(1.0 / self.scale, R, -(R @ self.translation) / self.scale)

    @staticmethod
    def identity() -> "Similarity":
        return Similarity(1.0, np.eye(3), np.zeros(3))


def fit_similarity(src: np.ndarray, dst: np.ndarray, *, allow_scale: bool = True) -> Similarity:
    """Best similarity mapping ``src (k, 3)`` onto ``dst (k, 3)``.

    Needs at least 3 non-collinear pairs; raises :class:`AlignmentError` (a user-facing
    ``ValueError``) otherwise.
    """
    P = np.asarray(src, np.float64)
    Q = np.asarray(dst, np.float64)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"point sets must both be (k, 3), got {P.shape} and {Q.shape}")
    if len(P) < 3:
        raise AlignmentError(f"a similarity alignment needs at least 3 marker pairs, got {len(P)}; "
                         "add markers.")
    mp, mq = P.mean(0), Q.mean(0)
    Pc, Qc = P - mp, Q - mq
    var_p = (Pc ** 2).sum() / len(P)
    cov = Qc.T @ Pc / len(P)
    U, D, Vt = np.linalg.svd(cov)
    if D[1] <= 1e-12 * max(D[0], 1e-300):
        raise AlignmentError("the markers are collinear (or coincide): a 3-D alignment is undefined; "
                         "add markers off the line.")
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    scale = float(np.trace(np.diag(D) @ S) / var_p) if allow_scale else 1.0
    t = mq - scale * R @ mp
    return Similarity(scale, R, t)


# ---------------------------------------------------------------------------
# orientation: are the two meshes turned (or mirrored) relative to each other?

#: an alignment rotation within this angle of one of the 24 axis rotations (the cube's rotations:
#: a quarter, half or third turn about the axes and diagonals) is taken as that axis rotation.
#: Two characters in one orientation differ by a few degrees (the paper's horse and camel: 7.5 to
#: 8 degrees); beyond this the target is turned by something else than a change of axes
AXIS_TOLERANCE_DEG = 20.0

#: mirrored when the best reflection leaves at most this fraction of the best rotation's residual
#: (the paper's camel mirrored, z -> -z: 0.41 on its markers, the best rotation being a half turn
#: that swaps left and right; the camel as it is: 2.4, the reflection worse)
MIRROR_RATIO = 0.5

#: an axis rotation other than the identity is taken as the target's turn only when the best rotation
#: fits the points to within this fraction of the target points' RMS radius: two characters in one
#: pose fit a rotation closely (the paper's horse and camel markers: 0.16; the tests' blob and its
#: target: 0.11), while a pose difference can fit a rotation near an axis rotation without being
#: one (a strip bent 150 deg at its middle fits 75 deg about its bend, 15 deg from a quarter turn,
#: leaving 0.88), and carrying its deformation turned by that quarter turn would be wrong
TURN_RESIDUAL = 0.5

#: markers whose best rotation-and-scale fit leaves more than this fraction of the target markers'
#: RMS radius unexplained fit no similarity at all: they are for other meshes, or a mesh's vertices
#: were renumbered since they were picked.  Two meshes in different poses leave far less (the
#: paper's horse and camel markers 0.16, the horse's gallop poses against the camel 0.26-0.47),
#: while the camel renumbered leaves 0.99 (10 of its markers: 0.81-0.94)
UNRELATED_RESIDUAL = 0.85
#: ... judged from this many marker pairs on (a few random points can fit a similarity by chance)
UNRELATED_MIN = 8


#: the fit's second singular value at most this fraction of its first: the points are collinear (or
#: one point) and no rotation about their line is determined
UNDETERMINED = 1e-9

_AXIS_NAMES = {(1, 0, 0): "+X", (-1, 0, 0): "-X", (0, 1, 0): "+Y", (0, -1, 0): "-Y",
               (0, 0, 1): "+Z", (0, 0, -1): "-Z"}


def axis_rotations() -> np.ndarray:
    """The 24 proper rotations that map the coordinate axes onto coordinate axes (signed permutation
    matrices of determinant +1), ``(24, 3, 3)``, the identity first."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    out.sort(key=lambda M: -np.trace(M))            # the identity (trace 3) first
    return np.array(out)


def rotation_angle_deg(R: np.ndarray) -> float:
    """The angle of a rotation matrix, degrees (0 .. 180; accurate near 0 and 180 alike)."""
    R = np.asarray(R, np.float64)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])      # 2 sin(angle) axis
    return float(np.degrees(np.arctan2(np.linalg.norm(w), np.trace(R) - 1.0)))


def _axis_text(v: np.ndarray) -> str:
    r = tuple(int(x) for x in np.round(v))
    if r in _AXIS_NAMES and np.allclose(v, r, atol=1e-6):
        return _AXIS_NAMES[r]
    u = v / (np.abs(v).max() or 1.0)
    if np.allclose(u, np.round(u), atol=1e-6):       # a diagonal: (1, 1, 0), (1, -1, 1), ...
        return "(" + ", ".join(f"{int(x)}" for x in np.round(u)) + ")"
    return "(" + ", ".join(f"{x:.2f}" for x in v / np.linalg.norm(v)) + ")"


def describe_rotation(R: np.ndarray) -> str:
    """``"90 deg about +X"``: a rotation's angle and axis (right-handed)."""
    angle = rotation_angle_deg(R)
    if angle < 1e-9:
        return "0 deg"
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.linalg.norm(w) > 1e-6 * max(1.0, abs(angle - 180.0)) and angle < 179.9:
        axis = w / np.linalg.norm(w)
    else:                                            # a half turn: the axis from R + I
        B = R + np.eye(3)
        axis = B[:, int(np.argmax(np.linalg.norm(B, axis=0)))]
        axis = axis / np.linalg.norm(axis)
        if axis[np.flatnonzero(np.abs(axis) > 1e-9)[0]] < 0:
            axis = -axis
    return f"{angle:.0f} deg about {_axis_text(axis)}"


@dataclass(frozen=True)
class Orientation:
    """How the target's axes sit relative to the source's, from the best fit of source points onto
    target points (:func:`orientation_of`).

    Attributes
    ----------
    rotation : (3, 3) the best rotation mapping the source's axes onto the target's
    nearest : (3, 3) the axis rotation (:func:`axis_rotations`) closest to it
    off_deg : the angle between the two (degrees)
    mirrored : the best orthogonal fit is a reflection, leaving at most :data:`MIRROR_RATIO` of the
        best rotation's residual
    rotation_residual, reflection_residual : the RMS residual of the best rotation's and the best
        reflection's fit (each with its best scale), relative to the target points' RMS radius
    tolerance_deg : :data:`AXIS_TOLERANCE_DEG` when made
    what : what was fitted ("markers", "triangle map", "vertices")
    """

    rotation: np.ndarray
    nearest: np.ndarray
    off_deg: float
    mirrored: bool = False
    rotation_residual: float = 0.0
    reflection_residual: float = 0.0
    tolerance_deg: float = AXIS_TOLERANCE_DEG
    what: str = "markers"

    @property
    def kind(self) -> str:
        """``"mirrored"``, ``"aligned"`` (near the identity), ``"turned"`` (near another axis
        rotation, fitted closely: :data:`TURN_RESIDUAL`) or ``"skewed"`` (near none, or fitted too
        loosely to tell a turn from a pose)."""
        if self.mirrored:
            return "mirrored"
        if self.off_deg > self.tolerance_deg:
            return "skewed"
        if np.array_equal(self.nearest, np.eye(3)):
            return "aligned"
        return "skewed" if self.rotation_residual > TURN_RESIDUAL else "turned"

    @property
    def turn(self) -> np.ndarray | None:
        """The exact axis rotation the deformation is carried through (source axes onto the
        target's), or None (the identity: carried as it is)."""
        return self.nearest if self.kind == "turned" else None

    def hint(self) -> str:
        """Where the source's +Y (up) and +Z go in the target: ``"the source's +Y is the target's +Z,
        e.g. Y-up vs Z-up"``."""
        C = self.nearest
        up, front = _axis_text(C[:, 1]), _axis_text(C[:, 2])
        text = f"the source's +Y is the target's {up}, its +Z the target's {front}"
        if up in ("+Z", "-Z"):
            text += ", e.g. Y-up vs Z-up"
        elif up == "+Y":
            text += ", e.g. facing another way"
        return text

    def message(self) -> str | None:
        """What the transfer does about it (None: aligned, nothing to say)."""
        kind = self.kind
        if kind == "aligned":
            return None
        if kind == "turned":
            return (f"the target is turned {describe_rotation(self.nearest)} relative to the source "
                    f"({self.hint()}): the deformation is carried turned the same way")
        if kind == "skewed" and self.off_deg <= self.tolerance_deg:
            return (f"the best rotation fitting the {self.what} turns the target {describe_rotation(self.rotation)} "
                    f"relative to the source, {self.off_deg:.0f} deg from {describe_rotation(self.nearest)}, but "
                    f"leaves {self.rotation_residual:.0%} of the target's size unexplained (a turned target "
                    f"leaves at most {TURN_RESIDUAL:.0%}): the two differ by more than a turn (a pose?), so "
                    "the deformation is carried in the source's axes; if the target is turned, turn it to "
                    "face as the source does in the modeller")
        if kind == "skewed":
            near = ("" if np.array_equal(self.nearest, np.eye(3)) else
                    f", {self.off_deg:.0f} deg from the nearest axis rotation, {describe_rotation(self.nearest)}")
            return (f"the target is turned {describe_rotation(self.rotation)} relative to the source{near}, "
                    f"more than {self.tolerance_deg:g} deg from any turn between axes (fitted to the "
                    f"{self.what}): the deformation is carried in the source's axes, so the results come out "
                    "turned on the target; turn the target to face as the source does (or the source as the "
                    "target) in the modeller")
        return (f"the target is mirrored relative to the source (the best fit of the {self.what} is a "
                f"reflection, leaving {self.reflection_residual / self.rotation_residual:.0%} of the best "
                "rotation's residual); mirror it back in the modeller")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "rotation": np.asarray(self.rotation).tolist(),
                "nearest_axis_rotation": np.asarray(self.nearest).tolist(),
                "turn": describe_rotation(self.nearest), "off_deg": float(self.off_deg),
                "mirrored": bool(self.mirrored), "rotation_residual": float(self.rotation_residual),
                "reflection_residual": float(self.reflection_residual),
                "tolerance_deg": float(self.tolerance_deg), "fitted_to": self.what,
                "message": self.message()}


def orientation_of(source_points: np.ndarray, target_points: np.ndarray, what: str = "markers",
                   tolerance_deg: float = AXIS_TOLERANCE_DEG) -> Orientation:
    """The :class:`Orientation` of the target relative to the source from point pairs
    ``source_points (k, 3)`` -> ``target_points (k, 3)`` (markers, paired triangles' centroids):
    the best rotation (Umeyama) and the best reflection, each with its best scale."""
    P = np.asarray(source_points, np.float64)
    Q = np.asarray(target_points, np.float64)
    Pc, Qc = P - P.mean(axis=0), Q - Q.mean(axis=0)
    U, D, Vt = np.linalg.svd(Qc.T @ Pc)
    if not D[1] > UNDETERMINED * D[0]:
        # the points lie on a line (two pairs, a straight strip's centroids) or in one point: the
        # turn about that line is anyone's (the SVD's completion, even for two identical meshes), so
        # none is told: carried as it is, nothing said
        I = np.eye(3)
        return Orientation(rotation=I, nearest=I, off_deg=0.0, tolerance_deg=tolerance_deg, what=what)
    d = 1.0 if np.linalg.det(U) * np.linalg.det(Vt) > 0 else -1.0
    R = U @ np.diag([1.0, 1.0, d]) @ Vt             # the best proper rotation (d < 0: U Vt reflects)
    pp, qq = float((Pc ** 2).sum()), float((Qc ** 2).sum())

    def residual(trace: float) -> float:
        return max(qq - trace * trace / pp, 0.0) if pp > 0 else qq

    size = np.sqrt(qq) or 1.0
    proper = float(np.sqrt(residual(D[0] + D[1] + (D[2] if d > 0 else -D[2])))) / size
    improper = float(np.sqrt(residual(D[0] + D[1] - (D[2] if d > 0 else -D[2])))) / size
    # points in one plane (three markers): a reflection through it is a rotation's fit, and the two
    # residuals differ only by rounding, so they say nothing of a mirror
    mirrored = bool(d < 0 and D[2] > UNDETERMINED * D[0] and proper > 1e-6 and improper <= MIRROR_RATIO * proper)
    cube = axis_rotations()
    off = np.array([rotation_angle_deg(C.T @ R) for C in cube])
    i = int(np.argmin(off))
    return Orientation(rotation=R, nearest=cube[i], off_deg=float(off[i]), mirrored=mirrored,
                       rotation_residual=proper, reflection_residual=improper, tolerance_deg=tolerance_deg,
                       what=what)


def map_orientation(source, target, pairs: np.ndarray) -> Orientation:
    """The :class:`Orientation` of ``target`` relative to ``source`` (``Mesh``) as a triangle map
    ``pairs (k, 2)`` (source triangle, target triangle) sees it: fitted to the paired triangles'
    centroids (the identity map of two meshes of one topology: to all their triangles)."""
    P = np.asarray(pairs, np.int64)
    cs = source.vertices[source.faces[P[:, 0]]].mean(axis=1)
    ct = target.vertices[target.faces[P[:, 1]]].mean(axis=1)
    return orientation_of(cs, ct, what="triangle map")


def turn_points(points: np.ndarray, turn: np.ndarray | None) -> np.ndarray:
    """``points (..., 3)`` turned by an axis rotation ``turn`` (None: as they are); exact (a signed
    permutation of the coordinates)."""
    if turn is None:
        return points
    P = np.asarray(points)
    perm = np.argmax(np.abs(turn), axis=1)
    signs = turn[np.arange(3), perm]
    return P[..., perm] * signs


def unrelated_text(source_points: np.ndarray, target_points: np.ndarray) -> str | None:
    """The warning's words when marker pairs ``source_points (k, 3)`` -> ``target_points (k, 3)``
    fit no rotation and scale at all (:data:`UNRELATED_RESIDUAL`, from :data:`UNRELATED_MIN` pairs
    on): the markers are for other meshes, or a mesh was renumbered; else None."""
    k = len(source_points)
    if k < UNRELATED_MIN:
        return None
    residual = orientation_of(source_points, target_points).rotation_residual
    if not residual > UNRELATED_RESIDUAL:
        return None
    return (f"the {k} markers fit no rotation and scale between the meshes: the best leaves {residual:.0%} of "
            f"the target markers' spread unexplained, where meshes in different poses leave well under "
            f"{UNRELATED_RESIDUAL:.0%}; the markers are probably for other meshes, or a mesh's vertices were "
            "renumbered since they were picked (an export that does not keep the vertex order): pick the "
            "markers again, or export the mesh keeping its vertex order")
