"""Fault specs: the ``--fault`` grammar and the ``--faults FILE.toml`` schedule, parsed once into frozen specs.

Grammar (one ``--fault`` each; the minimal form ``KIND:MESSAGE:ARG[@T0-T1]``)::

    KIND:TARGET:ARG[,KEY=VALUE...][@T0[-T1]]

* frame faults, TARGET a DBC message name or ``*`` (every message), ARG a probability per frame
  in [0, 1] unless said otherwise:

  ``drop``, ``duplicate``, ``reorder`` (swap with the next frame of that message),
  ``corrupt`` (``bits=N`` flipped, default 1), ``stuck`` (the payload at the window's start repeats;
  ``counter=hold``, the default, repeats the frame exactly, ``counter=advance`` gives it a new alive
  counter and a valid CRC), ``forge`` (a second frame after the genuine one, with the next alive
  counter and a valid CRC, carrying ``SIGNAL=VALUE`` or, without one, the genuine values times
  ``scale=F``, default 1.05), ``replay`` (an earlier frame of that message again, ``lag=TIME`` ago,
  default 100ms), ``delay`` (ARG a time: ``5ms``, ``0.5s``; ``p=P`` delays only that share, default 1),
  ``babble`` (ARG a rate ``2000/s``: random payloads on that message's ID; with ``*`` random IDs,
  the rig's own among them, random DLC and payload: fuzzing).
* sensor faults at the plant, TARGET a sensor (``wheel_speed_front``, ``wheel_speed_rear``,
  ``vehicle_speed``, ``vehicle_accel`` (the reference motion sensor, ``REF_VehicleMotion``), ``imu_accel``
  (the ESC cluster's accelerometer, ``IMU_Accel``: sent and read only with ``--estimation on``)), ARG ``stuck``, ``dropout`` (reads 0), ``offset=X``,
  ``scale=F``, ``noise=SIGMA`` (a burst of white noise, in the sensor's unit) or ``drift=R`` (an offset
  growing at R per second from the window's start, the sensor's unit per s): ``sensor:TARGET:ARG``.
* node faults in the run loop: ``node:ecu:kill@T``, ``node:ecu:freeze=50ms@T``, ``node:ecu:restart@T``,
  ``node:plant:freeze=50ms@T``.

``@T0-T1`` is a window in seconds of simulated time (``@T0``: from T0 to the end); without one the
fault acts for the whole run. Examples: ``drop:*:0.1``, ``delay:EBCM_MotorTorqueReq:5ms@0.5-1.0``,
``forge:WSS_WheelSpeeds:0.05,WheelSpeedFront=30``, ``babble:*:2000/s``.

The TOML schedule holds the same faults as tables (every key but ``kind`` optional)::

    seed = 7                      # optional: the fault seed (else --fault-seed, else --seed)
    [[fault]]
    kind = "delay"                # as KIND above
    target = "EBCM_MotorTorqueReq"   # as TARGET (``message`` is accepted as well)
    arg = "5ms"                   # as ARG (a number for a probability)
    options = { p = 0.5 }         # as ,KEY=VALUE
    window = [0.5, 1.0]           # as @T0-T1 (or [T0])

A bad spec is a one-line :class:`HilError` naming the spec and its bad field.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from hil.errors import HilError
from plant.params import ParameterError, read_toml

FRAME_KINDS = ("drop", "duplicate", "reorder", "corrupt", "stuck", "forge", "replay", "delay", "babble")
SENSOR_TARGETS = {"wheel_speed_front": "wheel_speed_front_radps", "wheel_speed_rear": "wheel_speed_rear_radps",
                  "vehicle_speed": "vehicle_speed_mps", "vehicle_accel": "vehicle_accel_mps2",
                  "imu_accel": "long_accel_mps2"}   # IMU_Accel, the car's accelerometer (--estimation on)
ESTIMATION_SENSORS = ("imu_accel",)   # read only by the estimating ECU: a fault on them needs --estimation on
SENSOR_MODES = ("stuck", "dropout", "offset", "scale", "noise", "drift")
NODE_ACTIONS = {"ecu": ("kill", "freeze", "restart"), "plant": ("freeze",)}
_OPTIONS = {"corrupt": ("bits",), "stuck": ("counter",), "replay": ("lag",), "delay": ("p",),
            "forge": ("scale",)}   # forge also takes SIGNAL=VALUE


@dataclass(frozen=True)
class FaultSpec:
    """One fault, typed. ``kind``: a frame fault kind, ``sensor`` or ``node``."""

    kind: str
    target: str                              # message / "*" ; sensor field ; "ecu" / "plant"
    probability: float = 1.0                 # per frame [0, 1]
    delay_s: float = 0.0                     # delay; node freeze duration; replay lag [s]
    rate_hz: float = 0.0                     # babble [frames/s]
    mode: str = ""                           # sensor mode, node action, stuck counter ("hold"/"advance")
    value: float = 0.0                       # sensor offset/scale/noise; forge scale; corrupt bits
    signals: tuple[tuple[str, float], ...] = ()   # forge: SIGNAL=VALUE
    window: tuple[float, float] = (0.0, math.inf)   # [s of simulated time]
    text: str = ""                           # the spec as given (canonical for TOML entries)

    @property
    def is_frame_fault(self) -> bool:
        return self.kind in FRAME_KINDS

    def active(self, time_s: float) -> bool:
        return self.window[0] <= time_s < self.window[1]

    @property
    def label(self) -> str:
        """``kind:target`` (+ the mode of sensor and node faults): the key of its counts."""
        if self.kind in ("sensor", "node"):
            return f"{self.kind}:{self.target}:{self.mode}"
        return f"{self.kind}:{self.target}"


@dataclass(frozen=True)
class FaultPlan:
    """A run's fault specs by where they go: the frame faults (the fault layer between the nodes,
    :mod:`hil.wire.faults`), the sensor faults (the plant's sensor model) and the node faults (the run loop)."""

    frame: tuple[FaultSpec, ...]
    sensor: tuple[FaultSpec, ...]
    node: tuple[FaultSpec, ...]
    seed: int

    @classmethod
    def of(cls, faults: tuple[FaultSpec, ...], seed: int) -> "FaultPlan":
        return cls(tuple(f for f in faults if f.is_frame_fault), tuple(f for f in faults if f.kind == "sensor"),
                   tuple(f for f in faults if f.kind == "node"), seed)

    def sensor_faults(self):
        """The plant's :class:`plant.sensors.SensorFault` list."""
        from plant.sensors import SensorFault

        return tuple(SensorFault(SENSOR_TARGETS[f.target], f.mode, f.value, *f.window) for f in self.sensor)


def _error(spec: str, field: str, problem: str) -> HilError:
    return HilError(f"--fault {spec!r}: {field}: {problem}")


def _time(spec: str, field: str, text: str) -> float:
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?\d+)?)\s*(ms|s)\s*", str(text))
    if not match:
        raise _error(spec, field, f"{text!r} is not a time (like 5ms or 0.5s)")
    value = float(match.group(1)) * (1e-3 if match.group(2) == "ms" else 1.0)
    if not (math.isfinite(value) and value > 0):
        raise _error(spec, field, f"{text!r} must be a positive time")
    return value


def _number(spec: str, field: str, text, low: float = -math.inf, high: float = math.inf) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise _error(spec, field, f"{text!r} is not a number") from None
    if not (math.isfinite(value) and low <= value <= high):
        raise _error(spec, field, f"{text!r} is outside [{low:g}, {high:g}]")
    return value


def _window(spec: str, text: str | None) -> tuple[float, float]:
    if text is None:
        return 0.0, math.inf
    parts = text.split("-")
    if len(parts) > 2 or not parts[0]:
        raise _error(spec, "window", f"{text!r} is not T0-T1 or T0 (seconds)")
    t0 = _number(spec, "window T0", parts[0], 0.0)
    t1 = _number(spec, "window T1", parts[1], 0.0) if len(parts) == 2 else math.inf
    if not t1 > t0:
        raise _error(spec, "window", f"T1 {t1:g} s must be after T0 {t0:g} s")
    return t0, t1


def parse_fault(text: str) -> FaultSpec:
    """One ``--fault`` spec; a bad field is a one-line HilError naming it."""
    spec = str(text).strip()
    body, _, window_text = spec.partition("@")
    parts = body.split(":")
    if len(parts) != 3 or not all(parts):
        raise _error(spec, "spec", "expected KIND:TARGET:ARG[@T0-T1] (see `hil run --help`)")
    kind, target, arg = (part.strip() for part in parts)
    window = _window(spec, window_text if "@" in spec else None)
    arg, *option_words = arg.split(",")
    options: dict[str, str] = {}
    for word in option_words:
        key, sep, value = word.partition("=")
        if not sep or not key.strip():
            raise _error(spec, "options", f"{word!r} is not KEY=VALUE")
        options[key.strip()] = value.strip()
    return build_fault(spec, kind, target, arg.strip(), options, window)


def build_fault(spec: str, kind: str, target: str, arg, options: dict, window: tuple[float, float]) -> FaultSpec:
    """A FaultSpec from its parts (the grammar's and the TOML schedule's common path)."""
    if kind == "sensor":
        if target not in SENSOR_TARGETS:
            raise _error(spec, "sensor", f"{target!r} is not one of {', '.join(SENSOR_TARGETS)}")
        mode, _, value = str(arg).partition("=")
        if mode not in SENSOR_MODES:
            raise _error(spec, "sensor mode", f"{mode!r} is not one of {', '.join(SENSOR_MODES)}")
        number = 0.0
        if mode in ("offset", "scale", "noise", "drift"):
            number = _number(spec, f"sensor {mode}", value, 0.0 if mode == "noise" else -math.inf)
        elif value:
            raise _error(spec, f"sensor {mode}", "takes no value")
        return FaultSpec("sensor", target, mode=mode, value=number, window=window, text=spec)
    if kind == "node":
        if target not in NODE_ACTIONS:
            raise _error(spec, "node", f"{target!r} is not one of {', '.join(NODE_ACTIONS)}")
        action, _, value = str(arg).partition("=")
        if action not in NODE_ACTIONS[target]:
            raise _error(spec, "node action", f"{action!r} is not one of {', '.join(NODE_ACTIONS[target])} "
                                              f"for the {target}")
        duration = _time(spec, "freeze duration", value) if action == "freeze" else 0.0
        if action != "freeze" and value:
            raise _error(spec, f"node {action}", "takes no value")
        return FaultSpec("node", target, mode=action, delay_s=duration, window=window, text=spec)
    if kind not in FRAME_KINDS:
        raise _error(spec, "kind", f"{kind!r} is not one of {', '.join(FRAME_KINDS + ('sensor', 'node'))}")
    if not target:
        raise _error(spec, "message", "empty (a DBC message name or *)")
    allowed = _OPTIONS.get(kind, ())
    for key in options:
        if key not in allowed and kind != "forge":
            raise _error(spec, f"option {key}", f"not an option of {kind}"
                                                f"{' (' + ', '.join(allowed) + ')' if allowed else ''}")
    fields: dict = {}
    if kind == "delay":
        fields["delay_s"] = _time(spec, "delay", arg)
        fields["probability"] = _number(spec, "p", options.get("p", 1.0), 0.0, 1.0)
    elif kind == "babble":
        match = re.fullmatch(r"([0-9]*\.?[0-9]+)\s*(/s|hz)", str(arg).lower())
        if not match or not 0 < float(match.group(1)) <= 1e6:
            raise _error(spec, "rate", f"{arg!r} is not a rate in frames per second (like 2000/s)")
        fields["rate_hz"] = float(match.group(1))
    else:
        fields["probability"] = _number(spec, "probability", arg, 0.0, 1.0)
    if kind == "corrupt":
        fields["value"] = _number(spec, "bits", options.get("bits", 1), 1, 64)
    if kind == "stuck":
        fields["mode"] = str(options.get("counter", "hold"))
        if fields["mode"] not in ("hold", "advance"):
            raise _error(spec, "counter", f"{fields['mode']!r} is not hold or advance")
    if kind == "replay":
        fields["delay_s"] = _time(spec, "lag", options.get("lag", "100ms"))
    if kind == "forge":
        fields["value"] = _number(spec, "scale", options.get("scale", 1.05))
        fields["signals"] = tuple(sorted((key, _number(spec, key, value)) for key, value in options.items()
                                         if key != "scale"))
    return FaultSpec(kind, target, window=window, text=spec, **fields)


def load_schedule(path: Path | str) -> tuple[tuple[FaultSpec, ...], int | None]:
    """``--faults FILE.toml``: its faults and its seed (None if it sets none)."""
    path = Path(path)
    try:
        data = read_toml(path)
    except ParameterError as exc:
        raise HilError(f"--faults {exc}") from None
    unknown = set(data) - {"seed", "fault"}
    if unknown:
        raise HilError(f"--faults {path}: unknown key {sorted(unknown)[0]!r} (expected seed and [[fault]] tables)")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise HilError(f"--faults {path}: seed: must be an integer >= 0, got {seed!r}")
    entries = data.get("fault", [])
    if not isinstance(entries, list):
        raise HilError(f"--faults {path}: fault: must be an array of tables ([[fault]])")
    specs = []
    for index, entry in enumerate(entries):
        where = f"{path} fault[{index}]"
        if not isinstance(entry, dict):
            raise HilError(f"--faults {where}: must be a table")
        extra = set(entry) - {"kind", "target", "message", "arg", "options", "window"}
        if extra:
            raise HilError(f"--faults {where}: unknown key {sorted(extra)[0]!r}")
        if "kind" not in entry:
            raise HilError(f"--faults {where}: kind: missing")
        target = entry.get("target", entry.get("message", "*"))
        arg = entry.get("arg", 1.0)
        options = entry.get("options", {})
        if not isinstance(options, dict):
            raise HilError(f"--faults {where}: options: must be a table")
        window = entry.get("window")
        if window is None:
            window_text = None
        elif isinstance(window, list) and 1 <= len(window) <= 2:
            window_text = "-".join(str(value) for value in window)
        else:
            raise HilError(f"--faults {where}: window: must be [T0, T1] or [T0]")
        option_text = "".join(f",{key}={value}" for key, value in options.items())
        text = f"{entry['kind']}:{target}:{arg}{option_text}" + (f"@{window_text}" if window_text else "")
        try:
            specs.append(parse_fault(text))
        except HilError as exc:
            raise HilError(f"--faults {where}: {str(exc).split(': ', 1)[1]}") from None
    return tuple(specs), seed


def check_against_dbc(faults: tuple[FaultSpec, ...], db) -> None:
    """Every frame fault names a DBC message (or *), a forged signal is a payload signal of it."""
    from hil.wire.codec import FrameCodec

    names = {message.name for message in db.messages}
    codec = None
    for fault in faults:
        if not fault.is_frame_fault or fault.target == "*":
            if fault.kind == "forge" and fault.target == "*":
                raise _error(fault.text, "message", "forge needs one DBC message, not *")
            continue
        if fault.target not in names:
            raise _error(fault.text, "message", f"{fault.target!r} is not a message of the DBC")
        if fault.signals:
            codec = codec or FrameCodec(db)
            payload = codec.payload_signals(fault.target)
            for signal, _ in fault.signals:
                if signal not in payload:
                    raise _error(fault.text, f"signal {signal}", f"not a payload signal of {fault.target} "
                                                                 f"({', '.join(payload)})")
