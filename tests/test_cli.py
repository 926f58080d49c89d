"""The ``cbopt`` command and the main job's promised files."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import problems
from cbopt import cli


def test_list(capsys):
    assert cli.main(["list"]) == 0
    assert "robot_gallery" in capsys.readouterr().out.split()


def test_unknown_problem_is_a_clear_error(capsys, tmp_path):
    assert cli.main(["run", "no_such_problem", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown problem 'no_such_problem'" in err and "robot_gallery" in err
    assert not (tmp_path / "no_such_problem").exists()


def test_run_writes_what_it_promises(tmp_path):
    # the console script, as `cbopt run robot_gallery` runs it
    result = subprocess.run(
        [sys.executable, "-m", "cbopt.cli", "run", "robot_gallery", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = tmp_path / "robot_gallery"
    assert str(report) in result.stdout
    metrics = json.loads((report / "metrics.json").read_text())
    for name in ("two_link_arm", "ubot"):
        for file in metrics[name]["files"]:
            assert (report / file).stat().st_size > 10_000
    assert metrics["ubot"]["nv"] == 13


def test_the_main_job_is_the_box_pickup_pipeline():
    # tests/problems/test_ubot_box_pickup.py runs it end to end through cli.main
    assert cli.DEMO_PROBLEM == "ubot_box_pickup"
    assert cli.DEMO_PROBLEM in problems.available()


def test_every_problem_has_run_and_main():
    for name in problems.available():
        module = problems.load(name)
        assert callable(module.run) and callable(module.main)


def test_a_problem_script_takes_the_same_options_as_cbopt_run(tmp_path, capsys):
    # `python -m problems.NAME --out DIR` writes into DIR itself
    problems.load("robot_gallery").main(["--out", str(tmp_path / "gallery")])
    assert (tmp_path / "gallery" / "metrics.json").is_file()
    with pytest.raises(SystemExit):
        problems.load("robot_gallery").main(["--help"])
    assert "python -m problems.robot_gallery" in capsys.readouterr().out
