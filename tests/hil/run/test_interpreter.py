"""hil.run.interpreter: which libpython a process maps, and what a process records of its interpreter."""
from __future__ import annotations

import subprocess
import sys

from hil.run.interpreter import describe, libpython_linkage

SHARED_MAPS = """\
55d0c8a00000-55d0c8a01000 r--p 00000000 fd:01 1234    /root/.pyenv/versions/3.11.7/bin/python3.11
7f21a4000000-7f21a4100000 r--p 00000000 fd:01 5678    /root/.pyenv/versions/3.11.7/lib/libpython3.11.so.1.0
7f21a4400000-7f21a4500000 r-xp 00000000 fd:01 9012    /usr/lib/x86_64-linux-gnu/libc.so.6
7ffd1e000000-7ffd1e021000 rw-p 00000000 00:00 0       [stack]
"""
STATIC_MAPS = """\
5581f6a00000-5581f6b00000 r-xp 00000000 fd:01 1234    /usr/bin/python3.11
7f21a4400000-7f21a4500000 r-xp 00000000 fd:01 9012    /usr/lib/x86_64-linux-gnu/libc.so.6
7f21a4600000-7f21a4601000 rw-p 00000000 00:00 0
7f21a4700000-7f21a4800000 r-xp 00000000 fd:01 3456    /tmp/venv/lib/python3.11/site-packages/libpythonic_tool.txt
"""


def test_a_mapped_libpython_shared_object_is_a_shared_build_and_none_is_static():
    assert libpython_linkage(SHARED_MAPS) == "shared"
    assert libpython_linkage(STATIC_MAPS) == "static"     # a file named libpython… that is no .so does not count
    assert libpython_linkage("") == "static"


def test_describe_reads_this_process_and_agrees_with_its_own_maps():
    described = describe()
    assert described["executable"] == sys.executable
    assert described["version"] == ".".join(map(str, sys.version_info[:3]))
    with open("/proc/self/maps") as maps:
        assert described["libpython"] == libpython_linkage(maps.read())
    # another process of the same interpreter maps the same libpython
    other = subprocess.run([sys.executable, "-c", "from hil.run.interpreter import describe; "
                            "print(describe()['libpython'])"], capture_output=True, text=True, check=True)
    assert other.stdout.strip() == described["libpython"]
