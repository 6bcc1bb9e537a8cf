"""Geometry preparation through pymeshlab: clean every surface, remesh those that ask for it.

Per surface, in this order: faces of zero area (at most ``min_face_area`` times the
scene diagonal squared) are removed; then pymeshlab merges vertices closer than
``merge_distance`` times the diagonal (faces this collapses are counted as null),
removes duplicate and then null faces, flips edges to undo isolated folded faces and
removes the vertices no face uses. A surface with ``remesh`` set is then remeshed
isotropically to triangles of about that edge length.

Faces on the same vertices are duplicates whatever their orientation: of two
coincident faces facing opposite ways one is kept (which one is pymeshlab's choice).
A surface seen from both sides should be ``two_sided`` instead.

Quads survive cleaning: each goes to pymeshlab as a polygon (two triangles joined by
a "faux" edge) and comes back as one, so inline-polygon surfaces keep their faces
unless a remesh was requested.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .config import TOLERANCES
from .errors import SceneError
from .footprints import footprints
from .geometry import area_normal
from .polygons import (Polygons, bounding_diagonal, fan_faces, hovering_pairs, imprint,
                       polygon_faces)
from .scene_loader import IN_CODE


@dataclass(frozen=True)
class SurfaceReport:
    """What preparation did to one surface.

    Faces are counted as the surface stores them (a quad is one face).

    Attributes
    ----------
    name : str
    faces_before, faces_after : int
    vertices_before, vertices_after : int
    merged_vertices : int
        Vertices merged into a close neighbour.
    duplicate_faces : int
        Faces removed because another face has the same vertices.
    null_faces : int
        Faces of zero area removed (including those collapsed by merging).
    folded_faces : int
        Triangles changed by the edge flips that undo isolated folds.
    unreferenced_vertices : int
        Vertices removed because no face used them (any more).
    remesh : float or None, m
        The target edge length, when the surface was remeshed.
    split : tuple of int
        The scene's polygons the loader split into triangles for being
        slightly bent (``Surface.split``).
    """

    name: str
    faces_before: int
    faces_after: int
    vertices_before: int
    vertices_after: int
    merged_vertices: int = 0
    duplicate_faces: int = 0
    null_faces: int = 0
    folded_faces: int = 0
    unreferenced_vertices: int = 0
    remesh: float | None = None
    split: tuple[int, ...] = ()

    def __str__(self):
        changes = [f"{verb} {_plural(count, what)}" for verb, count, what in (
            ("merged", self.merged_vertices, "close vertex"),
            ("removed", self.duplicate_faces, "duplicate face"),
            ("removed", self.null_faces, "null face"),
            ("unfolded", self.folded_faces, "folded triangle"),
            ("removed", self.unreferenced_vertices, "unreferenced vertex")) if count]
        if self.split:
            changes.insert(0, f"split non-planar polygon{'s' if len(self.split) > 1 else ''} "
                              f"{', '.join(map(str, self.split))} into triangles")
        if self.remesh is not None:
            changes.append(f"remeshed to {self.remesh:g} m edges")
        return (f"{self.name}: faces {self.faces_before} -> {self.faces_after}, vertices "
                f"{self.vertices_before} -> {self.vertices_after}: "
                + (", ".join(changes) or "unchanged"))


def _plural(count, noun):
    """``count`` and ``noun``, made plural (vertex -> vertices) unless count is 1."""
    if count == 1:
        return f"1 {noun}"
    return f"{count} {noun[:-2] + 'ices' if noun.endswith('ex') else noun + 's'}"


def prepare_scene(scene, tolerances=TOLERANCES, hover=0.0):
    """Clean (and remesh where asked) every surface of a scene.

    Parameters
    ----------
    scene : Scene
    tolerances : Tolerances
        ``min_face_area``, ``merge_distance`` and ``contact`` are used.
    hover : float
        Faces are then cut along the outlines of the faces hovering in front
        of them, nearer than this fraction of their longest edge
        (:func:`imprint_hovering`); 0: not.

    Returns
    -------
    scene : Scene
        The same scene with prepared surfaces (vertices (m, 3) float64 in m,
        faces (k, 4) int64; quads kept unless remeshed).
    reports : list of SurfaceReport
        One per surface, in order.

    Raises
    ------
    SceneError
        When every face of a surface is degenerate.
    """
    diagonal = bounding_diagonal(surface.vertices for surface in scene.surfaces)
    prepared = [prepare_surface(surface, diagonal, tolerances, scene.path or IN_CODE)
                for surface in scene.surfaces]
    surfaces = tuple(surface for surface, _ in prepared)
    if hover > 0:
        surfaces = imprint_hovering(surfaces, hover, tolerances.contact * diagonal,
                                    tolerances.min_face_area * diagonal ** 2)
    return replace(scene, surfaces=surfaces), [report for _, report in prepared]


def imprint_hovering(surfaces, reach, tol, min_area):
    """Surfaces with their faces cut along the outlines of the faces hovering over them.

    Parameters
    ----------
    surfaces : tuple of Surface
    reach : float
        A face nearer than this fraction of its longest edge in front of
        another hovers over it (``polygons.hovering_pairs``).
    tol : float, m
    min_area : float, m^2
        Pieces of this area or less are dropped.

    Returns
    -------
    tuple of Surface
        A face with a hovering face's outline across it is replaced by its
        pieces (``polygons.imprint``), as quads and triangles after the
        surface's other faces, their vertices appended.

    Examples
    --------
    >>> from solver import make_surface
    >>> wall = make_surface("wall", [[[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 0]]], 0.5)
    >>> square = [[1, 1, 0.01], [2, 1, 0.01], [2, 2, 0.01], [1, 2, 0.01]]
    >>> picture = make_surface("picture", [square], 0.5)
    >>> [len(s.faces) for s in imprint_hovering((wall, picture), 0.1, 1e-6, 1e-9)]
    [5, 1]
    """
    poly = np.concatenate([s.vertices[s.faces] for s in surfaces])
    surface = np.repeat(np.arange(len(surfaces)), [len(s.faces) for s in surfaces])
    pairs = hovering_pairs(poly, reach, tol)
    base, face = pairs if pairs is not None else (np.zeros(0, np.int64),) * 2
    # the bottoms of closed objects resting on faces hide what they cover as well
    outline, resting = footprints(poly, tol)
    base = np.concatenate([base, resting])
    face = np.concatenate([face, len(poly) + np.arange(len(resting))])
    if not len(base):
        return surfaces
    order = np.argsort(base, kind="stable")
    owner, pieces, count = imprint(np.concatenate([poly, outline]), base[order], face[order],
                                   tol, min_area)
    piece, local = fan_faces(count)
    first = np.cumsum([0] + [len(s.faces) for s in surfaces])
    out = []
    for i, s in enumerate(surfaces):
        mine = surface[owner] == i
        rank = np.cumsum(mine) - 1
        faces = piece[mine[piece]]
        cut = np.isin(first[i] + np.arange(len(s.faces)), owner)
        out.append(replace(s, vertices=np.concatenate([s.vertices, pieces[mine].reshape(-1, 3)]),
                           faces=np.concatenate([s.faces[~cut], len(s.vertices) + rank[faces, None]
                                                 * pieces.shape[1] + local[mine[piece]]])))
    return tuple(out)


def prepare_surface(surface, diagonal, tolerances=TOLERANCES, path=IN_CODE):
    """Clean (and remesh if asked) one surface; see :func:`prepare_scene`.

    Parameters
    ----------
    surface : Surface
    diagonal : float, m
        The scene's bounding-box diagonal, which scales the tolerances.
    tolerances : Tolerances
    path : str
        The scene file, for errors.

    Returns
    -------
    Surface, SurfaceReport
    """
    # imported here, not with the module: 0.3 s that commands which never
    # prepare a scene (plots of saved results) should not pay
    import pymeshlab

    min_area = tolerances.min_face_area * diagonal ** 2
    tiny = area_normal(surface.vertices[surface.faces])[0] <= min_area
    if tiny.all():
        raise _nothing_left(path, surface)
    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(surface.vertices, _polygon_list(surface.faces[~tiny])))
    counts = _clean(meshes, tolerances.merge_distance * diagonal)
    if surface.remesh is not None:
        meshes.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(surface.remesh))
    vertices, faces = _faces(meshes, surface.remesh is not None, min_area, path, surface.name)
    if len(faces) == 0:
        raise _nothing_left(path, surface)
    counts["null_faces"] += int(tiny.sum())
    report = SurfaceReport(surface.name, len(surface.faces), len(faces), len(surface.vertices),
                           len(vertices), remesh=surface.remesh, split=surface.split, **counts)
    return replace(surface, vertices=vertices, faces=faces), report


def _nothing_left(path, surface):
    """The SceneError for a surface whose faces are all degenerate."""
    return SceneError(path, f"all {len(surface.faces)} faces have zero area (or collapse when "
                            "close vertices merge); nothing is left", f"surface {surface.name!r}")


def _polygon_list(faces):
    """Faces (k, 4) int64 as the polygons pymeshlab takes: a list of (3,) or (4,) uint32.

    Quads start at their smallest index so that pymeshlab splits equal quads along
    the same diagonal, and finds them duplicates.
    """
    start = np.argmin(faces, axis=1)
    quads = np.take_along_axis(faces, (start[:, None] + np.arange(4)) % 4, axis=1)
    triangle = faces[:, 3] == faces[:, 2]
    polygons = np.where(triangle[:, None], faces, quads).astype(np.uint32)
    return [polygon[:3] if tri else polygon for polygon, tri in zip(polygons, triangle)]


def _size(meshes):
    """Faces (polygons pymeshlab was given, or their remains) and vertices of the mesh."""
    mesh = meshes.current_mesh()
    births = mesh.face_custom_scalar_attribute_array("poly_birth_faces")
    return len(np.unique(births)), mesh.vertex_number()


def _triangles(meshes):
    """The mesh's triangles as a set of sorted index triples."""
    return set(map(tuple, np.sort(meshes.current_mesh().face_matrix(), axis=1).tolist()))


def _clean(meshes, merge_distance):
    """Run the cleaning filters on the current mesh; returns what each removed."""
    import pymeshlab

    faces0, vertices0 = _size(meshes)
    meshes.meshing_merge_close_vertices(threshold=pymeshlab.PureValue(merge_distance))
    faces1, vertices1 = _size(meshes)
    meshes.meshing_remove_duplicate_faces()
    faces2, _ = _size(meshes)
    meshes.meshing_remove_null_faces()
    faces3, _ = _size(meshes)
    before = _triangles(meshes)
    meshes.meshing_remove_folded_faces()
    folded = len(before - _triangles(meshes))
    meshes.meshing_remove_unreferenced_vertices()
    _, vertices4 = _size(meshes)
    return {"merged_vertices": vertices0 - vertices1, "duplicate_faces": faces1 - faces2,
            "null_faces": faces0 - faces1 + faces2 - faces3, "folded_faces": folded,
            "unreferenced_vertices": vertices1 - vertices4}


def _faces(meshes, remeshed, min_area, path, name):
    """Vertices (m, 3) float64 and faces (k, 4) int64 of the current mesh.

    Before a remesh, pymeshlab's polygons are the surface's faces; they are checked
    again (a quad that cleaning left non-convex is split). After one, the faux-edge
    marks that join triangles into polygons no longer mean anything: take triangles.
    """
    mesh = meshes.current_mesh()
    vertices = np.ascontiguousarray(mesh.vertex_matrix(), dtype=np.float64)
    if remeshed:
        triangles = mesh.face_matrix().astype(np.int64)
        return vertices, np.concatenate([triangles, triangles[:, 2:]], axis=1)
    polygons = Polygons.from_lists(mesh.polygonal_face_list())
    return vertices, polygon_faces(
        vertices, polygons, min_area, False,
        lambda i, message: SceneError(path, f"face {i} {message}", f"surface {name!r}"))
