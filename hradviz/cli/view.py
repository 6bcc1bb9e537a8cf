"""``hradviz view DIR``: an interactive window on a solution, with keys for what is drawn.

Keys: ``f`` cycles the fields, ``e`` toggles the element mesh, ``l`` the links
(the ``VIEW_LINKS`` of links.vtp with the largest error at the sensor, coloured
by it on a log scale), ``p`` picks the leaf under the mouse (its links drawn,
its values in the margin; ``p`` over nothing clears it), ``i`` the
importance-source overlays, ``s`` saves a screenshot, ``h`` prints the keys
(``q`` closes the window, as in every pyvista window). The keys, the state and
the colour bars are in a margin under the view. Opened at a camera the solver
gathered, the first picture is its final-gather image; the first drag or key
turns to the leaves in 3D. ``build_viewer`` does all the work and can run off
screen (the tests drive it through its state object);
``run`` only opens the window.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hradviz.errors import UsageError

from .options import parse_size

#: Key, method of ViewerState, what it does, and its word in the window's key list.
KEYS = (("f", "cycle_field", "next field", "field"),
        ("e", "toggle_edges", "element mesh on/off", "mesh"),
        ("l", "toggle_links", "the links of largest error on/off", "links"),
        ("p", "pick_at_cursor", "pick the leaf under the mouse: its links and values", "pick"),
        ("i", "toggle_overlays", "importance sources on/off", "sources"),
        ("s", "save_screenshot", "save a screenshot", "screenshot"),
        ("h", "print_help", "print this help", "help"))
#: Title of the links' scalar bar.
LINKS_TITLE = "link error, W/(m² sr)"
#: Name of the text actor (in the margin).
KEYS_TEXT = "hradviz-keys"
#: Links ``l`` draws: those of largest error at the sensor.
VIEW_LINKS = 200
#: Height of the margin under the view, pixels: the keys, the state, a picked leaf's values.
MARGIN = 150
#: Colour of a picked leaf's outline and links.
PICK_COLOR = "#00a0ff"


def add_parser(subparsers):
    """Register the ``view`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "view", help="an interactive window on a solution",
        description="Open a window on the solution in DIR (written by 'hradviz solve'). "
                    + "; ".join(f"'{k}': {what}" for k, _, what, _ in KEYS)
                    + "; 'q': close. Screenshots go to DIR unless --screenshots says where.")
    parser.add_argument("dir", help="result folder: solution.vtp and stats.json")
    parser.add_argument("--field", default="radiosity", metavar="FIELD",
                        help="the field shown first (default radiosity)")
    parser.add_argument("--camera", default=None,
                        help="camera to start from, as for 'hradviz render'")
    parser.add_argument("--size", default="1000x800", metavar="WxH",
                        help="window width x height in pixels (default 1000x800)")
    parser.add_argument("--screenshots", default=None, metavar="FOLDER",
                        help="where 's' writes screenshot_FIELD_NN.png (default DIR)")
    parser.set_defaults(run=run)


@dataclass
class ViewerState:
    """What the viewer draws, and the key callbacks that change it.

    Attributes
    ----------
    plotter : pyvista.Plotter
    result : Result
    fields : list of str
        The fields of ``result`` that ``f`` cycles through.
    field_index : int
    edges, links, overlays : bool
        Whether the element mesh, the links and the importance sources are shown.
    camera : Camera or None
        The view the window opened with (None: the outside view).
    screenshot_dir : pathlib.Path
    keys : dict of str to callable
        The key callbacks, as registered with the plotter.
    field_actors : list of str
        Names of the actors of the current field (its mesh).
    overlay_actors : list of str
    edge_actor, links_actor : pyvista.Actor or None
    screenshots : list of pathlib.Path
        Written so far.
    messages : list of str
        What the viewer printed.
    gathered : bool
        The final-gather image is shown instead of the leaves.
    picked : int
        The picked leaf (-1: none).
    pick_actors : list of pyvista.Actor
        Its outline and links.
    """

    plotter: object
    result: object
    fields: list
    field_index: int = 0
    edges: bool = False
    links: bool = False
    overlays: bool = True
    camera: object = None
    screenshot_dir: Path = Path(".")
    keys: dict = field(default_factory=dict)
    field_actors: list = field(default_factory=list)
    overlay_actors: list = field(default_factory=list)
    edge_actor: object = None
    links_actor: object = None
    screenshots: list = field(default_factory=list)
    messages: list = field(default_factory=list)
    gathered: bool = False
    picked: int = -1
    pick_actors: list = field(default_factory=list)

    @property
    def field(self):
        """str: the field shown."""
        return self.fields[self.field_index]

    @property
    def field_actor(self):
        """pyvista.Actor: the mesh of the current field."""
        import pyvista as pv

        return next(actor for actor in map(self.plotter.actors.get, self.field_actors)
                    if isinstance(actor, pv.Actor))

    # ----------------------------------------------------------------- drawing

    def _say(self, text):
        self.messages.append(text)
        print(text, flush=True)

    def _new_actors(self, draw):
        """Run ``draw()``; the names of the actors it added."""
        before = set(self.plotter.actors)
        draw()
        return [name for name in self.plotter.actors if name not in before]

    def _in_margin(self, draw):
        """Run ``draw()`` with the margin under the view as the active renderer."""
        self.plotter.subplot(1, 0)
        try:
            return draw()
        finally:
            self.plotter.subplot(0, 0)

    def _bar(self, title, mapper, lower):
        """A horizontal colour bar in the margin's right half (upper or lower row)."""
        return self._in_margin(lambda: self.plotter.add_scalar_bar(
            title, mapper=mapper, vertical=False, position_x=0.55, width=0.42,
            position_y=0.04 if lower else 0.52, height=0.42, n_labels=3, fmt="%.2g",
            color=self._text_color(), title_font_size=11, label_font_size=10))

    def draw_field(self):
        """(Re)draw the current field, keeping the camera where the user left it."""
        from hradviz.plotting import FIELDS, plot

        plotter = self.plotter
        first = not self.field_actors
        if not first:
            position, angle = plotter.camera_position, plotter.camera.view_angle
        for name in self.field_actors:
            plotter.remove_actor(name, render=False)
        for title in [t for t in plotter.scalar_bars.keys() if t != LINKS_TITLE]:
            plotter.remove_scalar_bar(title, render=False)
        self.field_actors = self._new_actors(lambda: plot(
            self.result, field=self.field,
            camera=self.camera if self.camera is not None else "isometric",
            overlays=False, edges=False, plotter=plotter, scalar_bar=False))
        spec = FIELDS[self.field]
        if spec.kind != "rgb":
            self._bar(spec.title, self.field_actor.mapper, lower=False)
        if not first:
            plotter.camera_position = position
            plotter.camera.view_angle = angle
            plotter.renderer.reset_camera_clipping_range()
        self.update_text()

    def draw_edges(self):
        """The edges of the leaves that face the camera now (drawn or removed as ``edges``)."""
        from hradviz.plotting import EDGE_COLOR, front_edges

        if self.edge_actor is not None:
            self.plotter.remove_actor(self.edge_actor, render=False)
            self.edge_actor = None
        if self.edges:
            self.edge_actor = self.plotter.add_mesh(
                front_edges(self.result.mesh, self.plotter.camera.position), color=EDGE_COLOR,
                line_width=1, lighting=False, reset_camera=False, pickable=False,
                name="hradviz-edges")

    def draw_links(self):
        """The ``VIEW_LINKS`` links of largest error, coloured by it on a log scale; None if
        no link has an error."""
        from hradviz.plotting import log_clim, top_links

        shown = top_links(self.result, VIEW_LINKS)
        if shown is None:
            return None
        error = np.asarray(shown.cell_data["error"], float)
        actor = self.plotter.add_mesh(shown, scalars="error", log_scale=True,
                                      clim=log_clim(error), cmap="cividis", line_width=2,
                                      lighting=False, reset_camera=False, pickable=False,
                                      name="hradviz-links", show_scalar_bar=False)
        self._bar(LINKS_TITLE, actor.mapper, lower=True)
        return actor

    def _text_color(self):
        from hradviz.plotting import _text_color
        return _text_color(self.plotter)

    def update_text(self):
        """The key list and what is drawn now, in the margin's left half."""
        on = {True: "on", False: "off"}
        keys = "   ".join(f"{k} {word}" for k, _, _, word in KEYS)
        links = "off"
        if self.links and self.links_actor is not None:
            total = self.result.links.n_cells
            links = f"the {self.links_actor.mapper.dataset.n_cells} of {total:,} of largest error"
        shown = "final gather (drag or a key: the leaves)" if self.gathered else self.field
        status = (f"{shown}\nmesh {on[self.edges]}   links {links}\n"
                  f"sources {on[self.overlays]}\n{self.pick_text()}")
        self._in_margin(lambda: self.plotter.add_text(
            f"{keys}   q quit\n{status}", position=(0.01, 0.95), viewport=True,
            color=self._text_color(), name=KEYS_TEXT, font_size=7)
        ).prop.justification_vertical = "top"

    def pick_text(self):
        """The picked leaf and its values, two to a line (or how to pick one)."""
        from hradviz.serve import describe_leaf

        if self.picked < 0:
            return "p over a leaf: its links and values"
        first, *values = describe_leaf(self.result, self.picked, values=True).split("\n")
        pairs = ["   ".join(values[k:k + 2]) for k in range(0, len(values), 2)]
        return "\n".join([f"picked {first}", *pairs])

    def draw_picked(self):
        """The picked leaf's outline and the links ending on it (removed if none is picked)."""
        from hradviz.serve import leaf_links

        for actor in self.pick_actors:
            self.plotter.remove_actor(actor, render=False)
        self.pick_actors = []
        if self.picked < 0:
            return
        outline = self.result.mesh.extract_cells([self.picked]).extract_all_edges()
        shown = [outline] + ([leaf_links(self.result, self.picked)]
                             if self.result.links is not None else [])
        self.pick_actors = [self.plotter.add_mesh(mesh, color=PICK_COLOR, line_width=3,
                                                  lighting=False, reset_camera=False,
                                                  pickable=False)
                            for mesh in shown if mesh is not None]

    def visible_actors(self):
        """Names of the actors drawn now (visible), for tests."""
        return [name for name, actor in self.plotter.actors.items()
                if actor.GetVisibility()]

    def show_gathered(self, image):
        """Show the tone-mapped final-gather image ``image`` ((h, w, 3) uint8) in place of
        the leaves, until ``leave_gathered``."""
        import tempfile

        from PIL import Image

        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "gathered.png"
            Image.fromarray(image).save(path)
            self.plotter.add_background_image(str(path), as_global=False)
        self._set_scene_visible(False)
        self.gathered = True
        self.update_text()

    def leave_gathered(self):
        """Turn from the final-gather image to the leaves in 3D (nothing if not shown)."""
        if not self.gathered:
            return
        self.plotter.remove_background_image()
        self.gathered = False
        self._set_scene_visible(True)
        self.update_text()

    def _set_scene_visible(self, visible):
        """Show or hide the field and the overlays as they are toggled."""
        for name in self.field_actors:
            self.plotter.actors[name].SetVisibility(visible)
        for name in self.overlay_actors:
            self.plotter.actors[name].SetVisibility(visible and self.overlays)

    # ----------------------------------------------------------------- keys

    def cycle_field(self):
        """``f``: the next field of the result."""
        self.leave_gathered()
        self.field_index = (self.field_index + 1) % len(self.fields)
        self.draw_field()
        self._say(f"field: {self.field}")
        self.plotter.render()

    def toggle_edges(self):
        """``e``: the element mesh on or off."""
        self.leave_gathered()
        self.edges = not self.edges
        self.draw_edges()
        self.update_text()
        self.plotter.render()

    def toggle_links(self):
        """``l``: the links on or off (a message if the result has no links.vtp)."""
        self.leave_gathered()
        if self.result.links is None:
            self._say(f"no links.vtp in {self.result.folder or 'the solution'} (an importance "
                      "solve writes it)")
            return
        if self.links_actor is None and not self.links:
            self.links_actor = self.draw_links()
            if self.links_actor is None:
                self._say("no link has a positive error at the sensor: nothing to draw")
                return
        self.links = not self.links
        self.links_actor.SetVisibility(self.links)
        if LINKS_TITLE in self.plotter.scalar_bars:
            self.plotter.scalar_bars[LINKS_TITLE].SetVisibility(self.links)
        self.update_text()
        self.plotter.render()

    def pick(self, x, y):
        """Pick the leaf under pixel (x, y) of the window (VTK display coordinates, y up):
        its outline and links drawn, its values in the margin; the leaf, or -1 (nothing
        picked: what was is cleared)."""
        from hradviz.serve import pick_leaf

        self.leave_gathered()  # the leaves are what is picked
        self.plotter.render()
        self.picked = pick_leaf(self.plotter.renderers[0], self.field_actor, self.result.mesh,
                                x, y)
        self.draw_picked()
        self.update_text()
        self.plotter.render()
        return self.picked

    def pick_at_cursor(self):
        """``p``: pick the leaf under the mouse pointer (``pick``)."""
        cell = self.pick(*self.plotter.iren.get_event_position())
        self._say(self.pick_text().replace("\n", "; ") if cell >= 0 else "no leaf there")

    def toggle_overlays(self):
        """``i``: the importance-source overlays on or off."""
        self.leave_gathered()
        from hradviz.plotting import add_overlays

        self.overlays = not self.overlays
        if self.overlays and not self.overlay_actors:
            self.overlay_actors = self._new_actors(
                lambda: add_overlays(self.plotter, self.result, self.camera))
        for name in self.overlay_actors:
            self.plotter.actors[name].SetVisibility(self.overlays)
        if not self.result.sources:
            self._say("the result has no importance sources")
        self.update_text()
        self.plotter.render()

    def save_screenshot(self):
        """``s``: the window as screenshot_FIELD_NN.png in ``screenshot_dir``; returns the path."""
        from solver.solution import write_atomically

        folder = Path(self.screenshot_dir)
        folder.mkdir(parents=True, exist_ok=True)
        k = 0
        while (folder / f"screenshot_{self.field}_{k:02d}.png").exists():
            k += 1
        name = f"screenshot_{self.field}_{k:02d}.png"
        path = write_atomically(folder, {name: lambda p: self.plotter.screenshot(str(p))})[name]
        self.screenshots.append(path)
        self._say(f"wrote {path}")
        return path

    def print_help(self):
        """``h``: the keys, on stdout."""
        self._say("\n".join(["keys:"] + [f"  {k}  {what}" for k, _, what, _ in KEYS]
                            + ["  q  close the window",
                               "  mouse: left drag rotates, right drag or wheel zooms, "
                               "middle drag (or shift + left) pans"]))


def available_fields(result):
    """The fields of FIELDS that ``result`` has, in FIELDS' order."""
    from hradviz.plotting import FIELDS

    return [name for name, spec in FIELDS.items() if spec.array in result.mesh.cell_data]


def _guard_vtk_keys(plotter, keys):
    """Stop VTK's own key handling for ``keys`` ('e' would close the window, 'f' fly)."""
    iren = plotter.iren
    style = getattr(iren, "style", None) if iren is not None else None
    if style is None:
        return

    def on_char(obj, _event):
        if iren.interactor.GetKeySym() not in keys:
            obj.OnChar()

    # a style with a CharEvent observer calls it instead of its own OnChar
    style.AddObserver("CharEvent", on_char)


def build_viewer(result, off_screen=False, field="radiosity", camera=None, size=(1000, 800),
                 screenshot_dir=None):
    """The viewer's plotter with the solution drawn and the keys registered.

    Parameters
    ----------
    result : Result, str, os.PathLike or solver.Solution
    off_screen : bool
        Render off screen (tests, or no display).
    field : str
        The field shown first.
    camera : str or Camera, optional
        As for ``plot``.
    size : (int, int)
        Window width and height, pixels.
    screenshot_dir : str or os.PathLike, optional
        Where ``s`` writes (default the result's folder, else the working folder).

    Returns
    -------
    plotter : pyvista.Plotter
    state : ViewerState
        Its methods are the key callbacks.

    Raises
    ------
    ResultError
        An unreadable result, a field it does not have, an unknown camera.
    """
    from hradviz.figures import gathered_image, radiance_view
    from hradviz.plotting import field_values, find_camera, new_plotter
    from hradviz.results import as_result

    result = as_result(result)
    field_values(result, field)  # ResultError for an unknown or missing field
    view = find_camera(result, camera)
    fields = available_fields(result)
    margin = min(MARGIN, size[1] // 3)
    plotter = new_plotter(size, shape=(2, 1), off_screen=off_screen,
                          row_weights=[size[1] - margin, margin])
    plotter.title = f"hradviz view {result.folder or ''}".strip()
    if screenshot_dir is None:
        screenshot_dir = result.folder if result.folder is not None else Path(".")
    state = ViewerState(plotter, result, fields, fields.index(field), camera=view,
                        screenshot_dir=Path(screenshot_dir))
    state.draw_field()
    state.overlays = False
    state.toggle_overlays()  # drawn at the start
    for key, method, _, _ in KEYS:
        state.keys[key] = getattr(state, method)
        plotter.add_key_event(key, state.keys[key])
    _guard_vtk_keys(plotter, set(state.keys))
    if plotter.iren is not None:
        # the mesh shows the leaves facing the camera: redraw it once the camera has moved
        plotter.iren.add_observer("EndInteractionEvent",
                                  lambda *_: state.edges and state.draw_edges())
        plotter.iren.add_observer("StartInteractionEvent", lambda *_: state.leave_gathered())
    if field == "radiosity" and gathered_image(result, view) is not None:
        view_size = (size[0], size[1] - margin)
        state.show_gathered(radiance_view(result, view, view_size, overlays=False)[0])
    state.messages.clear()
    return plotter, state


def run(args):
    """Open the window; returns the exit status once it is closed."""
    from hradviz.plotting import _display_available
    from hradviz.results import load_result


    size = parse_size(args.size)
    result = load_result(args.dir)
    if not _display_available():
        raise UsageError("no display to open a window on (DISPLAY is not set); "
                         "'hradviz render' and 'hradviz figure' draw off screen")
    plotter, state = build_viewer(result, field=args.field, camera=args.camera, size=size,
                                  screenshot_dir=args.screenshots)
    state.print_help()
    plotter.show()
    return 0
