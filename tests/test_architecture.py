"""The house's import rules (DESIGN.md), read from the source files: the DMP and Control
Basis packages are peers, their join lives above them, the library never reaches into the
problems, problems are flat scripts, and benchmarks and notebooks use no problem internals."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(source: str, module: str, package: bool) -> set[str]:
    """Every module a source imports (relative imports resolved against ``module``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + package]
                stem = ".".join([*base, node.module] if node.module else base)
            else:
                stem = node.module or ""
            names.add(stem)
            names |= {f"{stem}.{alias.name}" for alias in node.names}
    return names


def _sources(folder: str) -> dict[str, set[str]]:
    found = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        module = _module(path)
        found[module] = _imports(path.read_text(), module, path.name == "__init__.py")
    return found


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _violations(sources: dict[str, set[str]], rule) -> list[str]:
    return sorted(f"{m} imports {n}" for m, names in sources.items() for n in names if rule(m, n))


LIBRARY = _sources("cbopt")


@pytest.mark.parametrize(
    ("owner", "forbidden"),
    [("cbopt.dmp", "cbopt.sim"), ("cbopt.dmp", "cbopt.cb"), ("cbopt.dmp", "cbopt.execution"),
     ("cbopt.cb", "cbopt.dmp"), ("cbopt.cb", "cbopt.execution"), ("cbopt.sim", "cbopt.cb"),
     ("cbopt.sim", "cbopt.dmp"), ("cbopt.sim", "cbopt.execution")],
)  # fmt: skip
def test_lower_floors_do_not_import_higher_ones(owner, forbidden):
    assert _violations(LIBRARY, lambda m, n: _within(m, owner) and _within(n, forbidden)) == []


def test_the_library_never_imports_problems():
    # cbopt.cli is the command that runs them
    assert _violations(LIBRARY, lambda m, n: m != "cbopt.cli" and _within(n, "problems")) == []


def test_nothing_below_viz_draws():
    def draws(m: str, n: str) -> bool:
        below = not _within(m, "cbopt.viz") and m != "cbopt.cli"
        return below and n.split(".")[0] in ("meshcat", "matplotlib")

    assert _violations(LIBRARY, draws) == []


def test_a_problem_imports_no_other_problem():
    sources = _sources("problems")
    for module in sources:
        assert not module.split(".")[-1].startswith("_") or module == "problems", module

    def rule(m: str, n: str) -> bool:
        return m != "problems" and _within(n, "problems") and n not in (
            "problems", "problems.command_line", "problems.write_metrics"
        )  # fmt: skip

    assert _violations(sources, rule) == []


def _notebook_sources() -> dict[str, set[str]]:
    found = {}
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code").replace(
            "%matplotlib inline", ""
        )
        found[path.name] = _imports(code, "notebook", False)
    return found


def test_benchmarks_and_notebooks_use_no_problem_internals():
    sources = {**_sources("benchmarks"), **_notebook_sources()}
    assert sources

    def internal(m: str, n: str) -> bool:
        return _within(n, "problems") and any(p.startswith("_") for p in n.split(".")[1:])

    assert _violations(sources, internal) == []


def test_the_rules_catch_a_violation():
    """The checker itself: a source that breaks each rule is caught."""
    bad = _imports("from cbopt.sim import Simulator\nimport problems._box_task\n", "x", False)
    assert "cbopt.sim" in bad and "problems._box_task" in bad
    relative = _imports("from ..cb import stack\n", "cbopt.dmp.enforce", False)
    assert "cbopt.cb" in relative and "cbopt.cb.stack" in relative
