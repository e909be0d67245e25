"""scripts/node-venv: a venv of the rig on another interpreter, made from a copy of the checkout (nothing is written
into the checkout), and its refusals: one line, exit 2, nothing left behind."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.run.interpreter import libpython_linkage

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "node-venv"
NOT_SOURCE = {".git", ".vm", "build", "runs", "__pycache__", ".pytest_cache", ".hypothesis"}


def _script(*args, script=SCRIPT):
    return subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True,
                          timeout=900)


def _copy_checkout(source: Path) -> Path:
    """A copy of the checkout's source at ``source``: pip builds in the tree it installs from."""
    shutil.copytree(REPO, source, ignore=lambda _dir, names: [
        name for name in names if name in NOT_SOURCE or name.endswith(".egg-info")])
    return source


def test_a_folder_that_exists_is_refused_and_kept(tmp_path):
    folder = tmp_path / "venv"
    folder.mkdir()
    (folder / "keep").write_text("mine")
    result = _script(folder, "--python", sys.executable)
    assert result.returncode == 2
    assert result.stderr.strip() == f"node-venv: {folder} exists: give a new folder"
    assert (folder / "keep").read_text() == "mine"


def test_a_missing_or_old_interpreter_is_refused_in_one_line_and_makes_nothing(tmp_path):
    result = _script(tmp_path / "venv", "--python", tmp_path / "no-python")
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "no Python interpreter at" in result.stderr and not (tmp_path / "venv").exists()
    old = tmp_path / "python3.9"
    old.write_text("#!/bin/sh\necho '[3, 9, 18]'\n")
    old.chmod(0o755)
    result = _script(tmp_path / "venv", "--python", old)
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "is Python 3.9.18; the rig needs 3.11 or newer" in result.stderr and not (tmp_path / "venv").exists()


def test_a_failed_install_removes_the_half_made_folder(tmp_path):
    source = _copy_checkout(tmp_path / "source")
    (source / "pyproject.toml").write_text("[project\n")   # not TOML: pip cannot build it
    result = _script(tmp_path / "venv", "--python", sys.executable, script=source / "scripts" / "node-venv")
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert result.stderr.startswith("node-venv: installing brake-hil[fast] failed: ")
    assert not (tmp_path / "venv").exists()


def test_the_venv_runs_the_rig_on_its_interpreter(tmp_path):
    source = _copy_checkout(tmp_path / "source")
    venv = tmp_path / "venv"
    result = _script(venv, "--python", sys.executable, script=source / "scripts" / "node-venv")
    assert result.returncode == 0, result.stderr
    with open("/proc/self/maps") as maps:
        linkage = libpython_linkage(maps.read())   # the venv's python is this interpreter
    version = ".".join(map(str, sys.version_info[:3]))
    assert result.stdout.splitlines()[0] == f"{venv}: CPython {version}, libpython {linkage} ({venv / 'bin' / 'python'})"
    # its hil is the copy's code, and a run names the interpreter in its summary
    out = tmp_path / "run"
    run = subprocess.run([str(venv / "bin" / "hil"), "sim", "emergency", "--out", str(out), "--quiet", "--no-report"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stderr
    assert json.loads((out / "summary.json").read_text())["distance_ratio"] == pytest.approx(1.005, abs=0.002)
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import hil; print(hil.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path, check=True)
    assert Path(where.stdout.strip()).is_relative_to(source)
