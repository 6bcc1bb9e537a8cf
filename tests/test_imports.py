"""No import circles: the imports between the modules of solver and hradviz form no cycle.

Every import statement counts, those inside functions too (a lazy import that
keeps a circle from failing at start-up is still a circle: the modules cannot
be understood, or moved, one without the other). ``from P import x`` counts as
an import of ``P.x`` when that is a module, else of ``P``.
"""
from __future__ import annotations

import ast
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("solver", "hradviz")


def module_files(root, packages):
    """{module name: path} of every ``.py`` file of the packages under ``root``."""
    files = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def _absolute(node, package):
    """The module an ``ImportFrom`` names, relative imports resolved against ``package``."""
    if not node.level:
        return node.module
    base = package.split(".")[:len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imported(name, path, modules):
    """The modules of ``modules`` that module ``name`` (file ``path``) imports anywhere."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, package)
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return (found & set(modules)) - {name}


def import_cycle(root, packages=PACKAGES):
    """One import cycle among the packages' modules as a list of names (first repeated
    last), or [] when the import graph is acyclic."""
    modules = module_files(root, packages)
    graph = {name: sorted(imported(name, path, modules)) for name, path in modules.items()}
    state = dict.fromkeys(graph, 0)  # 0 unseen, 1 on the current path, 2 done

    def visit(node, path):
        state[node] = 1
        path.append(node)
        for nxt in graph[node]:
            if state[nxt] == 1:
                return path[path.index(nxt):] + [nxt]
            if state[nxt] == 0 and (cycle := visit(nxt, path)):
                return cycle
        state[node] = 2
        path.pop()
        return []

    for start in graph:
        if state[start] == 0 and (cycle := visit(start, [])):
            return cycle
    return []


def test_solver_and_hradviz_have_no_import_cycle():
    cycle = import_cycle(ROOT)
    assert cycle == [], "import cycle: " + " -> ".join(cycle)


def _package(root, files):
    """Write a package ``pkg`` of the given {file name: source} under ``root``."""
    (root / "pkg" / "sub").mkdir(parents=True)
    for name, text in {"__init__.py": "", "sub/__init__.py": "", **files}.items():
        (root / "pkg" / name).write_text(textwrap.dedent(text))


@pytest.mark.parametrize("files, cycle", [
    # a function-level import closes the circle (the kind a lazy import hides)
    ({"a.py": "from .b import f\n", "b.py": "def f():\n    from .a import g\n"},
     ["pkg.a", "pkg.b", "pkg.a"]),
    # absolute imports, a package's __init__, and `from package import module`
    ({"a.py": "import pkg.sub.c\n", "sub/c.py": "from pkg import d\n",
      "d.py": "from pkg.sub import c\n"}, ["pkg.sub.c", "pkg.d", "pkg.sub.c"]),
    ({"sub/__init__.py": "from ..a import x\n", "a.py": "def x():\n    from . import sub\n"},
     ["pkg.a", "pkg.sub", "pkg.a"]),
])
def test_a_cycle_is_found(tmp_path, files, cycle):
    """The check fails on circles in a small package written for it."""
    _package(tmp_path, files)
    assert import_cycle(tmp_path, ("pkg",)) == cycle


def test_imports_that_flow_one_way_are_no_cycle(tmp_path):
    _package(tmp_path, {"a.py": "from .b import f\nfrom . import sub\n",
                        "b.py": "def f():\n    from .sub import c\n",
                        "sub/c.py": "import numpy\n"})
    assert import_cycle(tmp_path, ("pkg",)) == []
