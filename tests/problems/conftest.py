"""The end-to-end fixture shared by the problem tests: a problem run as its command runs it."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from cbopt import cli


@pytest.fixture(scope="session")
def quick_report(tmp_path_factory) -> Callable[..., tuple[Path, dict]]:
    """``quick_report("run", NAME)`` (or ``("demo",)``, NAME the main job): run the ``cbopt``
    command with ``--quick`` into a fresh folder; return the report folder and its metrics."""

    def run(*command: str) -> tuple[Path, dict]:
        out = tmp_path_factory.mktemp("out")
        assert cli.main([*command, "--out", str(out), "--quick"]) == 0
        folder = out / (command[1] if command[0] == "run" else cli.DEMO_PROBLEM)
        metrics = json.loads((folder / "metrics.json").read_text())
        # every report: a page showing it, and the unit of every number in its metrics
        assert (folder / "index.html").is_file()
        assert metrics["units"] and all(isinstance(u, str) for u in metrics["units"].values())
        return folder, metrics

    return run
