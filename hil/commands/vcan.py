"""`hil vcan up|down`: create or remove the virtual SocketCAN interface (root, a kernel with CAN)."""
from __future__ import annotations

import argparse
import os
import subprocess

from hil.errors import HilError


def register(subparsers) -> None:
    parser = subparsers.add_parser("vcan", help="create (up) or remove (down) a vcan interface",
                                   description="Load the vcan module and create/remove the interface (needs root "
                                               "and a kernel with CAN support).")
    parser.add_argument("action", choices=("up", "down"))
    parser.add_argument("--name", default="vcan0", help="interface name (default vcan0)")
    parser.add_argument("--fd", action="store_true",
                        help="up: set the CAN FD MTU (72) so the interface carries FD frames (the FD profile, "
                             "dbc/brake_hil_fd.dbc); without it an existing interface keeps its MTU")
    parser.set_defaults(func=run)


def _ip(*words: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(["ip", *words], capture_output=True, text=True)
    except FileNotFoundError:
        raise HilError("the 'ip' command (iproute2) is not installed") from None


def run(args: argparse.Namespace) -> int:
    from hil.wire.bus import vcan_state

    if os.geteuid() != 0:
        raise HilError(f"hil vcan {args.action} needs root (try: sudo hil vcan {args.action})")
    state = vcan_state(args.name)
    if args.action == "down":
        if state == "missing":
            print(f"{args.name}: not present")
            return 0
        result = _ip("link", "delete", "dev", args.name)
        if result.returncode:
            raise HilError(f"cannot remove {args.name}: {result.stderr.strip()}")
        print(f"{args.name}: removed")
        return 0
    if state == "missing":
        subprocess.run(["modprobe", "vcan"], capture_output=True)
        result = _ip("link", "add", "dev", args.name, "type", "vcan")
        if result.returncode:
            raise HilError(f"cannot create {args.name}: {result.stderr.strip() or 'failed'} "
                           "(this kernel may lack CAN support; see scripts/vcan-vm)")
    if getattr(args, "fd", False):
        from hil.wire.bus import CANFD_MTU

        # the MTU of a vcan can only change while it is down
        for words in (("link", "set", "down", args.name), ("link", "set", args.name, "mtu", str(CANFD_MTU))):
            result = _ip(*words)
            if result.returncode:
                raise HilError(f"cannot set the CAN FD MTU {CANFD_MTU} on {args.name}: {result.stderr.strip()}")
    result = _ip("link", "set", "up", args.name)
    if result.returncode:
        raise HilError(f"cannot bring {args.name} up: {result.stderr.strip()}")
    from hil.wire.bus import interface_mtu

    mtu = interface_mtu(args.name)
    print(f"{args.name}: up" + (f", MTU {mtu} ({'CAN FD' if mtu == 72 else 'classical CAN'})" if mtu else ""))
    return 0
