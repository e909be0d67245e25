"""hil: a CAN hardware-in-the-loop rig for a sliding-mode regenerative brake controller.

Run the brake ECU and a plant emulator of a dual-motor AWD electric vehicle as two nodes on a CAN
bus defined by one DBC (SocketCAN vcan0, udp_multicast, or python-can's virtual bus), log the bus
in candump format, and report stopping distance, wheel slip and energy against the reference
simulation. `hil sim` runs the same closed loop with no bus.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from hil.commands._options import one_line_errors
from hil.errors import HilError

# subcommand -> one line for `hil --help`; a subcommand's module is imported only when it runs (or for
# `hil --help`), so `hil ecu` never loads the plant and `hil plant` never loads the controller
SUBCOMMANDS = {
    "sim": "closed loop with no bus: the reference run",
    "run": "closed loop on a CAN bus: ECU and plant nodes, logged, with a run folder",
    "ecu": "run the brake ECU node on a bus (one terminal)",
    "plant": "run the plant-emulator node on a bus (another terminal)",
    "compare": "proposed vs traditional law on the same scenario, seed and disturbance",
    "sweep": "many stops from a grid / Monte Carlo spec, on dask.distributed",
    "report": "(re)build the figures and report.md of a run folder",
    "busload": "print the worst-case CAN bus load of the DBC's schedule",
    "vcan": "create (up) or remove (down) a vcan interface",
}
EPILOG = ("Typical use: `hil run emergency` (both nodes, logged); `hil ecu --bus socketcan:vcan0` and "
          "`hil plant emergency --bus socketcan:vcan0` in two terminals with `candump -L vcan0` in a third; "
          "`hil report RUN_DIR`. Every user error is one line `hil: error: ...` and exit 2; --debug shows "
          "the traceback.")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command`` only that subcommand's module is imported (the others get a stub)."""
    parser = argparse.ArgumentParser(prog="hil", description=" ".join(__doc__.split()),
                                     epilog=EPILOG)
    one_line_errors(parser)
    parser.add_argument("--debug", action="store_true", help="show full tracebacks")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, summary in SUBCOMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f"hil.commands.{name}").register(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def _command_in(argv: list[str]) -> str | None:
    for word in argv:
        if word in SUBCOMMANDS:
            return word
        if not word.startswith("-"):
            return None
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_in(argv))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HilError as exc:
        if args.debug:
            raise
        print(f"hil: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
