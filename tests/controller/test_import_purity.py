"""The ECU process never imports the plant's integrator, driver, sensors or scenarios, nor the bus.

Two checks: a fresh interpreter that imports the controller's entry points and lists
``sys.modules`` (what the ECU process really pulls in, transitively), and a static AST scan of
the project's own plant/ and controller/ sources (numpy and the standard library may import
``time`` internally; what matters is that these packages do not use it or ``can`` themselves).
"""
from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# the plant's simulation half: integrator (and the battery model only it uses), driver, sensors, scenarios
PLANT_SIMULATION = ("plant.vehicle", "plant.battery", "plant.driver", "plant.sensors", "plant.scenarios")
BUS_AND_RIG = ("can", "cantools", "hil")


def _modules_after_import(*modules: str) -> set[str]:
    """sys.modules of a fresh interpreter (run from the repository root) after importing ``modules``."""
    code = ("import json, sys\n" + "".join(f"import {name}\n" for name in modules)
            + "print(json.dumps(sorted(sys.modules)))")
    completed = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60,
                               check=True)
    return set(json.loads(completed.stdout))


def _offenders(loaded: set[str], forbidden: tuple[str, ...]) -> list[str]:
    return sorted(name for name in loaded if any(name == bad or name.startswith(bad + ".") for bad in forbidden))


@pytest.fixture(scope="module")
def ecu_modules() -> set[str]:
    return _modules_after_import("controller.brake_controller", "controller.params")


def test_the_ecu_imports_no_plant_simulation_and_no_bus(ecu_modules):
    assert _offenders(ecu_modules, PLANT_SIMULATION + BUS_AND_RIG) == []


def test_the_ecu_does_import_what_it_needs(ecu_modules):
    # the listing is real: the controller's modules and the shared pure plant modules are there
    for name in ("controller.brake_controller", "controller.params", "controller.smc", "controller.reference",
                 "controller.torque_split", "plant.equations", "plant.params", "plant.tire", "plant.motor"):
        assert name in ecu_modules


def test_the_check_sees_a_transitive_import():
    # the same listing for the plant node's model shows what the ECU must not pull in
    loaded = _modules_after_import("plant.vehicle")
    assert _offenders(loaded, PLANT_SIMULATION) == ["plant.battery", "plant.vehicle"]


def _imported_names(path: Path) -> set[str]:
    """Every module name an ``import`` or ``from ... import`` in ``path`` names (absolute imports)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _sources(package: str) -> list[Path]:
    files = sorted((ROOT / package).glob("*.py"))
    assert len(files) >= 5, f"found no sources under {ROOT / package}"
    return files


@pytest.mark.parametrize("package", ["plant", "controller"])
def test_sources_import_neither_time_nor_can(package):
    for path in _sources(package):
        bad = _offenders(_imported_names(path), ("time", "can", "cantools", "hil"))
        assert bad == [], f"{path.relative_to(ROOT)} imports {bad}"


def test_controller_sources_import_no_plant_simulation_module():
    for path in _sources("controller"):
        bad = _offenders(_imported_names(path), PLANT_SIMULATION)
        assert bad == [], f"{path.relative_to(ROOT)} imports {bad}"


def test_the_scan_finds_a_time_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import math\nfrom time import monotonic\nimport can.interfaces\n")
    assert _offenders(_imported_names(probe), ("time", "can")) == ["can.interfaces", "time", "time.monotonic"]
