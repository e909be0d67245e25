"""hil.analysis.conditions: the one-line labels of a run's interpreter and host steal records."""
from __future__ import annotations

from hil.analysis.conditions import interpreter_label, steal_label


def test_the_interpreter_label_is_one_line_with_the_version_and_the_linkage():
    assert interpreter_label({"implementation": "CPython", "version": "3.11.2", "libpython": "static",
                              "executable": "/usr/bin/python3.11"}) == "CPython 3.11.2 (libpython static)"
    assert interpreter_label({}) == "? ? (libpython ?)"


def test_the_steal_label_gives_the_steal_the_interval_and_the_share_in_percent():
    assert steal_label({"steal_ms": 310.4, "wall_s": 8.43, "share": 0.0191}) == \
        "310 ms over 8.4 s (1.9 % of the machine's CPU time)"
    assert steal_label({"steal_ms": 0.0, "wall_s": 3.0, "share": 0.0}) == "0 ms over 3.0 s (0.0 % of the machine's CPU time)"
