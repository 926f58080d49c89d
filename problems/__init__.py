"""Problem-definition scripts: each module here is one problem.

A problem module has ``run(out_dir, *, quick=False, progress=True) -> dict`` (it writes its
figures, meshcat HTML and ``metrics.json`` into ``out_dir`` and returns the metrics) and a
``main()`` so that ``python -m problems.NAME`` and ``cbopt run NAME`` both work.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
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


def write_metrics(out_dir: Path, metrics: dict) -> Path:
    """Write ``metrics.json`` (sorted keys, indented) into ``out_dir``."""
    path = out_dir / "metrics.json"
    path.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return path
