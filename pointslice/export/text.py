"""Names written into text outputs (G-code, CLI, SL1 ini files, SVG), made harmless.

A model file name or a profile name is data, never syntax: a newline in it would start a new
G-code command or ini key. :func:`safe_text` keeps one printable line of bounded length.
"""

from __future__ import annotations

import unicodedata
from xml.sax.saxutils import escape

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
