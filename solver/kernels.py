"""Which form of a kernel a call runs: its numpy reference or its compiled loop.

Every kernel of ``solver.compiled`` has a numpy reference, the tested
definition; the loop is worth it only on calls large enough to repay numba's
import (1.1 s on a quiet machine, more than a whole small solve) and the load of
its cached code. Each kernel's module names the sizes at which it switches.
"""
from __future__ import annotations

import sys


def compiled_loops(size, threshold, loaded=None):
    """``solver.compiled`` for a call of ``size`` work items, or None for the numpy form.

    Parameters
    ----------
    size : int
        The call's work: points, vertices, point-edge pairs or pixel shifts.
    threshold : int
        The size from which the kernel's loop repays importing numba.
    loaded : int, optional
        The size from which it takes the loop once another call has imported
        numba (its import paid, only the loop's speed counts); None: ``threshold``.
        The kernels whose loops give other bits than numpy (``point_to_polygon``'s
        arctan2) keep None, so that a solve's links do not depend on whether some
        other call loaded numba first.

    Returns
    -------
    module or None

    Examples
    --------
    >>> compiled_loops(10, 1_000_000) is None
    True
    """
    if size >= threshold or (loaded is not None and size >= loaded
                             and "solver.compiled" in sys.modules):
        from . import compiled

        return compiled
    return None
