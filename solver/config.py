"""User settings (a frozen dataclass) and every numerical tolerance, in one place."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .errors import ConfigError


@dataclass(frozen=True)
class Tolerances:
    """Geometric and numerical thresholds that are not user choices.

    Attributes
    ----------
    planarity : float
        Largest distance of a polygon vertex from its best-fit plane, as a
        fraction of the polygon's diameter.
    split_planarity : float
        An inline polygon bent by more than ``planarity`` but at most this
        (the same fraction) is split into triangles with a warning, as
        published scenes need (the Cornell box's red wall is 0.1% of its
        diameter off its plane); beyond it the polygon is an error.
    min_face_area : float
        Smallest face area kept, as a fraction of the scene's bounding-box
        diagonal squared.
    merge_distance : float
        Vertices closer than this fraction of the diagonal are merged.
    ray_offset : float
        Ray origins and ends are moved off the surface by this fraction of the
        scene diagonal: large enough that a float32 coordinate of the largest
        magnitude in the scene still lands off the surface, small enough that
        contact shadows survive.
    solve_rtol : float
        Relative residual to which the linear systems are solved by default.
    pass_rtol : float
        The same inside refinement passes, whose solutions only rank the
        links' errors (the solve after the last pass uses ``solve_rtol``).
    enclosure_rays : int
        Cosine rays per leaf that estimate the share of its hemisphere surfaces
        fill (``visibility.covered``), its row's target in ``Transport.normalise``.
    closed_share : float
        Least share of a leaf's rays that meet a surface for ``Transport.normalise``
        to scale its row to that share: a hemisphere all but closed (a crack,
        a black back in view), where the links' errors are those of a closed
        one. Below it the row's links stand (capped at 1): 64 rays' share of
        a hemisphere half open has a standard error of 0.06, and a leaf in an
        open scene sees few surfaces, whose links are accurate.
    shaft_test_size : int
        Largest roots x triangles for which ``visibility.unoccluded_roots`` looks
        for pairs of roots no occluder can come between (its memory is ~12
        bytes per entry).
    sample_shrink : float
        Ray ends are drawn on their element shrunk about its centroid by this
        fraction, so that none lies on an edge shared with a neighbour.
    min_solid_angle : float, sr
        A ray start that sees less of a source than this (a start in or next
        to the source's plane, where the kernel vanishes) draws its ray end
        uniformly in area instead of by solid angle (``spherical``).
    near_field : float
        Links over whose ends the distance varies by more than this factor
        draw their ray ends by solid angle (``sampling.near_field``): the area
        density is then off the kernel's by up to its square.
    max_coordinate : float, m
        Largest coordinate magnitude a scene may have: embree and pymeshlab's
        polygons work in float32 (largest 3.4e38), whose ray-triangle tests
        multiply three coordinates (1e12 cubed is 1e36).
    max_emission : float, W/m^2
        Largest emission a surface may have: radiosity times areas (up to
        4e24 m^2 within ``max_coordinate``) and their squares in the solver's
        norms stay finite in float64.
    parallel : float
        Smallest sine of the angle between a camera's up vector and its view
        direction.
    cluster_size : int
        Most roots in a cluster at the bottom of the cluster tree.
    contact : float
        A vertex closer to a face's plane than this fraction of the scene
        diagonal lies on it: an object resting on a floor touches it along
        a contact line (``solver.contacts``).
    weight_share : float
        Roots holding less than this share of a cluster link's weight cast
        no visibility rays for it (``visibility.visible_weights``).
    seen_rays : int
        Rays from each seen leaf's mean seen point to every source its link
        saw only partly (``refinement.seen_error``).
    seen_points : int
        The sensor's points, drawn among its rays' hit points (at least one a
        seen leaf), at which ``refinement.seen_response`` gathers the links.
    seen_hits : int
        A leaf ``refinement.seen_error`` picks is split below the minimum area
        while it takes at least this many of the sensors' rays (about 4 a child).
    variation_rays : int
        Rays from a partly hidden link's receiver to each child of its split
        source, which say which children it sees (``refinement.source_variation``).
    gather_share : float
        In the final gather, a partly hidden link whose unoccluded share of
        a point's irradiance is below this keeps the link's visible fraction
        instead of casting rays from the point (``final_gather``).
    gather_blur : float
        Pixels either side over which the indirect gather is smoothed
        (``final_gather.smooth_over_surfaces``), as a share of the image
        width: 3 at 160 pixels (graz at 16 rays: the pixel noise 35% of the
        mean unsmoothed, 7% at 3 pixels), 13 at 640, where 3 left the walls
        mottled.
    gather_reach : float
        With ``SolverConfig.corner_gather``, the final gather's reflected
        light at a pixel is averaged with its
        neighbours' (``gather_blur``) no farther from its point than this
        many times the harmonic mean distance of its rays
        (``final_gather.smooth_over_surfaces``): near a corner that light
        varies on the scale of the distance to the corner.
    near_hit : float
        With ``SolverConfig.corner_gather``, an indirect ray of the final
        gather that hits a leaf nearer than this many times the leaf's side
        (the square root of its area) takes the radiosity of its hit point,
        not the leaf's mean (``final_gather.indirect_at``,
        ``sensors._near_hits``): near a corner a point sees a small part of
        the leaf across it, whose light is not its mean.
    edge_cells : int
        Most cells per side of a pixel an edge crosses (``final_gather.edge_cells``),
        whose stratified rays measure each surface's share of it in the gathered
        image (``sensors.edge_values``).
    edge_error : float
        The error a crossing edge's share may leave in its pixel, in means of the
        image (``final_gather.edge_cells``): 4 x 4 cells for an edge of contrast 1.
    factor_level : int
        Levels below each visibility cell of a link between faces at which
        the closed-form point factor is integrated (``links._cell_factors``).
    cluster_separation : float
        A link with a cluster at one end is made when the ends are farther
        apart than this many times the clusters' radii (``clusters.initial_pairs``):
        the 1/r^2 of its Monte Carlo point pairs then varies by at most
        ((s + 1) / (s - 1))^2, 25 at 1.5.
    gmres_restart : int
        Krylov subspace kept between GMRES restarts (``transport.solve_fixed_point``):
        enough for reflectance 0.99 furnaces to converge without restarting
        stalls, small enough to be cheap.
    max_scale : float
        Most a leaf's row or column may be scaled up by ``Transport.normalise``:
        a leaf whose links cover less than a quarter of a hemisphere known to be
        closed is missing links, not sampling them badly, and is left that dark.
    normalise_sweeps : int
        Alternating row and column sweeps of ``Transport.normalise`` after the
        first row scaling: enough to bring the power the leaves send within 1%
        of what they cover on the closed Cornell box; ``max_scale`` keeps them
        from running away where a column is nearly empty (graz: 30 free
        Sinkhorn sweeps took some scalings past 1e13).
    weight_level : int
        ``visibility.visible_weights`` casts a ray per cluster link from each of
        a root's 4**weight_level quadrature cells: one ray from its centroid made
        a partly hidden root all or nothing, and the renormalised weights then
        took light from bright faces (classroom: cluster links handed the walls
        10% too little of the first bounce; the sensor 4.6% low, 3.1% with four
        rays).
    """

    planarity: float = 1e-4
    split_planarity: float = 0.01
    min_face_area: float = 1e-12
    merge_distance: float = 1e-7
    ray_offset: float = 1e-5
    solve_rtol: float = 1e-6
    pass_rtol: float = 1e-4
    enclosure_rays: int = 64
    closed_share: float = 0.9
    sample_shrink: float = 1e-4
    shaft_test_size: int = 20_000_000
    min_solid_angle: float = 1e-10
    near_field: float = 4.0
    max_coordinate: float = 1e12
    max_emission: float = 1e100
    parallel: float = 1e-9
    cluster_size: int = 8
    cluster_separation: float = 1.5
    factor_level: int = 1
    edge_cells: int = 16
    edge_error: float = 0.05
    seen_rays: int = 16
    variation_rays: int = 4
    seen_points: int = 4096
    seen_hits: int = 16
    gather_share: float = 1e-3
    gather_blur: float = 0.02
    gather_reach: float = 0.5
    near_hit: float = 1.0
    weight_share: float = 1e-3
    contact: float = 1e-6
    gmres_restart: int = 40
    max_scale: float = 4.0
    normalise_sweeps: int = 3
    weight_level: int = 1


TOLERANCES = Tolerances()


@dataclass(frozen=True)
class SolverConfig:
    """What a user chooses about a solve.

    Attributes
    ----------
    method : str
        "uniform" (every root split to ``level``, all leaf pairs linked),
        "hr" (Hanrahan et al. 1991, BF refinement) or "importance"
        (Smits et al. 1992).
    tol : float or None
        Link refinement threshold, dimensionless; None takes the method's
        default (``DEFAULT_TOL``). For "hr" a link is refined while
        ``A_i rho_i F_ij B_j > tol * (emitted power)``.
    level : int
        Subdivision level of every root for "uniform".
    rays_per_link : int
        Visibility rays per link, spread over the receiver's quadrature cells.
    partial_rays : int
        A link whose first rays are partly blocked gets this many times as many.
    shaft_test : bool
        Cast no rays for links between roots no occluder can come between.
    quadrature_level : int
        Receiver points per link are ``4**quadrature_level`` cell centroids.
    min_area : float or None, m^2
        Elements smaller than this are not split; None means
        ``min_area_fraction`` of the scene's total area.
    min_area_fraction : float
    max_links : int or None
        Refinement stops, with a message, before the links exceed this; None
        derives it from ``memory_budget_mb``.
    memory_budget_mb : float or None, MiB
        Budget for the link and element arrays and the temporaries
        (``solver.budget``); None takes ``budget.DEFAULT_SHARE`` of the memory
        the machine has available when the solve starts.
    seed : int
        Seed of every random draw (visibility jitter, a volume's viewers, the final
        gather; ``numpy.random.SeedSequence(seed).spawn`` gives each its own stream):
        the same seed gives the same numbers.
    max_iterations : int
        Cap on the transport iterations (gather + push-pull) per solve.
    solve_rtol : float
        Relative residual of the linear solves.
    max_passes : int
        Cap on refinement passes.
    link_chunk : int
        Links evaluated per batch (bounds the temporaries).
    threads : int
        Threads for the embree batches.
    progress : bool
        A progress bar on stderr.
    importance : tuple of str or None
        Names of the scene's importance sources to use; None for all.
    grey_channels : bool
        Solve one channel instead of three when every material is grey.
    clusters : bool or None
        Start from a cluster tree above the roots (``solver.clusters``)
        instead of linking every pair of roots; None clusters scenes of more
        than ``cluster_roots`` roots (hr and importance; uniform never).
    cluster_roots : int
        Root count above which ``clusters`` None means clusters.
    cluster_small : float
        Clusters whose radius is at most this fraction of the scene diagonal
        are linked to each other (and to themselves) before refinement,
        whether or not they are well separated: refinement splits them where
        the error asks for it.
    cluster_points : int
        Point pairs that estimate the unoccluded form factor of a link with a
        cluster at one end (``rays_per_link`` of them also cast a ray).
    final_gather : bool
        Cameras' images and ``gathered`` sensors by a final gather at their
        hit points (``solver.final_gather``) instead of the leaves' values.
    gather_rays : int
        Rays from each hit point to each source its link saw partly hidden;
        0 takes each such link's own visible fraction.
    indirect_rays : int
        Cosine rays from each gathered point into the leaves' reflected
        radiosity (``final_gather.indirect_at``); 0 gathers that over the
        links too.
    corner_gather : bool
        Gather corners at their own scale: an indirect ray of the final gather
        that lands nearer than ``Tolerances.near_hit`` times its hit leaf's
        side takes the radiosity of its hit point, its direct light gathered
        there and the light it reflects by ``near_rays`` rays of its own, not
        the leaf's mean, and the reflected light is smoothed over no more than
        ``Tolerances.gather_reach`` times its rays' harmonic mean distance
        (``sensors.gathered_at``, ``final_gather.indirect_at``,
        ``smooth_over_surfaces``). Off by default: it takes the MGF cube's block
        spread 2.65, 2.58, 2.83x -> 1.67, 1.62, 1.68x the tracers' (seeds 0-2)
        and the Cornell camera's per-pixel RMSE 1.75 -> 1.58 times the
        1024-path image's noise floor, but the other data/ sensors move down,
        where the leaf means' excess at the near hits had hidden a deficit:
        against references traced to 0.05%, the sculpture at a tenth of the
        default tolerance 0.05% -> 0.71% off (docs/design.md section 13 item 8).
    near_rays : int
        With ``corner_gather``, cosine rays from each near hit's point into
        the leaves' reflected radiosity, for the light the hit point reflects
        (a second level of the gather, ``sensors._near_hits``); 0 takes the
        hit leaf's mean for it. The cube's block spread at 4: 2.03, 2.04,
        2.14x -> 1.67, 1.62, 1.68x (seeds 0-2); 8 and 16 were no better
        with one level of near hits.
    subpixels : int
        A camera's pixels (a path's frames' too) are each seen through a
        jittered subpixels x subpixels grid of rays, for its importance S and
        its images, so that a small light or a thin edge gets the share of a
        pixel it covers (one ray per pixel centre gave the Cornell light 88
        pixels where it covers 95.7); in the gathered image, with more than one,
        the pixels an edge may cross take up to ``Tolerances.edge_cells``^2 rays
        (``final_gather.edge_cells``).
    object_points : int
        Points over an object importance source at which its ``gathered``
        sensor is gathered (``sensors.gathered_sensor``).
    path_points : int
        Cells of each frame of a camera path at which its ``gathered`` sensor
        is gathered, one drawn in each block of the frame's cell grid
        (``path_gather.gathered_path``); at least 2.
    hover : float
        A face nearer than this fraction of its longest edge in front of
        another hides the part of it behind: the scene is prepared with that
        part cut out along the face's outline (``prepare.imprint_hovering``),
        so that no leaf spreads its radiosity over it and sends that share
        into the hovering face's back; the footprints of closed objects resting
        on a face are cut into it alike (``footprints.footprints``; the museum's
        visitor 0.80% -> 0.41% low, docs/design.md section 13 item 12). 0: not
        cut. 0.06 took the gallery's walk from 6.9% to 1.2% low (docs/design.md
        section 13 item 5); 0.1 would also
        cut the museum's ceiling above its lights (10 cm below it, 1.2 m wide, so
        light reaches far under them), which made its visitor 0.1-0.4% worse.
    seen_share : float or None
        With ``importance``: refine the leaves a sensor's rays see
        (``refinement.seen_error``) and the links into them
        (``refinement.seen_link_error``, at their source), largest first,
        until the rest add up, with their signs, to no more than this share
        of the sensor ``<S, B>`` (0.01: a floor seen in its lit half,
        ``<S, B>`` 18% -> 0.2% low at tol 1). None: off, the default: on
        office2 it brings ``<S, B>`` within 3.3% of the path tracer (3.4-4.1%
        off without) for 65-75% more links, the gathered sensor within its
        seeds' spread; on graz it had not ended at 813k links (docs/design.md
        section 13).
    seen_response : bool
        Report each camera's and volume's seen response
        (``sensors[name]["seen"]``, ``refinement.seen_response``), a diagnostic
        beside ``<S, B>``. Off by default: it cost 1.14 s of the MGF cube's
        5.25 s solve (0.6-2.1 s on the others) and changes nothing else, as
        it draws from the final gather's stream after every gather.
    oracle : str
        The form-factor error dF of a link in the importance error
        ``A_i I_i rho_i dF_ij B_j``: "spread" (of the visible point factors
        over the receiver's cells; Lischinski et al. 1994) or "bound" (F
        itself, or the unoccluded F where visibility is partial).
    """

    method: str = "hr"
    tol: float | None = None
    level: int = 2
    rays_per_link: int = 32
    partial_rays: int = 2
    shaft_test: bool = True
    quadrature_level: int = 1
    min_area: float | None = None
    min_area_fraction: float = 1e-5
    max_links: int | None = None
    memory_budget_mb: float | None = None
    seed: int = 0
    max_iterations: int = 2000
    solve_rtol: float = TOLERANCES.solve_rtol
    max_passes: int = 40
    link_chunk: int = 32768
    threads: int = 2
    progress: bool = False
    importance: tuple[str, ...] | None = None
    oracle: str = "spread"
    grey_channels: bool = True
    clusters: bool | None = None
    cluster_roots: int = 256
    cluster_small: float = 0.03
    cluster_points: int = 32
    final_gather: bool = True
    gather_rays: int = 4
    indirect_rays: int = 16
    corner_gather: bool = False
    near_rays: int = 4
    subpixels: int = 2
    object_points: int = 4096
    path_points: int = 2048
    hover: float = 0.06
    seen_share: float | None = None
    seen_response: bool = False


# Defaults chosen on the Cornell box: hr keeps every surface mean within 2% of
# a converged reference, importance the camera's mean radiance (measured in
# benchmarks/bench_solver.py and benchmarks/bench_importance.py).
DEFAULT_TOL = {"hr": 1e-4, "importance": 1e-3, "uniform": None}

# Bytes held per link: the Links arrays (2 int64 + 4 float64) and the sparse
# transport matrix entry (float64 + int32 index), with a margin for the
# per-pass copies made while links are replaced.
BYTES_PER_LINK = 160


METHODS = ("uniform", "hr", "importance")
ORACLES = ("spread", "bound")


def _whole(least, most=None):
    """A test of an integer (not a bool) in [least, most]."""
    def test(v):
        return (isinstance(v, int) and not isinstance(v, bool) and v >= least
                and (most is None or v <= most))
    return test, f"must be an integer >= {least}" + ("" if most is None else f" and <= {most}")


def _real(least, strict, optional=False):
    """A test of a finite real number above ``least`` (or at least it), or None if ``optional``."""
    def test(v):
        if v is None:
            return optional
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return False
        return v > least if strict else v >= least
    return test, f"must be a finite number {'>' if strict else '>='} {least:g}" + (
        " or None" if optional else "")


def _one_of(options, optional=False):
    return (lambda v: (optional and v is None) or v in options,
            f"must be one of {', '.join(map(repr, options))}")


# Largest quadrature level: 4**8 receiver points per link already costs more than
# any link is worth, and the arrays of a batch grow with it.
_MAX_QUADRATURE = 8

_CHECKS = {
    "method": _one_of(METHODS), "tol": _real(0, True, optional=True), "level": _whole(0),
    "rays_per_link": _whole(1), "partial_rays": _whole(1), "shaft_test": _one_of((True, False)),
    "quadrature_level": _whole(0, _MAX_QUADRATURE), "min_area": _real(0, False, optional=True),
    "min_area_fraction": _real(0, False), "memory_budget_mb": _real(0, True, optional=True),
    "seed": _whole(0), "max_iterations": _whole(1), "solve_rtol": _real(0, True),
    "max_passes": _whole(0), "link_chunk": _whole(1), "threads": _whole(1),
    "progress": _one_of((True, False)), "oracle": _one_of(ORACLES),
    "grey_channels": _one_of((True, False)), "clusters": _one_of((True, False), optional=True),
    "cluster_roots": _whole(0), "cluster_small": _real(0, False), "cluster_points": _whole(1),
    "final_gather": _one_of((True, False)), "gather_rays": _whole(0), "indirect_rays": _whole(0),
    "corner_gather": _one_of((True, False)), "near_rays": _whole(0), "path_points": _whole(2),
    "hover": _real(0, False), "seen_share": _real(0, False, optional=True),
    "seen_response": _one_of((True, False)),
}


def check_config(config):
    """Raise ConfigError naming the first setting of ``config`` out of its range.

    Examples
    --------
    >>> check_config(SolverConfig(tol=float("nan")))
    Traceback (most recent call last):
    ...
    solver.errors.ConfigError: setting 'tol' must be a finite number > 0 or None, not nan
    """
    for f in fields(config):
        value = getattr(config, f.name)
        test, message = _CHECKS.get(f.name, (None, ""))
        if test is not None and not test(value):
            raise ConfigError(f.name, f"{message}, not {value!r}")
    if config.max_links is not None and not _whole(1)[0](config.max_links):
        raise ConfigError("max_links", f"must be an integer >= 1 or None, not "
                                       f"{config.max_links!r}")
    names = config.importance
    if names is not None and not (isinstance(names, tuple)
                                  and all(isinstance(n, str) for n in names)):
        raise ConfigError("importance", f"must be a tuple of names or None, not {names!r}")
