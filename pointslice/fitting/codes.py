"""Named codes shared by the slicing and the fit: what a sample is, and how a chain is fitted."""

from __future__ import annotations

from enum import Enum, IntEnum


class Mark(IntEnum):
    """What the slicing knows of the faces at a boundary sample (an ``int8`` per sample).

    Set by :mod:`pointslice.slicing.corners` and :mod:`pointslice.slicing.flats`, read by
    :func:`pointslice.fitting.fit_chain`.
    """

    NONE = 0  #: nothing known: the fit finds its own corners
    ARC = 1  #: on a fillet's arc: no corner is made here
    FIXED = 2  #: a corner left where it is: a fillet's tangent point, a step's foot
    CREASE = 3  #: two faces meet at an angle gentler than ``corner_angle``: a corner all the same


class FitMode(str, Enum):
    """How a chain's B-spline is set up (see :func:`pointslice.fitting.bspline._design`)."""

    PERIODIC = "periodic"  #: closed and smooth all round
    OPEN = "open"  #: an open chain: clamped at both ends
    LOOP = "loop"  #: closed through a corner: clamped there, first and last control points shared
