"""The plant process never imports the controller; the ECU process never imports the plant's simulation.

Each check runs a node's real code path in a fresh interpreter: the CLI builds the subcommand's
parser (`build_parser(kind)`, as `main` does), the config is loaded the way `hil ecu`/`hil plant`
load it, and the node is built on a bus; then ``sys.modules`` is inspected.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys
from hil.cli import build_parser
from hil.run.config import RunConfig
from hil.wire.bus import BusSpec, open_bus
kind = sys.argv[1]
argv = [kind, "emergency"] if kind == "plant" else [kind]
args = build_parser(kind).parse_args(argv + ["--bus", "virtual:separation"])
config = RunConfig.from_args(args)
db = config.load_dbc()
bus = open_bus(BusSpec("virtual", "separation", "test"))
if kind == "plant":
    from hil.nodes.plant_node import PlantNode
    setup = config.load_plant(db)
    node = PlantNode(bus, db, setup.vehicle, setup.settings, codec=config.make_codec(db))
else:
    from hil.nodes.ecu_node import EcuNode
    node = EcuNode(bus, db, config.load_controller(db), codec=config.make_codec(db))
from hil.run.clock import node_clock
node_clock(0.002)
bus.shutdown()
print(json.dumps(sorted(sys.modules)))
"""

PLANT_SIMULATION = ("plant.vehicle", "plant.driver", "plant.sensors", "plant.scenarios", "plant.battery")


def _modules(kind: str) -> list[str]:
    result = subprocess.run([sys.executable, "-c", SCRIPT, kind], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def plant_modules() -> list[str]:
    return _modules("plant")


@pytest.fixture(scope="module")
def ecu_modules() -> list[str]:
    return _modules("ecu")


def test_the_plant_process_never_imports_the_controller(plant_modules):
    assert [name for name in plant_modules if name == "controller" or name.startswith("controller.")] == []
    assert "hil.nodes.ecu_side" not in plant_modules and "hil.nodes.ecu_node" not in plant_modules
    assert "plant.vehicle" in plant_modules     # the check sees what the plant does import


def test_the_ecu_process_never_imports_the_plant_simulation(ecu_modules):
    assert [name for name in ecu_modules if name in PLANT_SIMULATION] == []
    assert "hil.nodes.plant_side" not in ecu_modules and "hil.nodes.plant_node" not in ecu_modules
    assert "controller.brake_controller" in ecu_modules
