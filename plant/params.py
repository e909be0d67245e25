"""Typed, frozen plant parameters, loaded from TOML and validated once at load.

Every section of the vehicle file maps to one dataclass below. Loading rejects
unknown keys, missing keys and non-physical values with a one-line
:class:`ParameterError` naming the offending key (``vehicle.mass_kg``).

The shipped data files (``plant/vehicles/*.toml``, ``plant/data/*.csv``) live inside the
package and are located with :mod:`importlib.resources`, so the defaults work from any
working directory and from an installed wheel as well as from the checkout.
"""
from __future__ import annotations

import atexit
import csv
import math
import tomllib
from bisect import bisect_right
from contextlib import ExitStack
from dataclasses import dataclass, fields
from functools import cached_property
from importlib import resources
from pathlib import Path, PurePosixPath
from typing import Any, Mapping

from plant.tire import friction_coefficient, solve_optimal_slip

_EXTRACTED = ExitStack()  # temporary copies of resources from a zipped install, removed at exit
atexit.register(_EXTRACTED.close)


def shipped_file(package: str, name: str | Path = "") -> Path:
    """Real file-system path of ``name`` (``/``-separated, relative) shipped inside ``package``.

    Located with ``importlib.resources.files``; an unpacked install (wheel, editable, checkout)
    gives the file in place, a zipped one a temporary copy (``as_file``) kept until exit.
    """
    resource = resources.files(package)
    for part in PurePosixPath(name).parts:
        resource = resource / part
    if isinstance(resource, Path) or not resource.is_file():  # a missing file: the caller reports "not found"
        return Path(str(resource))
    return _EXTRACTED.enter_context(resources.as_file(resource))


def vehicle_file(name: str | Path) -> Path:
    """A vehicle TOML shipped in ``plant/vehicles/`` (an absolute ``name`` is returned as is)."""
    return Path(name) if Path(name).is_absolute() else shipped_file(__package__, PurePosixPath("vehicles", name))


def data_file(name: str | Path) -> Path:
    """A data file shipped in ``plant/data/`` (cell tables, drive cycles)."""
    return shipped_file(__package__, PurePosixPath("data", name))


PACKAGE_DIR = Path(__file__).resolve().parent  # the unpacked package; prefer vehicle_file()/data_file()
DEFAULT_VEHICLE_FILE = vehicle_file("lyriq_awd.toml")


class ParameterError(ValueError):
    """A parameter file is malformed, incomplete or non-physical (one line)."""


# --- sections -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class BodyParams:
    """Chassis and aerodynamics (Eq. 1, 3, 4, 12)."""

    mass_kg: float                 # M_v
    wheelbase_m: float             # l_0 = l_f + l_r
    cg_to_front_axle_m: float      # l_f
    cg_height_m: float             # h_c
    frontal_area_m2: float         # A
    drag_coefficient: float        # C_d
    air_density_kgpm3: float       # rho
    gravity_mps2: float            # g

    # Derived constants (cached_property: computed once per instance, on first use, and kept in its __dict__; the
    # model's algebra reads them every control tick. dataclasses.replace builds a new instance, with its own.)

    @cached_property
    def cg_to_rear_axle_m(self) -> float:
        """l_r = l_0 - l_f [m]."""
        return self.wheelbase_m - self.cg_to_front_axle_m

    @cached_property
    def drag_factor_kgpm(self) -> float:
        """0.5*rho*C_d*A [kg/m]: drag force = factor * V|V| (Eq. 1)."""
        return 0.5 * self.air_density_kgpm3 * self.drag_coefficient * self.frontal_area_m2

    @cached_property
    def load_scale_kgpm(self) -> float:
        """M / l_0 [kg/m], the factor of both axle loads (Eq. 3-4)."""
        return self.mass_kg / self.wheelbase_m

    def drag_force_n(self, speed_mps: float) -> float:
        """Aerodynamic drag 0.5*rho*C_d*A*V*|V| [N] (Eq. 1), opposing the motion."""
        return self.drag_factor_kgpm * speed_mps * abs(speed_mps)   # the same products, left to right


@dataclass(frozen=True)
class WheelParams:
    """One axle: two wheels, half-shafts and the reflected motor rotor (Eq. 2)."""

    loaded_radius_m: float         # r_w
    wheel_inertia_kgm2: float      # one wheel+tyre about its spin axis
    damping_nmspr: float           # b_w [N*m*s/rad]
    tire_pressure_pa: float        # P_tire (Eq. 8)


@dataclass(frozen=True)
class RollingResistanceParams:
    """SAE J2452-style rolling resistance, Eq. 8, in SI (F_z in N, P in Pa, V in m/s)."""

    load_exponent: float           # alpha
    pressure_exponent: float       # beta
    coefficient_a: float           # a
    coefficient_b_spm: float       # b [s/m]
    coefficient_c_s2pm2: float     # c [s^2/m^2]


@dataclass(frozen=True)
class MotorParams:
    """One traction motor and its single-speed reduction (the paper takes front = rear)."""

    peak_torque_nm: float          # shaft torque limit, motoring and generating
    peak_power_w: float            # shaft power limit above base speed
    gear_ratio: float              # g_i, motor speed / axle speed
    efficiency: float              # eta_m, constant (Eq. 9)
    rotor_inertia_kgm2: float      # reflected to the axle as J_rotor * g^2
    regen_fade_speed_radps: float  # regen torque fades linearly to zero below this motor speed

    @property
    def base_speed_radps(self) -> float:
        """Motor speed where peak torque meets peak power [rad/s]."""
        return self.peak_power_w / self.peak_torque_nm


@dataclass(frozen=True)
class BatteryParams:
    """High-voltage pack, Eq. 9-11, with OCV(SOC) and R_int(SOC) from a cell table."""

    cells_series: int              # n_s
    cells_parallel: int            # n_p
    cell_capacity_ah: float        # Q_n
    cell_table: str                # CSV with soc, ocv_V, Rint_dc_ohm (relative to plant/data/)
    max_charge_current_a: float    # pack charge-current limit below the taper [A]
    max_discharge_current_a: float # pack discharge-current limit [A]
    charge_taper_start_soc: float  # charge limit tapers linearly to zero from here to SOC = 1

    @cached_property
    def cell_capacity_c(self) -> float:
        """Q_n in coulombs (computed once per instance: the plant's SOC derivative reads it every step)."""
        return self.cell_capacity_ah * 3600.0


@dataclass(frozen=True)
class FrictionBrakeParams:
    """Friction brake capacity per axle and the pedal-only (fallback) torque."""

    max_torque_front_nm: float
    max_torque_rear_nm: float
    pedal_torque_front_nm: float   # axle torque at full pedal in the pedal-only modes
    pedal_torque_rear_nm: float


@dataclass(frozen=True)
class SurfaceParams:
    """Magic-formula coefficients of one road surface (Eq. 6)."""

    stiffness_b: float
    shape_c: float
    peak_d: float
    curvature_e: float
    mu_scale: float

    def __hash__(self) -> int:
        """The dataclass hash of the fields, computed once (a surface may key a dict)."""
        cached = self.__dict__.get("_hash")
        if cached is None:
            cached = hash((self.stiffness_b, self.shape_c, self.peak_d, self.curvature_e, self.mu_scale))
            object.__setattr__(self, "_hash", cached)
        return cached

    # Derived constants of the curve (cached_property: computed once per instance, on first use; the controller
    # reads them several times per control tick, Eq. 13-15. dataclasses.replace builds a new instance.)

    @cached_property
    def peak_mu(self) -> float:
        """mu_scale * D, the amplitude of Eq. 6 [-]."""
        return self.mu_scale * self.peak_d

    @cached_property
    def optimal_slip(self) -> float:
        """lambda_opt > 0, the slip of the curve's peak (:func:`plant.tire.solve_optimal_slip`) [-]."""
        return solve_optimal_slip(self)

    @cached_property
    def peak_friction(self) -> float:
        """mu_max = mu(lambda_opt) (:func:`plant.tire.friction_coefficient` at :attr:`optimal_slip`) [-]."""
        return friction_coefficient(self.optimal_slip, self)


@dataclass(frozen=True)
class ActuatorParams:
    """Actuator dynamics of ``--actuators lagged`` (:mod:`plant.actuators`; ideal actuators are the paper's).

    Friction brake (hydraulic, both axles): a dead time, then a first-order lag whose rate is
    limited to capacity / ``friction_full_scale_ramp_s``. Motor torque: a dead time and a
    first-order lag (no rate limit).
    """

    friction_dead_time_s: float        # transport delay of the hydraulic brake [s]
    friction_time_constant_s: float    # first-order lag of the wheel-cylinder pressure [s]
    friction_full_scale_ramp_s: float  # rate limit: the axle's capacity is reached no faster than this [s]
    motor_dead_time_s: float           # the MCU's delay beyond the bus (0: the bus frame is the delay) [s]
    motor_time_constant_s: float       # first-order lag of the motor's torque loop [s]


def cell_table_value(grid: tuple[float, ...], values: tuple[float, ...], soc: float) -> float:
    """A column of the cell table (``cell_ocv_v``, ``cell_rint_ohm``) at ``soc``: linear between the table's
    points of ``grid`` (``cell_soc``), clamped at its ends. The one interpolation the plant (plant.battery) and
    the ECU's model of the pack (controller.battery_share) use."""
    if soc <= grid[0]:
        return values[0]
    if soc >= grid[-1]:
        return values[-1]
    index = bisect_right(grid, soc) - 1
    fraction = (soc - grid[index]) / (grid[index + 1] - grid[index])
    return values[index] + fraction * (values[index + 1] - values[index])


@dataclass(frozen=True)
class VehicleParams:
    """The whole plant parameter set."""

    name: str
    body: BodyParams
    front_wheel: WheelParams
    rear_wheel: WheelParams
    rolling_resistance: RollingResistanceParams
    front_motor: MotorParams
    rear_motor: MotorParams
    battery: BatteryParams
    friction_brake: FrictionBrakeParams
    surfaces: Mapping[str, SurfaceParams]
    cell_soc: tuple[float, ...]
    cell_ocv_v: tuple[float, ...]
    cell_rint_ohm: tuple[float, ...]
    actuators: ActuatorParams | None = None   # optional [actuators]: the lagged actuators' dynamics

    def axle_inertia_kgm2(self, axle: str) -> float:
        """J_w = 2 * wheel + rotor * g^2 for axle 'front' or 'rear' [kg*m^2] (Eq. 2), computed once per axle."""
        return self._axle_inertias_kgm2[0 if axle == "front" else 1]

    @cached_property
    def _axle_inertias_kgm2(self) -> tuple[float, float]:
        """(front, rear) J_w of :meth:`axle_inertia_kgm2` (Eq. 2), computed once per instance (the estimating
        ECU reads them every tick; dataclasses.replace builds a new instance, with its own)."""
        return tuple(2.0 * wheel.wheel_inertia_kgm2 + motor.rotor_inertia_kgm2 * motor.gear_ratio ** 2
                     for wheel, motor in ((self.front_wheel, self.front_motor), (self.rear_wheel, self.rear_motor)))

    def surface(self, name: str) -> SurfaceParams:
        try:
            return self.surfaces[name]
        except KeyError:
            known = ", ".join(sorted(self.surfaces))
            raise ParameterError(f"unknown surface {name!r} (known: {known})") from None


# --- validation rules ---------------------------------------------------------------------------

_POSITIVE = "positive"
_NONNEGATIVE = "non-negative"
_FRACTION = "fraction"          # 0 < x <= 1
_ANY = "any"

_RULES: dict[type, dict[str, str]] = {
    BodyParams: {name: _POSITIVE for name in (f.name for f in fields(BodyParams))},
    WheelParams: {"loaded_radius_m": _POSITIVE, "wheel_inertia_kgm2": _POSITIVE,
                  "damping_nmspr": _NONNEGATIVE, "tire_pressure_pa": _POSITIVE},
    RollingResistanceParams: {"load_exponent": _ANY, "pressure_exponent": _ANY, "coefficient_a": _NONNEGATIVE,
                              "coefficient_b_spm": _NONNEGATIVE, "coefficient_c_s2pm2": _NONNEGATIVE},
    MotorParams: {"peak_torque_nm": _POSITIVE, "peak_power_w": _POSITIVE, "gear_ratio": _POSITIVE,
                  "efficiency": _FRACTION, "rotor_inertia_kgm2": _NONNEGATIVE, "regen_fade_speed_radps": _POSITIVE},
    BatteryParams: {"cells_series": _POSITIVE, "cells_parallel": _POSITIVE, "cell_capacity_ah": _POSITIVE,
                    "cell_table": _ANY, "max_charge_current_a": _POSITIVE, "max_discharge_current_a": _POSITIVE,
                    "charge_taper_start_soc": _FRACTION},
    FrictionBrakeParams: {name: _POSITIVE for name in (f.name for f in fields(FrictionBrakeParams))},
    ActuatorParams: {"friction_dead_time_s": _NONNEGATIVE, "friction_time_constant_s": _POSITIVE,
                     "friction_full_scale_ramp_s": _POSITIVE, "motor_dead_time_s": _NONNEGATIVE,
                     "motor_time_constant_s": _POSITIVE},
    SurfaceParams: {"stiffness_b": _POSITIVE, "shape_c": _POSITIVE, "peak_d": _POSITIVE,
                    "curvature_e": _ANY, "mu_scale": _POSITIVE},
}


def build_section(cls: type, table: Any, where: str):
    """Build one frozen dataclass from a TOML table, rejecting unknown/missing/non-physical keys."""
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: expected a table")
    expected = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in expected:
            raise ParameterError(f"{where}.{key}: unknown key")
    values = {}
    rules = _RULES.get(cls, {})
    for name, field in expected.items():
        if name not in table:
            raise ParameterError(f"{where}.{name}: missing key")
        value = table[name]
        values[name] = _check_value(value, field.type, rules.get(name, _ANY), f"{where}.{name}")
    return cls(**values)


def _check_value(value: Any, type_name: Any, rule: str, where: str):
    type_name = type_name if isinstance(type_name, str) else getattr(type_name, "__name__", str(type_name))
    if type_name == "str":
        if not isinstance(value, str) or not value:
            raise ParameterError(f"{where}: expected a non-empty string")
        return value
    if type_name == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{where}: expected an integer, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{where}: must be finite, got {value!r}")
    if rule == _POSITIVE and not value > 0:
        raise ParameterError(f"{where}: must be positive, got {value!r}")
    if rule == _NONNEGATIVE and not value >= 0:
        raise ParameterError(f"{where}: must be non-negative, got {value!r}")
    if rule == _FRACTION and not 0 < value <= 1:
        raise ParameterError(f"{where}: must be in (0, 1], got {value!r}")
    return int(value) if type_name == "int" else float(value)


# --- loading ------------------------------------------------------------------------------------


def read_toml(path: Path | str) -> dict:
    """Parse a TOML file; a missing file, a directory, unreadable or non-TOML content is a one-line ParameterError."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ParameterError(f"{path}: not found") from None
    except IsADirectoryError:
        raise ParameterError(f"{path}: is a directory (expected a TOML file)") from None
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read: {exc.strerror or type(exc).__name__}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())
        raise ParameterError(f"{path}: not a TOML file: {detail}") from None


_TOP_LEVEL = ("name", "body", "front_wheel", "rear_wheel", "rolling_resistance", "front_motor",
              "rear_motor", "battery", "friction_brake", "surfaces")
_OPTIONAL = ("actuators",)


def load_vehicle(path: Path | str = DEFAULT_VEHICLE_FILE) -> VehicleParams:
    """Load and validate a vehicle TOML file (see ``plant/vehicles/lyriq_awd.toml``)."""
    path = Path(path)
    data = read_toml(path)
    return vehicle_from_dict(data, source=str(path))


def vehicle_from_dict(data: dict, *, source: str = "<dict>", data_dir: Path | str | None = None) -> VehicleParams:
    """Validate an already-parsed vehicle table; errors name ``source: key``.

    ``battery.cell_table`` is looked up in ``data_dir``, by default the shipped ``plant/data/``.
    """
    try:
        for key in data:
            if key not in _TOP_LEVEL and key not in _OPTIONAL:
                raise ParameterError(f"{key}: unknown key")
        for key in _TOP_LEVEL:
            if key not in data:
                raise ParameterError(f"{key}: missing key")
        name = _check_value(data["name"], "str", _ANY, "name")
        body = build_section(BodyParams, data["body"], "body")
        if not body.cg_to_front_axle_m < body.wheelbase_m:
            raise ParameterError("body.cg_to_front_axle_m: must be shorter than the wheelbase")
        battery = build_section(BatteryParams, data["battery"], "battery")
        surfaces_table = data["surfaces"]
        if not isinstance(surfaces_table, dict) or not surfaces_table:
            raise ParameterError("surfaces: expected at least one [surfaces.NAME] table")
        surfaces = {key: build_section(SurfaceParams, value, f"surfaces.{key}") for key, value in surfaces_table.items()}
        for key, surface in surfaces.items():
            _check_tyre_curve(surface, f"surfaces.{key}")
        cell_table = data_file(battery.cell_table) if data_dir is None else Path(data_dir) / battery.cell_table
        soc, ocv, rint = _load_cell_table(cell_table, "battery.cell_table")
        return VehicleParams(
            name=name,
            body=body,
            front_wheel=build_section(WheelParams, data["front_wheel"], "front_wheel"),
            rear_wheel=build_section(WheelParams, data["rear_wheel"], "rear_wheel"),
            rolling_resistance=build_section(RollingResistanceParams, data["rolling_resistance"], "rolling_resistance"),
            front_motor=build_section(MotorParams, data["front_motor"], "front_motor"),
            rear_motor=build_section(MotorParams, data["rear_motor"], "rear_motor"),
            battery=battery,
            friction_brake=build_section(FrictionBrakeParams, data["friction_brake"], "friction_brake"),
            surfaces=surfaces,
            cell_soc=soc,
            cell_ocv_v=ocv,
            cell_rint_ohm=rint,
            actuators=build_section(ActuatorParams, data["actuators"], "actuators") if "actuators" in data else None,
        )
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def _check_tyre_curve(surface: SurfaceParams, where: str) -> None:
    """The magic formula must give traction (mu > 0) for every slip in (0, 1] and peak inside it."""
    samples = [friction_coefficient(k / 200.0, surface) for k in range(1, 201)]
    if min(samples) <= 0:
        raise ParameterError(f"{where}: coefficients give mu <= 0 for some slip in (0, 1]")
    if samples.index(max(samples)) == len(samples) - 1:
        raise ParameterError(f"{where}: tyre curve has no peak below slip 1")


def _load_cell_table(path: Path, where: str) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except FileNotFoundError:
        raise ParameterError(f"{where}: cell table {path} not found") from None
    except OSError as exc:
        raise ParameterError(f"{where}: cell table {path}: {exc.strerror or type(exc).__name__}") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{where}: cell table {path}: not a text CSV ({exc.reason})") from None
    try:
        soc = tuple(float(row["soc"]) for row in rows)
        ocv = tuple(float(row["ocv_V"]) for row in rows)
        rint = tuple(float(row["Rint_dc_ohm"]) for row in rows)
    except (KeyError, ValueError) as exc:
        raise ParameterError(f"{where}: {path.name} needs numeric columns soc, ocv_V, Rint_dc_ohm ({exc})") from None
    if len(soc) < 2 or soc[0] != 0.0 or soc[-1] != 1.0 or any(b <= a for a, b in zip(soc, soc[1:])):
        raise ParameterError(f"{where}: {path.name} must cover SOC 0..1 in increasing steps")
    if any(value <= 0 for value in ocv + rint):
        raise ParameterError(f"{where}: {path.name} has non-positive OCV or resistance")
    return soc, ocv, rint
