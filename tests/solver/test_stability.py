"""Where radiosity methods fail (docs/design.md section 6): one test, or set, per case.

Each case asserts the physically right behaviour; ``docs/stability.md`` collects
the numbers measured, and the findings not asserted.

1. Adjacent perpendicular walls (the shared-edge singularity).
2. A box resting on, and one cutting through, a floor (light leaks, contact lines).
3. A light 1 mm below the ceiling (and 1 mm from a wall).
4. Reflectance 0.99 (slow convergence, the iteration cap).
5. Slivers and degenerate faces from a meshing step.
6. A 1 cm box in a 100 m hall (float32 ray offsets).
7. A camera that sees nothing, and one that sees only backs.
8. NaN and infinity are hard errors naming the element or the link.
"""
from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pytest
import pyvista as pv

import solver.links
from solver import NonFiniteError, SceneError, analytic, load_scene, make_surface, solve
from solver.form_factors import clip_to_front, point_factors
from solver.geometry import area_normal
from solver.hierarchy import roots_from_scene
from solver.polygons import bounding_diagonal
from solver.prepare import prepare_scene
from solver.scene import Camera, ObjectImportance, Scene
from solver.transport import Transport
from solver.visibility import Occluders

METHODS = ("uniform", "hr", "importance")
ROOM = ("floor", "ceiling", "wall_x0", "wall_x1", "wall_y0", "wall_y1")

# A form-factor sum may exceed 1 by this much (quadrature and ray noise).
SUM_SLACK = 5e-3


# --- Scenes built in code --------------------------------------------------------------


def rect(x0, x1, y0, y1, z, up=True):
    """An axis-aligned rectangle in the plane z facing +z (up) or -z: (4, 3) float64, m."""
    quad = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return quad if up else quad[::-1]


def room(size, rho, E, light, gap, origin=(0.0, 0.0, 0.0)):
    """A closed box room (faces inwards) and a one-sided light ``gap`` below its ceiling.

    ``light`` is (x0, x1, y0, y1) relative to ``origin``; surfaces are named
    ROOM + ("light",), the light facing down with reflectance 0.
    """
    o = np.asarray(origin, float)
    faces = analytic.box_faces(o, o + np.asarray(size, float))
    surfaces = [make_surface(name, [face], rho) for name, face in zip(ROOM, faces)]
    x0, x1, y0, y1 = light
    lamp = rect(x0, x1, y0, y1, size[2] - gap, up=False) + o
    return surfaces + [make_surface("light", [lamp], 0.0, E)]


def outward_box(name, lo, hi, rho=0.5):
    """The six faces of an axis-aligned box, fronts facing outwards."""
    return make_surface(name, [face[::-1] for face in analytic.box_faces(lo, hi)], rho)


def rotated_box(name, centre, half, z0, z1, degrees, rho=0.5):
    """A box rotated about z, faces outwards; and its footprint, (4, 2) counter-clockwise."""
    a = np.radians(degrees)
    turn = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    foot = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * half @ turn.T + centre
    bottom, top = (np.column_stack([foot, np.full(4, z)]) for z in (z0, z1))
    faces = [bottom[::-1], top] + [np.array([bottom[k], bottom[(k + 1) % 4], top[(k + 1) % 4],
                                             top[k]]) for k in range(4)]
    return make_surface(name, faces, rho), foot


def signed_distance(foot, points):
    """Distance (m) of 2D points to a convex polygon's boundary: > 0 inside, < 0 outside."""
    a, b = foot, np.roll(foot, -1, axis=0)
    edge = b - a
    inward = np.column_stack([-edge[:, 1], edge[:, 0]]) / np.linalg.norm(edge, axis=1)[:, None]
    depth = np.einsum("pkj,kj->pk", points[:, None] - a, inward).min(axis=1)
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None] - a, edge) / (edge ** 2).sum(axis=1),
                0, 1)
    nearest = np.linalg.norm(points[:, None] - (a + t[..., None] * edge), axis=2).min(axis=1)
    return np.where(depth > 0, depth, -nearest)


# --- What a solution says, measured independently ----------------------------------------


def surface_index(sol, name):
    return [s.name for s in sol.scene.surfaces].index(name)


def rho_surface(sol):
    return np.array([s.rho for s in sol.scene.surfaces], dtype=float)


def form_factor_sums(sol, source_surface=None):
    """Per leaf: the sum of the F of its links (and its ancestors'), unbalanced.

    With ``source_surface``, only the links whose source lies on that surface:
    the factor to it, so that E times it is the direct irradiance.
    """
    links = sol.links
    if source_surface is not None:
        links = links.take(sol.hierarchy.surface[links.source] == source_surface)
    T = Transport.build(sol.hierarchy, links, rho_surface(sol), normalise=False)
    assert np.array_equal(T.leaves, sol.leaves)
    return T.coverage()


def recomputed_residual(sol):
    """|B - E - bounce(B)| / |E| with the solution's own operator (its links, balanced)."""
    T = sol.transport
    return np.linalg.norm(sol.B - sol.E - T.bounce(sol.B)) / np.linalg.norm(sol.E)


def all_finite(sol):
    arrays = [sol.B, sol.H, sol.coverage, sol.links.F, sol.links.V]
    arrays += [np.asarray(v, float) for v in sol.fields.values()]
    return all(np.isfinite(a).all() for a in arrays)


# --- 1. Adjacent perpendicular walls -----------------------------------------------------

WALLS_RHO, WALLS_E = 0.5, 1.0


@functools.cache
def walls(method, level):
    """Perpendicular unit squares sharing an edge, refined to exactly ``level``.

    hr and importance refine with a tiny tolerance but cannot split below
    4**-level m^2, so that every method ends at the same depth.
    """
    scene = replace(analytic.perpendicular_squares(E=WALLS_E, rho=WALLS_RHO),
                    importance=(ObjectImportance("receiver", ("receiver",)),))
    if method == "uniform":
        return solve(scene, method=method, level=level)
    return solve(scene, method=method, tol=1e-6, min_area=0.999 * 0.25 ** level)


@pytest.mark.parametrize("level", [1, 2, 3])
@pytest.mark.parametrize("method", METHODS)
def test_adjacent_walls_stay_below_the_physical_bound(method, level):
    sol = walls(method, level)
    receiver = sol.surface == surface_index(sol, "receiver")
    assert sol.hierarchy.level[sol.leaves].max() == level
    assert np.isfinite(sol.B).all()
    # the emitter's reflectance is 0 and F <= 1 from any point: B <= rho E
    assert sol.B[receiver].max() <= WALLS_RHO * WALLS_E
    # sharper: the point factor to the wall is at most 1/2 (on the shared edge),
    # so no receiver element can gather more than half the emitter's radiosity
    assert sol.B[receiver].max() <= WALLS_RHO * WALLS_E * 0.5 * (1 + SUM_SLACK)
    F = form_factor_sums(sol)
    assert F.max() <= 1 + SUM_SLACK, f"a leaf's form factors sum to {F.max():.4f}"
    assert F[receiver].max() <= 0.5 * (1 + SUM_SLACK)
    # and the total stays the textbook value (Howell C-14) at every depth
    mean = (sol.area * F)[receiver].sum() / sol.area[receiver].sum()
    assert mean == pytest.approx(analytic.F_PERPENDICULAR_SQUARES, rel=1e-2)


# --- 2. A box resting on the floor, and one cutting through it -----------------------------

FLOOR_LIGHT_E = 10.0


@functools.cache
def box_room(kind):
    """A 4 x 4 x 3 m room, a 1 m^2 ceiling light; a 1 m box turned 30 degrees about z.

    Its footprint crosses the floor's quadtree lines at no level, so floor leaves
    straddle the contact line until refinement resolves it; one side faces the light.
    """
    z0, z1 = (0.0, 1.0) if kind == "resting" else (-0.5, 0.5)
    box, foot = rotated_box("box", (1.3, 1.3), 0.5, z0, z1, 30.0)
    camera = Camera("camera", np.array([3.8, 3.8, 2.5]), np.array([1.3, 1.3, 0.0]),
                    np.array([0.0, 0.0, 1.0]), 50.0, (64, 64))
    surfaces = room((4.0, 4.0, 3.0), 0.5, FLOOR_LIGHT_E, (1.5, 2.5, 1.5, 2.5), 0.01)
    return Scene(kind, tuple(surfaces) + (box,), importance=(camera,)), foot


@functools.cache
def box_room_solution(kind, method):
    scene, _ = box_room(kind)
    # uncut (hover 0): the contact lines' refinement, which a footprint that is not cut into
    # the floor (of more than 4 sides, solver.footprints) still needs; cut, the resting
    # box's footprint is a face of its own (tests/solver/test_footprints.py)
    return solve(scene, method=method, hover=0.0,
                 **({"level": 3} if method == "uniform" else {}))


def floor_measures(kind, method):
    """Per floor leaf: leaf area, vertex distances to the footprint edge, light factor."""
    sol, (_, foot) = box_room_solution(kind, method), box_room(kind)
    floor = sol.surface == surface_index(sol, "floor")
    corners = sol.hierarchy.vertices[sol.leaves[floor]][:, :, :2]
    d = signed_distance(foot, corners.reshape(-1, 2)).reshape(-1, 4)
    centre = signed_distance(foot, sol.hierarchy.centroid[sol.leaves[floor]][:, :2])
    direct = FLOOR_LIGHT_E * form_factor_sums(sol, surface_index(sol, "light"))[floor]
    return sol, floor, d, centre, direct


LEAK_CASES = [("resting", "uniform"), ("resting", "hr"), ("resting", "importance"),
              ("cutting", "hr"), ("cutting", "importance")]


@pytest.mark.parametrize("kind, method", LEAK_CASES)
def test_no_light_leaks_under_a_box_on_the_floor(kind, method):
    sol, floor, d, centre, direct = floor_measures(kind, method)
    under = (d >= -1e-9).all(axis=1)                 # all 4 vertices inside the footprint
    outside = (d <= 1e-9).all(axis=1) & (centre > -0.5)  # just outside it
    assert under.any() and outside.any(), "the scene must have both kinds of leaves"
    lit = direct[outside].mean()
    assert lit > 0
    assert direct[under].max() < 0.01 * lit, "direct light under the box"
    assert sol.H[floor][under].max() < 0.01 * lit, "any light under the box"


CONTACT_FACTOR = 4.0


def crossed_by_footprint(sol, floor, d, foot):
    """Floor leaves the footprint's edge passes through: (k,) bool.

    A leaf is crossed when its vertices lie on both sides of the edge, or
    when a corner of the footprint lies inside it (all four vertices outside).
    """
    lo = sol.hierarchy.vertices[sol.leaves[floor]][:, :, :2].min(axis=1)
    hi = sol.hierarchy.vertices[sol.leaves[floor]][:, :, :2].max(axis=1)
    corner_in = ((foot[None] > lo[:, None]) & (foot[None] < hi[:, None])).all(axis=2).any(axis=1)
    return ((d.min(axis=1) < 0) & (d.max(axis=1) > 0)) | corner_in


@pytest.mark.parametrize("kind, method", [("resting", "hr"), ("resting", "importance"),
                                          ("cutting", "hr"), ("cutting", "importance")])
def test_refinement_concentrates_at_the_contact_line(kind, method):
    """Floor leaves the contact line crosses are >= 4x smaller (mean area) than far ones.

    The leaves measured are those the footprint's edge passes through: the
    radiosity jumps there (lit on one side, inside the box on the other), so
    that only those elements average two values. An earlier version took
    every leaf within 0.1 m of the edge. That set also held leaves wholly
    under the box: they receive nothing (every link is dropped, H = 0
    exactly, see the leak test), no error estimate can ask for their
    refinement, and their size is set by where the quadtree lines fall.
    Resting, with hr: 4 of the 25 strip leaves (0.44 of its 2.31 m^2) before
    ``refinement.contact_error``, 26 of 143 (0.65 of 2.09 m^2) after it.
    """
    sol, floor, d, centre, _ = floor_measures(kind, method)
    area = sol.area[floor]
    line = crossed_by_footprint(sol, floor, d, box_room(kind)[1])
    far = centre < -1.0
    assert line.sum() >= 4 and far.sum() >= 4
    ratio = area[far].mean() / area[line].mean()
    assert ratio >= CONTACT_FACTOR, (
        f"contact line {area[line].mean():.4f} m^2 ({line.sum()} leaves), far "
        f"{area[far].mean():.4f} m^2 ({far.sum()} leaves): ratio {ratio:.2f}")


# --- 3. A light 1 mm below the ceiling ----------------------------------------------------

NEAR_RHO, NEAR_E = 0.5, 10.0
NEAR_LIGHTS = {"ceiling": (2.0, 3.0, 2.0, 3.0),     # centred, 1 mm below the ceiling
               "corner": (0.001, 1.001, 2.0, 3.0)}  # also 1 mm from the wall x = 0


@functools.cache
def near_light(variant, method, seed=0):
    surfaces = room((5.0, 5.0, 5.0), NEAR_RHO, NEAR_E, NEAR_LIGHTS[variant], 0.001)
    scene = Scene(variant, tuple(surfaces),
                  importance=(ObjectImportance("near", ("ceiling", "wall_x0")),))
    return solve(scene, method=method, seed=seed,
                 **({"level": 2} if method == "uniform" else {}))


def next_to_light(sol, variant, name, margin=0.5):
    """Leaves of surface ``name`` that come within ``margin`` (m) of the light."""
    x0, x1, y0, y1 = NEAR_LIGHTS[variant]
    lamp_lo, lamp_hi = np.array([x0, y0, 4.999]), np.array([x1, y1, 4.999])
    corners = sol.hierarchy.vertices[sol.leaves]
    gap = np.maximum(np.maximum(lamp_lo - corners.max(axis=1), corners.min(axis=1) - lamp_hi), 0)
    return (np.linalg.norm(gap, axis=1) < margin) & (sol.surface == surface_index(sol, name))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("variant", list(NEAR_LIGHTS))
def test_light_touching_the_ceiling_stays_finite_and_bounded(variant, method):
    sol = near_light(variant, method)
    assert all_finite(sol)
    assert sol.stats["residual"] < sol.config.solve_rtol
    assert recomputed_residual(sol) == pytest.approx(sol.stats["residual"], rel=1e-3, abs=1e-12)
    # The ceiling sees only the light's black back; everything it does see
    # reflects at most rho E (row sums <= 1), so it reflects at most rho^2 E.
    ceiling = next_to_light(sol, variant, "ceiling")
    assert ceiling.any()
    assert sol.B[ceiling].max() <= NEAR_RHO ** 2 * NEAR_E
    if variant == "corner":
        # A wall point sees the light with F <= 1/2 and the rest (<= rho E) with
        # the remainder: B <= rho E (1 + rho) / 2.
        wall = next_to_light(sol, variant, "wall_x0")
        assert wall.any()
        assert sol.B[wall].max() <= NEAR_RHO * NEAR_E * (1 + NEAR_RHO) / 2


# The light 1 mm below the ceiling hid part of the ceiling elements a wall leaf also
# gathers, and the 32-64 rays that had to find the hidden part were too few: max sums
# 1.016-1.071 (seeds 0-4, up to 122 of 580 leaves above 1.005). The scene is now
# prepared with the ceiling cut along the light's outline (prepare.imprint_hovering,
# SolverConfig.hover): no ceiling element lies partly behind it.
@pytest.mark.parametrize("variant", ["ceiling", "corner"])
@pytest.mark.parametrize("method", METHODS)
def test_light_touching_the_ceiling_form_factors_sum_to_at_most_one(variant, method):
    # a closed room: every leaf's hemisphere is covered exactly once
    seeds = range(5) if method == "uniform" else [0]
    F = np.concatenate([form_factor_sums(near_light(variant, method, seed)) for seed in seeds])
    assert F.max() <= 1 + SUM_SLACK, (
        f"max {F.max():.4f}; {(F > 1 + SUM_SLACK).sum()} of {len(F)} leaves above")


# --- 4. Reflectance 0.99 --------------------------------------------------------------------


@pytest.mark.parametrize("method, settings", [("uniform", {"level": 2}),
                                              ("hr", {"tol": 1e-2})])
def test_furnace_at_reflectance_099_converges_within_the_cap(method, settings):
    sol = solve(analytic.furnace(0.99, E=1.0, hi=(1.0, 1.5, 0.7)), method=method, **settings)
    np.testing.assert_allclose(sol.B, 1.0 / (1.0 - 0.99), rtol=1e-2)
    assert sol.stats["residual"] < 1e-5
    assert sol.stats["iterations"] <= sol.config.max_iterations
    assert recomputed_residual(sol) == pytest.approx(sol.stats["residual"], rel=1e-3, abs=1e-12)


def one_emitter_furnace(rho=0.99):
    """A closed box, only the top face emitting: B is not uniform, GMRES needs ~12 steps."""
    faces = analytic.box_faces((0, 0, 0), (1.0, 1.5, 0.7))
    return Scene("one_emitter", tuple(make_surface(f"face{k}", [f], rho, 1.0 if k == 1 else 0.0)
                                      for k, f in enumerate(faces)))


def test_reported_residual_is_the_true_residual_under_a_tiny_cap():
    sol = solve(one_emitter_furnace(), method="uniform", level=2, max_iterations=5)
    assert recomputed_residual(sol) == pytest.approx(sol.stats["residual"], rel=1e-3, abs=1e-12)


def test_a_tiny_iteration_cap_stops_the_solve_and_says_so():
    sol = solve(one_emitter_furnace(), method="uniform", level=2, max_iterations=5)
    assert sol.stats["iterations"] <= 5
    assert sol.stats["residual"] > 1e-3, "5 bounces cannot solve a rho = 0.99 box"


# --- 5. Slivers and degenerate faces from meshing ---------------------------------------------

TABLE_RHO = 0.6
SLIVER_E = 10.0


@functools.cache
def sliver_scene(folder):
    """A 2 m room with a two-sided table top read from a PLY full of meshing debris.

    A 4 x 4 triangulated grid, plus: three slivers 1 m long and 1e-4, 1e-6 and
    1e-8 m high; a needle (two vertices 1e-6 m apart); a duplicate face and a
    reversed duplicate; a face with a repeated vertex; a collinear face.
    """
    grid = pv.Plane(center=(1.0, 1.0, 0.5), direction=(0, 0, 1), i_size=1.0, j_size=1.0,
                    i_resolution=4, j_resolution=4).triangulate()
    points = [list(p) for p in np.asarray(grid.points, float)]
    faces = [list(f) for f in grid.regular_faces]
    grid_points = np.asarray(points)
    debris = []
    for k, height in enumerate((1e-4, 1e-6, 1e-8)):
        y = 0.6 + 0.1 * k
        debris.append([[0.5, y, 0.5], [1.5, y, 0.5], [1.013, y + height, 0.5]])
    debris.append([[0.55, 1.45, 0.5], [0.55 + 1e-6, 1.45, 0.5], [1.45, 1.451, 0.5]])
    for triangle in debris:
        faces.append(list(range(len(points), len(points) + 3)))
        points += triangle
    # collinear: three grid vertices on one row of the grid
    row = np.flatnonzero(np.isclose(grid_points[:, 1], grid_points[:, 1].min()))[:3]
    faces += [faces[0], faces[1][::-1], [faces[2][0], faces[2][0], faces[2][1]], list(row)]
    pv.PolyData(np.asarray(points), faces=np.hstack([[3, *f] for f in faces])).save(
        f"{folder}/table.ply")
    with open(f"{folder}/table.toml", "w") as file:
        file.write('[scene]\nname = "table"\n[[surface]]\nname = "table"\n'
                   f'reflectance = {TABLE_RHO}\ntwo_sided = true\nmesh = "table.ply"\n')
    table = load_scene(f"{folder}/table.toml").surfaces[0]
    assert len(table.faces) == len(faces)
    camera = Camera("camera", np.array([1.9, 1.9, 1.5]), np.array([1.0, 1.0, 0.5]),
                    np.array([0.0, 0.0, 1.0]), 50.0, (64, 64))
    surfaces = room((2.0, 2.0, 2.0), 0.5, SLIVER_E, (0.5, 1.5, 0.5, 1.5), 0.01)
    return Scene("slivers", tuple(surfaces) + (table,), importance=(camera,))


@pytest.fixture(scope="module")
def sliver_folder(tmp_path_factory):
    return str(tmp_path_factory.mktemp("slivers"))


def test_preparation_removes_duplicate_and_null_faces(sliver_folder):
    scene = sliver_scene(sliver_folder)
    prepared, reports = prepare_scene(scene)
    report = reports[-1]
    assert report.duplicate_faces >= 2 and report.null_faces >= 2, str(report)
    table = prepared.surfaces[-1]
    area, normal = area_normal(table.vertices[table.faces])
    diagonal = bounding_diagonal(s.vertices for s in scene.surfaces)
    assert area.min() > 1e-12 * diagonal ** 2
    assert np.isfinite(normal).all() and np.allclose(np.abs(normal[:, 2]), 1.0)


@pytest.mark.parametrize("method, settings", [("uniform", {"level": 1}), ("hr", {"tol": 1e-3}),
                                              ("importance", {})])
def test_slivers_solve_to_finite_bounded_radiosity(sliver_folder, method, settings):
    sol = solve(sliver_scene(sliver_folder), method=method, **settings)
    assert all_finite(sol), "NaN or infinity in the solution"
    table = sol.surface == surface_index(sol, "table")
    slivers = table & (sol.area < 1e-4)
    assert slivers.any(), "the slivers that survive preparation are solved, not dropped"
    # non-emitters reflect at most rho_max * E_max (row sums <= 1)
    assert sol.B[table].min() >= 0 and sol.B[table].max() <= TABLE_RHO * SLIVER_E
    assert sol.stats["residual"] < sol.config.solve_rtol


# --- 6. A 1 cm box in a 100 m hall ---------------------------------------------------------

HALL = (100.0, 100.0, 10.0)
HALL_BOX = 0.01
HALL_OFFSETS = {"origin": 0.0, "1 km": 1e3}


def hall_scene(offset):
    """A 100 x 100 x 10 m hall, a 10 x 10 m light 1 cm below its ceiling, a 1 cm box.

    The box stands 3 m and 2 m off the hall's centre; everything is shifted by
    ``offset`` in x and y (a hall in site coordinates).
    """
    o = np.array([offset, offset, 0.0])
    surfaces = room(HALL, 0.5, 100.0, (45.0, 55.0, 45.0, 55.0), 0.01, origin=o)
    corner = o + [53.0, 52.0, 0.0]
    box = outward_box("box", corner, corner + HALL_BOX)
    camera = Camera("camera", corner + [0.04, -0.03, 0.03], corner + 0.005,
                    np.array([0.0, 0.0, 1.0]), 40.0, (64, 64))
    return Scene("hall", tuple(surfaces) + (box,), importance=(camera,)), corner


@functools.cache
def hall_solution(where, method):
    scene, _ = hall_scene(HALL_OFFSETS[where])
    settings = {"uniform": {"level": 2}, "hr": {"tol": 1e-3}, "importance": {}}[method]
    return solve(scene, method=method, **settings)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("where", list(HALL_OFFSETS))
def test_tiny_box_in_a_huge_hall_has_no_self_shadowing(where, method):
    sol = hall_solution(where, method)
    h, links = sol.hierarchy, sol.links
    box, light = surface_index(sol, "box"), surface_index(sol, "light")
    to_light = (h.surface[links.source] == light)
    box_links = to_light & (h.surface[links.receiver] == box)
    assert box_links.sum() >= 5, "the top and the four sides see the light"
    assert links.V[box_links].min() == 1.0, "a box face shadows itself"
    # the factor to the light each box leaf gathers is the exact point factor
    # at its centroid (the light is 10 m away: it varies by < 1e-3 over 1 cm)
    lamp = sol.scene.surfaces[light]
    lamp = lamp.vertices[lamp.faces[0]]
    leaves = np.flatnonzero((sol.surface == box) & (h.normal[sol.leaves][:, 2] > -0.5))
    x, n = h.centroid[sol.leaves[leaves]], h.normal[sol.leaves[leaves]]
    seen, straddles = clip_to_front(np.repeat(lamp[None], len(x), axis=0), x, n)
    exact = point_factors(x[:, None], n, seen, straddles)[:, 0]
    gathered = form_factor_sums(sol, light)[leaves]
    np.testing.assert_allclose(gathered, exact, rtol=1e-4)
    # the floor far from the box is not shadowed by anything
    _, corner = hall_scene(HALL_OFFSETS[where])
    floor_links = to_light & (h.surface[links.receiver] == surface_index(sol, "floor"))
    r = links.receiver[floor_links]
    lo, hi = h.vertices[r][:, :, :2].min(axis=1), h.vertices[r][:, :, :2].max(axis=1)
    gap = np.maximum(np.maximum(lo - (corner[:2] + HALL_BOX), corner[:2] - hi), 0.0)
    far = np.linalg.norm(gap, axis=1) > 1.0
    assert far.sum() > 10
    assert links.V[floor_links][far].min() == 1.0


@pytest.mark.parametrize("offset", [0.0, 1e3, 1e4])
def test_ray_start_next_to_a_wall_is_not_shadowed_by_the_wall(offset):
    scene, _ = hall_scene(offset)
    prepared, _ = prepare_scene(scene)
    _, triangles = roots_from_scene(prepared)
    occluders = Occluders(triangles.triangles)
    start = np.array([[offset + HALL[0] - 2e-4, offset + 30.0, 0.0]])
    end = np.array([[offset + 50.0, offset + 50.0, HALL[2] - 0.01]])
    clear = occluders.segments_clear(start, end, np.array([0.0, 0.0, 1.0]),
                                     np.array([0.0, 0.0, -1.0]))
    assert clear.all(), f"blocked (offset {occluders.offset:.3g} m)"


@pytest.mark.parametrize("length", [0.5, 1.0, 3.0])
def test_short_segment_through_a_wall_stays_blocked(length):
    # a segment of a few ray offsets through a wall: the moves along it must
    # not carry its ends past each other (or past the wall)
    wall = np.array([[[0.0, -1, -1], [0.0, 1, -1], [0.0, 0, 1]]])
    occluders = Occluders(np.concatenate([wall, wall + [10.0, 0, 0]]))
    half = 0.5 * length * occluders.offset
    start, end = np.array([[-half, 0.0, 0.0]]), np.array([[half, 0.0, 0.0]])
    assert not occluders.segments_clear(start, end).any()
    assert occluders.segments_clear(start - [1.0, 0, 0], start - [1.0 - 2 * half, 0, 0]).all()


# --- 7. Cameras that see nothing, or only backs --------------------------------------------


def small_room():
    return room((2.0, 2.0, 2.0), 0.5, 10.0, (0.5, 1.5, 0.5, 1.5), 0.01)


def cam(name, eye, target, up=(0.0, 1.0, 0.0), fov=40.0):
    return Camera(name, np.asarray(eye, float), np.asarray(target, float),
                  np.asarray(up, float), fov, (16, 16))


BLIND = {
    "away": (small_room, cam("away", (1, 1, 5), (1, 1, 10)), "sees nothing"),
    "under_floor": (small_room, cam("under_floor", (1, 1, -1), (1, 1, 0)),
                    "sees only the backs of one-sided surfaces"),
    "behind_wall": (lambda: [make_surface("wall", [rect(0, 1, 0, 1, 0.0)], 0.5),
                             make_surface("light", [rect(0, 1, 0, 1, 1.0, up=False)], 0.0, 1.0)],
                    cam("behind_wall", (0.5, 0.5, -1), (0.5, 0.5, 0)),
                    "sees only the backs of one-sided surfaces"),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", list(BLIND))
def test_blind_camera_is_a_scene_error(case, method):
    surfaces, camera, message = BLIND[case]
    scene = Scene(case, tuple(surfaces()), importance=(camera,))
    with pytest.raises(SceneError, match=message) as error:
        solve(scene, method=method, level=1, tol=1e-2)
    assert f"importance {camera.name!r}" in str(error.value)


def test_blind_camera_error_names_its_origin():
    surfaces, camera, _ = BLIND["away"]
    with pytest.raises(SceneError) as error:
        solve(Scene("away", tuple(surfaces()), importance=(camera,)), method="importance")
    assert str(error.value).startswith("<code>: importance 'away'")


@pytest.mark.parametrize("method", METHODS)
def test_camera_seeing_backs_and_fronts_gives_finite_fields(method):
    # a one-sided panel faces up; the camera below it sees its black back and
    # the walls and floor around it
    panel = make_surface("panel", [rect(0.6, 1.4, 0.6, 1.4, 1.0)], 0.5)
    camera = cam("below", (1.0, 1.0, 0.3), (1.0, 1.0, 1.5), fov=120.0)
    sol = solve(Scene("panel", tuple(small_room()) + (panel,), importance=(camera,)),
                method=method, level=1, tol=1e-2)
    assert all_finite(sol)
    sensor = sol.stats["sensors"]["below"]
    assert np.isfinite(sensor["direct"]).all() and min(sensor["direct"]) > 0
    assert np.isfinite(sensor["adjoint"]).all()


# --- 8. NaN and infinity are hard errors ------------------------------------------------------


def with_floor(**changes):
    """The small room with its floor's Surface fields replaced, bypassing validation."""
    surfaces = small_room()
    return Scene("bad", (replace(surfaces[0], **changes),) + tuple(surfaces[1:]))


def with_light(**changes):
    surfaces = small_room()
    return Scene("bad", tuple(surfaces[:-1]) + (replace(surfaces[-1], **changes),))


@pytest.mark.parametrize("method", ["uniform", "hr"])
def test_nan_reflectance_is_a_hard_error_naming_the_surface(method):
    # a material is at fault, not an element: the error names the surface
    with pytest.raises(NonFiniteError, match="surface 'floor'"):
        solve(with_floor(rho=np.array([np.nan, 0.5, 0.5])), method=method, level=1)


@pytest.mark.parametrize("method", ["uniform", "hr"])
def test_nan_form_factor_is_a_hard_error_naming_the_link(method, monkeypatch):
    original, calls = solver.links.point_factors, []

    def one_nan(*args, **kwargs):
        F = original(*args, **kwargs)
        if not calls:
            F[0, :] = np.nan
        calls.append(1)
        return F

    monkeypatch.setattr(solver.links, "point_factors", one_nan)
    with pytest.raises(NonFiniteError) as error:
        solve(Scene("room", tuple(small_room())), method=method, level=1)
    assert "link" in str(error.value) and "element" in str(error.value), str(error.value)


@pytest.mark.parametrize("scene", [
    pytest.param(lambda: with_light(E=np.array([np.inf, 1.0, 1.0])), id="emission-inf"),
    pytest.param(lambda: with_floor(rho=np.array([np.inf, 0.5, 0.5])), id="reflectance-inf"),
])
def test_infinite_input_is_a_hard_error_naming_the_surface(scene):
    # caught before the solve: GMRES would meet inf - inf and warn first
    with pytest.raises(NonFiniteError, match="surface '(light|floor)'"):
        solve(scene(), method="uniform", level=1)


def test_nan_emission_error_names_the_surface_at_fault():
    with pytest.raises(NonFiniteError) as error:
        solve(with_light(E=np.array([np.nan, 1.0, 1.0])), method="uniform", level=1)
    message = str(error.value)
    assert "light" in message or "surface 6" in message, message


@pytest.mark.parametrize("variant, method", [(v, m) for v in NEAR_LIGHTS for m in METHODS])
def test_light_touching_the_ceiling_balanced_operator_sums_to_at_most_one(variant, method):
    # the raw link sums above can double count the light and what it hides; the
    # operator the solve uses is balanced to at most each leaf's hemisphere
    sol = near_light(variant, method)
    assert sol.transport.row_sums().max() <= 1 + SUM_SLACK


@pytest.mark.parametrize("method, settings", [("uniform", {"level": 3}), ("hr", {"tol": 1e-3})])
def test_floor_to_light_links_10_km_out_are_unshadowed(method, settings):
    # in a solve, ray starts keep a few float32 ulps off the walls at any offset
    scene, _ = hall_scene(1e4)
    sol = solve(replace(scene, importance=()), method=method, **settings)
    h, links = sol.hierarchy, sol.links
    floor_to_light = ((h.surface[links.receiver] == surface_index(sol, "floor"))
                      & (h.surface[links.source] == surface_index(sol, "light")))
    assert floor_to_light.sum() > 50
    assert links.V[floor_to_light].min() == 1.0

