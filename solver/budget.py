"""The memory budget: the large arrays of a solve estimated, and checked, before they are made.

Links are bounded by ``SolverConfig.max_links`` (or the budget over
``BYTES_PER_LINK``); the temporaries are bounded here. Each estimate is checked
before the memory is spent, so that a scene too big for its settings fails in
seconds with the setting to change, and batches of rays are sized from the
budget instead of from a fixed count.
"""
from __future__ import annotations

import numpy as np

from .errors import BudgetError
from .timing import proc_mib

#: Share of the machine's available memory a solve may use when no budget is given.
DEFAULT_SHARE = 0.5

#: Share of the budget one batch of rays may take: the link and element arrays, the
#: transport operators and the threads' other batches hold the rest.
BATCH_SHARE = 0.125

#: Bytes per visibility ray of a batch: both ends and the direction in float32 (36),
#: the ends' float64 sources and embree's copies and results (measured on the clusters
#: of a 2,000-face scene, 90-110 bytes per ray at the peak of ``transport.visible_weights``).
BYTES_PER_RAY = 128

#: Bytes per pixel of a camera (per viewer of a volume): its traced rays and hit points,
#: the located leaves, and the radiance, gathered and smoothed images (about 0.6 kB per
#: pixel over the process at 640 x 360 and 1280 x 720 on the Cornell box).
BYTES_PER_PIXEL = 1024

#: Bytes a path keeps per pixel of each frame between passes (``Hits``: leaf, point, ray).
BYTES_PER_FRAME_PIXEL = 40

#: Bytes per candidate pair while the initial links are chosen or listed: the two
#: element ids, the masks and copies of ``all_pairs`` and ``clusters.initial_pairs``.
BYTES_PER_PAIR = 64

#: Bytes per entry of a cluster link's weights, one entry per root of a cluster end, at
#: the peak of ``transport.ClusterTransfer.build``: the orientation weights' ids, vectors
#: and factors (about 100 bytes), visibility's masks and the sparse matrices made of them.
BYTES_PER_WEIGHT = 160

#: Bytes an element costs: the hierarchy's rows (vertices, centroid, normal, ids, ...).
BYTES_PER_ELEMENT = 320

#: Least bytes a face of a scene costs through a solve: its element rows and embree
#: triangles, its links, and its share of the cluster links' weights (the 50,000 small
#: triangles of a room: 120 kB per face in its initial cluster links alone). The MGF
#: reader refuses files whose faces, with their array instances, would exceed the budget
#: at this rate, before it holds them (its own lists take 1.0-1.3 kB per face).
BYTES_PER_FACE = 16384


def available_mb():
    """The memory the machine has available (MemAvailable), MiB; 4096 where unknown."""
    available = proc_mib("/proc/meminfo", "MemAvailable")
    return 4096.0 if available is None else available


def budget_mb(given=None):
    """The budget in MiB: ``given``, else ``DEFAULT_SHARE`` of the available memory."""
    return float(given) if given is not None else DEFAULT_SHARE * available_mb()


class MemoryBudget:
    """The budget of one solve, and the largest temporary estimated against it.

    Parameters
    ----------
    limit_mb : float or None
        MiB; None for ``DEFAULT_SHARE`` of the available memory.

    Attributes
    ----------
    limit : float, bytes
    peak : float, bytes
        The largest estimate checked so far (``peak_temporaries_mb`` in stats.json).

    Examples
    --------
    >>> budget = MemoryBudget(100)
    >>> budget.check("a camera's rays", 10 * 2**20, "lower its resolution")
    >>> budget.peak / 2**20
    10.0
    >>> budget.check("rays", 200 * 2**20, "lower its resolution")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    solver.errors.BudgetError: rays would need about 200 MiB, more than the memory budget of ...
    """

    def __init__(self, limit_mb=None):
        self.limit = budget_mb(limit_mb) * 2**20
        self.peak = 0.0

    def check(self, what, nbytes, change):
        """Raise BudgetError, saying what to ``change``, if ``nbytes`` exceed the budget."""
        if nbytes > self.limit:
            need = f"{nbytes / 2**20:,.0f}" if nbytes < 2**50 else f"{nbytes / 2**20:.3g}"
            raise BudgetError(f"{what} would need about {need} MiB, more than "
                              f"the memory budget of {self.limit / 2**20:,.0f} MiB: {change}, "
                              "or raise --memory-budget")
        self.peak = max(self.peak, float(nbytes))

    def batch(self, bytes_each):
        """How many items of ``bytes_each`` bytes one batch may hold (at least 1)."""
        return max(1, int(BATCH_SHARE * self.limit // bytes_each))

    @property
    def peak_mb(self):
        """float, MiB: ``peak``."""
        return self.peak / 2**20


def batches(sizes, most):
    """Bounds of consecutive batches of items whose sizes sum to about ``most`` at most.

    Parameters
    ----------
    sizes : (n,) int64
        The size (rays, pairs) of each item; an item is never split.
    most : int or None
        None: one batch.

    Returns
    -------
    (b + 1,) int64
        Batch i is items ``bounds[i]:bounds[i + 1]``. A batch holds less than
        ``2 * most`` (or one item larger than that): it starts at the item that
        reaches a multiple of ``most``.

    Examples
    --------
    >>> batches(np.array([3, 3, 3, 3]), 6).tolist()
    [0, 2, 4]
    >>> batches(np.array([3, 3, 3, 3]), None).tolist()
    [0, 4]
    """
    sizes = np.asarray(sizes, np.int64)
    starts = np.cumsum(sizes) - sizes
    if most is None or len(sizes) == 0:
        return np.array([0, len(sizes)])
    marks = np.arange(0, starts[-1] + 1, max(int(most), 1))
    cuts = np.unique(np.searchsorted(starts, marks, "right") - 1)
    return np.append(cuts, len(sizes))
