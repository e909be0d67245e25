"""A small sweep spec and a way to run `hil sweep` as a subprocess (shared by the sweep tests)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TIMEOUT_S = 300

# 8 short stops (5 m/s): 2 surfaces x 2 laws x 2 Monte Carlo draws of mu_scale (and their seeds)
SMALL_SPEC = """\
scenario = "emergency"
[grid]
initial_speed_mps = [5.0]
surface = ["dry", "wet"]
controller = ["proposed", "traditional"]
[monte_carlo]
cases = 2
seed = 3
mu_scale = { uniform = [0.9, 1.0] }
"""


def env() -> dict[str, str]:
    values = {key: value for key, value in os.environ.items() if not key.startswith("CAN_")}
    values["PYTHONDONTWRITEBYTECODE"] = "1"
    return values


def hil_sweep(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil", "sweep", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=TIMEOUT_S, env=env())
