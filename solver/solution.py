"""A solved scene: leaf fields, links, statistics, and the files they are saved as."""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import DEFAULT_TOL
from .errors import NonFiniteError
from .scene import source_record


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
        Each camera's radiance image by ray casting the solution.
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

    @classmethod
    def from_state(cls, scene, config, state, T, B, peak_mb):
        """Collect the final fields and statistics of a solve."""
        h = state.h
        check_finite(B, T.leaves, h, "radiosity")
        tol = DEFAULT_TOL[config.method] if config.tol is None else config.tol
        sol = cls(scene, config, h, state.links, T.leaves, rgb(B),
                  rgb(state.E[h.surface[T.leaves]]), rgb(T.rho), rgb(T.irradiance(B)),
                  T.sent())
        sol.transport = T
        sol.stats = {
            "scene": scene.name, "method": config.method, "tol": tol,
            "seed": config.seed, "channels": B.shape[1], "elements": len(h),
            "leaves": len(T.leaves),
            "links": len(state.links), "rays": state.occluders.rays,
            "passes": state.progress.passes, "iterations": state.progress.iterations,
            "residual": state.progress.residual,
            "importance_residual": state.progress.importance_residual,
            "budget_reached": state.progress.budget_reached,
            "time_s": state.timer.report(), "peak_memory_mb": round(peak_mb, 1),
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

    def to_polydata(self):
        """The leaves as a ``pyvista.PolyData``, one polygon cell per leaf, metres.

        Returns
        -------
        pyvista.PolyData
            Cell arrays from ``cell_arrays``; field data ``surface_names``.
        """
        import pyvista as pv

        poly = self.hierarchy.vertices[self.leaves]
        n = len(poly)
        is_tri = self.hierarchy.is_tri[self.leaves]
        cells = np.column_stack([np.where(is_tri, 3, 4), 4 * np.arange(n)[:, None] + np.arange(4)])
        mask = np.ones_like(cells, bool)
        mask[is_tri, 4] = False
        mesh = pv.PolyData(poly.reshape(-1, 3), faces=cells[mask])
        for name, values in self.cell_arrays().items():
            mesh.cell_data[name] = values
        mesh.field_data["surface_names"] = np.array([s.name for s in self.scene.surfaces])
        return mesh

    def links_polydata(self, links_max=None):
        """The links as lines between element centroids, metres.

        Parameters
        ----------
        links_max : int, optional
            Keep only the links of largest error.

        Returns
        -------
        pyvista.PolyData
            Cell arrays ``form_factor``, ``error`` (0 without sensors) and ``visibility``.
        """
        import pyvista as pv

        links = self.links
        error = np.zeros(len(links)) if self.link_error is None else self.link_error
        keep = np.argsort(error)[::-1][:links_max] if links_max else np.arange(len(links))
        c = self.hierarchy.centroid
        points = np.stack([c[links.receiver[keep]], c[links.source[keep]]], axis=1)
        lines = np.column_stack([np.full(len(keep), 2), 2 * np.arange(len(keep)),
                                 2 * np.arange(len(keep)) + 1])
        mesh = pv.PolyData(points.reshape(-1, 3), lines=lines.ravel())
        mesh.cell_data["form_factor"] = links.F[keep]
        mesh.cell_data["error"] = error[keep]
        mesh.cell_data["visibility"] = links.V[keep]
        return mesh

    def save(self, folder, links_max=None):
        """Write solution.vtp and stats.json into ``folder``.

        With importance sources also links.vtp, and image_NAME.npy, the
        (h, w, 3) radiance image of each camera, W/(m^2 sr).

        Every file is written under a temporary name first and renamed once all
        are complete, so a failure leaves earlier output untouched.

        Parameters
        ----------
        folder : str or os.PathLike
            Created if missing.
        links_max : int, optional
            links.vtp keeps only this many links, those of largest error.

        Returns
        -------
        dict of str to pathlib.Path
            The files written.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        writers = {"solution.vtp": lambda p: self.to_polydata().save(p),
                   "stats.json": lambda p: p.write_text(json.dumps(self.stats, indent=2))}
        if self.link_error is not None:
            writers["links.vtp"] = lambda p: self.links_polydata(links_max).save(p)
        for name, image in self.images.items():
            writers[f"image_{name}.npy"] = lambda p, image=image: np.save(p, image)
        return write_atomically(folder, writers)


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
