"""Compiled loops (numba) for the kernels whose numpy forms spend their time in temporaries.

Each kernel takes the arguments of its numpy reference and returns what it
returns; the reference stays the tested definition
(``tests/solver/test_compiled.py`` holds them equal on the same random
numbers). Importing numba costs 1.5-2.4 s here, more than the whole solve of a
small scene, so only a call big enough to repay it imports this module
(``geometry.COMPILED_POINTS``); ``cache=True`` keeps the machine code beside
this file, so later processes load it instead of compiling it again.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _points_in_fans(v0, edges, cumulative, rows, u, v, pick, shrink, out):
    one, third = v0.dtype.type(1.0), v0.dtype.type(1.0 / 3.0)
    last = cumulative.shape[1] - 1
    for i in range(len(rows)):
        row, s = rows[i], shrink[i]
        total = cumulative[row, last]
        for j in range(u.shape[1]):
            a, b = u[i, j], v[i, j]
            if a + b > one:
                a, b = one - a, one - b
            a, b = (one - s) * a + s * third, (one - s) * b + s * third
            # the first fan triangle whose running area passes pick's share of the total
            share, t = pick[i, j] * total, 0
            for q in range(last + 1):
                t += share > cumulative[row, q]
            t = min(t, last)
            for d in range(3):
                out[i, j, d] = v0[row, d] + a * edges[row, t, d] + b * edges[row, t + 1, d]


def points_in_fans(v0, edges, cumulative, rows, u, v, pick, shrink):
    """``geometry.points_in_fans`` as one loop over the points.

    Parameters and returns as ``geometry.points_in_fans``.
    """
    out = np.empty((*u.shape, 3), v0.dtype)
    contiguous = (np.ascontiguousarray(a) for a in (v0, edges, cumulative, rows, u, v, pick,
                                                    shrink))
    _points_in_fans(*contiguous, out)
    return out
