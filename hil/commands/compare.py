"""`hil compare SCENARIO`: the proposed and the traditional law on the same run, side by side (no bus)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hil.errors import HilError
from hil.run.runsetup import SURFACES, add_scenario_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "compare", help="proposed vs traditional law on the same scenario, seed and disturbance",
        description="Run `hil sim` with the proposed and the traditional sliding-mode law on the same scenario, "
                    "surface, noise seed and disturbance; write a run folder per law, overlaid figures and a "
                    "report.md with the metrics side by side. --surface all runs both laws on "
                    f"{', '.join(SURFACES)}.")
    add_scenario_arguments(parser, with_controller=False)
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="comparison folder (default runs/compare-<scenario>-<surface>-<time>)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.run.compare import compare
    from hil.run.progress import Progress
    from hil.analysis.report import format_comparison_table

    surfaces = SURFACES if args.surface == "all" else (args.surface,)
    if args.surface != "all" and args.surface not in SURFACES:
        raise HilError(f"unknown surface {args.surface!r} (known: {', '.join(SURFACES)}, all)")
    out_dir = Path(args.out) if args.out else (
        Path("runs") / f"compare-{args.scenario}-{args.surface}-{time.strftime('%Y%m%d-%H%M%S')}")
    progress: list[Progress] = []

    def on_run(surface: str, law: str):
        _close(progress)
        if args.quiet:
            return None
        print(f"hil compare: {args.scenario} / {surface} / {law}", file=sys.stderr)
        progress.append(Progress(sys.stderr, enabled=sys.stderr.isatty()))
        return progress[-1].update

    try:
        summaries = compare(args.scenario, surfaces, args.seed, args.disturbance, not args.no_noise, out_dir,
                            vehicle_file=args.vehicle, controller_file=args.controller_config, dbc=args.dbc,
                            on_run=on_run)
    except KeyboardInterrupt:
        raise HilError(f"interrupted; {out_dir} is incomplete") from None
    finally:
        _close(progress)
    for surface, by_law in summaries.items():
        if len(summaries) > 1:
            print(f"\n{surface}:")
        print(format_comparison_table(by_law))
    print(f"report: {out_dir / 'report.md'}")
    return 0


def _close(progress: list) -> None:
    while progress:
        progress.pop().close()
