"""The rig behind the ``hil_rig`` fixture: one closed-loop run per call, into a run folder of its own."""
from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

from hil.errors import HilError

_ALIASES = {"controller_config": "controller_file", "vehicle": "vehicle_file", "dbc": "dbc_file",
            "disturbance": "disturbance_nm", "startup_timeout": "startup_timeout_s"}


class HilRig:
    """Runs scenarios on the rig for one test; each run gets a folder under ``root``.

    ``bus``: the default bus spec (``--hil-bus``; "virtual": the single-thread lockstep); ``report``:
    build figures and report.md of every run (``--hil-keep-runs``).
    """

    def __init__(self, root: Path, *, bus: str = "virtual", report: bool = False):
        self.root = Path(root)
        self.bus = bus
        self.report = report
        self.results: list = []
        self._names: list[str] = []
        self._count = itertools.count(1)

    def run(self, scenario: str = "emergency", controller=None, **options):
        """Run ``scenario`` with ``controller`` (a spec string, a factory, or None for the default law); the
        :class:`hil.run.result.RunResult`, its run folder written. ``options``: RunConfig fields (``surface``,
        ``seed``, ``disturbance_nm``, ``noise``, ``bus``, ``clock``, ``time_scale``, ``controller_file``, ...);
        ``bus=None`` runs `hil sim` (no bus, full precision)."""
        from hil.run.config import RunConfig

        fields = {field.name for field in dataclasses.fields(RunConfig)} - {"scenario", "law"}
        values = {}
        for key, value in options.items():
            key = _ALIASES.get(key, key)
            if key not in fields:
                raise TypeError(f"hil_rig.run: unknown option {key!r} (options: {', '.join(sorted(fields))})")
            values[key] = str(value) if key.endswith("_file") and value is not None else value
        values.setdefault("bus", self.bus)
        spec = self._spec(controller)
        config = RunConfig(scenario, law=spec, **values)
        index = next(self._count)
        out = self.root / f"{index:02d}-{scenario}-{_slug(spec or 'default')}-{config.surface}"
        result = _run(config, out)
        if self.report:
            result.report()
        self.results.append(result)
        return result

    def _spec(self, controller):
        if controller is None or isinstance(controller, str):
            return controller
        if not callable(controller):
            raise TypeError(f"hil_rig.run: controller must be a spec string or a factory, got {controller!r}")
        from hil.nodes.controllers import register_controller

        name = f"{getattr(controller, '__module__', 'user')}.{getattr(controller, '__qualname__', 'factory')}"
        name = name.replace(":", ".") + f"#{len(self._names) + 1}"
        self._names.append(register_controller(name, controller))
        return name

    def close(self) -> None:
        from hil.nodes.controllers import unregister_controller

        for name in self._names:
            unregister_controller(name)
        self._names.clear()


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text)[:60]


def _run(config, out: Path):
    """`hil sim` for ``bus=None``, else `hil run` on the bus (lockstep on virtual unless ``clock`` says)."""
    from hil.nodes.controllers import is_process_local
    from hil.run.busrun import run_on_bus
    from hil.run.sim import simulate
    from hil.wire.bus import check_available, resolve_bus

    setup = config.load()
    if config.bus is None:
        result = simulate(config, setup=setup)
        result.write(out)
        return result
    spec = resolve_bus(config.bus)
    check_available(spec)
    if spec.crosses_processes and is_process_local(config.law):
        raise HilError(f"controller {config.law}: a factory object runs only in this process; on {config.bus} the ECU "
                       "is a process of its own, so give the controller as package.module:factory")
    clock = config.clock or ("lockstep" if spec.interface == "virtual" else "realtime")
    setup = dataclasses.replace(setup, config=config.replace(clock=clock))
    result = run_on_bus(setup, spec, clock, out)
    result.write(out)
    return result
