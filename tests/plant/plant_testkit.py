"""Shared helpers for tests/plant: the shipped parameter set, its raw TOML, and TOML text edits."""
from __future__ import annotations

import re
import tomllib
from functools import lru_cache

from plant.params import DEFAULT_VEHICLE_FILE, VehicleParams, load_vehicle

SURFACE_NAMES = ("dry", "wet", "snow", "ice")
MPH_TO_MPS = 0.44704  # exact by definition (1 mi = 1609.344 m)


@lru_cache(maxsize=1)
def shipped_vehicle() -> VehicleParams:
    """The validated shipped vehicle (immutable, so sharing it between tests is safe)."""
    return load_vehicle()


def shipped_toml_text() -> str:
    return DEFAULT_VEHICLE_FILE.read_text()


def shipped_raw() -> dict:
    """The shipped TOML parsed independently of plant.params (a fresh dict every call)."""
    return tomllib.loads(shipped_toml_text())


def toml_with(text: str, section: str, key: str, value: str | None) -> str:
    """``text`` with ``key`` inside ``[section]`` set to the literal ``value`` (None: line removed).

    A key that is not in the section is appended right after the section header.
    """
    lines = text.splitlines()
    header = f"[{section}]"
    start = next(i for i, line in enumerate(lines) if line.strip() == header)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines))
    pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
    for index in range(start + 1, end):
        if pattern.match(lines[index]):
            if value is None:
                del lines[index]
            else:
                lines[index] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    if value is None:
        raise KeyError(f"{section}.{key} not in the TOML text")
    lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"
