"""A saved solve read back: solution.vtp, links.vtp and stats.json of one output folder."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.config import METHODS
from solver.errors import SceneError
from solver.scene import Camera
from solver.scene_loader import source_from_record
from solver.solution import MANIFEST, names_from_field

from .errors import ResultError

#: Cell arrays every solution.vtp carries (``solver.Solution.cell_arrays``).
REQUIRED_ARRAYS = ("radiosity", "emission", "area", "level", "surface")


@dataclass
class Result:
    """One solve as the front end sees it.

    Attributes
    ----------
    folder : pathlib.Path or None
        Where it was read from (None for a result made from a ``solver.Solution``).
    mesh : pyvista.PolyData
        One polygon cell per leaf element, metres; cell arrays as in solution.vtp
        (``radiosity`` (n, 3) W/m^2, ``emission``, ``area``, ``level``, ``surface``, and
        with importance sources ``importance`` (n, 3), ``direct_importance``, ``error``).
    links : pyvista.PolyData or None
        links.vtp (lines with ``form_factor``, ``error``, ``visibility``), if present.
    stats : dict
        stats.json.
    sources : list
        The importance sources (``Camera``, ``CameraPath``, ``ViewVolume``,
        ``ObjectImportance``) the solve used, in the order of stats.json.
    images : dict of str to (h, w, 3) float64, W/(m² sr)
        Each camera source's and view's radiance image as the solver made it
        (the final gather unless it was turned off): image_NAME.npy.
    views : list of Camera
        The cameras the solver gathered images at besides its camera sources
        (``solver.views``): stats.json's ``views``.

    Examples
    --------
    >>> result = load_result("out/cornell")              # doctest: +SKIP
    >>> [s.name for s in result.sources]                 # doctest: +SKIP
    ['camera']
    """

    folder: Path | None
    mesh: object
    links: object | None = None
    stats: dict = field(default_factory=dict)
    sources: list = field(default_factory=list)
    images: dict = field(default_factory=dict)
    views: list = field(default_factory=list)

    @classmethod
    def from_solution(cls, solution):
        """The Result of an in-memory ``solver.Solution`` (nothing is written).

        Parameters
        ----------
        solution : solver.Solution

        Returns
        -------
        Result
        """
        links = solution.links_polydata() if solution.link_error is not None else None
        return cls(None, solution.to_polydata(), links, dict(solution.stats),
                   list(solution.scene.importance), dict(solution.images), list(solution.views))

    @property
    def surface_names(self):
        """list of str: the scene's surface names, indexed by the ``surface`` cell array."""
        names = names_from_field(self.mesh.field_data)
        return list(self.stats.get("surfaces", {})) if names is None else names

    @property
    def has_importance(self):
        """bool: the mesh carries the importance fields of an importance solve."""
        return all(name in self.mesh.cell_data
                   for name in ("importance", "direct_importance", "error"))

    def __str__(self):
        where = self.folder if self.folder is not None else "<solution>"
        return f"{where}: {self.mesh.n_cells} leaves, {len(self.sources)} importance sources"


def _read_polydata(path):
    """A pyvista.PolyData from a .vtp file, or ResultError; VTK's own messages are silenced."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkObject
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    reader = vtkXMLPolyDataReader()
    shown = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()  # a bad file would print a page of VTK errors
    try:
        if not reader.CanReadFile(str(path)):
            raise ResultError(f"{path}: not a VTK XML PolyData file")
        reader.SetFileName(str(path))
        reader.Update()
    finally:
        vtkObject.SetGlobalWarningDisplay(shown)
    mesh = pv.wrap(reader.GetOutput())
    if reader.GetErrorCode() or mesh.n_cells == 0:
        raise ResultError(f"{path}: unreadable or empty (no cells)")
    return mesh


def load_result(folder):
    """Read a solve's output folder.

    Parameters
    ----------
    folder : str or os.PathLike
        Holding solution.vtp and stats.json (and links.vtp after an importance solve),
        as written by ``hradviz solve`` or ``solver.Solution.save``.

    Returns
    -------
    Result

    Raises
    ------
    ResultError
        The folder is missing, solution.vtp or stats.json is missing or unreadable,
        a cell array the front end needs is missing or of the wrong length, or an
        importance source record cannot be rebuilt.

    Examples
    --------
    >>> from hradviz import load_result
    >>> result = load_result("out/cornell")              # doctest: +SKIP
    >>> result.mesh.n_cells, result.stats["method"]      # doctest: +SKIP
    (332, 'importance')
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultError(f"{folder}: no such result folder" if not folder.exists()
                          else f"{folder}: not a folder")
    _check_manifest(folder)
    solution, stats_path = folder / "solution.vtp", folder / "stats.json"
    for path in (solution, stats_path):
        if not path.is_file():
            raise ResultError(f"{path}: missing (is {folder} the output of 'hradviz solve'?)")
    mesh = _read_polydata(solution)
    for name in REQUIRED_ARRAYS:
        if name not in mesh.cell_data or len(mesh.cell_data[name]) != mesh.n_cells:
            raise ResultError(f"{solution}: no cell array {name!r} of one value per cell")
    stats = _read_json(stats_path)
    _check_stats(stats_path, stats, mesh.n_cells)
    sources, views = (_sources(stats_path, stats, key) for key in ("importance_sources", "views"))
    if not all(isinstance(view, Camera) for view in views):
        raise ResultError(f"{stats_path}: field 'views' must hold cameras only")
    links_path = folder / "links.vtp"
    links = _read_polydata(links_path) if links_path.is_file() else None
    return Result(folder, mesh, links, stats, sources, read_images(folder, sources + views),
                  views)


def _sources(path, stats, key):
    """The importance sources (or view cameras) of stats.json's list ``key`` (none without
    it); ResultError naming the field and the record that cannot be rebuilt."""
    records = stats.get(key, [])
    if not isinstance(records, list):
        raise ResultError(f"{path}: field {key!r} must be a JSON list, not "
                          f"{type(records).__name__}")
    try:
        return [source_from_record(path, i, r) for i, r in enumerate(records)]
    except SceneError as error:
        raise ResultError(str(error) if key == "importance_sources" else
                          f"{error} (in field {key!r})") from None


def read_images(folder, sources):
    """The image_NAME.npy of every camera (source or view) in ``folder`` that has one.

    Returns
    -------
    dict of str to (h, w, 3) float64, W/(m² sr)

    Raises
    ------
    ResultError
        An image that cannot be read, or whose shape is not the camera's
        resolution by 3 channels.
    """
    images = {}
    for source in sources:
        path = Path(folder) / f"image_{source.name}.npy"
        if not source.makes_image or not path.is_file():
            continue
        try:
            image = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise ResultError(f"{path}: unreadable: {error}") from None
        width, height = source.resolution
        if image.shape != (height, width, 3) or not np.isfinite(image).all():
            raise ResultError(f"{path}: not a finite {height} x {width} x 3 image of camera "
                              f"{source.name!r} (shape {image.shape})")
        images[source.name] = np.asarray(image, dtype=np.float64)
    return images


def _read_json(path):
    """The JSON object in ``path``; ResultError if it is unreadable, not an object, or holds
    NaN or Infinity (which JSON does not have, though Python's reader takes them)."""
    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")
    try:
        value = json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ResultError(f"{path}: unreadable: {error}") from None
    if not isinstance(value, dict):
        raise ResultError(f"{path}: not a JSON object")
    return value


#: stats.json's fields the front end reads, and the type of each.
STATS_FIELDS = {"scene": str, "method": str, "leaves": int, "surfaces": dict,
                "importance_sources": list}


def _check_stats(path, stats, cells):
    """ResultError naming the first field of stats.json the front end cannot use."""
    for key, kind in STATS_FIELDS.items():
        if key not in stats:
            raise ResultError(f"{path}: field {key!r} missing")
        if not isinstance(stats[key], kind) or isinstance(stats[key], bool):
            raise ResultError(f"{path}: field {key!r} must be a JSON {kind.__name__}, not "
                              f"{type(stats[key]).__name__}")
    if stats["method"] not in METHODS:
        raise ResultError(f"{path}: field 'method' must be one of {', '.join(METHODS)}, "
                          f"not {stats['method']!r}")
    if stats["leaves"] != cells:
        raise ResultError(f"{path}: field 'leaves' is {stats['leaves']}, but solution.vtp has "
                          f"{cells} cells (files of two different solves?)")


def _check_manifest(folder):
    """ResultError unless the manifest.json of a solve (if any) is complete and its files
    have the sizes it lists (``solver.solution.write_solution_folder``)."""
    path = folder / MANIFEST
    if not path.is_file():
        return  # written by hand, or before manifests: nothing to check against
    manifest = _read_json(path)
    files = manifest.get("files")
    if manifest.get("complete") is not True or not isinstance(files, dict):
        raise ResultError(f"{folder}: a solve into it did not finish ({MANIFEST} is "
                          "incomplete); solve again")
    for name, entry in files.items():
        file = folder / name
        size = file.stat().st_size if file.is_file() else None
        if not isinstance(entry, dict) or size != entry.get("bytes"):
            raise ResultError(f"{file}: not the file {MANIFEST} lists (missing or of "
                              "another size: changed after the solve); solve again")


def as_result(thing):
    """A Result from a Result, a folder path or a ``solver.Solution``.

    Raises
    ------
    ResultError
        From ``load_result``; TypeError for anything else.
    """
    if isinstance(thing, Result):
        return thing
    if hasattr(thing, "to_polydata") and hasattr(thing, "scene"):
        return Result.from_solution(thing)
    if isinstance(thing, (str, Path)) or hasattr(thing, "__fspath__"):
        return load_result(thing)
    raise TypeError(f"expected a Result, a result folder or a solver.Solution, "
                    f"not {type(thing).__name__}")


def cell_values(mesh, name):
    """(n,) or (n, 3) float64 copy of a cell array."""
    return np.asarray(mesh.cell_data[name], dtype=np.float64).copy()
