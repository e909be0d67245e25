"""``hil busload``: worst-case bus load of the DBC's periodic schedule."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.wire.busload import compute_bus_load, format_bus_load, unsent_sensor_messages
from hil.wire.dbc import load_dbc


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "busload", help="print the worst-case CAN bus load of the DBC schedule",
        description="Worst-case load of the DBC's periodic schedule: every frame at its GenMsgCycleTime, with "
                    "worst-case bit stuffing, at the DBC's bit rate.")
    parser.add_argument("--dbc", type=Path, default=None,
                        help="DBC file, or the packaged profile classical (the default) or fd")
    parser.add_argument("--estimation", choices=("off", "on"), default=None,
                        help="count only the frames a run in that mode sends: 'off' (the paper's, with the reference "
                             "speed REF_VehicleMotion, without IMU_Accel) or 'on' (IMU_Accel instead of the "
                             "reference-speed frame); default: every periodic frame of the DBC")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    db = load_dbc(args.dbc)
    exclude = frozenset() if args.estimation is None else unsent_sensor_messages(db, args.estimation == "on")
    print(format_bus_load(compute_bus_load(db, exclude)))
    return 0
