"""Fixtures shared by the ECU node tests, and by the two QEMU-guest (kernel vcan0) modules."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from controller.params import load_controller
from hil.nodes.ecu_node import EcuNode
from hil.wire.dbc import load_dbc
from rig_testkit import authenticated, run_hil


@pytest.fixture
def ecu_and_peer(open_buses):
    """(the ECU node on the classical DBC, told dry; a second bus on the same channel for the test's side)."""
    ecu_bus, peer = open_buses(2)
    node = EcuNode(ecu_bus, load_dbc(), load_controller(0.002, "dry"))
    yield node, peer
    node.close()


@pytest.fixture(scope="session")
def vcan_runs(tmp_path_factory) -> Path:
    """Where the vcan tests write their runs: a temporary folder (in the guest, the guest's own /tmp), or
    ``$HIL_VCAN_RUNS_DIR`` to keep them for inspection (e.g. a folder under the repo's ``.vm/``, which the
    host sees)."""
    kept = os.environ.get("HIL_VCAN_RUNS_DIR")
    if kept:
        root = Path(kept)
        root.mkdir(parents=True, exist_ok=True)
        return root
    return tmp_path_factory.mktemp("vcan-runs")


@pytest.fixture(scope="module")
def fd_vcan0():
    """vcan0 with the CAN FD MTU (``hil vcan up --fd``, root); the MTU it had is restored afterwards."""
    from hil.wire.bus import CANFD_MTU, interface_mtu

    before = interface_mtu("vcan0")
    if os.geteuid() != 0:
        pytest.skip("setting the FD MTU needs root")
    run_hil("vcan", "up", "--fd")
    assert interface_mtu("vcan0") == CANFD_MTU
    yield
    if before is not None and before != CANFD_MTU:     # the MTU of a vcan changes only while it is down
        for words in (("down",), ("mtu", str(before)), ("up",)):
            subprocess.run(["ip", "link", "set", "vcan0", *words], check=True)


@pytest.fixture(scope="session")
def lockstep_on_virtual(vcan_runs):
    """``lockstep_on_virtual(dbc, scenario)``: the folder of ``hil run SCENARIO --dbc DBC --bus virtual --clock
    lockstep`` (authenticated on the FD profile), run once per session: the reference every vcan0 run is held to."""
    runs: dict[tuple[str, str], Path] = {}

    def reference(dbc: Path, scenario: str) -> Path:
        label = (dbc.stem, scenario)
        if label not in runs:
            out = vcan_runs / f"lockstep-virtual-{dbc.stem}-{scenario}"
            run_hil("run", scenario, "--dbc", str(dbc), "--bus", "virtual", "--clock", "lockstep", "--out", str(out),
                    "--no-report", "--quiet", "--force", key=authenticated(dbc))
            runs[label] = out
        return runs[label]

    return reference
