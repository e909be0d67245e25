"""The ECU's compiled control step (``--ecu-jit on``): the built-in laws through :mod:`controller.jit_step`.

:class:`CompiledLaw` is a :class:`controller.protocol.Controller` that computes
:func:`controller.brake_controller.step` (Eq. 13-15 reference, 16-22 sliding mode, 23-24 split) in
numba-compiled code: the same operands in the same order, the same libm, so its ControllerOutput
equals the scalar law's field for field, bit for bit (tests/hil/nodes/test_compiled_law.py holds
whole runs to it). It covers the built-in laws (proposed, traditional, ...) in paper mode: the ECU
told the speed and the road (``--estimation off``, so no rear-axle speed probe) and no lag fill;
a road of pieces is fine (one constant array per piece's parameters). Plug-in controllers,
``--estimation on`` and ``--lag-fill on`` keep the scalar step (asking for ``--ecu-jit on`` with
them is a one-line error, :meth:`hil.run.config.RunConfig.__post_init__`).

Why opt-in, not automatic: importing numba costs ~1-2 s on the host and its first compile ~10 s
(the QEMU guest's Python is ~100x slower: minutes), so the default ``off`` never imports it and no
existing path (the guest's realtime tests, CI, ``hil sim``) starts slower. With ``on`` the step is
compiled, or loaded from numba's cache, in :func:`compiled_law`, which the ECU core calls while it
is built: before the node announces itself or starts its loop, never inside a tick.

numba's cache lives where ``NUMBA_CACHE_DIR`` points; unset, it is set here (before numba loads) to
the user's cache folder, one subfolder per version of the compiled sources (:mod:`hil.jit_cache`, the
rule :mod:`hil.run.batch_jit` follows too): never beside the sources.
"""
from __future__ import annotations

import time
from operator import attrgetter

from controller.brake_controller import ControllerOutput, ControllerState, Mode
from controller.brake_controller import step as law_step
from controller.params import ControllerParams
from hil.errors import HilError
from hil.jit_cache import use_default_cache_dir

NEEDS_NUMBA = "--ecu-jit on needs numba (pip install 'brake-hil[fast]')"
# the Measurements fields controller.jit_step.ecu_step takes after the mode, in its argument order
_ARGUMENTS = attrgetter("wheel_speed_front_radps", "wheel_speed_rear_radps", "vehicle_speed_mps", "brake_pedal",
                        "accel_pedal", "motor_speed_front_radps", "motor_speed_rear_radps", "battery_voltage_v",
                        "charge_current_limit_a", "discharge_current_limit_a")
# controller.batch's float code of a mode -> (the Mode, the state after a tick in it: frozen, built once); keyed by
# float, not by Mode (an Enum member's hash is a Python-level call: the state's mode goes in as float(mode))
_RESULTS = {float(int(mode)): (mode, ControllerState(mode)) for mode in Mode}


class CompiledLaw:
    """A built-in law's step, compiled; takes the ECU's context (its parameters per road piece)."""

    takes_ecu_context = True

    def __init__(self, params: ControllerParams, jit_step):
        self.params = params
        self._jit = jit_step
        self._step = jit_step.ecu_step
        self._arrays: dict[int, tuple] = {}   # id(params) -> (params, constants): the ECU's few parameter objects
        self._last = (None, None)             # (params, constants) of the last tick (a road piece lasts many)
        self.compile_s = 0.0                  # the first call's time: compile, or load from numba's cache [s]

    def initial_state(self) -> ControllerState:
        return ControllerState()

    def _constants(self, params: ControllerParams):
        entry = self._arrays.get(id(params))
        if entry is None or entry[0] is not params:
            entry = self._arrays[id(params)] = (params, self._jit.constants_array(params))
        return entry[1]

    def step(self, meas, state: ControllerState, *, params: ControllerParams | None = None,
             release_rear: bool = False) -> tuple[ControllerOutput, ControllerState]:
        """As :meth:`controller.protocol.SlidingModeLaw.step`; ``release_rear`` (an estimating ECU's probe) has
        no compiled form and takes the scalar step."""
        params = self.params if params is None else params
        if release_rear:
            return law_step(meas, state, params, release_rear=True)
        last_params, constants = self._last
        if params is not last_params:
            constants = self._constants(params)
            self._last = (params, constants)
        out = self._step(constants, float(state.mode), *_ARGUMENTS(meas))
        mode, new_state = _RESULTS[out[0]]
        # ControllerOutput's fields in their order; the slip reference is both axles'
        return (ControllerOutput(mode, out[1], out[2], out[3], out[4], out[5], out[5], out[6], out[7], out[8], out[9],
                                 out[10], out[11], out[12], out[13], out[14], out[15]), new_state)


def compiled_law(controller, params: ControllerParams) -> CompiledLaw:
    """The compiled form of the ECU's built-in ``controller`` (a :class:`controller.protocol.SlidingModeLaw`),
    compiled or loaded from numba's cache now (its time in ``compile_s``); a one-line HilError if it has none."""
    from controller.protocol import SlidingModeLaw

    if type(controller) is not SlidingModeLaw:
        raise HilError(f"--ecu-jit on: the compiled step covers the built-in laws only, not the controller "
                       f"{params.controller_spec or type(controller).__name__}")
    if params.estimation or params.lag_fill:
        raise HilError("--ecu-jit on: the compiled step covers paper mode only (--estimation off, --lag-fill off)")
    use_default_cache_dir()   # hil.jit_cache: one folder per version of the compiled sources
    try:
        from controller import jit_step
    except ImportError:
        raise HilError(NEEDS_NUMBA) from None
    law = CompiledLaw(controller.params, jit_step)
    started = time.perf_counter()
    law.step(_probe(), law.initial_state())    # compile (or load) before the ECU's first tick
    law.compile_s = time.perf_counter() - started
    return law


def _probe():
    """A braking measurement (slip control) for the first call."""
    from controller.brake_controller import Measurements

    return Measurements(wheel_speed_front_radps=60.0, wheel_speed_rear_radps=60.0, vehicle_speed_mps=20.0,
                        vehicle_accel_mps2=-5.0, motor_speed_front_radps=600.0, motor_speed_rear_radps=600.0,
                        brake_pedal=0.5, accel_pedal=0.0, soc=0.5, battery_voltage_v=400.0, battery_current_a=0.0,
                        charge_current_limit_a=100.0, discharge_current_limit_a=100.0)
