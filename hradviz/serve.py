"""A browser explorer of one solution, or of two side by side: ``build_app`` makes it.

The pictures are rendered on the server (off screen, through the VTK wheel's EGL
path) and streamed to the page as images by trame's remote views, so the browser
needs no WebGL. The page picks the field, the camera and what is drawn over the
leaves (their edges, the importance sources, the links of a clicked leaf) for
every solution at once, and shows each solution's stats.json summary. Two
solutions share one VTK camera: moving one view moves the other.
"""
from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np

from .plotting import (EDGE_COLOR, FIELDS, field_values, find_camera, front_edges, log_clim,
                       new_plotter, plot)
from .results import ResultError, as_result

__all__ = ["Explorer", "build_app", "describe_leaf", "element_links", "leaf_links",
           "pick_leaf"]

#: The name of the outside view in the camera list (as ``plot(camera="isometric")``).
OUTSIDE = "isometric"
#: Distance from a leaf's plane, and past its edges, within which a link end lies on it,
#: as a fraction of the leaf's largest edge: centroids are computed in float64 from the
#: same vertices, so only rounding separates an end from its leaf.
ON_LEAF = 1e-6
#: Colour map of the links drawn on the log scale of their error at the sensor.
LINKS_CMAP = "inferno"
#: Title of the links' scalar bar.
LINKS_TITLE = "link error, W/(m² sr)"
_NAMES = itertools.count()


def element_links(result, cell):
    """The links of links.vtp with an end on one leaf.

    A link joins the centroids of its receiver and its source, which may be
    leaves or their ancestors; those ending on ``cell`` are the leaf's own
    links and those of the ancestors whose centroid lies on it.

    Parameters
    ----------
    result : Result
        With ``links`` (links.vtp).
    cell : int
        Index of the leaf (a convex triangle or quad) in ``result.mesh``.

    Returns
    -------
    (k,) int64
        Indices of the lines of ``result.links``, in their order.

    Examples
    --------
    >>> from hradviz import load_result
    >>> result = load_result("out/cornell")                        # doctest: +SKIP
    >>> result.links.extract_cells(element_links(result, 0))       # doctest: +SKIP
    """
    corners = np.asarray(result.mesh.get_cell(int(cell)).points, np.float64)    # (c, 3) m
    ends = np.asarray(result.links.points, np.float64)                           # (2 m, 3) m
    edges = np.roll(corners, -1, axis=0) - corners                                # (c, 3) m
    normal = np.cross(edges[0], edges[1])
    normal /= np.linalg.norm(normal)
    reach = ON_LEAF * np.linalg.norm(edges, axis=1).max()
    inward = np.cross(normal, edges)                                              # (c, 3)
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    # inside every edge's half plane (a convex polygon), and on its plane
    inside = ((ends[:, None, :] - corners[None]) * inward[None]).sum(axis=2) >= -reach
    on = inside.all(axis=1) & (np.abs((ends - corners[0]) @ normal) <= reach)
    return np.flatnonzero(on.reshape(-1, 2).any(axis=1))


def leaf_links(result, cell):
    """The links of links.vtp ending on a leaf, as lines with their ``error``; None if none.

    Parameters
    ----------
    result : Result
        With ``links``.
    cell : int
        Index of the leaf in ``result.mesh``.

    Returns
    -------
    pyvista.UnstructuredGrid or None
        ``element_links``' lines; cell array ``error`` (k,) float64, W/(m² sr),
        NaN where a link has none (drawn in the NaN colour on a log scale).
    """
    keep = element_links(result, cell)
    if len(keep) == 0:
        return None
    shown = result.links.extract_cells(keep)
    error = np.asarray(shown.cell_data["error"], np.float64)
    shown.cell_data["error"] = np.where(error > 0, error, np.nan)
    return shown


def pick_leaf(renderer, actor, mesh, x, y):
    """The leaf under pixel (x, y) of a renderer (VTK display coordinates, y up), or -1.

    The picture itself is picked (a hardware selection, so a leaf culled from
    this side, such as the near wall of the outside view, is not hit); unless
    what is drawn there is ``actor`` (the field's leaves), nothing is. Then the
    leaf of ``mesh`` nearest the picked point: the picture may be drawn on
    another mesh (a smooth field's conforming triangulation), whose cell ids are
    not the leaves'.

    Parameters
    ----------
    renderer : pyvista.Renderer
    actor : pyvista.Actor
    mesh : pyvista.PolyData
        The leaves.
    x, y : float
        Pixel, from the window's lower left corner.

    Returns
    -------
    int
    """
    from vtkmodules.vtkRenderingCore import vtkHardwarePicker

    picker = vtkHardwarePicker()
    picker.Pick(float(x), float(y), 0.0, renderer)
    if picker.GetActor() is not actor:  # an overlay, or nothing
        return -1
    return int(mesh.find_closest_cell(picker.GetPickPosition()))


def describe_leaf(result, cell, values=False):
    """A line on one leaf: its index, its surface, how many links end on it.

    Parameters
    ----------
    result : Result
    cell : int
        Index of the leaf in ``result.mesh``.
    values : bool
        Also every field the result has at the leaf (their titles give the units).

    Returns
    -------
    str
    """
    surface = result.surface_names[int(result.mesh.cell_data["surface"][cell])]
    text = f"leaf {cell} ({surface})"
    if result.links is not None:
        text += f", {len(element_links(result, cell))} links ending on it"
    if not values:
        return text
    shown = [name for name, spec in FIELDS.items()
             if spec.array in result.mesh.cell_data and spec.kind != "share"]
    return text + "".join(f"\n{FIELDS[name].title}: "
                          + " ".join(f"{v:.3g}" for v in np.atleast_1d(
                              field_values(result, name)[cell]))
                          for name in shown)


def _camera_choices(result):
    """The camera names of the page's list, as ``find_camera`` reads them: the outside view,
    every camera a source offers (``ImportanceSource.cameras``): a camera, a path's frames;
    then each other view the solve gathered an image at."""
    choices = [OUTSIDE] + [name for source in result.sources for name in source.cameras()]
    return choices + [view.name for view in result.views if view.name not in choices]


def _fields(results):
    """The fields of FIELDS that every result has, in FIELDS' order."""
    return [name for name, spec in FIELDS.items()
            if all(spec.array in r.mesh.cell_data for r in results)]


@dataclass
class Pane:
    """One solution drawn in its own off-screen plotter.

    Attributes
    ----------
    result : Result
    plotter : pyvista.Plotter
    view : trame_pyvista.PyVistaRemoteView or None
        Its picture on the page, once the page is built.
    field_actor : pyvista.Actor or None
        The leaves, coloured by the field (their cell ids are the mesh's).
    extra_actors : list of pyvista.Actor
        What is drawn over them from the current viewpoint: edges, the picked leaf's links.
    """

    result: object
    plotter: object
    view: object = None
    field_actor: object = None
    extra_actors: list = field(default_factory=list)

    @property
    def title(self):
        """str: the folder's name and the method, above the picture."""
        where = self.result.folder.name if self.result.folder is not None else "solution"
        return f"{where} ({self.result.stats.get('method', '?')})"


class Explorer:
    """The trame app on one or two solutions.

    Attributes
    ----------
    server : trame_server.Server
        ``server.start(...)`` serves the page; ``state`` holds what it shows:
        ``field``, ``camera``, ``edges``, ``sources``, ``links`` (bool),
        ``picked`` (the clicked leaf's index in each pane, -1 for none) and ``message``.
    panes : list of Pane
    fields, cameras : list of str
        The page's choices.
    layout : trame layout
        The page; in a Jupyter notebook ``await explorer.layout.ready`` and then
        ``explorer.layout`` shows it in the cell.
    """

    def __init__(self, results, size=(640, 560), name=None):
        from trame_pyvista.widgets import get_server

        self.panes = [Pane(r, new_plotter(size, off_screen=True)) for r in results]
        first = self.panes[0].plotter.renderer
        for pane in self.panes[1:]:
            # one camera for both: the two solutions are seen from the same place
            pane.plotter.renderer.camera = first.camera
        self.fields = _fields(results)
        self.cameras = _camera_choices(results[0])
        self.server = get_server(name or f"hradviz-serve-{next(_NAMES)}", client_type="vue3")
        # the command line was parsed by hradviz: trame would read --port and DIR again
        self.server.cli.parse_known_args = functools.partial(
            type(self.server.cli).parse_known_args, self.server.cli, [])
        state = self.server.state
        state.update(dict(field="radiosity", camera=self.cameras[min(1, len(self.cameras) - 1)],
                          edges=False, sources=True, links=False, picked=[-1] * len(self.panes),
                          message=""))
        self.draw(moved_camera=True)
        self.layout = self._build_page()
        state.change("field", "edges", "sources", "links")(lambda **_: self.redraw())
        state.change("camera")(lambda **_: self.redraw(moved_camera=True))

    # ------------------------------------------------------------------ drawing

    def draw(self, moved_camera=False):
        """Redraw every pane from ``state``; keep the camera unless ``moved_camera``."""
        state = self.server.state
        camera = self.panes[0].plotter.camera
        kept = camera.position, camera.focal_point, camera.up, camera.view_angle
        for pane in self.panes:
            view = find_camera(pane.result, state.camera)
            pane.plotter.clear()
            pane.plotter.scalar_bars.clear()
            before = set(pane.plotter.actors)
            plot(pane.result, state.field, camera=view if view is not None else OUTSIDE,
                 overlays=state.sources, plotter=pane.plotter)
            pane.field_actor = next(a for n, a in pane.plotter.actors.items()
                                    if n not in before)
        if not moved_camera:
            camera.position, camera.focal_point, camera.up, camera.view_angle = kept
            for pane in self.panes:
                pane.plotter.renderer.reset_camera_clipping_range()
        self._last_pose, self._dragged = self._pose(), False
        self.draw_extras()

    def draw_extras(self):
        """The edges seen from the camera as it is now, and the picked leaf's links."""
        state = self.server.state
        for pane, cell in zip(self.panes, state.picked, strict=True):
            for actor in pane.extra_actors:
                pane.plotter.remove_actor(actor, render=False)
            pane.extra_actors = []
            if state.edges:
                pane.extra_actors.append(pane.plotter.add_mesh(
                    front_edges(pane.result.mesh, pane.plotter.camera.position),
                    color=EDGE_COLOR, line_width=1, lighting=False, reset_camera=False,
                    pickable=False))
            if state.links and cell >= 0 and pane.result.links is not None:
                pane.extra_actors += self._draw_links(pane, cell)

    def _draw_links(self, pane, cell):
        """The links ending on leaf ``cell``, coloured by their error; the actors added."""
        shown = leaf_links(pane.result, cell)
        if shown is None:
            return []
        bar = dict(title=LINKS_TITLE, vertical=True, position_x=0.88, position_y=0.25,
                   width=0.08, height=0.5, fmt="%.0e", n_labels=3, color="black")
        return [pane.plotter.add_mesh(shown, scalars="error", log_scale=True,
                                      clim=log_clim(shown.cell_data["error"]), cmap=LINKS_CMAP,
                                      line_width=2, lighting=False, reset_camera=False,
                                      pickable=False, nan_color=EDGE_COLOR,
                                      scalar_bar_args=bar)]

    def redraw(self, moved_camera=False):
        """``draw`` and push the new pictures to the page."""
        self.draw(moved_camera)
        self.server.state.message = self.describe_pick()
        self.update_views()

    def update_views(self, *_):
        """Push every pane's picture to the page."""
        for pane in self.panes:
            if pane.view is not None:
                pane.view.update()

    def _pose(self):
        """(6,) float64, m: the shared camera's position and focal point (not its up, which
        any interaction, even a click, may orthogonalise)."""
        camera = self.panes[0].plotter.camera
        return np.concatenate([camera.position, camera.focal_point])

    def on_moved(self, *_):
        """After an interaction in one view (a drag, or the press and release of a click):
        the edges from the new viewpoint, both views redrawn."""
        pose = self._pose()
        self._dragged = not np.array_equal(pose, self._last_pose)
        self._last_pose = pose
        if self.server.state.edges:
            self.draw_extras()
        self.update_views()

    # ------------------------------------------------------------------ picking

    def pick(self, pane_index, x, y):
        """The leaf under pixel (x, y) of a pane (VTK display coordinates, y up), or -1
        (``pick_leaf``)."""
        pane = self.panes[pane_index]
        return pick_leaf(pane.plotter.renderer, pane.field_actor, pane.result.mesh, x, y)

    def on_click(self, pane_index, event):
        """A click on a view: with ``links`` on, pick the leaf under it in every pane (they
        share the camera) and draw its links."""
        state, dragged, self._dragged = self.server.state, self._dragged, False
        if not state.links or dragged:  # the release of a drag is no click on a leaf
            return
        x, y = event["position"]["x"], event["position"]["y"]
        width, height = self.panes[pane_index].plotter.window_size
        state.picked = [self.pick(k, x * w / width, y * h / height)
                        for k, (w, h) in enumerate(p.plotter.window_size for p in self.panes)]
        self.draw_extras()
        state.message = self.describe_pick()
        self.update_views()

    def describe_pick(self):
        """One line on the picked leaf and its links, for the page."""
        state = self.server.state
        if not state.links:
            return ""
        if max(state.picked) < 0:
            return "click a leaf to draw its links"
        words = []
        for pane, cell in zip(self.panes, state.picked, strict=True):
            if cell < 0:
                words.append(f"{pane.title}: no leaf there")
            elif pane.result.links is None:
                words.append(f"{pane.title}: no links.vtp (an importance or hr solve writes it)")
            else:
                words.append(f"{pane.title}: {describe_leaf(pane.result, cell)}")
        return "; ".join(words)

    # ------------------------------------------------------------------ page

    def _build_page(self):
        from trame.ui.vuetify3 import SinglePageWithDrawerLayout
        from trame.widgets import html
        from trame.widgets import vuetify3 as v
        from trame_pyvista.widgets import PyVistaRemoteView

        from .cli.solve import summary

        with SinglePageWithDrawerLayout(self.server, full_height=True) as layout:
            layout.title.set_text("hradviz serve")
            with layout.drawer as drawer:
                drawer.width = 420
                with v.VContainer(classes="pa-2"):
                    v.VSelect(label="field", v_model=("field",), items=("fields", self.fields),
                              density="compact", id="field")
                    v.VSelect(label="camera", v_model=("camera",),
                              items=("cameras", self.cameras), density="compact", id="camera")
                    v.VSwitch(label="mesh edges", v_model=("edges",), density="compact",
                              hide_details=True, color="primary", id="edges")
                    v.VSwitch(label="importance sources", v_model=("sources",),
                              density="compact", hide_details=True, color="primary",
                              id="sources")
                    v.VSwitch(label="links of a clicked leaf", v_model=("links",),
                              density="compact", hide_details=True, color="primary", id="links")
                    html.Div("{{ message }}", classes="text-caption my-2", id="message")
                    for k, pane in enumerate(self.panes):
                        html.Div(pane.title, classes="text-subtitle-2 mt-2")
                        html.Pre(summary(pane.result.stats), id=f"stats{k}",
                                 style="font-size: 9px; white-space: pre; overflow-x: auto;")
            with layout.content:
                with html.Div(style="display: flex; height: calc(100vh - 100px);"):
                    for k, pane in enumerate(self.panes):
                        with html.Div(style="flex: 1 1 0; display: flex; flex-direction: column;"):
                            html.Div(pane.title, classes="text-center text-subtitle-1")
                            # the view fills what the title leaves of the page's height
                            with html.Div(style="flex: 1 1 auto; position: relative; "
                                                "min-height: 200px;", id=f"view{k}"):
                                pane.view = PyVistaRemoteView(
                                    pane.plotter, interactive_ratio=1, still_ratio=1,
                                    picking_modes=("['click']",),
                                    click=(functools.partial(self.on_click, k), "[$event]"),
                                    interactor_events=("['EndAnimation']",),
                                    EndAnimation=self.on_moved)
        return layout


def build_app(folders, size=(640, 560), name=None):
    """The explorer of one solution folder, or of two side by side.

    Parameters
    ----------
    folders : sequence of (str, os.PathLike, Result or solver.Solution)
        One or two; folders as written by ``hradviz solve`` (solution.vtp,
        stats.json, links.vtp for the links).
    size : (int, int)
        Each picture's first width and height, pixels; the page resizes them.
    name : str, optional
        The trame server's name (default: a new one per call).

    Returns
    -------
    Explorer
        ``explorer.server.start(port=0, host="127.0.0.1", open_browser=False)``
        serves it until stopped.

    Raises
    ------
    ResultError
        An unreadable folder (naming the file), or more than two.

    Examples
    --------
    >>> from hradviz.serve import build_app
    >>> app = build_app(["out/cornell_hr", "out/cornell"])          # doctest: +SKIP
    >>> app.server.start(port=8080, host="127.0.0.1")                # doctest: +SKIP
    """
    results = [as_result(f) for f in folders]
    if not 1 <= len(results) <= 2:
        raise ResultError(f"serve shows one or two solutions, not {len(results)}")
    return Explorer(results, size=size, name=name)
