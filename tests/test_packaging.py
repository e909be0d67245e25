"""Packaging: the wheel carries every data file inside its packages, and runs from any directory.

The last two tests (about 15 s together, not marked slow) build the wheel from a copy of this
checkout (nothing is written into the checkout), install it with ``--no-deps`` into a fresh venv
and run ``hil sim`` and ``hil run`` with a temporary directory as the working directory.

The venv sees this interpreter's dependencies through a ``.pth`` file listing its site-packages
directories, not through ``--system-site-packages``: that would also execute the ``.pth`` hook of
an editable install of brake-hil in the outer site, whose finder serves any module the wheel
lacks straight out of the checkout and so hides exactly the bug this test is for.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
CODE_PACKAGES = ("controller", "hil", "plant")
SHIPPED_DATA = ("controller/brake_ecu.toml", "plant/vehicles/lyriq_awd.toml", "plant/data/us06.csv",
                "plant/data/ecm_100Ah_cell_25C.csv", "plant/data/README.md")
LATER_DBC = "zz_added_later.dbc"  # dropped into dbc/ of the build copy only: must ship with no pyproject edit
NOT_SOURCE = {".git", ".vm", "runs", "build", "dist", ".benchmarks", ".hypothesis", ".pytest_cache", "__pycache__"}
RUN_TIMEOUT_S = 180

# Run by the venv's interpreter: where every module of the three packages comes from, and the defaults.
PROBE = r"""
import importlib, json, pkgutil, sys
found = {}
for top in ("controller", "hil", "plant"):
    package = importlib.import_module(top)
    found[top] = package.__file__
    for info in pkgutil.walk_packages(package.__path__, top + "."):
        if not info.name.endswith(".__main__"):
            found[info.name] = getattr(importlib.import_module(info.name), "__file__", None)
from controller.params import DEFAULT_CONTROLLER_FILE
from hil.wire.dbc import default_dbc_path
from plant.params import DEFAULT_VEHICLE_FILE
from plant.scenarios import US06_CSV
print(json.dumps({
    "modules": found,
    "defaults": [str(p) for p in (DEFAULT_CONTROLLER_FILE, default_dbc_path(), DEFAULT_VEHICLE_FILE, US06_CSV)],
    "dbc_package": [str(p) for p in importlib.import_module("hil.dbc").__path__],
    "meta_path": [repr(finder) for finder in sys.meta_path],
}))
"""


# --- the configuration (fast) -------------------------------------------------------------------


def test_every_package_directory_is_listed_in_pyproject():
    """packages is a list (hil.dbc needs package-dir): a new sub-package must be added to it."""
    on_disk = {".".join(init.parent.relative_to(REPO).parts)
               for top in CODE_PACKAGES for init in (REPO / top).rglob("__init__.py")}
    assert set(SETUPTOOLS["packages"]) == on_disk | {"hil.dbc"}


def test_dbc_folder_is_the_hil_dbc_package_with_every_dbc():
    assert SETUPTOOLS["package-dir"] == {"hil.dbc": "dbc"}
    data = SETUPTOOLS["package-data"]
    assert data["hil.dbc"] == ["*.dbc"] and "*.toml" in data["controller"]
    assert {"vehicles/*.toml", "data/*.csv", "data/*.md"} <= set(data["plant"])
    assert not any(".." in pattern for patterns in data.values() for pattern in patterns)
    assert sorted(REPO.joinpath("dbc").glob("*.dbc")), "the repository keeps its DBC in dbc/"


# --- build, install, run -------------------------------------------------------------------------


def _clean_env(tmp: Path) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items()
           if key not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "PYTHONSAFEPATH", "VIRTUAL_ENV")}
    env.update(PYTHONNOUSERSITE="1", MPLCONFIGDIR=str(tmp / "mplconfig"), MPLBACKEND="Agg")
    return env


def _run(command: list[str], *, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    completed = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert completed.returncode == 0, (f"{' '.join(command)} exited {completed.returncode}\n"
                                       f"--- stdout\n{completed.stdout[-3000:]}\n--- stderr\n{completed.stderr[-3000:]}")
    return completed


def _version(distribution: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in metadata.version(distribution).split(".")[:2] if part.isdigit())
    except metadata.PackageNotFoundError:
        return ()


def _build_isolation_needed() -> bool:
    """Build offline with this interpreter's setuptools when it can make wheels (>= 70.1, or >= 64 + wheel)."""
    setuptools = _version("setuptools")
    return not (setuptools >= (70, 1) or (setuptools >= (64,) and _version("wheel")))


def _site_dirs() -> list[str]:
    return [entry for entry in sys.path
            if Path(entry).name in ("site-packages", "dist-packages") and Path(entry).is_dir()]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv python, venv site-packages, wheel path) with the wheel built from a copy of the checkout."""
    tmp = tmp_path_factory.mktemp("packaging")
    env = _clean_env(tmp)
    source = tmp / "source"
    shutil.copytree(REPO, source, ignore=lambda _dir, names: [
        name for name in names if name in NOT_SOURCE or name.endswith(".egg-info")])
    shutil.copy(REPO / "dbc" / "brake_hil.dbc", source / "dbc" / LATER_DBC)

    dist = tmp / "dist"
    build = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--disable-pip-version-check",
             "--wheel-dir", str(dist), str(source)]
    if not _build_isolation_needed():
        build.insert(4, "--no-build-isolation")
    _run(build, cwd=tmp, env=env)
    (wheel,) = dist.glob("brake_hil-*.whl")

    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp, env=env)
    python = venv / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp, env=env).stdout.strip())
    (site / "_outer_site_dependencies.pth").write_text("".join(f"{entry}\n" for entry in _site_dirs()))
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
          "--ignore-installed", "--quiet", "--disable-pip-version-check", str(wheel)], cwd=tmp, env=env)
    return python, site, wheel


def test_wheel_holds_every_data_file_inside_its_package(installed):
    _python, _site, wheel = installed
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        top_level = archive.read(next(n for n in names if n.endswith(".dist-info/top_level.txt"))).decode().split()
    for name in SHIPPED_DATA:
        assert name in names, name
    for dbc in [*REPO.joinpath("dbc").glob("*.dbc"), Path(LATER_DBC)]:
        assert f"hil/dbc/{dbc.name}" in names, dbc.name
    assert sorted(top_level) == list(CODE_PACKAGES)
    assert not [name for name in names if name.split("/")[0] not in CODE_PACKAGES and ".dist-info/" not in name]


def test_installed_wheel_runs_sim_and_run_from_outside_the_checkout(installed, tmp_path):
    python, site, _wheel = installed
    env = _clean_env(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()

    # the venv's own copy: every module and every default data file, no editable finder, no top-level dbc/
    probe = json.loads(_run([str(python), "-c", PROBE], cwd=elsewhere, env=env).stdout)
    outside = {name: file for name, file in probe["modules"].items()
               if file is None or not Path(file).is_relative_to(site)}
    assert not outside, f"imported from outside the venv: {outside}"
    assert {"hil.wire.codec", "hil.commands.sim", "plant.params", "controller.params"} <= set(probe["modules"])
    assert not [finder for finder in probe["meta_path"] if "editable" in finder.lower()]
    for default in probe["defaults"]:
        assert Path(default).is_relative_to(site) and Path(default).is_file(), default
    assert probe["dbc_package"] == [str(site / "hil" / "dbc")]
    assert (site / "hil" / "dbc" / "brake_hil.dbc").is_file() and (site / "hil" / "dbc" / LATER_DBC).is_file()
    assert not (site / "dbc").exists(), "a top-level dbc/ was installed into site-packages"

    hil = str(python.parent / "hil")
    for command in ("sim", "run"):
        out = tmp_path / f"out-{command}"
        _run([hil, command, "emergency", "--out", str(out)], cwd=elsewhere, env=env)
        summary = json.loads((out / "summary.json").read_text())
        distance = summary["stopping_distance_m"]
        assert isinstance(distance, (int, float)) and not isinstance(distance, bool) and math.isfinite(distance)
        assert (out / "report.md").is_file()

    # a directory where a parameter file belongs: one line, no traceback
    for option in ("--vehicle", "--controller-config"):
        completed = subprocess.run([hil, "sim", "emergency", option, str(elsewhere), "--out", str(tmp_path / "x")],
                                   cwd=elsewhere, env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
        message = completed.stderr.strip()
        assert completed.returncode == 2 and "\n" not in message, completed.stderr
        assert message.endswith(f"{elsewhere}: is a directory (expected a TOML file)"), message


def test_installed_wheel_gives_pytest_the_hil_rig_fixture(installed, tmp_path):
    """A user with only the wheel: a ten-line test file in an empty folder, `pytest`, passes (entry point pytest11)."""
    python, site, _wheel = installed
    env = _clean_env(tmp_path)
    suite = tmp_path / "my-suite"
    suite.mkdir()
    (suite / "test_mine.py").write_text(
        "from controller.protocol import SlidingModeLaw\n"
        "from hil.testing import assert_stable, assert_stops_within\n\n"
        "def make(params):\n"
        "    return SlidingModeLaw(params.with_law('traditional'))\n\n"
        "def test_mine(hil_rig):\n"
        "    result = hil_rig.run('emergency', controller=make)\n"
        "    assert_stops_within(result, 1.02)\n"
        "    assert_stable(result)\n")
    completed = _run([str(python), "-m", "pytest", "-p", "no:cacheprovider", "-q", "-rN"], cwd=suite, env=env)
    assert "1 passed" in completed.stdout, completed.stdout
    plugin = _run([str(python), "-c", "import hil.testing.plugin as p; print(p.__file__)"], cwd=suite, env=env)
    assert Path(plugin.stdout.strip()).is_relative_to(site)
