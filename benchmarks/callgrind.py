"""Executed-instruction counts of a benchmark script under valgrind's callgrind (a figure the machine's load does
not change), shared by bench_ecu_instructions.py and bench_plant_instructions.py."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def instructions(script: str, argv: list[str], replays: int, folder: str) -> int:
    """Total instructions (callgrind's Ir) of ``script`` run with ``argv --replays N``."""
    name = Path(script).stem
    out = os.path.join(folder, f"callgrind.{replays}.out")
    command = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, script,
               *argv, "--replays", str(replays)]
    # a fixed string-hash seed: the dicts' layout, hence the count, the same in every run
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": "0"})
    if done.returncode != 0:
        sys.exit(f"{name}: valgrind failed: {done.stderr.strip().splitlines()[-1:]}")
    for line in Path(out).read_text().splitlines():
        if line.startswith(("summary:", "totals:")):
            return int(line.split()[1])
    sys.exit(f"{name}: no instruction total in callgrind's output")
