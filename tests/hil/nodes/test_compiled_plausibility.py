"""The fast frame's compiled plausibility (``--ecu-jit on``) equals the scalar check, verdict and state, frame by frame.

*Shadow*: along whole FD runs (``hil sim --quantize --dbc fd``), every received frame goes to the scalar
:class:`InputPlausibility` of the ECU and to a second, identical one behind :class:`CompiledPlausibility`; both
must give the same verdict, and after every frame both checks' whole state (every attribute, the stuck checks',
the counters) must be equal to the bit. The runs carry sensor faults that make the compiled path fall back (a
stuck wheel that is substituted, an offset that requalifies, a dropout, a noise burst on a wheel and on the speed,
a drift the slip check catches, forged and random frames), the ice stop (the clamp and the slip table's ends),
the US06 leg (traction: the *driving* class) and a run without noise (no stuck checks). Each run must also have
taken the compiled path for most frames and fallen back for some, or it proves nothing.

*Whole run*: the ECU with ``--ecu-jit on`` gives the same trace bytes and summary as the scalar ECU.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from hil.nodes.compiled_plausibility import CompiledPlausibility, compiled_plausibility, fast_frame_name
from hil.nodes.plausibility import InputPlausibility
from hil.nodes.tick import run_ticks
from hil.nodes.trace import TRACE_COLUMNS
from hil.run.config import RunConfig
from hil.run.faultrun import FaultPlan, build_faulty_cores
from hil.run.sim import build_cores
from hil.wire.dbc import resolve_dbc
from hil.wire.faultspec import parse_fault

FD = str(resolve_dbc("fd"))
# a stuck check's tables, fixed when it is built (controller.stuck_signal): not compared per frame
CONSTRUCTION_CONSTANTS = frozenset(("_sigma_for", "_rising"))
CLASSICAL = str(resolve_dbc("classical"))


@pytest.fixture(scope="module")
def numba_ready():
    pytest.importorskip("numba")


def _same(a, b, path="") -> None:
    """``a`` equals ``b`` to the bit, recursively (floats: == or both NaN, and the same sign of zero)."""
    if isinstance(a, float) and isinstance(b, float):
        assert (a == b and math.copysign(1.0, a) == math.copysign(1.0, b)) or (a != a and b != b), (path, a, b)
        return
    assert type(a) is type(b), (path, type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b), (path, list(a), list(b))
        for key in a:
            _same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), (path, a, b)
        for index, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{index}]")
    elif hasattr(a, "__dict__") or hasattr(a, "__slots__"):
        if a is b:
            return
        names = list(vars(a)) if hasattr(a, "__dict__") else list(a.__slots__)
        for name in names:
            if name not in CONSTRUCTION_CONSTANTS:
                _same(getattr(a, name), getattr(b, name), f"{path}.{name}")
    else:
        assert a == b, (path, a, b)


def _state(check: InputPlausibility) -> dict:
    """What a frame can change of a check: everything but its construction-time constants (the bounds, the DBC's
    plans, shared by value), with the stuck checks' state."""
    state = {name: value for name, value in vars(check).items() if name not in ("bounds", "pack", "_plans")}
    state["_plans"] = {name: tuple(entry[2] for entry in plan.stuck_checks) for name, plan in check._plans.items()}
    return state


class Shadow:
    """The ECU's plausibility: the scalar check decides; each frame also goes to a compiled twin, checked against it."""

    def __init__(self, scalar: InputPlausibility, twin: InputPlausibility):
        self.scalar, self.twin = scalar, twin
        self.compiled = compiled_plausibility(twin)
        assert isinstance(self.compiled, CompiledPlausibility)
        self.frames = 0
        self.refused = 0
        self.fast = 0     # frames of the kernel's message (the compiled path or, for the others, the fallback)

    def __call__(self, frame, previous, latest_frame) -> bool:
        expected = self.scalar(frame, previous, latest_frame)
        got = self.compiled(frame, previous, latest_frame)
        assert got is expected, (self.frames, frame.name, frame.time_s, expected, got)
        self.compiled.sync()     # the kernel's state into the twin's attributes (the scalar check's own step does it)
        _same(_state(self.scalar), _state(self.twin), f"frame {self.frames} {frame.name} t={frame.time_s}")
        self.frames += 1
        self.refused += not expected
        self.fast += frame.name == self.compiled.name
        return expected

    @property
    def fallbacks(self) -> int:
        """The kernel's frames the scalar check decided (the first, with no previous frame, among them)."""
        return self.fast - self.compiled.compiled_frames


def _shadowed(config: RunConfig) -> Shadow:
    """``config``'s lockstep run (its sensor faults at the plant, its frame faults on the link) with the shadow."""
    setup = config.load()
    plant, ecu, link = build_faulty_cores(setup, FaultPlan.of(config.faults, config.seed))
    twin = InputPlausibility.for_controller(ecu.params, setup.db, ecu.supervisor.timeout_cycles)
    shadow = ecu.supervisor.plausible = Shadow(ecu.plausibility, twin)
    run_ticks(plant, ecu, link=link)
    return shadow


FAULTED = {
    "wheel-stuck": ("sensor:wheel_speed_front:stuck@0.5-1.0",),
    "speed-offset-requalifies": ("sensor:vehicle_speed:offset=3@1.0-1.5",),
    "wheel-dropout-and-noise": ("sensor:wheel_speed_rear:dropout@0.4-0.6", "sensor:wheel_speed_front:noise=20@0.8-1.0"),
    "speed-noise-and-drift": ("sensor:vehicle_speed:noise=0.3@0.2-0.5", "sensor:vehicle_speed:drift=12@1.0-1.5"),
    "forged-and-random": ("forge:SNS_ChassisFast:0.05,WheelSpeedFront=30", "babble:SNS_ChassisFast:300/s",
                          "drop:SNS_ChassisFast:0.05"),
}


@pytest.mark.parametrize("name", sorted(FAULTED))
def test_shadow_faulted_stops_equal_the_scalar_check(numba_ready, name):
    faults = tuple(parse_fault(spec) for spec in FAULTED[name])
    shadow = _shadowed(RunConfig("emergency", dbc_file=FD, quantize=True, faults=faults))
    assert shadow.compiled.compiled_frames > 0.5 * shadow.frames, (shadow.compiled.compiled_frames, shadow.frames)
    assert shadow.fallbacks > 10      # the faults reached the checks: the scalar check decided those frames
    assert shadow.refused > 0 or sum(shadow.scalar.substitutions.values()) > 0


@pytest.mark.parametrize("surface, noise, scenario", [("dry", True, "emergency"), ("ice", True, "emergency"),
                                                     ("wet", False, "emergency"), ("dry", True, "us06")])
def test_shadow_genuine_runs_take_the_compiled_path(numba_ready, surface, noise, scenario):
    shadow = _shadowed(RunConfig(scenario, surface=surface, noise=noise, dbc_file=FD, quantize=True))
    assert shadow.refused == 0
    checked = shadow.scalar.checked
    # every fast frame but the first (no previous frame yet) takes the compiled path; the slower messages never do
    fast_frames = shadow.scalar.checked["braking"] + shadow.scalar.checked["driving"]
    assert shadow.compiled.compiled_frames >= fast_frames > 0
    assert shadow.compiled.compiled_frames > 0.8 * shadow.frames
    if scenario == "us06":
        assert checked["driving"] > 0 and checked["braking"] > 0   # both classes of the speed-vs-wheels check ran
    elif surface in ("dry", "ice"):
        assert checked["slip"] > 0        # the slip table's check ran (on wet the slips stay below its 0.06 floor)
    assert shadow.compiled._samples_stuck is noise     # --no-noise: no stuck checks, the kernel's other path


@pytest.mark.parametrize("name", sorted(FAULTED))
def test_whole_faulted_fd_run_with_ecu_jit_equals_the_scalar_ecu(numba_ready, name):
    """The ECU built with ``--ecu-jit on`` (the compiled law and plausibility, nobody syncing the kernel's state but
    the wrapper itself): the same trace bit for bit and the same stats (refusals, substitutions, requalifications)."""
    faults = tuple(parse_fault(spec) for spec in FAULTED[name])
    traces, stats = [], []
    for ecu_jit in (False, True):
        setup = RunConfig("emergency", dbc_file=FD, quantize=True, faults=faults, ecu_jit=ecu_jit).load()
        plant, ecu, link = build_faulty_cores(setup, FaultPlan.of(faults, 1))
        assert isinstance(ecu.supervisor.plausible, CompiledPlausibility) is ecu_jit
        traces.append(run_ticks(plant, ecu, link=link))
        stats.append(ecu.stats())
    for name in TRACE_COLUMNS:
        assert traces[0][name].tobytes() == traces[1][name].tobytes(), name
    assert json.dumps(stats[0], sort_keys=True, default=str) == json.dumps(stats[1], sort_keys=True, default=str)
    assert stats[0]["implausible"] or stats[0]["substituted"]    # the faults took the scalar paths


@pytest.mark.parametrize("faults", [(), ("sensor:vehicle_speed:stuck@1.0-1.3",)])
def test_shadow_with_the_speed_stuck_check_on(numba_ready, tmp_path, faults):
    """A controller file that gives the reference speed a noise (the packaged one says 0: its stuck check off): the
    kernel samples the speed's stuck check on every fast frame, and a stuck speed is found by the scalar check."""
    import controller

    packaged = (Path(controller.__file__).parent / "brake_ecu.toml").read_text()
    assert "vehicle_speed_noise_mps = 0.0" in packaged
    config_file = tmp_path / "speed_noise.toml"
    config_file.write_text(packaged.replace("vehicle_speed_noise_mps = 0.0", "vehicle_speed_noise_mps = 0.02"))
    shadow = _shadowed(RunConfig("emergency", dbc_file=FD, quantize=True, controller_file=str(config_file),
                                 faults=tuple(parse_fault(spec) for spec in faults)))
    assert shadow.compiled._speed_stuck and shadow.compiled.compiled_frames > 0.5 * shadow.frames
    assert shadow.scalar.stuck["vehicle_speed_mps"]._value is not None     # the speed's check sampled
    if faults:
        assert shadow.scalar.rejected.get("vehicle_speed_stuck", 0) > 0 and shadow.fallbacks > 10


def test_the_classical_profile_keeps_the_scalar_check(numba_ready):
    """No classical message carries the speed, the wheels and the motors together: nothing to compile."""
    setup = RunConfig("emergency", dbc_file=CLASSICAL, quantize=True).load()
    _, ecu = build_cores(setup, exact=False)
    assert fast_frame_name(ecu.plausibility) is None
    assert compiled_plausibility(ecu.plausibility) is ecu.plausibility
    setup = RunConfig("emergency", dbc_file=FD, quantize=True).load()
    _, ecu = build_cores(setup, exact=False)
    assert fast_frame_name(ecu.plausibility) == "SNS_ChassisFast"
