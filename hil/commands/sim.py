"""`hil sim SCENARIO`: the offline closed-loop reference run (no bus)."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.commands._options import OutDir, add_parser, add_run_arguments, finish_run, progress_line
from hil.errors import HilError


def register(subparsers) -> None:
    parser = add_parser(subparsers, "sim", help="closed loop with no bus: the reference run",
                        description="Run a scenario through the rig's tick (the plant and ECU cores of the bus "
                                    "nodes) with no bus, on the DBC's schedule, and write a run folder.")
    add_run_arguments(parser)
    parser.add_argument("--quantize", action="store_true",
                        help="pass every signal through its DBC encoding, exactly as on the wire")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.run.config import RunConfig
    from hil.run.sim import simulate

    config = RunConfig.from_args(args)
    setup = config.load()
    out = OutDir(Path(args.out) if args.out else config.default_out_dir("sim", setup.controller.controller_name), force=args.force)
    out.prepare()
    progress = progress_line(args.quiet)
    try:
        result = simulate(config, setup=setup, on_tick=progress.update, out_dir=out.path)
    except KeyboardInterrupt:
        out.failed()
        raise HilError("interrupted before the run finished; nothing written") from None
    except BaseException:
        out.failed()
        raise
    finally:
        progress.close()
    finish_run(result, out.path, report=not args.no_report)
    return 0
