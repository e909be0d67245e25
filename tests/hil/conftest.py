"""The rig tests' shared helpers (rig_testkit, synthetic_trace) live beside this file."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import contextlib
import subprocess
import uuid

import pytest


def _ip(*words: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *words], capture_output=True, text=True)


@contextlib.contextmanager
def _network_namespace():
    """A throw-away network namespace with only `lo` (up, with a route for 224.0.0.0/4), deleted after:
    udp_multicast across processes with frames that cannot leave the host. Skips where it cannot be made."""
    name = f"brakehil-{uuid.uuid4().hex[:8]}"
    try:
        created = _ip("netns", "add", name)
    except FileNotFoundError:
        pytest.skip("iproute2 'ip' is not installed")
    if created.returncode != 0:
        pytest.skip(f"cannot create a network namespace here ({created.stderr.strip() or 'not root?'})")
    try:
        for words in (("link", "set", "lo", "up"), ("route", "add", "224.0.0.0/4", "dev", "lo")):
            result = _ip("netns", "exec", name, "ip", *words)
            assert result.returncode == 0, result.stderr
        yield name
    finally:
        _ip("netns", "delete", name)
        assert name not in _ip("netns", "list").stdout


@pytest.fixture
def namespace():
    """A network namespace for one test (see :func:`_network_namespace`)."""
    with _network_namespace() as name:
        yield name


@pytest.fixture(scope="module")
def module_namespace():
    """One network namespace shared by a module's tests."""
    with _network_namespace() as name:
        yield name
