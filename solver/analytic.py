"""Analytic scenes with textbook answers (docs/design.md section 4), built in code.

Howell's catalogue values of the form factors, and closed boxes for the
furnace test (B = E / (1 - rho) everywhere).
"""
from __future__ import annotations

import numpy as np

from .scene import Scene
from .scene_loader import make_surface

# Howell, A Catalog of Radiation Heat Transfer Configuration Factors.
F_PARALLEL_SQUARES = 0.19982      # C-11: unit squares, directly opposed, distance 1
F_PERPENDICULAR_SQUARES = 0.20004  # C-14: unit squares sharing an edge at 90 degrees
F_COAXIAL_DISKS = 0.1339           # C-41: r1 = 0.1 to r2 = 0.2 at distance 0.5


def square(z=0.0, facing=1.0):
    """A unit square in the plane z, its front towards ``facing`` * +z: (4, 3) float64, m."""
    sq = np.array([[0, 0, z], [1, 0, z], [1, 1, z], [0, 1, z]], dtype=float)
    return sq if facing > 0 else sq[::-1]


def disk(radius, z, sides, facing=1.0):
    """A regular polygon inscribed in a circle about the z axis: (sides, 3) float64, m."""
    t = 2 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([radius * np.cos(t), radius * np.sin(t), np.full(sides, z)])
    return ring if facing > 0 else ring[::-1]


def parallel_squares(E=1.0, rho=0.5):
    """Emitter at z = 1 facing down (reflectance 0), receiver at z = 0 facing up."""
    return Scene("parallel_squares", (make_surface("emitter", [square(1.0, -1)], 0.0, E),
                                      make_surface("receiver", [square(0.0)], rho)))


def perpendicular_squares(E=1.0, rho=0.5):
    """Receiver in z = 0 facing +z; emitter in x = 0 facing +x; they share the y edge."""
    wall = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], dtype=float)
    return Scene("perpendicular_squares", (make_surface("emitter", [wall], 0.0, E),
                                           make_surface("receiver", [square(0.0)], rho)))


def coaxial_disks(E=1.0, rho=0.5, sides=256):
    """Receiver r = 0.1 at z = 0 facing up; emitter r = 0.2 at z = 0.5 facing down."""
    return Scene("coaxial_disks", (make_surface("emitter", [disk(0.2, 0.5, sides, -1)], 0.0, E),
                                   make_surface("receiver", [disk(0.1, 0.0, sides)], rho)))


def box_faces(lo=(0, 0, 0), hi=(1, 1, 1)):
    """The six faces of an axis-aligned box, fronts facing inwards: (6, 4, 3) float64, m."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return np.array([
        [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0]],
        [[x0, y0, z1], [x0, y1, z1], [x1, y1, z1], [x1, y0, z1]],
        [[x0, y0, z0], [x0, y1, z0], [x0, y1, z1], [x0, y0, z1]],
        [[x1, y0, z0], [x1, y0, z1], [x1, y1, z1], [x1, y1, z0]],
        [[x0, y0, z0], [x0, y0, z1], [x1, y0, z1], [x1, y0, z0]],
        [[x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]]], dtype=float)


def furnace(rho, E=1.0, lo=(0, 0, 0), hi=(1, 1, 1)):
    """A closed box, every face emitting E with reflectance rho: B = E / (1 - rho)."""
    faces = box_faces(lo, hi)
    return Scene("furnace", tuple(make_surface(f"face{k}", [f], rho, E)
                                  for k, f in enumerate(faces)))
