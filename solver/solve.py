"""The solve: prepared scene -> hierarchy and links -> radiosity (and importance)."""
from __future__ import annotations

import sys
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from .config import BYTES_PER_LINK, DEFAULT_TOL, SolverConfig
from .errors import BudgetError
from .hierarchy import Hierarchy, roots_from_scene
from .links import Links, evaluate_batches
from .prepare import prepare_scene
from .refinement import link_error, refine
from .solution import Solution
from .timing import PhaseTimer, peak_memory_mb
from .transport import Transport, solve_fixed_point
from .visibility import Occluders

METHODS = ("uniform", "hr", "importance")


@dataclass
class SolverState:
    """What changes during a solve (the config does not)."""

    config: SolverConfig
    h: Hierarchy
    occluders: Occluders
    rng: np.random.Generator
    rho: np.ndarray
    E: np.ndarray
    timer: PhaseTimer
    links: Links | None = None
    B_elements: np.ndarray | None = None
    iterations: int = 0
    residual: float = 0.0
    passes: int = 0
    budget_reached: bool = False
    at_min_area: int = 0


def materials(scene):
    """Reflectance and emission per surface: two (s, 3) float64 arrays."""
    rho = np.array([s.rho for s in scene.surfaces], dtype=np.float64)
    E = np.array([s.E for s in scene.surfaces], dtype=np.float64)
    return rho, E


def link_budget(config):
    """The largest number of links refinement may create."""
    if config.max_links is not None:
        return int(config.max_links)
    return int(config.memory_budget_mb * 2**20 / BYTES_PER_LINK)


def all_pairs(ids):
    """Every ordered pair of distinct ids: receiver, source, (k*(k-1),) int64 each."""
    r, s = np.meshgrid(ids, ids, indexing="ij")
    off = r != s
    return r[off], s[off]


def solve_radiosity(state):
    """Solve B on the current links, warm-started from the previous pass.

    Returns
    -------
    T : Transport
    B : (n_l, c) float64, W/m^2
        Leaf radiosity; ``state.B_elements`` gets it pulled to every element.
    """
    T = Transport.build(state.h, state.links, state.rho)
    E_leaf = state.E[state.h.surface[T.leaves]]
    x0 = None
    if state.B_elements is not None:
        old = state.B_elements
        # children start from their parent's value; a pass splits only old elements
        x0 = np.concatenate([old, old[state.h.parent[len(old):]]])[T.leaves]
    with state.timer("solve"):
        B, iterations, residual = solve_fixed_point(
            T.bounce, E_leaf, x0, state.config.solve_rtol, state.config.max_iterations)
    state.iterations += iterations
    state.residual = residual
    state.B_elements = T.pull(B)
    return T, B


def initial_links(state):
    """Links of the starting configuration: leaf pairs for uniform, root pairs otherwise."""
    h, config = state.h, state.config
    if config.method == "uniform":
        for _ in range(config.level):
            h.split(h.leaves)
    receiver, source = all_pairs(h.leaves)
    if len(receiver) > link_budget(config):
        raise BudgetError(f"{len(receiver)} initial link candidates exceed the link budget "
                          f"of {link_budget(config)} (raise --max-links or lower --level)")
    with state.timer("links"), _bar(config, len(receiver), "linking") as bar:
        state.links = evaluate_batches(h, receiver, source, state.occluders, state.rng,
                                       config, bar)


def refine_hr(state, min_area):
    """Hanrahan et al. (1991) BF refinement until no link exceeds the tolerance."""
    config = state.config
    tol = DEFAULT_TOL[config.method] if config.tol is None else config.tol
    emitted = float((state.h.area[:, None] * state.E[state.h.surface]).mean(axis=1)
                    [state.h.parent < 0].sum())
    with _bar(config, config.max_passes, "refining") as bar:
        for _ in range(config.max_passes):
            solve_radiosity(state)
            error = link_error(state.h, state.links, state.B_elements, state.rho)
            with state.timer("links"):
                state.links, report = refine(state.h, state.links, error, tol * emitted,
                                             state.occluders, state.rng, config, min_area,
                                             link_budget(config))
            state.passes += 1
            state.at_min_area = report.at_min_area
            bar.update(1)
            bar.set_postfix(links=len(state.links), elements=len(state.h))
            if report.budget_reached:
                state.budget_reached = True
                print(f"hradviz: link budget of {link_budget(config)} reached: refinement "
                      "stopped before the tolerance was met", file=sys.stderr)
                break
            if report.refined == 0:
                break


def _bar(config, total, what):
    """A tqdm progress bar on stderr, or a silent one."""
    return tqdm(total=total, desc=what, file=sys.stderr, disable=not config.progress,
                leave=False)


def solve(scene, method="hr", tol=None, config=None, **settings):
    """Solve a scene for radiosity.

    Parameters
    ----------
    scene : Scene
        From ``load_scene`` or built in code.
    method : {"uniform", "hr", "importance"}
    tol : float, optional
        Refinement tolerance (see ``SolverConfig.tol``); None for the default.
    config : SolverConfig, optional
        Base settings; ``method``, ``tol`` and ``settings`` override them.
    **settings
        Any other ``SolverConfig`` field, e.g. ``seed=1`` or ``level=3``.

    Returns
    -------
    Solution

    Examples
    --------
    >>> from solver import load_scene, solve
    >>> solution = solve(load_scene("data/cornell.toml"), method="hr")  # doctest: +SKIP
    >>> solution.save("out/cornell")  # doctest: +SKIP
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    config = replace(config or SolverConfig(), method=method, tol=tol, **settings)
    timer = PhaseTimer()
    with timer("prepare"):
        prepared, _ = prepare_scene(scene)
        h, triangles = roots_from_scene(prepared)
        occluders = Occluders(triangles.triangles, threads=config.threads)
    rho, E = materials(prepared)
    state = SolverState(config, h, occluders, np.random.default_rng(config.seed), rho, E, timer)
    min_area = config.min_area or config.min_area_fraction * float(h.area.sum())
    initial_links(state)
    if method != "uniform":
        refine_hr(state, min_area)
    T, B = solve_radiosity(state)
    return Solution.from_state(prepared, config, state, T, B, peak_memory_mb())
