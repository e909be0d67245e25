"""A run's trace written as it goes, in fixed memory: ``trace.csv`` rows and the streaming summary.

:class:`StreamedTrace` is the ``sink`` of :func:`hil.nodes.tick.run_ticks`: each row goes into a
small buffer; every ``chunk_rows`` rows the buffer becomes one numpy block that feeds the
:class:`hil.analysis.streammetrics.TraceSummary` (every row counts in the summary) and every K-th
row of it is written to ``trace.csv`` (``--trace-decimate K``; the last row of the run is always
written). Memory stays at one chunk whatever the run length. The file has the columns and number
format of :func:`hil.run.runlog.write_trace`, so with K = 1 it is the same file byte for byte;
``trace.csv.gz`` (``--trace-format gz``) is that text gzip-compressed as it is written
(:func:`hil.nodes.trace.open_trace_file`), so ``zcat trace.csv.gz`` is the same text.
"""
from __future__ import annotations

import csv
import math
from operator import itemgetter
from pathlib import Path

import numpy as np

from hil.nodes.trace import TRACE_COLUMNS, TraceLines, open_trace_file
from hil.run.runlog import format_trace_value

CHUNK_ROWS = 4096


def open_trace_stream(setup, out_dir: Path, decimate: int | None = None,
                      columns: tuple[str, ...] = TRACE_COLUMNS) -> "StreamedTrace":
    """The streamed trace.csv[.gz] of a run into ``out_dir`` (every K-th row) with its streaming summary;
    ``columns``: :data:`TRACE_COLUMNS` and maybe more after them (a bus run's :func:`merged_node_columns`)."""
    from hil.run.metadata import trace_summary

    every = setup.config.trace_every if decimate is None else decimate
    return StreamedTrace(Path(out_dir) / setup.config.trace_name, trace_summary(setup), decimate=every,
                         columns=columns)


class StreamedTrace:
    def __init__(self, path: Path, summary, *, decimate: int = 1, chunk_rows: int = CHUNK_ROWS,
                 columns: tuple[str, ...] = TRACE_COLUMNS):
        if decimate < 1:
            raise ValueError("decimate must be >= 1")
        self.path = Path(path)
        self.summary = summary
        self.decimate = decimate
        self.columns = columns
        self._row_values = itemgetter(*columns) if len(columns) > 1 else (lambda row: (row[columns[0]],))
        self.chunk_rows = chunk_rows
        self.rows = 0                    # rows added (every tick)
        self.rows_written = 0            # rows in trace.csv
        # the rows of the present chunk, as doubles, in one block refilled for every chunk: no Python float
        # outlives its row (a list of rows held them, 4096 x 43 objects per chunk), and no block per chunk is
        # allocated and freed (either fragmented the heap of a long merge: RSS grew chunk after chunk)
        self._block: np.ndarray | None = None
        self._filled = 0                 # rows in the block
        self._first_in_buffer = 0        # the row number of the block's first row
        self._last_written = -1
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open_trace_file(self.path, "w")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)

    def add(self, row: dict) -> None:
        self.add_values(self._row_values(row))   # the row's values in column order

    def add_values(self, values: list[float]) -> None:
        """One row as values in :attr:`columns` order."""
        if self._block is None:   # one block for every chunk: a fresh one per chunk fragmented the heap
            self._block = np.empty((self.chunk_rows, len(self.columns)))
        self._block[self._filled] = values
        self._filled += 1
        self.rows += 1
        if self._filled >= self.chunk_rows:
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        if not self._filled:
            return
        block = self._block[:self._filled]
        self._filled = 0   # the summary and the pending last row keep copies, not views: the block is refilled
        self.summary.add({name: block[:, index] for index, name in enumerate(self.columns)})
        start = self._first_in_buffer
        first = (-start) % self.decimate
        for offset in range(first, len(block), self.decimate):
            self._write(block[offset], start + offset)
        self._pending_last = (block[-1].copy(), start + len(block) - 1)
        self._first_in_buffer += len(block)

    def _write(self, values, number: int) -> None:
        self._writer.writerow([format_trace_value(value) for value in values])
        self.rows_written += 1
        self._last_written = number

    def close(self) -> None:
        """Feed the last rows to the summary, write the run's last row if decimation skipped it, close."""
        if self._file is None:
            return
        self._flush_chunk()
        pending = getattr(self, "_pending_last", None)
        if pending is not None and pending[1] != self._last_written:
            self._write(*pending)
        self._file.flush()
        self._file.close()
        self._file = None
        self._block = None   # the chunk's doubles (~1.7 MB for a merged trace's 4096 x 51)


def node_rows(path: Path, notes: list[str] | None = None):
    """(header, iterator of float rows) of a node's own trace, read as it streams: a last row cut short
    (a node killed mid-write) is left out with a note, as :func:`hil.run.runlog.read_node_trace` does."""
    from hil.errors import HilError

    if not path.is_file():
        raise HilError(f"{path}: missing (the node did not write its trace)")
    lines = TraceLines(path)   # a .gz whose writer was killed: its rows up to the cut
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None:
        raise HilError(f"{path}: empty (the node did not write its trace)")

    def rows():
        pending = None     # a bad row is an error only if another row follows it
        for number, row in enumerate(reader, start=2):
            if pending is not None:
                raise HilError(f"{path}: line {pending[0]}: {pending[1]}")
            try:
                if len(row) != len(header):
                    raise ValueError(f"{len(row)} fields, expected {len(header)}")
                values = [float(cell) for cell in row]
            except ValueError as exc:
                pending = (number, exc)
                continue
            yield values
        if (pending is not None or lines.cut) and notes is not None:
            notes.append(f"{path.name}: its last row was cut short (left out)")

    return header, rows()


def merged_node_columns() -> tuple[str, ...]:
    """The columns of the node traces that are not trace columns, as a bus run's merged trace carries them
    after :data:`TRACE_COLUMNS`: ``plant_<name>`` (tick, wall_s, commands_valid) and ``ecu_<name>`` (tick, wall_s,
    sim_time_s, compute_us, fault_flags), so the merged trace holds every column of both node traces."""
    from hil.nodes.ecu_node import ECU_TRACE_FIELDS
    from hil.nodes.plant_node import PLANT_TRACE_FIELDS

    return (tuple(f"plant_{name}" for name in PLANT_TRACE_FIELDS if name not in TRACE_COLUMNS)
            + tuple(f"ecu_{name}" for name in ECU_TRACE_FIELDS if name not in TRACE_COLUMNS))


def stream_merge(plant_path: Path, ecu_path: Path | None, clock: str, sink: StreamedTrace,
                 notes: list[str] | None = None, ecu_fill: float = 0.0) -> dict:
    """:func:`hil.run.bussummary.merge_traces` row by row, into ``sink``: each plant row with the ECU's
    row of the same tick (lockstep) or its latest row by wall time (realtime); the ECU's columns are
    ``ecu_fill`` (0) where there is none. Reads both node traces once, keeps one row of each.
    ``ecu_path`` None: no ECU trace (an external ECU), every ECU column is ``ecu_fill``.

    A sink column ``plant_<name>`` / ``ecu_<name>`` (:func:`merged_node_columns`) is that node trace's own
    column ``name``: NaN where the node trace has no such column, or (ECU) no row was joined.

    Returns the plant rows merged (``rows``), the plant's first and last ``wall_s``, the ECU rows read
    (``ecu_rows``) and how many of them were joined to a plant row (``ecu_rows_joined``): when the two
    are equal, every row of both node traces is in the merged trace."""
    plant_header, plant_rows = node_rows(plant_path, notes)
    if ecu_path is None:
        from hil.nodes.ecu_node import ECU_TRACE_FIELDS

        ecu_header, ecu_rows = list(ECU_TRACE_FIELDS), iter(())
    else:
        ecu_header, ecu_rows = node_rows(ecu_path, notes)
    key = "tick" if clock == "lockstep" else "wall_s"
    plant_key, ecu_key = plant_header.index(key), ecu_header.index(key)
    nan = math.nan
    sources = []   # (0 plant column | 1 ECU column, 0 without a row | 2 zero | 3 NaN | 4 ECU column, NaN without a row)
    for name in sink.columns:
        if name in plant_header:
            sources.append((0, plant_header.index(name)))
        elif name in ecu_header:
            sources.append((1, ecu_header.index(name)))
        elif name.startswith("plant_") and name[6:] in plant_header:
            sources.append((0, plant_header.index(name[6:])))
        elif name.startswith("ecu_") and name[4:] in ecu_header:
            sources.append((4, ecu_header.index(name[4:])))
        elif name.startswith(("plant_", "ecu_")) and name not in TRACE_COLUMNS:
            sources.append((3, 0))
        else:
            sources.append((2, 0))
    current = None                 # the ECU row joined to the present plant row
    upcoming = next(ecu_rows, None)
    ecu_read = 0 if upcoming is None else 1
    joined, last_joined = 0, None
    wall = plant_header.index("wall_s") if "wall_s" in plant_header else None
    merged, first_wall, last_wall = 0, None, None
    for plant_row in plant_rows:
        merged += 1
        if wall is not None:
            last_wall = plant_row[wall]
            first_wall = last_wall if first_wall is None else first_wall
        target = plant_row[plant_key]
        if clock == "lockstep":
            while upcoming is not None and upcoming[ecu_key] < target:
                upcoming = next(ecu_rows, None)
                ecu_read += upcoming is not None
            matched = upcoming if upcoming is not None and upcoming[ecu_key] == target else None
        else:
            while upcoming is not None and upcoming[ecu_key] <= target:
                current, upcoming = upcoming, next(ecu_rows, None)
                ecu_read += upcoming is not None
            matched = current
        if matched is not None and matched is not last_joined:
            joined, last_joined = joined + 1, matched
        if matched is None:
            sink.add_values([plant_row[index] if source == 0 else ecu_fill if source == 1 else
                             0.0 if source == 2 else nan for source, index in sources])
        else:
            sink.add_values([plant_row[index] if source == 0 else matched[index] if source in (1, 4) else
                             0.0 if source == 2 else nan for source, index in sources])
    for _ in ecu_rows:   # read to the end: a broken ECU row is reported like the in-memory merge does
        ecu_read += 1
    return {"rows": merged, "first_wall_s": first_wall, "last_wall_s": last_wall,
            "ecu_rows": ecu_read, "ecu_rows_joined": joined}


def node_trace_file(folder: Path, kind: str) -> Path:
    """A node's own trace in ``folder``: <kind>_trace.csv, else <kind>_trace.csv.gz (else the .csv name)."""
    for suffix in (".csv", ".csv.gz"):
        path = Path(folder) / f"{kind}_trace{suffix}"
        if path.is_file():
            return path
    return Path(folder) / f"{kind}_trace.csv"
