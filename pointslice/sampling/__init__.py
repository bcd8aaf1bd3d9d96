"""Stage 2: point clouds with a guaranteed density."""

from .density import (
    PatchSet,
    SamplingPlan,
    bernstein,
    bezier_control,
    derivative_bounds,
    plan_sampling,
    sample,
)

__all__ = ["PatchSet", "SamplingPlan", "bernstein", "bezier_control", "derivative_bounds", "plan_sampling", "sample"]
