"""Views: the final-gather image of a solved scene at any camera, not only at its camera sources.

A camera importance source's image is gathered at the end of the solve from
the rays its importance was traced with (``sensors.add_sensors``). A view is
a camera the importance need not come from: the theatre seen from its
balcony, whose importance is the audience's volume, or each frame of a
camera path, whose importance is all its frames combined. Its cell rays are
traced after the solve, jittered as a camera source's are, and gathered by
the same antialiased final gather (docs/design.md section 9); the image is
kept with the camera sources' (``Solution.images``, ``image_NAME.npy``).

The views draw from fresh copies of the pixels' and the final gather's
streams (``sampling.streams``) at every call: the same cameras of the same
solution give the same images, whatever else was gathered, and a scene's
only camera source, gathered again as a view, gets its own image bit for bit.
"""
from __future__ import annotations

from .errors import ConfigError
from .importance_sources import camera_hits
from .sampling import streams
from .scene import source_record
from .sensors import gathered_camera, leaf_image
from .sources import ImportanceSource


def view_cameras(views, sources=()):
    """The cameras of some views: a Camera itself, a CameraPath each of its frames
    (``ImportanceSource.cameras``).

    Parameters
    ----------
    views : sequence of Camera or CameraPath
    sources : sequence of str
        The names of the scene's importance sources, which no view may take.

    Returns
    -------
    list of Camera
        In order, a path's frames named ``f"{path.name}[{i}]"`` (``cameras.path_cameras``).

    Raises
    ------
    ConfigError
        A view that is neither, two cameras of one name, or one of a source's name.
    """
    cameras = []
    for view in views:
        # any source type that offers cameras is a view (``ImportanceSource.cameras``)
        offered = view.cameras() if isinstance(view, ImportanceSource) else {}
        if not offered:
            raise ConfigError("views", f"must hold Camera or CameraPath, not "
                                       f"{type(view).__name__}")
        cameras += offered.values()
    names = [camera.name for camera in cameras]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ConfigError("views", f"name the camera {twice[0]!r} twice")
    taken = [name for name in names if name in set(sources)]
    if taken:
        raise ConfigError("views", f"name {taken[0]!r}, an importance source of the scene")
    return cameras


def gather_views(solution, views, subpixels=None):
    """Gather the final image of a solution at each camera of ``views``.

    The images go into ``solution.images`` under each camera's name (what
    ``Solution.save`` writes as ``image_NAME.npy``), the cameras into
    ``solution.views`` and the records of all views gathered into
    ``solution.stats["views"]`` (what ``hradviz.load_result`` reads back). A
    camera gathered before is gathered again.

    Parameters
    ----------
    solution : Solution
        From ``solve``, or the snapshot an ``on_pass`` hook is handed, while
        the hook runs (refinement replaces its links afterwards).
    views : sequence of Camera or CameraPath
        ``view_cameras`` of them are gathered, one at a time (memory stays at
        one image of rays).
    subpixels : int, optional
        Cells per pixel side of the views' rays; None: ``config.subpixels``,
        the camera sources' too.

    Returns
    -------
    dict of str to (height, width, 3) float64, W/(m^2 sr)
        Each camera's radiance image: the final gather averaged over each
        pixel's ``subpixels``^2 cells (the leaves' values instead
        when ``config.final_gather`` is off).

    Raises
    ------
    ConfigError
        A view that is not a camera or camera path, two of one name, or a
        name of one of the solution's importance sources.
    ValueError
        A snapshot whose pass refinement has gone past.

    Examples
    --------
    >>> from solver import load_scene, solve
    >>> from solver.views import gather_views
    >>> scene = load_scene("data/gallery.toml")              # doctest: +SKIP
    >>> solution = solve(scene, method="importance")         # doctest: +SKIP
    >>> frames = gather_views(solution, scene.importance)    # doctest: +SKIP
    >>> frames["walk[0]"].shape                              # doctest: +SKIP
    (90, 160, 3)
    """
    state, T = solution.state, solution.transport
    if state is None or solution.links is not state.links:
        raise ValueError("the solution's links were refined after it was made: gather the "
                         "views of an on_pass snapshot inside the hook")
    cameras = view_cameras(views, [source.name for source in solution.scene.importance])
    B = solution.B[:, :state.rho.shape[1]]  # the channels solved (rgb repeats a grey one)
    _, _, gather, pixels = streams(solution.config.seed)
    s = solution.config.subpixels if subpixels is None else subpixels
    images = {}
    for camera in cameras:
        hits = camera_hits(camera, state.h, state.tris, state.occluders, s, pixels)
        images[camera.name] = (gathered_camera(state, T, B, camera, hits, gather, s)
                               if solution.config.final_gather else
                               leaf_image(state, T, B, camera, hits, s))
    solution.images.update(images)
    solution.views = [v for v in solution.views if v.name not in images] + cameras
    solution.stats["views"] = [source_record(camera) for camera in solution.views]
    return images
