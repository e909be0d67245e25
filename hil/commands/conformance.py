"""`hil conformance`: check the ECU on a bus against the DBC (cycle times, E2E, ranges, safe state)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.commands._options import add_parser
from hil.errors import HilError

SELF_TEST_TIME_SCALE = 0.5   # the built-in ECU and the checker share one interpreter here: half speed


def register(subparsers) -> None:
    parser = add_parser(
        subparsers, "conformance", help="check the ECU on a bus against the DBC; pass/fail table and JUnit XML",
        description="Drive the ECU on --bus with the sensor frames of every other node of the DBC (a steady brake "
                    "application at 25 m/s), then stop one input, send it with a bad CRC, and check: cycle times "
                    "within +-10 % of GenMsgCycleTime, alive counters and CRCs, signal ranges, no unexpected "
                    "frames, the safe state (mode and fault flags in the status frame) within 3 input cycles and "
                    "its recovery. With --key on an authenticated profile (dbc/brake_hil_fd.dbc) the sensor frames "
                    "carry SecOC MACs, every authenticated frame of the ECU must verify with fresh freshness "
                    "values, and frames with a wrong MAC must put it in its safe state too. Exit 0 if every "
                    "check passes, 1 if one fails, 2 on bad input. --self-test runs it against the built-in ECU "
                    "and five broken variants of it (seven with a key).")
    parser.add_argument("--bus", default=None, metavar="SPEC", help="the bus the ECU is on (socketcan:can0, ...)")
    parser.add_argument("--dbc", default=None, metavar="FILE", help="the DBC (default: the packaged brake_hil.dbc)")
    parser.add_argument("--node", default="EBCM", help="the ECU's node name in the DBC (default EBCM)")
    parser.add_argument("--time-scale", type=float, default=None, metavar="K",
                        help="simulated time per wall time (cycle times and deadlines stretch by 1/K), for an ECU "
                             f"that runs slowed down (default 1; --self-test {SELF_TEST_TIME_SCALE:g})")
    parser.add_argument("--key", default=None, metavar="FILE",
                        help="SecOC key of an authenticated profile (dbc/brake_hil_fd.dbc), the ECU's: a file "
                             "holding 128 bits as 32 hex digits, whitespace ignored (default: $HIL_SECOC_KEY; "
                             "neither: the check runs unauthenticated and its summary says so)")
    parser.add_argument("--junit", default=None, metavar="FILE", help="also write the results as JUnit XML")
    parser.add_argument("--self-test", action="store_true",
                        help="check the built-in ECU (must pass) and five broken variants (each must be caught)")
    parser.add_argument("--frames", action="store_true",
                        help="print the frames the ECU must send (TX) and receive (RX), from the DBC, and exit")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    from hil.run.conformance import format_checks, format_frame_table, frame_table, junit_xml
    from hil.run.config import TIME_SCALE_RANGE, RunConfig
    from hil.wire.dbc import load_dbc

    db = load_dbc(args.dbc)
    frame_table(db, args.node)   # the node exists and transmits: checked before anything runs
    key = RunConfig(key_file=args.key).secoc_key(db)   # hil run's path: a malformed key, or one for no SecOC
    secoc = _secoc_state(db, key)
    if args.frames:
        print(format_frame_table(db, args.node))
        return 0
    scale = args.time_scale if args.time_scale is not None else (SELF_TEST_TIME_SCALE if args.self_test else 1.0)
    low, high = TIME_SCALE_RANGE
    if not (math.isfinite(scale) and low <= scale <= high):
        raise HilError(f"--time-scale must be in [{low:g}, {high:g}], got {scale!r}")
    junit = Path(args.junit) if args.junit else None
    if junit is not None and (junit.is_dir() or not junit.parent.is_dir()):
        raise HilError(f"--junit {junit}: not a file in an existing folder")
    if args.self_test:
        if args.bus:
            raise HilError("--self-test runs the built-in ECU on its own in-process bus; drop --bus")
        return _self_test(db, args.node, scale, junit, key, secoc)
    if not args.bus:
        raise HilError("give --bus SPEC (the bus your ECU is on), or --self-test")
    from hil.run.conformance import SensorDriver, check_record
    from hil.wire.bus import check_available, dbc_is_fd, open_bus, resolve_bus

    spec = resolve_bus(args.bus)
    if not spec.crosses_processes:
        raise HilError(f"--bus {args.bus}: python-can's virtual bus does not leave this process; the ECU is "
                       "elsewhere (use socketcan:vcan0, socketcan:can0 or udp_multicast)")
    fd = dbc_is_fd(db)      # udp_multicast and SocketCAN carry FD frames only when opened for them
    check_available(spec, fd=fd)
    bus = open_bus(spec, fd=fd)
    try:
        driver = SensorDriver(bus, db, args.node, scale, key)
        print(f"hil conformance: driving node {args.node} on {spec} for {driver.ticks * driver.period_s / scale:.1f} s"
              + (f" (SecOC: {secoc})" if secoc else "") + " ...", file=sys.stderr)
        record = driver.run()
    finally:
        bus.shutdown()
    checks = check_record(record, db, args.node, key)
    print(format_checks(checks))
    failed = [c for c in checks if not c.passed]
    print(f"{len(checks) - len(failed)} of {len(checks)} checks passed" + (f"; SecOC: {secoc}" if secoc else "")
          + (f"; FAILED: {failed[0].detail}" if failed else ""))
    if junit is not None:
        junit.write_bytes(junit_xml({f"conformance {args.node} on {spec}": checks}))
    return 1 if failed else 0


def _secoc_state(db, key) -> str | None:
    """What the summary says of SecOC: None (the DBC has none), authenticated, or unauthenticated (no key)."""
    from hil.wire.secoc import secoc_profile

    if secoc_profile(db) is None:
        return None
    return "authenticated (AES-128-CMAC)" if key is not None else \
        "unauthenticated (no key: MACs and freshness not checked)"


def _self_test(db, node: str, scale: float, junit: Path | None, key, secoc: str | None) -> int:
    from hil.run.conformance import Check, first_failure, format_checks, junit_xml
    from hil.run.conformance_selftest import EXPECTED_FAILURE, run_builtin, variants

    builtin = run_builtin(db, node=node, time_scale=scale, key=key)
    print(f"built-in ECU ({node}, time scale {scale:g}" + (f", SecOC: {secoc}" if secoc else "") + "):")
    print(format_checks(builtin))
    ok = all(c.passed for c in builtin)
    print(f"built-in ECU: {'PASS' if ok else 'FAIL'} ({sum(c.passed for c in builtin)} of {len(builtin)} checks)\n")
    caught_rows = []
    for variant in variants(key):
        checks = run_builtin(db, variant, node=node, time_scale=scale, key=key)
        first = first_failure(checks)
        expected = [c for c in checks if not c.passed and c.name.startswith(EXPECTED_FAILURE[variant])]
        caught = bool(expected)
        reason = expected[0].detail if expected else (first.detail if first else "every check passed")
        print(f"{variant:20s} {'caught' if caught else 'MISSED'}: {reason}")
        caught_rows.append(Check(variant, caught, reason))
        ok = ok and caught
    print(f"\nself-test: {'PASS' if ok else 'FAIL'}" + (f" (SecOC: {secoc})" if secoc else ""))
    if junit is not None:
        junit.write_bytes(junit_xml({f"built-in {node}": builtin, "broken variants caught": caught_rows}))
    return 0 if ok else 1
