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
    q = _rounded(x, np.asarray(digits, np.int64))
    if q is None:  # nan, inf or huge: Python formats every value
        fmt = "".join(p.decode() + f"{{:.{d}f}}" for p, d in zip(parts, digits)) + parts[-1].decode()
        rows = [fmt.format(*row).encode() for row in x.tolist()]
        return b"".join(rows), np.cumsum([len(r) for r in rows], dtype=np.int64)
    lit = np.frombuffer(b"".join(parts), np.uint8)
    starts = np.array([0, *itertools.accumulate(len(p) for p in parts)], np.int64)
    out = np.empty(n * (len(lit) + 13 * k), np.uint8)  # a value: at most sign, 11 digits, point
    ends = np.empty(n, np.int64)
    return out[: _write_rows(q, x, np.asarray(digits, np.int64), lit, starts, out, ends)].tobytes(), ends


def _rounded(x, dig):
    """(n, k) int64: |x| x 10**dig rounded as Python's ``f"{v:.{d}f}"`` rounds it (scaled and
    rounded by :func:`_scale`; the few values within 1e-5 of a unit of a tie rounded by
    Python), or None where a value is too large or not finite (Python formats them all)."""
    n, k = x.shape
    q = np.empty((n, k), np.int64)
    ties = np.empty(n * k, np.int64)
    found = _scale(x, 10.0 ** dig, q, ties)
    if found < 0:
        return None
    for i, j in zip(*np.divmod(ties[:found], k)):  # near a tie: Python rounds it
        q[i, j] = int(f"{abs(float(x[i, j])):.{int(dig[j])}f}".replace(".", ""))
    return q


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
            pos = _put_number(out, pos, q[i, j], np.signbit(x[i, j]), digits[j], buf)
        ends[i] = pos
    return pos


@njit(cache=True, nogil=True, inline="always")
def _put_number(out, pos, v, neg, d, buf):
    """Write the magnitude ``v`` (|value| x 10**d, rounded) with ``d`` digits after the point,
    and its sign (``neg``: the value's sign bit, so -0.0 and tiny negatives too, as Python
    writes them), at ``out[pos]``; the position after it."""
    if neg:
        out[pos] = 45  # "-"
        pos += 1
    v, m = np.uint64(v), 0  # unsigned: division without sign fix-ups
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
    return pos


def format_lines(templates, which, values, digits):
    """Rows of text, each from its own template: row ``r`` is ``templates[which[r]]`` with
    numbers of ``values[r]`` put in, formatted as :func:`format_rows` formats them (exactly
    Python's ``f"{v:.{d}f}"``).

    Parameters
    ----------
    templates : sequence of (parts, fields)
        ``parts``: k + 1 bytes; ``fields``: k column indices, the number after each part
        but the last.
    which : (n,) int
        The template of each row.
    values : (n, c) array_like
        The numbers of each row (the columns no template of the row names are not read, but
        must be finite).
    digits : sequence of c int
        Digits after the point of each column.

    Returns
    -------
    bytes
        ASCII.
    """
    x = np.asarray(values, np.float64)
    dig = np.asarray(digits, np.int64)
    which = np.asarray(which, np.int64)
    q = _rounded(x, dig)
    if q is None:
        fmts = ["".join(p.decode() + f"{{{f}:.{dig[f]}f}}" for p, f in zip(parts, fields)) + parts[-1].decode()
                for parts, fields in templates]
        return "".join(fmts[t].format(*row) for t, row in zip(which.tolist(), x.tolist())).encode()
    parts = [p for t in templates for p in t[0]]
    fields = np.array([f for t in templates for f in [*t[1], -1]], np.int64)
    first = np.cumsum([0] + [len(t[0]) for t in templates])
    lit = np.frombuffer(b"".join(parts), np.uint8)
    part_at = np.cumsum([0] + [len(p) for p in parts])
    size = np.diff(part_at[first]) + 13 * np.array([len(t[1]) for t in templates])  # the longest row
    out = np.empty(int(size[which].sum()), np.uint8)
    return out[: _write_lines(which, q, x, dig, lit, part_at, fields, first, out)].tobytes()


@njit(cache=True, nogil=True)
def _write_lines(which, q, x, digits, lit, part_at, fields, first, out):
    """The rows of :func:`format_lines` into ``out``; the number of bytes written."""
    pos = 0
    buf = np.empty(24, np.uint8)
    for r in range(len(which)):
        t = which[r]
        for p in range(first[t], first[t + 1]):
            for c in range(part_at[p], part_at[p + 1]):
                out[pos] = lit[c]
                pos += 1
            f = fields[p]
            if f >= 0:
                pos = _put_number(out, pos, q[r, f], np.signbit(x[r, f]), digits[f], buf)
    return pos
