"""The Python interpreter a node runs on, recorded with its figures: an interpreter's build moves the tick.

The ECU's tick is interpreted Python around a few compiled calls, so the build of CPython matters as much as
the code. Measured here (README, *The interpreter's build*): on pyenv's default build of CPython 3.11.7, which
links the interpreter against ``libpython3.11.so`` (``--enable-shared``) without profile-guided or link-time
optimisation, the FD tick took 12 % more instructions and its median realtime compute p99 was 1.35-1.6x that on
Debian's ``/usr/bin/python3.11``, a statically linked interpreter built with PGO and LTO (Debian's packaging).

:func:`describe` reads what can be read at run time: the implementation, the version, the executable, and
whether ``libpython`` is a shared library mapped into the process (``/proc/self/maps``; the configure flags
cannot tell, Debian's static binary is built from a ``--enable-shared`` tree). Whether it was built with PGO
is not visible at run time: the figures say it. ``scripts/node-venv`` makes a virtual environment of the
rig on another interpreter.
"""
from __future__ import annotations

import platform
import sys
import sysconfig
from pathlib import Path

MAPS = Path("/proc/self/maps")


def libpython_linkage(maps_text: str | None = None) -> str:
    """``"shared"`` when a ``libpython*.so`` is mapped into the process (``maps_text``: ``/proc/self/maps``,
    read when not given), else ``"static"``; without ``/proc``, the build's ``Py_ENABLE_SHARED``."""
    if maps_text is None:
        try:
            maps_text = MAPS.read_text()
        except OSError:
            return "shared" if sysconfig.get_config_var("Py_ENABLE_SHARED") else "static"
    for line in maps_text.splitlines():
        name = line.rsplit(None, 1)[-1] if line.strip() else ""
        if Path(name).name.startswith("libpython") and ".so" in Path(name).name:
            return "shared"
    return "static"


def describe() -> dict[str, str]:
    """This process's interpreter: implementation, version, executable and libpython linkage."""
    return {"implementation": platform.python_implementation(), "version": platform.python_version(),
            "executable": sys.executable, "libpython": libpython_linkage()}
