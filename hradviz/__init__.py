"""hradviz: see how an importance-driven radiosity solution refines.

Examples
--------
>>> import hradviz
>>> result = hradviz.load_result("out/cornell")                       # doctest: +SKIP
>>> hradviz.plot(result, field="importance").screenshot("imp.png")    # doctest: +SKIP
>>> hradviz.figure(result).savefig("figure.pdf")                       # doctest: +SKIP
"""
from .figures import figure, picture, radiance_view, write_picture
from .plotting import plot
from .results import load_result
from .tonemap import tone_map

__all__ = ["figure", "load_result", "picture", "plot", "radiance_view", "tone_map",
           "write_picture"]
