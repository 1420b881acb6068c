"""An output never replaces a file its own run reads.

``dtviewer transfer --poses horse-01.obj -o . --force`` plans ``./horse-01.obj``, the pose it
reads; the batch writes a pair's folder over (and tidies the files of its earlier run there).
:func:`refuse_inputs` compares the planned outputs with the run's inputs as files, not as
spellings: the same file (device and inode, so a hard link or a symlink to an input is caught, and
``.`` and ``../anim`` are one folder), before anything is written.

Pure Python (no numpy): the command line and the batch's planning call it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from .errors import DtviewerError


class InputOverwriteError(DtviewerError):
    """A planned output is one of the run's inputs (the message names both and the fix)."""


def _identity(path: str | os.PathLike) -> tuple[int, int] | None:
    """The (device, inode) of the file ``path`` names (symlinks followed); None when there is none."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def input_files(inputs: Iterable[tuple[str, str | os.PathLike | None]]) -> list[tuple[str, Path]]:
    """``(role, file)`` for each ``(role, path)`` of ``inputs`` (None skipped); a folder stands for
    the files directly in it (a folder of poses, a rig's folder of blendshapes)."""
    out = []
    for role, path in inputs:
        if path is None or str(path) == "":
            continue
        p = Path(path)
        if p.is_dir():
            try:
                out += [(role, q) for q in sorted(p.iterdir()) if q.is_file()]
            except OSError:
                continue
        else:
            out.append((role, p))
    return out


def refuse_inputs(outputs: Iterable[str | os.PathLike], inputs: Iterable[tuple[str, str | os.PathLike | None]],
                  fix: str = "choose another output folder (-o)", error: type[DtviewerError] = InputOverwriteError
                  ) -> None:
    """Raise ``error`` when one of ``outputs`` (the files a run plans to write) is the same file as
    one of ``inputs`` (``(role, path)`` pairs: ``("poses", "walk-1.obj")``...), whatever the
    spelling: ``os.stat``'s device and inode, so hard links and symlinks count."""
    known: dict[tuple[int, int], tuple[str, Path]] = {}
    for role, path in input_files(inputs):
        ident = _identity(path)
        if ident is not None:
            known.setdefault(ident, (role, path))
    if not known:
        return
    for out in outputs:
        hit = known.get(_identity(out))
        if hit is not None:
            role, path = hit
            same = "" if os.path.abspath(out) == os.path.abspath(path) else f" ({path})"
            raise error(f"{out}: is an input of this run (the {role}{same}), which an output would replace; "
                        f"{fix}.")


def export_inputs(source=None, target=None, correspondence=None, source_paths=None, inputs=()
                  ) -> list[tuple[str, str | os.PathLike | None]]:
    """``(role, path)`` of an export's inputs from what its manifest records (the source and target
    references, the correspondence, each frame's source pose), and ``inputs`` (more pairs: a rig,
    markers)."""
    found = [("source", source), ("target", target), ("correspondence", correspondence)]
    found += [("poses", p) for p in source_paths or ()]
    return found + list(inputs)


def refuse_export_inputs(folder: str | os.PathLike, names: Iterable[str], inputs, error: type[DtviewerError],
                         fix: str = "choose another output folder") -> None:
    """:func:`refuse_inputs` for an export of ``names`` (its manifest included) into ``folder``."""
    folder = Path(folder)
    refuse_inputs([folder / n for n in [*names, "manifest.json"]], inputs, fix=fix, error=error)
