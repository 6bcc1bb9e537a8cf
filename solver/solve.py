"""The solve: prepared scene -> hierarchy and links -> radiosity (and importance)."""
from __future__ import annotations

import sys
from dataclasses import dataclass, fields, replace

import numpy as np
import scipy.sparse as sp
from tqdm import tqdm

from .clusters import cluster_roots, initial_pairs
from .contacts import ContactSegments, contact_segments, crossed, extend_crossed
from .config import BYTES_PER_LINK, DEFAULT_TOL, TOLERANCES, SolverConfig
from .errors import BudgetError, NonFiniteError, SceneError
from .final_gather import gather_at, indirect_at, object_points, smooth_over_surfaces
from .hierarchy import Hierarchy, SceneTriangles, roots_from_scene
from .importance_sources import combine_sources, locate, object_importance, sensor_hits
from .scene import Camera, CameraPath, ObjectImportance, Scene
from .links import Links, evaluate_batches, unoccluded_roots
from .prepare import prepare_scene
from .refinement import contact_error, link_error, refine
from .solution import Solution, rgb
from .timing import PhaseTimer, peak_memory_mb
from .transport import ClusterTransfer, Transport, solve_fixed_point
from .visibility import Occluders, enclosed

METHODS = ("uniform", "hr", "importance")


@dataclass
class SolverState:
    """What changes during a solve (the config does not)."""

    config: SolverConfig
    scene: Scene
    h: Hierarchy
    tris: SceneTriangles
    occluders: Occluders
    rng: np.random.Generator
    rho: np.ndarray
    E: np.ndarray
    timer: PhaseTimer
    sources: tuple = ()
    hits: list | None = None
    pass_importance: tuple | None = None
    links_evaluated: int = 0
    links: Links | None = None
    clusters: ClusterTransfer | None = None
    enclosed_elements: np.ndarray | None = None
    B_elements: np.ndarray | None = None
    I_elements: np.ndarray | None = None
    iterations: int = 0
    residual: float = 0.0
    importance_residual: float = 0.0
    passes: int = 0
    budget_reached: bool = False
    at_min_area: int = 0
    contacts: ContactSegments | None = None
    contact: np.ndarray | None = None


def materials(scene, grey_channels=True):
    """Reflectance and emission per surface: two (s, c) float64 arrays.

    c is 1 when every reflectance and emission is grey (and ``grey_channels``):
    the three channels would be three copies of one solve.
    """
    rho = np.array([s.rho for s in scene.surfaces], dtype=np.float64)
    E = np.array([s.E for s in scene.surfaces], dtype=np.float64)
    bad = ~(np.isfinite(rho).all(axis=1) & np.isfinite(E).all(axis=1))
    if bad.any():
        # a Surface built in code skips the loader's checks; NaN would spread to every leaf
        raise NonFiniteError(f"surface {scene.surfaces[int(np.argmax(bad))].name!r} has a "
                             "non-finite reflectance or emission")
    grey = np.all(rho == rho[:, :1]) and np.all(E == E[:, :1])
    return (rho[:, :1], E[:, :1]) if grey and grey_channels else (rho, E)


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


def _warm_start(h, previous, leaves):
    """Leaf start values from the last pass: new children take their parent's value.

    A pass splits only elements that existed before it, so one level suffices.
    """
    if previous is None:
        return None
    return np.concatenate([previous, previous[h.parent[len(previous):]]])[leaves]


def leaf_enclosure(state):
    """(n_l,) bool: ``visibility.enclosed`` of every leaf, cast once per element."""
    h, known = state.h, state.enclosed_elements
    known = np.full(len(h), -1, np.int8) if known is None else np.concatenate(
        [known, np.full(len(h) - len(known), -1, np.int8)])
    leaves = h.leaves
    new = leaves[known[leaves] < 0]
    known[new] = enclosed(h, state.tris, state.occluders, new, TOLERANCES.enclosure_rays,
                          state.rng)
    state.enclosed_elements = known
    return known[leaves] == 1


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
    T = Transport.build(h, state.links, state.rho, enclosed=leaf_enclosure(state),
                        previous=state.clusters, occluders=state.occluders, rng=state.rng,
                        E_surface=state.E)
    state.clusters = T.clusters
    E_leaf = state.E[state.h.surface[T.leaves]]
    with state.timer("solve"):
        B, iterations, residual = solve_fixed_point(
            T.bounce, E_leaf, _warm_start(state.h, state.B_elements, T.leaves),
            rtol or state.config.solve_rtol, state.config.max_iterations)
    state.iterations += iterations
    state.residual = residual
    state.B_elements = T.pull(B)
    return T, B


def direct_fields(state):
    """Direct importance S of each source on the current leaves: list of (n_l,) float64.

    Sensor rays are traced once (the first call) and their hits re-located
    in the refined leaves on later calls.
    """
    with state.timer("importance"):
        if state.hits is None:
            rng = np.random.default_rng(state.config.seed)
            state.hits = [None if isinstance(src, ObjectImportance) else
                          sensor_hits(src, state.scene, state.h, state.tris, state.occluders, rng)
                          for src in state.sources]
        return [object_importance(src, state.scene, state.h) if hits is None else
                combine_sources([frame.density(state.h) for frame in hits], state.scene.combine)
                for src, hits in zip(state.sources, state.hits)]


def solve_importance(state, T, S, warm=True, rtol=None):
    """Solve the adjoint I = S + bounce_adjoint(I) on the same links.

    Parameters
    ----------
    state : SolverState
    T : Transport
    S : (n_l,) float64
        Direct importance, 1/(sr m^2).
    warm : bool
        Start from the previous pass's combined importance.

    Returns
    -------
    (n_l, c) float64
    """
    S3 = np.repeat(S[:, None], state.rho.shape[1], axis=1)
    x0 = _warm_start(state.h, state.I_elements, T.leaves) if warm else None
    with state.timer("solve"):
        I, iterations, residual = solve_fixed_point(
            T.bounce_adjoint, S3, x0, rtol or state.config.solve_rtol,
            state.config.max_iterations)
    state.iterations += iterations
    state.importance_residual = residual
    return I


def initial_links(state):
    """Links of the starting configuration.

    Leaf pairs for uniform; with clusters, the top cluster's interaction
    split until well separated (``clusters.initial_pairs``); else root pairs.
    """
    h, config = state.h, state.config
    if config.method == "uniform":
        for _ in range(config.level):
            h.split(h.leaves)
    if h.is_cluster.any():
        receiver, source = initial_pairs(h, TOLERANCES.cluster_separation,
                                         config.cluster_small * state.occluders.diagonal)
    else:
        receiver, source = all_pairs(h.leaves)
    if len(receiver) > link_budget(config):
        raise BudgetError(f"{len(receiver)} initial link candidates exceed the link budget "
                          f"of {link_budget(config)} (raise --max-links or lower --level)")
    with state.timer("links"), _bar(config, len(receiver), "linking") as bar:
        state.links_evaluated += len(receiver)
        state.links = evaluate_batches(h, receiver, source, state.occluders, state.rng,
                                       config, bar)


def pass_error(state, T, B):
    """Link errors and the threshold they are held to, for the config's method.

    Returns
    -------
    error : (L,) float64
    threshold : float
    element_error : (n,) float64
        Each element's ``refinement.contact_error``, held to the same threshold.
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
        state.pass_importance = S, I
        importance, oracle = state.I_elements, config.oracle
        threshold = tol * float((T.leaf_area * S) @ B.mean(axis=1))
    error = link_error(h, state.links, T, state.B_elements, importance, oracle).mean(axis=1)
    return error, threshold, contact_error(h, state.links, T, state.B_elements, state.contact,
                                           importance).mean(axis=1)


def refine_loop(state, min_area, on_pass=None):
    """Refine links until none exceeds the tolerance: HR's BF oracle or Smits' importance.

    ``on_pass(solution)``, when given, sees the solution of every pass before
    it is refined (for animations of the refinement).
    """
    config = state.config
    with _bar(config, config.max_passes, "refining") as bar:
        for _ in range(config.max_passes):
            T, B = solve_radiosity(state, _pass_rtol(config))
            error, threshold, element_error = pass_error(state, T, B)
            if on_pass is not None:
                snapshot = Solution.from_state(state.scene, config, state, T, B, peak_memory_mb())
                if state.pass_importance is not None:
                    attach_importance(snapshot, state, T, *state.pass_importance)
                on_pass(snapshot)
            with state.timer("links"):
                state.links, report = refine(state.h, state.links, error, threshold,
                                             state.occluders, state.rng, config, min_area,
                                             link_budget(config), element_error)
                state.contact = extend_crossed(state.h, state.contact, state.contacts)
            state.passes += 1
            state.links_evaluated += report.evaluated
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


def _pass_rtol(config):
    """Residual of the solves inside refinement passes: the link errors they feed
    need a few digits, the final solve all of ``solve_rtol``."""
    return max(config.solve_rtol, TOLERANCES.pass_rtol)


def _bar(config, total, what):
    """A tqdm progress bar on stderr, or a silent one."""
    return tqdm(total=total, desc=what, file=sys.stderr, disable=not config.progress,
                leave=False)


def solve(scene, method="hr", tol=None, config=None, on_pass=None, **settings):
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
    on_pass : callable, optional
        Called with the Solution of every refinement pass (radiosity, and for
        the importance method its importance, direct importance and error).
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
        rho, E = materials(prepared, config.grey_channels)
        h, triangles = roots_from_scene(prepared)
        if use_clusters(config, len(h)):
            # emitters in a tree of their own (clusters.cluster_roots says why)
            h, triangles = cluster_roots(h, triangles, TOLERANCES.cluster_size,
                                         group=(E[h.surface] > 0).any(axis=1))
        occluders = Occluders(triangles.triangles, threads=config.threads)
        if config.shaft_test:
            occluders.clear_roots = unoccluded_roots(h, triangles.triangles)
    state = SolverState(config, prepared, h, triangles, occluders,
                        np.random.default_rng(config.seed), rho, E, timer,
                        sources=select_sources(prepared, config))
    if method == "importance" and not state.sources:
        raise SceneError(scene.path, "method 'importance' needs an [[importance]] source",
                         field="importance")
    min_area = (config.min_area if config.min_area is not None
                else config.min_area_fraction * float(h.area.sum()))
    initial_links(state)
    if method != "uniform":
        with state.timer("prepare"):
            state.contacts = contact_segments(h, triangles.triangles,
                                              TOLERANCES.contact * occluders.diagonal,
                                              triangles.twins(len(h.roots)))
            state.contact = crossed(h, np.arange(len(h)), state.contacts)
        refine_loop(state, min_area, on_pass)
    # Solution.transport keeps the operator solved with
    T, B = solve_radiosity(state)
    solution = Solution.from_state(prepared, config, state, T, B, peak_memory_mb())
    if state.sources:
        add_sensors(solution, state, T, B)  # its parts time themselves: no phase overlaps
    solution.stats.update(roots=int(len(state.h.roots)), clusters=int(state.h.is_cluster.sum()),
                          **array_bytes(state, T))
    solution.stats.update(time_s=timer.report(), peak_memory_mb=round(peak_memory_mb(), 1),
                          rays=occluders.rays, sensor_rays=occluders.sensor_rays,
                          rays_per_link=round(occluders.rays / max(state.links_evaluated, 1), 2))
    return solution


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


def add_sensors(solution, state, T, B):
    """Per source: <S, B>, <I, E>, the link error estimate and, for cameras, the image mean.

    Also the cell fields ``importance`` (combined), ``direct_importance`` and
    ``error`` (the link error each leaf receives, shared by area among the
    leaves under a link's receiver).
    """
    fields = direct_fields(state)
    E_leaf = state.E[state.h.surface[T.leaves]]
    sensors, importance = {}, []
    for src, S, hits in zip(state.sources, fields, state.hits):
        I = solve_importance(state, T, S, warm=False)
        importance.append(I)
        per_channel = link_error_channels(state, T, I)
        sensors[src.name] = {
            "type": type(src).__name__, "direct": rgb((T.leaf_area * S) @ B).tolist(),
            "adjoint": rgb((T.leaf_area[:, None] * I * E_leaf).sum(axis=0)).tolist(),
            "error_estimate": rgb(per_channel.sum(axis=0)).tolist()}
        if isinstance(src, Camera):
            # the pixel rays are the camera's importance rays, already traced
            width, height = src.resolution
            image = rgb(hits[0].radiance(state.h, T.leaves, B)).reshape(height, width, -1)
            sensors[src.name]["image_mean"] = image.mean(axis=(0, 1)).tolist()
            if state.config.final_gather:
                image = rgb(gathered_image(state, T, B, hits[0], (height, width)))
                sensors[src.name]["gathered"] = image.mean(axis=(0, 1)).tolist()
            solution.images[src.name] = image
        elif state.config.final_gather and not isinstance(src, CameraPath):
            sensors[src.name]["gathered"] = rgb(gathered_sensor(state, T, B, src, hits)).tolist()
    S_all = combine_sources(fields, state.scene.combine)
    I_all = np.maximum.reduce(importance) if state.scene.combine == "max" else sum(importance)
    attach_importance(solution, state, T, S_all, I_all)
    solution.stats["sensors"] = sensors
    for name, mean in zip(solution.stats["surfaces"],
                          solution.surface_mean(solution.fields["importance"])):
        solution.stats["surfaces"][name]["importance"] = mean.tolist()


def gathered_image(state, T, B, hits, shape):
    """(height, width, c) float64, W/(m^2 sr): a camera's radiance by final gather.

    ``gathered_at`` the pixels' hit points, the reflected light smoothed over
    each surface in the image (``on_pixels``).
    """
    h = state.h
    with state.timer("gather"):
        def smooth(H):
            return on_pixels(hits, H, shape, h.surface[hits.node], h.normal[hits.node])
        image = np.zeros((hits.n_rays, B.shape[1]))
        image[hits.ray] = gathered_at(state, T, B, hits.node, hits.points, smooth)
        return image.reshape(*shape, -1)


def gathered_sensor(state, T, B, source, hits):
    """(c,) float64, W/(m^2 sr): a volume's or an object's sensor by final gather.

    A volume's is the mean over its rays of the radiance ``gathered_at``
    their hit points (misses black); an object's the mean
    over ``config.object_points`` points stratified over its area
    (``final_gather.object_points``). Gathered at leaf level, an object's
    sensor takes each source's mean radiosity, where it sees the parts it
    sees: the museum's sculpture gathered 4-5% too little (17% too little of
    the floor's light, whose parts it sees are brighter than the floor's
    mean, and the pedestal's light through near cluster links or no link).
    A camera path has none: its frames' 172,800 points took 106 s on the
    gallery.
    """
    h = state.h
    with state.timer("gather"):
        if isinstance(source, ObjectImportance):
            names = [s.name for s in state.scene.surfaces]
            on = np.isin(h.surface, [names.index(n) for n in source.surfaces])
            roots = np.flatnonzero(on & (h.level == 0))
            leaf, x = object_points(h, roots, state.config.object_points,
                                    np.random.default_rng([state.config.seed, 1]))
            return gathered_at(state, T, B, leaf, x).mean(axis=0)
        hit = hits[0]
        leaf = locate(h, hit.node, hit.points)
        return gathered_at(state, T, B, leaf, hit.points).sum(axis=0) / hit.n_rays


def gathered_at(state, T, B, leaf, x, smooth=None):
    """(k, c) float64, W/(m^2 sr): the radiance of points on leaves by final gather.

    The emitted light comes over the links (``final_gather.gather_at``), the
    light the leaves reflect by rays into them (``final_gather.indirect_at``,
    then ``smooth``, when given), unless ``config.indirect_rays`` is 0.

    Parameters
    ----------
    state : SolverState
    T : Transport
    B : (n_l, c) float64, W/m^2
    leaf : (k,) int64
        The leaf under each point.
    x : (k, 3) float64, m
    smooth : callable, optional
        (k, c) -> (k, c): applied to the reflected irradiance.
    """
    config, h = state.config, state.h
    row = np.searchsorted(T.leaves, leaf)
    rng = np.random.default_rng(config.seed)
    E = state.E[h.surface[T.leaves]]
    H = gather_at(h, state.links, T, E if config.indirect_rays else B, leaf, x,
                  state.occluders, rng, config.gather_rays,
                  cluster_points=config.indirect_rays > 0)
    if config.indirect_rays:
        reflected = indirect_at(h, state.tris, state.occluders, B - E, T.leaves, x,
                                h.normal[leaf], rng, config.indirect_rays)
        H += reflected if smooth is None else smooth(reflected)
    return (E[row] + T.rho[row] * H) / np.pi


def on_pixels(hits, H, shape, surface, normal):
    """``H`` (k, c) at a camera's hit points, smoothed over each surface in its image."""
    def image(values, empty):
        out = np.full((hits.n_rays, *values.shape[1:]), empty, values.dtype)
        out[hits.ray] = values
        return out.reshape(*shape, *values.shape[1:])
    smooth = smooth_over_surfaces(image(H, 0.0), image(surface, -1), image(normal, 0.0),
                                  max(1, round(TOLERANCES.gather_blur * shape[1])))
    return smooth.reshape(-1, H.shape[1])[hits.ray]


def attach_importance(solution, state, T, S, I):
    """The cell fields ``importance``, ``direct_importance`` and ``error`` of a solution.

    ``error`` is the link error each leaf receives, shared by area among the
    leaves under a link's receiver; ``solution.link_error`` keeps it per link.

    Parameters
    ----------
    solution : Solution
    state : SolverState
    T : Transport
    S : (n_l,) float64, 1/(sr m^2)
    I : (n_l, c) float64, 1/(sr m^2)
    """
    error = link_error_channels(state, T, I).mean(axis=1)
    density = np.bincount(state.links.receiver, error, minlength=len(state.h)) / state.h.area
    solution.fields.update(importance=rgb(I), direct_importance=S,
                           error=T.P @ density * T.leaf_area)
    solution.link_error = error


def link_error_channels(state, T, I):
    """(L, c) float64: e_ij = A_i I_i rho_i dF_ij B_j per channel, with the config's oracle."""
    return link_error(state.h, state.links, T, state.B_elements, T.pull(I),
                      oracle=state.config.oracle)
