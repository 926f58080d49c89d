"""Sweeps on Dask: the same cells give the same rows serially, on 2 workers and on 1; a sweep
stopped by Ctrl-C resumes with only its missing cells; a failing cell is a row; bad specs
fail before any cell runs; the figures are written.

The cells are the energy problem's two-link arm at small settings (about 1.5 s each)."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import cloudpickle
import pandas as pd
import pytest
from distributed import LocalCluster

from cbopt import cli
from cbopt.errors import CBOptError, InputError, SpecError, UnknownNameError
from cbopt.sweep import Parameter, SweepProblem, read_results, run_sweep
from cbopt.sweep.cell import RUN_DEPENDENT
from cbopt.sweep.figures import write_figures
from cbopt.sweep.table import ResultsTable
from tests.signals import default_sigint

SMALL = {"sim_dt": 5e-3, "arm_dt": 0.04, "n_basis": 30}
TOML = """problem = "energy_optimal"
output = "{output}"
seeds = 2

[fixed]
sim_dt = 5e-3
arm_dt = 0.04
n_basis = 30

[grid]
via_x = [0.85, 0.95]
trust_weight = [1e-3, 3e-2]
"""


def spec(output, **sections) -> dict:
    """The 2 × 2 cells × 2 seeds sweep of the energy problem (``sections`` replace parts)."""
    grid = {"via_x": [0.85, 0.95], "trust_weight": [1e-3, 3e-2]}
    return {"problem": "problems.energy_optimal", "output": str(output), "seeds": 2,
            "fixed": dict(SMALL), "grid": grid, **sections}  # fmt: skip


def same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Both tables hold the same cells with the same values, but for how they ran."""
    a, b = (t.drop(columns=list(RUN_DEPENDENT)).sort_values("cell_id", ignore_index=True)
            for t in (a, b))  # fmt: skip
    pd.testing.assert_frame_equal(a[sorted(a.columns)], b[sorted(b.columns)], check_exact=True)


@pytest.fixture(scope="module")
def serial_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("serial") / "energy.parquet"
    result = run_sweep(spec(path), mode="serial", progress=False)
    assert (result.total, result.computed, result.failed, result.workers) == (8, 8, 0, 1)
    return path


@pytest.fixture(scope="module")
def serial(serial_path) -> pd.DataFrame:
    return read_results(serial_path)


@pytest.fixture(scope="module")
def one_worker():
    """An existing cluster of one worker (the sweep reaches it by its address)."""
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:  # fmt: skip
        yield cluster.scheduler_address


def test_the_serial_table_has_a_row_per_cell(serial):
    assert len(serial) == 8 and serial["cell_id"].is_unique
    assert serial.attrs["parameters"] == ["via_x", "via_z", "trust_weight", "sim_dt", "arm_dt",
                                          "n_basis"]  # fmt: skip
    assert serial["error"].isna().all() and serial["optimal"].all()
    # success is the physical check: the via point passed and no joint beyond its limit in
    # the simulated run (the weak trust weight pushes the elbow 3e-5–1e-4 rad past it)
    checked = serial["optimal"] & (serial["joint_limit_excess_sim_rad"] == 0.0)
    assert (serial["success"] <= checked).all()
    assert serial.loc[serial["trust_weight"] == 3e-2, "success"].all()
    assert set(serial["version"]) == {"0.1.0"} and (serial["wall_time_s"] > 0).all()
    # a stronger trust weight keeps the shape and saves less (within the default trust
    # region of 0.3 rad, still over a tenth)
    by_weight = serial.groupby("trust_weight")["energy_reduction"].mean()
    assert by_weight[1e-3] > by_weight[3e-2] > 0.1
    assert (serial["max_change_rad"] <= 0.3 + 1e-6).all()


def test_two_workers_give_the_serial_rows(serial, tmp_path):
    path = tmp_path / "energy.parquet"
    result = run_sweep(spec(path), workers=2, progress=False)
    assert (result.computed, result.workers) == (8, 2)
    table = read_results(path)
    assert table["worker"].nunique() == 2
    same_rows(table, serial)
    assert not ResultsTable(path).parts.exists()  # consolidated


def test_a_sweep_stopped_by_ctrl_c_resumes_with_its_missing_cells(serial, one_worker, tmp_path):
    path = tmp_path / "energy.parquet"
    spec_file = tmp_path / "energy.toml"
    spec_file.write_text(TOML.format(output=path))
    command = [sys.executable, "-m", "cbopt.cli", "sweep", str(spec_file), "--workers", "1",
               "--quiet"]  # fmt: skip
    sweep = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    table = ResultsTable(path)
    deadline = time.monotonic() + 240
    while sweep.poll() is None and len(table.done()) < 3 and time.monotonic() < deadline:
        time.sleep(0.2)
    sweep.send_signal(signal.SIGINT)
    _, err = sweep.communicate(timeout=120)
    assert sweep.returncode == 130, err
    assert "interrupted by SIGINT (the finished cells are in the table" in err
    kept = read_results(path)
    assert 3 <= len(kept) < 8 and not table.parts.exists()
    for worker in set(kept["worker"]):  # the cluster's worker processes are gone
        with pytest.raises(ProcessLookupError):
            os.kill(int(worker.rsplit(":", 1)[1]), 0)

    # the rest on an existing cluster of one worker: both parts ran on a single worker
    result = run_sweep(spec_file, resolve=cli.sweep_problem, scheduler=one_worker, progress=False)
    assert (result.skipped, result.computed, result.workers) == (len(kept), 8 - len(kept), 1)
    same_rows(read_results(path), serial)
    again = run_sweep(spec_file, resolve=cli.sweep_problem, mode="serial", progress=False)
    assert (again.skipped, again.computed) == (8, 0)


def flaky(*, seed: int, x: int) -> dict:
    """A test cell that refuses ``x = 2``."""
    if x == 2:
        raise InputError("x = 2 is refused")
    return {"y": x * (seed + 1), "half": x / 2}


FLAKY = SweepProblem(flaky, {"x": Parameter(0, 0, 9)}, name="flaky")


def test_a_sweep_beside_another_cluster_takes_no_port_of_it(tmp_path):
    """Its scheduler's HTTP server takes a free port: no "Port 8787 is already in use"
    warning when a notebook's cluster (here this socket) holds it."""
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the worker has no tests/
    with socket.socket() as held, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.suppress(OSError):  # already held (another cluster of the machine)
            held.bind(("", 8787))
            held.listen()
        sweep = {"problem": FLAKY, "output": tmp_path / "t.parquet", "grid": {"x": [1]}}
        result = run_sweep(sweep, workers=1, progress=False)
    assert result.computed == 1
    assert not [w for w in caught if "already in use" in str(w.message)]


def test_a_failing_cell_is_recorded_and_the_others_complete(one_worker, tmp_path):
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the worker has no tests/
    path = tmp_path / "flaky.parquet"
    sweep = {"problem": FLAKY, "output": path, "grid": {"x": [1, 2, 3]}, "seeds": 2}
    result = run_sweep(sweep, scheduler=one_worker, progress=False)
    assert (result.computed, result.failed) == (6, 2)
    table = read_results(path).sort_values(["x", "seed"], ignore_index=True)
    failed = table[table["x"] == 2]
    assert (failed["error"] == "InputError: x = 2 is refused").all()
    assert failed["y"].isna().all()
    assert table.loc[table["x"] != 2, "y"].tolist() == [1, 2, 3, 6]
    again = run_sweep(sweep, mode="serial", retry_failed=True, progress=False)
    assert (again.skipped, again.computed, again.failed) == (4, 2, 2)
    assert len(read_results(path)) == 6


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [({"problem": "no_such_problem"}, UnknownNameError, "unknown problem 'no_such_problem'"),
     ({"grid": {"trust_weigth": [1.0]}}, UnknownNameError, "did you mean 'trust_weight'?"),
     ({"grid": {"via_x": []}}, SpecError, "'via_x' has an empty list of values"),
     ({"grid": {"trust_weight": [-1.0]}}, SpecError, "'trust_weight' = -1.0 is outside its range"),
     ({"fixed": {**SMALL, "n_basis": 2.5}}, SpecError, "'n_basis' is an integer, got 2.5"),
     ({"grid": {"via_x": [0.0], "via_z": [1.2]}}, SpecError, "the tip reaches between 0.10"),
     ({"seeds": 0}, SpecError, "seeds is a count ≥ 1"),
     ({"grid": {"via_x": [0.9]}, "zip": {"via_z": [0.9, 1.0], "trust_weight": [1e-3]}},
      SpecError, "the same length"),
     ({"grid": {"via_x": [0.9, 0.9]}}, SpecError, "lists a cell twice"),
     ({"fixed": {**SMALL, "via_x": 0.9}}, SpecError, "more than one section: via_x"),
     ({"random": {"samples": 2, "via_z": [1.0, 9.0]}}, SpecError, "'via_z' = 9.0 is outside"),
     ({"grids": {}}, UnknownNameError, "unknown sweep spec key 'grids'; did you mean 'grid'?")],
)  # fmt: skip
def test_bad_specs_fail_before_any_cell_runs(tmp_path, change, error, message):
    path = tmp_path / "bad.parquet"
    sweep = spec(path, **change)
    with pytest.raises(error, match=message.replace("?", r"\?")) as info:
        run_sweep(sweep, resolve=cli.sweep_problem, mode="serial", progress=False)
    assert isinstance(info.value, CBOptError)
    assert not path.exists() and not ResultsTable(path).parts.exists()


def test_random_samples_are_drawn_reproducibly():
    from cbopt.sweep import plan

    sweep = spec("unused.parquet", grid={}, random={"samples": 3, "seed": 4, "via_x": [0.8, 1.0]})
    first, second = (plan(sweep)[2] for _ in range(2))
    assert [c.cell_id for c in first] == [c.cell_id for c in second] and len(first) == 6
    assert all(0.8 <= c.params["via_x"] <= 1.0 and c.params["via_z"] == 0.95 for c in first)


def test_the_command_resumes_a_spec_and_draws_its_figures(serial_path, tmp_path, capsys):
    path = tmp_path / "energy.parquet"
    shutil.copy(serial_path, path)
    spec_file = tmp_path / "energy.toml"
    spec_file.write_text(TOML.format(output=path))
    assert cli.main(["sweep", str(spec_file), "--serial", "--quiet"]) == 0
    assert "8 cells (8 already done, 0 run, 0 failed) on 1 workers" in capsys.readouterr().out
    assert cli.main(["sweep-plot", str(path), "--versus", "trust_weight", "energy_reduction"]) == 0
    out = capsys.readouterr().out
    folder = tmp_path / "energy_figures"
    for name in ("success_map.png", "trust_weight_vs_energy_reduction.png"):
        assert f"wrote {folder / name}" in out and (folder / name).stat().st_size > 10_000
    files = write_figures(path, tmp_path / "rate", versus=("via_x", "success"))
    assert [f.name for f in files] == ["success_map.png", "via_x_vs_success.png"]
    assert cli.main(["sweep-plot", str(tmp_path / "none.parquet")]) == 2
    assert "no sweep results at" in capsys.readouterr().err


def test_the_detection_tradeoff_figure(tmp_path):
    # a synthetic obstacle table: k and ε trade false alarms against delay
    rows = []
    for k in (25, 100):
        for eps in (0.01, 0.1):
            for seed in range(4):
                touched, early = seed % 2 == 1, k * eps < 1.0 and seed < 2
                delay = 0.002 * k + eps if touched else math.nan
                rows.append({"k": k, "epsilon": eps, "seed": seed, "contact": touched,
                             "false_alarm": early, "detection_delay_s": delay,
                             "task_success": not (early or touched), "error": None})  # fmt: skip
    table = ResultsTable(tmp_path / "obstacle.parquet")
    for i, row in enumerate(rows):
        table.write_row({"cell_id": f"{i:04d}", "problem": "synthetic", **row},
                        ["k", "epsilon"])  # fmt: skip
    table.consolidate()
    files = write_figures(table.path)
    assert [f.name for f in files] == ["success_map.png", "detection_tradeoff.png",
                                       "k_vs_task_success.png"]  # fmt: skip
    from cbopt.sweep.summary import detection_tradeoff

    points = {(p.k, p.epsilon): p for p in detection_tradeoff(read_results(table.path))}
    # seed 0 untouched fired early, seed 1 touched: the rate is over the untouched only
    assert points[25, 0.01].false_alarm_rate == 0.5 and points[100, 0.1].false_alarm_rate == 0
    assert math.isclose(points[100, 0.1].median_delay, 0.3)
    assert (points[25, 0.01].negatives, points[25, 0.01].positives) == (2, 2)
