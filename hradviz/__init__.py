"""hradviz: see how an importance-driven radiosity solution refines.

Examples
--------
>>> import hradviz
>>> result = hradviz.load_result("out/cornell")                       # doctest: +SKIP
>>> hradviz.plot(result, field="importance").screenshot("imp.png")    # doctest: +SKIP
>>> hradviz.figure(result).screenshot("figure.png")                    # doctest: +SKIP
"""
from .plotting import figure, plot
from .results import load_result

__all__ = ["figure", "load_result", "plot"]
