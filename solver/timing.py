"""Wall time per phase and peak memory, for stats.json and the benchmarks; progress bars."""
from __future__ import annotations

import resource
import sys
import time
from collections import defaultdict
from contextlib import contextmanager


class PhaseTimer:
    """Wall seconds per named phase, each second charged to exactly one phase.

    A phase opened inside another takes the time until it closes from the outer
    one (exclusive time), and time while no phase is open is ``other``: the
    phases of ``report`` add up to its total whatever nests in what.

    Parameters
    ----------
    clock : callable, optional
        Seconds as a float; ``time.perf_counter`` unless a test gives its own.

    Examples
    --------
    >>> timer = PhaseTimer()
    >>> with timer("solve"):
    ...     with timer("importance"):
    ...         pass
    >>> sorted(timer.report())
    ['importance', 'other', 'solve', 'total']
    """

    def __init__(self, clock=time.perf_counter):
        self.clock = clock
        self.seconds = defaultdict(float)
        self.open = []
        self.start = self.mark = clock()

    def _charge(self):
        """Give the seconds since the last change to the innermost open phase."""
        now = self.clock()
        self.seconds[self.open[-1] if self.open else "other"] += now - self.mark
        self.mark = now

    @contextmanager
    def __call__(self, phase):
        self._charge()
        self.open.append(phase)
        try:
            yield
        finally:
            self._charge()
            self.open.pop()

    def report(self):
        """{"total": s, phase: s, ..., "other": s} in milliseconds' rounding (each of
        the phases to 0.5 ms, so they add up to the total within 0.5 ms per phase)."""
        self._charge()
        out = {"total": self.mark - self.start, **self.seconds}
        out.setdefault("other", 0.0)
        return {k: round(v, 3) for k, v in out.items()}


def progress_bar(enabled, total, what, unit="it"):
    """A tqdm progress bar on stderr, or a silent one (``enabled`` False).

    Parameters
    ----------
    enabled : bool
    total : int or None
        What a full bar counts (None: no total, a counter).
    what : str
        Its label.
    unit : str
        What it counts.

    Returns
    -------
    tqdm.tqdm
        Erased when closed (``leave=False``): the summaries printed after it stay.

    Examples
    --------
    >>> with progress_bar(False, 3, "drawing", "view") as bar:
    ...     bar.update(3)
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit=unit, file=sys.stderr, disable=not enabled,
                leave=False)


def peak_memory_mb():
    """Peak resident memory of this process so far, MiB.

    VmHWM from /proc where there is one: a child made by fork inherits its
    parent's ru_maxrss, so that would report the parent's peak.
    """
    peak = proc_mib("/proc/self/status", "VmHWM")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0 if peak is None else peak


def proc_mib(path, key):
    """The ``key: N kB`` line of a /proc file (status, meminfo) in MiB; None without it."""
    try:
        with open(path) as lines:
            for line in lines:
                if line.startswith(f"{key}:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None
