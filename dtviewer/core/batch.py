"""Batch retargeting: a library of clips onto a set of characters, on a process pool or a Dask cluster.

A job file (TOML, :func:`load_job`) lists **characters** (a target mesh, the
markers or correspondence relating each source to it, options) and **clips**
(a source reference and its poses), and which clips go onto which characters
(default all x all).  :func:`plan` turns it into tasks:

- one :class:`CorrespondenceTask` per (source, character) whose map comes
  from markers: computed once, saved as
  ``OUTDIR/<character>/correspondences/<source>.npz``, reused by every pair;
- one :class:`PairTask` per (character, clip): solve the clip's poses on the
  character and write ``OUTDIR/<character>/<clip>/`` (the outputs of
  ``dtviewer transfer`` in the pair's format, and ``manifest.json`` last).

Tasks are plain picklable data run by :func:`run_correspondence` and
:func:`run_pair` in any process that sees the same files (a shared
filesystem).  They are idempotent: every file is written atomically, and a
pair whose ``manifest.json`` records the same input hashes and options (and
whose outputs all exist) is skipped, so a rerun resumes and a task re-run
after a lost worker finishes the same work.  Each worker process keeps the
factorized solver of the characters it served (:data:`CACHE_SIZE`), so a
character's factorization happens once per worker.

:func:`batch_iter` drives the tasks on an executor (:class:`LocalExecutor`, a
process pool; :class:`DaskExecutor`, a ``dask.distributed`` cluster, the
optional extra ``[cluster]``), yields a :class:`Progress` per finished task
and returns the :class:`BatchReport`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import copy
import hashlib
import json
import math
import os
import re
import socket
import threading
import time
import tomllib
import traceback
import warnings
from collections import OrderedDict, deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .errors import DtviewerError
from .names import safe_name
from .progress import Progress, Work
from .transfer import UNMATCHED_WEIGHT

JOB_FORMAT_VERSION = 1
REPORT = "batch-report.json"
MANIFEST = "manifest.json"
#: a character's folder of the maps computed from markers (OUTDIR/<character>/correspondences/):
#: no clip of a character that computes maps may have this folder name
CORRESPONDENCES = "correspondences"
#: factorized solvers kept per worker process (a character's factorization is reused by its clips)
CACHE_SIZE = 3

#: options a job, a character or a clip may set (clip over character over job), with their defaults
OPTIONS: dict[str, Any] = {
    "format": "obj", "fps": 24.0, "anchor": "centroid", "normals": False, "solver": "auto",
    "meters_per_unit": 1.0, "bounded": False, "tikhonov": 0.0, "objective": "edge",
    "unmatched_weight": UNMATCHED_WEIGHT, "keep_cuts": False, "up_axis": "y",
}
_CHARACTER_KEYS = {"name", "target", "markers", "correspondence", "target_basis"}
_CLIP_KEYS = {"name", "source", "poses", "characters"}
_TOP_KEYS = {"version", "options", "sources", "characters", "clips"}

MISSING_CLUSTER = ("--scheduler needs dask.distributed, which is not installed: install dtviewer with the "
                   "[cluster] extra (pip install 'dtviewer[cluster]'), or leave --scheduler out to use the "
                   "local process pool.")


class BatchError(DtviewerError):
    """A bad job file or batch setup (the message names the file and the fix)."""


# ---------------------------------------------------------------------------
# the job file


@dataclass
class Character:
    """One target: ``name`` (as written), ``key`` (the safe folder name), its mesh, maps per source."""

    name: str
    key: str
    target: Path
    markers: dict[str | None, Path] = field(default_factory=dict)          # source name (None: any) -> file
    correspondence: dict[str | None, Path] = field(default_factory=dict)
    target_basis: Path | None = None
    options: dict = field(default_factory=dict)


@dataclass
class Clip:
    """One source sequence: ``source`` (the reference mesh), ``source_name``, ``poses`` specs."""

    name: str
    key: str
    source: Path
    source_name: str
    poses: list[str]
    characters: list[str] | None = None
    options: dict = field(default_factory=dict)


@dataclass
class Job:
    path: Path
    characters: list[Character]
    clips: list[Clip]
    options: dict

    def pairs(self) -> list[tuple[Character, Clip]]:
        """The (character, clip) pairs to run, grouped by character (in file order)."""
        out = []
        for ch in self.characters:
            for clip in self.clips:
                if clip.characters is None or ch.name in clip.characters:
                    out.append((ch, clip))
        return out


def _where(path: Path, what: str) -> str:
    return f"{path}: {what}"


def _check_options(path: Path, where: str, table: dict) -> dict:
    """Validate the option keys and values of one table; returns them (unknown keys are refused)."""
    from .export import FORMATS
    from .transfer import parse_anchor

    out = {}
    for key, value in table.items():
        if key not in OPTIONS:
            raise BatchError(_where(path, f"{where}: unknown option {key!r}; options are "
                                          f"{', '.join(sorted(OPTIONS))}"))
        if key == "format":
            if not isinstance(value, str) or value.lower() not in FORMATS:
                raise BatchError(_where(path, f"{where}: format {value!r}; choose one of {', '.join(FORMATS)}"))
            value = value.lower()
        elif key in ("fps", "meters_per_unit", "tikhonov", "unmatched_weight"):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (value == 0 and key in ("fps", "meters_per_unit")):
                raise BatchError(_where(path, f"{where}: {key} = {value!r} must be a "
                                              f"{'positive number' if key in ('fps', 'meters_per_unit') else 'number >= 0'}"))
            value = float(value)
        elif key in ("normals", "bounded", "keep_cuts"):
            if not isinstance(value, bool):
                raise BatchError(_where(path, f"{where}: {key} must be true or false, got {value!r}"))
        elif key == "anchor":
            try:
                parse_anchor(value)
            except (ValueError, TypeError) as exc:
                raise BatchError(_where(path, f"{where}: {exc}")) from None
        elif key == "solver":
            from .linalg import BACKENDS

            if value not in BACKENDS:
                raise BatchError(_where(path, f"{where}: solver {value!r}; choose one of {', '.join(BACKENDS)}"))
        elif key == "up_axis":
            if not isinstance(value, str) or value.lower() not in ("y", "z"):
                raise BatchError(_where(path, f"{where}: up_axis {value!r}; choose \"y\" or \"z\""))
            value = value.lower()
        elif key == "objective":
            if value not in ("edge", "full"):
                raise BatchError(_where(path, f"{where}: objective {value!r}; choose edge or full"))
        out[key] = value
    return out


def _path(base: Path, value, job: Path, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise BatchError(_where(job, f"{where} must be a path (a string), got {value!r}"))
    p = Path(value).expanduser()
    return p if p.is_absolute() else base / p


def _per_source(base: Path, value, job: Path, where: str) -> dict[str | None, Path]:
    """``markers`` / ``correspondence``: one file for every source, or a table source name -> file."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return {str(k): _path(base, v, job, f"{where}.{k}") for k, v in value.items()}
    return {None: _path(base, value, job, where)}


def load_job(path: str | os.PathLike) -> Job:
    """Read and check a job file (see the README's "Batch and clusters"); paths are relative to it.

    Raises :class:`BatchError` naming the file, the entry and the fix: TOML
    syntax, unknown keys, missing targets or poses, bad options, names that
    clash once made safe, clips listing unknown characters.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise BatchError(f"{path}: no such job file; check the path.") from None
    except tomllib.TOMLDecodeError as exc:
        raise BatchError(f"{path}: not a valid TOML job file ({exc}).") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BatchError(f"{path}: cannot read the job file ({exc}).") from None
    base = path.resolve().parent
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise BatchError(_where(path, f"unknown top-level key(s) {', '.join(sorted(unknown))}; a job has "
                                      "[options], [sources], [[characters]] and [[clips]]"))
    version = data.get("version", JOB_FORMAT_VERSION)
    if version != JOB_FORMAT_VERSION:
        raise BatchError(_where(path, f"job format version {version!r}; this dtviewer reads version "
                                      f"{JOB_FORMAT_VERSION}"))
    options = _check_options(path, "[options]", data.get("options", {}))
    sources_table = data.get("sources", {})
    if not isinstance(sources_table, dict):
        raise BatchError(_where(path, "[sources] must be a table: name = \"mesh path\""))
    sources = {str(k): _path(base, v, path, f"sources.{k}") for k, v in sources_table.items()}

    characters: list[Character] = []
    for i, entry in enumerate(data.get("characters", [])):
        where = f"characters[{i}]"
        if not isinstance(entry, dict):
            raise BatchError(_where(path, f"{where} must be a table ([[characters]])"))
        opts = {k: v for k, v in entry.items() if k not in _CHARACTER_KEYS}
        if "target" not in entry:
            raise BatchError(_where(path, f"{where} has no target mesh (target = \"mesh.obj\")"))
        target = _path(base, entry["target"], path, f"{where}.target")
        name = str(entry.get("name", target.stem))
        characters.append(Character(
            name=name, key=safe_name(name, "character"), target=target,
            markers=_per_source(base, entry.get("markers"), path, f"{where}.markers"),
            correspondence=_per_source(base, entry.get("correspondence"), path, f"{where}.correspondence"),
            target_basis=(_path(base, entry["target_basis"], path, f"{where}.target_basis")
                          if "target_basis" in entry else None),
            options=_check_options(path, f"character {name!r}", opts)))
    clips: list[Clip] = []
    for i, entry in enumerate(data.get("clips", [])):
        where = f"clips[{i}]"
        if not isinstance(entry, dict):
            raise BatchError(_where(path, f"{where} must be a table ([[clips]])"))
        opts = {k: v for k, v in entry.items() if k not in _CLIP_KEYS}
        if "source" not in entry or "poses" not in entry:
            raise BatchError(_where(path, f"{where} needs source (a [sources] name or a mesh path) and poses "
                                          "(files, a folder, a glob or an .npz)"))
        src = entry["source"]
        if isinstance(src, str) and src in sources:
            source, source_name = sources[src], src
        else:
            source = _path(base, src, path, f"{where}.source")
            source_name = source.stem
        poses = entry["poses"]
        poses = [poses] if isinstance(poses, str) else poses
        if poses == []:
            raise BatchError(_where(path, f"{where}.poses is an empty list; give a path (files, a folder, a glob "
                                          "or an .npz) or a list of paths"))
        if not isinstance(poses, list) or not all(isinstance(p, str) for p in poses):
            raise BatchError(_where(path, f"{where}.poses must be a path or a list of paths"))
        poses = [str(_path(base, p, path, f"{where}.poses")) for p in poses]
        name = str(entry.get("name", Path(poses[0]).stem if len(poses) == 1 else f"clip-{i + 1}"))
        chars = entry.get("characters")
        if chars is not None and (not isinstance(chars, list) or not all(isinstance(c, str) for c in chars)):
            raise BatchError(_where(path, f"clip {name!r}: characters must be a list of character names"))
        clips.append(Clip(name=name, key=safe_name(name, "clip"), source=source, source_name=source_name,
                          poses=poses, characters=chars, options=_check_options(path, f"clip {name!r}", opts)))
    if not characters or not clips:
        raise BatchError(_where(path, "a job needs at least one [[characters]] and one [[clips]] entry"))
    for what, items in (("character", characters), ("clip", clips)):
        seen: dict[str, str] = {}
        for item in items:
            other = seen.get(item.key.casefold())
            if other is not None:
                raise BatchError(_where(path, f"{what}s {other!r} and {item.name!r} would share the folder "
                                              f"{item.key!r}; give them distinct names"))
            seen[item.key.casefold()] = item.name
    names = {c.name for c in characters}
    for clip in clips:
        for c in clip.characters or []:
            if c not in names:
                raise BatchError(_where(path, f"clip {clip.name!r} lists character {c!r}, which the job does not "
                                              f"define (characters: {', '.join(sorted(names))})"))
    for ch in characters:
        for key in list(ch.markers) + list(ch.correspondence):
            if key is not None and key not in {c.source_name for c in clips}:
                raise BatchError(_where(path, f"character {ch.name!r}: no clip uses a source named {key!r}"))
    job = Job(path=path.resolve(), characters=characters, clips=clips, options=options)
    if not job.pairs():
        raise BatchError(_where(path, "no clip goes onto any character"))
    return job


# ---------------------------------------------------------------------------
# tasks


@dataclass
class CorrespondenceTask:
    """Compute the triangle map of ``source`` onto ``target`` from ``markers``, saved at ``output``."""

    character: str
    source_name: str
    source: str
    target: str
    markers: str
    output: str


@dataclass
class PairTask:
    """Transfer one clip onto one character, into ``outdir``."""

    character: str
    clip: str
    source: str
    target: str
    poses: list[str]
    outdir: str
    options: dict
    correspondence: str | None = None        # a map file, given or computed
    computed_from: str | None = None          # the markers file a computed map came from
    target_basis: str | None = None
    job: str = ""

    @property
    def label(self) -> str:
        return f"{self.character}/{self.clip}"


def plan(job: Job, outdir: str | os.PathLike) -> tuple[list[CorrespondenceTask], list[PairTask]]:
    """The correspondence tasks and the pair tasks of ``job`` writing into ``outdir``."""
    outdir = Path(outdir).resolve()
    corr: dict[tuple[str, str], CorrespondenceTask] = {}
    pairs: list[PairTask] = []
    named: dict[tuple[str, str], Clip] = {}   # (character, source's file name key) -> first clip using it
    for ch, clip in job.pairs():
        options = {**OPTIONS, **job.options, **ch.options, **clip.options}
        if ch.target_basis is None and any(options[k] != OPTIONS[k] for k in ("bounded", "tikhonov", "objective")):
            raise BatchError(_where(job.path, f"character {ch.name!r}: bounded, tikhonov and objective need "
                                              "target_basis (the character's blendshape rig)"))
        given = ch.correspondence.get(clip.source_name, ch.correspondence.get(None))
        markers = ch.markers.get(clip.source_name, ch.markers.get(None))
        mapping, computed_from = None, None
        if given is not None or markers is not None:
            _check_source_name(job, ch, clip, named)
        if given is not None:
            mapping = str(given)
        elif markers is not None:
            key = (ch.key, clip.source_name)
            if key not in corr:
                out = outdir / ch.key / CORRESPONDENCES / f"{safe_name(clip.source_name, 'source')}.npz"
                corr[key] = CorrespondenceTask(ch.name, clip.source_name, str(clip.source), str(ch.target),
                                               str(markers), str(out))
            mapping, computed_from = corr[key].output, str(markers)
        pairs.append(PairTask(
            character=ch.name, clip=clip.name, source=str(clip.source), target=str(ch.target),
            poses=list(clip.poses), outdir=str(outdir / ch.key / clip.key), options=options,
            correspondence=mapping, computed_from=computed_from,
            target_basis=str(ch.target_basis) if ch.target_basis is not None else None, job=str(job.path)))
    _check_layout(job, outdir, list(corr.values()), pairs)
    return list(corr.values()), pairs


def _check_source_name(job: Job, ch: Character, clip: Clip, named: dict) -> None:
    """Refuse two source meshes that one character's maps would not tell apart: its
    ``markers``/``correspondence`` tables are keyed by the source's name, and a map computed from
    markers is saved as ``correspondences/<source>.npz``, so the second source's pairs would use the
    first's map (and fail on every rerun).  Clips giving a mesh path are named by its file name, so
    ``a/reference.obj`` and ``b/reference.obj`` meet here: fine when they are one mesh (the same
    file, or copies of the same bytes), refused when they differ.  Two names whose maps would be one
    file where case is ignored (``Horse``, ``horse``) are refused too, as character and clip names are."""
    key = (ch.key, safe_name(clip.source_name, "source").casefold())
    first = named.setdefault(key, clip)
    if first is clip or (first.source_name == clip.source_name and _same_mesh_file(first.source, clip.source)):
        return
    paths = f"({first.source}, {clip.source})"
    if first.source_name == clip.source_name:
        raise BatchError(_where(job.path, (
            f"clips {first.name!r} and {clip.name!r} use two different source meshes named {clip.source_name!r} "
            f"{paths}, which character {ch.name!r}'s maps would not tell apart; name them apart in [sources] "
            "(for example a_reference = \"a/reference.obj\") and give those names as the clips' source (and in "
            "the character's markers or correspondence tables)")))
    files = sorted({f"{safe_name(c.source_name, 'source')}.npz" for c in (first, clip)})
    raise BatchError(_where(job.path, (
        f"clips {first.name!r} and {clip.name!r} use the sources {first.source_name!r} and {clip.source_name!r} "
        f"{paths}, whose maps on character {ch.name!r} would be one file, {CORRESPONDENCES}/{files[0]}"
        + (f" (and {files[1]}, where case is ignored)" if len(files) > 1 else "")
        + "; give the sources names that differ in more than case and in the characters a file name "
        "cannot hold")))


def _same_mesh_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` hold one mesh: the same file, or files of the same bytes (a file that
    cannot be read counts as the same: its pairs fail on it, naming it, as a missing source's do)."""
    try:
        return os.path.samefile(a, b) or file_sha256(a) == file_sha256(b)
    except OSError:
        return True


def _check_layout(job: Job, outdir: Path, corr: list[CorrespondenceTask], pairs: list[PairTask]) -> None:
    """Refuse, before any work, a job whose outputs would land on each other or on its inputs: a
    character named like the batch's report, a clip named like the folder of its character's
    computed maps, an input file inside a pair's folder (the pair writes it over and removes its
    earlier outputs there) or one that a computed map or the report would replace."""
    from .inputs import input_files, refuse_inputs

    for ch in job.characters:
        if ch.key.casefold() == REPORT.casefold():
            raise BatchError(_where(job.path, f"character {ch.name!r}: OUTDIR/{REPORT} is the batch's report, "
                                              "not a character's folder; give the character another name"))
    computing = {t.character for t in corr}
    for ch, clip in job.pairs():
        if ch.name in computing and clip.key.casefold() == CORRESPONDENCES.casefold():
            raise BatchError(_where(job.path, f"clip {clip.name!r}: OUTDIR/{ch.key}/{CORRESPONDENCES}/ holds the "
                                              f"maps computed from the markers of character {ch.name!r}, not a "
                                              "clip's outputs; "
                                              "give the clip another name (name = \"...\")"))
    inputs: list[tuple[str, Any]] = [("job file", job.path)]
    for ch in job.characters:
        inputs += [(f"target of character {ch.name!r}", ch.target), (f"rig of character {ch.name!r}", ch.target_basis)]
        inputs += [(f"markers of character {ch.name!r}", p) for p in ch.markers.values()]
        inputs += [(f"correspondence of character {ch.name!r}", p) for p in ch.correspondence.values()]
    for clip in job.clips:
        inputs.append((f"source of clip {clip.name!r}", clip.source))
        inputs += [(f"poses of clip {clip.name!r}", p) for p in _pose_files(clip.poses)]
    folders: dict[tuple[int, int], PairTask] = {}
    for t in pairs:
        try:
            st = os.stat(t.outdir)
        except OSError:
            continue           # not there yet: it holds no input
        folders.setdefault((st.st_dev, st.st_ino), t)
    for role, f in input_files(inputs) if folders else ():
        for parent in {f.parent, Path(os.path.realpath(f)).parent}:
            try:
                st = os.stat(parent)
            except OSError:
                continue
            t = folders.get((st.st_dev, st.st_ino))
            if t is not None:
                raise BatchError(f"{f}: the {role} is inside {t.outdir}, the output folder of pair {t.label}, "
                                 "which the batch writes over; move it out, or choose another output folder (-o).")
    refuse_inputs([t.output for t in corr] + [outdir / REPORT], inputs, error=BatchError,
                  fix="choose another output folder (-o)")


def _pose_files(specs: list[str]) -> list:
    """The files of a clip's pose specs (the specs themselves when they do not expand: the pair
    reports that)."""
    from .meshio import expand_pose_paths

    try:
        return list(expand_pose_paths(specs))
    except Exception:  # noqa: BLE001 - the pair's own error, not the plan's
        return list(specs)


def check_output_folder(outdir: str | os.PathLike) -> Path:
    """Make ``outdir`` (and its parents) and make sure files can be created in it, before any task
    runs (a read-only disk is refused at once, not after a pair's work); returns it resolved."""
    import tempfile

    from .errors import os_error_message

    outdir = Path(outdir)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(prefix=".dtviewer-probe-", dir=outdir))
    except OSError as exc:
        raise BatchError(os_error_message(exc, outdir)) from None
    return outdir.resolve()


@dataclass
class BatchPlan:
    """A job's tasks writing into ``outdir`` (resolved), checked once: :func:`plan`'s refusals and
    :func:`check_output_folder`'s, before any worker starts.  :func:`batch_iter` runs it as it is."""

    job: Job
    outdir: Path
    correspondences: list[CorrespondenceTask]
    pairs: list[PairTask]


def prepare(job: Job, outdir: str | os.PathLike) -> BatchPlan:
    """:func:`plan` ``job`` into ``outdir`` and make sure the folder takes files
    (:func:`check_output_folder`), once: what :func:`batch_iter` runs (pass it as ``planned``)."""
    corr, pairs = plan(job, outdir)                  # checks the job before any worker starts
    outdir = check_output_folder(outdir)             # and that the folder takes files (named as given)
    return BatchPlan(job, outdir, corr, pairs)


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (a folder: of its files' names and bytes, in name order).  A
    ``.gltf``'s also covers the files its buffers name (``buffers[].uri``: the ``.bin`` the reader
    takes the vertices and triangles from), so a mesh re-exported with the same JSON and other
    vertices is another input: the pairs made from it are redone."""
    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        for q in sorted(x for x in p.iterdir() if x.is_file()):
            h.update(q.name.encode("utf-8", "surrogatepass") + b"\0" + file_sha256(q).encode() + b"\0")
        return h.hexdigest()
    data = bytearray()
    gltf = p.suffix.lower() == ".gltf"
    with open(p, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
            if gltf:
                data += chunk
    if not gltf:
        return h.hexdigest()
    for name in _gltf_buffer_files(bytes(data)):
        q = p.parent / name
        digest = file_sha256(q) if q.is_file() else "missing"    # the reader says what is wrong with it
        h.update(b"\0buffer\0" + name.encode("utf-8", "surrogatepass") + b"\0" + digest.encode())
    return h.hexdigest()


def _gltf_buffer_files(text: bytes) -> list[str]:
    """The files a ``.gltf``'s buffers name (relative paths, percent-decoded; ``data:`` URIs, which
    hold their bytes in the JSON already, left out), in buffer order; none when it is no JSON (the
    mesh reader refuses such a file)."""
    from urllib.parse import unquote

    try:
        buffers = json.loads(text).get("buffers", [])
    except (ValueError, AttributeError):
        return []
    names = []
    for b in buffers if isinstance(buffers, list) else []:
        uri = b.get("uri") if isinstance(b, dict) else None
        if isinstance(uri, str) and uri and not uri.startswith("data:"):
            names.append(unquote(uri))
    return names


#: the output formats that carry a target's materials' looks: a GLB holds their colours and images,
#: a USD layer their colours and a reference to each image it can read (an OBJ's frames name its
#: material libraries by their paths, a PLY or an NPZ holds nothing of them)
LOOKS_FORMATS = ("glb", "usd", "usda")


def looks_sha256(path: str | os.PathLike, fmt: str | None = None) -> str | None:
    """SHA-256 of the files a target's materials are read from beside it, or None when it names none:
    an OBJ's material libraries (``mtllib``) and the images they map (``map_Kd``...), a ``.gltf``'s
    images (``images[].uri``).  A GLB or USD output carries their colours and images (an OBJ's names
    its libraries), so a pair whose target's materials changed is made again, not skipped with the old
    ones (its key held the mesh file's bytes only).

    ``fmt``, the pair's output format: what of them its outputs hold.  For an ``obj`` output, only
    which of the libraries an OBJ's ``mtllib`` names are found (the frames name those, by their paths:
    a library found or gone since changes them, a changed colour or image does not); for ``ply`` and
    ``npz``, nothing (None); for :data:`LOOKS_FORMATS` (and None), everything."""
    h = hashlib.sha256()
    files = _look_files(Path(path))
    if fmt is not None and fmt not in LOOKS_FORMATS:
        files = [(name, q) for name, q in files if fmt == "obj" and name.startswith("mtllib ")]
    if not files:
        return None
    for name, q in files:
        found = q is not None and q.is_file()
        digest = ("found" if fmt == "obj" else file_sha256(q)) if found else "missing"
        h.update(name.encode("utf-8", "surrogatepass") + b"\0" + digest.encode() + b"\0")
    return h.hexdigest()


def _look_files(p: Path) -> list[tuple[str, Path | None]]:
    """``[(name, file or None when not found)]`` of :func:`looks_sha256`, in the order they are named."""
    from urllib.parse import unquote

    from .looks import _map_file
    from .surface import _mtllib_files

    suffix = p.suffix.lower()
    out: list[tuple[str, Path | None]] = []
    try:
        data = p.read_bytes() if suffix in (".obj", ".gltf") else b""
    except OSError:
        return out                       # the mesh reader says what is wrong with it
    if suffix == ".gltf":
        try:
            images = json.loads(data).get("images", [])
        except (ValueError, AttributeError):
            return out
        for im in images if isinstance(images, list) else []:
            uri = im.get("uri") if isinstance(im, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:"):
                out.append((f"image {unquote(uri)}", p.parent / unquote(uri)))
        return out
    for raw in data.replace(b"\r", b"\n").split(b"\n"):
        words = raw.split(None, 1)
        if len(words) < 2 or words[0] != b"mtllib" or not words[1].strip():
            continue
        rest = words[1].strip()
        libraries = _mtllib_files(p.parent, rest)
        if libraries is None:
            out.append((f"mtllib {os.fsdecode(rest)}", None))
            continue
        for mtl in libraries:
            out.append((f"mtllib {mtl.name}", mtl))
            try:
                text = mtl.read_bytes()
            except OSError:
                continue
            for line in text.replace(b"\r", b"\n").split(b"\n"):
                w = line.strip().split(None, 1)
                if len(w) > 1 and w[0].lower().startswith(b"map_"):
                    name = os.fsdecode(_map_file(w[1])[0])     # as the material reader takes it
                    out.append((f"map {mtl.name} {name}", mtl.parent / name))
    return out


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


#: how many times a batch starts its local pool again after a worker died (the pairs it held are run
#: again each time); past that they fail with :data:`LOST_WORKER`
POOL_RESTARTS = 3

#: a pair's error when its worker process kept dying
LOST_WORKER = (f"a worker process of the batch ended abruptly {POOL_RESTARTS + 1} times while this ran "
               "(killed: by the system when memory ran out?); rerun the batch with fewer --workers, or where "
               "there is more memory")


#: how many times a task's worker must die while it ran alone (nothing else running in the pool)
#: for the task to fail with :data:`LOST_ALONE`, and a pair's character's pairs not done yet with it
#: (once could be another program's memory; twice, the task needs more than the machine has)
LOST_ALONE_RUNS = 2

#: a task's error when its worker died each time it ran alone
LOST_ALONE = (f"a worker process of the batch ended abruptly the {LOST_ALONE_RUNS} times this ran alone "
              "(killed: by the system when memory ran out?); it needs more memory than the machine has free "
              "(fewer --workers would not help: nothing ran beside it): rerun the batch where there is more "
              "memory, or with a decimated mesh")


def _lost_too(label: str) -> str:
    """The error of a pair whose worker died when it ran alone after its character's pair ``label`` had
    failed with :data:`LOST_ALONE`: two of the character's pairs end the worker, so the character (its
    factorization, not one clip's poses) needs more than the machine has."""
    return (f"a worker process of the batch ended abruptly when this ran alone, as it did each of the "
            f"{LOST_ALONE_RUNS} times this character's pair {label} ran alone (killed: by the system when memory "
            "ran out?); the character needs more memory than the machine has free (fewer --workers would not "
            "help: nothing ran beside it): rerun the batch where there is more memory, or with a decimated mesh")


def _not_run(label: str) -> str:
    """The error of a pair not run because its character's pair ``label`` failed with :data:`LOST_ALONE`
    and another of its pairs with :func:`_lost_too`."""
    return (f"not run: this character's pair {label} ended the batch's worker each of the {LOST_ALONE_RUNS} times "
            "it ran alone (killed: by the system when memory ran out?), as this pair's solve of the same "
            "character would; rerun the batch where there is more memory, or with a decimated mesh")


_DASK_FIX = ("give each worker more memory (fewer `dask worker --nworkers` or --nthreads per machine, a higher "
             "--memory-limit) or rerun where there is more; the workers' logs say why they ended")


def _dask_runs(exc: BaseException | None) -> int | None:
    """How many Dask workers died running a task whose future ended with ``exc``, when it is
    ``distributed``'s ``KilledWorker`` (the scheduler gave the task up: ``allowed-failures`` + 1
    workers died while it ran); else None."""
    if exc is None or type(exc).__name__ != "KilledWorker" or not type(exc).__module__.startswith("distributed"):
        return None
    allowed = exc.args[2] if len(exc.args) > 2 else None
    return allowed + 1 if isinstance(allowed, int) and not isinstance(allowed, bool) else 0


def lost_dask_worker(runs: int) -> str:
    """A task's error when the Dask workers that ran it kept dying (``runs`` of them; 0: not known)."""
    return (f"the Dask workers this was handed to ended abruptly{f' ({runs} of them)' if runs else ''} before it "
            f"finished (killed: by the system or their nanny when memory ran out?); {_DASK_FIX}")


def _not_run_record(task: PairTask, error: str) -> dict:
    """The failed record of a pair that was not run (its correspondence failed, its character cannot fit)."""
    return {"kind": "pair", "character": task.character, "clip": task.clip, "outdir": task.outdir, "worker": None,
            "factorized": False, "frames": 0, "status": "failed", "seconds": 0.0, "error": error}


def _lost_worker(exc: BaseException | None) -> bool:
    """Whether a task's future ended because its pool's worker process died (the pool is broken)."""
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, BrokenProcessPool)


def _failure(exc: BaseException) -> dict:
    """The error fields of a task record: the one-line message of a user error, or an internal error."""
    if _lost_worker(exc):
        return {"status": "failed", "error": LOST_WORKER}
    if _dask_runs(exc) is not None:          # was "internal error: KilledWorker: ...", with a traceback
        return {"status": "failed", "error": lost_dask_worker(_dask_runs(exc))}
    if isinstance(exc, (DtviewerError, ValueError, OSError)):
        msg = str(exc) or type(exc).__name__
        if isinstance(exc, OSError) and getattr(exc, "filename", None) and exc.strerror:
            msg = f"{exc.filename}: {exc.strerror}"
        return {"status": "failed", "error": msg}
    return {"status": "failed", "error": f"internal error: {type(exc).__name__}: {exc}",
            "traceback": "".join(traceback.format_exception(exc))}


def _with_warnings(task_fn):
    """A task whose warnings (a mesh's notes, the float32 precision warning...) go into its record
    as ``"warnings"`` (one text each, in the order first seen), for the command to print as its
    own lines, instead of onto the worker's stderr (or a Dask worker's log) as raw Python warnings.
    On its process's main thread (the local pool, in-process runs) the task runs inside
    ``warnings.catch_warnings``; in another thread (a Dask worker's, whose threads share the
    warnings state) each task collects the warnings of its own thread
    (:func:`~dtviewer.core.thread_warnings.capture`; the readers' warnings blocks keep to the thread
    that opens them).
    Both under the filters the commands use (:func:`~dtviewer.core.errors.warning_filters`)."""
    import functools

    @functools.wraps(task_fn)
    def run(*args, **kwargs):
        import threading
        import warnings

        from .errors import warning_filters
        from .thread_warnings import capture

        if threading.current_thread() is not threading.main_thread():
            record, found = capture(task_fn, args, kwargs)
        else:
            with warnings.catch_warnings(record=True) as caught:
                warning_filters()
                record = task_fn(*args, **kwargs)
            found = [str(w.message) for w in caught]
        texts = list(dict.fromkeys(found))
        return {**record, "warnings": texts} if texts else record

    return run


@_with_warnings
def run_correspondence(task: CorrespondenceTask, force: bool = False) -> dict:
    """Compute (or reuse, when the saved file matches the meshes and markers) one correspondence."""
    from .correspondence import correspond, load_correspondence
    from .markers import MarkerError, load_markers
    from .meshio import load_mesh

    t0 = time.perf_counter()
    record = {"kind": "correspondence", "character": task.character, "source": task.source_name,
              "output": task.output, "worker": _worker_name()}
    try:
        source, target = load_mesh(task.source), load_mesh(task.target)
        markers = load_markers(task.markers, source, target)
        out = Path(task.output)
        if out.exists() and not force:
            try:
                corr = load_correspondence(out, source, target, markers)
                _remove_partial_files(out.parent, out.name)
                if _record_check(corr, source, target, markers):    # made before maps recorded the check
                    corr.save(out)
                _warn_fit(corr, source, target, markers, out, computed=False)
                return {**record, "status": "reused", **_check_entry(task, corr),
                        "seconds": time.perf_counter() - t0}
            except DtviewerError:
                pass   # made for other inputs: recompute
        try:
            corr = correspond(source, target, markers)
            _remove_partial_files(out.parent, out.name)
        except MarkerError as exc:   # name the markers file, as `dtviewer transfer --markers` does
            msg = str(exc)
            raise MarkerError(msg if msg.startswith(task.markers)
                              else f"{task.markers}: {msg.removeprefix('markers: ')}") from None
        _record_check(corr, source, target, markers)
        corr.save(out)
        _warn_fit(corr, source, target, markers, out)
        return {**record, "status": "computed", **_check_entry(task, corr),
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001  (a task reports, never raises)
        return {**record, **_failure(exc), "seconds": time.perf_counter() - t0}


def _warn_fit(corr, source, target, markers, out, computed: bool = True) -> None:
    """Warn of the map's fit as `dtviewer correspond` does (:func:`dtviewer.core.quality.warn_fit`:
    one line when it is ``check`` or ``poor``; the task's warnings carry it; the advice names the
    worst regions of a map ``computed`` now, a reused one is judged from its report): a map folded
    by wrong markers was transferred onto every clip of the character without a word."""
    from .quality import warn_fit

    warn_fit(corr.report, source, target, out, corr if computed else None, markers)


def _record_check(corr, source, target, markers) -> bool:
    """Put the pose check's record (:mod:`dtviewer.core.check_record`) into ``corr``'s report unless
    it holds a trusted one; whether it did."""
    from .check_record import KEY, file_hashes, make_record, trusted_record

    hashes = file_hashes(corr)
    if trusted_record(corr.report, hashes)[0] is not None:
        return False
    corr.report[KEY] = make_record(source, target, markers, hashes)
    return True


def _check_entry(task: CorrespondenceTask, corr) -> dict:
    """A correspondence task's ``pose_check`` (:func:`pose_check_entry`) and, when its references
    are not comparable, its ``warning`` line."""
    from .check_record import file_hashes, markers_doubt_line, warning_text

    hashes = file_hashes(corr)
    entry = pose_check_entry(corr.report, hashes)
    out = {"pose_check": entry}
    if entry["comparable"] is False and "mirrored" not in corr.report["check"].get("reasons", []):
        # (a mirrored target is said by the correspondence's own orientation warning)
        skip = "its pairs are transferred all the same"
        out["warning"] = (markers_doubt_line(corr.report, corr.report["check"], task.source, task.target,
                                             task.markers, skip=skip)
                          or warning_text(corr.report["check"], task.source, task.target, task.markers, skip=skip))
    return out


def pose_check_entry(report: dict | None, hashes: dict) -> dict:
    """What a correspondence's report says of the pose check (trusted for the file's ``hashes``:
    :func:`~dtviewer.core.check_record.trusted_record`), for the batch report: ``comparable``
    (True, False, or None: not checked), ``verdict`` (``COMPARABLE``, ``NOT COMPARABLE``, ``not
    checked``), ``summary``, ``score``, ``threshold``, ``preset``, ``regions`` (names) and, when not
    checked, ``why``."""
    from .check_record import UNTRUSTED, trusted_record, verdict_word

    rec, why = trusted_record(report, hashes)
    if rec is None:
        return {"comparable": None, "verdict": "not checked", "why": UNTRUSTED[why]}
    if not rec["ran"]:
        return {"comparable": None, "verdict": "not checked", "why": f"the check could not run: {rec.get('why')}"}
    return {"comparable": rec["comparable"], "verdict": verdict_word(rec), "summary": rec["summary"],
            "score": rec["score"], "threshold": rec["threshold"], "preset": rec["preset"],
            "regions": [r["name"] for r in rec.get("regions", [])]}


def _manifest_check(entry: dict | None) -> dict:
    """A pair manifest's ``pose_check``, as ``dtviewer transfer``'s: ``from`` (``recorded``: the map's
    record; None: not checked), ``comparable`` and ``summary`` (or why it was not checked)."""
    entry = entry or {"comparable": None, "why": "not checked"}
    checked = entry.get("comparable") is not None
    return {"from": "recorded" if checked else None, "comparable": entry.get("comparable"),
            "summary": entry.get("summary") if checked else entry.get("why")}


def _pair_check(task: PairTask, map_arrays: dict | None) -> dict:
    """A pair's ``pose_check`` (:func:`pose_check_entry`) from its correspondence file's record: the
    file's own hashes must be the record's (the file's are compared with the meshes when it is
    loaded); the identity map (no correspondence) has no markers to check with."""
    from .correspondence import CorrespondenceError
    from .reading import load_npz, parse_json, string_scalar

    if task.correspondence is None:
        return {"comparable": None, "verdict": "not checked", "why": "the identity map has no markers to check with"}
    where = str(task.correspondence)
    arrays = map_arrays if map_arrays is not None else load_npz(
        task.correspondence, CorrespondenceError, "correspondence file", "compute it again with dtviewer correspond")
    try:
        report = parse_json(string_scalar(arrays["report"], where, CorrespondenceError, "report"), where,
                            CorrespondenceError, "correspondence") if "report" in arrays else {}
        hashes = {k: string_scalar(arrays[k], where, CorrespondenceError, k)
                  for k in ("source_hash", "target_hash", "markers_hash")}
    except (KeyError, DtviewerError):
        report, hashes = {}, {"source_hash": ""}     # no hashes to trust a record by
    return pose_check_entry(report if isinstance(report, dict) else {}, hashes)


#: per process: solver key -> (source Mesh, target Mesh, solver, rig or None)
_SOLVERS: OrderedDict = OrderedDict()
_SOLVERS_LOCK = threading.Lock()
_KEY_LOCKS: dict = {}


def _solver(task: PairTask, hashes: dict, map_arrays: dict | None = None) -> tuple[Any, Any, Any, Any, bool]:
    """The factorized solver for the task's character and source (cached per process);
    ``map_arrays``: the correspondence file's arrays when the caller read them (:func:`_read_map`)."""
    from .correspondence import load_correspondence
    from .meshio import load_mesh
    from .subspace import SubspaceTransfer, load_target_basis
    from .transfer import Transfer

    o = task.options
    # the paths too: copies of one mesh under other names are other characters (the target's name,
    # its materials' mtllib and its warnings are its file's), as dtviewer transfer writes them
    key = json.dumps([str(task.target), str(task.source), hashes.get("target"), hashes.get("source"),
                      hashes.get("correspondence"),
                      hashes.get("markers"), hashes.get("map"), hashes.get("target_basis"), o["anchor"], o["solver"],
                      o["bounded"], o["tikhonov"], o["objective"], o["unmatched_weight"],
                      o["keep_cuts"]])
    with _SOLVERS_LOCK:
        lock = _KEY_LOCKS.setdefault(key, threading.Lock())
    with lock:        # two threads of one worker never factorize the same character twice
        with _SOLVERS_LOCK:
            if key in _SOLVERS:
                _SOLVERS.move_to_end(key)
                return (*_SOLVERS[key], False)
        source, target = load_mesh(task.source), load_mesh(task.target)
        mapping = None
        if task.correspondence is not None:
            mapping = load_correspondence(task.correspondence, source, target, arrays=map_arrays).pairs
        rig = None
        if task.target_basis is not None:
            rig = load_target_basis(task.target_basis, target)
            try:
                solver = SubspaceTransfer(target, rig, mapping, source=source, objective=o["objective"],
                                          bounds=(0.0, 1.0) if o["bounded"] else None, tikhonov=o["tikhonov"],
                                          unmatched_weight=o["unmatched_weight"])
            except ValueError as exc:
                raise BatchError(f"{task.source} -> {task.target}: {exc}") from None
        else:
            try:
                solver = Transfer(target, mapping, source=source, anchor=o["anchor"], backend=o["solver"],
                                  unmatched_weight=o["unmatched_weight"], keep_cuts=o["keep_cuts"])
            except ValueError as exc:
                raise BatchError(f"{task.source} -> {task.target}: {exc}") from None
        entry = (source, target, solver, rig)
        with _SOLVERS_LOCK:
            _SOLVERS[key] = entry
            while len(_SOLVERS) > CACHE_SIZE:
                _SOLVERS.popitem(last=False)
        return (*entry, True)


def map_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a correspondence file's triangle map (its ``pairs``, all a transfer reads of it):
    the same for every save of the same map, which the file's bytes are not (a zip's timestamps)."""
    return _read_map(path)[0]


def _read_map(path: str | os.PathLike) -> tuple[str, dict]:
    """``(map_sha256, the file's arrays)``: a map read once, for its hash and for the solver
    (``load_correspondence(..., arrays=)``)."""
    import numpy as np

    from .correspondence import CorrespondenceError
    from .reading import index_array, load_npz

    arrays = load_npz(path, CorrespondenceError, "correspondence file", "compute it again with dtviewer correspond")
    if "pairs" not in arrays:
        raise CorrespondenceError(f"{path}: holds no 'pairs'; it is not a correspondence file: compute it "
                                  "again (delete it and rerun the batch).")
    pairs = np.ascontiguousarray(index_array(arrays["pairs"], str(path), CorrespondenceError, "pairs"), np.int64)
    return hashlib.sha256(f"{pairs.shape}".encode() + pairs.tobytes()).hexdigest(), arrays


def pair_inputs(task: PairTask) -> tuple[dict, list]:
    """``(hashes by role, [(pose file, sha256)])`` of the files a pair reads."""
    hashes = {"target": file_sha256(task.target), "source": file_sha256(task.source)}
    fmt = task.options["format"]
    looks = looks_sha256(task.target, fmt)   # what of its materials the pair's outputs hold
    if looks is not None:                 # (none named: the key as before, the pairs kept)
        hashes["target_looks" if fmt in LOOKS_FORMATS else "target_mtllibs"] = looks
    if task.computed_from is not None:
        hashes["markers"] = file_sha256(task.computed_from)       # the map follows from markers + meshes
    elif task.correspondence is not None:
        hashes["correspondence"] = file_sha256(task.correspondence)
    if task.target_basis is not None:
        hashes["target_basis"] = file_sha256(task.target_basis)
    poses = [(str(p), file_sha256(p)) for p in pose_files(task)]
    return hashes, poses


def _keys_before(task: PairTask, hashes: dict, poses: list, options: dict) -> set[str]:
    """The keys a version before this one gave the pair for the same outputs: until the character's
    target was left out of a folder's poses, the key's poses held every file the specs matched, also
    the source's own file, which was never a frame (load_poses left it out).  A pair finished then
    whose folder or glob matched its source is the same pair (its frames the same bytes), so it keeps
    being skipped; one whose folder matched the target made that file a frame, so it is redone."""
    matched = _matched_poses(task)
    if not any(role == "source" for _, role in matched) or any(role == "target" for _, role in matched):
        return set()
    hash_of = dict(poses)
    old = [(str(p), hashes["source"] if role == "source" else hash_of[str(p)]) for p, role in matched]
    return {pair_key(hashes, old, options)}


def _keys_with_looks(task: PairTask, out: Path, hashes: dict, poses: list, options: dict) -> set[str]:
    """The key the version before this one gave a pair whose output format carries no looks (an OBJ,
    a PLY, an NPZ): it held every material file's bytes (``target_looks``) whatever the format, so a
    changed colour redid such pairs for the same outputs.  A pair finished then with its target's
    materials as they are now is the same pair: it keeps being skipped (one finished with other
    materials is redone, once)."""
    if task.options["format"] in LOOKS_FORMATS:
        return set()
    inputs = ((read_manifest(out) or {}).get("batch") or {}).get("inputs")
    if not isinstance(inputs, dict) or "target_looks" not in inputs:
        return set()
    full = looks_sha256(task.target)
    if full is None:
        return set()
    old = {k: v for k, v in hashes.items() if k != "target_mtllibs"}
    return {pair_key({**old, "target_looks": full}, poses, options)}


def _matched_poses(task: PairTask) -> list[tuple[Path, str | None]]:
    """``[(file, role)]`` of the files a pair's pose specs give
    (:func:`~dtviewer.core.meshio.expand_pose_paths`), in order: ``role`` is ``"source"`` or
    ``"target"`` for the source's or the character's target's own file matched by a folder or a
    glob (:func:`~dtviewer.core.meshio.pose_spec_expands`), which
    :func:`~dtviewer.core.meshio.load_poses` leaves out of the frames (with a warning), else None."""
    from .meshio import _same_file, expand_pose_paths, pose_spec_expands

    out: list[tuple[Path, str | None]] = []
    for spec in task.poses:
        expanded = pose_spec_expands(spec)
        for p in expand_pose_paths([spec]):
            role = None
            if expanded:
                role = "source" if _same_file(p, task.source) else "target" if _same_file(p, task.target) else None
            out.append((p, role))
    return out


def pose_files(task: PairTask) -> list[Path]:
    """The pose files a pair transfers: its specs' files without the source's and the character's
    target's own files that a folder or a glob matches (:func:`_matched_poses`), so that the pair's
    key and its manifest list exactly the poses used."""
    return [p for p, role in _matched_poses(task) if role is None]


#: options added after jobs were first run, with the value every run before them had: an option
#: at that value is left out of a pair's key, so the pairs finished before it keep their key (a
#: rerun after an upgrade skips them instead of redoing them); any other value is in the key
_LATER_OPTIONS = {"keep_cuts": False, "up_axis": "y"}


def pair_key(hashes: dict, poses: list, options: dict) -> str:
    """What makes a pair's outputs: input hashes and options (a change re-runs the pair)."""
    options = {k: v for k, v in options.items()
               if not (k in _LATER_OPTIONS and type(v) is type(_LATER_OPTIONS[k]) and v == _LATER_OPTIONS[k])}
    blob = json.dumps({"version": JOB_FORMAT_VERSION, "inputs": hashes, "poses": [h for _, h in poses],
                       "options": options}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def read_manifest(outdir: Path) -> dict | None:
    try:
        with open(outdir / MANIFEST, encoding="utf-8") as fh:
            data = json.load(fh)
        return data if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def _listed_outputs(outdir: Path, manifest: dict) -> list[Path]:
    """The files a manifest says it wrote, kept only when they are plain names inside ``outdir``."""
    names = {str(f.get("output", "")) for f in manifest.get("frames", []) if isinstance(f, dict)}
    for key in ("weights", "glb"):
        if isinstance(manifest.get(key), str):
            names.add(manifest[key])
    return [outdir / n for n in sorted(names) if n and n == Path(n).name and n not in (".", "..")]


def is_complete(outdir: Path, key: str | set[str], map_hash: str | None = None,
                poses: list[str] | None = None, target: str | os.PathLike | None = None) -> bool:
    """Whether ``outdir`` holds a finished pair made with ``key`` (or one of a set of keys: the
    pair's, and those a version before gave it, :func:`_keys_before`; its manifest, and every output it
    lists) and, for a map computed from markers, with the map whose :func:`map_sha256` is ``map_hash``
    (a manifest from before the map was recorded is taken on its key: markers and meshes), and, given
    the ``poses`` files the pair reads now, from files of those names: the key holds the poses' bytes,
    but the frames and their output files are named after the files, so poses renamed since are
    transferred again under their new names; and, given the pair's ``target``, with what the outputs
    hold of its path as it is now (:func:`_same_target_refs`)."""
    manifest = read_manifest(outdir)
    entry = (manifest or {}).get("batch") or {}
    if manifest is None or not any(entry.get("key") == k for k in ({key} if isinstance(key, str) else key)):
        return False
    made_with = entry.get("map")
    if map_hash is not None and isinstance(made_with, dict) and made_with.get("sha256") != map_hash:
        return False
    if poses is not None and _pose_names(manifest) not in (None, _name_runs([Path(p).name for p in poses])):
        return False
    if target is not None and not _same_target_refs(manifest, Path(target), outdir):
        return False
    return all(p.is_file() for p in _listed_outputs(outdir, manifest))


def _same_target_refs(manifest: dict, target: Path, outdir: Path) -> bool:
    """Whether what a pair's outputs hold of its target's path is what they would hold now: the key
    holds the target's bytes, but its file's name is the GLB node's and the USD prim's, and an OBJ's
    ``mtllib`` names the target's material libraries by their path from the pair's folder, so a target
    renamed, or moved (the whole library moved, the output folder kept), was skipped with the old name
    or with ``mtllib`` lines naming no file.  A USD layer references its textures' images by their
    paths from the pair's folder too: a textured USD pair whose target's folder is another than the one
    it was made from (a moved library) is made again (it was skipped, its textures naming no file).
    What the manifest does not record is not compared."""
    recorded = manifest.get("target")
    if isinstance(recorded, str) and recorded and Path(recorded).stem != target.stem:
        return False
    surface = manifest.get("surface")
    if manifest.get("output_format") in ("usd", "usda") and isinstance(surface, dict) \
            and surface.get("texture_coordinates") and isinstance(recorded, str) and recorded \
            and os.path.normpath(Path(recorded).parent) != os.path.normpath(target.parent) \
            and any(name.startswith(("map ", "image ")) and q is not None and q.is_file()
                    for name, q in _look_files(target)):
        return False
    refs = surface.get("mtllib") if isinstance(surface, dict) else None
    if not isinstance(refs, list):
        return True
    from .surface import mtllib_reference

    now = [r for r in (mtllib_reference(q, outdir) for name, q in _look_files(target)
                       if name.startswith("mtllib ") and q is not None and q.is_file()) if r is not None]
    return refs == now


def _pose_names(manifest: dict) -> list[str] | None:
    """The names of the pose files a pair's manifest says its frames came from (``frames[].source_pose``;
    an ``.npz``'s frames once), or None when it does not say."""
    frames = manifest.get("frames")
    if not isinstance(frames, list) or not frames:
        return None
    names = [f.get("source_pose") if isinstance(f, dict) else None for f in frames]
    if not all(isinstance(n, str) and n for n in names):
        return None
    return _name_runs([Path(n).name for n in names])


def _name_runs(names: list[str]) -> list[str]:
    """``names`` with each run of one name kept once (an ``.npz``'s frames, a file given twice in a row)."""
    return [n for i, n in enumerate(names) if i == 0 or names[i - 1] != n]


@_with_warnings
def run_pair(task: PairTask, force: bool = False) -> dict:
    """Run one pair (or skip it when its outputs are complete for the same inputs); never raises.

    Returns a record: ``status`` (done / skipped / failed), ``seconds``,
    ``frames``, ``error`` (the one-line message ``dtviewer transfer`` would
    print), ``factorized`` (this call built the solver), ``worker``.
    """
    t0 = time.perf_counter()
    record = {"kind": "pair", "character": task.character, "clip": task.clip, "outdir": task.outdir,
              "worker": _worker_name(), "factorized": False, "frames": 0}
    try:
        out = Path(task.outdir)
        hashes, poses_hashes = pair_inputs(task)
        key = pair_key(hashes, poses_hashes, task.options)
        # a computed map is checked apart from the key (pairs finished before it was recorded keep theirs)
        map_hash, map_arrays = _read_map(task.correspondence) if task.computed_from is not None else (None, None)
        record["pose_check"] = _pair_check(task, map_arrays)
        if not force and is_complete(out, {key} | _keys_before(task, hashes, poses_hashes, task.options)
                                     | _keys_with_looks(task, out, hashes, poses_hashes, task.options), map_hash,
                                     poses=[p for p, _ in poses_hashes], target=task.target):
            if not _tidy(out, lambda: _refresh_provenance(task, out, hashes, poses_hashes)):
                # its manifest's paths cannot be said for the inputs as they are now: made again
                record.update(_transfer_pair(task, out, hashes, poses_hashes, key, map_hash, map_arrays,
                                             pose_check=record["pose_check"]))
                return {**record, "status": "done", "seconds": time.perf_counter() - t0}
            manifest = read_manifest(out) or {}
            return {**record, "status": "skipped", "frames": len(manifest.get("frames", [])),
                    "seconds": time.perf_counter() - t0}
        record.update(_transfer_pair(task, out, hashes, poses_hashes, key, map_hash, map_arrays,
                                     pose_check=record["pose_check"]))
        return {**record, "status": "done", "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001  (a task reports, never raises)
        return {**record, **_failure(exc), "seconds": time.perf_counter() - t0}


def _transfer_pair(task: PairTask, out: Path, hashes: dict, poses_hashes: list, key: str,
                   map_hash: str | None, map_arrays: dict | None = None, pose_check: dict | None = None) -> dict:
    """Solve and write one pair through the export path of ``dtviewer transfer`` (free vertices:
    :func:`~dtviewer.core.transfer_export.export_transfer_iter`; a rig:
    :func:`~dtviewer.core.rig_export.export_rig_sequence`): staged, the manifest last, which records
    ``pose_check`` (:func:`pose_check_entry`) as ``transfer`` does: ``from``, ``comparable``, ``summary``."""
    from .meshio import load_poses, pose_paths
    from .progress import run
    from .rig_export import export_rig_sequence
    from .transfer_export import export_transfer_iter
    from .usd import require_pxr

    o = task.options
    fmt = o["format"]
    if fmt in ("usd", "usda"):
        require_pxr()
    pose_paths(task.poses, task.source, task.target)   # a folder load_poses refuses, before the factorization
    t_solve = time.perf_counter()
    source, target, solver, rig, factorized = _solver(task, {**hashes, "map": map_hash}, map_arrays)
    poses = load_poses(task.poses, source, target)   # a folder's target file is no pose, as in transfer
    # a target turned relative to the source: said as dtviewer transfer says it (Transfer.orientation)
    orientation = getattr(solver, "orientation", None)
    turned = orientation.message() if orientation is not None else None
    if turned and orientation.kind != "turned":
        from .align import OrientationWarning

        warnings.warn(f"{task.target}: {turned}", OrientationWarning, stacklevel=2)
    warning = None
    cut = solver.opening_cut(poses.vertices)
    if cut is not None and rig is None:
        warning = (f"{task.source}: " + cut.message(poses.names[cut.pose], "set keep_cuts = true in the job's "
                                                     "options (or pass --keep-cuts)"))
    elif cut is not None:              # the rig cannot open the target's cut (see subspace.rig_opening_cut)
        from .subspace import RIG_JOINED

        warning = (f"{task.source}: " + cut.message(poses.names[cut.pose], "drive a rig whose blendshapes open "
                                                     "them", joined=RIG_JOINED))
    _remove_partial_files(out)
    corr = None
    if task.correspondence is not None:
        corr = os.path.relpath(task.correspondence, out) if task.computed_from else task.correspondence
    extra = {"batch": {"job": task.job, "character": task.character, "clip": task.clip, "key": key,
                       "inputs": {role: {"path": _input_path(task, role), "sha256": h} for role, h in hashes.items()},
                       "poses": [{"path": p, "sha256": h} for p, h in poses_hashes], "options": task.options,
                       **({"map": {"path": corr, "sha256": map_hash}} if map_hash is not None else {})},
             "pose_check": _manifest_check(pose_check)}
    if rig is None:
        done = run(export_transfer_iter(
            out, target, poses.vertices, poses.names, transfer=solver, fmt=fmt, source_paths=poses.paths,
            normals=o["normals"], fps=o["fps"], meters_per_unit=o["meters_per_unit"], up_axis=o["up_axis"], force=True,
            source=task.source, target_path=task.target, correspondence_path=corr, anchor=o["anchor"],
            manifest_extra=extra, replaced="remove"))
        write_seconds = done.write_seconds
    else:
        from .transfer_export import unmatched_share

        weights, result = run(solver.sequence(poses.vertices))
        from .subspace import warn_root_motion   # a rig's meshes do not follow the source's motion as a whole

        warn_root_motion(source, poses.vertices, target, result, poses.names, task.source,
                         "move the rig's node by the poses' motion, or give the character no target_basis")
        t_write = time.perf_counter()
        run(export_rig_sequence(
            out, target.faces, rig, weights, result, poses.names, fmt, force=True, normals=o["normals"],
            fps=o["fps"], meters_per_unit=o["meters_per_unit"], up_axis=o["up_axis"], name=target.name,
            surface=target.surface, source=task.source,
            target=task.target, correspondence=corr, anchor=o["anchor"], source_paths=poses.paths,
            manifest_extra={"rig": task.target_basis, "objective": o["objective"], "bounded": o["bounded"],
                            "tikhonov": o["tikhonov"], "unmatched_weight": o["unmatched_weight"],
                            "keep_cuts": o["keep_cuts"], "target_unmatched": unmatched_share(target, solver.unmatched), **extra},
            replaced="remove"))
        write_seconds = time.perf_counter() - t_write
    solve_seconds = time.perf_counter() - t_solve - write_seconds
    return {"frames": len(poses), "factorized": factorized, "solve_seconds": solve_seconds,
            **({"warning": warning} if warning else {}), **({"orientation": turned} if turned else {})}


def _tidy_lost(task: PairTask | CorrespondenceTask, existed: set) -> None:
    """Remove what the ended or dead workers of a task left (its folder's lock, staging folder and
    ``.part`` files; the pair's folder and its character's when this run made them and they are left
    empty): for a task that failed with :data:`LOST_WORKER`, and for the tasks an interrupted run ended."""
    if isinstance(task, PairTask):
        folder = Path(task.outdir)
        if folder.is_dir():                 # a pair still queued made no folder: make none
            _tidy(folder)
        for made in (folder, folder.parent):
            if made not in existed and made.is_dir() and not any(made.iterdir()):
                made.rmdir()
    else:
        _remove_partial_files(Path(task.output).parent, Path(task.output).name)


def _tidy(folder: Path, then=None) -> bool:
    """Remove what a writer killed after committing a finished pair left in its folder (its lock,
    staging folder, ``.part`` files: :func:`_remove_partial_files`), unless a live writer holds the
    folder; ``then()``, called while the folder is held, may do more there (its result is returned;
    True when the folder is busy: the live writer's work is left alone)."""
    from .atomic import OutputBusy, StagedOutput

    try:
        with StagedOutput(folder, [], force=True, manifest=None):
            _remove_partial_files(folder)
            return then() if then is not None else True
    except OutputBusy:
        return True


def _provenance(task: PairTask, out: Path, hashes: dict, poses_hashes: list) -> dict:
    """The paths a finished pair's manifest records of its inputs, as a run now would write them
    (:func:`_transfer_pair`): ``source``, ``target``, ``correspondence`` (a computed map's path from
    the pair's folder), the rig's, the job file's, each input's and each pose file's."""
    from .names import text_name

    corr = None
    if task.correspondence is not None:
        corr = os.path.relpath(task.correspondence, out) if task.computed_from else task.correspondence
    return {"source": text_name(task.source), "target": text_name(task.target),
            "correspondence": text_name(corr) if corr else None, "map": corr, "rig": task.target_basis,
            "job": task.job, "inputs": {role: _input_path(task, role) for role in hashes},
            "poses": [p for p, _ in poses_hashes]}


def _refresh_provenance(task: PairTask, out: Path, hashes: dict, poses_hashes: list) -> bool:
    """Make a skipped pair's manifest say where its inputs are now: the pair is skipped because the
    bytes it was made from are the same, but after the clip library (or a target, a rig, the job
    file) was moved its manifest named the old paths, which name no file (or another one).  Only the
    manifest is written again (atomically), its outputs are left as they are; nothing is written when
    it is true already.  False when its frames' pose files cannot be matched to the poses now (the
    pair is made again)."""
    from .atomic import atomic_write_json
    from .names import text_name

    manifest = read_manifest(out)
    if manifest is None:
        return False
    now = _provenance(task, out, hashes, poses_hashes)
    new = copy.deepcopy(manifest)
    entry = new.get("batch") if isinstance(new.get("batch"), dict) else {}
    for k in ("source", "target", "correspondence"):
        if k in new:
            new[k] = now[k]
    if "rig" in new and now["rig"] is not None:
        new["rig"] = now["rig"]
    if "job" in entry:
        entry["job"] = now["job"]
    if isinstance(entry.get("map"), dict) and now["map"] is not None:
        entry["map"]["path"] = now["map"]
    for role, info in (entry.get("inputs") or {}).items():
        if isinstance(info, dict) and now["inputs"].get(role) is not None:
            info["path"] = now["inputs"][role]
    recorded = entry.get("poses")
    if isinstance(recorded, list):
        paths = now["poses"]
        if len(recorded) != len(paths):      # a key of before (_keys_before): every file the specs matched
            paths = [str(p) for p, _ in _matched_poses(task)]
        if len(recorded) != len(paths) or not all(isinstance(r, dict) for r in recorded):
            return False
        moved: dict[str, str] = {}
        for r, path in zip(recorded, paths):
            if moved.setdefault(text_name(str(r.get("path"))), text_name(path)) != text_name(path):
                return False                       # one old path, two files now: say nothing false
            r["path"] = path
        for f in new.get("frames") or []:
            if isinstance(f, dict) and isinstance(f.get("source_pose"), str) and f["source_pose"] in moved:
                f["source_pose"] = moved[f["source_pose"]]
            elif isinstance(f, dict):
                return False
    if new != manifest:
        atomic_write_json(out / MANIFEST, new, indent=1)
    return True


#: the temporary file of an older dtviewer's atomic write, which records no writer:
#: ``.<name>.<8 random characters>.part`` (``tempfile.mkstemp``'s)
_UNRECORDED_PART = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.part$")

#: how long ago an older dtviewer's ``.part`` file must have been last written for the batch to take it
#: for a killed write's leftover (a live write writes it, or renames it, within moments)
UNRECORDED_PART_AGE = 24 * 3600.0


def _remove_partial_files(folder: Path, name: str | None = None) -> None:
    """Delete the temporary files (``.<name>.*.part``, every name when ``name`` is None; see
    :mod:`.atomic`) that a killed earlier run of this task left in ``folder``: an atomic write that was
    never renamed into place.  Only those whose recorded writer no longer runs go: another batch on the
    same folder, or a ``transfer`` into it, may be writing one now.  An older dtviewer's, whose name
    records no writer (:data:`_UNRECORDED_PART`), goes when it was last written more than
    :data:`UNRECORDED_PART_AGE` ago and no process this one can see has it open (a live write is
    possible, if unlikely: an older dtviewer writing into the folder now; it writes its file, or
    renames it, within moments); younger ones are left (the output's locked writer,
    :class:`~.atomic.StagedOutput`, still removes those of the names it writes)."""
    from .atomic import glob_escape, part_writer, writer_runs

    if not folder.is_dir():
        return
    unrecorded = []
    for p in folder.glob(f".{'*' if name is None else glob_escape(name)}.*.part"):
        if p.is_symlink() or not p.is_file():
            continue
        writer = part_writer(p)
        if writer is None:
            old = _UNRECORDED_PART.match(p.name)
            if old is not None and (name is None or old.group("name") == name):
                unrecorded.append(p)
        elif (name is None or writer[0] == name) and not writer_runs(writer[1], writer[2]):
            p.unlink(missing_ok=True)
    now = time.time()
    aged = []
    for p in unrecorded:
        try:
            st = p.stat()
        except OSError:
            continue
        if now - st.st_mtime > UNRECORDED_PART_AGE:
            aged.append((p, (st.st_dev, st.st_ino)))
    held = _open_files({key for _, key in aged}) if aged else set()
    for p, key in aged:
        if key not in held:
            p.unlink(missing_ok=True)


def _open_files(files: set[tuple[int, int]]) -> set[tuple[int, int]]:
    """Which of ``files`` (``(st_dev, st_ino)``) a process this one can see has open (Linux's
    ``/proc/<pid>/fd``; other users' processes are not seen, and without /proc none is)."""
    held = set()
    try:
        pids = [d for d in os.listdir("/proc") if d.isdigit()]
    except OSError:
        return held
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                st = os.stat(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if (st.st_dev, st.st_ino) in files:
                held.add((st.st_dev, st.st_ino))
    return held


def _input_path(task: PairTask, role: str) -> str:
    return {"target": task.target, "target_looks": task.target, "target_mtllibs": task.target, "source": task.source,
            "markers": task.computed_from,
            "correspondence": task.correspondence, "target_basis": task.target_basis}[role]


# ---------------------------------------------------------------------------
# executors and the driver


class LocalExecutor:
    """A process pool over this machine's cores (``workers``, default ``os.cpu_count()``).

    Worker processes are forked from a fork server that has imported the
    solver once (``spawn`` where there is no fork server, on Windows), with one
    BLAS thread each (one solve per core, no oversubscription; Dask's workers
    do the same).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        import multiprocessing

        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self._saved = {k: os.environ.get(k) for k in _THREAD_VARS}
        for k in _THREAD_VARS:
            os.environ[k] = "1"          # inherited by the spawned workers
        if "forkserver" in multiprocessing.get_all_start_methods():
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload([__name__, *(f"{__package__}.{m}" for m in _WARM)])
            _start_forkserver()
        else:
            context = multiprocessing.get_context("spawn")
        self._context = context
        from .atomic import process_start

        self._batch = (os.getpid(), process_start(os.getpid()))   # the workers end when this process does
        self.pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._context, initializer=warm_up,
                                      initargs=self._batch)

    def restart(self, pending: set) -> set:
        """A new pool after a worker died (killed: the kernel's OOM killer picks the biggest process, a
        worker holding a factorized character), which breaks the pool: every task it held fails with
        ``BrokenProcessPool``.  Waits for the old pool's ``pending`` futures (they all end at once) and
        returns those that ended so, to be submitted again; the others hold their results."""
        cf.wait(pending)
        lost = {f for f in pending if _lost_worker(f.exception())}
        with contextlib.suppress(Exception):
            self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = self._new_pool()
        return lost

    def submit(self, fn, *args):
        from .errors import uninterruptible

        # the first submit starts the workers: Ctrl-C waits until they are all started (and known to
        # the pool, which ends them), not one half made that dies with a traceback on the screen
        with uninterruptible():
            try:
                return self.pool.submit(fn, *args)
            except cf.BrokenExecutor as exc:     # a worker died: the task fails as those the pool held
                fut: cf.Future = cf.Future()
                fut.set_exception(exc)
                fut.dtviewer_unsent = True       # (it did not run: not one of its tries)
                return fut

    def wait(self, pending: set) -> set:
        done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        return done

    def result(self, fut) -> dict:
        return fut.result()

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down: after its tasks, or (``cancel``) now, running tasks included: their
        workers are ended (SIGTERM), so a worker inside a long C call (CHOLMOD's factorization keeps
        the interpreter lock) does not keep the batch waiting for that call and its pair."""
        workers = list((getattr(self.pool, "_processes", None) or {}).values()) if cancel else []
        for proc in workers:
            proc.terminate()
        for proc in workers:
            proc.join(30)
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _start_forkserver() -> None:
    """Start multiprocessing's fork server with SIGINT blocked, so it and the workers it forks never
    take Ctrl-C (the batch's own process does, and ends them): the fork server ignores SIGINT only
    once its preload has imported the solver, and Ctrl-C during that import printed its traceback
    (the resource tracker is started so by multiprocessing itself).  A signal to this process meanwhile waits the few milliseconds of the start, it is not lost."""
    import signal
    from multiprocessing import forkserver, resource_tracker

    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        return
    resource_tracker.ensure_running()   # first: its own start unblocks SIGINT when it is done
    saved = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, saved)


_WARM = ("correspondence", "export", "meshio", "subspace", "transfer")


def warm_up(batch_pid: int | None = None, batch_start: str = "") -> None:
    """Import what the tasks use when a worker starts, not inside its first task; and, given the
    batch process (its pid and start time), end this worker when that process is gone (a ``kill -9``,
    the OOM killer): else the pool's workers, and the fork server they come from, ran on for ever,
    still finishing the pairs queued to them and writing into the output folder while the batch was
    run again."""
    import importlib

    if batch_pid is not None:
        _end_with(batch_pid, batch_start)
    for m in _WARM:
        importlib.import_module(f"{__package__}.{m}")


#: how often a pool worker looks whether the batch process still runs (seconds)
_BATCH_POLL_SECONDS = 0.5


def _batch_runs(pid: int, start: str) -> bool:
    """Whether process ``pid`` started at ``start`` runs (a zombie, killed but not yet reaped, does not)."""
    from .atomic import writer_runs

    if not writer_runs(pid, start):
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True


def _end_with(batch_pid: int, batch_start: str) -> None:
    """A daemon thread that ends this worker when the batch process ``batch_pid`` is gone, and the fork
    server this worker was forked from (its parent, when that is not the batch), which has no one to
    serve then either."""
    import signal

    server = os.getppid() if os.getppid() != batch_pid else None

    def watch() -> None:
        while _batch_runs(batch_pid, batch_start):
            time.sleep(_BATCH_POLL_SECONDS)
        if server is not None and os.getppid() == server:
            with contextlib.suppress(OSError):
                os.kill(server, signal.SIGKILL)
        os._exit(128 + signal.SIGKILL)

    threading.Thread(target=watch, name="dtviewer-batch-parent", daemon=True).start()


def connect_dask(address: str, timeout: float = 30.0):
    """A ``distributed.Client`` for the scheduler at ``address`` (needs the ``[cluster]`` extra)."""
    try:
        import distributed
    except ImportError:
        raise BatchError(MISSING_CLUSTER) from None
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise BatchError(f"--scheduler {address}: cannot reach a Dask scheduler there ({exc}); start one "
                         "with `dask scheduler` or check the address.") from None


class DaskExecutor:
    """The same tasks on an existing ``dask.distributed`` cluster (workers must see the same paths)."""

    name = "dask"

    def __init__(self, address: str) -> None:
        self.address = address
        self.client = connect_dask(address)
        self.workers = len(self.client.scheduler_info().get("workers", {}))
        self._completed = None

    def submit(self, fn, *args):
        import distributed

        fut = self.client.submit(fn, *args, pure=False)
        if self._completed is None:    # made from a future: it finds the client through it
            self._completed = distributed.as_completed([fut], loop=self.client.loop, with_results=False)
        else:
            self._completed.add(fut)
        return fut

    def wait(self, pending: set) -> set:
        return {next(self._completed)}

    def result(self, fut) -> dict:
        return fut.result()

    def close(self, cancel: bool = False) -> None:
        if cancel and self._completed is not None:
            self.client.cancel(list(self._completed.futures))
        self.client.close()


@dataclass
class BatchReport:
    """What a batch did: one record per correspondence and per pair (see :func:`run_pair`)."""

    job: str
    outdir: str
    scheduler: str
    workers: int
    correspondences: list[dict] = field(default_factory=list)
    pairs: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    interrupted: bool = False

    def counts(self) -> dict[str, int]:
        out = {"done": 0, "skipped": 0, "failed": 0}
        for r in self.pairs:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    def not_comparable(self) -> list[str]:
        """``character/clip`` of the pairs whose references the pose check found not comparable."""
        return [f"{r['character']}/{r['clip']}" for r in self.pairs
                if (r.get("pose_check") or {}).get("comparable") is False]

    @property
    def failed(self) -> bool:
        return self.interrupted or any(r["status"] == "failed" for r in self.pairs) \
            or any(r["status"] == "failed" for r in self.correspondences)

    def to_dict(self) -> dict:
        d = asdict(self)
        d = {"format": "dtviewer-batch-report", "version": 1, **d, "summary": self.counts(),
             "not_comparable": self.not_comparable(),
             "factorizations": sum(1 for r in self.pairs if r.get("factorized")),
             "correspondences_computed": sum(1 for r in self.correspondences if r["status"] == "computed")}
        return d

    def save(self, path: str | os.PathLike) -> Path:
        from .atomic import atomic_write_json

        path = Path(path)
        atomic_write_json(path, self.to_dict(), indent=1)
        return path


#: the mark of the batch writing an output folder, beside its lock (a ``flock``, which some network
#: file systems honour only within one host: two hosts' batches could both write the folder)
RUN_MARK = ".dtviewer-batch.json"
#: how often the batch writing a folder renews its mark's modification time (seconds)
HEARTBEAT_SECONDS = 30.0
#: how long another host's mark may go without a heartbeat before a batch takes the folder over
STALE_SECONDS = 10 * 60.0


class RunMark:
    """The host-independent guard of an output folder: ``OUTDIR/.dtviewer-batch.json``, made only
    where there is none (a hard link of a complete file, which fails when the name exists, also on
    NFS), holding the batch's host, pid, process start and start time, and its modification time
    renewed every :data:`HEARTBEAT_SECONDS` while the batch runs.  Another batch refuses the folder
    (:class:`~dtviewer.core.atomic.OutputBusy`, naming the host and the pid) while the mark is fresh,
    takes over one with no heartbeat for :data:`STALE_SECONDS` (saying so), and one of its own host
    whose process no longer runs at once.  Ages are measured against the folder's file system's
    clock (a file just written there), not this host's."""

    def __init__(self, outdir: str | os.PathLike) -> None:
        import secrets

        self.folder = Path(outdir)
        self.path = self.folder / RUN_MARK
        self.token = secrets.token_hex(8)
        self.lost: dict | None = None       # another batch's mark, found by a heartbeat in our mark's place
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._held = False
        self._made: dict = {}

    def _info(self) -> dict:
        import sys

        from . import atomic

        return {"format": "dtviewer-batch-run", "version": 1, "host": atomic._host_name(), "pid": os.getpid(),
                "process_start": atomic.process_start(os.getpid()),
                "started": time.strftime("%Y-%m-%d %H:%M:%S %z"), "token": self.token,
                "command": " ".join(sys.argv)[:300]}

    def acquire(self) -> "RunMark":
        from .atomic import OutputError, atomic_write_json
        from .errors import os_error_message

        own = self.folder / f".dtviewer-batch.{self.token}.json"
        self._made = self._info()
        atomic_write_json(own, self._made, indent=1)
        try:
            for _ in range(8):
                try:
                    os.link(own, self.path)
                except FileExistsError:
                    self._refuse_or_take_over(own.stat().st_mtime)
                    continue
                except OSError as exc:
                    raise OutputError(f"{self.folder}: cannot write there ({os_error_message(exc, None)}).",
                                      exc.errno) from None
                self._held = True
                break
        finally:
            own.unlink(missing_ok=True)
        if not self._held:
            raise OutputError(f"{self.path}: other batches keep making this file; wait for them to finish, or "
                              "choose another output folder (-o).")
        self._thread = threading.Thread(target=self._beat_until_stopped, name="dtviewer-batch-heartbeat",
                                        daemon=True)
        self._thread.start()
        return self

    def _read(self, path: Path | None = None) -> dict:
        try:
            data = json.loads((path or self.path).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def _refuse_or_take_over(self, now: float) -> None:
        """The folder holds another batch's mark: refuse while it is fresh, else take it over; ``now``:
        the folder's file system's time."""
        from . import atomic

        info = self._read()
        try:
            age = now - self.path.stat().st_mtime
        except FileNotFoundError:
            return                          # gone meanwhile: make ours
        host, pid = str(info.get("host") or "an unknown host"), info.get("pid")
        who = f"pid {pid} on {host}, since {info.get('started', '?')}"
        if host == atomic._host_name():
            if isinstance(pid, int) and not isinstance(pid, bool) and \
                    atomic.writer_runs(pid, str(info.get("process_start") or "")):
                raise atomic.OutputBusy(f"{self.folder}: another dtviewer batch is writing this output folder "
                                        f"({who}); wait for it to finish, or choose another output folder (-o).")
            why = f"the batch of {who} no longer runs"
        elif age < STALE_SECONDS:
            raise atomic.OutputBusy(
                f"{self.folder}: another dtviewer batch is writing this output folder ({who}; its last heartbeat "
                f"{max(age, 0.0):.0f} s ago); wait for it to finish, or choose another output folder (-o) (a batch "
                f"not heard from for {STALE_SECONDS / 60:.0f} minutes, killed or its host down, is taken over).")
        else:
            why = f"the batch of {who} has not been heard from for {age / 60:.0f} minutes (killed, or its host down?)"
        # take over: move the stale mark aside (one batch does; the others find no file), and keep it
        # only if it is the one judged stale (else another batch's fresh mark was moved: put it back)
        aside = self.folder / f".dtviewer-batch.{self.token}.stale"
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return
        try:
            if self._read(aside).get("token") != info.get("token"):
                with contextlib.suppress(FileExistsError):
                    os.link(aside, self.path)
                return
        finally:
            aside.unlink(missing_ok=True)
        from .errors import DtviewerWarning

        warnings.warn(f"{self.folder}: taken over from another dtviewer batch: {why}.", DtviewerWarning,
                      stacklevel=3)

    def beat(self) -> bool:
        """Renew the mark's modification time (made again when it was removed); False (and
        :attr:`lost` set) when it is another batch's.  A mark that cannot be read now (a network file
        system's hiccup) is left for the next beat."""
        try:
            info = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            info = self._make_again()
        except (OSError, ValueError):
            return True
        if not isinstance(info, dict) or info.get("token") != self.token:
            self.lost = info if isinstance(info, dict) else {}
            return False
        with contextlib.suppress(OSError):
            os.utime(self.path)
        return True

    def _make_again(self) -> dict:
        """Our mark, made again where it was removed; or the one another batch made there meanwhile."""
        from .atomic import atomic_write_json

        own = self.folder / f".dtviewer-batch.{self.token}.json"
        try:
            atomic_write_json(own, self._made, indent=1)
            os.link(own, self.path)
            return self._made
        except FileExistsError:
            return self._read()
        except (OSError, DtviewerError):
            return self._made              # (the next beat tries again)
        finally:
            own.unlink(missing_ok=True)

    def check(self) -> None:
        """Raise :class:`~dtviewer.core.atomic.OutputBusy` when a heartbeat found the mark another
        batch's: that batch took the folder over (this one was not heard from for
        :data:`STALE_SECONDS`: suspended, or its file system unreachable), and both would write it."""
        from .atomic import OutputBusy

        if self.lost is not None:
            info = self.lost
            raise OutputBusy(f"{self.folder}: another dtviewer batch (pid {info.get('pid', '?')} on "
                             f"{info.get('host', 'an unknown host')}) took this output folder over, this batch "
                             f"not having been heard from for {STALE_SECONDS / 60:.0f} minutes (suspended, or the "
                             "folder unreachable?); this batch stops: rerun it when that one has finished.")

    def _beat_until_stopped(self) -> None:
        while not self._stop.wait(HEARTBEAT_SECONDS):
            if not self.beat():
                return

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._held and self._read().get("token") == self.token:
            self.path.unlink(missing_ok=True)
        self._held = False


def batch_iter(job: Job, outdir: str | os.PathLike, executor, *, force: bool = False,
               planned: BatchPlan | None = None) -> Work[BatchReport]:
    """Run ``job`` on ``executor``; yields ``Progress("batch", pairs finished, pairs, data=record)``.

    Correspondence tasks go first; a pair waits for its correspondence (and
    fails with its error if it failed).  Pairs are submitted grouped by
    character, so a worker mostly reuses the solver it has factorized.  Closing
    the generator cancels what has not started.  Returns the
    :class:`BatchReport` (also written to ``OUTDIR/batch-report.json``).

    ``planned``: the :func:`prepare` of this job and folder, already checked (the command's, made
    before it starts the workers); planned here when None.
    """
    t0 = time.perf_counter()
    outdir = Path(outdir).resolve()
    if planned is None:
        planned = prepare(job, outdir)
    elif planned.job is not job or planned.outdir != outdir:
        raise ValueError(f"the plan given is of {planned.job.path} into {planned.outdir}, not of "
                         f"{job.path} into {outdir}")
    corr_tasks, pair_tasks = planned.correspondences, planned.pairs
    # the pairs' folders (and their characters') that exist before the run: an interrupted run
    # removes the ones it made and left empty, not these
    existed = {p for t in pair_tasks for p in (Path(t.outdir), Path(t.outdir).parent) if p.is_dir()}
    report = BatchReport(job=str(job.path), outdir=str(outdir), scheduler=getattr(executor, "address", "local"),
                         workers=executor.workers)
    waiting: dict[str, list[PairTask]] = {}
    pending: dict[Any, Any] = {}
    finished = 0
    total = len(pair_tasks)
    frames = 0
    for t in pair_tasks:
        if t.computed_from is not None:
            waiting.setdefault(t.correspondence, []).append(t)
    # one batch at a time in a folder (a second is refused at once, not after its solves at the pairs'
    # locks), and the report there is this run's: the previous one goes now, so a run killed midway
    # leaves none (as an export leaves no manifest) instead of the last run's, all done
    from .atomic import OutputLock

    lock = OutputLock(outdir, folder=True)
    mark = RunMark(outdir)         # and across hosts, which the lock may not be on a network file system
    try:
        lock.acquire()
        try:
            mark.acquire()
        except BaseException:
            lock.release()
            raise
    except BaseException:
        executor.close(cancel=True)
        raise
    try:
        (outdir / REPORT).unlink(missing_ok=True)
    except OSError:
        pass               # saving the report says what is wrong with the folder
    stopped = False    # interrupted (Ctrl-C, SIGTERM, close()): end the running tasks, don't wait
    # the local pool is handed as many tasks as it has workers, the rest wait here: when a worker dies
    # (which breaks the pool) the tasks lost are those that ran, not the whole queue; a task lost
    # once runs alone, so the one that kills its worker is told from those that ran beside it
    local = hasattr(executor, "restart")
    backlog: deque = deque()
    lost: dict[int, int] = {}            # id(task): times its worker died while it ran
    alone: dict[int, int] = {}           # id(task): of those, the times nothing ran beside it
    # character -> its pair that ended its worker alone LOST_ALONE_RUNS times: its next pair is run; when that
    # one ends its worker alone too, the character needs more than the machine has (doomed: its pairs not
    # done yet fail at once); when it finishes, it was that one pair's clip (its poses and frames are held
    # whole: a long clip can need more than a short one), and the others run as any
    suspect: dict[str, str] = {}
    doomed: dict[str, str] = {}          # character -> its pair that ended its worker alone LOST_ALONE_RUNS times
    given_up: dict[Any, str] = {}        # future of a task failed for its lost workers -> its error
    order_of = {id(t): i for i, t in enumerate([*corr_tasks, *pair_tasks])}

    def feed() -> None:
        while backlog:
            task = backlog[0]
            if local and pending and (len(pending) >= executor.workers or lost.get(id(task))
                                      or any(lost.get(id(t)) for t in pending.values())):
                return
            backlog.popleft()
            pending[executor.submit(run_pair if isinstance(task, PairTask) else run_correspondence,
                                    task, force)] = task

    try:
        # inside the try: a Ctrl-C held while the first submit starts the workers is raised as it
        # returns, and must still end them (not wait for their tasks) and write the report
        backlog.extend(corr_tasks)
        backlog.extend(t for t in pair_tasks if t.computed_from is None)
        while pending or backlog:
            mark.check()
            feed()
            done = executor.wait(set(pending))
            if local and any(_lost_worker(f.exception()) for f in done):
                # a worker died: its pool is broken, the tasks it ran lost; a new pool runs them again, each
                # alone then (a pair that kills its worker every time fails by itself, after POOL_RESTARTS
                # more tries, not the pairs that happened to run or wait beside it)
                # (a pair that ended its worker again when it ran alone needs more memory than the machine
                # has: it fails, and so do its character's pairs not done yet, at once, instead of each
                # of them being lost 1 + POOL_RESTARTS times in its turn)
                again = []
                solo = len(pending) == 1
                for fut in sorted(executor.restart(set(pending)), key=lambda f: order_of[id(pending[f])]):
                    task = pending[fut]
                    if not getattr(fut, "dtviewer_unsent", False):
                        lost[id(task)] = lost.get(id(task), 0) + 1
                        alone[id(task)] = alone.get(id(task), 0) + solo
                        character = task.character if isinstance(task, PairTask) else None
                        if solo and character in suspect and suspect[character] != task.label \
                                and character not in doomed:
                            given_up[fut] = _lost_too(suspect[character])
                            doomed[character] = suspect[character]
                        elif alone[id(task)] >= LOST_ALONE_RUNS:
                            given_up[fut] = LOST_ALONE
                            if character is not None:
                                suspect.setdefault(character, task.label)
                        elif character in doomed:
                            given_up[fut] = _not_run(doomed[character])
                    if fut not in given_up and lost.get(id(task), 0) <= POOL_RESTARTS:
                        pending.pop(fut)
                        again.append(task)
                        done.discard(fut)
                    else:
                        done.add(fut)           # failed: LOST_WORKER, or given_up's error
                        _tidy_lost(task, existed)
                backlog.extendleft(reversed(again))
                for task in [t for t in backlog if isinstance(t, PairTask) and t.character in doomed]:
                    backlog.remove(task)
                    _tidy_lost(task, existed)
                    rec = _not_run_record(task, _not_run(doomed[task.character]))
                    report.pairs.append(rec)
                    finished += 1
                    yield Progress("batch", finished, total, f"{task.label}: failed", rec)
            done = [(fut, pending.pop(fut)) for fut in done if fut in pending]
            feed()
            for fut, task in done:
                ran = True
                try:
                    record = executor.result(fut)
                except Exception as exc:  # noqa: BLE001  (a lost worker, a cancelled future)
                    ran = False
                    record = {"kind": "pair" if isinstance(task, PairTask) else "correspondence",
                              **_failure(exc), "seconds": 0.0}
                    if fut in given_up:
                        record["error"] = given_up.pop(fut)
                    record.update({"character": task.character, "worker": None} |
                                  ({"clip": task.clip, "outdir": task.outdir, "frames": 0, "factorized": False}
                                   if isinstance(task, PairTask) else {"source": task.source_name,
                                                                       "output": task.output}))
                if isinstance(task, CorrespondenceTask):
                    report.correspondences.append(record)
                    yield Progress("batch", finished, total, f"correspondence {task.character} <- {task.source_name}: "
                                   f"{record['status']}", record)
                    for t in waiting.pop(task.output, []):
                        if record["status"] == "failed" or t.character in doomed:
                            rec = _not_run_record(t, f"correspondence failed: {record['error']}"
                                                  if record["status"] == "failed" else _not_run(doomed[t.character]))
                            report.pairs.append(rec)
                            finished += 1
                            yield Progress("batch", finished, total, f"{t.label}: failed", rec)
                        else:
                            backlog.append(t)
                    feed()
                    continue
                if ran and record.get("status") == "done":
                    suspect.pop(task.character, None)     # it was solved: the character fits
                report.pairs.append(record)
                finished += 1
                frames += record.get("frames", 0)
                yield Progress("batch", finished, total, f"{task.label}: {record['status']}, {frames} frames",
                               record)
    except (GeneratorExit, KeyboardInterrupt):
        stopped = report.interrupted = True
        raise
    finally:
        executor.close(cancel=bool(pending) or bool(backlog) or stopped)
        for task in pending.values() if isinstance(executor, LocalExecutor) else ():
            _tidy_lost(task, existed)      # what the ended workers left: staging folders, locks, .part files
        report.seconds = time.perf_counter() - t0
        order = {(t.character, t.clip): i for i, t in enumerate(pair_tasks)}
        report.pairs.sort(key=lambda r: order.get((r["character"], r.get("clip")), 0))
        if report.interrupted or pending or backlog:
            report.interrupted = True
        try:
            if mark.lost is None:      # (taken over: the folder's report is the other batch's)
                outdir.mkdir(parents=True, exist_ok=True)
                _remove_partial_files(outdir, REPORT)
                report.save(outdir / REPORT)
        finally:
            mark.release()
            lock.release()
    return report

