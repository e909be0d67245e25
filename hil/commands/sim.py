"""`hil sim SCENARIO`: the offline closed-loop reference run (no bus)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.errors import HilError
from hil.run.runsetup import add_run_arguments, default_out_dir, finish_run, load_run


def register(subparsers) -> None:
    parser = subparsers.add_parser("sim", help="closed loop with no bus: the reference run",
                                   description="Run a scenario through the plant and controller step functions "
                                               "with no bus, on the DBC's schedule, and write a run folder.")
    add_run_arguments(parser)
    parser.add_argument("--quantize", action="store_true",
                        help="pass every signal through its DBC encoding, exactly as on the wire")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.run.progress import Progress
    from hil.run.sim import run_closed_loop, write_run

    setup = load_run(args)
    out_dir = Path(args.out) if args.out else default_out_dir("sim", setup.settings)
    progress = Progress(sys.stderr, enabled=not args.quiet and sys.stderr.isatty())
    try:
        result = run_closed_loop(setup.vehicle, setup.controller, setup.settings, setup.db,
                                 quantize=args.quantize, on_tick=progress.update)
    except KeyboardInterrupt:
        raise HilError("interrupted before the run finished; nothing written") from None
    finally:
        progress.close()
    write_run(out_dir, result)
    finish_run(out_dir, result.summary, report=not args.no_report)
    return 0
