"""The ECU's compiled control step (``--ecu-jit on``) equals the scalar built-in law, bit for bit.

Two cross-checks, as tests/hil/run/test_batch.py holds the batch kernels to the scalar run:

- *shadow*: along a whole scalar run, every tick the compiled step is given the same measurements,
  state and parameters (the road piece's) as the scalar law, and its ControllerOutput must equal the
  scalar one field for field (==, and the same sign of zero) and its next state too; every surface,
  both laws, a disturbance, --quantize on and off, both profiles, a road of pieces, the US06 leg
  (traction, coasting, the low-speed hold and standstill);
- *whole run*: `hil sim --ecu-jit on` gives the same trace bytes and the same summary as the scalar ECU.

numba is optional: without it the default path runs and `--ecu-jit on` is a one-line error; the default
never imports numba (the QEMU guest's realtime start-up must not pay for it). numba's cache is the test
session's temporary folder (tests/conftest.py).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

import controller
from controller.brake_controller import Mode
from hil.errors import HilError
from hil.nodes.tick import run_ticks
from hil.nodes.trace import TRACE_COLUMNS
from hil.run.batch import Overrides, case_setup
from hil.run.config import RunConfig
from hil.run.sim import build_cores, simulate
from hil.wire.dbc import resolve_dbc

FD = str(resolve_dbc("fd"))
SPEED_BY_SURFACE_MPS = {"dry": 12.0, "wet": 12.0, "snow": 8.0, "ice": 5.0}   # every stop ~1-4 s
OUTPUT_FIELDS = ("mode", "motor_torque_front_nm", "motor_torque_rear_nm", "friction_torque_front_nm",
                 "friction_torque_rear_nm", "slip_ref_front", "slip_ref_rear", "slip_front", "slip_rear",
                 "sliding_front", "sliding_rear", "u_state_front_nm", "u_state_rear_nm", "u_sliding_front_nm",
                 "u_sliding_rear_nm", "net_torque_front_nm", "net_torque_rear_nm")


@pytest.fixture(scope="module")
def numba_ready():
    pytest.importorskip("numba")


def _same(a: float, b: float) -> bool:
    """Equal to the bit: == and the same sign (a zero's too); NaN never appears in a command."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


class Shadow:
    """The ECU's controller: the scalar law, each call checked against the compiled law on the same inputs."""

    takes_ecu_context = True

    def __init__(self, scalar, compiled):
        self.scalar, self.compiled = scalar, compiled
        self.modes: dict[Mode, int] = {}
        self.calls = 0

    def initial_state(self):
        return self.scalar.initial_state()

    def step(self, meas, state, *, params=None, release_rear=False):
        expected, expected_state = self.scalar.step(meas, state, params=params, release_rear=release_rear)
        got, got_state = self.compiled.step(meas, state, params=params, release_rear=release_rear)
        assert type(got.mode) is Mode and got_state == expected_state
        for field in OUTPUT_FIELDS:
            assert _same(getattr(got, field), getattr(expected, field)), (self.calls, field, expected, got)
        self.modes[expected.mode] = self.modes.get(expected.mode, 0) + 1
        self.calls += 1
        return expected, expected_state


def _shadowed_run(config: RunConfig, overrides: Overrides | None = None) -> Shadow:
    from hil.nodes.compiled_law import compiled_law

    setup = config.load()
    if overrides is not None:
        setup = case_setup(setup, overrides)
    plant, ecu = build_cores(setup, exact=not config.quantize)
    shadow = ecu.controller = Shadow(ecu.controller, compiled_law(ecu.controller, setup.controller))
    run_ticks(plant, ecu)
    assert shadow.calls > 100
    return shadow


SHADOW_CASES = [
    pytest.param(RunConfig("emergency", law=law, surface=surface, seed=3 + k, quantize=quantize,
                           disturbance_nm=-300.0 if law == "proposed" else -150.0),
                 Overrides(initial_speed_mps=SPEED_BY_SURFACE_MPS[surface]),
                 id=f"{surface}-{law}-{'quantize' if quantize else 'exact'}")
    for k, surface in enumerate(("dry", "wet", "snow", "ice")) for j, law in enumerate(("proposed", "traditional"))
    for quantize in ((k + j) % 2 == 0,)   # each surface and each law once exact, once quantized
] + [
    pytest.param(RunConfig("emergency", dbc_file=FD, quantize=True, disturbance_nm=-300.0), None, id="fd-emergency"),
    pytest.param(RunConfig("emergency", law="traditional", dbc_file=FD, quantize=True, surface="dry:ice@8"),
                 Overrides(initial_speed_mps=14.0), id="fd-road-of-pieces-traditional"),
]


@pytest.mark.parametrize("config, overrides", SHADOW_CASES)
def test_compiled_step_equals_the_scalar_law_every_tick(numba_ready, config, overrides):
    shadow = _shadowed_run(config, overrides)
    assert shadow.modes.get(Mode.SMC_BRAKING, 0) > 50 and shadow.modes.get(Mode.LOW_SPEED_HOLD, 0) > 0
    if ":" in config.surface:   # a road of pieces: the compiled step ran on each piece's constants
        assert len({params.surface for params, _ in shadow.compiled._arrays.values()}) == 2


def test_compiled_step_equals_the_scalar_law_in_traction_and_coasting(numba_ready):
    """The US06 leg: traction, coasting (standby) and braking, with the BMS limits moving."""
    shadow = _shadowed_run(RunConfig("us06", quantize=True))
    assert all(shadow.modes.get(mode, 0) > 20 for mode in (Mode.TRACTION, Mode.STANDBY, Mode.SMC_BRAKING))


@pytest.mark.parametrize("config, overrides", [
    pytest.param(RunConfig("emergency", quantize=True, disturbance_nm=-300.0), None, id="classical-quantize"),
    pytest.param(RunConfig("emergency", law="traditional", surface="wet"), None, id="exact-traditional"),
    pytest.param(RunConfig("emergency", dbc_file=FD, quantize=True, surface="dry:ice@8"),
                 Overrides(initial_speed_mps=14.0), id="fd-road-of-pieces"),
])
def test_sim_with_the_compiled_step_gives_the_same_results_bit_for_bit(numba_ready, config, overrides):
    compiled_config = config.replace(ecu_jit=True)
    setups = [case_setup(c.load(), overrides) if overrides else None for c in (config, compiled_config)]
    scalar, compiled = simulate(config, setup=setups[0]), simulate(compiled_config, setup=setups[1])
    for name in TRACE_COLUMNS:
        assert scalar.trace[name].tobytes() == compiled.trace[name].tobytes(), name
    for summary in (scalar.summary, compiled.summary):
        summary.pop("loop_wall_s")
    assert json.dumps(scalar.summary, sort_keys=True, default=str) == \
        json.dumps(compiled.summary, sort_keys=True, default=str)


def test_the_ecu_core_compiles_before_its_first_tick(numba_ready):
    _, ecu = build_cores(RunConfig("emergency", ecu_jit=True).load(), exact=False)
    assert type(ecu.controller).__name__ == "CompiledLaw" and ecu.compile_s > 0.0
    _, scalar = build_cores(RunConfig("emergency").load(), exact=False)
    assert type(scalar.controller).__name__ == "SlidingModeLaw" and scalar.compile_s is None


@pytest.mark.parametrize("options, needle", [
    ({"estimation": True}, "--estimation on"),
    ({"lag_fill": True, "actuators": "lagged"}, "--lag-fill on"),
    ({"law": "abs"}, "--controller abs"),
])
def test_ecu_jit_covers_the_built_in_laws_in_paper_mode_only(options, needle):
    with pytest.raises(HilError, match="--ecu-jit on") as raised:
        RunConfig("emergency", ecu_jit=True, **options)
    assert needle in str(raised.value)


def test_ecu_jit_on_without_numba_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)               # import numba now raises ImportError
    monkeypatch.setitem(sys.modules, "controller.jit_step", None)
    monkeypatch.delattr(controller, "jit_step", raising=False)   # `from controller import jit_step` imports anew
    with pytest.raises(HilError, match=r"--ecu-jit on needs numba \(pip install 'brake-hil\[fast\]'\)"):
        build_cores(RunConfig("emergency", ecu_jit=True).load(), exact=False)
    simulate(RunConfig("emergency", surface="ice"))                # the default path runs without numba


def test_the_default_ecu_never_imports_numba():
    """The scalar path (the default, the QEMU guest's) loads neither numba nor the compiled step."""
    code = ("import sys\nfrom hil.run.config import RunConfig\nfrom hil.run.sim import simulate\n"
            "simulate(RunConfig('emergency', quantize=True, surface='ice'))\n"
            "print(sorted(name for name in sys.modules if name.startswith('numba') or 'jit' in name))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert result.stdout.strip() == "[]"


def test_under_frame_faults_the_compiled_step_gives_the_same_run(numba_ready):
    """Dropped frames (the safe state in and out, hil.run.faultrun) and an ECU restart: the same trace bit for bit."""
    from hil.run.faultrun import FaultPlan, build_faulty_cores
    from hil.wire.faultspec import parse_fault

    faults = (parse_fault("drop:*:0.1"), parse_fault("node:ecu:restart@1.0"))
    traces = []
    for ecu_jit in (False, True):
        setup = RunConfig("emergency", quantize=True, faults=faults, ecu_jit=ecu_jit).load()
        plant, ecu, link = build_faulty_cores(setup, FaultPlan.of(faults, 1))
        traces.append(run_ticks(plant, ecu, link=link))
    assert traces[1]["mode"].tolist().count(5.0) > 0      # SAFE_STATE ticks between the compiled steps
    for name in TRACE_COLUMNS:
        assert traces[0][name].tobytes() == traces[1][name].tobytes(), name


def test_hil_run_passes_ecu_jit_to_the_ecu_process_only():
    import argparse

    config = RunConfig("emergency", ecu_jit=True)
    assert "--ecu-jit=on" in config.to_argv("ecu") and "--ecu-jit=on" not in config.to_argv("plant")
    assert "--ecu-jit=on" not in RunConfig("emergency").to_argv("ecu")
    assert RunConfig.from_args(argparse.Namespace(scenario="emergency", ecu_jit="on")).ecu_jit is True
    assert RunConfig.from_args(argparse.Namespace(scenario="emergency", ecu_jit="off")).ecu_jit is False
