"""Allocation of the planner's large tables: the visibility database and the evaluator's copy.

numpy advises the kernel to back every array of 4 MiB or more with transparent huge pages.
Where the kernel's defrag setting is "madvise" (the default of common Linux distributions), the
first touch of such memory can stall on memory compaction: filling the evaluator's 117 MB table
of a 2,000-target plan took 1.0-1.3 s with the advice and 0.2 s without it on the project's
2-core machine (docs/design.md, section Scale). ``table`` allocates with the advice
off; it is a process-wide numpy switch, restored as soon as the array exists.
"""
from __future__ import annotations

import numpy as np

try:   # numpy 2 (and 1.26's forward-compatible alias)
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:   # older numpy 1.x
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:   # a numpy without the switch: plain allocation
        _set_madvise_hugepage = None


def table(shape, dtype, zeroed=True):
    """A new array (zeros, or uninitialised with ``zeroed=False``) without the huge-page
    advice."""
    make = np.zeros if zeroed else np.empty
    if _set_madvise_hugepage is None:
        return make(shape, dtype)
    previous = _set_madvise_hugepage(False)
    try:
        return make(shape, dtype)
    finally:
        _set_madvise_hugepage(previous)
