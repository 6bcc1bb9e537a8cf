"""Wall time per phase and peak memory, for stats.json and the benchmarks; progress bars."""
from __future__ import annotations

import resource
import sys
import time
from collections import defaultdict
from contextlib import contextmanager


class PhaseTimer:
    """Accumulates wall seconds per named phase.

    Examples
    --------
    >>> timer = PhaseTimer()
    >>> with timer("solve"):
    ...     pass
    >>> sorted(timer.seconds)
    ['solve']
    """

    def __init__(self):
        self.seconds = defaultdict(float)
        self.start = time.perf_counter()

    @contextmanager
    def __call__(self, phase):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[phase] += time.perf_counter() - t0

    def report(self):
        """{"total": s, phase: s, ...} rounded to milliseconds."""
        out = {"total": time.perf_counter() - self.start, **self.seconds}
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
