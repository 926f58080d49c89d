"""Problem-definition scripts: each module here is one problem.

A problem module has ``run(out_dir, *, quick=False, progress=True) -> dict`` (it writes its
figures, meshcat HTML and ``metrics.json`` into ``out_dir`` and returns the metrics) and a
``main()`` so that ``python -m problems.NAME`` and ``cbopt run NAME`` both work.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from cbopt.errors import UnknownNameError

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
    """Run a problem, writing its report into ``out_dir`` (created); return its metrics."""
    module = load(name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return module.run(out_dir, **options)


def command_line(
    name: str, run_problem: Callable[..., dict], doc: str | None, argv: list[str] | None
) -> dict:
    """``python -m problems.NAME [--out DIR] [--quick]``: parse the arguments, run the problem
    into ``DIR`` (``out/NAME`` by default, as ``cbopt run NAME`` writes it) and return its
    metrics. ``doc`` is the module docstring; its first paragraph describes the command."""
    parser = argparse.ArgumentParser(
        prog=f"python -m problems.{name}", description=(doc or name).split("\n\n")[0]
    )
    parser.add_argument("--out", type=Path, default=Path("out") / name, help="report folder")
    parser.add_argument("--quick", action="store_true", help="small settings (for tests)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    return run_problem(args.out, quick=args.quick)


def write_metrics(out_dir: Path, metrics: dict) -> Path:
    """Write ``metrics.json`` (sorted keys, indented) into ``out_dir``."""
    path = out_dir / "metrics.json"
    path.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return path
