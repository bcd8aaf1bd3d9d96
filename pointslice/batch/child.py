"""The worker process of one part: ``python -m pointslice.batch.child MIB slice MODEL -o DIR ...``.

Loads numpy, numba and shapely, sets the address-space cap (RLIMIT_AS), asks to be killed with
its parent (so a Dask worker that dies takes its part down with it), then runs the ``slice``
command itself: the batch slices exactly as ``pointslice slice`` does.
"""

from __future__ import annotations

import resource
import signal
import sys

from .worker import EXIT_MEMORY

_PR_SET_PDEATHSIG = 1


def _die_with_parent():
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the batch's own kill still applies
        pass


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    mib = float(argv.pop(0))
    _die_with_parent()
    # the libraries every slice needs, loaded before the cap: their mapping of shared objects
    # under a small cap would fail as a load error ("could not load libllvmlite.so") rather
    # than as the MemoryError of the part's own work that the cap is there to catch
    import numba  # noqa: F401
    import numpy  # noqa: F401
    import shapely  # noqa: F401

    if mib > 0:
        cap = int(mib * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    try:
        from ..cli import main as cli_main

        return cli_main(argv)
    except MemoryError:
        print(f"pointslice: error: out of memory: the part's cap of {mib:g} MiB (--memory-mib) was reached",
              file=sys.stderr)
        return EXIT_MEMORY


if __name__ == "__main__":
    sys.exit(main())
