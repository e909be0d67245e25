"""The pytest plugin ``brake_hil`` (entry point ``pytest11``): the ``hil_rig`` fixture and its options.

Options: ``--hil-bus SPEC`` (the bus every ``hil_rig.run`` uses unless the test says otherwise;
default ``virtual``, the single-thread lockstep; ``socketcan:vcan0`` runs the ECU and the plant as
two processes in realtime), ``--hil-keep-runs DIR`` (write every run folder under DIR, with its
figures and report.md, and keep it; default: pytest's temporary folders, no report).
A rig error (unknown controller, bad option value, missing vcan0) fails the test with its one line.
"""
from __future__ import annotations

import re

import pytest


def pytest_addoption(parser):
    group = parser.getgroup("brake_hil", "brake-hil rig")
    group.addoption("--hil-bus", default="virtual", metavar="SPEC",
                    help="bus for hil_rig runs: virtual (lockstep, default), socketcan:vcan0, udp_multicast, ...")
    group.addoption("--hil-keep-runs", default=None, metavar="DIR",
                    help="write each hil_rig run folder (with figures and report.md) under DIR and keep it")


def pytest_configure(config):
    config.addinivalue_line("markers", "hil: a test that runs the brake-hil rig (the hil_rig fixture)")


@pytest.fixture
def hil_rig(request, tmp_path_factory):
    """The rig for this test: ``hil_rig.run(scenario, controller=None, **options) -> RunResult``."""
    from hil.errors import HilError
    from hil.testing.rig import HilRig

    keep = request.config.getoption("--hil-keep-runs")
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", request.node.nodeid)[-80:]
    if keep:
        from pathlib import Path

        root = Path(keep) / name
        root.mkdir(parents=True, exist_ok=True)
    else:
        root = tmp_path_factory.mktemp("hil-" + name[-30:], numbered=True)
    rig = _FailingRig(root, bus=request.config.getoption("--hil-bus"), report=bool(keep), error=HilError)
    yield rig
    rig.close()


class _FailingRig:
    """:class:`hil.testing.rig.HilRig` whose rig errors fail the test with their one line (no traceback)."""

    def __init__(self, root, *, bus, report, error):
        from hil.testing.rig import HilRig

        self._rig = HilRig(root, bus=bus, report=report)
        self._error = error

    def __getattr__(self, name):
        return getattr(self._rig, name)

    def run(self, scenario: str = "emergency", controller=None, **options):
        try:
            return self._rig.run(scenario, controller, **options)
        except self._error as exc:
            pytest.fail(f"hil: {exc}", pytrace=False)
