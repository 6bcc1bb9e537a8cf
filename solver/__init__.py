"""Importance-driven hierarchical radiosity (Hanrahan et al. 1991; Smits et al. 1992).

Data flow one way: scene -> prepared geometry -> hierarchy and links -> solution.

Examples
--------
>>> import solver
>>> scene = solver.load_scene("data/cornell.toml")          # doctest: +SKIP
>>> solution = solver.solve(scene, method="hr")              # doctest: +SKIP
>>> solution.save("out/cornell")                             # doctest: +SKIP
"""
from .config import SolverConfig
from .errors import BudgetError, NonFiniteError, SceneError
from .scene import Scene, Surface
from .scene_loader import load_scene, make_surface
from .solution import Solution
from .solve import solve
from .views import gather_views

__all__ = ["BudgetError", "NonFiniteError", "Scene", "SceneError", "Solution", "SolverConfig",
           "Surface", "gather_views", "load_scene", "make_surface", "solve"]
