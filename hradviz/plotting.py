"""Pictures of a solution's leaves in 3D: radiance, importance and error fields, the mesh.

Radiosity is shown as radiance L = B / pi, tone-mapped (``hradviz.tonemap``)
into an RGB array drawn with lighting off: the solution is the shading,
interpolated over a crack-free triangulation by default, flat (the leaves as
they are) on request. Importance, direct importance, the link error, element
area and irradiance are drawn on a logarithmic colour scale (cells at 0 in
grey), the refinement level and the error bands on discrete ones. Importance
sources are drawn as thin overlays in colours no colour map uses: cameras as
frusta, camera paths as the curve through their eyes with a few frusta,
audience volumes as a wireframe box with their cone axis as a line arrow,
object surfaces as an outline.

Back faces are culled: each leaf is drawn on its front side only, the side the
solver lights (two-sided surfaces have a leaf for each side), so an outside
view of a closed room looks into it through the walls that face away.

Pictures seen from a camera with the solver's final gather, and figures for
print, are composed in ``hradviz.figures``.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

from solver.cameras import Camera, camera_frame

from .errors import ResultError
from .results import as_result, cell_values
from .tonemap import LUMINANCE, auto_exposure, tone_map

__all__ = ["FIELDS", "conforming_triangulation", "plot"]

#: Colour of cells whose value is 0 on a logarithmic scale (no importance, no error).
ZERO_COLOR = (0.5, 0.5, 0.5)
#: Colours of the overlays by their shape (``solver.overlays.SHAPES``): views, regions,
#: surfaces. None of them is in viridis or cividis, the colour maps of the fields, so an
#: overlay never reads as a value.
OVERLAY_COLORS = {"frusta": "#e41a1c", "box": "#ff00ff", "outline": "#ff7f00"}
LINK_COLOR = "#000000"
EDGE_COLOR = (0.1, 0.1, 0.1)
#: Cumulative shares of the total link error that bound the bands of ``error_share``.
ERROR_SHARES = (0.5, 0.9, 0.99)


@dataclass(frozen=True)
class FieldSpec:
    """How one cell array is shown.

    Attributes
    ----------
    kind : {"rgb", "log", "level", "share"}
    title : str
        Scalar bar title, with the unit.
    cmap : str
    array : str
        The solution.vtp cell array it comes from.
    """

    kind: str
    title: str
    cmap: str | None
    array: str


#: The fields ``plot`` can show. (n, 3) arrays other than radiosity are shown
#: by their channel mean. Colour maps are perceptually uniform and readable with
#: colour-blindness (viridis, cividis).
FIELDS = {
    "radiosity": FieldSpec("rgb", "radiance L = B/pi, W/(m² sr)", None, "radiosity"),
    "importance": FieldSpec("log", "importance, 1/(sr m²)", "viridis", "importance"),
    "direct_importance": FieldSpec("log", "direct importance, 1/(sr m²)", "viridis",
                                   "direct_importance"),
    "error": FieldSpec("log", "error at the sensor, W/(m² sr)", "cividis", "error"),
    "error_share": FieldSpec("share", "share of the total link error, largest first",
                             "cividis_r", "error"),
    "level": FieldSpec("level", "level", "viridis", "level"),
    "area": FieldSpec("log", "element area, m²", "cividis", "area"),
    "irradiance": FieldSpec("log", "irradiance, W/m²", "viridis", "irradiance"),
}


# --------------------------------------------------------------------------- smooth display

def _polygons(mesh):
    """Offsets (n+1,) and connectivity of the polygon cells of a PolyData, int64."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    polys = mesh.GetPolys()
    offsets = vtk_to_numpy(polys.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(polys.GetConnectivityArray()).astype(np.int64)
    return offsets, conn


def _newell(points, conn, nxt, cell_of, n_cells):
    """Unit normals (n, 3) and twice the areas (n,) of polygons, by Newell's method."""
    newell = np.cross(points[conn], points[conn[nxt]])
    normal = np.stack([np.bincount(cell_of, newell[:, c], minlength=n_cells) for c in range(3)],
                      axis=1)
    double_area = np.linalg.norm(normal, axis=1)
    return normal / np.maximum(double_area, 1e-300)[:, None], double_area


def cell_normals(mesh):
    """Unit normals (n, 3) of the polygon cells, by the right-hand rule on their vertex order."""
    offsets, conn = _polygons(mesh)
    n_cells = len(offsets) - 1
    sizes = np.diff(offsets)
    nxt = np.arange(len(conn)) + 1
    nxt[offsets[1:] - 1] = offsets[:-1]
    cell_of = np.repeat(np.arange(n_cells), sizes)
    return _newell(np.asarray(mesh.points, float), conn, nxt, cell_of, n_cells)[0]


def subset(mesh, cells):
    """The polygon cells ``cells`` of a PolyData as a new PolyData (same points, arrays kept)."""
    import pyvista as pv

    offsets, conn = _polygons(mesh)
    cells = np.asarray(cells, np.int64)
    sizes = np.diff(offsets)[cells]
    index = np.concatenate([np.arange(offsets[c], offsets[c + 1]) for c in cells]) if len(cells) \
        else np.zeros(0, np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    faces = np.insert(conn[index], starts, sizes) if len(cells) else np.zeros(0, np.int64)
    part = pv.PolyData(np.asarray(mesh.points), faces=faces)
    for name in mesh.cell_data:
        part.cell_data[name] = np.asarray(mesh.cell_data[name])[cells]
    return part


def front_edges(mesh, eye):
    """Edges (lines) of the cells whose front faces ``eye``: the others are culled."""
    centres = np.asarray(mesh.cell_centers().points, float)
    front = np.einsum("ij,ij->i", np.asarray(eye, float) - centres, cell_normals(mesh)) > 0
    return subset(mesh, np.flatnonzero(front)).extract_all_edges()


def _components(n, i, j):
    """Connected components of n nodes joined by the pairs (i, j): (n,) int64 labels."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def conforming_triangulation(mesh, crease_angle=30.0):
    """A crack-free triangle mesh of a leaf mesh with T-vertices, and its interpolation weights.

    Coincident points are merged; every merged point lying inside an edge of a
    neighbouring larger polygon (a hanging node) is inserted into that polygon's
    boundary; each polygon is then split into a fan of triangles from its
    centroid, so that neighbouring leaves share every edge. Vertices are
    duplicated per smoothing group (cells of one surface joined across edges
    whose normals differ by less than ``crease_angle``), so values do not bleed
    across surfaces or around the corners of a box.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Convex polygon cells (a solution.vtp); optional cell arrays ``surface``
        (smoothing never crosses surfaces) and ``area`` (m², the weights; computed
        if missing).
    crease_angle : float, degrees

    Returns
    -------
    triangles : pyvista.PolyData
        Triangles with the orientation of their cells; cell array ``cell`` (the
        polygon each came from) and point array ``point_id`` (the merged geometric
        point, equal for the copies of one point in different groups; centroids
        get ids after the merged points).
    weights : scipy.sparse.csr_matrix, (n_points, n_cells)
        ``weights @ cell_values`` are the vertex values: the area-weighted mean of
        the group's cells that have the vertex on their boundary; a centroid gets
        the mean of its polygon's corners.

    Examples
    --------
    >>> import pyvista as pv
    >>> big = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    >>> small = [[[1 + x, y, 0], [1.5 + x, y, 0], [1.5 + x, y + .5, 0], [1 + x, y + .5, 0]]
    ...          for x in (0, .5) for y in (0, .5)]
    >>> pts = np.array([big] + small, float).reshape(-1, 3)
    >>> mesh = pv.PolyData(pts, faces=np.hstack([[4, *range(4 * k, 4 * k + 4)] for k in range(5)]))
    >>> tri, w = conforming_triangulation(mesh)
    >>> tri.n_cells   # 5 for the big square (one hanging node), 4 for each small one
    21
    """
    import pyvista as pv
    from scipy.sparse import coo_matrix, csr_matrix, diags, vstack
    from scipy.spatial import cKDTree

    offsets, conn = _polygons(mesh)
    n_cells = len(offsets) - 1
    sizes = np.diff(offsets)
    cell_of = np.repeat(np.arange(n_cells), sizes)
    points = np.asarray(mesh.points, dtype=np.float64)
    tol = 1e-6 * max(float(mesh.length), 1e-300)

    # 1. merge coincident points
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    pid = _components(len(points), pairs[:, 0], pairs[:, 1])
    n_merged = int(pid.max()) + 1 if len(pid) else 0
    count = np.bincount(pid, minlength=n_merged)
    merged = np.stack([np.bincount(pid, points[:, c], minlength=n_merged) for c in range(3)],
                      axis=1) / np.maximum(count, 1)[:, None]
    corner = pid[conn]

    # 2. the edges of every polygon, in order: corner k -> corner k + 1
    pos = np.arange(len(conn))
    nxt = pos + 1
    nxt[offsets[1:] - 1] = offsets[:-1]
    a, b = corner, corner[nxt]
    pa, pb = merged[a], merged[b]
    d = pb - pa
    length2 = np.einsum("ij,ij->i", d, d)

    # 3. hanging nodes: merged points strictly inside an edge
    tree = cKDTree(merged)
    near = tree.query_ball_point((pa + pb) / 2, np.sqrt(length2) / 2 + tol, return_sorted=False)
    counts = np.fromiter((len(h) for h in near), np.int64, len(near))
    edge = np.repeat(pos, counts)
    cand = (np.concatenate([np.asarray(h, np.int64) for h in near]) if counts.sum()
            else np.zeros(0, np.int64))
    rel = merged[cand] - pa[edge]
    t = np.einsum("ij,ij->i", rel, d[edge]) / np.maximum(length2[edge], 1e-300)
    off_line = np.linalg.norm(rel - t[:, None] * d[edge], axis=1)
    keep = (cand != a[edge]) & (cand != b[edge]) & (off_line < tol) & (t > 1e-9) & (t < 1 - 1e-9)
    edge, cand, t = edge[keep], cand[keep], t[keep]

    # 4. each polygon's boundary ring: its corners with the hanging nodes of each edge, in order
    ring_edge = np.concatenate([pos, edge])
    ring_t = np.concatenate([np.zeros(len(pos)), t])
    ring_pt = np.concatenate([corner, cand])
    is_corner = np.concatenate([np.ones(len(pos), bool), np.zeros(len(edge), bool)])
    order = np.lexsort((ring_t, ring_edge))
    ring_pt, is_corner = ring_pt[order], is_corner[order]
    ring_cell = cell_of[ring_edge[order]]
    ring_off = np.concatenate([[0], np.cumsum(np.bincount(ring_cell, minlength=n_cells))])
    r_nxt = np.arange(len(ring_pt)) + 1
    r_nxt[ring_off[1:] - 1] = ring_off[:-1]

    # 5. smoothing groups: cells of one surface sharing a point, normals within the crease angle
    normal, double_area = _newell(points, conn, nxt, cell_of, n_cells)
    surface = (np.asarray(mesh.cell_data["surface"], np.int64) if "surface" in mesh.cell_data
               else np.zeros(n_cells, np.int64))
    area = (np.asarray(mesh.cell_data["area"], np.float64) if "area" in mesh.cell_data
            else double_area / 2)
    incidence = csr_matrix((np.ones(len(ring_pt)), (ring_cell, ring_pt)),
                           shape=(n_cells, n_merged))
    incidence.data[:] = 1.0
    share = (incidence @ incidence.T).tocoo()
    i, j = share.row, share.col
    join = ((i < j) & (surface[i] == surface[j])
            & (np.einsum("ij,ij->i", normal[i], normal[j]) >= np.cos(np.radians(crease_angle))))
    group = _components(n_cells, i[join], j[join])

    # 6. vertices: one per (merged point, group), valued by the group's cells around it
    n_group = int(group.max()) + 1 if n_cells else 1
    key = ring_pt * n_group + group[ring_cell]
    unique, vid = np.unique(key, return_inverse=True)
    n_v = len(unique)
    weights = coo_matrix((area[ring_cell], (vid, ring_cell)), shape=(n_v, n_cells)).tocsr()
    weights = diags(1.0 / np.maximum(np.asarray(weights.sum(axis=1)).ravel(), 1e-300)) @ weights
    at = ring_cell[is_corner]
    corners = coo_matrix((1.0 / sizes[at], (at, vid[is_corner])), shape=(n_cells, n_v)).tocsr()
    weights = vstack([weights, corners @ weights]).tocsr()
    centroid = np.stack([np.bincount(cell_of, points[conn, c], minlength=n_cells)
                         for c in range(3)], axis=1) / np.maximum(sizes, 1)[:, None]
    out_points = np.vstack([merged[unique // n_group], centroid])
    tris = np.column_stack([np.full(len(ring_pt), 3), n_v + ring_cell, vid, vid[r_nxt]])
    triangles = pv.PolyData(out_points, faces=tris.ravel())
    triangles.cell_data["cell"] = ring_cell
    triangles.point_data["point_id"] = np.concatenate([unique // n_group,
                                                       n_merged + np.arange(n_cells)])
    return triangles, weights


# --------------------------------------------------------------------------- overlays

def _same_view(a, b):
    """Whether two cameras share their eye and target (the view camera and a source)."""
    return (np.allclose(a.eye, b.eye, rtol=0, atol=1e-12)
            and np.allclose(a.target, b.target, rtol=0, atol=1e-12))


def _object_outline(mesh, names, surfaces):
    """Outline of the cells of the named surfaces: boundary and crease edges, or None."""
    ids = [names.index(s) for s in surfaces if s in names]
    if not ids or "surface" not in mesh.cell_data:
        return None
    cells = np.flatnonzero(np.isin(mesh.cell_data["surface"], ids))
    if len(cells) == 0:
        return None
    triangles, _ = conforming_triangulation(subset(mesh, cells))
    # vertices are duplicated per smoothing group: group borders are boundary edges
    return triangles.extract_feature_edges(boundary_edges=True, feature_edges=False,
                                           manifold_edges=False, non_manifold_edges=False)


def _lines_mesh(lines):
    """Line segments (``solver.overlays.Lines``) as one PolyData of two-point lines."""
    import pyvista as pv

    start = np.cumsum([0] + [len(part.points) for part in lines[:-1]])
    segments = np.concatenate([part.segments + k for part, k in zip(lines, start)])
    return pv.PolyData(np.concatenate([part.points for part in lines]),
                       lines=np.column_stack([np.full(len(segments), 2), segments]).ravel())


def overlay_mesh(result, overlay, view=None):
    """An importance source's overlay (``solver.overlays.Overlay``) as lines, or None.

    Parameters
    ----------
    result : Result
        Its mesh, for the outlines of named surfaces.
    overlay : solver.overlays.Overlay
    view : Camera, optional
        The camera the picture is seen from: the frustum of a camera at its
        eye and target is left out.

    Returns
    -------
    pyvista.PolyData or None
        None when nothing is left to draw.
    """
    import pyvista as pv

    lines = [part for part in overlay.lines
             if part.camera is None or view is None or not _same_view(view, part.camera)]
    parts = [_lines_mesh(lines)] if lines else []
    outline = _object_outline(result.mesh, result.surface_names, overlay.surfaces)
    if outline is not None and outline.n_cells:
        parts.append(outline)
    return None if not parts else parts[0] if len(parts) == 1 else pv.merge(parts)


def overlay_meshes(result, view=None):
    """What ``add_overlays`` draws: (source name, kind, colour, lines) per overlay.

    Each source describes its overlay (``ImportanceSource.overlay``), scaled
    to the size of the scene: cameras are frusta (never the viewing camera's
    own), a camera path the curve through its frames' eyes with a few small
    frusta, a view volume its box and its cone axis as a line arrow, an object
    its outline.

    Returns
    -------
    list of (str, str, str, pyvista.PolyData)
        Kind is the source's ``kind`` ("camera", "path", "volume", "object").
    """
    size = max(float(result.mesh.length), 1e-9)
    shown = []
    for src in result.sources:
        overlay = src.overlay(size)
        mesh = None if overlay is None else overlay_mesh(result, overlay, view)
        if mesh is not None:
            shown.append((src.name, src.kind, OVERLAY_COLORS[overlay.shape], mesh))
    return shown


def add_overlays(plotter, result, view=None, line_width=1):
    """Draw the result's importance sources into the plotter's active renderer.

    Parameters
    ----------
    plotter : pyvista.Plotter
    result : Result
    view : Camera, optional
        The camera the picture is seen from: its own frustum (and a path frame's
        own frustum) is not drawn.
    line_width : float, pixels

    Returns
    -------
    list of str
        The names of the sources drawn.
    """
    drawn = []
    for name, _, colour, lines in overlay_meshes(result, view):
        plotter.add_mesh(lines, color=colour, lighting=False, line_width=line_width,
                         reset_camera=False, pickable=False)
        drawn.append(name)
    return drawn


def top_links(result, count):
    """The ``count`` links of largest error at the sensor, as lines; None without links.vtp.

    Parameters
    ----------
    result : Result
    count : int

    Returns
    -------
    pyvista.PolyData or None
        Lines from receiver to source centre, with the cell arrays of links.vtp.
    """
    if result.links is None or "error" not in result.links.cell_data:
        return None
    import pyvista as pv

    error = np.asarray(result.links.cell_data["error"], float)
    order = np.argsort(np.where(np.isfinite(error), error, -np.inf))[::-1][:count]
    order = order[error[order] > 0]
    if len(order) == 0:
        return None
    # links.vtp: one two-point line per link
    ends = np.asarray(result.links.lines).reshape(-1, 3)[order, 1:]
    k = np.arange(len(order))
    lines = pv.PolyData(np.asarray(result.links.points)[ends.ravel()],
                        lines=np.column_stack([np.full(len(k), 2), 2 * k, 2 * k + 1]).ravel())
    for name in result.links.cell_data:
        lines.cell_data[name] = np.asarray(result.links.cell_data[name])[order]
    return lines


def error_bands(error):
    """Each cell's band of the total link error: 0 for the cells carrying its first half.

    The cells are ranked by error, largest first; a cell is in band k when the
    cells ranked before it carry less than ``ERROR_SHARES[k]`` of the total
    (bands 0-3: the top 50%, the next 40%, the next 9%, the last 1%).

    Parameters
    ----------
    error : (n,) float64, W/(m² sr)

    Returns
    -------
    (n,) float64
        0-3, NaN where the error is 0 (or not finite).

    Examples
    --------
    >>> error_bands(np.array([6.0, 3.0, 0.9, 0.1, 0.0])).tolist()
    [0.0, 1.0, 2.0, 3.0, nan]
    """
    error = np.asarray(error, dtype=np.float64)
    positive = np.isfinite(error) & (error > 0)
    values = np.where(positive, error, 0.0)
    order = np.argsort(-values, kind="stable")
    before = np.cumsum(values[order]) - values[order]
    bands = np.full(len(error), np.nan)
    bands[order] = np.searchsorted(ERROR_SHARES, before / max(values.sum(), 1e-300),
                                   side="right")
    bands[~positive] = np.nan
    return bands


# --------------------------------------------------------------------------- cameras

def camera_names(result):
    """The names ``plot(camera=...)`` accepts, by source: a camera's name, the first and
    last of a path's frames (``ImportanceSource.cameras``)."""
    names = []
    for src in result.sources:
        cams = list(src.cameras())
        names += cams if len(cams) < 2 else [f"{cams[0]}..{cams[-1]}"]
    return names


def find_camera(result, camera):
    """The Camera to view from: None (first camera or isometric), a name, or a Camera.

    A name is one of a source's cameras (``ImportanceSource.cameras``): a
    camera's own, or ``PATH[i]`` for frame i of a camera path.

    Returns
    -------
    Camera or None
        None for the isometric view of the whole scene.

    Raises
    ------
    ResultError
        An unknown name; the message lists the available ones.
    """
    if camera is None:
        return next((s for s in result.sources if s.makes_image), None)
    if isinstance(camera, Camera):
        return camera
    if not isinstance(camera, str):
        raise TypeError(f"camera must be a name, a Camera or None, not {type(camera).__name__}")
    # the views (solver.views) are cameras the solver gathered images at, too
    for src in [*result.sources, *result.views]:
        cams = src.cameras()
        if camera in cams:
            return cams[camera]
    if camera == "isometric":
        return None
    available = ", ".join(camera_names(result) + ["isometric"])
    raise ResultError(f"no camera named {camera!r} in {_where(result)} (available: {available})")


def _rotate(v, axis, degrees):
    """``v`` rotated about the unit ``axis`` by ``degrees`` (Rodrigues)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1 - c)


def overview_direction(result):
    """View vector (focal point to eye) and up of the outside view of ``plot(camera="isometric")``.

    From behind and above the first camera (or the first frame of a path): its
    backward direction turned 40 degrees about its up and raised 30 degrees, with
    its up; without cameras the isometric (1, 1, 1) with +z up.
    """
    # the sources that are a camera come first, then those that offer frames
    cams = [next(iter(s.cameras().values())) for s in
            sorted(result.sources, key=lambda s: not s.makes_image) if s.cameras()]
    if not cams:
        return np.array([1.0, 1.0, 1.0]) / np.sqrt(3), np.array([0.0, 0.0, 1.0])
    _, forward, _, up = camera_frame(cams[0])
    turned = _rotate(-forward, up, 40.0)
    view = np.cos(np.radians(30)) * turned + np.sin(np.radians(30)) * up
    return view / np.linalg.norm(view), up


def set_view(plotter, camera, result=None):
    """Point the active renderer's camera.

    Parameters
    ----------
    plotter : pyvista.Plotter
    camera : Camera or None
        A Camera's pose and vertical fov; None: the outside view of
        ``overview_direction(result)``, fitted to everything drawn.
    result : Result, optional
        For the outside view.
    """
    if camera is None:
        if result is None:
            plotter.view_isometric()
        else:
            view, up = overview_direction(result)
            plotter.view_vector(view, viewup=up)
        plotter.reset_camera()
    else:
        plotter.camera_position = [tuple(map(float, camera.eye)), tuple(map(float, camera.target)),
                                   tuple(map(float, camera.up))]
        plotter.camera.view_angle = float(camera.fov)
        plotter.camera.OrthogonalizeViewUp()
    fit_clipping(plotter.renderer, camera)


def fit_clipping(renderer, camera=None):
    """Fit the renderer's clipping range to what is drawn, and keep a Camera's near plane.

    Parameters
    ----------
    renderer : pyvista.Renderer
    camera : Camera or None
        Its ``near`` (m), when above what VTK would choose, clips away what
        lies closer to the eye, as the solver's pixel rays do (an eye set
        just behind a wall still sees the room).
    """
    renderer.reset_camera_clipping_range()
    near = 0.0 if camera is None else float(camera.near)
    lo, hi = renderer.camera.clipping_range
    if near > lo:
        renderer.camera.clipping_range = (near, max(hi, 2.0 * near))


# --------------------------------------------------------------------------- plot

def _where(result):
    return str(result.folder) if result.folder is not None else "the solution"


def _display_available():
    """Whether an on-screen window can be opened (no DISPLAY on Linux: no)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def new_plotter(size=(800, 800), shape=(1, 1), off_screen=None, background="white",
                row_weights=None):
    """A Plotter, off screen when asked, or by default when ``pyvista.OFF_SCREEN`` is set
    or there is no display.

    Parameters
    ----------
    size : (int, int)
        Window width and height, pixels.
    shape : (int, int)
        Subplot rows and columns.
    off_screen : bool, optional
    background : color
    row_weights : sequence of float, optional
        Relative heights of the subplot rows.

    Returns
    -------
    pyvista.Plotter
    """
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkObject

    if off_screen is None:
        off_screen = bool(pv.OFF_SCREEN) or not _display_available()
    shown = vtkObject.GetGlobalWarningDisplay()
    if off_screen:
        # pyvista's first Plotter probes for an X server and VTK prints "bad X server
        # connection" on stderr when there is none; off screen (EGL) it does not matter
        vtkObject.GlobalWarningDisplayOff()
    try:
        plotter = pv.Plotter(off_screen=off_screen, window_size=tuple(int(s) for s in size),
                             shape=shape, border=False, row_weights=row_weights)
    finally:
        vtkObject.SetGlobalWarningDisplay(shown)
    plotter.set_background(background)  # every renderer's
    return plotter


def _text_color(plotter):
    """Black on a light background, white on a dark one."""
    rgb = np.asarray(plotter.renderer.background_color.float_rgb)
    return "black" if rgb @ LUMINANCE > 0.5 else "white"


def field_values(result, field):
    """The cell values a field is drawn from: (n, 3) radiance for radiosity, else (n,).

    ``error_share`` gives each cell's band of the total link error (``error_bands``).

    Raises
    ------
    ResultError
        An unknown field, or one the result does not have.
    """
    if field not in FIELDS:
        raise ResultError(f"unknown field {field!r} (choose one of {', '.join(FIELDS)})")
    spec = FIELDS[field]
    if spec.array not in result.mesh.cell_data:
        hint = (" (solve with --method importance and an importance source)"
                if spec.array in ("importance", "direct_importance", "error") else "")
        raise ResultError(f"{_where(result)} has no {field!r} field{hint}")
    values = cell_values(result.mesh, spec.array)
    if spec.kind == "rgb":
        values = values.reshape(len(values), -1) / np.pi
        return np.repeat(values, 3, axis=1) if values.shape[1] == 1 else values
    values = values.mean(axis=1) if values.ndim > 1 else values
    return error_bands(values) if spec.kind == "share" else values


def check_exposure(exposure):
    """``exposure`` as a float; ResultError unless it is positive and finite."""
    exposure = float(exposure)
    if not np.isfinite(exposure) or exposure <= 0:
        raise ResultError(f"exposure must be a positive number, not {exposure}")
    return exposure


def result_exposure(result, exposure=None):
    """The exposure a leaf picture of ``result`` uses: ``exposure`` or ``auto_exposure``."""
    if exposure is not None:
        return check_exposure(exposure)
    mesh = result.mesh
    return auto_exposure(field_values(result, "radiosity"), cell_values(mesh, "emission"),
                         cell_values(mesh, "area"))


def log_clim(values):
    """Colour limits from the positive finite values (a decade if there are none)."""
    positive = values[np.isfinite(values) & (values > 0)]
    if len(positive) == 0:
        return 1.0, 10.0
    lo, hi = float(positive.min()), float(positive.max())
    if hi <= lo * (1 + 1e-9):
        lo, hi = lo / np.sqrt(10), hi * np.sqrt(10)
    return lo, hi


def field_clim(field, values):
    """The colour limits of a colour-mapped field: (lo, hi), None for radiance.

    Log fields span their positive values; ``level`` and ``error_share`` put
    each whole number in the middle of one colour.
    """
    kind = FIELDS[field].kind
    if kind == "log":
        return log_clim(values)
    if kind == "share":
        return -0.5, len(ERROR_SHARES) + 0.5
    if kind == "level":
        return float(np.floor(np.nanmin(values))) - 0.5, float(np.ceil(np.nanmax(values))) + 0.5
    return None


def _custom_labels(plotter, title, values):
    """Put the labels of the scalar bar ``title`` at ``values``."""
    from vtkmodules.vtkCommonCore import vtkDoubleArray

    bar = plotter.scalar_bars[title]
    labels = vtkDoubleArray()
    for value in values:
        labels.InsertNextValue(float(value))
    bar.SetUseCustomLabels(True)
    bar.SetCustomLabels(labels)


def _scalar_bar_args(plotter, spec):
    """A horizontal scalar bar along the bottom, its fonts scaled to the window."""
    width, height = (np.asarray(plotter.window_size) / np.asarray(plotter.shape)[::-1])
    return dict(title=spec.title, color=_text_color(plotter), vertical=False, fmt="%.2g",
                position_x=0.15, position_y=0.02, width=0.7, height=0.15,
                n_labels=3 if width < 400 else 5,
                title_font_size=int(np.clip(round(height / 20), 8, 24)),
                label_font_size=int(np.clip(round(height / 23), 7, 20)))


def _add_field(plotter, shown, data, field, values, gain, scalar_bar):
    """Add the field's actor: tone-mapped RGB, or a colour map with its limits."""
    spec = FIELDS[field]
    style = dict(lighting=False, culling="back", reset_camera=False)
    if spec.kind == "rgb":
        data["display_rgb"] = tone_map(values, gain)
        return plotter.add_mesh(shown, scalars="display_rgb", rgb=True, **style)
    clim = field_clim(field, values)
    bar = _scalar_bar_args(plotter, spec)
    if spec.kind == "log":
        data[field] = np.where(values > 0, values, np.nan)
        return plotter.add_mesh(shown, scalars=field, log_scale=True, clim=clim, cmap=spec.cmap,
                                nan_color=ZERO_COLOR, scalar_bar_args=bar,
                                show_scalar_bar=scalar_bar, **style)
    # level and error bands: whole numbers, one colour each
    data[field] = values
    count = int(round(clim[1] - clim[0]))
    actor = plotter.add_mesh(shown, scalars=field, clim=clim, cmap=spec.cmap, n_colors=count,
                             nan_color=ZERO_COLOR, scalar_bar_args=dict(bar, fmt="%.0f"),
                             show_scalar_bar=scalar_bar, **style)
    if scalar_bar:
        # one label at the middle of each colour (every other one past 9)
        lo = int(clim[0] + 0.5)
        _custom_labels(plotter, spec.title, range(lo, lo + count, 1 if count <= 9 else 2))
    return actor


def plot(result_or_folder_or_solution, field="radiosity", camera=None, size=(800, 800),
         edges=False, smooth=None, overlays=True, exposure=None, plotter=None, title=None,
         scalar_bar=True, off_screen=None):
    """Draw one field of a solution's leaves in 3D.

    Parameters
    ----------
    result_or_folder_or_solution : Result, str, os.PathLike or solver.Solution
        A loaded result, a folder written by ``hradviz solve``, or a solution in memory.
    field : str
        A key of ``FIELDS``. ``radiosity`` is shown as tone-mapped radiance B / pi
        (``hradviz.tonemap``, lighting off). ``importance`` (1/(sr m²), channel
        mean), ``direct_importance``, ``error`` (W/(m² sr) at the sensor),
        ``area`` (m²) and ``irradiance`` (W/m², channel mean) on a log colour
        scale, zeros in grey; ``level`` one colour per level; ``error_share``
        the bands of ``error_bands``.
    camera : str or Camera, optional
        Name of a Camera importance source of the result, ``"PATH[i]"`` (frame i
        of a camera path), ``"isometric"`` (an outside view fitted to the whole
        scene and its overlays: from behind and above the first camera, or along
        (1, 1, 1) with +z up when there is none), or a Camera. None: the first
        Camera source if any, else ``"isometric"``. Position, focal point, up and
        vertical view angle are the camera's.
    size : (int, int)
        Window width and height, pixels (ignored with ``plotter``).
    edges : bool
        Draw the element mesh in thin dark lines.
    smooth : bool, optional
        Interpolate cell values to the vertices of a conforming triangulation
        (``conforming_triangulation``: no cracks at T-vertices, no bleeding across
        surfaces); False shows the exact constant elements. Default: smooth for
        radiance, flat for the other fields (``error_share`` is always flat).
    overlays : bool
        Draw the importance sources (``add_overlays``); never the viewing camera's
        own frustum.
    exposure : float, optional, m² sr / W
        Radiance times exposure is the value the tone curve takes
        (``hradviz.tonemap``). Default: the area-weighted 99th percentile of the
        luminance of non-emitting cells maps to ``tonemap.KEY``.
    plotter : pyvista.Plotter, optional
        Draw into its active renderer (e.g. a subplot) instead of a new plotter.
    title : str, optional
        Text at the top edge (over the view: pictures for print put it in a
        margin, ``hradviz.figures``).
    scalar_bar : bool
        Draw the colour bar into the view.
    off_screen : bool, optional
        For a new plotter, as ``new_plotter`` takes it.

    Returns
    -------
    pyvista.Plotter
        Call ``screenshot`` or ``show``.

    Raises
    ------
    ResultError
        An unreadable result folder, an unknown or missing field, an unknown camera.

    Examples
    --------
    >>> import hradviz
    >>> p = hradviz.plot("out/cornell", field="importance", size=(400, 400))  # doctest: +SKIP
    >>> p.screenshot("importance.png")                                       # doctest: +SKIP
    """
    result = as_result(result_or_folder_or_solution)
    spec = FIELDS.get(field)
    values = field_values(result, field)
    view = find_camera(result, camera)
    gain = result_exposure(result, exposure) if spec.kind == "rgb" else None
    if plotter is None:
        plotter = new_plotter(size, off_screen=off_screen)
    mesh = result.mesh
    smooth = spec.kind == "rgb" if smooth is None else smooth
    # bands are whole numbers: interpolating them would invent bands between
    if smooth and spec.kind != "share":
        shown, weights = conforming_triangulation(mesh)
        values = weights @ values
        data = shown.point_data
    else:
        shown = mesh.copy(deep=False)
        shown.clear_data()
        data = shown.cell_data
    actor = _add_field(plotter, shown, data, field, values, gain, scalar_bar)
    # lines drawn on the cells (edges, outlines) win the depth test against them
    actor.mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(2, 8)
    if overlays:
        add_overlays(plotter, result, view)
    if title:
        height = plotter.window_size[1] / plotter.shape[0]
        text = plotter.add_text(title, position=(0.5, 0.985), viewport=True,
                                font_size=int(np.clip(round(height / 40), 5, 24)),
                                color=_text_color(plotter))
        text.prop.justification_horizontal = "center"
        text.prop.justification_vertical = "top"
    set_view(plotter, view, result)
    if edges:
        # the leaves' own edges as lines, of the cells not culled from this viewpoint
        # (VTK's show_edges would also hint at the diagonal each quad is rasterised with)
        plotter.add_mesh(front_edges(mesh, plotter.camera.position), color=EDGE_COLOR,
                         line_width=1, lighting=False, reset_camera=False, pickable=False)
    return plotter
