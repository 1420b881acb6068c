"""Memory estimates: stop a solve that cannot fit before it starts, with a message.

A mesh of a few million triangles needs gigabytes (the sparse factorization's fill grows a little
faster than the mesh).  :func:`check_memory` compares an estimate of a solve's peak with the
memory the machine has free and raises :class:`MemoryBudgetError` (a user-facing
:class:`~dtviewer.core.errors.DtviewerError`) when it will not fit, rather than letting the
machine swap or the kernel kill the process minutes later.

The estimates (:func:`estimate_transfer_bytes`, :func:`estimate_correspondence_bytes`) are fitted
to peak resident memory measured by ``benchmarks/bench_scale.py`` from 44 k to 2.8 M triangles,
with a margin; they are upper bounds for typical meshes, not exact figures.

``$DTVIEWER_MEMORY_LIMIT`` (bytes, or with a ``K``/``M``/``G`` suffix) replaces the free memory
the check compares against (e.g. a cluster job's allotment); ``0`` turns the check off.
"""

from __future__ import annotations

import math
import os

from .errors import DtviewerError

GiB = float(1 << 30)


class MemoryBudgetError(DtviewerError):
    """A solve would need more memory than the machine has free."""


def _parse_size(text: str) -> int:
    t = text.strip().upper().removesuffix("B")
    scale = 1
    if t and t[-1] in "KMGT":
        scale = 1024 ** ("KMGT".index(t[-1]) + 1)
        t = t[:-1]
    value = float(t)
    if not math.isfinite(value) or value < 0:
        raise ValueError(text)
    return int(value * scale)


def _env_limit() -> tuple[str, int] | None:
    """``($DTVIEWER_MEMORY_LIMIT as set, its bytes)`` when set (bytes 0: no limit), else None."""
    env = os.environ.get("DTVIEWER_MEMORY_LIMIT")
    if not env:
        return None
    try:
        return env, _parse_size(env)
    except ValueError:
        raise MemoryBudgetError(f"$DTVIEWER_MEMORY_LIMIT={env!r} is not a size (e.g. 8G, 512M, "
                                "or 0 for no limit)") from None


def available_bytes() -> int | None:
    """Memory a new allocation can use without swapping: ``$DTVIEWER_MEMORY_LIMIT`` when set
    (``0``: no limit, None), else the kernel's ``MemAvailable``; None when unknown."""
    env = _env_limit()
    if env is not None:
        return env[1] or None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _fill(unknowns: float) -> float:
    """Relative growth of a surface mesh's Cholesky factor per unknown: ``log2`` of the size,
    normalized to 1 at 100 k unknowns."""
    return max(math.log2(max(unknowns, 2.0)) / math.log2(1e5), 0.5)


def estimate_transfer_bytes(n_target: int, m_target: int, pairs: int, n_source: int = 0,
                            m_source: int = 0) -> int:
    """Peak bytes of :class:`~dtviewer.core.transfer.Transfer` (assembly, factorization and pose
    operators) for a target of ``n_target`` vertices / ``m_target`` triangles, ``pairs`` triangle
    pairs and a source of ``n_source`` / ``m_source``."""
    return int(250e6 + 1100.0 * pairs + 600.0 * n_target * _fill(n_target) + 250.0 * m_source)


def estimate_correspondence_bytes(n_source: int, m_source: int, n_target: int, m_target: int) -> int:
    """Peak bytes of :func:`~dtviewer.core.correspondence.correspond_iter` for a source of
    ``n_source`` vertices / ``m_source`` triangles and a target of ``n_target`` / ``m_target``."""
    unknowns = n_source + m_source
    return int(250e6 + 2600.0 * unknowns * _fill(unknowns) + 700.0 * m_target)


#: peak resident memory of the correspondence measured by ``benchmarks/bench_scale.py`` (bytes),
#: ``(n_source, m_source, n_target, m_target, peak)``: the camel subdivided 2, 4 and 8 times onto
#: the horse (4 and 8: the decimated schedule, its one full-mesh factorization ordered by AMD),
#: the horse onto the camel subdivided 5 times, the camel x 5 onto the horse x 8 (the full
#: schedule on a39b2be, then the decimated one)
CORRESPONDENCE_PEAKS = ((87_585, 175_256, 8_431, 16_843, int(0.78 * GiB)),
                        (350_423, 701_024, 8_431, 16_843, int(2.27 * GiB)),
                        (350_423, 701_024, 8_431, 16_843, int(2.09 * GiB)),
                        (1_401_867, 2_804_096, 8_431, 16_843, int(8.91 * GiB)),
                        (8_431, 16_843, 547_563, 1_095_350, int(0.72 * GiB)),
                        (547_563, 1_095_350, 539_052, 1_077_952, int(3.48 * GiB)),
                        (547_563, 1_095_350, 539_052, 1_077_952, int(3.52 * GiB)))


def check_memory(need: int, what: str) -> None:
    """Raise :class:`MemoryBudgetError` when ``need`` bytes for ``what`` exceed the free memory."""
    free = available_bytes()
    if free is None or need <= free:
        return
    env = _env_limit()
    if env is not None:          # the user's limit, not the machine's free memory
        raise MemoryBudgetError(
            f"{what} needs about {_amount(need)} of memory but the limit DTVIEWER_MEMORY_LIMIT={env[0]} "
            f"allows {_amount(free)}; raise it (e.g. DTVIEWER_MEMORY_LIMIT={math.ceil(need / (1 << 20))}M) "
            "or unset it to compare against the memory the machine has free.")
    raise MemoryBudgetError(
        f"{what} needs about {need / GiB:.1f} GiB of memory but {free / GiB:.1f} GiB is free; "
        "close other programs, use a machine with more memory or a decimated mesh "
        "(set DTVIEWER_MEMORY_LIMIT to override the check).")


def _amount(nbytes: float) -> str:
    """``0.3 GiB``, or ``100 MiB`` below a tenth of a GiB (a small limit reads as set)."""
    if nbytes >= 0.1 * GiB:
        return f"{nbytes / GiB:.1f} GiB"
    return f"{nbytes / (1 << 20):.0f} MiB" if nbytes >= (1 << 20) else f"{nbytes / 1024:.0f} KiB"


def estimate_subspace_bytes(n_target: int, shapes: int, pairs: int, n_source_used: int, m_source_used: int,
                            objective: str = "edge", frames: int = 0) -> int:
    """Peak bytes of rig mode (:class:`~dtviewer.core.subspace.SubspaceTransfer`: the rig, its
    per-frame operator and the precompute's blocks, then ``frames`` solved poses) for ``shapes``
    blendshapes on a target of ``n_target`` vertices, ``pairs`` triangle pairs and the
    ``n_source_used`` / ``m_source_used`` source vertices / triangles the pairs use.

    Fitted to ``dtviewer transfer --target-basis``'s peak resident memory (``/usr/bin/time -v``) on
    the camel subdivided 0, 1 and 2 times (22 k to 350 k vertices) with 10 and 40 blendshapes
    (:data:`SUBSPACE_PEAKS`), about 1.2 times each."""
    K = max(int(shapes), 1)
    rig = 60.0 * K * n_target                                # the basis (24 bytes a vertex) and its loading
    operator = 24.0 * K * (n_source_used + m_source_used)    # [Wv | Wn], one row per blendshape
    mesh = 650.0 * pairs + (200.0 * pairs if objective == "full" else 0.0)   # meshes, map, workspaces
    poses = 24.0 * frames * n_target + 8.0 * frames * K      # the solved frames and weights
    return int(250e6 + rig + operator + mesh + poses)


#: peak resident memory of ``dtviewer transfer --target-basis`` (3 frames, source = target), bytes:
#: ``(n_target, m_target, shapes, objective, peak)``
SUBSPACE_PEAKS = ((21_887, 43_814, 10, "edge", 242 << 20),
                  (87_585, 175_256, 10, "edge", 396 << 20),
                  (87_585, 175_256, 40, "edge", 674 << 20),
                  (87_585, 175_256, 10, "full", 385 << 20),
                  (350_423, 701_024, 10, "edge", 947 << 20))
