"""`hil report RUN_DIR`: rebuild the figures and ``report.md`` of a run folder."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.analysis.report import build_report


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="rebuild the figures and report.md of a run folder",
        description="Rebuild the PNG figures and report.md from RUN_DIR/trace.csv and summary.json.",
    )
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder (trace.csv, summary.json)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(build_report(args.run_dir))
    return 0
