"""The rig's DBC at another control period: the wire contract with its cycle times re-scheduled.

The ECU's control period is the command frames' GenMsgCycleTime (the DBC is the wire contract), so
a sweep over the control period T is a sweep over DBCs. :func:`retimed_dbc_text` derives one from
the rig's DBC for a whole number of milliseconds T:

- every frame that runs with the control loop (the cycle time of the command frames: the commands,
  and the sensor frames sent every period) gets cycle T;
- every slower periodic frame keeps its cycle where T divides it, else takes the next multiple of T
  (a frame is due on whole ticks); the ECU's status frames, sent in rotation one per tick, at least
  as many ticks as there are of them;
- nothing else changes (layouts, scaling, ranges, E2E).

`hil sim --dbc FILE` then runs exactly what the sweep's batch kernel runs at that period (the sweep
writes the files it used into its folder, ``dbc/``).
"""
from __future__ import annotations

import math
import re
import tempfile
from pathlib import Path

from hil.errors import HilError

_CYCLE = re.compile(r'^(BA_\s+"GenMsgCycleTime"\s+BO_\s+)(\d+)(\s+)(\d+)(\s*;)', re.MULTILINE)


def period_ms(control_period_s: float) -> int:
    """T as whole milliseconds, 1..100; HilError otherwise."""
    ms = round(control_period_s * 1000.0)
    if not 1 <= ms <= 100 or not math.isclose(ms / 1000.0, control_period_s, rel_tol=1e-9):
        raise HilError(f"control_period_s {control_period_s!r}: must be a whole number of milliseconds in "
                       "[0.001, 0.1] s (the DBC's GenMsgCycleTime is in ms)")
    return ms


def retimed_dbc_text(text: str, db, control_period_s: float) -> str:
    """``text`` (the DBC ``db`` was loaded from) with its cycle times for control period ``control_period_s``."""
    from hil.wire.dbc import get_message
    from hil.wire.signals import control_period_from_dbc, rig_messages

    new_ms = period_ms(control_period_s)
    base_ms = round(control_period_from_dbc(db) * 1000.0)
    rig = rig_messages(db)
    status_ids = {get_message(db, name).frame_id for name in rig.status}

    def cycle(match: re.Match) -> str:
        frame_id, ms = int(match.group(2)), int(match.group(4))
        if ms == 0:
            return match.group(0)
        ticks = 1 if ms == base_ms else math.ceil(ms / new_ms)
        if frame_id in status_ids:
            ticks = max(ticks, len(status_ids))
        return f"{match.group(1)}{match.group(2)}{match.group(3)}{ticks * new_ms}{match.group(5)}"

    return _CYCLE.sub(cycle, text)


_FILES: dict = {}


def retimed_dbc_file(control_period_s: float, dbc_file: str | None = None, folder: Path | None = None) -> Path:
    """The rig's DBC (``dbc_file``, default the packaged one) retimed, written once per process into
    ``folder`` (default: a temporary folder of this process); its path."""
    from hil.wire.dbc import default_dbc_path, load_dbc

    source = Path(dbc_file) if dbc_file else default_dbc_path()
    key = (str(source), period_ms(control_period_s), str(folder))
    if key not in _FILES:
        if folder is None:
            folder = Path(_process_folder())
        folder.mkdir(parents=True, exist_ok=True)
        text = retimed_dbc_text(source.read_text(), load_dbc(source), control_period_s)
        target = folder / f"{source.stem}-{key[1]}ms.dbc"
        target.write_text(text)
        load_dbc(target)      # the derived contract loads strictly
        _FILES[key] = target
    return _FILES[key]


_PROCESS_FOLDER: list = []


def _process_folder() -> str:
    if not _PROCESS_FOLDER:
        import atexit
        import shutil

        folder = tempfile.mkdtemp(prefix="brake-hil-dbc-")
        atexit.register(shutil.rmtree, folder, True)
        _PROCESS_FOLDER.append(folder)
    return _PROCESS_FOLDER[0]
