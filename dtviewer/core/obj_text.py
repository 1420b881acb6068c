"""OBJ text read in bulk, the pieces both OBJ readers use: :mod:`dtviewer.core.meshio` (the
shape) and :mod:`dtviewer.core.surface` (texture coordinates, materials, colours) import them,
neither imports the other for them."""

from __future__ import annotations

import re

import numpy as np


_OBJ_COMMENT = re.compile(rb"#[^\r\n]*")
_OBJ_INDENT = re.compile(rb"(?m)^[ \t]+")


def clean_obj(data: bytes) -> bytes:
    """An OBJ file's bytes without what the OBJ readers do not expect but the format allows: a
    UTF-8 byte order mark (a text editor's), comments at the end of a line (``v 1 2 3 # tip``) and
    blanks at the start of a line.  Whole-line comments and blank lines become empty lines, which
    every reader skips.  Unchanged (the same object) when there is none of these.  Relative face
    indices stay as they are: both readers resolve them (the last vertex *before the face line*)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if b"#" in data:
        data = _OBJ_COMMENT.sub(b"", data)
    if data[:1] in (b" ", b"\t") or b"\n " in data or b"\n\t" in data:
        data = _OBJ_INDENT.sub(b"", data)
    return data


def obj_logical_lines(text: bytes):
    """The lines of an OBJ text as its readers take them: ``(number, line)``, a line ending with
    ``\\`` joined with the next (the backslash replaced by a space), ``number`` (1-based) that of
    its first line."""
    lines = text.split(b"\n")
    i = 0
    while i < len(lines):
        line, i = lines[i], i + 1
        no = i
        while line.rstrip().endswith(b"\\") and i < len(lines):      # continued on the next line
            line, i = line.rstrip()[:-1] + b" " + lines[i], i + 1
        yield no, line


def fan_triangles(counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Triangles ``(m, 3) int64`` of polygons given by their corner counts and their corners one
    polygon after another: polygon by polygon in that order, each a fan from its first corner,
    ``(a, b, c, d, e)`` giving ``(a, b, c), (a, c, d), (a, d, e)``; a quad ``(a, b, c, d)`` gives
    ``(a, b, c), (c, d, a)`` (the same second triangle as ``(a, c, d)``, with the corners the OBJ
    reader has always given it)."""
    counts = np.asarray(counts, np.int64)
    corners = np.asarray(corners, np.int64)
    starts = np.cumsum(counts) - counts
    n_tri = counts - 2
    poly = np.repeat(np.arange(len(counts)), n_tri)
    j = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = starts[poly]
    F = np.stack([corners[s], corners[s + j + 1], corners[s + j + 2]], axis=1)
    second_of_quad = (counts[poly] == 4) & (j == 1)
    F[second_of_quad] = F[second_of_quad][:, [1, 2, 0]]
    return F


#: the bytes of a text of unsigned integers: digits and blanks
_UINT_TEXT = np.zeros(256, bool)
_UINT_TEXT[list(b"0123456789 \t\r\n")] = True


def _parse_numbers(text: bytes, dtype) -> np.ndarray | None:
    if dtype != np.float64 and _UINT_TEXT[np.frombuffer(text, np.uint8)].all():
        # digits and blanks only: numpy's own integer reader (several times faster than int() per
        # number; nothing it could stop at, and a number too large saturates, which the callers'
        # range checks refuse)
        return np.fromstring(text, dtype=np.int64, sep=" ")
    convert = float if dtype == np.float64 else int
    try:
        return np.array(list(map(convert, text.split())), dtype)
    except (ValueError, OverflowError):
        return None


def _fixed_width_floats(text: bytes, lines: int, per_line: int = 3) -> np.ndarray | None:
    """The numbers of ``lines`` lines of ``per_line`` plain decimals each (``[-+]digits.digits``,
    blank-separated, the keyword blanked) when the lines are fixed-width columns: every line the same
    length, every number's point and last digit in the same column on every line (the layout of
    ``%15.9f``-style writers); None otherwise (the caller then converts each number).

    Each number is its digits as one integer (at most 15 digits: below 2**53, summed exactly in
    float64) divided by the exact power of ten of its fraction: one correctly rounded division, so
    the value is exactly what ``float()`` gives for the text.  The columns are read all lines at once."""
    width, rest = divmod(len(text) + 1, lines)
    if rest or width < 2 * per_line + 1:
        return None
    A = np.frombuffer(text + b"\n", np.uint8).reshape(lines, width)
    if not (A[:, -1] == 10).all():
        return None
    dots = np.flatnonzero(A[0] == 46)
    if len(dots) != per_line or not (A[:, dots] == 46).all():
        return None
    value = A - np.uint8(48)                      # digits 0..9; anything else wraps above 9
    digit = value <= 9
    blank = (A == 32) | (A == 9)
    rows = np.arange(lines)
    out = np.empty((lines, per_line))
    left = 0                                      # the first column of this number's region
    for k, d in enumerate(dots):
        end = d + 1                               # one past the fraction's last digit (row 0's)
        while end < width and digit[0, end]:
            end += 1
        if not digit[:, d + 1:end].all() or digit[:, end].any() or not blank[:, left].all():
            return None                           # the fraction's digits differ, or no blank before
        # the integer part, right-aligned: blanks, an optional sign, digits up to the point
        lead = d - 1 - np.argmin(digit[:, left:d][:, ::-1], axis=1)     # the last non-digit before it
        at = A[rows, lead]
        if not (blank[:, left:d] | (np.arange(left, d)[None, :] >= lead[:, None])).all() or \
                not ((at == 32) | (at == 9) | (at == 43) | (at == 45)).all():
            return None
        first = int(lead.min()) + 1
        cols = [*range(first, d), *range(d + 1, end)]
        if not 0 < len(cols) <= 15:
            return None
        D = np.where(digit[:, cols], value[:, cols], 0).astype(np.float64)
        M = D @ (10.0 ** np.arange(len(cols) - 1, -1, -1))             # exact: integers below 2**53
        np.divide(M, 10.0 ** (end - d - 1), out=out[:, k])
        np.negative(out[:, k], out=out[:, k], where=at == 45)
        left = end
    tail = A[:, left:-1]
    if not ((tail == 32) | (tail == 9) | (tail == 13)).all() or (tail[:, :-1] == 13).any():
        return None                                  # only blanks (and a CR last) after the numbers
    return out.ravel()


def _word_starts(text: bytes) -> tuple[np.ndarray, np.ndarray]:
    """``(the bytes of text, where each of its blank-separated words starts)``: what
    :func:`_words_per_line` and :func:`dtviewer.core.meshio._words_of_lines` read, computed once for both.  Blanks are
    the bytes up to space (tabs, CR, LF)."""
    arr = np.frombuffer(text, np.uint8)
    solid = np.empty(len(arr) + 1, bool)
    solid[0] = False                                   # the text starts after a blank
    np.greater(arr, 32, out=solid[1:])
    return arr, np.flatnonzero(solid[1:] > solid[:-1])


def _words_per_line(words_at: tuple[np.ndarray, np.ndarray], words: int, lines: int) -> np.ndarray | None:
    """Where each word (:func:`_word_starts` of a text) of ``lines`` newline-separated lines starts
    when every line holds exactly ``words`` words; None otherwise."""
    arr, starts = words_at
    if len(starts) != words * lines:
        return None
    if lines > 1:
        nl = np.flatnonzero(arr == 10)[:lines - 1]     # the ends of the first lines - 1
        if len(nl) != lines - 1 or not ((starts[words::words] > nl).all()
                                        and (starts[words - 1::words][:lines - 1] < nl).all()):
            return None                               # some line has more words, another fewer
    return starts
