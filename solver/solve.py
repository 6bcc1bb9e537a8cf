"""The solve: prepared scene -> hierarchy and links -> radiosity (and importance)."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field, fields, replace

import numpy as np
import scipy.sparse as sp

from .clusters import cluster_roots, initial_pairs
from .contacts import ContactSegments, contact_segments, crossed, extend_crossed
from . import budget as memory
from .config import BYTES_PER_LINK, DEFAULT_TOL, TOLERANCES, SolverConfig, check_config
from .errors import BudgetError, ConfigError, SceneError
from .hierarchy import Hierarchy, SceneTriangles, roots_from_scene, warm_start
from .importance_sources import Hits, combine_sources
from .links import Links, evaluate_batches
from .prepare import prepare_scene
from .refinement import (contact_error, link_error, over_share, refine, seen_error,
                         seen_link_error)
from .sampling import streams
from .scene import Scene, materials
from .sensors import Sensors, add_sensors, attach_importance, direct_fields, solve_importance
from .solution import Solution
from .timing import PhaseTimer, peak_memory_mb, progress_bar
from .transport import ClusterTransfer, Transport, solve_fixed_point
from .views import gather_views, view_cameras
from .visibility import Occluders, covered, unoccluded_roots

@dataclass
class Progress:
    """What a solve has done so far: the counts stats.json reports."""

    links_evaluated: int = 0
    iterations: int = 0
    residual: float = 0.0
    importance_residual: float = 0.0
    passes: int = 0
    budget_reached: bool = False


@dataclass
class SolverState:
    """What changes during a solve (the config does not).

    The scene and its geometry, the links and what each pass keeps for the
    next (cluster transfers, hemisphere cover, contacts, element values), the
    sensors (``sensors.Sensors``) and the counts (``Progress``).
    """

    config: SolverConfig
    scene: Scene
    h: Hierarchy
    tris: SceneTriangles
    occluders: Occluders
    rng: np.random.Generator
    rho: np.ndarray
    E: np.ndarray
    timer: PhaseTimer
    memory: memory.MemoryBudget
    sensors: Sensors
    progress: Progress = field(default_factory=Progress)
    links: Links | None = None
    clusters: ClusterTransfer | None = None
    covered_elements: np.ndarray | None = None
    B_elements: np.ndarray | None = None
    I_elements: np.ndarray | None = None
    contacts: ContactSegments | None = None
    contact: np.ndarray | None = None


def link_budget(config, budget=None):
    """The largest number of links refinement may create: ``config.max_links``, else
    what the memory budget (a MemoryBudget; None: the config's) holds at BYTES_PER_LINK."""
    if config.max_links is not None:
        return int(config.max_links)
    budget = budget or memory.MemoryBudget(config.memory_budget_mb)
    return int(budget.limit / BYTES_PER_LINK)


def all_pairs(ids):
    """Every ordered pair of distinct ids: receiver, source, (k*(k-1),) int64 each."""
    r, s = np.meshgrid(ids, ids, indexing="ij")
    off = r != s
    return r[off], s[off]


def leaf_cover(state):
    """(n_l,) float64: ``visibility.covered`` of every leaf, cast once per element."""
    h, known = state.h, state.covered_elements
    known = np.full(len(h), np.nan) if known is None else np.concatenate(
        [known, np.full(len(h) - len(known), np.nan)])
    leaves = h.leaves
    new = leaves[np.isnan(known[leaves])]
    known[new] = covered(h, state.tris, state.occluders, new, TOLERANCES.enclosure_rays,
                         state.rng)
    state.covered_elements = known
    return known[leaves]


def solve_radiosity(state, rtol=None):
    """Solve B on the current links, warm-started from the previous pass.

    Parameters
    ----------
    state : SolverState
    rtol : float, optional
        Residual to reach; None for ``config.solve_rtol``.

    Returns
    -------
    T : Transport
    B : (n_l, c) float64, W/m^2
        Leaf radiosity; ``state.B_elements`` gets it pulled to every element.
    """
    h = state.h
    with state.timer("transport"):
        T = Transport.build(h, state.links, state.rho, covered=leaf_cover(state),
                            previous=state.clusters, occluders=state.occluders, rng=state.rng,
                            E_surface=state.E)
    state.clusters = T.clusters
    E_leaf = state.E[state.h.surface[T.leaves]]
    with state.timer("solve"):
        B, iterations, residual = solve_fixed_point(
            T.bounce, E_leaf, warm_start(state.h, state.B_elements, T.leaves),
            state.config.solve_rtol if rtol is None else rtol, state.config.max_iterations)
    state.progress.iterations += iterations
    state.progress.residual = residual
    state.B_elements = T.pull(B)
    return T, B


def initial_links(state):
    """Links of the starting configuration.

    Leaf pairs for uniform; with clusters, the top cluster's interaction
    split until well separated (``clusters.initial_pairs``); else root pairs.
    """
    h, config = state.h, state.config
    budget = link_budget(config, state.memory)
    if config.method == "uniform":
        check_uniform(state, budget)
        for _ in range(config.level):
            h.split(h.leaves)
    if h.is_cluster.any():
        receiver, source = initial_pairs(h, TOLERANCES.cluster_separation,
                                         config.cluster_small * state.occluders.diagonal,
                                         min(budget, state.memory.limit // memory.BYTES_PER_PAIR))
    else:
        check_pairs(state, len(h.leaves), budget)
        receiver, source = all_pairs(h.leaves)
    if len(receiver) > budget:
        raise BudgetError(f"{len(receiver)} initial link candidates exceed the link budget "
                          f"of {budget} (raise --max-links or lower --level)")
    check_cluster_weights(state, receiver, source)
    linking = progress_bar(config.progress, len(receiver), "linking", "link")
    with state.timer("links"), linking as bar:
        state.progress.links_evaluated += len(receiver)
        state.links = evaluate_batches(h, receiver, source, state.occluders, state.rng,
                                       config, bar)


def check_uniform(state, budget):
    """BudgetError before ``uniform`` splits every root ``level`` times, if the leaves or
    their pairs would not fit (every split makes four children)."""
    level, roots = state.config.level, len(state.h)
    # in floats: 4**30 leaves of 4**30 pairs each overflow int64; and 4.0**600 a float,
    # where 4**64 leaves are past any budget already
    leaves = float(roots) * 4.0 ** min(level, 64)
    more = "more than " if level > 64 else ""
    state.memory.check(f"--level {level}'s {more}{leaves:.3g} elements", leaves * 4 / 3 *
                       memory.BYTES_PER_ELEMENT, "lower --level")
    check_pairs(state, leaves, budget)


def check_pairs(state, leaves, budget):
    """BudgetError before every pair of ``leaves`` elements is listed and linked, if the
    pairs exceed the link budget or their lists the memory budget."""
    pairs = float(leaves) * (leaves - 1)
    change = ("lower --level" if state.config.method == "uniform" else
              "use --clusters on (or auto)")
    if pairs > budget:
        raise BudgetError(f"{pairs:.4g} initial links (every pair of {leaves:.0f} elements) "
                          f"exceed the link budget of {budget}: {change}, or raise "
                          "--max-links or --memory-budget")
    state.memory.check(f"the {pairs:.4g} initial link candidates", pairs *
                       (memory.BYTES_PER_PAIR + BYTES_PER_LINK), change)


def check_cluster_weights(state, receiver, source):
    """BudgetError before the weights of the links with a cluster at one end are made
    (``transport.ClusterTransfer``), if their entries, one per root of each cluster end,
    would not fit."""
    h = state.h
    size = np.where(h.is_cluster, h.span[:, 1] - h.span[:, 0], 0)
    entries = float(size[receiver].sum() + size[source].sum())
    state.memory.check(f"the initial cluster links' {entries:.3g} face weights",
                       entries * memory.BYTES_PER_WEIGHT,
                       f"simplify the scene (its {len(h.roots):,} faces are many small ones)")


def check_sources(budget, sources, subpixels=1):
    """BudgetError before a source's rays are traced (``ImportanceSource.ray_budget``), if they
    would not fit the budget (a MemoryBudget)."""
    for src in sources:
        count, rays, frames, noun, setting = src.ray_budget(subpixels)
        if count == 0:
            continue
        frames_text = f" x {frames} frames" if frames > 1 else ""
        budget.check(f"the {float(count):.4g} {noun}{frames_text} of {src.label} {src.name!r}",
                     rays * (memory.BYTES_PER_PIXEL + frames * memory.BYTES_PER_FRAME_PIXEL),
                     f"lower its {setting}")


def batch_config(config, budget):
    """``config`` with ``link_chunk`` no larger than the budget (a MemoryBudget) allows:
    each link of a batch casts up to ``rays_per_link * partial_rays`` rays and has
    ``4**quadrature_level`` receiver points. BudgetError if one link's rays, or one
    pixel's in the final gather, would not fit a batch of their own."""
    rays = config.rays_per_link * config.partial_rays + 4 ** config.quadrature_level
    for what, count, change in (
            ("one link's rays", max(rays, config.cluster_points), "lower --rays-per-link"),
            ("one pixel's final-gather rays", config.indirect_rays + config.gather_rays,
             "lower --indirect-rays and --gather-rays")):
        budget.check(f"{what} ({count:,})", count * memory.BYTES_PER_RAY / memory.BATCH_SHARE,
                     change)
    return replace(config, link_chunk=min(config.link_chunk,
                                          budget.batch(rays * memory.BYTES_PER_RAY)))


def pass_error(state, T, B):
    """Link errors and the threshold they are held to, for the config's method.

    Returns
    -------
    error : (L,) float64
    threshold : float
    element_error : (n,) float64
        Each element's ``refinement.contact_error``, held to the same threshold; with
        importance and ``config.seen_share``, over it too for the seen leaves
        ``refinement.over_share`` picks by their ``seen_error``.
    any_area : (n,) bool or None
        Those of the picked leaves that take at least ``TOLERANCES.seen_hits`` of the
        sensors' rays, which may be split below the minimum area; None without the
        seen criterion.
    to_source : (L,) bool or None
        The links into seen leaves ``over_share`` picks by their
        ``refinement.seen_link_error``, refined at their source; None without it.
    """
    config, h = state.config, state.h
    tol = DEFAULT_TOL[config.method] if config.tol is None else config.tol
    if config.method == "hr":
        roots = h.roots
        importance, oracle = None, "bound"
        emitted = h.area[roots, None] * state.E[h.surface[roots]]
        threshold = tol * float(emitted.mean(axis=1).sum())
    else:
        S = combine_sources(direct_fields(state), state.scene.combine)
        I = solve_importance(state, T, S, rtol=_pass_rtol(config))
        state.I_elements = T.pull(I)
        state.sensors.pass_importance = S, I
        importance, oracle = state.I_elements, config.oracle
        response = float((T.leaf_area * S) @ B.mean(axis=1))  # <S, B>
        threshold = tol * response
    with state.timer("error"):
        error = link_error(h, state.links, T, state.B_elements, importance, oracle).mean(axis=1)
        element = contact_error(h, state.links, T, state.B_elements, state.contact,
                                importance).mean(axis=1)
        any_area = to_source = None
        if importance is not None and config.seen_share is not None:
            # the seen leaves' errors share a sign at the sensor: held to a share of it
            # together, those of the leaves and those of the links into them
            frames = [f for frames in state.sensors.hits for f in frames if isinstance(f, Hits)]
            seen, hits, share = seen_error(h, state.links, T, B, state.E[h.surface[T.leaves]],
                                           frames, state.occluders, state.rng,
                                           TOLERANCES.seen_rays)
            seen_links = seen_link_error(h, state.links, T, state.B_elements, share,
                                         state.occluders, state.rng)
            over = over_share(np.concatenate([seen, seen_links]), response, config.seen_share)
            over, to_source = over[:len(h)], over[len(h):]
            element = np.where(over, np.maximum(element, threshold + np.abs(seen)), element)
            error = np.where(to_source, np.maximum(error, threshold + np.abs(seen_links)),
                             error)
            # graz: at the minimum area (0.1 m^2) 200 leaves held the 13% of <S, B> refinement
            # left; their hits, not the area, bound how far splitting them can tell more
            any_area = over & (hits >= TOLERANCES.seen_hits)
        return error, threshold, element, any_area, to_source


def refine_loop(state, min_area, on_pass=None):
    """Refine links until none exceeds the tolerance: HR's BF oracle or Smits' importance.

    ``on_pass(solution)``, when given, sees the solution of every pass before
    it is refined (for animations of the refinement).
    """
    config = state.config
    # no total: refinement ends when no link is over the tolerance, seldom at max_passes
    with progress_bar(config.progress, None, "refining", "pass") as bar:
        for _ in range(config.max_passes):
            T, B = solve_radiosity(state, _pass_rtol(config))
            error, threshold, element_error, any_area, to_source = pass_error(state, T, B)
            if on_pass is not None:
                with state.timer("results"):
                    snapshot = Solution.from_state(state.scene, config, state, T, B)
                    snapshot.stats.update(solve_stats(state, T))
                    if state.sensors.pass_importance is not None:
                        attach_importance(snapshot, state, T, *state.sensors.pass_importance)
                on_pass(snapshot)
            with state.timer("links"):
                state.links, report = refine(state.h, state.links, error, threshold,
                                             state.occluders, state.rng, config, min_area,
                                             link_budget(config), element_error, any_area,
                                             to_source)
                state.contact = extend_crossed(state.h, state.contact, state.contacts)
            state.progress.passes += 1
            state.progress.links_evaluated += report.evaluated
            bar.update(1)
            # the worst link against the tolerance, and the leaves the summary will count
            worst = error.max(initial=0.0) / threshold
            bar.set_postfix(over_tol=report.refined, worst=f"{worst:.3g}x tol",
                            leaves=int((state.h.first_child < 0).sum()), links=len(state.links))
            if report.budget_reached:
                state.progress.budget_reached = True
                print(f"hradviz: link budget of {link_budget(config)} reached: refinement "
                      "stopped before the tolerance was met", file=sys.stderr)
                break
            if report.refined == 0:
                break


def _pass_rtol(config):
    """Residual of the solves inside refinement passes: the link errors they feed
    need a few digits, the final solve all of ``solve_rtol``."""
    return max(config.solve_rtol, TOLERANCES.pass_rtol)


def solve(scene, method=None, tol=None, config=None, on_pass=None, views=(), **settings):
    """Solve a scene for radiosity.

    Parameters
    ----------
    scene : Scene
        From ``load_scene`` or built in code.
    method : {"uniform", "hr", "importance"}, optional
        None for ``config.method`` ("hr" without a config).
    tol : float, optional
        Refinement tolerance (see ``SolverConfig.tol``); None for ``config.tol``
        (without a config, the method's default).
    config : SolverConfig, optional
        Base settings; ``method``, ``tol`` and ``settings``, when given, override them.
    on_pass : callable, optional
        Called with the Solution of every refinement pass (radiosity, and for
        the importance method its importance, direct importance and error).
    views : sequence of Camera or CameraPath
        Cameras (a path: each of its frames) at which the final image is
        gathered after the solve, as at a camera source, whether or not the
        importance came from them (``views.gather_views``).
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
    timer = PhaseTimer()
    with timer("prepare"):
        given = {name: value for name, value in (("method", method), ("tol", tol))
                 if value is not None}
        config = configure(config, **given, **settings)
        budget = memory.MemoryBudget(config.memory_budget_mb)
        config = batch_config(config, budget)
        if not isinstance(scene, Scene):
            raise SceneError("<code>", f"solve needs a solver.Scene, not {type(scene).__name__}")
        cameras = view_cameras(views, [source.name for source in scene.importance])
        check_sources(budget, (*select_sources(scene, config), *cameras), config.subpixels)
        state = prepare_state(scene, config, budget, timer)
    h = state.h
    # the faces' area: a cluster's area is its faces', so h.area.sum() would count each
    # face once per cluster level above it (the museum's 8x: its 0.64 m^2 pedestal top
    # under the sculpture could not be split, docs/design.md section 13 item 9)
    min_area = (config.min_area if config.min_area is not None
                else config.min_area_fraction * float(h.area[~h.is_cluster].sum()))
    initial_links(state)
    if config.method != "uniform":
        with state.timer("prepare"):
            state.contacts = contact_segments(h, state.tris.triangles,
                                              TOLERANCES.contact * state.occluders.diagonal,
                                              state.tris.twins(len(h.roots)))
            state.contact = crossed(h, np.arange(len(h)), state.contacts)
        refine_loop(state, min_area, on_pass)
    # Solution.transport keeps the operator solved with
    T, B = solve_radiosity(state)
    with timer("results"):
        # the sensors' parts are timed as theirs (importance, solve, gather) inside this
        solution = Solution.from_state(state.scene, config, state, T, B)
        if state.sensors.sources:
            add_sensors(solution, state, T, B)
    if cameras:
        with timer("views"):
            gather_views(solution, cameras)
    with timer("results"):
        solution.stats.update(solve_stats(state, T))
    return solution


def prepare_state(scene, config, budget=None, timer=None):
    """The state a solve starts from: the prepared scene, its root (or cluster)
    hierarchy, the occluders, the materials and the importance sources.

    Parameters
    ----------
    scene : Scene
    config : SolverConfig
    budget : MemoryBudget, optional
        What the solve may allocate (``solver.budget``); None: ``config.memory_budget_mb``.
    timer : PhaseTimer, optional
        The solve's, started before its checks; None: a new one.

    Returns
    -------
    SolverState
        No links yet (``initial_links`` makes them).

    Raises
    ------
    SceneError
        Method "importance" with no importance source.
    """
    budget = budget or memory.MemoryBudget(config.memory_budget_mb)
    timer = timer or PhaseTimer()
    with timer("prepare"):
        prepared, _ = prepare_scene(scene, hover=config.hover)
        rho, E = materials(prepared, config.grey_channels)
        h, triangles = roots_from_scene(prepared)
        if use_clusters(config, len(h)):
            # emitters in a tree of their own (clusters.cluster_roots says why)
            h, triangles = cluster_roots(h, triangles, TOLERANCES.cluster_size,
                                         group=(E[h.surface] > 0).any(axis=1))
        occluders = Occluders(triangles.triangles, threads=config.threads,
                              max_rays=budget.batch(memory.BYTES_PER_RAY),
                              clear_roots=(unoccluded_roots(h, triangles.triangles)
                                           if config.shaft_test else None))
    links, sensors, gather, pixels = streams(config.seed)
    state = SolverState(config, prepared, h, triangles, occluders, links, rho, E, timer, budget,
                        Sensors(select_sources(prepared, config), sensors, gather, pixels))
    if config.method == "importance" and not state.sensors.sources:
        raise SceneError(scene.path, "method 'importance' needs an [[importance]] source",
                         field="importance")
    return state


def solve_stats(state, T):
    """What stats.json reports of the solve itself: its counts, rays, time and memory.

    Parameters
    ----------
    state : SolverState
    T : Transport
        The operator of the links now.

    Returns
    -------
    dict
        ``links``, ``rays`` (visibility), ``sensor_rays``, ``rays_per_link``,
        ``passes``, ``iterations``, ``residual``, ``importance_residual``,
        ``budget_reached``, ``roots``, ``clusters``, ``time_s`` (per phase),
        ``memory_budget_mb``, ``peak_temporaries_mb`` (``solver.budget``),
        ``peak_memory_mb`` and ``array_bytes``'s ``memory_bytes`` and
        ``bytes_per_link``.
    """
    progress, occluders, h = state.progress, state.occluders, state.h
    return {"links": len(state.links), "rays": occluders.rays,
            "sensor_rays": occluders.sensor_rays,
            "rays_per_link": round(occluders.rays / max(progress.links_evaluated, 1), 2),
            "passes": progress.passes, "iterations": progress.iterations,
            "residual": progress.residual, "importance_residual": progress.importance_residual,
            "budget_reached": progress.budget_reached, "roots": int(len(h.roots)),
            "clusters": int(h.is_cluster.sum()), "time_s": state.timer.report(),
            "memory_budget_mb": round(state.memory.limit / 2**20, 1),
            "peak_temporaries_mb": round(state.memory.peak_mb, 3),
            "peak_memory_mb": round(peak_memory_mb(), 1), **array_bytes(state, T)}


def configure(config=None, **settings):
    """``config`` (None: the defaults) with ``settings`` replaced, checked.

    Raises
    ------
    ConfigError
        An unknown setting, or one out of its range (``config.check_config``).
    """
    known = {f.name for f in fields(SolverConfig)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ConfigError(unknown[0], "is not a solver setting (see SolverConfig)")
    if config is not None and not isinstance(config, SolverConfig):
        raise ConfigError("config", f"must be a SolverConfig, not {type(config).__name__}")
    config = replace(config or SolverConfig(), **settings)
    check_config(config)
    return config


def array_bytes(state, T):
    """What the element and link arrays and the transport operators hold, in bytes.

    Returns
    -------
    dict
        ``memory_bytes`` (``elements``, ``links``, ``transport``) and
        ``bytes_per_link``: links and transport over the number of links, the
        figure ``BYTES_PER_LINK`` budgets.
    """
    def nbytes(obj):
        if sp.issparse(obj):
            return sum(getattr(obj, a).nbytes for a in ("data", "indices", "indptr"))
        if isinstance(obj, np.ndarray):
            return obj.nbytes
        return sum(nbytes(getattr(obj, f.name)) for f in fields(obj))
    sizes = {"elements": nbytes(state.h), "links": nbytes(state.links),
             "transport": nbytes(T.P) + nbytes(T.K) + nbytes(T.clusters)}
    return {"memory_bytes": sizes, "bytes_per_link":
            round((sizes["links"] + sizes["transport"]) / max(len(state.links), 1), 1)}


def use_clusters(config, roots):
    """Whether a solve of ``roots`` root elements starts from a cluster tree."""
    if config.method == "uniform":
        return False
    return roots > config.cluster_roots if config.clusters is None else config.clusters


def select_sources(scene, config):
    """The scene's importance sources named in ``config.importance`` (all when None)."""
    if config.importance is None:
        return tuple(scene.importance)
    by_name = {src.name: src for src in scene.importance}
    unknown = [n for n in config.importance if n not in by_name]
    if unknown:
        raise SceneError(scene.path, f"no importance source named {unknown[0]!r} (the scene "
                         f"has {', '.join(by_name) or 'none'})", field="importance")
    return tuple(by_name[n] for n in config.importance)


