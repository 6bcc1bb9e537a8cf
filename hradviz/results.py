"""A saved solve read back: solution.vtp, links.vtp and stats.json of one output folder."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.scene import Camera, source_from_record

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
        Each camera source's radiance image as the solver made it (the final
        gather unless it was turned off): image_NAME.npy.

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
                   list(solution.scene.importance), dict(solution.images))

    @property
    def surface_names(self):
        """list of str: the scene's surface names, indexed by the ``surface`` cell array."""
        if "surface_names" in self.mesh.field_data:
            return [str(s) for s in self.mesh.field_data["surface_names"]]
        return list(self.stats.get("surfaces", {}))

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
    solution, stats_path = folder / "solution.vtp", folder / "stats.json"
    for path in (solution, stats_path):
        if not path.is_file():
            raise ResultError(f"{path}: missing (is {folder} the output of 'hradviz solve'?)")
    mesh = _read_polydata(solution)
    for name in REQUIRED_ARRAYS:
        if name not in mesh.cell_data or len(mesh.cell_data[name]) != mesh.n_cells:
            raise ResultError(f"{solution}: no cell array {name!r} of one value per cell")
    try:
        stats = json.loads(stats_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ResultError(f"{stats_path}: unreadable: {error}") from None
    if not isinstance(stats, dict):
        raise ResultError(f"{stats_path}: not a JSON object")
    try:
        sources = [source_from_record(r) for r in stats.get("importance_sources", [])]
    except (KeyError, TypeError, ValueError) as error:
        raise ResultError(f"{stats_path}: an importance source record cannot be read "
                          f"({type(error).__name__}: {error})") from None
    links_path = folder / "links.vtp"
    links = _read_polydata(links_path) if links_path.is_file() else None
    return Result(folder, mesh, links, stats, sources, read_images(folder, sources))


def read_images(folder, sources):
    """The image_NAME.npy of every camera source in ``folder`` that has one.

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
        if not isinstance(source, Camera) or not path.is_file():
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
