"""Run folders: ``trace.csv`` (one row per control tick, columns :data:`hil.nodes.trace.TRACE_COLUMNS`)
and ``summary.json``; JSON is written here and nowhere else (:func:`write_json`)."""
from __future__ import annotations

import csv
import json
import math
import os
import re
from pathlib import Path

import numpy as np

from hil.nodes.trace import TRACE_COLUMNS, TraceLines, open_trace_file

TRACE_FILES = ("trace.csv", "trace.csv.gz")   # a run folder's trace: plain, or gzip-compressed (--trace-format gz)
READ_LINES_BYTES = 1 << 23   # the fast reader takes about this much text at a time


def trace_file(folder: Path) -> Path:
    """The trace of a run folder: ``trace.csv``, else ``trace.csv.gz`` (the first that exists; else trace.csv)."""
    for name in TRACE_FILES:
        if (Path(folder) / name).is_file():
            return Path(folder) / name
    return Path(folder) / TRACE_FILES[0]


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


def read_trace(path: Path, every: int = 1) -> dict[str, np.ndarray]:
    """Read a ``trace.csv`` or ``trace.csv.gz`` back into float arrays keyed by column name.

    ``every`` = k keeps rows 0, k, 2k, ... and the last (for plotting a long run): the other lines
    are split off but never parsed, and the kept ones are parsed by numpy's C reader a block of
    ~8 MB of text at a time, so memory is the kept rows plus one block."""
    if every < 1:
        raise ValueError("every must be >= 1")
    with open_trace_file(path) as handle:
        header = next(csv.reader([handle.readline()]))
        blocks, seen, last, last_kept = [], 0, None, False
        while True:
            lines = handle.readlines(READ_LINES_BYTES)
            if not lines:
                break
            kept = lines[(-seen) % every::every]
            last, last_kept = lines[-1], (seen + len(lines) - 1) % every == 0
            seen += len(lines)
            if kept:
                blocks.append(_parse_rows(kept, len(header)))
        if last is not None and not last_kept:
            blocks.append(_parse_rows([last], len(header)))
    array = np.concatenate(blocks) if blocks else np.zeros((0, len(header)))
    return {name: array[:, index] for index, name in enumerate(header)}


def _parse_rows(lines: list[str], columns: int) -> np.ndarray:
    rows = np.loadtxt(lines, delimiter=",", dtype=float, ndmin=2, comments=None)
    if rows.shape[1] != columns:
        raise ValueError(f"{rows.shape[1]} fields, expected {columns}")
    return rows


def read_node_trace(path: Path, notes: list[str] | None = None) -> dict[str, np.ndarray]:
    """A node's own trace (``plant_trace.csv``, ``ecu_trace.csv``); a last row cut short (a node killed
    mid-write) is left out, with a note in ``notes``. Missing, empty or broken files are one-line errors."""
    from hil.errors import HilError

    if not path.is_file():
        raise HilError(f"{path}: missing (the node did not write its trace)")
    lines = TraceLines(path)   # a .gz whose writer was killed: its rows up to the cut
    rows = list(csv.reader(lines))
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
                break
            raise HilError(f"{path}: line {number}: {exc}") from None
    if (len(values) < len(body) or lines.cut) and notes is not None:
        notes.append(f"{path.name}: its last row was cut short (left out)")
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


_JSON_TOKEN = re.compile(r'["{}\[\]]')


def read_json_object(path: Path, skip: tuple[str, ...] = ()) -> dict:
    """The JSON object in ``path`` without its top-level members named in ``skip``, which are stepped over
    in the text, never parsed: a node's stats file holds the ECU's reaction timeline (up to 20 000
    points, ~2 MB of Python objects after a 10-minute drive cycle), which only a run with faults reads."""
    text = Path(path).read_text()
    if not skip:
        return json.loads(text)
    decoder = json.JSONDecoder()
    position = _skip_space(text, 0)
    if text[position:position + 1] != "{":
        return json.loads(text)   # not an object: json's own error (or value)
    found: dict = {}
    position = _skip_space(text, position + 1)
    while text[position:position + 1] != "}":
        if text[position:position + 1] != '"':
            return json.loads(text)   # malformed: let json say where
        key, position = json.decoder.scanstring(text, position + 1)
        position = _skip_space(text, position)
        if text[position:position + 1] != ":":
            return json.loads(text)
        position = _skip_space(text, position + 1)
        if key in skip:
            position = _skip_value(text, position)
        else:
            found[key], position = decoder.raw_decode(text, position)
        position = _skip_space(text, position)
        if text[position:position + 1] == ",":
            position = _skip_space(text, position + 1)
    return found


def _skip_space(text: str, position: int) -> int:
    while position < len(text) and text[position] in " \t\r\n":
        position += 1
    return position


def _skip_value(text: str, position: int) -> int:
    """The end of the JSON value at ``position``, found by its brackets and strings alone."""
    if text[position:position + 1] not in ("{", "["):
        return json.JSONDecoder().raw_decode(text, position)[1]   # a scalar: small
    depth = 0
    while True:
        match = _JSON_TOKEN.search(text, position)
        if match is None:
            raise ValueError("unterminated JSON value")
        char, position = match.group(), match.end()
        if char == '"':
            position = json.decoder.scanstring(text, position)[1]
        elif char in "{[":
            depth += 1
        else:
            depth -= 1
            if depth == 0:
                return position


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
