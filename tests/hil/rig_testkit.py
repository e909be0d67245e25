"""Helpers for the rig tests: run `hil sim` / `hil run` in-process and read their run folders."""
from __future__ import annotations

import itertools
from pathlib import Path

from hil.cli import main
from hil.run.runlog import read_summary, read_trace

_channel = itertools.count()


def run_cli(args: list[str], out: Path) -> tuple[dict, dict]:
    """Run a `hil` subcommand writing to ``out``; return (summary, trace)."""
    code = main(args + ["--out", str(out), "--no-report", "--quiet"])
    assert code == 0, f"hil {' '.join(args)} exited {code}"
    return read_summary(out / "summary.json"), read_trace(out / "trace.csv")


def fresh_virtual_channel() -> str:
    return f"virtual:rig-test-{next(_channel)}"
