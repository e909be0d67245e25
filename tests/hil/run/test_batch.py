"""The batch kernels' contract: every vehicle of a batch equals its scalar `hil sim` run.

Both kernels are held to it: numpy (arrays of vehicles) and numba (a compiled loop per vehicle;
skipped where numba is not installed, warmed up once per session).

Over every surface, both laws, several seeds and disturbances, --quantize on and off, the locked
start and the per-case parameters a sweep varies, the stopping distance, the max slip error and
the time unstable (and every other summary metric) of each vehicle equal the scalar result within
1e-9 relative. The stops start at 4-10 m/s (the sweep's ``initial_speed_mps``) to keep the test short.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.run.batch import NOISE_BLOCK_TICKS, Overrides, case_setup, simulate_batch
from hil.run.config import RunConfig
from hil.run.sim import simulate

KERNELS = ("numpy", "numba")
SPEED_MPS = 8.0
SPEED_BY_SURFACE_MPS = {"dry": 10.0, "wet": 10.0, "snow": 6.0, "ice": 4.0}   # every stop ~1-4 s
CONTRACT = ("stopping_distance_m", "max_abs_slip_error", "time_unstable_s")


def _cases(quantize: bool) -> list[tuple[RunConfig, Overrides]]:
    cases = []
    for k, surface in enumerate(("dry", "wet", "snow", "ice")):
        for law in ("proposed", "traditional"):
            for seed, disturbance in (((1, 0.0), (5, -300.0)) if not quantize else ((3 + k, -150.0),)):
                cases.append((RunConfig("emergency", law=law, surface=surface, seed=seed, disturbance_nm=disturbance,
                                        quantize=quantize), Overrides(initial_speed_mps=SPEED_BY_SURFACE_MPS[surface])))
    # the parameters a sweep varies beyond RunConfig's, a noise-free case and the locked start
    cases += [
        (RunConfig("emergency", surface="wet", seed=11, quantize=quantize),
         Overrides(initial_speed_mps=SPEED_MPS, mu_scale=0.85, eta_mps2=4.0, boundary_layer=0.03)),
        (RunConfig("emergency", law="traditional", surface="dry", seed=12, quantize=quantize, disturbance_nm=300.0),
         Overrides(initial_speed_mps=SPEED_MPS, mass_kg=2400.0, wheel_inertia_kgm2=1.3, initial_soc=0.93,
                   max_gain_per_tick=0.6)),
        (RunConfig("emergency", surface="snow", noise=False, quantize=quantize), Overrides(initial_speed_mps=5.0)),
        (RunConfig("locked", surface="dry", seed=13, quantize=quantize), Overrides(initial_speed_mps=SPEED_MPS)),
    ]
    return cases


def _assert_equal(scalar: dict, batch: dict, label: str) -> None:
    for key, expected in scalar.items():
        got = batch[key]
        if isinstance(expected, float) and isinstance(got, float):
            assert math.isclose(got, expected, rel_tol=1e-9, abs_tol=1e-12), (label, key, expected, got)
        else:
            assert got == expected, (label, key, expected, got)


@pytest.fixture(scope="session")
def numba_kernel():
    """The compiled kernel, compiled (or loaded from the session's numba cache) once."""
    pytest.importorskip("numba")
    simulate_batch([case_setup(RunConfig("emergency", surface="dry").load(), Overrides(initial_speed_mps=1.0))],
                   quantize=True, kernel="numba")
    simulate_batch([case_setup(RunConfig("emergency", surface="dry").load(), Overrides(initial_speed_mps=1.0))],
                   quantize=False, kernel="numba")


_SCALAR: dict = {}


def _ready(request, kernel: str) -> str:
    if kernel == "numba":
        request.getfixturevalue("numba_kernel")
    return kernel


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("quantize", [False, True], ids=["exact", "quantize"])
def test_every_vehicle_equals_its_scalar_run(quantize, kernel, request):
    _ready(request, kernel)
    from hil.analysis.metrics import summarize
    from hil.run.batchsummary import metric_inputs

    cases = _cases(quantize)
    setups = [case_setup(config.load(), overrides) for config, overrides in cases]
    batch = simulate_batch(setups, quantize=quantize, kernel=kernel)
    assert len(batch) == len(cases)
    distances = set()
    for index, ((config, overrides), setup, result) in enumerate(zip(cases, setups, batch)):
        key = (quantize, index)
        if key not in _SCALAR:     # each scalar run once, for both kernels
            run = simulate(config, setup=setup)
            _SCALAR[key] = run, summarize(run.trace, **metric_inputs(setup))
        scalar, expected = _SCALAR[key]
        label = f"{config.surface}/{config.law}/seed {config.seed}/{config.disturbance_nm} N*m/{overrides}"
        for key in CONTRACT:
            assert expected[key] is not None, (label, key)
        _assert_equal(expected, result, label)
        # and the scalar run's own summary.json agrees on the contract metrics
        for key in CONTRACT:
            assert scalar.summary[key] == expected[key]
        assert result["simulated_s"] == pytest.approx(len(scalar.trace["time_s"]) * setup.settings.control_period_s)
        distances.add(round(result["stopping_distance_m"], 6))
    assert len(distances) == len(cases)   # the cases really differ (no vehicle copied another's result)


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_batch_result_does_not_depend_on_its_neighbours(kernel, request):
    """A vehicle alone and the same vehicle inside a bigger batch, in another position, give the same metrics."""
    _ready(request, kernel)
    cases = _cases(False)[:6]
    setups = [case_setup(config.load(), Overrides(initial_speed_mps=5.0)) for config, _ in cases]
    together = simulate_batch(setups, quantize=False, kernel=kernel)
    alone = simulate_batch([setups[4]], quantize=False, kernel=kernel)[0]
    reversed_order = simulate_batch(setups[::-1], quantize=False, kernel=kernel)
    assert alone == together[4] == reversed_order[1]


def test_block_draws_are_the_sequential_draws():
    """The batch draws each vehicle's slip noise in blocks; the scalar plant draws two per tick."""
    sequential = np.random.default_rng(42)
    block = np.random.default_rng(42)
    one_by_one = np.array([sequential.standard_normal(2) for _ in range(3 * NOISE_BLOCK_TICKS)])
    blocks = np.concatenate([block.standard_normal(2 * NOISE_BLOCK_TICKS).reshape(NOISE_BLOCK_TICKS, 2)
                             for _ in range(3)])
    assert np.array_equal(one_by_one, blocks)


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_drive_cycle_has_no_batch_form(kernel, request):
    from hil.errors import HilError

    _ready(request, kernel)
    with pytest.raises(HilError, match="us06.*no batch form"):
        simulate_batch([RunConfig("us06").load()], quantize=False, kernel=kernel)


def test_without_numba_the_numpy_kernel_is_chosen_and_says_so(monkeypatch):
    import sys

    from hil.errors import HilError
    from hil.run.batch import choose_kernel

    monkeypatch.setitem(sys.modules, "numba", None)      # import numba now raises ImportError
    kernel, why = choose_kernel("auto")
    assert kernel == "numpy"
    assert "numba is not installed" in why and "brake-hil[fast]" in why
    with pytest.raises(HilError, match="numba is not installed"):
        choose_kernel("numba")
    assert choose_kernel("numpy")[0] == "numpy"
    setup = case_setup(RunConfig("emergency", surface="dry", seed=3).load(), Overrides(initial_speed_mps=3.0))
    (result,) = simulate_batch([setup], quantize=False)     # auto: runs, on numpy
    assert result["stopped"] and result["stopping_distance_m"] > 0.0


def test_the_scalar_path_and_the_cli_never_import_numba():
    import subprocess
    import sys

    code = ("import sys, hil.cli, hil.run.sim, hil.run.batch, hil.run.sweep, hil.commands.sweep; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_the_two_kernels_agree_to_the_bit(request):
    """numpy and numba give the same metrics, compared with == (short stops, exact and quantized)."""
    _ready(request, "numba")
    for quantize in (False, True):
        setups = [case_setup(RunConfig("emergency", surface=surface, law=law, seed=seed, disturbance_nm=-150.0,
                                       quantize=quantize).load(), Overrides(initial_speed_mps=3.0))
                  for surface, law, seed in (("dry", "proposed", 1), ("ice", "traditional", 2), ("wet", "proposed", 3))]
        assert (simulate_batch(setups, quantize=quantize, kernel="numba")
                == simulate_batch(setups, quantize=quantize, kernel="numpy"))
