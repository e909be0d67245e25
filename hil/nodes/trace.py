"""The per-tick trace contract: the columns of ``trace.csv`` and a node's own CSV log.

The trace columns are the contract between the run loops (`hil sim`, `hil run`), the summary
metrics and the report. All values are SI; slips are dimensionless, pedals are 0..1, SOC is 0..1.
A row describes one instant t_k (see :mod:`hil.nodes.tick` for the order within a tick).
"""
from __future__ import annotations

import codecs
import csv
import gzip
import zlib
from pathlib import Path

TRACE_FORMATS = {"csv": ".csv", "gz": ".csv.gz"}   # --trace-format -> the suffix of every trace file
GZIP_LEVEL = 1   # zlib level 1: ~4 us per 35-column row, 2.7x smaller than the text (level 6: ~18 us, 3.0x)


def open_trace_file(path: Path, mode: str = "r"):
    """A trace file opened as text for the csv module: gzip-compressed when its name ends ``.gz``
    (written as it goes, one gzip stream: ``zcat``, ``pandas.read_csv`` and ``numpy.loadtxt`` read it)."""
    path = Path(path)
    if path.name.endswith(".gz"):
        return gzip.open(path, mode + "t", newline="", compresslevel=GZIP_LEVEL)
    return open(path, mode, newline="")


class TraceLines:
    """The lines of a trace file (with their ends, for the csv module), read as they stream; of a .gz one,
    every line its stream holds up to where a kill may have cut it. ``cut`` is True once the lines are read
    if the file ended before its gzip end-of-stream marker (or in garbage): its writer was killed.

    The one reader of node traces that a kill may have cut (``hil.run.runlog.read_node_trace``,
    ``hil.run.tracestream.node_rows``, the restarted ECU's append): a file of several gzip members reads as one
    text, and a cut is a flag, not an exception in the middle of a csv loop.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.cut = False

    def __iter__(self):
        if not self.path.name.endswith(".gz"):
            with open(self.path, newline="") as handle:
                yield from handle
            return
        inflate, rest = zlib.decompressobj(wbits=31), ""   # wbits 31: gzip's framing
        decode = codecs.getincrementaldecoder("utf-8")(errors="replace").decode
        with open(self.path, "rb") as handle:
            while chunk := handle.read(1 << 16):
                try:
                    text = inflate.decompress(chunk)
                    while inflate.eof and inflate.unused_data:   # a further gzip member
                        chunk, inflate = inflate.unused_data, zlib.decompressobj(wbits=31)
                        text += inflate.decompress(chunk)
                except zlib.error:
                    self.cut = True   # garbage where the kill cut it
                    break
                lines = (rest + decode(text)).split("\n")
                rest = lines.pop()
                for line in lines:
                    yield line + "\n"
        if not inflate.eof:
            self.cut = True
        if rest:
            yield rest

TRACE_COLUMNS: tuple[str, ...] = (
    "time_s",                    # simulated time at the start of the control tick [s]
    "speed_mps",                 # vehicle speed V [m/s]
    "omega_front_radps",         # front axle speed [rad/s]
    "omega_rear_radps",          # rear axle speed [rad/s]
    "slip_front",                # true slip, Eq. 7 [-]
    "slip_rear",
    "slip_meas_front",           # slip the controller saw (with sensor noise) [-]
    "slip_meas_rear",
    "slip_ref_front",            # lambda_ref, Eq. 13-15 [-] (0 when not braking)
    "slip_ref_rear",
    "sliding_front",             # sliding variable S = lambda_ref - lambda_meas, Eq. 16 [-]
    "sliding_rear",
    "u_smc_x_front_nm",          # state-dependent term, Eq. 21 [N*m at the axle]
    "u_smc_x_rear_nm",
    "u_smc_s_front_nm",          # sliding-variable term, Eq. 22 [N*m at the axle]
    "u_smc_s_rear_nm",
    "torque_net_front_nm",       # requested net axle torque tau_n [N*m]
    "torque_net_rear_nm",
    "torque_motor_front_nm",     # motor shaft torque command tau_m [N*m] (x gear = at the axle)
    "torque_motor_rear_nm",
    "torque_friction_front_nm",  # friction brake torque command tau_b [N*m] (>= 0)
    "torque_friction_rear_nm",
    "brake_pedal",               # u_b [0..1]
    "accel_pedal",               # accelerator pedal [0..1]
    "speed_ref_mps",             # driver's target speed [m/s] (NaN when the scenario has none)
    "soc",                       # battery state of charge zeta [0..1]
    "battery_voltage_v",         # V_b, Eq. 10 [V]
    "battery_current_a",         # i_batt, Eq. 9 [A] (negative = charging)
    "friction_power_w",          # power dissipated by the friction brakes [W] (>= 0)
    "distance_m",                # distance travelled [m]
    "mode",                      # controller mode code (see controller.brake_controller.Mode)
    "accel_meas_mps2",           # accelerometer reading sent in IMU_Accel [m/s^2] (NaN without --estimation on)
    "speed_est_mps",             # the vehicle speed the controller used: estimated with --estimation on, else
                                 # the received reference speed [m/s]
    "accel_bias_est_mps2",       # the estimator's accelerometer offset [m/s^2] (NaN without --estimation on)
    "speed_probe",               # 1 while the estimator releases the rear axle to re-measure V, else 0
    "mu_max_road",               # the true road under the car (the plant's piece): its mu_max [-]
    "slip_opt_road",             # ... and its lambda_opt (> 0; braking uses -lambda_opt) [-]
    "mu_max_est",                # the mu_max the controller assumed: estimated with --estimation on, else told [-]
    "slip_opt_est",              # ... and its lambda_opt (> 0) [-]
    "torque_motor_front_applied_nm",     # motor shaft torque the actuator applies, mean over the tick [N*m]
    "torque_motor_rear_applied_nm",      # (= the command with ideal actuators; --actuators lagged: plant.actuators)
    "torque_friction_front_applied_nm",  # friction axle torque the brake applies, mean over the tick [N*m]
    "torque_friction_rear_applied_nm",
)


class NodeTrace:
    """A node's own per-tick CSV log (``ecu_trace.csv``, ``plant_trace.csv``, or ``.csv.gz``); None path = no file.

    ``every`` = K of ``--trace-decimate``: only rows whose ``tick`` is a multiple of K are written,
    and the node's last row (kept, one row, and written at :meth:`close`), so both nodes keep the
    same ticks and the lockstep merge still joins them tick by tick."""

    def __init__(self, path: Path | None, header: tuple[str, ...], every: int = 1):
        self._file = open_trace_file(path, "w") if path else None
        self._writer = csv.writer(self._file) if self._file else None
        self._every = every
        self._tick_index = header.index("tick") if every > 1 and "tick" in header else None
        self._skipped = None    # the last row not written (decimation), written at close
        if self._writer:
            self._writer.writerow(header)

    @property
    def enabled(self) -> bool:
        return self._writer is not None

    def write(self, row: list) -> None:
        if self._writer:
            if self._tick_index is not None and int(row[self._tick_index]) % self._every:
                self._skipped = row
                return
            self._skipped = None
            self._writer.writerow(row)

    def close(self) -> None:
        """Write the last row if decimation skipped it; flush and close (idempotent): called on every
        way out of a node's loop."""
        if self._file:
            if self._skipped is not None:
                self._writer.writerow(self._skipped)
                self._skipped = None
            self._file.flush()
            self._file.close()
            self._file = None
            self._writer = None
