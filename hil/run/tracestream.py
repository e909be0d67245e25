"""A run's trace written as it goes, in fixed memory: ``trace.csv`` rows and the streaming summary.

:class:`StreamedTrace` is the ``sink`` of :func:`hil.nodes.tick.run_ticks`: each row goes into a
small buffer; every ``chunk_rows`` rows the buffer becomes one numpy block that feeds the
:class:`hil.analysis.streammetrics.TraceSummary` (every row counts in the summary) and every K-th
row of it is written to ``trace.csv`` (``--trace-decimate K``; the last row of the run is always
written). Memory stays at one chunk whatever the run length. The file has the columns and number
format of :func:`hil.run.runlog.write_trace`, so with K = 1 it is the same file byte for byte.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from hil.nodes.trace import TRACE_COLUMNS
from hil.run.runlog import format_trace_value

CHUNK_ROWS = 4096


class StreamedTrace:
    def __init__(self, path: Path, summary, *, decimate: int = 1, chunk_rows: int = CHUNK_ROWS,
                 columns: tuple[str, ...] = TRACE_COLUMNS):
        if decimate < 1:
            raise ValueError("decimate must be >= 1")
        self.path = Path(path)
        self.summary = summary
        self.decimate = decimate
        self.columns = columns
        self.chunk_rows = chunk_rows
        self.rows = 0                    # rows added (every tick)
        self.rows_written = 0            # rows in trace.csv
        self._buffer: list[list[float]] = []
        self._first_in_buffer = 0        # the row number of the buffer's first row
        self._last_written = -1
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)

    def add(self, row: dict) -> None:
        self._buffer.append([row[name] for name in self.columns])
        self.rows += 1
        if len(self._buffer) >= self.chunk_rows:
            self._flush_chunk()

    def add_values(self, values: list[float]) -> None:
        """One row as values in :attr:`columns` order."""
        self._buffer.append(values)
        self.rows += 1
        if len(self._buffer) >= self.chunk_rows:
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        if not self._buffer:
            return
        block = np.array(self._buffer, dtype=float)
        self.summary.add({name: block[:, index] for index, name in enumerate(self.columns)})
        start = self._first_in_buffer
        first = (-start) % self.decimate
        for offset in range(first, len(block), self.decimate):
            self._write(block[offset], start + offset)
        self._pending_last = (block[-1], start + len(block) - 1)
        self._first_in_buffer += len(block)
        self._buffer = []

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
