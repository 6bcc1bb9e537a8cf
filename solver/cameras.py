"""Cameras: the pinhole camera and the camera path as importance sources, their frame and
pixel rays, and the cameras of a path.

The sensors (``importance_sources``), the path tracer and the plotting all
take a camera's basis from ``camera_frame``, so the picture, the frustum
drawn (``frustum``) and the importance rays agree.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .overlays import Lines, Overlay, polyline
from .sources import ImportanceSource

#: A camera's frustum is drawn this share of the scene's size long; a path's smaller ones, at
#: ``PATH_FRUSTA`` of its frames (the first, the middle, the last), so the curve stays visible.
FRUSTUM_LENGTH, PATH_FRUSTUM_LENGTH = 0.25, 0.08
PATH_FRUSTA = 3


@dataclass(frozen=True)
class Camera(ImportanceSource):
    """A pinhole camera; pixel (0, 0) is the top left, aspect = width / height.

    ``near`` (m) is the distance of the near clipping plane, as in OpenGL:
    what lies closer to the eye along the view direction is not seen (a view
    set up with an eye just behind a wall, as RenderPark's office view is).
    As an importance source it senses through its pixel
    rays, which also make its image.
    """

    name: str
    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float
    resolution: tuple[int, int]
    near: float = 0.0

    kind: ClassVar[str] = "camera"
    label: ClassVar[str] = "camera"
    seen_field: ClassVar[str] = "target"
    makes_image: ClassVar[bool] = True

    def ray_budget(self, subpixels):
        """Its pixels, one frame (``ImportanceSource.ray_budget``)."""
        pixels = self.resolution[0] * self.resolution[1]
        return pixels, pixels * subpixels ** 2, 1, "pixels", "resolution"

    def sense(self, scene, trace, rng, pixel_rays):
        """Its one frame: ``trace`` of its pixel rays."""
        return [trace(*pixel_rays(self))]

    def cameras(self):
        """Itself, by its name (``ImportanceSource.cameras``)."""
        return {self.name: self}

    def overlay(self, size):
        """Its frustum, ``FRUSTUM_LENGTH`` of ``size`` (m) long (``ImportanceSource.overlay``)."""
        return Overlay("frusta", (frustum(self, FRUSTUM_LENGTH * size),))


@dataclass(frozen=True)
class CameraPath(ImportanceSource):
    """Keyframes ``(eye, target)`` interpolated smoothly over ``frames`` frames.

    As an importance source it senses through the pixel rays of every frame's
    camera (``path_cameras``).
    """

    name: str
    eyes: np.ndarray
    targets: np.ndarray
    up: np.ndarray
    fov: float
    resolution: tuple[int, int]
    frames: int

    kind: ClassVar[str] = "path"
    label: ClassVar[str] = "camera path"
    seen_field: ClassVar[str] = "keyframes"

    def ray_budget(self, subpixels):
        """Its pixels in each of its frames (``ImportanceSource.ray_budget``)."""
        pixels = self.resolution[0] * self.resolution[1]
        return pixels, pixels * subpixels ** 2, self.frames, "pixels", "resolution or frames"

    def sense(self, scene, trace, rng, pixel_rays):
        """A frame per camera of the path, in order, traced one camera at a time (memory
        stays at one image of rays)."""
        return [trace(*pixel_rays(camera)) for camera in path_cameras(self)]

    def cameras(self):
        """Its frames' cameras by their names ``NAME[i]`` (``ImportanceSource.cameras``)."""
        return {camera.name: camera for camera in path_cameras(self)}

    def overlay(self, size):
        """The curve through its frames' eyes and ``PATH_FRUSTA`` small frusta
        (``ImportanceSource.overlay``); size in m."""
        cams = path_cameras(self)
        picked = np.unique(np.linspace(0, len(cams) - 1, min(len(cams), PATH_FRUSTA))
                           .round().astype(int))
        lines = [frustum(cams[k], PATH_FRUSTUM_LENGTH * size) for k in picked]
        if len(cams) > 1:
            lines.append(polyline(np.array([c.eye for c in cams])))
        return Overlay("frusta", tuple(lines))


def camera_frame(camera):
    """Eye, unit forward, right and up vectors of a camera.

    Parameters
    ----------
    camera : Camera

    Returns
    -------
    eye, forward, right, up : (3,) float64
        The eye in m; ``right`` = forward x camera.up and ``up`` = right x forward,
        both unit: a right-handed frame looking down ``forward``.
    """
    eye = np.asarray(camera.eye, float)
    forward = np.asarray(camera.target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(camera.up, float))
    right /= np.linalg.norm(right)
    return eye, forward, right, np.cross(right, forward)


def frustum(camera, distance):
    """A camera's view pyramid as lines: eye to the corners of its image at ``distance``.

    Parameters
    ----------
    camera : Camera
    distance : float, m

    Returns
    -------
    overlays.Lines
        The four edges from the eye, the image rectangle, and a small
        triangle on its top edge that shows which way is up; ``camera`` set.

    Examples
    --------
    >>> cam = Camera("c", np.zeros(3), np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), 90.0, (2, 1))
    >>> len(frustum(cam, 1.0).segments)
    11
    """
    eye, forward, right, up = camera_frame(camera)
    width, height = camera.resolution
    hh = np.tan(np.radians(camera.fov) / 2) * distance
    hw = hh * width / height
    centre = eye + distance * forward
    corners = [centre + sx * hw * right + sy * hh * up for sx, sy in
               ((-1, 1), (1, 1), (1, -1), (-1, -1))]
    tick = [centre + hh * up - 0.3 * hw * right, centre + 1.35 * hh * up,
            centre + hh * up + 0.3 * hw * right]
    segments = np.array([(0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (2, 3), (3, 4), (4, 1),
                         (5, 6), (6, 7), (7, 5)])
    return Lines(np.array([eye, *corners, *tick]), segments, camera)


def camera_rays(camera, subpixels=1, jitter=None):
    """Primary rays of a pinhole camera through its pixels, or a grid of cells in each.

    Parameters
    ----------
    camera : Camera
        ``fov`` is the vertical field of view in degrees; aspect = width / height.
    subpixels : int
        Each pixel is cut into a subpixels x subpixels grid of cells, one ray
        each: the rays of a camera of ``subpixels`` times the resolution.
    jitter : (2, ..., H, W) float64 in [0, 1), optional
        Where in each cell its ray passes (x to the right, y down), H and W
        the cells' rows and columns; leading axes give several rays per cell.
        None: through the cell's centre. Uniform jitter in every cell is
        stratified sampling of each pixel's area.

    Returns
    -------
    origins : (N, 3) float64, m
        On the near plane (the eye when ``near`` is 0); N = cells times the
        jitter's leading sizes.
    directions : (N, 3) float64
        Unit directions in row-major cell order, cell (0, 0) top left and
        rows top to bottom, so that per-ray values reshape to (..., H, W);
        the leading axes of ``jitter`` come first.
    """
    width, height = camera.resolution
    W, H = width * subpixels, height * subpixels
    jx, jy = (0.5, 0.5) if jitter is None else jitter
    # rows are the slow index: y varies over rows, x within a row
    u = (np.arange(W) + jx) / W * np.ones((H, 1))
    v = (np.arange(H)[:, None] + jy) / H * np.ones(W)
    return _image_rays(camera, u, v)


def _image_rays(camera, u, v):
    """Rays through points of a camera's image given as shares of its width ``u`` (to the
    right) and height ``v`` (down) from the top left, arrays of one shape: (N, 3) float64
    origins (m) on the near plane and unit directions, in the arrays' order."""
    width, height = camera.resolution
    eye, forward, right, up = camera_frame(camera)
    half = np.tan(np.radians(camera.fov) / 2)
    x = (2 * u - 1) * half * width / height
    y = (1 - 2 * v) * half
    d = forward + x[..., None] * right + y[..., None] * up
    d = d.reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1)[:, None]
    near = camera.near / (d @ forward)
    return eye + near[:, None] * d, d


def pixel_cell_rays(camera, pixels, cells, rng):
    """Rays through a grid of ``cells`` x ``cells`` cells in each of some pixels, each ray
    jittered uniformly in its cell: stratified samples of those pixels' areas.

    Parameters
    ----------
    camera : Camera
    pixels : (p,) int64
        Row-major pixel indices (row * width + column).
    cells : int
    rng : numpy.random.Generator

    Returns
    -------
    origins, directions : (p * cells**2, 3) float64
        As ``camera_rays``: pixel by pixel, each pixel's cells row-major.
    """
    width, height = camera.resolution
    row, col = np.divmod(np.asarray(pixels, np.int64), width)
    k = np.arange(cells)
    jx, jy = rng.random((2, len(row), cells, cells))
    u = (col[:, None, None] + (k + jx) / cells) / width
    v = (row[:, None, None] + (k[:, None] + jy) / cells) / height
    return _image_rays(camera, u, v)


def pixel_means(values, camera, subpixels):
    """Per-pixel means of per-cell values: the box filter over each pixel's cells.

    Parameters
    ----------
    values : (H * W, c) float64
        One value per cell of ``camera_rays(camera, subpixels)``, in its order.
    camera : Camera
    subpixels : int

    Returns
    -------
    (height, width, c) float64
    """
    width, height = camera.resolution
    s = subpixels
    return values.reshape(height, s, width, s, -1).mean(axis=(1, 3))


def pixel_jitter(camera, subpixels, rng):
    """(2, H, W) float64: a uniform place in each cell of ``camera_rays(camera, subpixels)``."""
    width, height = camera.resolution
    return rng.random((2, height * subpixels, width * subpixels))


def cell_rays(camera, subpixels=1, rng=None):
    """``camera_rays`` through its cells, each ray jittered uniformly in its cell by ``rng``.

    Parameters
    ----------
    camera : Camera
    subpixels : int
    rng : numpy.random.Generator, optional
        None, or one cell per pixel: through the cells' centres.

    Returns
    -------
    origins, directions : (N, 3) float64
        As ``camera_rays``.
    """
    jitter = None if rng is None or subpixels == 1 else pixel_jitter(camera, subpixels, rng)
    return camera_rays(camera, subpixels, jitter)


def _hermite(points, s):
    """Catmull-Rom spline through ``points`` (k, 3) at keyframe parameters ``s`` (f,).

    Hermite form with np.gradient tangents (central inside, one-sided at the
    ends, i.e. uniform Catmull-Rom): at integer ``s`` the basis is exactly
    (1, 0, 0, 0) or (0, 0, 1, 0), so keyframes are reproduced bit for bit.
    """
    if len(points) == 1:
        return np.repeat(points, len(s), axis=0)
    tangent = np.gradient(points, axis=0)
    seg = np.minimum(np.floor(s).astype(np.int64), len(points) - 2)
    t = (s - seg)[:, None]
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    return (h00 * points[seg] + h10 * tangent[seg]
            + h01 * points[seg + 1] + h11 * tangent[seg + 1])


def path_cameras(path):
    """The ``frames`` cameras of an animation path.

    Parameters
    ----------
    path : CameraPath
        Keyframe eyes and targets (k, 3) float64, m.

    Returns
    -------
    list of Camera
        Eyes and targets on uniform Catmull-Rom splines through the keyframes,
        frame 0 at the first keyframe and the last frame at the last, frames
        spread evenly in keyframe parameter; named ``f"{path.name}[{i}]"``.
    """
    eyes, targets = np.asarray(path.eyes, float), np.asarray(path.targets, float)
    k, frames = len(eyes), path.frames
    # integer numerator first: frames that fall on a keyframe get an exact integer s
    s = (np.arange(frames) * (k - 1)) / max(frames - 1, 1)
    e, t = _hermite(eyes, s), _hermite(targets, s)
    return [Camera(f"{path.name}[{i}]", e[i], t[i], path.up, path.fov, path.resolution)
            for i in range(frames)]
