"""The notebook route of docs/serve.md: its code, run in a Jupyter kernel as written there."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

import solver

ROOT = Path(__file__).resolve().parents[2]
#: The documented notebook cells: the python blocks of docs/serve.md's notebook section.
SECTION = "## In a Jupyter notebook"
#: What the kernel may take: a kernel's start and two trame servers' in a loaded CI box.
TIMEOUT = 120


def notebook_cells():
    """The python code blocks of docs/serve.md after its notebook heading, in order."""
    text = (ROOT / "docs" / "serve.md").read_text()
    return re.findall(r"```python\n(.*?)```", text[text.index(SECTION):], flags=re.S)


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """The folders the documented cells name: the Cornell box by importance and by hr,
    coarsely and without the final gather (what is shown is not what is tested)."""
    scene = solver.load_scene(str(ROOT / "data" / "cornell.toml"))
    folders = {}
    for name, method, tol in (("cornell", "importance", 3e-2), ("cornell_hr", "hr", 1e-1)):
        folders[f"out/{name}"] = tmp_path_factory.mktemp(name)
        solver.solve(scene, method=method, tol=tol, final_gather=False).save(
            folders[f"out/{name}"])
    return folders


def test_the_documented_notebook_cells_run_and_show_their_widgets(solved):
    import nbformat
    from nbclient import NotebookClient

    cells = notebook_cells()
    assert len(cells) == 2, "docs/serve.md shows the page and one picture"
    notebook = nbformat.v4.new_notebook()
    for code in cells:
        # the folders the documentation names are this test's solutions
        for name, folder in sorted(solved.items(), key=lambda item: -len(item[0])):
            code = code.replace(f'"{name}"', repr(str(folder)))
        notebook.cells.append(nbformat.v4.new_code_cell(code))
    # from the clone's root, so the kernel imports this hradviz; errors raise CellExecutionError
    NotebookClient(notebook, timeout=TIMEOUT, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()
    page, picture = ([o for o in cell.outputs if o.output_type == "display_data"]
                     for cell in notebook.cells)
    # the page: an iframe on the kernel's trame server, on this machine
    widget = next(o for o in page if "application/vnd.jupyter.widget-view+json" in o.data)
    assert re.search(r'src="http://(localhost|127\.0\.0\.1):\d+/', widget.data["text/plain"])
    # the picture: pyvista's trame widget, rendered in the kernel
    assert any("application/vnd.jupyter.widget-view+json" in o.data
               and "trame_pyvista" in o.data["text/plain"] for o in picture)
