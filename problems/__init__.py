"""Problem-definition scripts: each module here is one problem.

A problem module has ``run(out_dir, *, quick=False, progress=True) -> dict`` (it writes its
figures, meshcat HTML and ``metrics.json`` into ``out_dir``, through :mod:`cbopt.files`, and
returns the metrics), a ``main()`` so that ``python -m problems.NAME`` and ``cbopt run
NAME`` both work, a docstring whose first paragraph says what it does and ``RUN_TIME_S``,
how long its default run takes (measured). Both commands write the report atomically
(:func:`cbopt.files.report_folder`): into a hidden partial folder beside ``out_dir``, put
in its place only once complete, so a run that fails or is interrupted leaves an older
report there whole; and both add ``index.html``, a page with every figure, a link to every
scene and the metrics (:func:`write_index`).
"""

from __future__ import annotations

import argparse
import ast
import html
import importlib
import pkgutil
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

from cbopt import files
from cbopt.errors import InputError, UnknownNameError, WriteError

HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the problems (the modules of this package)."""
    return sorted(m.name for m in pkgutil.iter_modules([str(HERE)]) if not m.name.startswith("_"))


def check_name(name: str) -> str:
    """``name`` if it is a problem's, else :class:`~cbopt.errors.UnknownNameError` (with the
    closest names); the module is not imported (``cbopt run`` checks its arguments first)."""
    if name not in available():
        raise UnknownNameError("problem", name, available())
    return name


def load(name: str) -> ModuleType:
    """The module of a problem."""
    return importlib.import_module(f"problems.{check_name(name)}")


class ProblemInfo(NamedTuple):
    """What ``cbopt list`` says about a problem: its ``name``, its ``description`` (the
    first paragraph of its docstring, as plain text) and ``run_time_s``, how long its
    default run takes (s, measured; ``None`` if the module does not say)."""

    name: str
    description: str
    run_time_s: float | None


def describe(name: str) -> ProblemInfo:
    """A problem's :class:`ProblemInfo`, read from its source without importing it (so
    ``cbopt list`` is quick)."""
    tree = ast.parse((HERE / f"{check_name(name)}.py").read_text(encoding="utf-8"))
    doc = ast.get_docstring(tree) or name
    run_time = None
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "RUN_TIME_S" for t in targets):
                run_time = float(ast.literal_eval(node.value))  # type: ignore[arg-type]
    return ProblemInfo(name, plain_text(doc.split("\n\n")[0]), run_time)


def plain_text(text: str) -> str:
    """reStructuredText as it reads in a terminal: ````code```` and roles such as
    ``:func:`~cbopt.execution.run_program``` lose their markup (a ``~`` keeps the last
    name), ``**bold**`` its stars; lines are joined into one."""
    text = re.sub(r":[a-z]+:`~[\w.]*?(\w+)`", r"\1", text)
    text = re.sub(r":[a-z]+:`([^`<]*?)(?: <[^>]*>)?`", r"\1", text)
    text = re.sub(r"``([^`]*)``", r"\1", text)
    text = re.sub(r"\*\*([^*]*)\*\*", r"\1", text)
    return " ".join(text.split())


def run(name: str, out_dir: str | Path, **options: Any) -> dict:
    """Run a problem, writing its report into ``out_dir`` atomically (see the module
    docstring); return its metrics."""
    module = load(name)
    with files.report_folder(out_dir, what=f"the report of {name}") as folder:
        metrics = module.run(folder, **options)
        write_index(folder, name)
    return metrics


#: The report page :func:`write_index` writes.
INDEX = "index.html"


def write_index(folder: Path, name: str) -> Path:
    """Write ``index.html`` into a report folder: the problem's description, every PNG
    figure, a link to every HTML scene and ``metrics.json``, as they are in the folder."""
    info = describe(name)
    shown = sorted(p.name for p in folder.iterdir() if p.is_file())
    figures = "\n".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(f)}">'
                         f"<figcaption>{html.escape(f)}</figcaption></figure>"
                         for f in shown if f.endswith(".png"))  # fmt: skip
    scenes = "\n".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>'
                        for f in shown if f.endswith(".html") and f != INDEX)  # fmt: skip
    metrics = folder / "metrics.json"
    text = metrics.read_text(encoding="utf-8") if metrics.is_file() else "{}"
    page = _INDEX.format(name=html.escape(name), description=html.escape(info.description),
                         figures=figures, scenes=scenes or "<li>none</li>",
                         metrics=html.escape(text))  # fmt: skip
    return files.write_text(folder / INDEX, page, what="the report page")


_INDEX = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>cbopt — {name}</title>
<style>body {{ font-family: sans-serif; margin: 2em; max-width: 70em; }}
img {{ max-width: 100%; }} figure {{ margin: 1.5em 0; }} pre {{ background: #f4f5f7; }}
</style></head>
<body>
<h1>{name}</h1>
<p>{description}</p>
<h2>Figures</h2>
{figures}
<h2>Scenes (meshcat, offline)</h2>
<ul>
{scenes}
</ul>
<h2>Metrics (<a href="metrics.json">metrics.json</a>)</h2>
<pre>{metrics}</pre>
</body>
</html>
"""


def command_line(
    name: str, run_problem: Callable[..., dict], doc: str | None, argv: list[str] | None
) -> dict:
    """``python -m problems.NAME [--out DIR] [--quick]``: parse the arguments, run the problem
    into ``DIR`` (``out/NAME`` by default, as ``cbopt run NAME`` writes it) atomically and
    return its metrics. ``doc`` is the module docstring; its first paragraph describes the
    command. A ``DIR`` that cannot be written is a usage error (exit code 2), found before
    the problem runs."""
    parser = argparse.ArgumentParser(
        prog=f"python -m problems.{name}", description=plain_text((doc or name).split("\n\n")[0])
    )
    parser.add_argument("--out", type=Path, default=Path("out") / name, help="report folder")
    parser.add_argument("--quick", action="store_true", help="small settings (for tests)")
    args = parser.parse_args(argv)
    try:
        files.check_report_folder(args.out, what="the report folder")
    except WriteError as exc:
        parser.error(str(exc))
    with files.report_folder(args.out, what=f"the report of {name}") as folder:
        metrics = run_problem(folder, quick=args.quick)
        write_index(folder, name)
    print(f"report in {args.out}/ ({(args.out / INDEX).resolve().as_uri()})")
    return metrics


#: Units read from the end of a metric's name (the longest that matches wins).
SUFFIX_UNITS = {
    "_rad_s": "rad/s", "_per_s": "1/s", "_rad": "rad", "_s": "s", "_m": "m", "_n": "N",
    "_nm": "N·m", "_kg": "kg", "_deg": "deg", "_bytes": "bytes", "_ticks": "ticks",
}  # fmt: skip


def metric_units(metrics: Mapping[str, Any], units: Mapping[str, str]) -> dict[str, str]:
    """The unit of every number in ``metrics``, by its dotted path (``"cb.duration"``; a
    list's items share the list's path, ``[]`` stands for the items of a list of maps).

    A number's unit is ``units[path]``, else ``units[name]`` (its key: ``"tau"`` names
    every ``tau``), else the one its name ends with (:data:`SUFFIX_UNITS`: ``duration_s``
    is in s); failing all three, its parent's (the joints of ``peak_speed_rad_s`` are in
    rad/s), and so on up. Dimensionless numbers — counts, ratios, rates — have the unit
    ``"1"``. Booleans and strings have none. A number with no unit is an
    :class:`~cbopt.errors.InputError` naming every such path: each metric says its unit.
    """
    found: dict[str, str] = {}
    missing: list[str] = []

    def unit_of(path: str) -> str | None:
        parts = path.split(".")
        for end in range(len(parts), 0, -1):
            prefix, name = ".".join(parts[:end]), parts[end - 1].removesuffix("[]")
            if prefix in units or name in units:
                return units.get(prefix, units.get(name))
            ends = [suffix for suffix in SUFFIX_UNITS if name.endswith(suffix)]
            if ends:
                return SUFFIX_UNITS[max(ends, key=len)]
        return None

    def visit(value: Any, path: str) -> None:
        if isinstance(value, Mapping):
            for key, item in value.items():
                visit(item, f"{path}.{key}" if path else str(key))
        elif isinstance(value, list | tuple) and any(isinstance(v, Mapping) for v in value):
            for item in value:
                visit(item, f"{path}[]")
        elif _numbers(value):
            unit = unit_of(path)
            if unit is None:
                missing.append(path)
            else:
                found[path] = unit

    visit(metrics, "")
    if missing:
        raise InputError(f"metrics without a unit: {', '.join(sorted(set(missing)))}")
    return dict(sorted(found.items()))


def _numbers(value: Any) -> bool:
    """Whether ``value`` is a number, or a list holding numbers (at any depth)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    return isinstance(value, list | tuple) and any(_numbers(v) for v in value)


def write_metrics(out_dir: Path, metrics: dict, units: Mapping[str, str] | None = None) -> Path:
    """Write ``metrics.json`` (sorted keys, indented) into ``out_dir``, with a ``units`` map:
    every number's unit by its dotted path (:func:`metric_units`, ``units`` naming those
    whose names do not say it)."""
    report = {**metrics, "units": metric_units(metrics, units or {})}
    return files.write_json(out_dir / "metrics.json", report, what="the metrics")
