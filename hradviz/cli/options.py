"""Options more than one subcommand takes, and their checks (UsageError: exit status 2)."""
from __future__ import annotations

import argparse
import math

from hradviz.errors import UsageError


def positive(kind, least):
    """An argparse type: a finite number of ``kind`` no smaller than ``least``."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be >= {least}, got {text!r}") \
                from None
        if not (value >= least and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be >= {least} and finite, got {text}")
        return value
    return parse


def add_view_options(parser, what, picture, size):
    """--camera and --size."""
    parser.add_argument("--camera", default=None,
                        help=f"camera importance source {what} (PATH[i]: frame i of a camera "
                             "path; 'isometric': an outside view); default the first camera, "
                             "else isometric")
    parser.add_argument("--size", default=size, metavar="WxH",
                        help=f"{picture} width x height in pixels (default {size})")


def add_picture_options(parser, edges=True):
    """--exposure, --flat, --no-overlays (and --edges)."""
    parser.add_argument("--exposure", default=None, metavar="E",
                        help="radiance times E (m² sr/W) is what the tone curve takes "
                             "(default: the 99th percentile of luminance maps to 2; "
                             "docs/cli.md)")
    parser.add_argument("--flat", action="store_true",
                        help="the leaves as they are: no final gather, no interpolation")
    parser.add_argument("--no-overlays", dest="overlays", action="store_false",
                        help="do not draw the importance sources")
    if edges:
        parser.add_argument("--edges", action="store_true", help="draw the element mesh")


def parse_size(text):
    """``"WxH"`` -> (W, H), each a whole number from 16 to 16384; UsageError otherwise."""
    parts = text.lower().split("x")
    try:
        size = tuple(int(p) for p in parts)
    except ValueError:
        size = ()
    if len(size) != 2 or not all(16 <= s <= 16384 for s in size):
        raise UsageError(f"--size must be WIDTHxHEIGHT in pixels, each 16 to 16384, "
                         f"not {text!r}")
    return size


def parse_exposure(text):
    """A positive finite float from ``--exposure``, None if not given; UsageError otherwise."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and math.isfinite(value)):
        raise UsageError(f"--exposure must be a positive number, not {text!r}")
    return value
