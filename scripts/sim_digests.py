"""SHA-256 digests of `hil sim` results: one line per run, for "the same results bit for bit" checks.

Each line is a run's name, its tick count, the digest of every trace column's bytes (in TRACE_COLUMNS
order) and the digest of its summary (without the loop's wall time; the checkout's path masked). Run it
on two commits and compare the outputs: an optimisation that changes no result prints the same lines.

    python scripts/sim_digests.py [--only NAME,NAME,...] [--ecu-jit on]

``--ecu-jit on`` runs the ECU's compiled control step (hil.nodes.compiled_law) in every run it covers (the
built-in laws in paper mode: all but the estimating and lag-filling runs); its lines must equal the default's.

The runs cover the plant's paths: roads (a jump, a checkerboard), surfaces, the lagged actuators, the
estimating ECU, sensor faults, both laws, both DBC profiles, exact and quantized frames, the US06
leg. About a minute, measured on a loaded 2-core machine.
"""
from __future__ import annotations

import argparse
import hashlib
import json

from hil.nodes.trace import TRACE_COLUMNS
from hil.run.config import RunConfig
from hil.run.sim import simulate
from hil.wire.faultspec import parse_fault


def _cases() -> dict[str, RunConfig]:
    from hil.wire.dbc import default_dbc_path

    fd = str(default_dbc_path().with_name("brake_hil_fd.dbc"))
    faults = (parse_fault("sensor:wheel_speed_front:stuck@0.5-1.0"),
              parse_fault("sensor:vehicle_speed:noise=0.3@0.2-0.9"))
    return {
        "emergency-dry": RunConfig("emergency"),
        "emergency-dry-quantize": RunConfig("emergency", quantize=True),
        "emergency-dry-reference-codec": RunConfig("emergency", quantize=True, codec="reference"),
        "emergency-ice": RunConfig("emergency", surface="ice"),
        "emergency-wet-seed2-disturbance": RunConfig("emergency", surface="wet", seed=2, disturbance_nm=50.0),
        "emergency-lagged": RunConfig("emergency", actuators="lagged"),
        "emergency-lagged-quantize": RunConfig("emergency", actuators="lagged", quantize=True),
        "emergency-estimation": RunConfig("emergency", estimation=True),
        "emergency-estimation-quantize": RunConfig("emergency", estimation=True, quantize=True),
        "locked": RunConfig("locked"),
        "emergency-jump": RunConfig("emergency", surface="dry:ice@20"),
        "emergency-checkerboard": RunConfig("emergency", surface="dry:wet@10/5"),
        "emergency-fd": RunConfig("emergency", dbc_file=fd),
        "emergency-fd-quantize": RunConfig("emergency", dbc_file=fd, quantize=True),
        "emergency-sensor-faults": RunConfig("emergency", noise=False, faults=faults),
        "emergency-traditional": RunConfig("emergency", law="traditional"),
        "us06": RunConfig("us06"),
        "us06-quantize": RunConfig("us06", quantize=True),
    }


def digests(config: RunConfig) -> tuple[int, str, str]:
    """(ticks, trace digest, summary digest) of one `hil sim` run."""
    result = simulate(config)
    trace = hashlib.sha256()
    for name in TRACE_COLUMNS:
        trace.update(result.trace[name].tobytes())
    from hil.wire.dbc import default_dbc_path

    summary = {key: value for key, value in result.summary.items() if key != "loop_wall_s"}
    checkout = str(default_dbc_path().parent.parent)   # paths into the checkout (DBC, cycle file) name it
    text = json.dumps(summary, sort_keys=True, default=repr).replace(checkout, "<checkout>")
    return len(result.trace["time_s"]), trace.hexdigest()[:16], hashlib.sha256(text.encode()).hexdigest()[:16]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated run names (default: all)")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="off",
                        help="'on': the ECU's compiled control step wherever it applies (default off)")
    args = parser.parse_args(argv)
    cases = _cases()
    names = [name for name in args.only.split(",") if name] or list(cases)
    unknown = [name for name in names if name not in cases]
    if unknown:
        parser.error(f"unknown run {unknown[0]!r} (known: {', '.join(cases)})")
    for name in names:
        config = cases[name]
        if args.ecu_jit == "on" and not (config.estimation or config.lag_fill):
            config = config.replace(ecu_jit=True)
        ticks, trace, summary = digests(config)
        print(f"{name:34s} {ticks:6d} ticks  trace {trace}  summary {summary}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
