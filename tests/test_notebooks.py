"""The notebooks run and show what they compute: each is executed as a reader runs it (by
nbclient, the machinery nbmake uses) and every cell that draws a figure must have an
``image/png`` output — a figure stored as ``text/plain`` (``<Figure size 640x520 with 2
Axes>``) is a figure nobody sees. The markdown must hold no control character (``\\t`` in
``$\\tau$`` read as a TAB)."""

from __future__ import annotations

import json
import re
import unicodedata
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
#: A code cell that calls one of these draws a figure.
DRAWS = re.compile(r"\bplot_\w+\(|\bFigure\(")
UNSHOWN = re.compile(r"<Figure size \d+x\d+ with \d+ Axes>")


def _source(cell) -> str:
    return "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_markdown_has_no_control_characters(path):
    for k, cell in enumerate(json.loads(path.read_text(encoding="utf-8"))["cells"]):
        if cell["cell_type"] == "markdown":
            bad = {c for c in _source(cell) if unicodedata.category(c) == "Cc" and c != "\n"}
            assert not bad, f"cell {k}: control characters {sorted(map(repr, bad))}"


@pytest.fixture(scope="module", params=NOTEBOOKS, ids=lambda p: p.name)
def executed(request) -> nbformat.NotebookNode:
    path = request.param
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(notebook, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()  # fmt: skip
    return notebook


def test_every_figure_is_shown_inline(executed):
    assert NOTEBOOKS, "no notebooks found"
    drawing = 0
    for k, cell in enumerate(executed.cells):
        if cell.cell_type != "code":
            continue
        data = [out.get("data", {}) for out in cell.outputs]
        for item in data:
            shown = "image/png" in item or not UNSHOWN.search(str(item.get("text/plain", "")))
            assert shown, f"cell {k} stores a figure as text, not an image: {item['text/plain']}"
        if DRAWS.search(cell.source):
            drawing += 1
            assert any("image/png" in item for item in data), f"cell {k} draws no image"
    assert drawing >= 2
