"""The ``cbopt`` command: list and run problems, and run the main job (``cbopt demo``)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import problems
from cbopt.errors import CBOptError

#: The main job of ``make demo``.
DEMO_PROBLEM = "ubot_box_pickup"


def _run(name: str, out: Path, quick: bool) -> int:
    start = time.perf_counter()
    target = out / name
    print(f"cbopt: running {name} → {target}/")
    problems.run(name, target, quick=quick)
    print(f"cbopt: {name} done in {time.perf_counter() - start:.1f} s; report in {target}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cbopt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the problems")
    run = sub.add_parser("run", help="run one problem")
    run.add_argument("name", help="problem name (see `cbopt list`)")
    demo = sub.add_parser("demo", help=f"run the main job ({DEMO_PROBLEM})")
    for p in (run, demo):
        p.add_argument("--out", type=Path, default=Path("out"), help="report folder (out/)")
        p.add_argument("--quick", action="store_true", help="small settings (for tests)")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            print("\n".join(problems.available()))
            return 0
        name = DEMO_PROBLEM if args.command == "demo" else args.name
        return _run(name, args.out, args.quick)
    except CBOptError as exc:
        print(f"cbopt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
