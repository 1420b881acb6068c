"""What a file held when an input of the session was read from it, and whether it still does.

A :class:`FileStamp` keeps a file's stat before the read and the digest of its bytes (BLAKE2b,
streamed) once read; :func:`changed` compares the stat now, and the content when the stat differs
or cannot tell (timestamps too close to the read, :data:`RACY_NS`).  An :class:`InputStamp` is one
input's files (a folder's or a glob's listing too).  Nothing here imports Qt or the model.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path


#: a file's timestamps within this many nanoseconds of the moment its stat was taken are
#: ambiguous: a rewrite in the same tick of a coarse clock (1-2 s on some file systems) can leave
#: the size and both times as they were, so the content hash decides
RACY_NS = 2_000_000_000


def _stat(path) -> tuple | None:
    """What a file's stat says of its content: (size, mtime, ctime, inode, device); None when it is
    not there.  The ctime cannot be set back by a program (``cp -p``, ``touch -d`` and ``os.utime``
    give it the time of the change), so a same-size rewrite whose mtime was restored still shows."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev)


def file_digest(path) -> str | None:
    """The BLAKE2b digest (hex, 20 bytes) of the file's bytes, read in blocks (0.1 s for 100 MB);
    None when it cannot be read."""
    import hashlib

    h = hashlib.blake2b(digest_size=20)
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _racy(stat: tuple | None, when: int) -> bool:
    return stat is not None and max(stat[1], stat[2]) > when - RACY_NS


@dataclass(frozen=True)
class FileStamp:
    """What the file at ``path`` held when an input was read from it: its stat before the read, the
    digest of its bytes (:func:`file_digest`; None when it changed while it was read, or could not be
    read) and when the stat was taken.  :meth:`before` takes the stat before the read, :meth:`after`
    the digest once the input is read (a file changed meanwhile gets no digest: it never compares
    equal again); :func:`changed` tells a file changed since."""

    path: str
    stat: tuple | None
    digest: str | None = None
    taken: int = 0

    @classmethod
    def before(cls, path) -> "FileStamp":
        taken = time.time_ns()
        return cls(str(path), _stat(path), None, taken)

    def after(self) -> "FileStamp":
        digest = file_digest(self.path) if self.stat is not None else None
        if _stat(self.path) != self.stat:
            digest = None                   # changed while it was read: what was read is not this
        return FileStamp(self.path, self.stat, digest, self.taken)

    @classmethod
    def now(cls, path) -> "FileStamp":
        """The stamp of a file as it is now (one this process just wrote or read)."""
        return cls.before(path).after()


#: (path, stat, when hashed) -> digest of the file's content at that stat, for stats that were no
#: longer ambiguous when hashed: asking again (the export dialog following the model) reads nothing
_DIGESTS: dict[tuple, str | None] = {}


def changed(stamp: FileStamp) -> bool:
    """Whether the file of ``stamp`` no longer holds what was read from it: gone, or another content.
    The stat decides when it is what it was and was not ambiguous (:data:`RACY_NS`); otherwise the
    content does (the digest now against the one taken at the read): a file rewritten with the same
    bytes, touched or renamed over by a copy of itself has not changed."""
    now = _stat(stamp.path)
    if now is None or stamp.stat is None:
        return now != stamp.stat
    if now == stamp.stat and not _racy(stamp.stat, stamp.taken):
        return False
    if stamp.digest is None:
        return True
    key = (stamp.path, now)
    digest = _DIGESTS.get(key)
    if digest is None:
        when = time.time_ns()
        digest = file_digest(stamp.path)
        if _stat(stamp.path) != now:
            return True                     # changing as we look
        if not _racy(now, when):
            _DIGESTS[key] = digest
    return digest != stamp.digest


@dataclass(frozen=True)
class InputStamp:
    """What one input of the session (a mesh, the poses, the markers, a correspondence, a rig) was
    read from: ``name`` (its file or folder, as the user named it), the stamps of its files, and for
    an input read from folders or globs the files they gave (``listing``; None: files named one by
    one), so that a file added to or taken from such a folder counts as a change."""

    name: str
    files: tuple = ()
    specs: tuple | None = None
    listing: tuple | None = None
    leave_out: tuple = ()

    def changed_files(self) -> list[str]:
        """The files of this input that changed (:func:`changed`), and those a folder or glob gives
        now that it did not then (or gave then and does not now)."""
        out = [s.path for s in self.files if changed(s)]
        if self.specs is not None:
            now = _listing(self.specs, self.leave_out)
            if now != self.listing:
                out += [p for p in (now or ()) if p not in (self.listing or ())]
                out += [p for p in (self.listing or ()) if p not in (now or ()) and p not in out]
        return out


def _listing(specs, leave_out=()) -> tuple | None:
    from dtviewer.core.meshio import expand_pose_paths

    out = {os.path.abspath(p) for p in leave_out if p is not None}
    try:
        return tuple(str(p) for p in expand_pose_paths(specs) if os.path.abspath(p) not in out)
    except (ValueError, OSError):
        return None


def stamp_before(name, specs=None, leave_out=()) -> tuple[InputStamp, list[FileStamp]]:
    """The stamps to take before reading the input ``name`` (a file, or the folders and globs
    ``specs``): ``(the input's stamp without its files, the files' stamps before the read)``;
    :func:`stamp_after` completes them once it is read."""
    if specs is None and Path(name).is_dir():
        specs = [name]
    if specs is None:
        return InputStamp(str(name)), [FileStamp.before(name)]
    specs = tuple(str(s) for s in specs)
    listing = _listing(specs, leave_out)
    files = [FileStamp.before(p) for p in (listing or ())]
    globbed = any(Path(s).is_dir() or not Path(s).exists() for s in specs)
    return InputStamp(str(name), (), specs if globbed else None, listing if globbed else None,
                      tuple(str(p) for p in leave_out if p is not None)), files


def stamp_after(begun: tuple[InputStamp, list[FileStamp]]) -> InputStamp:
    head, files = begun
    return InputStamp(head.name, tuple(s.after() for s in files), head.specs, head.listing, head.leave_out)


def stamp_now(path) -> InputStamp:
    """The stamp of the file (or folder) ``path`` as it is now: one this process just wrote."""
    return stamp_after(stamp_before(path))
