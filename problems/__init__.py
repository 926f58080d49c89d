"""Problem-definition scripts: each module here is one problem.

A problem module has ``run(out_dir, *, quick=False, progress=True) -> dict`` (it writes its
figures, meshcat HTML and ``metrics.json`` into ``out_dir``, through :mod:`cbopt.files`, and
returns the metrics) and a ``main()`` so that ``python -m problems.NAME`` and ``cbopt run
NAME`` both work. Both write the report atomically (:func:`cbopt.files.report_folder`): into
a hidden partial folder beside ``out_dir``, put in its place only once complete, so a run
that fails or is interrupted leaves an older report there whole.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from cbopt import files
from cbopt.errors import UnknownNameError, WriteError

HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the problems (the modules of this package)."""
    return sorted(m.name for m in pkgutil.iter_modules([str(HERE)]) if not m.name.startswith("_"))


def load(name: str) -> ModuleType:
    """The module of a problem."""
    if name not in available():
        raise UnknownNameError("problem", name, available())
    return importlib.import_module(f"problems.{name}")


def run(name: str, out_dir: str | Path, **options: Any) -> dict:
    """Run a problem, writing its report into ``out_dir`` atomically (see the module
    docstring); return its metrics."""
    module = load(name)
    with files.report_folder(out_dir, what=f"the report of {name}") as folder:
        return module.run(folder, **options)


def command_line(
    name: str, run_problem: Callable[..., dict], doc: str | None, argv: list[str] | None
) -> dict:
    """``python -m problems.NAME [--out DIR] [--quick]``: parse the arguments, run the problem
    into ``DIR`` (``out/NAME`` by default, as ``cbopt run NAME`` writes it) atomically and
    return its metrics. ``doc`` is the module docstring; its first paragraph describes the
    command. A ``DIR`` that cannot be written is a usage error (exit code 2), found before
    the problem runs."""
    parser = argparse.ArgumentParser(
        prog=f"python -m problems.{name}", description=(doc or name).split("\n\n")[0]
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
    print(f"report in {args.out}/")
    return metrics


def write_metrics(out_dir: Path, metrics: dict) -> Path:
    """Write ``metrics.json`` (sorted keys, indented) into ``out_dir``."""
    return files.write_json(out_dir / "metrics.json", metrics, what="the metrics")
