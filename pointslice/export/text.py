"""Names written into text outputs (G-code, CLI, SL1 ini files, SVG), made harmless.

A model file name or a profile name is data, never syntax: a newline in it would start a new
G-code command or ini key. :func:`safe_text` keeps one printable line of bounded length.
"""

from __future__ import annotations

import itertools
import unicodedata
from xml.sax.saxutils import escape

import numpy as np
from numba import njit

#: Longest name written into a header or ini value.
MAX_NAME = 80


def safe_text(text, limit=MAX_NAME, ascii_only=False):
    """One line of printable text: control and separator characters (newlines, tabs, NUL,
    U+2028, bidi overrides) become ``_``, length capped at ``limit`` characters.

    Parameters
    ----------
    text : object
        Converted with ``str``.
    limit : int
        Longer text is cut and ends in ``...``.
    ascii_only : bool
        Replace every non-ASCII character too (CLI headers are ASCII; G-code firmware may
        choke on UTF-8).
    """
    out = []
    for ch in str(text):
        cat = unicodedata.category(ch)
        bad = cat[0] == "C" or cat in ("Zl", "Zp") or (ascii_only and not (" " <= ch <= "~"))
        out.append("_" if bad else ch)
    s = "".join(out).strip()
    return s if len(s) <= limit else s[: limit - 3] + "..."


def safe_xml(text, limit=MAX_NAME):
    """:func:`safe_text`, then escaped for XML text and attribute values."""
    return escape(safe_text(text, limit), {'"': "&quot;", "'": "&apos;"})


#: Largest scaled magnitude (|value| x 10**digits) :func:`format_rows` rounds itself: below it
#: the scaling is exact to within 1e-6 of a unit of the last digit, which the tie test's
#: margin covers. Larger or non-finite values: Python formats them (the slow path).
FIXED_LIMIT = 1e10


def format_rows(parts, values, digits):
    """``n`` rows of text, each ``parts[0] + v[0] + parts[1] + ... + v[k - 1] + parts[k]``,
    the values formatted as ``f"{v:.{d}f}"``, exactly Python's text (correctly rounded, ties
    to even, ``-0.000000`` for a negative value that rounds to zero), 5x faster than one
    %-format over Python floats.

    The values are scaled and rounded in float64; the few that lie within 1e-5 of a unit of
    the last digit of a tie are rounded by Python, and the digits are written by a compiled
    loop.

    Parameters
    ----------
    parts : sequence of k + 1 bytes
    values : (n, k) array_like
    digits : sequence of k int
        Digits after the point of each column (0: an integer, no point).

    Returns
    -------
    bytes
        ASCII.
    """
    return _rows_and_ends(parts, values, digits)[0]


def format_groups(parts, values, digits, counts):
    """:func:`format_rows` of consecutive groups of rows (``counts[i]`` rows in group
    ``i``), one bytes each: the same text, made by one call for all the groups (a call
    costs some 50 us besides its rows: on the teapot's CLI, a ring's 260 points on average,
    that was a third of the time).

    Parameters
    ----------
    parts, values, digits
        As :func:`format_rows`, ``values`` every group's rows in order.
    counts : sequence of int
        Rows of each group; they add up to ``len(values)``.

    Returns
    -------
    list of bytes
    """
    text, ends = _rows_and_ends(parts, values, digits)
    cuts = np.concatenate([[0], ends])[np.cumsum(np.concatenate([[0], counts])).astype(np.int64)]
    return [text[a:b] for a, b in zip(cuts[:-1].tolist(), cuts[1:].tolist())]


def _rows_and_ends(parts, values, digits):
    """(the text of :func:`format_rows`, (n,) int64: the end of each row in it). The
    scaling and rounding are compiled too (:func:`_scale`): as numpy calls they cost some
    40 us a call, most of a short path's or ring's time."""
    x = np.asarray(values, np.float64)
    n, k = x.shape
    scale = 10.0 ** np.asarray(digits, np.int64)
    q = np.empty((n, k), np.int64)
    ties = np.empty(n * k, np.int64)
    found = _scale(x, scale, q, ties)
    if found < 0:  # nan, inf or huge: Python formats every value
        fmt = "".join(p.decode() + f"{{:.{d}f}}" for p, d in zip(parts, digits)) + parts[-1].decode()
        rows = [fmt.format(*row).encode() for row in x.tolist()]
        return b"".join(rows), np.cumsum([len(r) for r in rows], dtype=np.int64)
    for i, j in zip(*np.divmod(ties[:found], k)):  # near a tie: Python rounds it
        q[i, j] = int(f"{abs(float(x[i, j])):.{int(digits[j])}f}".replace(".", ""))
    lit = np.frombuffer(b"".join(parts), np.uint8)
    starts = np.array([0, *itertools.accumulate(len(p) for p in parts)], np.int64)
    out = np.empty(n * (len(lit) + 13 * k), np.uint8)  # a value: at most sign, 11 digits, point
    ends = np.empty(n, np.int64)
    return out[: _write_rows(q, x, np.asarray(digits, np.int64), lit, starts, out, ends)].tobytes(), ends


@njit(cache=True, nogil=True)
def _scale(x, scale, q, ties):
    """``q = rint(|x| scale)`` (ties to even), the flat indices of the values within 1e-5
    of a unit of the last digit of a tie into ``ties``; their count, or -1 where a scaled
    magnitude is not below :data:`FIXED_LIMIT` (nan and inf too)."""
    n, k = x.shape
    found = 0
    for i in range(n):
        for j in range(k):
            y = abs(x[i, j]) * scale[j]
            if not y < FIXED_LIMIT:
                return -1
            q[i, j] = np.int64(np.rint(y))
            if abs(y - np.floor(y) - 0.5) < 1e-5:
                ties[found] = i * k + j
                found += 1
    return found


@njit(cache=True, nogil=True)
def _write_rows(q, x, digits, lit, starts, out, ends):
    """The rows of :func:`format_rows` into ``out`` from the rounded scaled magnitudes ``q``
    and the values' signs, each row's end into ``ends``; the number of bytes written."""
    n, k = q.shape
    pos = 0
    buf = np.empty(24, np.uint8)
    for i in range(n):
        for j in range(k + 1):
            for c in range(starts[j], starts[j + 1]):
                out[pos] = lit[c]
                pos += 1
            if j == k:
                break
            if np.signbit(x[i, j]):  # -0.0 and tiny negatives too, as Python writes them
                out[pos] = 45  # "-"
                pos += 1
            v, d, m = np.uint64(q[i, j]), digits[j], 0  # unsigned: division without sign fix-ups
            while m <= d or v > 0:  # the digits from the right, the units one always
                if m == d and d > 0:
                    buf[m] = 46  # "."
                    m += 1
                buf[m] = np.uint8(48 + v % np.uint64(10))
                v = v // np.uint64(10)
                m += 1
            for c in range(m - 1, -1, -1):
                out[pos] = buf[c]
                pos += 1
        ends[i] = pos
    return pos
