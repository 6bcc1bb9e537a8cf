"""Pictures for print: the final-gather radiance, and fields and figures composed in matplotlib.

A radiance picture seen from a camera the solver gathered (a camera source or
a view, ``image_NAME.npy``, ``Result.images``) is that image, tone-mapped
(``hradviz.tonemap``); from any other view it is the leaves drawn by VTK
(``plotting.plot``), interpolated, or flat on request. Overlays on a gathered
image are drawn by VTK from the same camera, the scene in black behind them so
that what the scene hides stays hidden, and laid over the image where they show.

Figures put every 3D view in its own box and the titles, colour bars (powers
of ten on log scales), legends and the scale in the margins around it, so no
text covers the scene; they are matplotlib figures, saved as PNG or as PDF,
SVG and EPS with vector text.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from solver.scene import Camera
from solver.timing import progress_bar

from .errors import ResultError
from .plotting import (EDGE_COLOR, FIELDS, LINK_COLOR, _same_view, add_overlays, check_exposure,
                       field_clim, field_values, find_camera, front_edges, new_plotter,
                       overlay_meshes, plot, result_exposure, set_view, top_links)
from .results import as_result
from .tonemap import image_exposure, tone_map

__all__ = ["figure", "gathered_image", "picture", "radiance_view", "render_view", "save_figure",
           "write_picture"]

#: Links drawn on the link-error panel: the largest errors at the sensor.
TOP_LINKS = 20
#: Formats written from pixels, and through matplotlib with vector text.
RASTER = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
VECTOR = (".pdf", ".svg", ".eps", ".ps")
#: Pixels per inch of the figures: a W x H pixel figure is W/DPI x H/DPI inches.
DPI = 100
#: Title font size per pixel of a panel's width, and the range it is kept in, points: the
#: text of a 320-pixel figure is 7.6 pixels high, that of a 1200-pixel one 16.7.
FONT_PER_PIXEL = 1 / 30
FONT_RANGE = (5.5, 12.0)
#: The smallest size of the other text (colour bars, notes, the legend), points.
SMALLEST = 5.0
#: Words for the error bands of ``plotting.error_bands``.
BAND_LABELS = ("50%", "40%", "9%", "1%")


# --------------------------------------------------------------------------- 3D views

def gathered_image(result, view):
    """The solver's radiance image seen from ``view``, or None when it has none.

    Parameters
    ----------
    result : Result
    view : Camera or None
        Only a camera importance source of the result or one of its views
        (``solver.views``), the same eye and target, has an image.

    Returns
    -------
    (h, w, 3) float64, W/(m² sr), or None
    """
    if not isinstance(view, Camera) or view.name not in result.images:
        return None
    source = next((s for s in [*result.sources, *result.views]
                   if s.makes_image and s.name == view.name), None)
    return result.images[view.name] if source is not None and _same_view(source, view) else None


def _screenshot(plotter):
    """The plotter's picture, (h, w, 3) uint8; the plotter is closed."""
    try:
        return plotter.screenshot(return_img=True)
    finally:
        plotter.close()


def render_view(result, field, view, size, edges=False, smooth=None, overlays=True,
                exposure=None, links=0):
    """One field of the leaves drawn by VTK off screen, with no text or colour bar.

    Parameters
    ----------
    result : Result
    field : str
        A key of ``plotting.FIELDS``.
    view : Camera or None
        None: the outside view.
    size : (int, int)
        Width and height, pixels.
    edges, smooth, overlays, exposure
        As for ``plotting.plot``.
    links : int
        Also draw this many links of largest error at the sensor (``top_links``).

    Returns
    -------
    (h, w, 3) uint8
    """
    plotter = new_plotter(size, off_screen=True)
    try:
        plot(result, field, camera=view if view is not None else "isometric", edges=edges,
             smooth=smooth, overlays=overlays, exposure=exposure, plotter=plotter,
             scalar_bar=False)
        _add_links(plotter, result, links)
    except BaseException:
        plotter.close()
        raise
    return _screenshot(plotter)


def _add_links(plotter, result, count):
    """The ``count`` links of largest error as thin lines; False if there are none."""
    lines = top_links(result, count) if count else None
    if lines is not None:
        plotter.add_mesh(lines, color=LINK_COLOR, line_width=1, lighting=False,
                         reset_camera=False, pickable=False)
    return lines is not None


def _overlay_layer(result, view, size, edges, overlays):
    """What VTK draws over a gathered image: a mask (h, w) bool and its colours (h, w, 3).

    The scene is drawn in black on black, so that every pixel that is not black
    is an overlay or an edge the scene does not hide.
    """
    plotter = new_plotter(size, off_screen=True, background="black")
    try:
        actor = plotter.add_mesh(result.mesh, color="black", lighting=False, culling="back",
                                 reset_camera=False)
        actor.mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(2, 8)
        if overlays:
            add_overlays(plotter, result, view)
        set_view(plotter, view, result)
        if edges:
            plotter.add_mesh(front_edges(result.mesh, plotter.camera.position),
                             color=EDGE_COLOR, line_width=1, lighting=False,
                             reset_camera=False, pickable=False)
    except BaseException:
        plotter.close()
        raise
    layer = _screenshot(plotter)
    return layer.max(axis=2) > 0, layer


def radiance_view(result, view, size, exposure=None, flat=False, edges=False, overlays=True):
    """The radiance seen from ``view``: the final gather where the solver made one.

    Parameters
    ----------
    result : Result
    view : Camera or None
    size : (int, int)
        Width and height, pixels; a gathered image is resampled (Lanczos) to it.
    exposure : float, optional, m² sr / W
        Default: ``tonemap.image_exposure`` of the gathered image, else
        ``plotting.result_exposure`` of the leaves.
    flat : bool
        The leaves as they are (constant elements), never the gathered image.
    edges, overlays : bool
        As for ``plotting.plot``.

    Returns
    -------
    image : (h, w, 3) uint8
    how : str
        "final gather", "leaves, interpolated" or "leaves, flat".

    Examples
    --------
    >>> from hradviz import load_result
    >>> result = load_result("out/cornell")                         # doctest: +SKIP
    >>> image, how = radiance_view(result, result.sources[0], (256, 256))  # doctest: +SKIP
    >>> how                                                          # doctest: +SKIP
    'final gather'
    """
    from PIL import Image

    image = None if flat else gathered_image(result, view)
    if image is None:
        gain = result_exposure(result, exposure)
        return (render_view(result, "radiosity", view, size, edges=edges, smooth=not flat,
                            overlays=overlays, exposure=gain),
                "leaves, flat" if flat else "leaves, interpolated")
    gain = image_exposure(image) if exposure is None else check_exposure(exposure)
    rgb = tone_map(image, gain)
    if rgb.shape[1::-1] != tuple(size):
        rgb = np.asarray(Image.fromarray(rgb).resize(tuple(size), Image.LANCZOS))
    if overlays or edges:
        mask, layer = _overlay_layer(result, view, size, edges, overlays)
        rgb = np.where(mask[..., None], layer, rgb)
    return rgb, "final gather"


def view_exposure(result, view, exposure=None):
    """The exposure of the radiance seen from ``view`` (its gathered image's if it has one)."""
    if exposure is not None:
        return check_exposure(exposure)
    image = gathered_image(result, view)
    return image_exposure(image) if image is not None else result_exposure(result)


# --------------------------------------------------------------------------- layout

def _aspect(result, view, default=None):
    """Width / height of a picture: a gathered camera's, else ``default``, else the view's.

    A view that is a camera but not gathered takes its resolution's aspect
    when no ``default`` is given; an outside view 1.
    """
    if gathered_image(result, view) is not None or (default is None and
                                                    isinstance(view, Camera)):
        return view.resolution[0] / view.resolution[1]
    return 1.0 if default is None else default


def _px(points):
    """Pixels of ``points`` (a font size) at the figures' DPI."""
    return points * DPI / 72


def _text_width(text, points):
    """Width in pixels of one line of ``text`` at ``points`` (matplotlib's default font)."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextToPath

    width, _, _ = TextToPath().get_text_width_height_descent(
        text, FontProperties(size=points), ismath=False)
    return _px(width)


def _wrapped(text, points, room):
    """``text`` on one line if it fits ``room`` pixels at ``points``, else broken at the space
    that leaves the longer line shortest (two lines)."""
    if _text_width(text, points) <= room or " " not in text:
        return text
    words = text.split(" ")
    cuts = [(" ".join(words[:k]), " ".join(words[k:])) for k in range(1, len(words))]
    first, rest = min(cuts, key=lambda c: max(_text_width(line, points) for line in c))
    return f"{first}\n{rest}"


def _bar_label(field):
    """The text under a field's colour bar."""
    spec = FIELDS[field]
    return spec.title + ("; grey: none" if spec.kind in ("log", "share") else "")


class _Layout:
    """Pixel boxes of a grid of panels: a title band, the 3D view, a colour bar band, and a
    footer under the grid.

    Every band is measured in the font sizes (``_fonts``), which follow the
    panels' width, so the text keeps its share of a small figure and nothing
    collides.

    Attributes
    ----------
    width, height : int
        The figure, pixels.
    font, small : float
        Font sizes of the titles and of the rest, points.
    view : (int, int)
        Width and height of each 3D view, pixels.
    cell : (float, float)
        Width and height of each panel, pixels.
    footer : float
        Height of the footer, pixels.
    """

    def __init__(self, size, aspect, rows, cols, footer_lines=0, bar_lines=1, exact=False):
        width, limit = size
        self.font, self.small = _fonts(width, cols)
        px, sx = _px(self.font), _px(self.small)
        self.title, self.pad = 2.0 * px, 0.6 * px
        # gaps, the bar (0.9), its ticks and their labels (powers of ten stand high), the
        # label's lines
        self.bar = 0.45 * px + (3.0 + 1.25 * bar_lines) * sx
        self.footer = (0.6 + 1.45 * footer_lines) * sx if footer_lines else 0.0
        cell = width / cols - 2 * self.pad
        view_h = min(cell / aspect, (limit - self.footer) / rows - self.title - self.bar)
        view_h = max(view_h, 16.0)
        self.view = (int(min(cell, view_h * aspect)), int(view_h))
        self.cell = (width / cols, self.title + self.view[1] + self.bar)
        if exact:  # the size asked for: the views' cells take the height left over
            self.cell = (self.cell[0], (limit - self.footer) / rows)
        self.width, self.height = int(width), int(round(rows * self.cell[1] + self.footer))

    def box(self, row, col, part):
        """[left, bottom, width, height] in figure fractions of a panel's part.

        ``part`` is "view" or "bar" (the colour bar itself, in the bar band).
        """
        x0 = col * self.cell[0] + (self.cell[0] - self.view[0]) / 2
        top = row * self.cell[1] + self.title
        if part == "view":
            left, y, w, h = x0, top + self.view[1], self.view[0], self.view[1]
        else:
            left, w = x0 + 0.1 * self.view[0], 0.8 * self.view[0]
            h = 0.9 * _px(self.small)
            y = top + self.view[1] + 0.15 * _px(self.font) + h
        return [left / self.width, 1 - y / self.height, w / self.width, h / self.height]

    def title_at(self, row, col):
        """(x, y) figure fractions of a panel title's bottom centre."""
        x = (col + 0.5) * self.cell[0] / self.width
        return x, 1 - (row * self.cell[1] + 0.8 * self.title) / self.height

    def room(self):
        """Pixels of width a panel's text may take."""
        return _room(self.width, round(self.width / self.cell[0]))


def _fonts(width, cols):
    """Font sizes of the titles and of the other text, points, in a figure ``width`` pixels
    wide with ``cols`` panels in a row: (float, float)."""
    font = float(np.clip(width / cols * FONT_PER_PIXEL, *FONT_RANGE))
    return font, max(0.85 * font, SMALLEST)


def _room(width, cols):
    """Pixels of width a panel's text may take (its width less its margins)."""
    font, _ = _fonts(width, cols)
    return width / cols - 1.2 * _px(font)


def _bar_lines(fields, width, cols):
    """How many lines the longest colour-bar label of ``fields`` takes: 1 or 2."""
    _, small = _fonts(width, cols)
    return max([_wrapped(_bar_label(f), small, _room(width, cols)).count("\n") + 1
                for f in fields], default=1)


def _new_figure(layout):
    from matplotlib.figure import Figure

    return Figure(figsize=(layout.width / DPI, layout.height / DPI), dpi=DPI)


def _colour_bar(fig, layout, row, col, field, values):
    """The field's colour bar in the panel's bar band, labelled with the field's title."""
    import matplotlib as mpl
    from matplotlib.colors import BoundaryNorm, LogNorm

    spec = FIELDS[field]
    lo, hi = field_clim(field, values)
    cax = fig.add_axes(layout.box(row, col, "bar"))
    small = layout.small
    if spec.kind == "log":
        mappable = mpl.cm.ScalarMappable(LogNorm(lo, hi), mpl.colormaps[spec.cmap])
        bar = fig.colorbar(mappable, cax=cax, orientation="horizontal")
        _log_ticks(bar, lo, hi)
    else:
        count = int(round(hi - lo))
        cmap = mpl.colormaps[spec.cmap].resampled(count)
        mappable = mpl.cm.ScalarMappable(BoundaryNorm(np.arange(lo, hi + 1), count), cmap)
        ticks = np.arange(lo + 0.5, hi)
        bar = fig.colorbar(mappable, cax=cax, orientation="horizontal", ticks=ticks)
        if spec.kind == "share":
            bar.set_ticklabels(BAND_LABELS)
        elif count > 9:
            bar.set_ticks(ticks[::2])
    # tick marks and gaps in proportion to the text, so a small figure keeps its spacing
    bar.ax.tick_params(labelsize=small, length=0.25 * small, pad=0.2 * small)
    bar.set_label(_wrapped(_bar_label(field), small, layout.room()), fontsize=small,
                  labelpad=0.2 * small, linespacing=1.0)
    return bar


def _log_ticks(bar, lo, hi):
    """Powers of ten (at most six, labelled 10^k) when two or more are in range, else three
    values."""
    from matplotlib.ticker import FixedLocator, LogFormatterSciNotation, LogLocator, NullFormatter

    if np.floor(np.log10(hi)) - np.ceil(np.log10(lo)) >= 1:
        bar.ax.xaxis.set_major_locator(LogLocator(base=10, numticks=6))
        bar.ax.xaxis.set_major_formatter(LogFormatterSciNotation(base=10))
    else:
        ticks = np.geomspace(lo, hi, 3)
        bar.ax.xaxis.set_major_locator(FixedLocator(ticks))
        bar.ax.xaxis.set_ticklabels([f"{t:.2g}" for t in ticks])
    bar.ax.xaxis.set_minor_formatter(NullFormatter())


def _note(fig, layout, row, col, text):
    """A line of small text in the panel's bar band (where a colour bar would be)."""
    left, bottom, width, height = layout.box(row, col, "bar")
    fig.text(left + width / 2, bottom + height / 2, text, ha="center", va="center",
             fontsize=layout.small)


def _panel(fig, layout, row, col, image, title):
    """The 3D view ``image`` in its box, its title above it."""
    ax = fig.add_axes(layout.box(row, col, "view"))
    ax.imshow(image, interpolation="antialiased")
    ax.set_axis_off()
    x, y = layout.title_at(row, col)
    fig.text(x, y, title, ha="center", va="baseline", fontsize=layout.font)
    return ax


class _Footer:
    """What goes under the panels: the legend of the overlays and links, and the scale.

    Its legend has as many columns as its widest entry allows in the figure's
    width, and the scale wraps onto a second line when it is too long;
    ``lines`` is what the layout makes room for.
    """

    def __init__(self, result, view, overlays, links, width, cols):
        _, self.small = _fonts(width, cols)
        shown = overlay_meshes(result, view) if overlays else []
        self.entries = [(f"{kind} {name!r}", colour) for name, kind, colour, _ in shown]
        if links:
            self.entries.append((f"the {links} links of largest error", LINK_COLOR))
        bounds = np.asarray(result.mesh.bounds).reshape(3, 2)
        extent = " x ".join(f"{v:.3g}" for v in bounds[:, 1] - bounds[:, 0])
        where = (f"seen from {view.name!r} ({view.fov:.3g}° vertical)"
                 if isinstance(view, Camera) else "outside view")
        space = width - 2 * _px(self.small)
        self.scale = _wrapped(f"{where}; the scene is {extent} m", self.small, space)
        # an entry: the line (1.5 em), the gap to its text (0.8 em), the text, the column gap
        widest = max([_text_width(label, self.small) for label, _ in self.entries], default=1)
        self.columns = int(np.clip(space // (widest + 3.3 * _px(self.small)), 1,
                                   max(len(self.entries), 1)))
        self.rows = -(-len(self.entries) // self.columns)
        self.lines = self.rows + self.scale.count("\n") + 1

    def draw(self, fig, layout):
        """The legend at the top of the layout's footer, the scale under it."""
        from matplotlib.lines import Line2D

        line = _px(self.small) / layout.height
        top = layout.footer / layout.height - 0.3 * line
        if self.entries:
            handles = [Line2D([], [], color=colour, lw=1, label=label)
                       for label, colour in self.entries]
            fig.legend(handles=handles, loc="upper left",
                       bbox_to_anchor=(_px(self.small) / layout.width, top),
                       frameon=False, fontsize=self.small, ncol=self.columns,
                       handlelength=1.5, handletextpad=0.8, columnspacing=1.0,
                       labelspacing=0.3, borderpad=0.0, borderaxespad=0.0)
        fig.text(_px(self.small) / layout.width, top - 1.45 * self.rows * line, self.scale,
                 ha="left", va="top", fontsize=self.small, linespacing=1.1)


# --------------------------------------------------------------------------- figures

def figure(result, size=(1200, 1200), camera=None, exposure=None, overlays=True,
           links=TOP_LINKS, aspect=None, progress=False):
    """A 2x2 figure for a paper: radiance, importance, refinement mesh, link error.

    Every panel is seen from the same view; the radiance is the solver's final
    gather when the view is a camera it gathered (flat leaves otherwise, with
    the mesh on the refinement panel). The link error is shown as the bands of
    cells that carry the top 50%, the next 40%, 9% and the last 1% of the total
    (``plotting.error_bands``), with the ``links`` links of largest error drawn.
    A result without importance fields shows radiance, refinement level,
    element area and irradiance, and its first title says so.

    Parameters
    ----------
    result : Result, str, os.PathLike or solver.Solution
    size : (int, int)
        Width and largest height of the figure, pixels (the height is what the
        views' aspect needs, up to this).
    camera : str or Camera, optional
        As for ``plotting.plot``.
    exposure : float, optional, m² sr / W
        As for ``radiance_view``; the same on both radiance panels.
    overlays : bool
        Draw the importance sources (thin lines, listed under the panels).
    links : int
        Links of largest error drawn on the link-error panel (0: none).
    aspect : float, optional
        Width / height of the views unless the view is a camera the solver
        gathered (default: a camera's resolution, an outside view 1).
    progress : bool
        A "drawing" bar on stderr counting the four views as they are drawn.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import hradviz
    >>> fig = hradviz.figure("out/cornell", size=(800, 800))   # doctest: +SKIP
    >>> fig.savefig("cornell_figure.pdf")                      # doctest: +SKIP
    """
    result = as_result(result)
    view = find_camera(result, camera)
    gain = view_exposure(result, view, exposure)
    fields = _figure_fields(result, links)
    drawn = next((count for *_, count in fields if count), 0)
    footer = _Footer(result, view, overlays,
                     drawn if drawn and top_links(result, drawn) is not None else 0, size[0], 2)
    layout = _Layout(size, _aspect(result, view, aspect), 2, 2, footer.lines,
                     _bar_lines([f for f, *_ in fields], size[0], 2))
    fig = _new_figure(layout)
    with progress_bar(progress, 4, "drawing", "view") as bar:
        _draw_figure(fig, layout, result, view, gain, overlays, fields, bar)
    footer.draw(fig, layout)
    return fig


def _figure_fields(result, links):
    """The right column of ``figure``: (field, row, col, title, links drawn) per panel."""
    if result.has_importance:
        return (("importance", 0, 1, "importance", 0),
                ("error_share", 1, 1, "link error at the sensor", links))
    method = result.stats.get("method", "no importance sources")
    return (("level", 0, 1, f"refinement level (no importance: {method})", 0),
            ("area", 1, 1, "element area (no link error)", 0))


def _draw_figure(fig, layout, result, view, gain, overlays, fields, bar):
    """The four panels of ``figure``, counting each view on ``bar``."""
    radiance, how = radiance_view(result, view, layout.view, gain, overlays=overlays)
    bar.update(1)
    _panel(fig, layout, 0, 0, radiance, f"radiance ({how})")
    _note(fig, layout, 0, 0, f"exposure {gain:.3g} m² sr/W")
    mesh_image = render_view(result, "radiosity", view, layout.view, edges=True, smooth=False,
                             overlays=overlays, exposure=gain)
    bar.update(1)
    leaves = result.mesh.n_cells
    _panel(fig, layout, 1, 0, mesh_image, f"refinement: {leaves} leaves"
           if result.has_importance else f"irradiance and mesh: {leaves} leaves")
    for field, row, col, title, count in fields:
        image = render_view(result, field, view, layout.view, overlays=overlays, links=count)
        bar.update(1)
        _panel(fig, layout, row, col, image, title)
        _colour_bar(fig, layout, row, col, field, field_values(result, field))
    n_links = result.stats.get("links")
    _note(fig, layout, 1, 0, "leaves, flat" + (f"; {n_links:,} links" if n_links else ""))


def picture(result, field="radiosity", camera=None, size=(800, 800), edges=False, flat=False,
            overlays=True, exposure=None, title=None):
    """One field of a solution from one view, with its colour bar and legend in margins.

    Parameters
    ----------
    result : Result, str, os.PathLike or solver.Solution
    field : str
        A key of ``plotting.FIELDS``; ``radiosity`` is ``radiance_view``.
    camera : str or Camera, optional
        As for ``plotting.plot``.
    size : (int, int)
        Width and height, pixels.
    edges, overlays : bool
    flat : bool
        Flat leaves (no final gather, no interpolation).
    exposure : float, optional
    title : str, optional
        Above the view (default the field's title).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import hradviz
    >>> fig = hradviz.picture("out/cornell", "importance", size=(600, 500))   # doctest: +SKIP
    >>> fig.savefig("importance.svg")                                       # doctest: +SKIP
    """
    result = as_result(result)
    view = find_camera(result, camera)
    footer = _Footer(result, view, overlays, 0, size[0], 1) if overlays else None
    layout = _Layout(size, _aspect(result, view, size[0] / size[1]), 1, 1,
                     footer.lines if overlays else 0, _bar_lines([field], size[0], 1),
                     exact=True)
    fig = _new_figure(layout)
    if FIELDS[field].kind == "rgb":
        gain = view_exposure(result, view, exposure)
        image, how = radiance_view(result, view, layout.view, gain, flat, edges, overlays)
        _panel(fig, layout, 0, 0, image, title or f"radiance ({how})")
        _note(fig, layout, 0, 0, f"exposure {gain:.3g} m² sr/W")
    else:
        values = field_values(result, field)
        image = render_view(result, field, view, layout.view, edges=edges,
                            smooth=False if flat else None, overlays=overlays)
        _panel(fig, layout, 0, 0, image, title or FIELDS[field].title)
        _colour_bar(fig, layout, 0, 0, field, values)
    if overlays:
        footer.draw(fig, layout)
    return fig


def titled(image, title):
    """A picture with its title in a band above it (not over it): (h + band, w, 3) uint8.

    Parameters
    ----------
    image : (h, w, 3) uint8
    title : str
        Its font shrinks to fit the width.

    Returns
    -------
    (h + band, w, 3) uint8
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height, width = image.shape[:2]
    font = float(np.clip(1.6 * width / max(len(title), 1) * 72 / DPI, 4.0, 12.0))
    band = int(np.ceil(2.0 * font * DPI / 72))
    fig = Figure(figsize=(width / DPI, (height + band) / DPI), dpi=DPI)
    ax = fig.add_axes([0, 0, 1, height / (height + band)])
    ax.imshow(image, interpolation="nearest")
    ax.set_axis_off()
    fig.text(0.5, 1 - 0.75 * band / (height + band), title, ha="center", va="baseline",
             fontsize=font)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:height + band, :width, :3].copy()


# --------------------------------------------------------------------------- files

def save_figure(fig, out):
    """Write a matplotlib figure to ``out`` (its suffix the format) atomically; the path."""
    from solver.solution import write_atomically

    import matplotlib as mpl

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = out.suffix.lower().lstrip(".")

    def write(path):
        # text as text: SVG <text>, TrueType fonts in PDF and PostScript
        with mpl.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42, "ps.fonttype": 42}):
            fig.savefig(path, format=fmt, dpi=DPI)

    return write_atomically(out.parent, {out.name: write})[out.name]


def save_image(image, out):
    """Write (h, w, 3) uint8 pixels to ``out`` (PNG, JPEG or TIFF) atomically; the path."""
    from PIL import Image
    from solver.solution import write_atomically

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_atomically(out.parent, {out.name: lambda p: Image.fromarray(image).save(p)}
                            )[out.name]


def check_output(out):
    """``out`` as a Path; ResultError for a format that cannot be written or a folder."""
    out = Path(out)
    if out.suffix.lower() not in RASTER + VECTOR:
        raise ResultError(f"{out}: unknown image format {out.suffix or '(no suffix)'!r} "
                          f"(use one of {', '.join(RASTER + VECTOR)})")
    if out.is_dir():
        raise ResultError(f"{out}: is a folder, not an image file")
    return out


def write_picture(result, field, out, camera=None, size=(800, 800), edges=False, flat=False,
                  overlays=True, exposure=None):
    """Draw one field and write it: what ``hradviz render`` and batch screenshots do.

    A radiance picture in a raster format is the bare view (the gathered image's
    pixels, resampled to fit ``size`` at the camera's aspect); anything else is
    ``picture`` with its margins.

    Parameters
    ----------
    result : Result, str, os.PathLike or solver.Solution
    field : str
        A key of ``plotting.FIELDS``.
    out : str or os.PathLike
        ``RASTER`` or ``VECTOR`` suffix; written under a temporary name, then renamed.
    camera, size, edges, flat, overlays, exposure
        As for ``picture``.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ResultError
        A bad format, field, camera or exposure.

    Examples
    --------
    >>> import hradviz
    >>> hradviz.write_picture("out/cornell", "radiosity", "radiance.png")   # doctest: +SKIP
    PosixPath('radiance.png')
    """
    result = as_result(result)
    out = check_output(out)
    field_values(result, field)  # ResultError for an unknown or missing field
    if FIELDS[field].kind == "rgb" and out.suffix.lower() in RASTER:
        view = find_camera(result, camera)
        aspect = _aspect(result, view, size[0] / size[1])
        fitted = (int(min(size[0], size[1] * aspect)), int(min(size[1], size[0] / aspect)))
        image, _ = radiance_view(result, view, fitted, exposure, flat, edges, overlays)
        return save_image(image, out)
    fig = picture(result, field, camera, size, edges, flat, overlays, exposure)
    return save_figure(fig, out)
