"""Run folders: ``trace.csv`` (one row per control tick, columns :data:`hil.nodes.trace.TRACE_COLUMNS`)
and ``summary.json``; JSON is written here and nowhere else (:func:`write_json`)."""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np

from hil.nodes.trace import TRACE_COLUMNS


def write_trace(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write ``trace.csv`` with exactly :data:`TRACE_COLUMNS`, in that order."""
    missing = [name for name in TRACE_COLUMNS if name not in columns]
    if missing:
        raise ValueError(f"trace is missing columns: {', '.join(missing)}")
    rows = len(columns["time_s"])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(TRACE_COLUMNS)
        data = [np.asarray(columns[name], dtype=float) for name in TRACE_COLUMNS]
        for index in range(rows):
            writer.writerow([format_trace_value(column[index]) for column in data])


def format_trace_value(value: float) -> str:
    """One trace.csv cell: the shortest repr that reads back to the same double; ``nan``."""
    if math.isnan(value):
        return "nan"
    return repr(float(value))


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """Read a ``trace.csv`` back into float arrays keyed by column name."""
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(cell) for cell in row] for row in reader]
    array = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: array[:, index] for index, name in enumerate(header)}


def read_node_trace(path: Path, notes: list[str] | None = None) -> dict[str, np.ndarray]:
    """A node's own trace (``plant_trace.csv``, ``ecu_trace.csv``); a last row cut short (a node killed
    mid-write) is left out, with a note in ``notes``. Missing, empty or broken files are one-line errors."""
    from hil.errors import HilError

    if not path.is_file():
        raise HilError(f"{path}: missing (the node did not write its trace)")
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        raise HilError(f"{path}: empty (the node did not write its trace)")
    header, body = rows[0], rows[1:]
    values = []
    for number, row in enumerate(body, start=2):
        try:
            if len(row) != len(header):
                raise ValueError(f"{len(row)} fields, expected {len(header)}")
            values.append([float(cell) for cell in row])
        except ValueError as exc:
            if number == len(rows):
                if notes is not None:
                    notes.append(f"{path.name}: its last row was cut short (left out)")
                break
            raise HilError(f"{path}: line {number}: {exc}") from None
    array = np.array(values, dtype=float).reshape(len(values), len(header))
    return {name: array[:, index] for index, name in enumerate(header)}


def write_json(path: Path, data: dict) -> None:
    """Write strict JSON (RFC 8259): NaN and infinities become ``null``, numpy scalars plain numbers."""
    text = json.dumps(_finite(data), indent=1, default=_json_default, allow_nan=False)
    path = Path(path)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text + "\n")
    os.replace(partial, path)   # a reader (or an interrupted writer) never sees half a file


write_summary = write_json


def _finite(value):
    if isinstance(value, float) or isinstance(value, np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value


def read_summary(path: Path) -> dict:
    with open(path) as handle:
        return json.load(handle)


def _json_default(value):
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
