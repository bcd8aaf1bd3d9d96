"""Many parts at once: ``pointslice batch`` (a manifest or a glob, one worker process per part,
timeouts, memory caps, a content-addressed cache, a summary), locally or on a Dask cluster."""

from .manifest import Part, read_parts
from .runner import BatchSettings, run_batch
from .summary import FIELDS, write_summary

__all__ = ["FIELDS", "BatchSettings", "Part", "read_parts", "run_batch", "write_summary"]
