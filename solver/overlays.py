"""What a picture draws for an importance source, as plain geometry: lines and outlines.

Each source type says how it is drawn (``ImportanceSource.overlay``): line
segments in metres (a camera's frustum, a path's curve, a volume's box and
cone axis) or the names of the surfaces whose outline is drawn (an object).
The pictures (``hradviz.plotting``) turn an ``Overlay`` into meshes without
knowing the source's type; nothing here draws.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The shapes an overlay has; a picture gives each its own colour.
SHAPES = ("frusta", "box", "outline")


@dataclass(frozen=True)
class Lines:
    """Line segments between points.

    Attributes
    ----------
    points : (p, 3) float64, m
    segments : (s, 2) int64
        Indices into ``points``: each row is one segment.
    camera : Camera or None
        The camera these lines are the frustum of: a picture seen from that
        camera leaves them out (it would look at its own pyramid).
    """

    points: np.ndarray
    segments: np.ndarray
    camera: object = None


@dataclass(frozen=True)
class Overlay:
    """How a picture draws one importance source.

    Attributes
    ----------
    shape : {"frusta", "box", "outline"}
        What it shows (``SHAPES``): views, a region of space, surfaces.
    lines : tuple of Lines
    surfaces : tuple of str
        Surfaces whose outline on the picture's mesh is drawn too.
    """

    shape: str
    lines: tuple = ()
    surfaces: tuple = ()


def polyline(points, camera=None):
    """The curve through ``points`` (k, 3) float64, m, in order, as k - 1 segments.

    Examples
    --------
    >>> polyline(np.eye(3)).segments.tolist()
    [[0, 1], [1, 2]]
    """
    k = len(points)
    return Lines(np.asarray(points, float), np.column_stack([np.arange(k - 1), np.arange(1, k)]),
                 camera)


def box_lines(lo, hi):
    """The 12 edges of the axis-aligned box [lo, hi], corners (3,) float64, m.

    Examples
    --------
    >>> box_lines(np.zeros(3), np.ones(3)).segments.shape
    (12, 2)
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    # corner i + 2 j + 4 k takes x from (lo, hi)[i], y from [j], z from [k]
    i, j, k = np.unravel_index(np.arange(8), (2, 2, 2), order="F")
    corners = np.column_stack([np.where(i, hi[0], lo[0]), np.where(j, hi[1], lo[1]),
                               np.where(k, hi[2], lo[2])])
    segments = np.array([(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
                         (0, 4), (1, 5), (2, 6), (3, 7)])
    return Lines(corners, segments)


def arrow_lines(start, direction, length):
    """A line arrow: a shaft of ``length`` (m) from ``start`` (3,) along the unit
    ``direction`` (3,), and a two-stroke head a quarter of it long."""
    side = np.cross(direction, [0.0, 0.0, 1.0] if abs(direction[2]) < 0.9 else [1.0, 0, 0])
    side /= np.linalg.norm(side)
    tip = start + length * direction
    back = tip - 0.25 * length * direction
    points = np.array([start, tip, back + 0.12 * length * side, back - 0.12 * length * side])
    return Lines(points, np.array([(0, 1), (1, 2), (1, 3)]))
