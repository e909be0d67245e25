"""What defines a run: :class:`RunConfig` (typed, frozen, validated once) and the loaded setups.

The CLI builds a config with :meth:`RunConfig.from_args`; the rig starts node processes with
:meth:`RunConfig.to_argv`; library code, tests and benchmarks build one directly::

    from hil.run.config import RunConfig
    from hil.run.sim import simulate
    result = simulate(RunConfig("emergency", surface="wet", disturbance_nm=-300.0))
    result.report("runs/wet")          # trace.csv, summary.json, figures, report.md

Nothing here imports the controller or the plant's integrator at module level: `hil plant` loads
only :meth:`RunConfig.load_plant`, `hil ecu` only :meth:`RunConfig.load_controller`.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path

from hil.errors import HilError
from hil.nodes.trace import TRACE_FORMATS

CLOCKS = ("lockstep", "realtime")
CODECS = ("fast", "reference")
# Physical range of the unknown axle torque: the peak motor torque at the axle is
# 440 N*m x 11 = 4840 N*m, so +-5000 N*m covers any disturbance the drivetrain can meet.
DISTURBANCE_RANGE_NM = (-5000.0, 5000.0)
TIME_SCALE_RANGE = (1e-4, 100.0)   # simulated per wall time; K < 1 is slow motion for slow hardware
MAX_TRACE_DECIMATE = 100_000
STREAMED_SCENARIOS = ("us06-full", "cycle")
ACTUATORS = ("ideal", "lagged")
IDLE_POLLS = ("off", "ecu", "all")   # --idle-poll: no CPU polled; the ECU's (pinned to it); every CPU (hil.run.idlepoll)
BUS_LOGS = {"log": "bus.log", "gz": "bus.log.gz", "none": None}   # --bus-log -> the file in the run folder   # long by nature: their trace is always streamed


@dataclass(frozen=True)
class RunConfig:
    """One closed-loop run: scenario, road, controller, noise, bus and clock, and the files."""

    scenario: str = "emergency"
    law: str | None = None               # controller: a built-in law, a registered name or module:factory; None: the file's law
    surface: str = "dry"                 # the road surface (the vehicle file's surfaces)
    seed: int = 1                        # seed of the slip-feedback noise
    noise: bool = True                   # the paper's 5 % slip-feedback noise
    disturbance_nm: float = 0.0          # unknown constant torque on each axle, positive = driving [N*m]
    vehicle_file: str | None = None      # plant vehicle TOML; None: the packaged LYRIQ-like car
    controller_file: str | None = None   # controller TOML; None: the packaged brake_ecu.toml
    dbc_file: str | None = None          # the wire contract; None: the packaged brake_hil.dbc
    codec: str = "fast"                  # "fast" (derived from the DBC) or "reference" (cantools, strict)
    quantize: bool = False               # `hil sim`: pass every value through its DBC encoding
    bus: str | None = None               # python-can spec ("socketcan:vcan0", "virtual", "udp_multicast")
    clock: str | None = None             # "lockstep" / "realtime"; None: lockstep on virtual, else realtime
    time_scale: float = 1.0              # realtime: simulated time per wall time
    startup_timeout_s: float = 120.0     # how long a node waits for its peer [s of wall time]
    repeat: int = 1                      # full drive cycles (us06-full, cycle) driven back to back
    cycle_file: str | None = None        # the scenario "cycle": the user's speed trace (CSV)
    trace_decimate: int | None = None    # stream trace.csv, every K-th row; None: in memory (full cycles: K = 1)
    trace_format: str | None = None      # "csv" (trace.csv) or "gz" (trace.csv.gz); None: gz for full drive cycles
    bus_log: str | None = None           # hil run's bus log: "log" (bus.log), "gz" (bus.log.gz), "none";
                                         # None: gz for the full drive cycles (long runs), log otherwise
    bus_log_rotate_mb: float | None = None   # start a new bus-log piece past this many MB (python-can's rotation)
    faults: tuple = ()                   # hil.wire.faultspec.FaultSpec of --fault / --faults, parsed once
    fault_seed: int | None = None        # seed of every fault; None: --seed
    key_file: str | None = None          # SecOC key file (32 hex digits); None: $HIL_SECOC_KEY, else no key
    estimation: bool = False             # the ECU estimates V (wheels, motors, accelerometer); False: the paper's
    actuators: str = "ideal"             # the plant's actuators: "ideal" (the paper's) or "lagged" (plant.actuators)
    lag_fill: bool = False               # the ECU's motors fill the friction brakes' predicted lag
    mismatch: str = "none"               # the controller's model vs the plant's (plant.mismatch: mass=+20%,...)
    keep_node_traces: bool = False       # hil run, streamed: keep <kind>_trace.csv[.gz] once merged into the trace
    ecu_jit: bool = False                # the ECU's built-in law compiled with numba (hil.nodes.compiled_law)
    rt_priority: int = 0                 # realtime node processes at SCHED_FIFO this priority; 0: not (hil.run.rtsched)
    idle_poll: str = "off"               # hil run, realtime over processes: "ecu" or "all" CPUs never halt (idlepoll)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2 ** 63:
            raise HilError(f"--seed must be an integer in 0..2^63-1, got {self.seed!r}")
        low, high = DISTURBANCE_RANGE_NM
        if not (math.isfinite(self.disturbance_nm) and low <= self.disturbance_nm <= high):
            raise HilError(f"--disturbance must be a finite axle torque in [{low:g}, {high:g}] N*m "
                           f"(the peak motor torque at the axle is 4840 N*m), got {self.disturbance_nm!r}")
        low, high = TIME_SCALE_RANGE
        if not (math.isfinite(self.time_scale) and low <= self.time_scale <= high):
            raise HilError(f"--time-scale must be in [{low:g}, {high:g}], got {self.time_scale!r}")
        if not (math.isfinite(self.startup_timeout_s) and self.startup_timeout_s > 0):
            raise HilError(f"--startup-timeout must be a positive number of seconds, got {self.startup_timeout_s!r}")
        if self.clock is not None and self.clock not in CLOCKS:
            raise HilError(f"--clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if self.trace_decimate is not None and (isinstance(self.trace_decimate, bool) or not isinstance(
                self.trace_decimate, int) or not 1 <= self.trace_decimate <= MAX_TRACE_DECIMATE):
            raise HilError(f"--trace-decimate must be an integer in 1..{MAX_TRACE_DECIMATE}, got {self.trace_decimate!r}")
        if self.trace_format is not None and self.trace_format not in TRACE_FORMATS:
            raise HilError(f"--trace-format must be one of {', '.join(TRACE_FORMATS)}, got {self.trace_format!r}")
        if self.bus_log is not None and self.bus_log not in BUS_LOGS:
            raise HilError(f"--bus-log must be one of {', '.join(BUS_LOGS)}, got {self.bus_log!r}")
        if self.bus_log_rotate_mb is not None and not (math.isfinite(self.bus_log_rotate_mb)
                                                       and self.bus_log_rotate_mb >= 0.01):
            raise HilError(f"--bus-log-rotate must be a size in MB >= 0.01, got {self.bus_log_rotate_mb!r}")
        if self.bus_log_rotate_mb is not None and self.bus_log == "none":
            raise HilError("--bus-log-rotate needs a bus log (--bus-log log or gz), not --bus-log none")
        if self.codec not in CODECS:
            raise HilError(f"--codec must be one of {', '.join(CODECS)}, got {self.codec!r}")
        if self.fault_seed is not None and (isinstance(self.fault_seed, bool) or not isinstance(self.fault_seed, int)
                                            or not 0 <= self.fault_seed < 2 ** 63):
            raise HilError(f"--fault-seed must be an integer in 0..2^63-1, got {self.fault_seed!r}")
        object.__setattr__(self, "faults", tuple(self.faults))
        from hil.wire.faultspec import ESTIMATION_SENSORS
        for fault in self.faults:
            if fault.kind == "sensor" and fault.target in ESTIMATION_SENSORS and not self.estimation:
                raise HilError(f"--fault {fault.text!r}: sensor: {fault.target} is sent only with --estimation on")
        if self.actuators not in ACTUATORS:
            raise HilError(f"--actuators must be one of {', '.join(ACTUATORS)}, got {self.actuators!r}")
        object.__setattr__(self, "mismatch", self.mismatch_spec.text)   # checked once, kept canonical
        if self.ecu_jit:
            self._check_ecu_jit()
        if self.rt_priority:
            self._check_rt_priority()
        if self.idle_poll not in IDLE_POLLS:
            raise HilError(f"--idle-poll must be one of {', '.join(IDLE_POLLS)}, got {self.idle_poll!r}")
        if self.idle_poll != "off" and self.clock == "lockstep":
            from hil.run.idlepoll import LOCKSTEP_REFUSAL

            raise HilError(LOCKSTEP_REFUSAL)

    def _check_rt_priority(self) -> None:
        """--rt-priority: an integer SCHED_FIFO priority of this system (1..99 on Linux), realtime only."""
        from hil.run.rtsched import priority_range

        low, high = priority_range()
        if isinstance(self.rt_priority, bool) or not isinstance(self.rt_priority, int) or not (
                low <= self.rt_priority <= high):
            raise HilError(f"--rt-priority must be an integer in {low}..{high} (0: off), got {self.rt_priority!r}")
        if self.clock == "lockstep":
            raise HilError("--rt-priority is for --clock realtime: a lockstep node waits for its peer's frame, "
                           "not for a deadline")

    def _check_ecu_jit(self) -> None:
        """--ecu-jit on covers the built-in laws in paper mode (hil.nodes.compiled_law); else one line."""
        from hil.nodes.controllers import is_builtin

        if self.law is not None and not is_builtin(self.law):
            raise HilError(f"--ecu-jit on: the compiled step covers the built-in laws only, not --controller {self.law}")
        for option, on in (("--estimation", self.estimation), ("--lag-fill", self.lag_fill)):
            if on:
                raise HilError(f"--ecu-jit on: the compiled step covers paper mode only, not {option} on")

    @property
    def mismatch_spec(self):
        """The parsed --mismatch (:class:`plant.mismatch.Mismatch`); a bad one is a one-line HilError."""
        from plant.mismatch import parse_mismatch
        from plant.params import ParameterError

        try:
            return parse_mismatch(self.mismatch)
        except ParameterError as exc:
            raise HilError(str(exc)) from None

    @property
    def faults_seed(self) -> int:
        """The seed every fault draws from: --fault-seed, else the schedule's, else --seed."""
        return self.seed if self.fault_seed is None else self.fault_seed

    # -- the command line ------------------------------------------------------------------------

    @classmethod
    def from_args(cls, args) -> "RunConfig":
        """From parsed CLI arguments (any subcommand: options it lacks keep their defaults)."""
        names = {"scenario": "scenario", "law": "controller", "surface": "surface", "seed": "seed",
                 "disturbance_nm": "disturbance", "vehicle_file": "vehicle", "controller_file": "controller_config",
                 "dbc_file": "dbc", "codec": "codec", "quantize": "quantize", "bus": "bus", "clock": "clock",
                 "time_scale": "time_scale", "startup_timeout_s": "startup_timeout", "key_file": "key",
                 "repeat": "repeat", "cycle_file": "cycle", "trace_decimate": "trace_decimate", "bus_log": "bus_log",
                 "trace_format": "trace_format",
                 "bus_log_rotate_mb": "bus_log_rotate"}
        values = {field: getattr(args, option) for field, option in names.items()
                  if getattr(args, option, None) is not None}
        if getattr(args, "no_noise", False):
            values["noise"] = False
        faults, schedule_seed = _faults_from_args(args)
        if faults:
            values["faults"] = faults
        if getattr(args, "fault_seed", None) is not None:
            values["fault_seed"] = args.fault_seed
        elif schedule_seed is not None:
            values["fault_seed"] = schedule_seed
        if getattr(args, "estimation", None) is not None:
            values["estimation"] = args.estimation == "on"
        if getattr(args, "actuators", None) is not None:
            values["actuators"] = args.actuators
        if getattr(args, "lag_fill", None) is not None:
            values["lag_fill"] = args.lag_fill == "on"
        if isinstance(getattr(args, "mismatch", None), str):
            values["mismatch"] = args.mismatch
        if getattr(args, "keep_node_traces", False) is True:
            values["keep_node_traces"] = True
        if getattr(args, "ecu_jit", None) is not None:
            values["ecu_jit"] = args.ecu_jit == "on"
        if getattr(args, "rt_priority", None) is not None:
            values["rt_priority"] = args.rt_priority
        if getattr(args, "idle_poll", None) is not None:
            values["idle_poll"] = args.idle_poll
        for key in ("vehicle_file", "controller_file", "dbc_file", "key_file", "cycle_file"):
            if key in values:
                values[key] = str(values[key])
        if values.get("dbc_file") is not None:   # a profile name (--dbc fd) becomes the packaged file's path
            from hil.wire.dbc import resolve_dbc

            values["dbc_file"] = str(resolve_dbc(values["dbc_file"]))
        return cls(**values)

    def to_argv(self, kind: str, out_dir: Path | None = None) -> list[str]:
        """The `hil ecu` / `hil plant` arguments that start one node of this run."""
        argv = [kind]
        if kind == "plant":
            argv.append(self.scenario)
        options = {"--surface": self.surface, "--codec": self.codec, "--bus": self.bus, "--clock": self.clock,
                   "--time-scale": repr(self.time_scale), "--startup-timeout": repr(self.startup_timeout_s),
                   "--dbc": self.dbc_file, "--key": self.key_file}   # the key's file, never the key
        if kind == "plant":
            options.update({"--seed": str(self.seed), "--disturbance": repr(self.disturbance_nm),
                            "--vehicle": self.vehicle_file, "--cycle": self.cycle_file,
                            "--repeat": str(self.repeat) if self.repeat != 1 else None})
        else:
            options.update({"--controller": self.law, "--controller-config": self.controller_file})
        if out_dir is not None:
            options["--out"] = str(out_dir)
        for option, value in options.items():
            if value is not None:
                argv.append(f"{option}={value}")
        if not self.noise:   # the plant's sensors, and the ECU's knowledge of them
            argv.append("--no-noise")
        mine = [fault for fault in self.faults if (fault.kind == "sensor") == (kind == "plant")
                and fault.kind != "node"]
        argv.extend(f"--fault={fault.text}" for fault in mine)
        if mine:
            argv.append(f"--fault-seed={self.faults_seed}")
        if self.estimation:
            argv.append("--estimation=on")
        if kind == "plant" and self.actuators != "ideal":
            argv.append(f"--actuators={self.actuators}")
        if kind != "plant" and self.lag_fill:
            argv.append("--lag-fill=on")
        if kind != "plant" and self.mismatch != "none":
            argv.append(f"--mismatch={self.mismatch}")
        if kind != "plant" and self.ecu_jit:
            argv.append("--ecu-jit=on")
        if self.rt_priority:
            argv.append(f"--rt-priority={self.rt_priority}")
        if self.streamed:   # the nodes' own traces honour the run's trace options (bounded disk)
            argv += [f"--trace-decimate={self.trace_every}", f"--trace-format={self.trace_format_name}"]
        return argv

    @property
    def streamed(self) -> bool:
        """The trace goes to trace.csv as the run makes it, and the summary is computed on the way
        (fixed memory): with --trace-decimate or --trace-format, and always for the full drive cycles."""
        return self.trace_decimate is not None or self.trace_format is not None or self.scenario in STREAMED_SCENARIOS

    @property
    def bus_log_name(self) -> str | None:
        """The bus log's file name in the run folder (None: --bus-log none)."""
        return BUS_LOGS[self.bus_log_kind]

    @property
    def bus_log_kind(self) -> str:
        """--bus-log as given, else "gz" for the full drive cycles (bounded disk) and "log" otherwise."""
        if self.bus_log is not None:
            return self.bus_log
        return "gz" if self.scenario in STREAMED_SCENARIOS else "log"

    @property
    def trace_format_name(self) -> str:
        """--trace-format: as given, else "gz" for the full drive cycles (long runs) and "csv" otherwise."""
        if self.trace_format is not None:
            return self.trace_format
        return "gz" if self.scenario in STREAMED_SCENARIOS else "csv"

    @property
    def trace_name(self) -> str:
        """The run's trace file: trace.csv or trace.csv.gz."""
        return "trace" + TRACE_FORMATS[self.trace_format_name]

    def node_trace_name(self, kind: str) -> str:
        """A node's own trace file (``kind`` "ecu"/"plant"): <kind>_trace.csv, or .csv.gz (:attr:`trace_format_name`)."""
        return f"{kind}_trace" + TRACE_FORMATS[self.trace_format_name]

    @property
    def node_trace_every(self) -> int:
        """K of the nodes' own traces: --trace-decimate in a streamed run, else every tick."""
        return self.trace_every if self.streamed else 1

    @property
    def trace_every(self) -> int:
        """K of --trace-decimate: trace.csv keeps every K-th tick (and the last)."""
        return self.trace_decimate or 1

    def replace(self, **changes) -> "RunConfig":
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return RunConfig(**values)

    # -- loading (one-line errors for every bad file or name) --------------------------------------

    def load_dbc(self):
        """The DBC, checked for everything the rig needs before any run starts (one-line errors naming it)."""
        from hil.wire.dbc import load_dbc

        from hil.wire.faultspec import check_against_dbc

        db = load_dbc(self.dbc_file)
        check_rig_dbc(db)
        check_against_dbc(self.faults, db)
        self.secoc_key(db)      # a missing or malformed key is refused before any run starts
        return db

    def secoc_key(self, db):
        """The SecOC key (``key_file``, else ``$HIL_SECOC_KEY``), or None: the profile runs unauthenticated.

        A key for a DBC without authenticated messages is refused (one line), as is a malformed key.
        """
        from hil.wire.dbc import dbc_label
        from hil.wire.secoc import KEY_ENV, load_key, secoc_profile

        key = load_key(self.key_file)
        if key is not None and secoc_profile(db) is None:
            where = f"--key {self.key_file}" if self.key_file else f"${KEY_ENV}"
            raise HilError(f"{where}: {dbc_label(db)} declares no authenticated (SecOC) message")
        return key

    def secoc_state(self, db) -> str | None:
        """What the summary says of SecOC: None (the DBC has none), "authenticated" or "unauthenticated (no key)"."""
        from hil.wire.secoc import secoc_profile

        if secoc_profile(db) is None:
            return None
        return "authenticated (AES-128-CMAC)" if self.secoc_key(db) is not None else "unauthenticated (no key)"

    def make_codec(self, db, *, exact: bool = False):
        """A node's codec: the fast codec derived from the DBC, cantools' (``codec="reference"``), or the
        full-precision :class:`hil.wire.exact.ExactCodec` of an unquantised `hil sim` (``exact``)."""
        if exact:
            from hil.wire.exact import ExactCodec

            return ExactCodec(db)
        from hil.wire.codec import FrameCodec
        from hil.wire.secoc import SecOC, secoc_profile

        codec = FrameCodec(db, reference=self.codec == "reference")
        profile = secoc_profile(db)
        if profile is not None:
            codec.attach_secoc(SecOC(profile, self.secoc_key(db)))
        return codec

    def load_plant(self, db=None) -> "PlantSetup":
        """The plant's side: vehicle, scenario and run settings (never imports the controller)."""
        from hil.nodes.plant_side import RunSettings
        from hil.wire.signals import control_period_from_dbc
        from plant.params import DEFAULT_VEHICLE_FILE, ParameterError, load_vehicle
        from plant.road import parse_road
        from plant.scenarios import ScenarioError, get_scenario
        from plant.sensors import SlipNoise

        db = self.load_dbc() if db is None else db
        period = control_period_from_dbc(db)
        try:
            scenario = get_scenario(self.scenario, repeat=self.repeat, cycle_file=self.cycle_file)
            vehicle = load_vehicle(self.vehicle_file or DEFAULT_VEHICLE_FILE)
            parse_road(self.surface, tuple(vehicle.surfaces))
        except (ScenarioError, ParameterError) as exc:
            raise HilError(str(exc)) from None
        from hil.wire.faultspec import FaultPlan

        plan = FaultPlan.of(self.faults, self.faults_seed)
        if self.actuators == "lagged" and vehicle.actuators is None:
            raise HilError(f"--actuators lagged: the vehicle file {self.vehicle_file or DEFAULT_VEHICLE_FILE.name} "
                           "has no [actuators] section")
        settings = RunSettings(scenario, self.surface, self.seed, self.disturbance_nm,
                               SlipNoise(enabled=self.noise), period, plan.sensor_faults(), self.faults_seed,
                               estimation=self.estimation, actuators=self.actuators)
        return PlantSetup(vehicle, settings, db)

    def load_controller(self, db=None):
        """The ECU's side: the controller parameters (never imports the plant's integrator)."""
        from controller.params import DEFAULT_CONTROLLER_FILE, load_controller
        from hil.wire.signals import control_period_from_dbc
        from plant.params import ParameterError

        from hil.nodes.controllers import check_controller_spec, is_builtin

        db = self.load_dbc() if db is None else db
        # a user's controller (`law` = package.module:factory or a registered name) runs on the file's parameters
        builtin = self.law is None or is_builtin(self.law)
        spec = "" if builtin else check_controller_spec(self.law)
        try:
            params = load_controller(control_period_from_dbc(db), self.surface,
                                     self.controller_file or DEFAULT_CONTROLLER_FILE,
                                     law=self.law if builtin else None).with_estimation(self.estimation)
            params = params.with_sensor_noise(self.noise)
            if self.lag_fill or self.mismatch != "none":
                params = params.with_actuation(self.lag_fill, self.mismatch_spec)
        except ParameterError as exc:
            raise HilError(str(exc)) from None
        return dataclasses.replace(params, controller_spec=spec) if spec else params

    def load(self) -> "RunSetup":
        """Both sides, on one DBC."""
        db = self.load_dbc()
        controller = self.load_controller(db)
        plant = self.load_plant(db)
        return RunSetup(self, plant.vehicle, controller, plant.settings, db)

    def default_out_dir(self, kind: str, law: str) -> Path:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        law = "".join(c if c.isalnum() or c in "._" else "-" for c in law)   # module:factory -> module-factory
        surface = "".join(c if c.isalnum() or c in "._" else "-" for c in self.surface)   # dry:ice@20 -> dry-ice-20
        return Path("runs") / f"{kind}-{self.scenario}-{law}-{surface}-{stamp}"


def _faults_from_args(args) -> tuple[tuple, int | None]:
    """The faults of ``--faults FILE`` then every ``--fault SPEC``, and the schedule's seed."""
    from hil.wire.faultspec import load_schedule, parse_fault

    faults, seed = (), None
    if getattr(args, "faults", None):
        faults, seed = load_schedule(args.faults)
    return faults + tuple(parse_fault(text) for text in (getattr(args, "fault", None) or ())), seed


def check_rig_dbc(db) -> None:
    """Every message and signal the rig sends or reads is in ``db``, the periodic ones with a cycle time,
    and the protocol's value tables are there: a DBC lacking any of them is refused at start-up with
    one line naming the file, not half-way through a run."""
    from hil.wire.dbc import dbc_label
    from hil.wire.protocol import ProtocolConstants
    from hil.wire.signals import rig_messages

    label = dbc_label(db)
    rig = rig_messages(db)        # every signal the rig needs is carried by some message (else one line)
    messages = {message.name: message for message in db.messages}
    for name in (*rig.sensor, *rig.command):
        message = messages[name]
        if not message.cycle_time:
            role = ("its cycle time is the ECU's control period" if name in rig.command
                    else "the rig sends it periodically")
            raise HilError(f"{label}: CAN message {name} has GenMsgCycleTime {message.cycle_time or 0} ms; "
                           f"{role}, so it must be > 0")
    ProtocolConstants.from_dbc(db)


@dataclass(frozen=True)
class PlantSetup:
    vehicle: object      # plant.params.VehicleParams
    settings: object     # hil.nodes.plant_side.RunSettings
    db: object


@dataclass(frozen=True)
class RunSetup:
    config: RunConfig
    vehicle: object      # plant.params.VehicleParams
    controller: object   # controller.params.ControllerParams
    settings: object     # hil.nodes.plant_side.RunSettings
    db: object
