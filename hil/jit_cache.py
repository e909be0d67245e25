"""Where numba's on-disk cache of the rig's compiled code lives (hil.run.batch_jit, hil.nodes.compiled_law and
compiled_plausibility): one module below both, so the nodes need not import the run layer.

Never beside the sources: ``$NUMBA_CACHE_DIR`` if set, else the user's cache folder,
``$XDG_CACHE_HOME/brake-hil/numba/<sources>`` or ``~/.cache/brake-hil/numba/<sources>``. ``<sources>`` is a
digest of every module that holds compiled functions. numba checks a cached function against its own
file only, so a kernel whose callee in another module changed (``plant/jit_equations.py`` under
``controller/jit_step.py``) would load stale machine code from a shared folder; one folder per version
of the sources cannot. Set before numba is imported.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

# every module with numba-compiled functions, relative to the folder holding the packages
COMPILED_SOURCES = ("plant/jit_equations.py", "plant/jit_vehicle.py", "controller/jit_step.py",
                    "hil/run/batch_jit.py", "hil/nodes/compiled_law.py",
                    "hil/nodes/plausibility_jit.py")


def sources_digest() -> str:
    """The first 16 hex digits of SHA-256 over :data:`COMPILED_SOURCES`' bytes, in that order."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for relative in COMPILED_SOURCES:
        digest.update((root / relative).read_bytes())
    return digest.hexdigest()[:16]


def default_cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "brake-hil" / "numba" / sources_digest())


def use_default_cache_dir() -> None:
    """``NUMBA_CACHE_DIR`` to :func:`default_cache_dir` unless the user set it (call before importing numba)."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        os.environ["NUMBA_CACHE_DIR"] = default_cache_dir()
