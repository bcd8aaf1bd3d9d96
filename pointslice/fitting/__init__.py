"""Stage 4: B-spline curves fitted to ordered boundary chains within a tolerance."""

from .bspline import Contour, fit_chain

__all__ = ["Contour", "fit_chain"]
