"""Controller parameters: typed, frozen, loaded from TOML (``controller/brake_ecu.toml``).

The controller holds its *own* copy of the vehicle model parameters (its ``model``), loaded from
its own file, so a plant/controller model mismatch can be studied by pointing it elsewhere.
The control period is not a controller tunable: the rig takes it from the DBC's cycle time of
the command frames and passes it in.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from controller.estimation import EstimatorParams
from controller.friction_estimation import FrictionEstimatorParams
from plant.mismatch import Mismatch, apply_mismatch
from plant.road import parse_road
from plant.params import (ParameterError, SurfaceParams, VehicleParams, build_section, load_vehicle, read_toml,
                          shipped_file, vehicle_file)

DEFAULT_CONTROLLER_FILE = shipped_file(__package__, "brake_ecu.toml")  # inside the package (importlib.resources)
LAWS = ("proposed", "traditional")


@dataclass(frozen=True)
class SmcParams:
    """Sliding-mode tuning (Eq. 17, 18, 22)."""

    eta_mps2: float                          # eta of the proposed law, S' = -(eta/V) sat(S/phi)  [m/s^2]
    boundary_layer: float                    # phi_S [-]
    traditional_gain_match_speed_mps: float  # V_0: the traditional law uses eta/V_0 [1/s] (same gain at V_0)
    max_gain_per_tick: float                 # g_max: cap on T*eta/(V*phi), sets the speed floor (0 < g_max <= 1)


@dataclass(frozen=True)
class LowSpeedParams:
    """Hand-over to friction-only braking near standstill, with hysteresis."""

    handover_speed_mps: float   # below this the ECU brakes with the pedal-only friction torque
    release_speed_mps: float    # above this it returns to sliding-mode control
    standstill_speed_mps: float # at or below this the friction brakes alone hold the car


@dataclass(frozen=True)
class AbsParams:
    """The rule-based ABS of ``--controller abs`` (controller/abs.py): thresholds and gradients."""

    decel_threshold_mps2: float       # -a: wheel peripheral deceleration that stops the build [m/s^2] (> 0)
    accel_threshold_mps2: float       # +a: the wheel has re-accelerated [m/s^2]
    high_accel_threshold_mps2: float  # +A (> +a): build again at once [m/s^2]
    slip_threshold: float             # lambda_1: the slip switching threshold (magnitude) [-]
    build_rate_nm_per_s: float        # fast build gradient (phases 1, 5) [N*m/s]
    slow_build_rate_per_s: float      # stepped build, mean gradient (phase 7) [1/s of the last lock torque]
    slow_build_doubling_s: float      # the stepped build's gradient doubles every this long without a lock [s]
    release_rate_per_s: float         # release gradient (phase 3) [1/s of the last lock torque]
    hold_time_s: float                # phase 4: wait this long for +a before reducing further (low mu) [s]
    accel_filter_time_s: float        # time constant of the wheel-acceleration low-pass [s]


@dataclass(frozen=True)
class SensorNoiseParams:
    """What the ECU knows of its sensors' white noise (1 sigma), for the stuck-signal checks
    (controller.stuck_signal); 0: the sensor is taken as noise-free and its stuck check is off."""

    wheel_slip_noise_relative: float = 0.0   # the WSS's error relative to the slip: lambda (1 + s n) [-]
    vehicle_speed_noise_mps: float = 0.0     # the reference speed sensor's noise [m/s]
    wheel_radius_tolerance: float = 0.0      # the rolling radius's relative uncertainty (wear, pressure) [-]


@dataclass(frozen=True)
class ModelParams:
    vehicle_file: str               # relative to plant/vehicles/, or absolute
    slip_speed_floor_mps: float     # floor in the Eq. 7 denominator


@dataclass(frozen=True)
class ControllerParams:
    law: str
    smc: SmcParams
    low_speed: LowSpeedParams
    model_settings: ModelParams
    model: VehicleParams        # the controller's own copy of the vehicle parameters
    surface: SurfaceParams      # the road the controller assumes (the paper assumes mu is known)
    surface_name: str           # --surface: a surface, or a road of pieces (plant.road: A:B@X, A:B@X/L)
    control_period_s: float     # from the DBC (GenMsgCycleTime of the command frames)
    estimator: EstimatorParams | None = None   # [estimation] of the file (None: the file has none)
    estimation: bool = False    # estimate V from wheel, motor and accelerometer signals (no reference speed)
    controller_spec: str = ""   # the controller the ECU runs (hil.nodes.controllers); "": the built-in `law`
    friction_estimator: FrictionEstimatorParams | None = None   # [friction_estimation] (None: the file has none)
    abs_cycle: AbsParams | None = None   # [abs] of the file: the rule-based ABS (--controller abs)
    lag_fill: bool = False      # the motors fill the friction brake's lag (controller.brake_controller, model.actuators)
    mismatch: Mismatch = Mismatch()   # applied to `model` (plant.mismatch); none: the plant's own model
    sensor_noise: SensorNoiseParams = SensorNoiseParams()   # [sensor_noise] of the file (none: every stuck check off)

    @property
    def controller_name(self) -> str:
        """The controller's name in reports: its spec, or the built-in law."""
        return self.controller_spec or self.law

    @cached_property
    def eta_traditional_per_s(self) -> float:
        """eta of the traditional law (Eq. 18) = eta / V_0 [1/s] (computed once: the control step reads it)."""
        return self.smc.eta_mps2 / self.smc.traditional_gain_match_speed_mps

    @cached_property
    def gain_speed_floor_mps(self) -> float:
        """Speed floor inside eta/V (proposed law): V_floor = eta*T/(g_max*phi) (computed once, read every tick).

        In the boundary layer the proposed law asks S' = -(eta/(V*phi)) S; sampled every T this is
        S_{k+1} = (1 - g) S_k - g*n_k with the per-tick gain g = T*eta/(V*phi) and n the slip
        noise. It oscillates for g > 1 and diverges for g > 2 (below V = eta*T/(2*phi)); and the
        slip noise reaches S with variance g/(2-g) * var(n), i.e. 1x the sensor noise at g = 1.
        Flooring V so that g <= g_max (0.35: S sees 0.46x the noise) keeps the law from chattering
        and from turning the 5 % slip noise into excursions past the tyre peak.
        """
        return self.smc.eta_mps2 * self.control_period_s / (self.smc.max_gain_per_tick * self.smc.boundary_layer)

    @cached_property
    def axle_inertias_kgm2(self) -> tuple[float, float]:
        """(front, rear) J_w of the controller's model (Eq. 2), computed once: the control step reads them."""
        return self.model.axle_inertia_kgm2("front"), self.model.axle_inertia_kgm2("rear")

    def with_estimation(self, estimation: bool) -> "ControllerParams":
        """The same controller, estimating the vehicle speed (True) or told it (False, the paper)."""
        if estimation and self.estimator is None:
            raise ParameterError("--estimation on: the controller file has no [estimation] section")
        if estimation and self.friction_estimator is None:
            raise ParameterError("--estimation on: the controller file has no [friction_estimation] section")
        return dataclasses.replace(self, estimation=bool(estimation))

    def with_sensor_noise(self, noise: bool) -> "ControllerParams":
        """The same controller; ``noise`` False: the rig's sensors are noise-free (``--no-noise``), so the ECU's
        stuck-signal checks, which need the noise, are off."""
        return self if noise else dataclasses.replace(self, sensor_noise=SensorNoiseParams())

    def with_actuation(self, lag_fill: bool, mismatch: Mismatch) -> "ControllerParams":
        """The same controller with the lag fill on or off and its model copy changed by ``mismatch``."""
        model = apply_mismatch(self.model, mismatch)
        if lag_fill and model.actuators is None:
            raise ParameterError(f"--lag-fill on: the controller's vehicle file {self.model_settings.vehicle_file} "
                                 "has no [actuators] section (the friction brake's lag it predicts)")
        surface = model.surface(parse_road(self.surface_name, tuple(model.surfaces)).first)
        return dataclasses.replace(self, model=model, surface=surface, lag_fill=bool(lag_fill), mismatch=mismatch)

    def with_law(self, law: str) -> "ControllerParams":
        if law not in LAWS:
            raise ParameterError(f"unknown controller {law!r} (known: {', '.join(LAWS)})")
        return dataclasses.replace(self, law=law)


def load_controller(control_period_s: float, surface_name: str, path: Path | str = DEFAULT_CONTROLLER_FILE,
                    law: str | None = None) -> ControllerParams:
    """Load the controller TOML and its model file; errors name the file and the key."""
    path = Path(path)
    data = read_toml(path)
    try:
        allowed = ("law", "smc", "low_speed", "model")
        for key in data:
            if key not in allowed and key not in ("estimation", "friction_estimation", "abs",
                                                                 "sensor_noise"):
                raise ParameterError(f"{key}: unknown key")
        for key in allowed:
            if key not in data:
                raise ParameterError(f"{key}: missing key")
        chosen = data["law"] if law is None else law
        if chosen not in LAWS:
            raise ParameterError(f"law: unknown controller {chosen!r} (known: {', '.join(LAWS)})")
        smc = build_section(SmcParams, data["smc"], "smc")
        for name in ("eta_mps2", "boundary_layer", "traditional_gain_match_speed_mps"):
            if not getattr(smc, name) > 0:
                raise ParameterError(f"smc.{name}: must be positive")
        if not 0 < smc.max_gain_per_tick <= 1:
            raise ParameterError("smc.max_gain_per_tick: must be in (0, 1]")
        low = build_section(LowSpeedParams, data["low_speed"], "low_speed")
        if not 0 < low.handover_speed_mps < low.release_speed_mps:
            raise ParameterError("low_speed.release_speed_mps: must exceed handover_speed_mps > 0")
        if not 0 < low.standstill_speed_mps < low.handover_speed_mps:
            raise ParameterError("low_speed.standstill_speed_mps: must be in (0, handover_speed_mps)")
        estimator = _estimator_params(data["estimation"]) if "estimation" in data else None
        abs_cycle = _abs_params(data["abs"]) if "abs" in data else None
        sensor_noise = build_section(SensorNoiseParams, data["sensor_noise"], "sensor_noise") \
            if "sensor_noise" in data else SensorNoiseParams()
        for field in dataclasses.fields(SensorNoiseParams):
            if not getattr(sensor_noise, field.name) >= 0:
                raise ParameterError(f"sensor_noise.{field.name}: must be non-negative")
        model_settings = build_section(ModelParams, data["model"], "model")
        if not model_settings.slip_speed_floor_mps > 0:
            raise ParameterError("model.slip_speed_floor_mps: must be positive")
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
    if not control_period_s > 0:
        raise ParameterError(f"control period must be positive, got {control_period_s!r}")
    model = load_vehicle(vehicle_file(model_settings.vehicle_file))  # relative: shipped in plant/vehicles/
    friction = (_friction_params(data["friction_estimation"], path, tuple(model.surfaces))
                if "friction_estimation" in data else None)
    road = parse_road(surface_name, tuple(model.surfaces))   # the first piece's surface; EcuCore follows the rest
    return ControllerParams(chosen, smc, low, model_settings, model, model.surface(road.first), surface_name,
                            control_period_s, estimator, friction_estimator=friction, abs_cycle=abs_cycle,
                            sensor_noise=sensor_noise)


def _estimator_params(table) -> EstimatorParams:
    """[estimation] (optional: the paper's controller is told V and needs none)."""
    params = build_section(EstimatorParams, table, "estimation")
    for name in ("accel_noise_mps2", "bias_prior_mps2", "wheel_speed_noise_mps", "initial_speed_sigma_mps",
                 "probe_rel_sigma", "probe_max_s", "probe_resync_accel_mps2", "probe_measure_ticks"):
        if not getattr(params, name) > 0:
            raise ParameterError(f"estimation.{name}: must be positive")
    for name in ("bias_walk_mps2_per_sqrt_s", "probe_min_speed_mps", "probe_min_interval_s", "wheel_requalify_s"):
        if not getattr(params, name) >= 0:
            raise ParameterError(f"estimation.{name}: must be non-negative")
    return params


def _friction_params(table, path: Path, surfaces: tuple[str, ...]) -> FrictionEstimatorParams:
    """[friction_estimation] (optional like [estimation]); the prior must be one of the model's surfaces."""
    try:
        params = build_section(FrictionEstimatorParams, table, "friction_estimation")
        if params.prior not in surfaces:
            raise ParameterError(f"friction_estimation.prior: unknown surface {params.prior!r} "
                                 f"(known: {', '.join(surfaces)})")
        for name in ("time_constant_s", "residual_floor_mps2"):
            if not getattr(params, name) > 0:
                raise ParameterError(f"friction_estimation.{name}: must be positive")
        if not 0 < params.switch_ratio < 1:
            raise ParameterError("friction_estimation.switch_ratio: must be in (0, 1)")
        if not 1 <= params.tie_ratio < 1 / params.switch_ratio:
            raise ParameterError("friction_estimation.tie_ratio: must be in [1, 1/switch_ratio)")
        if not params.min_speed_mps >= 0:
            raise ParameterError("friction_estimation.min_speed_mps: must be non-negative")
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
    return params


def _abs_params(table) -> AbsParams:
    """[abs] (optional: only --controller abs needs it)."""
    params = build_section(AbsParams, table, "abs")
    for field in dataclasses.fields(AbsParams):
        if not getattr(params, field.name) > 0:
            raise ParameterError(f"abs.{field.name}: must be positive")
    if not params.high_accel_threshold_mps2 > params.accel_threshold_mps2:
        raise ParameterError("abs.high_accel_threshold_mps2: +A must exceed +a (accel_threshold_mps2)")
    if not params.slip_threshold < 1:
        raise ParameterError("abs.slip_threshold: must be below 1")
    return params
