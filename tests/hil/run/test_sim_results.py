"""The paper's Sec. 4 results, reproduced with `hil sim` (no bus): emergency stop, disturbance, locked start, US06.

All runs use the proposed law with the paper's 5 % slip-feedback noise unless stated. Runs are
cached per module; the slow ones (snow/ice stops, second seeds, US06) are marked ``slow``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from controller.brake_controller import Mode
from hil.run.config import RunConfig
from hil.run.sim import simulate
from plant.equations import axle_loads_n

SURFACES = ("dry", "wet", "snow", "ice")
SMC = float(int(Mode.SMC_BRAKING))
TRACTION = float(int(Mode.TRACTION))
slow = pytest.mark.slow


@lru_cache(maxsize=32)
def _run(scenario: str, surface: str = "dry", law: str = "proposed", seed: int = 1, disturbance_nm: float = 0.0,
         noise: bool = True):
    config = RunConfig(scenario, law=law, surface=surface, seed=seed, disturbance_nm=disturbance_nm, noise=noise)
    setup = config.load()
    return simulate(config, setup=setup), setup


def _param(surface, seed, *marks):
    fast = surface in ("dry", "wet") and seed == 1
    return pytest.param(surface, seed, id=f"{surface}-seed{seed}", marks=list(marks) + ([] if fast else [slow]))


EMERGENCY_CASES = [_param(s, seed) for seed in (1, 2) for s in SURFACES]


# --- 4.1 emergency stop -----------------------------------------------------------------------------


@pytest.mark.parametrize("surface,seed", EMERGENCY_CASES)
def test_emergency_stop_within_2_percent_of_ideal(surface, seed):
    summary = _run("emergency", surface, seed=seed)[0].summary
    assert summary["stopped"] is True
    assert summary["distance_ratio"] <= 1.02
    assert summary["distance_ratio"] >= 1.0   # no stop can beat both axles at the tyre peak the whole way


# With g_max = 0.5 (V_floor 8 m/s) ice seeds 2, 5, 8, 10, 11, 12, 14, 15 left the stable branch for
# 1-3 ticks (the slip noise passes to S with variance g/(2-g)); g_max = 0.35 gives 0 of 15 seeds on
# every surface (max |lambda_ref - lambda| on ice 0.0345 against a 0.039 margin to the peak).
STABILITY_CASES = [_param(s, seed) for seed in (1, 2) for s in SURFACES]


@pytest.mark.parametrize("surface,seed", STABILITY_CASES)
def test_emergency_stop_keeps_both_axles_stable(surface, seed):
    summary = _run("emergency", surface, seed=seed)[0].summary
    assert summary["time_unstable_s"] == 0.0


@pytest.mark.parametrize("surface", [pytest.param(s, marks=[] if s in ("dry", "wet") else [slow]) for s in SURFACES])
def test_rear_torque_request_follows_the_axle_loads(surface):
    """Equal slip on both axles: net torques in the ratio of the loads, i.e. far lower at the rear on dry."""
    result, setup = _run("emergency", surface)
    trace = result.trace
    speed = trace["speed_mps"]
    window = (trace["mode"] == SMC) & (speed > 5.0) & (trace["time_s"] > 0.2)
    torque_ratio = np.mean(trace["torque_net_rear_nm"][window]) / np.mean(trace["torque_net_front_nm"][window])
    accel = np.gradient(speed, trace["time_s"])
    loads = np.array([axle_loads_n(a, setup.vehicle.body) for a in accel[window]])
    load_ratio = np.mean(loads[:, 1]) / np.mean(loads[:, 0])
    assert torque_ratio == pytest.approx(load_ratio, rel=0.05)
    if surface in ("dry", "wet"):
        # the paper's Fig. 5 point; on snow/ice (mu <= 0.3) the weight transfer is too small for it (see report)
        assert torque_ratio < 0.7


@pytest.mark.parametrize("surface", [pytest.param(s, marks=[] if s == "dry" else [slow]) for s in SURFACES])
def test_traditional_law_on_the_nominal_plant_stops_as_short(surface):
    proposed = _run("emergency", surface)[0].summary["stopping_distance_m"]
    traditional = _run("emergency", surface, "traditional")[0].summary
    assert traditional["stopped"] is True
    assert traditional["stopping_distance_m"] == pytest.approx(proposed, rel=0.01)


# --- disturbance -300 N*m on each axle ----------------------------------------------------------------

DISTURBANCE_NM = -300.0
DISTURBANCE_SEEDS = [pytest.param(1, id="seed1"), pytest.param(2, id="seed2", marks=slow)]


def _mean_abs_surface(result, speed_mps):
    trace = result.trace
    window = (trace["mode"] == SMC) & (np.abs(trace["speed_mps"] - speed_mps) < 0.5)
    assert window.sum() > 10
    return float(np.mean(np.abs(np.concatenate([trace["sliding_front"][window], trace["sliding_rear"][window]]))))


@pytest.mark.parametrize("seed", DISTURBANCE_SEEDS)
def test_disturbance_traditional_error_much_larger(seed):
    proposed = _run("emergency", seed=seed, disturbance_nm=DISTURBANCE_NM)[0].summary
    traditional = _run("emergency", law="traditional", seed=seed, disturbance_nm=DISTURBANCE_NM)[0].summary
    assert traditional["max_abs_slip_error"] > 3.0 * proposed["max_abs_slip_error"]
    assert traditional["time_unstable_s"] > proposed["time_unstable_s"]


@pytest.mark.parametrize("seed", DISTURBANCE_SEEDS)
def test_disturbance_traditional_error_grows_as_the_car_slows(seed):
    result = _run("emergency", law="traditional", seed=seed, disturbance_nm=DISTURBANCE_NM)[0]
    # boundary-layer equilibrium |S| = phi*r_w*|d|/(J_w*V*eta_trad): 4x from 20 to 5 m/s (noise adds a floor)
    assert _mean_abs_surface(result, 5.0) > 2.5 * _mean_abs_surface(result, 20.0)


@pytest.mark.parametrize("seed", DISTURBANCE_SEEDS)
def test_disturbance_proposed_error_within_the_discrete_time_bound(seed):
    result, setup = _run("emergency", seed=seed, disturbance_nm=DISTURBANCE_NM)
    vehicle, params = setup.vehicle, setup.controller
    r_w, j_w = vehicle.front_wheel.loaded_radius_m, vehicle.axle_inertia_kgm2("front")
    g_max, period = params.smc.max_gain_per_tick, params.control_period_s
    handover = params.low_speed.handover_speed_mps
    # below V_floor, S_eq = phi*r_w*|d|/(J_w*V*eta/V_floor) = r_w*|d|*T/(J_w*g_max*V); worst at the hand-over speed
    bound = r_w * abs(DISTURBANCE_NM) * period / (j_w * g_max * handover)
    # noise: S_{k+1} = (1-g) S_k - g n_k passes the slip noise with std sqrt(g/(2-g)); 4 sigma at the slip there
    slip_there = abs(result.trace["slip_ref_front"][0]) + bound
    noise_margin = 4.0 * np.sqrt(g_max / (2.0 - g_max)) * setup.settings.noise.relative_sigma * slip_there
    assert bound == pytest.approx(0.1017, abs=5e-4)   # 0.37*300*0.002/(6.235*0.35*1.0)
    assert result.summary["max_abs_slip_error"] <= bound + noise_margin


# --- 4.3 locked start -----------------------------------------------------------------------------------


def _first_stable_time_s(trace, axle, slip_opt):
    inside = np.nonzero(np.abs(trace[f"slip_{axle}"]) <= abs(slip_opt))[0]
    assert inside.size
    return float(trace["time_s"][inside[0]])


@pytest.mark.parametrize("seed", DISTURBANCE_SEEDS)
def test_locked_wheels_recover_within_0_2_s_together(seed):
    result, setup = _run("locked", seed=seed)
    summary, trace = result.summary, result.trace
    assert summary["recovery_time_s"] < 0.2
    assert summary["time_unstable_s"] == 0.0
    front = _first_stable_time_s(trace, "front", summary["slip_opt"])
    rear = _first_stable_time_s(trace, "rear", summary["slip_opt"])
    assert front < 0.2 and rear < 0.2
    # Same S(0) and the same commanded S' on both axles: they recover together. (The paper's "front slower"
    # is not reproduced; measured |front - rear| = 1 tick for seeds 1 and 2.)
    assert abs(front - rear) <= 2 * setup.settings.control_period_s + 1e-9


# --- 4.2 US06 --------------------------------------------------------------------------------------------


@slow
@pytest.mark.parametrize("seed", [1, 2])
def test_us06_regen_only_equal_in_traction_load_proportional_in_braking(seed):
    result, setup = _run("us06", seed=seed)
    trace = result.trace
    assert result.summary["friction_used"] is False
    traction = trace["mode"] == TRACTION
    assert traction.sum() > 1000
    np.testing.assert_array_equal(trace["torque_motor_front_nm"][traction], trace["torque_motor_rear_nm"][traction])
    braking = (trace["mode"] == SMC) & (trace["torque_motor_front_nm"] < -100.0) & (trace["torque_motor_rear_nm"] < -100.0)
    assert braking.sum() > 200
    accel = np.gradient(trace["speed_mps"], trace["time_s"])
    loads = np.array([axle_loads_n(a, setup.vehicle.body) for a in accel[braking]])
    load_ratio = np.mean(loads[:, 0]) / np.mean(loads[:, 1])
    torque_ratio = np.mean(trace["torque_motor_front_nm"][braking]) / np.mean(trace["torque_motor_rear_nm"][braking])
    assert load_ratio > 1.12   # so an equal split (ratio 1) would fail the next line
    assert torque_ratio == pytest.approx(load_ratio, rel=0.10)
