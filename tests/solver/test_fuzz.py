"""Fuzzing the scene readers: every input loads, or raises one SceneError of one line.

Hypothesis writes TOML, OBJ (with an MTL) and MGF files from the readers' own keywords,
with values from the awkward ends (NaN, infinities, 1e308, huge counts, Unicode, empty
strings, wrong types) and from random bytes; any other exception, a message of more than
one line, or a warning other than one line of the MGF reader's is a failure. Most
fields are drawn good, so that a fair share of the scenes load (at 100 examples,
derandomized: about 10% of the TOML scenes, half the OBJ and MGF ones) and the rest fail
deep in the readers; the example counts keep the file under a minute on the CI machines
(25-33 s at load 8).
"""
from __future__ import annotations

import json
import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solver.errors import SceneError
from solver.mgf import MGFWarning
from solver.scene import Scene
from solver.scene_loader import load_scene

FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**20, 10**20),
    st.sampled_from([0.0, -0.0, 1.0, 0.5, 1e-320, 1e308, -1e308, 1e12, 1e13, 2**63, -1]))
WORDS = st.one_of(st.text(max_size=8), st.sampled_from(["", "床 ☃", "a\nb", "x" * 300, "-"]))


def load_or_refuse(path):
    """Load ``path``; a SceneError must be one line, a warning one line of the MGF reader."""
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        try:
            scene = load_scene(path)
        except SceneError as error:
            assert "\n" not in str(error), str(error)
        else:
            assert isinstance(scene, Scene) and scene.surfaces
    for w in record:
        assert issubclass(w.category, MGFWarning) and "\n" not in str(w.message), w


def write(folders, name, data):
    """``data`` (str or bytes) as file ``name`` in a fresh folder of ``folders`` (pytest's
    tmp_path_factory: hypothesis runs many examples per test); returns its Path."""
    path = folders.mktemp("fuzz") / name
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8", errors="surrogatepass")
    else:
        path.write_bytes(data)
    return path


# --- TOML ---------------------------------------------------------------------------------------


def toml_value(value):
    """A Python value as a TOML literal (floats as TOML spells nan and inf)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(value, "nan" if value != value
                                                                else repr(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON's escapes are TOML's
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"


def mostly(good, bad):
    """``good`` nine times in ten, else ``bad``: with several fields a scene, enough scenes
    are good up to one field to reach deep into the readers."""
    return st.integers(0, 9).flatmap(lambda i: bad if i == 0 else good)


COORDINATE = st.floats(-10, 10, allow_nan=False).map(lambda x: round(x, 2))
POINT = st.lists(COORDINATE, min_size=3, max_size=3)


@st.composite
def polygons(draw):
    """A triangle (any three points), a rectangle, a bow-tie, or a random ring."""
    kind = draw(st.sampled_from(["triangle", "rectangle", "bowtie", "ring"]))
    if kind == "triangle":
        return draw(st.lists(POINT, min_size=3, max_size=3))
    x, y, z = draw(POINT)
    w, h = draw(st.floats(0.01, 5)), draw(st.floats(0.01, 5))
    corners = [[x, y, z], [x + w, y, z], [x + w, y + h, z], [x, y + h, z]]
    if kind == "bowtie":
        corners[1], corners[2] = corners[2], corners[1]
    if kind == "ring":
        corners = draw(st.lists(POINT, min_size=3, max_size=7))
    return corners


VERTEX = mostly(POINT, st.lists(NUMBERS, min_size=2, max_size=4))
SURFACE = st.fixed_dictionaries(
    {"reflectance": mostly(st.floats(0, 0.99), st.one_of(NUMBERS, VERTEX, WORDS)),
     "polygons": mostly(st.lists(polygons(), min_size=1, max_size=3),
                        st.one_of(NUMBERS, WORDS, st.lists(st.lists(VERTEX, max_size=4),
                                                            max_size=2)))},
    optional={"emission": mostly(st.floats(0, 100), st.one_of(NUMBERS, VERTEX)),
              "two_sided": mostly(st.booleans(), NUMBERS),
              "remesh": mostly(st.floats(0.05, 5), st.one_of(NUMBERS, WORDS)),
              "transform": st.fixed_dictionaries({}, optional={
                  "scale": mostly(st.floats(-3, 3), st.one_of(NUMBERS, VERTEX)),
                  "rotate": VERTEX, "translate": VERTEX})})
FIELD = st.one_of(NUMBERS, WORDS, st.booleans(), st.lists(NUMBERS, max_size=4))
EXTRA = st.sampled_from(["near", "min", "max", "samples", "surfaces", "frames", "keyframes",
                         "direction", "half_angle"])
CAMERA = st.fixed_dictionaries(
    {"type": mostly(st.just("camera"), st.sampled_from(["path", "volume", "object", "lamp"])),
     "name": mostly(st.sampled_from(["c0", "c1"]), WORDS), "eye": VERTEX, "target": VERTEX,
     "up": mostly(st.just([0, 0, 1]), VERTEX), "fov": mostly(st.floats(1, 179), NUMBERS),
     "resolution": mostly(st.lists(st.integers(1, 8), min_size=2, max_size=2),
                          st.lists(NUMBERS, max_size=3))},
    optional={"near": mostly(st.floats(0, 1), NUMBERS)}).flatmap(
        lambda table: mostly(st.just(table), st.tuples(EXTRA, FIELD).map(
            lambda extra: {**table, extra[0]: extra[1]})))
@st.composite
def toml_scenes(draw):
    header = draw(st.fixed_dictionaries({"name": mostly(st.just("fuzz"), WORDS)}, optional={
        "unit": mostly(st.sampled_from(["m", "ft", "mm"]), WORDS),
        "combine": mostly(st.sampled_from(["max", "sum"]), WORDS),
        "mgf_sides": mostly(st.sampled_from([1, 2]), NUMBERS)}))
    lines = ["[scene]"] + [f"{k} = {toml_value(v)}" for k, v in header.items()]
    surfaces = draw(st.lists(SURFACE, min_size=1, max_size=3))
    for i, surface in enumerate(surfaces):
        surface["name"] = draw(mostly(st.just(f"s{i}"), st.one_of(WORDS, NUMBERS)))
    for table, items in (("surface", surfaces), ("importance", draw(st.lists(CAMERA,
                                                                             max_size=2)))):
        for item in items:
            lines += [f"[[{table}]]"] + [f"{k} = {toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


@FUZZ
@given(toml_scenes())
def test_toml_scenes_load_or_fail_with_one_line(tmp_path_factory, text):
    load_or_refuse(write(tmp_path_factory, "scene.toml", text))


@FUZZ
@given(st.one_of(st.binary(max_size=2000), st.text(max_size=400)))
def test_toml_noise_fails_with_one_line(tmp_path_factory, data):
    load_or_refuse(write(tmp_path_factory, "scene.toml", data))


# --- OBJ ----------------------------------------------------------------------------------------


def obj_number():
    return NUMBERS.map(lambda x: repr(x) if isinstance(x, float) else str(x))


def obj_vertex():
    return mostly(POINT.map(lambda v: "v " + " ".join(map(str, v))),
                  st.lists(obj_number(), min_size=1, max_size=4).map(lambda v: "v " + " ".join(v)))


OBJ_LINE = st.one_of(
    obj_vertex(), obj_vertex(),
    mostly(st.lists(st.integers(1, 6).map(str), min_size=3, max_size=5),
           st.lists(st.one_of(st.integers(-7, 8).map(str), st.sampled_from(["1/1", "x", "0"])),
                    min_size=1, max_size=6)).map(lambda f: "f " + " ".join(f)),
    st.sampled_from(["usemtl white", "usemtl lamp", "usemtl none", "mtllib missing.mtl",
                     "# comment", "o thing"]),
    WORDS)
MTL_LINE = st.one_of(
    st.sampled_from(["newmtl white", "newmtl lamp", "Kd 0.5 0.5 0.5", "Ke 1 1 1", "Kd 2"]),
    st.lists(obj_number(), min_size=1, max_size=4).flatmap(
        lambda v: st.sampled_from(["Kd ", "Ke "]).map(lambda k: k + " ".join(v))))
#: Six vertices and a material first, so that faces have something to use.
OBJ_START = "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nusemtl white\n"
MTL_START = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl lamp\nKd 0.1\nKe 5 5 5\n"


@FUZZ
@given(st.lists(OBJ_LINE, max_size=20), st.lists(MTL_LINE, max_size=8))
def test_obj_scenes_load_or_fail_with_one_line(tmp_path_factory, obj, mtl):
    path = write(tmp_path_factory, "scene.obj", OBJ_START + "\n".join(obj) + "\nf 1 2 3\n")
    (path.parent / "scene.mtl").write_text(MTL_START + "\n".join(mtl) + "\n",
                                           encoding="utf-8", errors="surrogatepass")
    load_or_refuse(path)


# --- MGF ----------------------------------------------------------------------------------------


MGF_LINE = st.one_of(
    st.sampled_from(["v a =", "v b =", "v c =", "v d =", "p 0 0 0", "p 1 0 0", "p 1 1 0",
                     "n 0 0 1", "f a b c", "f a b c d", "f a a a", "m x =", "m", "c", "o obj",
                     "o", "xf", "sides 2", "cxy 0.3 0.3", "rd 0.5", "ed 100", "i missing.mgf",
                     "i self.mgf", "sph a 1", "cyl a 1 b", "cone a 1 b 0", "ring a 0 1",
                     "torus a 1 2", "prism a b c 1", "cct 3000", "cspec 400 700 1 2",
                     "cmix 1 x 1 y"]),
    st.tuples(st.sampled_from(["p", "n", "rd", "ed", "cxy", "sph", "xf -t", "xf -s", "xf -rx",
                               "xf -a", "xf -i", "cct", "rs", "td", "ts", "f", "zz"]),
              st.lists(obj_number(), max_size=4)).map(lambda t: " ".join([t[0], *t[1]])),
    WORDS)


#: Four vertices, a material and a face first: what the lines after it change or break.
MGF_START = ("v a =\n\tp 0 0 0\n\tn 0 0 1\nv b =\n\tp 1 0 0\nv c =\n\tp 1 1 0\nv d =\n"
             "\tp 0 1 0\nm x =\n\trd 0.5\nf a b c d\n")


@FUZZ
@given(st.lists(MGF_LINE, max_size=25))
def test_mgf_scenes_load_or_fail_with_one_line(tmp_path_factory, lines):
    load_or_refuse(write(tmp_path_factory, "self.mgf", MGF_START + "\n".join(lines) + "\n"))


@FUZZ
@given(st.binary(max_size=3000))
def test_mgf_noise_fails_with_one_line(tmp_path_factory, data):
    load_or_refuse(write(tmp_path_factory, "noise.mgf", data))
