"""Similarity alignment (rotation, uniform scale, translation) from point pairs.

Umeyama's closed form (1991): the least-squares ``s, R, t`` minimizing
``sum ||s R p_i + t - q_i||^2`` with ``R`` a proper rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DtviewerError


class AlignmentError(DtviewerError):
    """The point pairs cannot define an alignment (fewer than 3, collinear or coincident)."""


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
