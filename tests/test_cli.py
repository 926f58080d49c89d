"""The ``cbopt`` command and the main job's promised files."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import problems
from cbopt import cli, files
from cbopt.errors import InputError, UnknownNameError
from problems import robot_gallery
from tests.signals import default_sigint


def test_list_says_what_each_problem_does_and_how_long_it_takes(capsys):
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == problems.available()
    for line in lines:
        _, time, *description = line.split()
        assert re.fullmatch(r"~\d+ (s|min)", f"{time} {description[0]}"), line
        assert len(" ".join(description[1:])) > 30, line  # a sentence, not a bare name
        assert "``" not in line and ":func:" not in line  # plain text, no RST


def test_the_readme_shows_what_cbopt_list_prints(capsys):
    """The README's copy of the listing (descriptions cut to one line with "…") has the
    same problems, run times and descriptions as ``cbopt list``."""
    assert cli.main(["list"]) == 0
    printed = capsys.readouterr().out.splitlines()
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```text\n(arm_reach.*?)```", readme, re.S)
    assert block is not None, "the README has no copy of `cbopt list`"
    shown = block.group(1).splitlines()
    assert len(shown) == len(printed)
    for copy, line in zip(shown, printed, strict=True):
        assert line.startswith(copy.removesuffix("…").rstrip()), (copy, line)


def test_help_is_plain_text(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    assert "cbopt run NAME" in text and "index.html" in text
    assert "``" not in text and ":func:" not in text


def test_plain_text_drops_rst_markup():
    text = "Runs ``x`` via :func:`~cbopt.execution.run_program` and\n:class:`cbopt.dmp.DMP`."
    assert problems.plain_text(text) == "Runs x via run_program and cbopt.dmp.DMP."


def test_python_m_cbopt_is_the_command():
    result = subprocess.run([sys.executable, "-m", "cbopt", "list"], capture_output=True,
                            text=True, timeout=120, check=False)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == cli._listing()


def test_a_name_is_checked_without_importing_the_problem():
    assert problems.check_name("robot_gallery") == "robot_gallery"
    with pytest.raises(UnknownNameError, match="did you mean 'arm_reach'"):
        problems.check_name("arm_rech")


def test_unknown_problem_is_one_line_and_nothing_else(capsys, tmp_path):
    assert cli.main(["run", "no_such_problem", "--out", str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no "running …" before the error
    (line,) = err.splitlines()
    assert "unknown problem 'no_such_problem'" in line and "robot_gallery" in line
    assert list(tmp_path.iterdir()) == []  # no folder, no partial folder


def test_run_writes_what_it_promises(tmp_path):
    # the console script, as `cbopt run robot_gallery --open` runs it
    result = subprocess.run(
        [sys.executable, "-m", "cbopt.cli", "run", "robot_gallery", "--out", str(tmp_path),
         "--open"], capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = tmp_path / "robot_gallery"
    assert str(report) in result.stdout
    assert result.stdout.splitlines()[-1] == (report / "index.html").resolve().as_uri()
    assert files.is_complete_report(report)
    metrics = json.loads((report / "metrics.json").read_text())
    for name in robot_gallery.ROBOTS:
        for file in metrics[name]["files"]:
            assert (report / file).stat().st_size > 10_000
        assert metrics[name]["html_bytes"] <= 3_000_000, name  # compact meshes
    assert metrics["ubot"]["nv"] == 13
    assert metrics["units"]["ubot.mass_kg"] == "kg" and metrics["units"]["ubot.nv"] == "1"
    index = (report / "index.html").read_text()
    assert '<img src="ubot.png"' in index and '<a href="panda.html">' in index


def test_every_number_of_the_metrics_has_a_unit():
    metrics = {"cb": {"duration_s": 1.0, "peak_speed_rad_s": {"elbow": 2.0}, "tau": 3.0,
                      "events": [[0.1, "detected"]], "ok": True, "outcome": "completed"},
               "checks": [{"force_n": 2.0}]}  # fmt: skip
    units = problems.metric_units(metrics, {"tau": "s", "events": "s"})
    assert units == {"cb.duration_s": "s", "cb.events": "s", "cb.peak_speed_rad_s.elbow": "rad/s",
                     "cb.tau": "s", "checks[].force_n": "N"}  # fmt: skip
    with pytest.raises(InputError, match=r"metrics without a unit: cb\.tau, n"):
        problems.metric_units({**metrics, "n": 3}, {"events": "s"})


def test_the_main_job_is_the_box_pickup_pipeline():
    # tests/problems/test_ubot_box_pickup.py runs it end to end through cli.main
    assert cli.DEMO_PROBLEM == "ubot_box_pickup"
    assert cli.DEMO_PROBLEM in problems.available()


def test_every_problem_has_run_and_main():
    for name in problems.available():
        module = problems.load(name)
        assert callable(module.run) and callable(module.main)


def test_a_problem_script_takes_the_same_options_as_cbopt_run(tmp_path, capsys):
    # `python -m problems.NAME --out DIR [--quick]` writes into DIR itself (the quickest
    # problem; robot_gallery is run by the console script above)
    problems.load("arm_reach").main(["--out", str(tmp_path / "reach"), "--quick"])
    assert (tmp_path / "reach" / "metrics.json").is_file()
    with pytest.raises(SystemExit):
        problems.load("arm_reach").main(["--help"])
    assert "python -m problems.arm_reach" in capsys.readouterr().out


def _cbopt(*args: str, **options) -> subprocess.CompletedProcess[str]:
    """The console script, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "cbopt.cli", *args], capture_output=True,
                          text=True, timeout=600, check=False, **options)  # fmt: skip


def _bad_out(tmp_path: Path, kind: str) -> Path:
    if kind == "proc":
        return Path("/proc/x")
    (tmp_path / "file").write_text("a file, not a folder")
    if kind == "file":
        return tmp_path / "file"
    if kind == "under_a_file":
        return tmp_path / "file" / "sub"
    if kind == "not_a_report":  # OUT/NAME holds something else: never replaced by a report
        files.write_text(tmp_path / "out" / "robot_gallery" / "notes.txt", "precious")
        return tmp_path / "out"
    folder = tmp_path / "read_only"
    folder.mkdir(mode=0o555)
    return folder


@pytest.mark.parametrize(
    "kind",
    ["proc", "file", "under_a_file", "not_a_report",
     pytest.param("read_only", marks=pytest.mark.skipif(
         os.geteuid() == 0, reason="root writes into read-only folders"))],
)  # fmt: skip
def test_a_bad_out_is_one_line_before_the_run(tmp_path, kind):
    out = _bad_out(tmp_path, kind)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    result = _cbopt("run", "robot_gallery", "--out", str(out))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    (line,) = result.stderr.splitlines()
    assert line.startswith("cbopt: error: cannot write the report folder") and str(out) in line
    assert "running" not in result.stdout  # refused before the run started
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing created


def test_a_problem_script_refuses_a_bad_out_as_a_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        problems.load("robot_gallery").main(["--out", "/proc/x"])
    assert info.value.code == 2
    assert "cannot write the report folder '/proc/x'" in capsys.readouterr().err


def test_sighup_and_sigterm_become_exceptions_while_a_command_runs():
    previous = signal.getsignal(signal.SIGHUP)
    with pytest.raises(cli._Signalled) as info, cli._signals_as_exceptions():
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(5)  # the handler raises at once, in the main thread
    assert info.value.signum == signal.SIGHUP
    assert signal.getsignal(signal.SIGHUP) is previous  # restored afterwards


def _listing(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_run_leaves_the_older_report_whole(tmp_path, signum):
    # the main job writes its learning curve first (before the live evaluation of the
    # learned policy) and then runs for longer: interrupted right after that first figure,
    # its report is partial
    out, name = tmp_path / "out", cli.DEMO_PROBLEM
    with files.report_folder(out / name) as older:
        files.write_json(older / "metrics.json", {"run": "an older, complete report"})
        files.write_bytes(older / "learning_curve.png", b"the older learning curve")
        files.write_bytes(older / "figure2_box_dmp.png", b"the older Figure 2")
    old = _listing(out / name)
    with open(tmp_path / "stdout", "w") as stdout, open(tmp_path / "stderr", "w") as stderr:
        run = subprocess.Popen([sys.executable, "-m", "cbopt.cli", "demo", "--quick", "--out",
                                str(out)], stdout=stdout, stderr=stderr,
                               preexec_fn=default_sigint)  # fmt: skip
        deadline = time.monotonic() + 600
        while not list(out.glob(f".{name}{files.PARTIAL}*/*.png")):
            assert run.poll() is None, "the run ended before its first figure"
            assert time.monotonic() < deadline, "no figure within 600 s"
            time.sleep(0.01)
        run.send_signal(signum)
        code = run.wait(timeout=120)
    err = (tmp_path / "stderr").read_text()
    assert code == 128 + signum, err
    assert "Traceback" not in err
    assert err.splitlines()[-1] == (
        f"cbopt: interrupted by {signal.Signals(signum).name}; "
        f"{out / name}/ holds no partial report"
    )
    assert _listing(out / name) == old  # the older report, every file, byte for byte
    assert files.is_complete_report(out / name)
    assert [p.name for p in out.iterdir()] == [name]  # and the partial one removed
