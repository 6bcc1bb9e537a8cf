"""Radiance to display colours: exposure, an extended Reinhard curve, sRGB.

Every radiance picture goes through one operator (``tone_map``), per channel:

1. ``x = exposure * L``, L the radiance in W/(m² sr). The automatic exposure
   (``auto_exposure``, ``image_exposure``) maps the 99th percentile of the
   luminance to ``KEY`` (the picture's bright walls, not its lamps).
2. ``y = x (1 + x / w²) / (1 + x)`` (Reinhard, Stark, Shirley and Ferwerda
   2002, extended form) with the white point ``w`` the largest ``x`` of the
   picture (at least 1): the brightest value maps to 1 and nothing beyond it,
   so no channel clips; with ``w = 1`` the curve is the identity on [0, 1].
3. The sRGB transfer curve (IEC 61966-2-1), rounded to 8 bits.
"""
from __future__ import annotations

import numpy as np

__all__ = ["KEY", "LUMINANCE", "auto_exposure", "image_exposure", "srgb_encode", "tone_map",
           "white_point"]

#: Rec. 709 / sRGB luminance weights of linear RGB.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: Where the automatic exposure puts the 99th percentile of luminance (x = 2 is y = 2/3
#: with w >> 1: bright, with the curve's shoulder left for what is brighter).
KEY = 2.0
#: The percentile of luminance the automatic exposure maps to ``KEY``.
PERCENTILE = 99.0


def srgb_encode(linear):
    """The sRGB transfer curve (IEC 61966-2-1) of linear values in [0, 1] (clipped).

    Examples
    --------
    >>> float(srgb_encode(0.5).round(4))
    0.7354
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def luminance(radiance):
    """(n,) float64: Rec. 709 luminance of (n, 3) linear RGB (the mean of other widths)."""
    radiance = np.asarray(radiance, dtype=np.float64).reshape(len(radiance), -1)
    return radiance @ LUMINANCE if radiance.shape[1] == 3 else radiance.mean(axis=1)


def _weighted_percentile(values, weights, q):
    """The ``q``-th percentile (0-100) of ``values`` weighted by ``weights``."""
    order = np.argsort(values)
    v, w = values[order], weights[order]
    cum = np.cumsum(w)
    if cum[-1] <= 0:
        return float(np.percentile(values, q))
    return float(v[min(np.searchsorted(cum, q / 100 * cum[-1]), len(v) - 1)])


def auto_exposure(radiance, emission=None, area=None, percentile=PERCENTILE):
    """The exposure that maps the ``percentile`` of non-emitter luminance to ``KEY``.

    Parameters
    ----------
    radiance : (n, 3) float64, W/(m² sr)
    emission : (n, 3) float64, optional
        Cells that emit are left out (they would set the exposure to the lamp).
    area : (n,) float64, m², optional
        Percentile weights (so that a finely refined corner does not count more).
    percentile : float

    Returns
    -------
    float, m² sr / W
        1 if every value is black.

    Examples
    --------
    >>> auto_exposure(np.array([[0.5, 0.5, 0.5], [2.0, 2.0, 2.0]]), percentile=100)
    1.0
    """
    lum = luminance(radiance)
    keep = np.ones(len(lum), bool)
    if emission is not None:
        keep = ~(np.asarray(emission).reshape(len(lum), -1) > 0).any(axis=1)
        keep = keep if keep.any() else np.ones(len(lum), bool)
    weights = np.ones(len(lum)) if area is None else np.asarray(area, float)
    level = _weighted_percentile(lum[keep], weights[keep], percentile) if keep.any() else 0.0
    if not np.isfinite(level) or level <= 0:
        level = float(lum.max()) if len(lum) else 0.0
    return KEY / level if np.isfinite(level) and level > 0 else 1.0


def image_exposure(image):
    """``auto_exposure`` of a camera image: the percentile over the pixels that see something.

    Parameters
    ----------
    image : (h, w, 3) float64, W/(m² sr)

    Returns
    -------
    float, m² sr / W
    """
    pixels = np.asarray(image, dtype=np.float64).reshape(-1, np.shape(image)[-1])
    seen = luminance(pixels) > 0
    return auto_exposure(pixels[seen] if seen.any() else pixels)


def white_point(radiance, exposure):
    """The curve's white point: the largest exposed value, at least 1 (dimensionless)."""
    x = exposure * np.asarray(radiance, dtype=np.float64)
    top = float(np.nanmax(x)) if x.size else 1.0
    return max(top, 1.0) if np.isfinite(top) else 1.0


def tone_map(radiance, exposure, white=None):
    """Linear radiance to display sRGB, 8 bits: exposure, extended Reinhard, sRGB.

    Parameters
    ----------
    radiance : (..., 3) float64, W/(m² sr)
    exposure : float, m² sr / W
        Radiance times exposure is the value the curve takes.
    white : float, optional
        The exposed value shown as full white (default ``white_point``: the
        largest, so that nothing clips).

    Returns
    -------
    (..., 3) uint8

    Examples
    --------
    >>> tone_map(np.array([[0.0, 0.5, 4.0]]), 0.5).tolist()
    [[0, 127, 255]]
    >>> tone_map(np.array([[0.1, 0.2, 0.3]]), 1.0).tolist()   # w = 1: linear, then sRGB
    [[89, 124, 149]]
    """
    x = exposure * np.asarray(radiance, dtype=np.float64)
    w = white_point(radiance, exposure) if white is None else float(white)
    y = x * (1.0 + x / (w * w)) / (1.0 + x)
    return np.round(255 * srgb_encode(y)).astype(np.uint8)
