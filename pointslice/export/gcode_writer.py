"""The text of the G-code's moves, written a layer at a time from arrays.

A layer's lines are rows: a template (literal text with numbers between, :func:`.text.format_lines`)
and its numbers. The moves of every path of a layer are built as arrays (:class:`Block`) and
turned into rows by one :meth:`Writer.paths` call, then into text by one :meth:`Writer.flush`,
so that no move is a Python string of its own and the per-path Python work is gone (a teapot
layer has about 50 infill paths and 4 wall loops).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .arcs import arc_sweep
from .text import format_lines
from .toolpath import ramp

#: Digits of a row's numbers: X, Y, I, J (mm) and E (mm of filament).
DIGITS = (4, 4, 4, 4, 5)
#: How a path is reached (:meth:`Writer.codes`): by extruding the hop, by a travel, by a
#: retracted and lifted travel; + Z_FIRST: the first travel at a new height, which moves z.
NONE, NEAR, FAR, Z_FIRST = 0, 1, 2, 2


class Block(NamedTuple):
    """Paths one after the other, as arrays.

    Attributes
    ----------
    hop : (n, 2) float64
        Where each path starts (a travel's end).
    code : (n,) int64
        How each is reached (:meth:`Writer.codes`).
    counts : (n,) int64
        Its number of move rows.
    which, values : (m,) int64, (m, 5) float64
        The move rows (templates, numbers: :data:`DIGITS`) of all the paths.
    lead : (n,) int64
        A template written before the path (a ``;TYPE:`` line), -1 for none.
    """

    hop: np.ndarray
    code: np.ndarray
    counts: np.ndarray
    which: np.ndarray
    values: np.ndarray
    lead: np.ndarray


class Writer:
    """G-code text with the nozzle's state (``pos``, ``z``), so that travels retract and
    lift as needed.

    Attributes
    ----------
    chunks : list of str
        The text so far (:meth:`flush`).
    pos : (2,) float64 or None
        Where the nozzle is; None before the first travel.
    moves : int
        Travels and extrusions written.
    """

    def __init__(self, prof):
        self.prof = prof
        self.chunks = []
        self.pos = None
        self.z = 0.0
        self.moves = 0
        self._clear()

    def _clear(self):
        self.templates, self._ids, self._which, self._values = [], {}, [], []

    def template(self, parts, fields=()):
        """The id of a row template (``parts`` bytes, ``fields`` the columns between them),
        made on first use in the layer."""
        key = (tuple(parts), tuple(fields))
        if key not in self._ids:
            self._ids[key] = len(self.templates)
            self.templates.append(key)
        return self._ids[key]

    def emit(self, *lines):
        """Lines of text as they are."""
        self._which.append(np.array([self.template([f"{line}\n".encode()]) for line in lines], np.int64))
        self._values.append(np.zeros((len(lines), 5)))

    def flush(self):
        """The rows so far into :attr:`chunks` as text."""
        if self._which:
            text = format_lines(self.templates, np.concatenate(self._which), np.concatenate(self._values), DIGITS)
            self.chunks.append(text.decode())
        self._clear()

    def move_templates(self, feed):
        """Templates of G1, G1 with the feed rate, G2, G2 with it, G3 and G3 with it (the
        feed rate on a path's first move: it is modal after it)."""
        f = f" F{feed:.0f}\n".encode()
        arc = [[f"G{g} X".encode(), b" Y", b" I", b" J", b" E", end] for g in (2, 3) for end in (b"\n", f)]
        lines = [self.template([b"G1 X", b" Y", b" E", end], (0, 1, 4)) for end in (b"\n", f)]
        return (*lines, *[self.template(parts, (0, 1, 2, 3, 4)) for parts in arc])

    def codes(self, z, travel, far):
        """How each path of a block at height ``z`` is reached (NONE where not ``travel``,
        else NEAR or FAR as ``far`` says, + Z_FIRST on a first travel at a new height);
        the nozzle's height follows."""
        code = np.where(travel, np.where(far, FAR, NEAR), NONE)
        hit = np.flatnonzero(travel)
        if len(hit) and z != self.z:
            code[hit[0]] += Z_FIRST
        if len(hit):
            self.z = z
        self.moves += len(hit)
        return code

    def _travel_rows(self, z):
        """The templates of a travel at height ``z`` of each code (NONE, NEAR, FAR, NEAR +
        Z_FIRST, FAR + Z_FIRST), and the id of the G0 among them."""
        p = self.prof
        ft = f" F{p.travel_speed * 60:.0f}\n".encode()

        def line(text):
            return self.template([text.encode() + ft])

        g0 = self.template([b"G0 X", b" Y", ft], (0, 1))
        at_z = line(f"G1 Z{z:.4f}")
        up, down = ([line(f"G1 Z{z + p.retract_lift:.4f}")], [at_z]) if p.retract_lift > 0 else ([], [])
        out = back = []
        if p.retract_length > 0:
            e = f"{p.retract_length:.5f} F{p.retract_speed * 60:.0f}\n"
            out, back = [self.template([f"G1 E-{e}".encode()])], [self.template([f"G1 E{e}".encode()])]
        kinds = [[], [g0], out + up + [g0] + down + back, [at_z, g0], out + (up or [at_z]) + [g0] + down + back]
        return kinds, g0

    def paths(self, z, blocks):
        """The rows of ``blocks`` (:class:`Block`) at height ``z``, one after the other: each
        path's lead line, its travel (retract, lift, G0, lower, prime as its code says),
        its moves."""
        blocks = [b for b in blocks if b is not None]
        if not blocks:
            return
        hop, code, counts, which, values, lead = (np.concatenate(col) for col in zip(*blocks))
        kinds, g0 = self._travel_rows(z)
        size = np.array([len(k) for k in kinds])[code]
        start = np.cumsum([0] + [len(k) for k in kinds])[code]
        pre = size + (lead >= 0)
        at = np.cumsum(pre + counts) - pre - counts  # each path's first row
        out_which = np.empty(int(at[-1] + pre[-1] + counts[-1]), np.int64)
        out_values = np.zeros((len(out_which), 5))
        out_which[at[lead >= 0]] = lead[lead >= 0]
        k, step = np.repeat(np.arange(len(code)), size), ramp(size)
        rows = at[k] + (lead[k] >= 0) + step
        out_which[rows] = np.array([t for kind in kinds for t in kind], np.int64)[start[k] + step]
        g = out_which[rows] == g0
        out_values[rows[g], :2] = hop[k[g]]
        rows = np.repeat(at + pre, counts) + ramp(counts)
        out_which[rows], out_values[rows] = which, values
        self._which.append(out_which)
        self._values.append(out_values)
        self.moves += len(which)


def piece_rows(pts, off, pieces, counts, e_per_mm, templates):
    """(template ids, rows) of the lines and arcs ``pieces`` (:func:`.arcs.fit_arcs_many`,
    ``counts`` of them on each path ``pts[off[k]:off[k + 1]]``): G1 for a line, G2
    (clockwise) / G3 (counter-clockwise) with the centre as I, J relative to the piece's
    start for an arc; ``templates`` (n, 6): each path's :meth:`Writer.move_templates`."""
    n_pieces = len(pieces.end)
    first = (np.cumsum(counts) - counts)[counts > 0]  # each path's first piece
    starts = np.empty(n_pieces, np.int64)
    starts[1:] = pieces.end[:-1]
    starts[first] = off[:-1][counts > 0]
    a, b = pts[starts], pts[pieces.end]
    length = np.hypot(*(b - a).T)
    arc = pieces.arc
    if arc.any():
        c = pieces.centre[arc]
        r = np.hypot(*(a[arc] - c).T)
        length[arc] = r * np.abs(arc_sweep(a[arc], b[arc], c, pieces.ccw[arc]))
    values = np.zeros((n_pieces, 5))
    values[:, :2], values[:, 4] = b, length * e_per_mm
    values[arc, 2:4] = pieces.centre[arc] - a[arc]
    column = 2 * np.where(arc, np.where(pieces.ccw, 2, 1), 0)  # G1, G2, G3
    column[first] += 1  # with the feed rate
    return np.asarray(templates)[np.repeat(np.arange(len(counts)), counts), column], values


def line_rows(pts, off, e_per_mm, templates):
    """(template ids, rows, counts) of G1 moves along each path ``pts[off[k]:off[k + 1]]``,
    the first with the feed rate; ``templates`` (n, 6): :meth:`Writer.move_templates`."""
    head = np.zeros(len(pts), bool)
    head[off[:-1]] = True
    rows = np.flatnonzero(~head)  # a move to each point but a path's first
    values = np.zeros((len(rows), 5))
    values[:, :2], values[:, 4] = pts[rows], np.hypot(*(pts[rows] - pts[rows - 1]).T) * e_per_mm
    counts = np.maximum(np.diff(off) - 1, 0)
    column = np.zeros(len(rows), np.int64)
    column[(np.cumsum(counts) - counts)[counts > 0]] = 1
    return np.asarray(templates)[np.repeat(np.arange(len(counts)), counts), column], values, counts
