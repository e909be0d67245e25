"""The one `hil` command line: a module per subcommand under `hil.commands`.

Each subcommand module exposes ``register(subparsers)`` (adds its parser and sets
``func``) and a ``run(args) -> int``. Errors derived from :class:`HilError` are
printed as one line (``hil: error: ...``) unless ``--debug`` is given.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from hil.errors import HilError

SUBCOMMANDS = ("sim", "run", "ecu", "plant", "report", "compare", "busload", "vcan")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hil", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show full tracebacks")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"hil.commands.{name}")
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name == f"hil.commands.{name}":
                continue
            raise
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
