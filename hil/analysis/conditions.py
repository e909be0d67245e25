"""The conditions a run's figures were measured under, as one line each: the nodes' interpreter and the host's steal.

A realtime figure moves with the interpreter's build (:mod:`hil.run.interpreter` records it) and with the host
(:mod:`hil.run.steal` records its steal time), so the report's header (:mod:`hil.analysis.report`) and the
benchmarks print them beside the figures. Pure formatting of the recorded dicts; reads nothing.
"""
from __future__ import annotations


def interpreter_label(interpreter: dict) -> str:
    """``CPython 3.11.7 (libpython shared)`` from a node's ``interpreter`` record."""
    return f"{interpreter.get('implementation', '?')} {interpreter.get('version', '?')} " \
           f"(libpython {interpreter.get('libpython', '?')})"


def steal_label(record: dict) -> str:
    """``310 ms over 8.4 s (1.9 % of the machine's CPU time)`` from a run's ``host_steal`` record."""
    return (f"{record['steal_ms']:.0f} ms over {record['wall_s']:.1f} s "
            f"({100.0 * record['share']:.1f} % of the machine's CPU time)")
