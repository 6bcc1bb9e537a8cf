"""The counts the README and docs/cli.md quote are those ``python docs/make_images.py`` wrote.

The command takes minutes (four solves at their demo tolerances), so this reads what it
wrote, ``docs/img/numbers.json``, and the pictures it copied, and does not re-run it.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NUMBERS = json.loads((ROOT / "docs" / "img" / "numbers.json").read_text())
SCENES = NUMBERS["scenes"]


def text(name):
    """The file's words joined by single spaces (the quotes may break across lines)."""
    return " ".join((ROOT / name).read_text().split())


def surface(scene, name):
    return SCENES[scene]["surfaces"][name]


def test_numbers_are_the_commands():
    assert NUMBERS["command"] == "python docs/make_images.py"
    assert set(SCENES) == {"cornell", "museum", "theater", "gallery"}
    for scene in SCENES.values():
        leaves = sum(s["leaves"] for s in scene["surfaces"].values())
        assert leaves == scene["leaves"], "per-surface leaves add up to the solve's"


def test_readme_quotes_the_cornell_counts():
    cornell = SCENES["cornell"]
    readme = text("README.md")
    for quoted in (f"{cornell['leaves']:,} leaves", f"{cornell['links']:,} links",
                   f"{cornell['passes']} passes"):
        assert quoted in readme, quoted


@pytest.mark.parametrize("scene", ["cornell", "museum", "theater", "gallery"])
def test_cli_doc_quotes_each_scenes_counts(scene):
    doc = text("docs/cli.md")
    counts = SCENES[scene]
    assert f"{counts['leaves']:,} leaves" in doc
    assert f"{counts['links']:,} links" in doc


def test_cli_doc_quotes_the_densities():
    doc = text("docs/cli.md")
    cornell = {name: round(surface("cornell", name)["leaves_per_m2"])
               for name in ("floor", "back_wall", "green_wall")}
    quoted = [f"({cornell['floor']:,} leaves per m²)", f"({cornell['back_wall']:,} per m²)",
              f"({cornell['green_wall']:,} per m²)"]
    sculpture = surface("museum", "sculpture")
    share = 100 * sculpture["leaves"] / SCENES["museum"]["leaves"]
    quoted += [f"{sculpture['leaves']:,} ({share:.0f}%)",
               f"({round(sculpture['leaves_per_m2']):,} per m²"]
    for scene, name in (("museum", "wall_west"), ("theater", "back_wall"),
                        ("gallery", "end_east"), ("gallery", "end_west")):
        count = surface(scene, name)
        quoted.append(f"({count['leaves']} leaves on {count['area_m2']:.0f} m²)")
    missing = [q for q in quoted if q not in doc]
    assert missing == []


@pytest.mark.parametrize("name", ["demo_camera_cornell.png", "demo_object_museum.png",
                                  "demo_volume_theater.png", "demo_path_gallery.png",
                                  "animate_cornell.gif"])
def test_the_pictures_it_makes_are_there(name):
    assert (ROOT / "docs" / "img" / name).stat().st_size > 0
