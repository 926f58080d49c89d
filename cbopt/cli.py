"""The cbopt command: list and run problems, run the main job, sweep a problem.

  cbopt list                 the problems, each with what it does and how long it takes
  cbopt run NAME [--out DIR] [--quick] [--open]
  cbopt demo [--out DIR]     the main job, the uBot box pick-up (ubot_box_pickup)
  cbopt sweep SPEC           a problem over a grid of parameters, on Dask (resumable)
  cbopt sweep-plot RESULTS   the figures of a sweep's results table

A report goes to OUT/NAME/ (--out, out/ by default): figures (PNG), meshcat scenes
(offline HTML), metrics.json (with the unit of every number) and index.html, a page that
shows them all (--open prints its file:// URL). It is written atomically: a run that
fails or is interrupted (Ctrl-C, SIGTERM or SIGHUP) leaves an older report there whole.
A folder that cannot be written, or an unknown problem, is reported in one line before
the run starts. A sweep keeps every finished cell in its table. Exit codes: 0 done, 2 an
error (its message on stderr), 128 + the signal's number when interrupted (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from types import FrameType

import problems
from cbopt import files
from cbopt.errors import CBOptError, SpecError
from cbopt.sweep.problem import ENTRY_ATTRIBUTE, SweepProblem

#: The main job of ``make demo``.
DEMO_PROBLEM = "ubot_box_pickup"

#: The signals that end a run through an exception (SIGINT already raises KeyboardInterrupt).
ENDING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class _Signalled(BaseException):
    """A SIGTERM or SIGHUP received during a command. A ``BaseException``, as
    ``KeyboardInterrupt`` is, so that no ``except Exception`` on the way swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_signalled(signum: int, frame: FrameType | None) -> None:
    signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once
    raise _Signalled(signum)


@contextlib.contextmanager
def _signals_as_exceptions() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`_Signalled` in the main thread
    (elsewhere signal handlers cannot be set, and nothing changes); the previous handlers
    are restored afterwards."""
    if sys.platform == "win32" or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_signalled) for s in ENDING_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _run(name: str, target: Path, quick: bool, show: bool) -> int:
    start = time.perf_counter()
    print(f"cbopt: running {name} → {target}/", flush=True)
    problems.run(name, target, quick=quick)
    print(f"cbopt: {name} done in {time.perf_counter() - start:.1f} s; report in {target}/")
    if show:
        print((target / problems.INDEX).resolve().as_uri())
    return 0


def _listing() -> str:
    """One line per problem: its name, its typical run time and what it does."""
    infos = [problems.describe(name) for name in problems.available()]
    width = max(len(info.name) for info in infos)
    return "\n".join(
        f"{info.name:<{width}}  {_duration(info.run_time_s):>7}  {info.description}"
        for info in infos
    )


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    return f"~{seconds:.0f} s" if seconds < 120 else f"~{seconds / 60:.0f} min"


def sweep_problem(name: str) -> SweepProblem:
    """The sweep cell of the problem ``name`` (its module's ``SWEEP``)."""
    problem = getattr(problems.load(name), ENTRY_ATTRIBUTE, None)
    if not isinstance(problem, SweepProblem):
        raise SpecError(f"problem {name!r} has no sweep cell (no {ENTRY_ATTRIBUTE} in its module)")
    return problem


# The sweep commands import the runner (Dask, pandas) and the figures (matplotlib) when they
# run: ``cbopt list``, ``run`` and ``demo`` start without them.
def _sweep(args: argparse.Namespace) -> int:
    from cbopt.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.output is not None:
        spec = replace(spec, output=args.output)
    result = run_sweep(spec, resolve=sweep_problem, mode="serial" if args.serial else "distributed",
                       scheduler=args.scheduler, workers=args.workers,
                       retry_failed=args.retry_failed, progress=not args.quiet,
                       timeout=args.timeout)  # fmt: skip
    print(f"cbopt: {result.total} cells ({result.skipped} already done, {result.computed} run, "
          f"{result.failed} failed) on {result.workers} workers in {result.wall_time:.1f} s; "
          f"table {result.path}")  # fmt: skip
    return 0


def _sweep_plot(args: argparse.Namespace) -> int:
    from cbopt.sweep.figures import write_figures

    files = write_figures(args.results, args.out, flag=args.flag, axes=args.map,
                          versus=args.versus)  # fmt: skip
    print("\n".join(f"cbopt: wrote {f}" for f in files))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="cbopt", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the problems: what each does, how long it takes")
    run = sub.add_parser("run", help="run one problem")
    run.add_argument("name", help="problem name (see cbopt list)")
    demo = sub.add_parser("demo", help=f"run the main job ({DEMO_PROBLEM})")
    for p in (run, demo):
        p.add_argument("--out", type=Path, default=Path("out"), help="report folder (out/)")
        p.add_argument("--quick", action="store_true", help="small settings (for tests)")
        p.add_argument("--open", action="store_true", help="print the report page's file:// URL")
    sweep = sub.add_parser("sweep", help="run a sweep spec (TOML) on Dask")
    sweep.add_argument("spec", type=Path, help="the spec (see cbopt.sweep.spec)")
    sweep.add_argument("--scheduler", help="a Dask scheduler's address, tcp://host:port (default: "
                       "DASK_SCHEDULER_ADDRESS, else a LocalCluster)")  # fmt: skip
    sweep.add_argument("--workers", type=int, help="LocalCluster workers (default: the cores)")
    sweep.add_argument("--serial", action="store_true", help="run the cells here, one by one")
    sweep.add_argument("--output", type=Path, help="the results table (default: the spec's)")
    sweep.add_argument("--retry-failed", action="store_true", help="run failed cells again")
    sweep.add_argument("--timeout", type=float, default=60.0,
                       help="seconds to start, reach and close the cluster (60)")  # fmt: skip
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    plot = sub.add_parser("sweep-plot", help="draw the figures of a sweep's results table")
    plot.add_argument("results", type=Path, help="the results table (.parquet)")
    plot.add_argument("--out", type=Path, help="figure folder (default: <table>_figures/)")
    plot.add_argument("--flag", help="the success flag of the map (default: success)")
    plot.add_argument("--map", nargs=2, metavar=("X", "Y"), help="the map's two parameters")
    plot.add_argument("--versus", nargs=2, metavar=("PARAMETER", "METRIC"),
                      help="draw METRIC over PARAMETER")  # fmt: skip
    args = parser.parse_args(argv)
    target: Path | None = None
    try:
        with _signals_as_exceptions():
            if args.command == "list":
                print(_listing())
                return 0
            if args.command == "sweep":
                return _sweep(args)
            if args.command == "sweep-plot":
                return _sweep_plot(args)
            name = DEMO_PROBLEM if args.command == "demo" else args.name
            problems.check_name(name)  # an unknown name: an error before anything else
            target = args.out / name
            files.check_report_folder(target, what="the report folder")  # before the run
            return _run(name, target, args.quick, args.open)
    except CBOptError as exc:
        print(f"cbopt: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, _Signalled) as exc:
        signum = exc.signum if isinstance(exc, _Signalled) else signal.SIGINT
    # said here, once the interrupted run's frames are gone (and its progress bars closed)
    if args.command == "sweep":
        kept = " (the finished cells are in the table: run it again to resume)"
    else:
        kept = "" if target is None else f"; {target}/ holds no partial report"
    print(f"cbopt: interrupted by {signal.Signals(signum).name}{kept}", file=sys.stderr)
    return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
