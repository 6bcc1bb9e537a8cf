"""A solved scene: leaf fields, links, statistics, and the files they are saved as."""
from __future__ import annotations

import errno
import io
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import DEFAULT_TOL
from .errors import NonFiniteError
from .scene import source_record
from .vtp import polydata_bytes


@dataclass
class Solution:
    """Radiosity (and, later, importance) on the leaves of the element hierarchy.

    Attributes
    ----------
    scene : Scene
        The prepared scene that was solved.
    config : SolverConfig
    hierarchy : Hierarchy
    links : Links
    leaves : (n_l,) int64
        Element index of each leaf row below.
    B : (n_l, 3) float64, W/m^2
        Radiosity.
    E : (n_l, 3) float64, W/m^2
        Emission.
    rho : (n_l, 3) float64
        Reflectance.
    H : (n_l, 3) float64, W/m^2
        Irradiance gathered over the links.
    coverage : (n_l,) float64
        Share of the power leaving each leaf that the links land on a leaf
        (``Transport.sent``); the rest escapes.
    stats : dict
        What stats.json holds.
    fields : dict of str to (n_l, ...) ndarray
        Further cell arrays (importance, error, ...) written to solution.vtp.
    transport : Transport or None
        The operators the radiosity was solved with (row and column scalings included).
    link_error : (L,) float64 or None
        The error each link contributes at the sensors (importance sources only).
    images : dict of str to (h, w, 3) float64, W/(m^2 sr)
        Each camera's radiance image, the final gather unless it was turned
        off: of the camera importance sources, and of the views gathered
        (``solver.views.gather_views``).
    views : list of Camera
        The views gathered, whose records stats.json keeps under ``views``.
    state : SolverState or None
        What the solve left, from which views are gathered.
    """

    scene: object
    config: object
    hierarchy: object
    links: object
    leaves: np.ndarray
    B: np.ndarray
    E: np.ndarray
    rho: np.ndarray
    H: np.ndarray
    coverage: np.ndarray
    stats: dict = field(default_factory=dict)
    fields: dict = field(default_factory=dict)
    link_error: np.ndarray | None = None
    transport: object = None
    images: dict = field(default_factory=dict)
    views: list = field(default_factory=list)
    state: object = None

    @classmethod
    def from_state(cls, scene, config, state, T, B):
        """Collect the fields of a solve and the statistics of its solution.

        The statistics of the solve itself (links, rays, passes, time, memory)
        are ``solve.solve_stats``'s.
        """
        h = state.h
        check_finite(B, T.leaves, h, "radiosity")
        tol = DEFAULT_TOL[config.method] if config.tol is None else config.tol
        sol = cls(scene, config, h, state.links, T.leaves, rgb(B),
                  rgb(state.E[h.surface[T.leaves]]), rgb(T.rho), rgb(T.irradiance(B)),
                  T.sent())
        sol.transport, sol.state = T, state
        sol.stats = {
            "scene": scene.name, "method": config.method, "tol": tol,
            "seed": config.seed, "channels": B.shape[1], "elements": len(h),
            "leaves": len(T.leaves),
            "emitted_power_w": sol.emitted_power().tolist(),
            "absorbed_power_w": sol.absorbed_power().tolist(),
            "escaped_power_w": sol.escaped_power().tolist(),
            "surfaces": sol.surface_means(),
            "importance_sources": [source_record(src) for src in scene.importance],
            "combine": scene.combine,
        }
        return sol

    @property
    def area(self):
        """(n_l,) float64, m^2: leaf areas."""
        return self.hierarchy.area[self.leaves]

    @property
    def surface(self):
        """(n_l,) int64: the scene surface of each leaf."""
        return self.hierarchy.surface[self.leaves]

    def emitted_power(self):
        """(3,) float64, W: sum of A E over the leaves."""
        return (self.area[:, None] * self.E).sum(axis=0)

    def absorbed_power(self):
        """(3,) float64, W: sum of A (1 - rho) H over the leaves."""
        return (self.area[:, None] * (1.0 - self.rho) * self.H).sum(axis=0)

    def escaped_power(self):
        """(3,) float64, W: power leaving the leaves that no link carries, sum A B (1 - coverage).

        It leaves through openings, or from the buried parts of leaves under
        objects resting on them; emitted = absorbed + escaped is the discrete
        energy balance of the operator solved with, exact for any operator.
        """
        return (self.area[:, None] * self.B * (1.0 - self.coverage[:, None])).sum(axis=0)

    def surface_mean(self, values):
        """Area-weighted mean of leaf ``values`` (n_l, c) over each surface: (s, c) float64."""
        n = len(self.scene.surfaces)
        area = np.bincount(self.surface, self.area, minlength=n)
        sums = np.stack([np.bincount(self.surface, self.area * values[:, c], minlength=n)
                         for c in range(values.shape[1])], axis=1)
        return sums / np.maximum(area, 1e-300)[:, None]

    def surface_means(self):
        """Per surface name: geometric ``area`` (m^2) and area-weighted mean ``radiosity``."""
        n = len(self.scene.surfaces)
        area = np.bincount(self.surface, self.area, minlength=n)
        sides = np.array([2.0 if s.two_sided else 1.0 for s in self.scene.surfaces])
        radiosity = self.surface_mean(self.B)
        return {s.name: {"area": float(area[k] / sides[k]), "radiosity": radiosity[k].tolist()}
                for k, s in enumerate(self.scene.surfaces)}

    def cell_arrays(self):
        """Name -> (n_l, ...) array of every per-leaf field written to solution.vtp."""
        h = self.hierarchy
        return {"radiosity": self.B, "reflectance": self.rho, "emission": self.E,
                "irradiance": self.H, "area": self.area, "level": h.level[self.leaves],
                "surface": self.surface, "element": self.leaves, **self.fields}

    def leaf_cells(self):
        """The leaves as polygon cells: one point per corner of each leaf.

        Returns
        -------
        points : (4 n_l, 3) float64, m
            Four per leaf (a triangle's fourth unused).
        offsets : (n_l,) int64
            End of each leaf's point ids in ``connectivity``.
        connectivity : (k,) int64
        """
        poly = self.hierarchy.vertices[self.leaves]
        sizes = np.where(self.hierarchy.is_tri[self.leaves], 3, 4)
        corners = 4 * np.arange(len(poly))[:, None] + np.arange(4)
        return (poly.reshape(-1, 3), np.cumsum(sizes),
                corners[np.arange(4) < sizes[:, None]].astype(np.int64))

    def link_lines(self, links_max=None):
        """The links as line cells between element centroids.

        Parameters
        ----------
        links_max : int, optional
            Keep only the links of largest error.

        Returns
        -------
        points : (2 k, 3) float64, m
            Receiver then source centroid of each kept link.
        offsets : (k,) int64
        connectivity : (2 k,) int64
        cell_data : dict of str to (k,) float64
            ``form_factor``, ``error`` (0 without sensors) and ``visibility``.
        """
        links = self.links
        error = np.zeros(len(links)) if self.link_error is None else self.link_error
        keep = np.argsort(error)[::-1][:links_max] if links_max else np.arange(len(links))
        c = self.hierarchy.centroid
        points = np.stack([c[links.receiver[keep]], c[links.source[keep]]], axis=1)
        return (points.reshape(-1, 3), 2 * np.arange(1, len(keep) + 1, dtype=np.int64),
                np.arange(2 * len(keep), dtype=np.int64),
                {"form_factor": links.F[keep], "error": error[keep],
                 "visibility": links.V[keep]})

    def to_polydata(self):
        """The leaves as a ``pyvista.PolyData``, one polygon cell per leaf, metres.

        Returns
        -------
        pyvista.PolyData
            Cell arrays from ``cell_arrays``; field data ``surface_name_bytes`` and
            ``surface_name_offsets`` (``names_field``).
        """
        import pyvista as pv

        points, offsets, connectivity = self.leaf_cells()
        mesh = pv.PolyData(points, faces=_padded(offsets, connectivity))
        for name, values in self.cell_arrays().items():
            mesh.cell_data[name] = values
        mesh.field_data.update(names_field([s.name for s in self.scene.surfaces]))
        return mesh

    def links_polydata(self, links_max=None):
        """``link_lines(links_max)`` as a ``pyvista.PolyData`` of lines, metres, with its
        cell arrays."""
        import pyvista as pv

        points, offsets, connectivity, cell_data = self.link_lines(links_max)
        mesh = pv.PolyData(points, lines=_padded(offsets, connectivity))
        for name, values in cell_data.items():
            mesh.cell_data[name] = values
        return mesh

    def save(self, folder, links_max=None):
        """Write solution.vtp, stats.json and manifest.json into ``folder``.

        With importance sources also links.vtp, and image_NAME.npy, the
        (h, w, 3) radiance image of each camera source and view, W/(m^2 sr).

        The files are made in memory, written into a temporary folder beside
        ``folder`` and moved in by ``write_solution_folder``: a reader never
        takes half a solution for a whole one, a failure (a full disk) leaves
        the earlier solution readable, and the earlier solution's files the
        new one does not have (links.vtp, images) are removed.

        Parameters
        ----------
        folder : str or os.PathLike
            Created if missing.
        links_max : int, optional
            links.vtp keeps only this many links, those of largest error.

        Returns
        -------
        dict of str to pathlib.Path
            The files written, manifest.json last.

        Raises
        ------
        NonFiniteError
            A NaN or infinity in the statistics (JSON has neither).
        OSError
            The folder cannot be written, or has too little free space; the
            message names the file.
        """
        names = names_field([s.name for s in self.scene.surfaces])
        contents = {"solution.vtp": polydata_bytes(*self.leaf_cells(), self.cell_arrays(), names),
                    "stats.json": json_bytes(self.stats)}
        if self.link_error is not None:
            contents["links.vtp"] = polydata_bytes(*self.link_lines(links_max), cells="Lines")
        for name, image in self.images.items():
            contents[f"image_{name}.npy"] = npy_bytes(image)
        return write_solution_folder(Path(folder), contents)


def rgb(x):
    """Colour arrays as three channels: (..., 1) is repeated, (..., 3) kept."""
    x = np.asarray(x)
    return np.repeat(x, 3 // x.shape[-1], axis=-1)


def write_atomically(folder, writers):
    """Write files under temporary names in ``folder``, then rename them all.

    Parameters
    ----------
    folder : pathlib.Path
    writers : dict of str to callable
        File name -> function writing that file to the path it is given
        (the temporary path keeps the file's suffix, for writers that look at it).

    Returns
    -------
    dict of str to pathlib.Path
    """
    staged = {}
    try:
        for name, write in writers.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{Path(name).stem}.", suffix=Path(name).suffix,
                                       dir=folder)
            os.close(fd)
            staged[name] = Path(tmp)
            write(staged[name])
            os.chmod(staged[name], 0o666 & ~_umask())
    except BaseException:
        for tmp in staged.values():
            tmp.unlink(missing_ok=True)
        raise
    for name, tmp in staged.items():
        os.replace(tmp, folder / name)
    return {name: folder / name for name in writers}


#: The files a solve writes into its folder (``write_solution_folder``); any other file
#: there is the user's and is left alone.
MANIFEST = "manifest.json"
SOLUTION_FILES = ("solution.vtp", "stats.json", "links.vtp", "image_*.npy", MANIFEST)

#: Free space kept on the disk beyond the files' own size (file-system blocks and inodes).
_SPACE_MARGIN = 1 << 16


def names_field(names):
    """Names as field data VTK can hold whatever their script: UTF-8 bytes and offsets.

    VTK's string arrays take ASCII only; name ``i`` is the bytes
    ``surface_name_bytes[offsets[i]:offsets[i + 1]]``.

    Parameters
    ----------
    names : sequence of str

    Returns
    -------
    dict
        ``surface_name_bytes`` (b,) uint8 and ``surface_name_offsets`` (s + 1,) int64.

    Examples
    --------
    >>> field = names_field(["床", "a"])
    >>> names_from_field(field)
    ['床', 'a']
    """
    encoded = [name.encode("utf-8", "surrogatepass") for name in names]
    offsets = np.concatenate([[0], np.cumsum([len(e) for e in encoded], dtype=np.int64)])
    return {"surface_name_bytes": np.frombuffer(b"".join(encoded), np.uint8).copy(),
            "surface_name_offsets": offsets.astype(np.int64)}


def names_from_field(field_data):
    """The names ``names_field`` stored in ``field_data`` (a mapping), or None without them."""
    if "surface_name_bytes" not in field_data or "surface_name_offsets" not in field_data:
        return None
    raw = np.asarray(field_data["surface_name_bytes"], np.uint8).tobytes()
    offsets = np.asarray(field_data["surface_name_offsets"], np.int64)
    return [raw[a:b].decode("utf-8", "surrogatepass") for a, b in zip(offsets[:-1], offsets[1:])]


def _padded(offsets, connectivity):
    """Cells in pyvista's padded form, each cell's point count before its ids: (c + k,) int64."""
    sizes = np.diff(offsets, prepend=0)
    return np.insert(connectivity, offsets - sizes, sizes)


def npy_bytes(array):
    """An array as the bytes of a .npy file."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def json_bytes(stats):
    """stats as JSON text (UTF-8); NonFiniteError naming the first NaN or infinity.

    JSON has neither: ``json.dumps`` would write ``NaN`` and ``Infinity``,
    which other readers refuse.
    """
    bad = _non_finite(stats, "")
    if bad is not None:
        raise NonFiniteError(f"stats.json: {bad} is not finite")
    return json.dumps(stats, indent=2, allow_nan=False).encode("utf-8")


def _non_finite(value, where):
    """The key path of the first non-finite float in nested dicts and lists, else None."""
    if isinstance(value, dict):
        items = ((f"{where}.{k}" if where else str(k), v) for k, v in value.items())
    elif isinstance(value, (list, tuple)):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(value))
    else:
        return where if isinstance(value, float) and not math.isfinite(value) else None
    return next((bad for key, v in items if (bad := _non_finite(v, key)) is not None), None)


def write_solution_folder(folder, contents):
    """Replace a solve's files in ``folder`` by ``contents``, as one step for readers.

    The files go into a temporary folder beside ``folder`` (after a check that
    the disk has room for them), then ``manifest.json`` in ``folder`` is marked
    incomplete, the files are renamed in, the old solution's files that
    ``contents`` lacks are removed, and the manifest is renamed in last, naming
    the files and their sizes. A reader (``hradviz.results.load_result``) that
    finds the manifest incomplete, or a file of another size, knows the folder
    holds no whole solution; one killed at any point leaves either the old
    solution, untouched, or that mark.

    Parameters
    ----------
    folder : pathlib.Path
        Created if missing; files other than ``SOLUTION_FILES`` are left alone.
    contents : dict of str to bytes
        File name -> content.

    Returns
    -------
    dict of str to pathlib.Path
        The files written, the manifest last.

    Raises
    ------
    OSError
        The message names the folder or file at fault; nothing in ``folder``
        has changed.
    """
    folder.mkdir(parents=True, exist_ok=True)
    sizes = {name: len(data) for name, data in contents.items()}
    manifest = {MANIFEST: _manifest(sizes), f".{MANIFEST}.writing": _manifest(None)}
    staged = _stage(folder, {**contents, **manifest})
    try:
        os.replace(staged / f".{MANIFEST}.writing", folder / MANIFEST)
        for name in contents:
            os.replace(staged / name, folder / name)
        for old in _solution_files(folder):
            if old.name not in contents and old.name != MANIFEST:
                old.unlink(missing_ok=True)
        os.replace(staged / MANIFEST, folder / MANIFEST)
    finally:
        shutil.rmtree(staged, ignore_errors=True)
    return {name: folder / name for name in [*contents, MANIFEST]}


def _manifest(sizes):
    """manifest.json's bytes: complete with each file's size, or (None) the mark of a
    folder being written."""
    files = {} if sizes is None else {name: {"bytes": n} for name, n in sizes.items()}
    return json.dumps({"complete": sizes is not None, "files": files}, indent=2).encode()


def _solution_files(folder):
    """The files in ``folder`` named as a solve's files are (``SOLUTION_FILES``)."""
    return [path for pattern in SOLUTION_FILES for path in folder.glob(pattern)
            if path.is_file()]


def _stage(folder, contents):
    """A temporary folder beside ``folder`` holding ``contents``; OSError naming the file
    of ``folder`` that could not be written (it is removed again)."""
    need = sum(len(data) for data in contents.values()) + _SPACE_MARGIN
    free = shutil.disk_usage(folder.parent).free
    if free < need:
        raise OSError(errno.ENOSPC, f"{folder}: the solution needs {need / 2**20:.1f} MiB "
                                    f"but its disk has {free / 2**20:.1f} MiB free")
    staged = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    try:
        for name, data in contents.items():
            try:
                with open(staged / name, "wb") as file:
                    file.write(data)
            except OSError as error:
                raise OSError(error.errno, f"{folder / name}: cannot be written: "
                                           f"{error.strerror}") from None
            os.chmod(staged / name, 0o666 & ~_umask())
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    return staged


def _umask():
    """The process umask (mkstemp creates files 0600; outputs should be as usual)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_finite(values, leaves, h, what):
    """Raise NonFiniteError naming the first leaf where ``values`` is NaN or infinite."""
    bad = ~np.isfinite(values).reshape(len(values), -1).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise NonFiniteError(f"{what} is not finite on {int(bad.sum())} elements, first "
                             f"element {int(leaves[k])} (surface {int(h.surface[leaves[k]])})")
