"""What a target's materials look like, for the exports: an OBJ's ``.mtl`` materials and a glTF's
own materials, as glTF materials (a GLB writes them as they are; USD makes a ``UsdPreviewSurface``
of each).

A :class:`Look` is a glTF material's JSON (``pbrMetallicRoughness`` factors, ``alphaMode``...) whose
texture references (``{"index": k}``) name the look's own :attr:`Look.textures` ``k``; each
:class:`Texture` has an :class:`Image`: bytes held (a GLB's buffer view, a ``data:`` URI) or a
file (an OBJ's ``map_Kd``, a ``.gltf``'s image ``uri``), resolved against the folder of the file
that names it.

From an OBJ's material library (``newmtl``):

- ``Kd r g b`` is ``baseColorFactor``'s red, green and blue; ``d`` (else ``1 - Tr``) its alpha,
  with ``alphaMode`` ``BLEND`` below 1;
- ``map_Kd`` is ``baseColorTexture`` (multiplied by ``Kd``, as the MTL format says); the image is
  embedded in the GLB;
- ``metallicFactor`` is 0: a Phong material (``Ka Kd Ks Ns``) describes no metal, and glTF's
  default (1, a metal) would show it as one; ``Pm`` and ``Pr`` (the PBR extension of the format)
  give ``metallicFactor`` and ``roughnessFactor`` as they are;
- ``Ks`` and ``Ns`` (Phong's specular colour and exponent) have no well-defined mapping to
  metallic-roughness: they are not carried (``roughnessFactor`` stays glTF's default, 1, without
  ``Pr``), and an export says so.

An image file is read only when it is a regular file whose first bytes are a PNG's or a JPEG's
(the images glTF holds without an extension) and whose structure is whole (:func:`image_damage`: a
PNG's header and end chunks, a JPEG's segments up to its frame header): anything else a file names
(a ``.tga``, a device, a text file, a truncated PNG) is never put into an output.  A name or path from a file only says what is read, never
where anything is written.
"""

from __future__ import annotations

import base64
import copy
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

#: the image types glTF holds without an extension, by their first bytes
_SIGNATURES = ((b"\x89PNG\r\n\x1a\n", "image/png"), (b"\xff\xd8\xff", "image/jpeg"))

#: a glTF material's members a look keeps (those that describe its appearance with TEXCOORD_0)
_GLTF_MEMBERS = ("name", "pbrMetallicRoughness", "normalTexture", "occlusionTexture", "emissiveTexture",
                 "emissiveFactor", "alphaMode", "alphaCutoff", "doubleSided", "extensions", "extras")
_TEXTURE_SLOTS = (("pbrMetallicRoughness", "baseColorTexture"), ("pbrMetallicRoughness", "metallicRoughnessTexture"),
                  (None, "normalTexture"), (None, "occlusionTexture"), (None, "emissiveTexture"))


def image_type(head: bytes) -> str | None:
    """``image/png`` or ``image/jpeg`` for bytes starting as such an image, else None."""
    return next((mime for sig, mime in _SIGNATURES if head.startswith(sig)), None)


#: JPEG's frame headers (SOF0-SOF15 but DHT, JPG and DAC), one of which comes before the scan
_JPEG_FRAMES = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def image_damage(span, length: int) -> str | None:
    """What is wrong with a PNG's or JPEG's structure (None: nothing seen), ``span(at, size)``
    giving its bytes, ``length`` long: a PNG's first chunk must be its header (IHDR) of a width
    and height, its chunks whole up to its end chunk (IEND); a JPEG's segments must reach a frame header
    (SOFn, its size) before its scan or its end.  The pixels are not decoded: this is what glTF
    readers check (the Khronos validator refuses a GLB holding such an image)."""
    import struct

    head = span(0, 33)
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        if len(head) < 33 or head[8:16] != b"\x00\x00\x00\x0dIHDR":
            return "no header chunk (IHDR) after its signature"
        width, height = struct.unpack(">II", head[16:24])
        if not width or not height:
            return f"its header says {width} x {height} pixels"
        at = 8
        while True:                 # chunk by chunk (length, type, data, CRC) to the end chunk
            chunk = span(at, 8)
            if len(chunk) < 8:
                return "its chunks end before its end chunk (IEND): truncated?"
            size = struct.unpack(">I", chunk[:4])[0]
            if at + 12 + size > length:
                return f"its {chunk[4:8].decode('latin-1')!r} chunk runs past its end: truncated?"
            if chunk[4:8] == b"IEND":
                return None         # (bytes after it, which some tools append, are not the image's)
            at += 12 + size
    at = 2
    for _ in range(4096):
        seg = span(at, 4)
        if len(seg) < 2 or seg[0] != 0xFF:
            return "its segments end before a frame header (SOF): truncated?"
        marker = seg[1]
        if marker == 0xFF:
            at += 1
            continue
        if marker in _JPEG_FRAMES:
            return None if length >= at + 10 else "its frame header (SOF) is cut short"
        if marker in (0xD9, 0xDA):
            return "its scan or end comes before a frame header (SOF)"
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            at += 2
            continue
        if len(seg) < 4:
            return "its segments end before a frame header (SOF): truncated?"
        at += 2 + int.from_bytes(seg[2:4], "big")
    return "no frame header (SOF) in its first 4,096 segments"


@dataclass
class Image:
    """An image a texture shows: ``data`` held, or the file ``path``; ``label`` names it in messages
    (``'skin.png' (map_Kd of material 'left' in mats.mtl)``)."""

    label: str
    path: Path | None = None
    data: bytes | None = field(default=None, repr=False)
    refused: str | None = None            # why the file's reference to it is not followed

    def problem(self) -> str | None:
        """Why it cannot be embedded (None: it can): a reference not followed, a missing file, not a
        regular file, not PNG or JPEG."""
        if self.refused is not None:
            return f"{self.label} {self.refused}"
        try:
            head = self._read(16)
        except FileNotFoundError:
            return f"{self.label} is not found at {self.path}"
        except OSError as exc:
            return f"{self.label} cannot be read at {self.path} ({exc.strerror or exc})"
        except _NotRegular:
            return f"{self.label} ({self.path}) is not a regular file"
        if image_type(head) is None:
            return f"{self.label} is not a PNG or JPEG image, the images glTF holds"
        try:
            damage = self._read(None, walk=image_damage)
        except (OSError, _NotRegular) as exc:
            return f"{self.label} cannot be read at {self.path} ({exc})"
        if damage is not None:
            return f"{self.label} is a damaged {image_type(head)[6:].upper()} image ({damage})"
        return None

    def read(self) -> bytes:
        """Its bytes (OSError, :class:`ValueError` for what :meth:`problem` refuses)."""
        if self.refused is not None:
            raise ValueError(f"{self.label} {self.refused}")
        data = self._read(None)
        if image_type(data[:16]) is None:
            raise ValueError(f"{self.label} is not a PNG or JPEG image")
        damage = image_damage(lambda at, size: data[at:at + size], len(data))
        if damage is not None:
            raise ValueError(f"{self.label} is a damaged image ({damage})")
        return data

    def identity(self):
        """What tells this image apart from another: a file's real path (two materials of a
        ``.mtl`` naming one file, by any path, show one image), else the object (bytes held)."""
        if self.data is None and self.path is not None:
            try:
                return ("file", os.path.realpath(self.path))
            except (OSError, ValueError):
                pass
        return ("object", id(self))

    @property
    def mime(self) -> str | None:
        try:
            return image_type(self._read(16))
        except (OSError, _NotRegular):
            return None

    def size(self) -> int:
        """Its length in bytes (0 when it cannot be read)."""
        if self.data is not None:
            return len(self.data)
        try:
            return os.stat(self.path).st_size if self.path is not None else 0
        except OSError:
            return 0

    def _read(self, size: int | None, at: int = 0, walk=None):
        """``size`` bytes (None: all) from offset ``at``; with ``walk``, ``walk(span, length)``'s
        answer, ``span(at, size)`` reading the one file opened."""
        if self.data is not None:
            if walk is not None:
                return walk(lambda a, k: self.data[a:a + k], len(self.data))
            return self.data[at:] if size is None else self.data[at:at + size]
        import stat

        fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                     | getattr(os, "O_BINARY", 0))
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise _NotRegular
            with os.fdopen(fd, "rb") as fh:
                fd = None
                if walk is not None:
                    def span(a: int, k: int) -> bytes:
                        fh.seek(a)
                        return fh.read(k)

                    return walk(span, os.fstat(fh.fileno()).st_size)
                fh.seek(at)
                return fh.read() if size is None else fh.read(size)
        finally:
            if fd is not None:
                os.close(fd)


class _NotRegular(Exception):
    pass


@dataclass
class Texture:
    """A texture of a look: its :class:`Image` and glTF sampler (``magFilter``, ``wrapS``...; None:
    glTF's defaults, repeat)."""

    image: Image
    sampler: dict | None = None


@dataclass
class Look:
    """One material's appearance: ``material``, a glTF material's JSON whose texture references'
    ``index`` is into ``textures``; ``lost``: what of the material in the file it does not hold
    (said by the exports)."""

    material: dict
    textures: list[Texture] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)     # what the exports that show it say of it

    @property
    def name(self) -> str:
        return str(self.material.get("name", ""))

    def base_colour(self) -> tuple[float, float, float, float]:
        pbr = self.material.get("pbrMetallicRoughness") or {}
        c = pbr.get("baseColorFactor") or [1.0, 1.0, 1.0, 1.0]
        return tuple(float(x) for x in c)

    def slots(self):
        """``(parent key or None, slot key, texture info dict)`` of every texture reference."""
        for parent, key in _TEXTURE_SLOTS:
            holder = self.material.get(parent) if parent else self.material
            if isinstance(holder, dict) and isinstance(holder.get(key), dict):
                yield parent, key, holder[key]

    def base_texture(self) -> Texture | None:
        pbr = self.material.get("pbrMetallicRoughness") or {}
        info = pbr.get("baseColorTexture")
        return self.textures[info["index"]] if isinstance(info, dict) else None

    def without_textures(self, drop) -> "Look":
        """A copy without the textures ``drop(texture)`` says (their references removed)."""
        out = Look(copy.deepcopy(self.material), list(self.textures), list(self.lost), list(self.notes))
        for parent, key, info in list(out.slots()):
            if drop(self.textures[info["index"]]):
                holder = out.material[parent] if parent else out.material
                del holder[key]
        return out


# ---------------------------------------------------------------------------
# OBJ material libraries

#: map_* options and how many arguments each takes (the MTL format's list)
_MAP_OPTIONS = {b"-blendu": 1, b"-blendv": 1, b"-bm": 1, b"-boost": 1, b"-cc": 1, b"-clamp": 1, b"-imfchan": 1,
                b"-mm": 2, b"-o": 3, b"-s": 3, b"-t": 3, b"-texres": 1, b"-type": 1}
_NUMBER = re.compile(rb"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _map_file(rest: bytes) -> tuple[bytes, list[bytes]]:
    """``(file name, options given)`` of a ``map_Kd`` line's text after the keyword: the options
    (each with its arguments; ``-o``, ``-s``, ``-t`` take one to three numbers) skipped, the rest
    one name as the line has it (spaces within kept, two or a tab too; the last word is always the
    name)."""
    given = []
    rest = rest.strip()

    def word(text: bytes):
        parts = text.split(None, 1)
        return (parts[0], parts[1].lstrip()) if len(parts) == 2 else (None, text)

    while True:
        opt, after = word(rest)
        if opt is None or opt.lower() not in _MAP_OPTIONS:
            break
        opt = opt.lower()
        given.append(opt)
        rest = after
        if opt in (b"-o", b"-s", b"-t", b"-mm"):      # one to three numbers (two for -mm)
            for _ in range(_MAP_OPTIONS[opt]):
                number, after = word(rest)
                if number is None or not _NUMBER.match(number):
                    break
                rest = after
        else:
            _, rest = word(rest)
    return rest, given


def _floats(words: list[bytes], k: int) -> list[float] | None:
    try:
        values = [float(w) for w in words[:k]]
    except ValueError:
        return None
    return values if len(values) == k and all(v == v and abs(v) != float("inf") for v in values) else None


def read_mtl(path: Path) -> dict[str, Look]:
    """The materials of the material library ``path``, by name (the first of a repeated name)."""
    try:
        text = path.read_bytes()
    except OSError:
        return {}
    looks: dict[str, Look] = {}
    current: dict | None = None

    def finish():
        if current is None or current["name"] in looks:
            return
        looks[current["name"]] = _mtl_look(path, current)

    for raw in text.replace(b"\r", b"\n").split(b"\n"):
        line = raw.split(b"#", 1)[0].strip() if not raw.lstrip().lower().startswith((b"map_", b"bump")) else raw.strip()
        words = line.split()
        if not words:
            continue
        key = words[0].lower()
        if key == b"newmtl":
            finish()
            current = {"name": line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""}
        elif current is not None:
            # a map's file name as the line has it (the words' spaces kept); other keys' words
            current.setdefault(key.decode("latin-1"), line[len(words[0]):] if key.startswith(b"map_") else words[1:])
    finish()
    return looks


def _mtl_look(path: Path, m: dict) -> Look:
    name = m["name"]
    pbr: dict = {}
    material: dict = {"name": name, "pbrMetallicRoughness": pbr}
    look = Look(material)
    kd = _floats(m.get("kd", []), 3)
    alpha = None
    d = _floats(m.get("d", []), 1)
    tr = _floats(m.get("tr", []), 1)
    if d is not None:
        alpha = d[0]
    elif tr is not None:
        alpha = 1.0 - tr[0]
    if alpha is not None:
        alpha = min(1.0, max(0.0, alpha))
    if kd is not None or alpha is not None:
        rgb = [min(1.0, max(0.0, c)) for c in (kd or [1.0, 1.0, 1.0])]
        pbr["baseColorFactor"] = rgb + [1.0 if alpha is None else alpha]
    if alpha is not None and alpha < 1.0:
        material["alphaMode"] = "BLEND"
    pm, pr = _floats(m.get("pm", []), 1), _floats(m.get("pr", []), 1)
    pbr["metallicFactor"] = min(1.0, max(0.0, pm[0])) if pm is not None else 0.0
    if pr is not None:
        pbr["roughnessFactor"] = min(1.0, max(0.0, pr[0]))
    elif "ks" in m or "ns" in m:
        look.lost.append(f"the specular Ks / Ns of material {name!r} (no well-defined mapping to glTF's "
                         "metallic-roughness; give Pr and Pm, or set the roughness in the look-dev tool)")
    if "map_kd" in m:
        file, options = _map_file(m["map_kd"])
        if file:
            look.textures.append(Texture(_map_image(path, name, file, look)))
            pbr["baseColorTexture"] = {"index": 0}
            if options:
                look.lost.append(f"the map_Kd options {', '.join(o.decode() for o in options)} of material "
                                 f"{name!r} (the texture is shown without them)")
    for key in ("map_ks", "map_ns", "map_d", "map_bump", "bump", "norm", "map_ka", "map_pr", "map_pm"):
        if key in m:
            look.lost.append(f"the {key} texture of material {name!r} (only map_Kd is carried)")
    return look


def _map_image(path: Path, name: str, file: bytes, look: Look) -> Image:
    """The image of material ``name``'s ``map_Kd`` naming ``file`` in the library ``path``.  A name
    holding ``#`` is ambiguous: a file name (``skin#2.png``) or a comment after it (``skin.png #
    baked``, the MTL format's comments run from ``#`` to the end of the line): the name as written
    when that file exists, else the part before the ``#`` when that one does; when both exist the
    name as written is used and said (``look.notes``), when neither does both places are named in
    the image's problem.  Only these names, relative to the library's folder, are looked at."""
    def text(b: bytes) -> str:
        return repr(b.decode("utf-8", "replace"))

    label = f"{text(file)} of material {name!r} (map_Kd in {path.name})"
    whole = path.parent / os.fsdecode(file)
    cut = file.split(b"#", 1)[0].rstrip()
    if b"#" not in file or not cut:
        return Image(label, whole)
    before = path.parent / os.fsdecode(cut)
    there, also = os.path.exists(whole), os.path.exists(before)
    if there and also:
        look.notes.append(f"the texture of material {name!r} (map_Kd in {path.name}) names {text(file)}, and both "
                          f"that file and {text(cut)} (the name before its '#', which the MTL format makes a "
                          f"comment) are beside {path.name}: {text(file)}, the name as written, is shown; rename "
                          "one of them, or remove the comment, to say which")
    if there or not also:
        image = Image(label, whole)
        if not there:
            image.refused = (f"is found neither at {whole} nor at {before} (the name before its '#', which the "
                             "MTL format makes a comment)")
        return image
    return Image(f"{text(cut)} of material {name!r} (map_Kd in {path.name}, the name before its '#')", before)


def mtl_looks(libraries, materials: list[str]) -> list[Look | None]:
    """Each of ``materials``' look, from the first of ``libraries`` defining it (None: none does)."""
    found: dict[str, Look] = {}
    for lib in libraries:
        for name, look in read_mtl(Path(lib)).items():
            found.setdefault(name, look)
    return [found.get(name) for name in materials]


# ---------------------------------------------------------------------------
# glTF materials

def gltf_looks(path: Path, doc: dict, buffers: list, views: list) -> list[Look | None]:
    """Each material of the glTF document ``doc`` (read from ``path``; its buffers' bytes
    ``buffers``) as a :class:`Look`: the members :data:`_GLTF_MEMBERS` as the file has them, its
    textures' images and samplers; a texture of another ``TEXCOORD`` than 0, or with an extension
    (``KHR_texture_transform``), or an extension that holds textures, is left out (said)."""
    textures, images, samplers = doc.get("textures") or [], doc.get("images") or [], doc.get("samplers") or []
    out: list[Look | None] = []
    shared: dict[int, Image] = {}          # each image once, whichever materials show it
    for i, mat in enumerate(doc.get("materials") or []):
        if not isinstance(mat, dict):
            out.append(None)
            continue
        name = mat.get("name") or f"material {i}"
        material = {k: copy.deepcopy(mat[k]) for k in _GLTF_MEMBERS if k in mat}
        look = Look(material)
        for k in [k for k, v in material.items() if not _finite(v)]:
            # (Python's JSON reads NaN and Infinity, which JSON cannot hold: the GLB could not be written)
            look.lost.append(f"the {k} of material {name!r} (it holds NaN or infinity, which JSON cannot hold)")
            del material[k]
        ext = material.get("extensions")
        if isinstance(ext, dict):
            for e in [e for e, v in ext.items() if _holds_texture(v)]:
                look.lost.append(f"the extension {e} of material {name!r} (it holds textures)")
                del ext[e]
            if not ext:
                del material["extensions"]
        own: dict[int, int] = {}
        for parent, key, info in list(look.slots()):
            holder = material[parent] if parent else material
            why = None
            k = info.get("index")
            if info.get("texCoord", 0) != 0:
                why = f"uses TEXCOORD_{info.get('texCoord')}, and the exports write TEXCOORD_0 only"
            elif info.get("extensions"):
                why = f"has the extension(s) {', '.join(info['extensions'])}"
            elif not isinstance(k, int) or not 0 <= k < len(textures) or not isinstance(textures[k], dict):
                why = "names no texture of the file"
            else:
                source = textures[k].get("source")
                if not isinstance(source, int) or not 0 <= source < len(images):
                    why = "has no image glTF reads (an extension's?)"
            if why is not None:
                look.lost.append(f"the {key} of material {name!r} ({why})")
                del holder[key]
                continue
            if k not in own:
                tex = textures[k]
                if tex["source"] not in shared:
                    shared[tex["source"]] = _gltf_image(path, images[tex["source"]], tex["source"], buffers, views,
                                                        name, key)
                image = shared[tex["source"]]
                s = tex.get("sampler")
                sampler = copy.deepcopy(samplers[s]) if isinstance(s, int) and 0 <= s < len(samplers) else None
                if sampler is not None and not (isinstance(sampler, dict) and _finite(sampler)):
                    look.lost.append(f"the sampler of the {key} of material {name!r} (it is not a sampler "
                                     "JSON can hold; glTF's default, repeat, instead)")
                    sampler = None
                own[k] = len(look.textures)
                look.textures.append(Texture(image, sampler))
            info["index"] = own[k]
        out.append(look)
    return out


def _finite(value) -> bool:
    """Whether the JSON value holds no NaN or infinity (anywhere within)."""
    if isinstance(value, float):
        return value == value and value not in (float("inf"), float("-inf"))
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return True


def _holds_texture(value) -> bool:
    if isinstance(value, dict):
        return "index" in value or any(_holds_texture(v) for v in value.values())
    if isinstance(value, list):
        return any(_holds_texture(v) for v in value)
    return False


_URI_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def _gltf_image(path: Path, image: dict, index: int, buffers: list, views: list, material: str, slot: str) -> Image:
    label = f"image {index}"
    if not isinstance(image, dict):
        return Image(label, refused="is not an image object")
    if "bufferView" in image:
        try:
            view = views[image["bufferView"]]
            buf = buffers[view.get("buffer", 0)]
            start = view.get("byteOffset", 0)
            data = bytes(buf[start:start + view["byteLength"]])
            if len(data) != view["byteLength"]:
                raise IndexError
        except (LookupError, TypeError):
            return Image(label, refused="names a buffer view that is not in the file")
        return Image(label, data=data)
    uri = image.get("uri")
    if not isinstance(uri, str):
        return Image(label, refused="has neither a buffer view nor a uri")
    if uri.startswith("data:"):
        try:
            return Image(label, data=base64.b64decode(uri.split(",", 1)[1], validate=True))
        except (ValueError, IndexError):
            return Image(label, refused="has a data: uri that is not base64")
    from urllib.parse import unquote

    name = unquote(uri)
    label = f"{uri!r} (image {index})"
    if _URI_SCHEME.match(name) or Path(name).is_absolute() or name.startswith(("\\", "/")):
        return Image(label, refused="is not a path relative to the .gltf (an absolute path or a URI is not followed)")
    return Image(label, path.parent / name)


def asset_path_problem(file: Path) -> str | None:
    """Why a USD layer (:mod:`dtviewer.core.usd`) cannot reference the image ``file`` (None: it
    can): ``@@@`` or a control character in its path."""
    text = os.path.abspath(file)
    if "@@@" in text or any(ord(c) < 32 for c in text):
        return f"{file} holds '@@@' or a control character, which no USD asset path holds"
    return None
