"""The options the scenario-running subcommands share, the output folder, and the end of a run.

Nothing heavy is imported at module level: `hil ecu` must not load the plant's scenarios (nor
`hil plant` the controller) just to build its parser.
"""
from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

from hil.errors import HilError

SURFACES = ("dry", "wet", "snow", "ice")   # the packaged vehicle file's road surfaces (help text)
CODEC_HELP = ("frame codec: 'fast' (derived from the DBC when it loads) or 'reference' (cantools' strict "
              "encode/decode and E2E, to cross-check the fast path); default fast")
# What a run writes into its folder; --force clears exactly these before a rerun (and, in the
# subfolders `hil compare` writes, RUN_SUBFOLDERS, the same files), nothing else.
RUN_FILES = ("bus.log", "bus.log.gz", "bus_*_#*.log", "bus_*_#*.log.gz", "bus.replayed.log", "trace.csv", "trace.csv.gz", "summary.json", "timing.json", "report.md",
             "ecu_trace.csv", "plant_trace.csv", "ecu_trace.csv.gz", "plant_trace.csv.gz", "ecu_stats.json", "plant_stats.json", "ecu_config.json", "ecu_reaction.csv",
             "plant_config.json", "ecu.stderr", "plant.stderr", "interrupted.txt", "failed.txt", "*.png")
RUN_SUBFOLDERS = ("proposed", "traditional", "abs", *SURFACES)   # <law>/ and <surface>/<law>/ of `hil compare`
# argparse takes "-1e9" for an option; numbers like these are values (so --disturbance -300 works as written)
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf$|^-nan$", re.IGNORECASE)


def add_parser(subparsers, name: str, **kwargs) -> argparse.ArgumentParser:
    """A subcommand parser that reads negative numbers (also -1e9, -inf) as option values, and
    reports a bad argument as one line ``hil: error: ...`` (exit 2), like every other user error."""
    parser = subparsers.add_parser(name, **kwargs)
    parser._negative_number_matcher = NEGATIVE_NUMBER
    one_line_errors(parser)
    return parser


def one_line_errors(parser: argparse.ArgumentParser) -> None:
    """argparse's errors as one stderr line (no usage block): ``hil: error: <what> (see `hil X --help`)``."""
    def error(message: str):
        parser.exit(2, f"hil: error: {' '.join(message.split())} (see `{parser.prog} --help`)\n")
    parser.error = error


def add_scenario_arguments(parser: argparse.ArgumentParser, *, with_controller: bool = True) -> None:
    from plant.scenarios import scenario_names

    parser.add_argument("scenario", help=f"scenario: {', '.join(scenario_names())}")
    if with_controller:
        add_controller_argument(parser)
    add_surface_argument(parser)
    parser.add_argument("--seed", type=int, default=1, help="seed of the slip-feedback noise, >= 0 (default 1)")
    parser.add_argument("--disturbance", type=float, default=0.0, metavar="NM",
                        help="unknown constant torque on each axle in the plant, positive = driving, "
                             "in [-5000, 5000] N*m (default 0)")
    parser.add_argument("--no-noise", action="store_true", help="switch off the 5 %% slip-feedback noise")
    parser.add_argument("--repeat", type=int, default=None, metavar="N",
                        help="drive a full cycle (us06-full, cycle) N times back to back; SOC and the "
                             "controller's state carry over (default 1)")
    parser.add_argument("--cycle", default=None, metavar="FILE.csv",
                        help="the scenario 'cycle': your own speed trace, header time_s,speed_<mph|kmh|mps>")
    add_estimation_argument(parser)
    if with_controller:
        add_ecu_jit_argument(parser)
    add_actuation_arguments(parser)
    parser.add_argument("--vehicle", default=None, metavar="TOML",
                        help="plant vehicle parameters (default: the packaged lyriq_awd.toml)")
    parser.add_argument("--controller-config", default=None, metavar="TOML",
                        help="controller parameters (default: the packaged brake_ecu.toml)")
    add_wire_arguments(parser)


CONTROLLER_HELP = ("the controller: a built-in law (proposed: reaching law scaled by 1/V; traditional: constant "
                   "gain), an entry point of the group brake_hil.controllers, or package.module:factory "
                   "(see controller/protocol.py); default: the controller file's law, proposed")


def add_controller_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default=None, metavar="NAME|MODULE:FACTORY", help=CONTROLLER_HELP)
def add_actuation_arguments(parser: argparse.ArgumentParser, *, plant: bool = True) -> None:
    """--actuators (the plant's), --lag-fill and --mismatch (the controller's); see docs/actuators-and-mismatch.md."""
    if plant:
        parser.add_argument("--actuators", choices=("ideal", "lagged"), default=None,
                            help="the plant's actuators: 'ideal' (default, the paper's: the torque asked is applied) "
                                 "or 'lagged' (friction brake dead time + lag + rate limit, motor lag; the vehicle "
                                 "file's [actuators])")
    parser.add_argument("--lag-fill", choices=("off", "on"), default=None,
                        help="'on': the ECU's motors fill the friction brakes' lag it predicts from its model's "
                             "[actuators] (default off)")
    parser.add_argument("--mismatch", default=None, metavar="KEY=+N%,...",
                        help="the controller's model differs from the plant's: mass, jw, rw, tyre_b, tyre_c, tyre_e, "
                             "eta_m, e.g. mass=+20%%,jw=-20%% (default none)")


def add_estimation_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--estimation", choices=("off", "on"), default=None,
                        help="'on': the ECU estimates the vehicle speed from wheel, motor and accelerometer "
                             "signals (IMU_Accel on the bus instead of the reference speed) and the road "
                             "(mu_max, lambda_opt) instead of being told the surface; 'off' (default): the "
                             "paper's reference speed and road")


def add_ecu_jit_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ecu-jit", choices=("off", "on"), default=None,
                        help="'on': the ECU's built-in law (paper mode) and the FD fast frame's plausibility run "
                             "compiled with numba, the same commands and verdicts bit for bit in less time; compiled "
                             "or loaded from numba's cache before the ECU starts (needs the 'fast' extra); 'off' "
                             "(default): the scalar Python step")


def add_surface_argument(parser: argparse.ArgumentParser, help_text: str = "road surface") -> None:
    parser.add_argument("--surface", default="dry", help=f"{help_text}: {', '.join(SURFACES)} (default dry); "
                        "or a mu-jump A:B@X (road A, then B from X m on, e.g. dry:ice@20) or a checkerboard A:B@X/L "
                        "(B and A alternating every L m from X m on)")


def add_wire_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dbc", default=None, metavar="FILE", help="the DBC: a file, or the packaged profile "
                        "classical (brake_hil.dbc, 2 ms, the default) or fd (brake_hil_fd.dbc, CAN FD, 1 ms)")
    parser.add_argument("--codec", choices=("fast", "reference"), default="fast", help=CODEC_HELP)
    parser.add_argument("--key", default=None, metavar="FILE",
                        help="SecOC key of an authenticated profile (dbc/brake_hil_fd.dbc): a file holding 128 bits "
                             "as 32 hex digits, whitespace ignored (default: $HIL_SECOC_KEY; neither: the run is "
                             "unauthenticated and its summary says so)")


FAULT_HELP = ("insert a fault, repeatable: KIND:TARGET:ARG[,KEY=VALUE...][@T0-T1]. Frame faults (TARGET a DBC "
              "message or *, ARG a probability per frame): drop, duplicate, reorder, corrupt[,bits=N], "
              "stuck[,counter=hold|advance], forge[,SIGNAL=VALUE|,scale=F], replay[,lag=100ms]; delay (ARG a time, "
              "5ms[,p=P]); babble (ARG a rate, 2000/s; with * random IDs/DLC/payloads). Sensor faults: "
              "sensor:wheel_speed_front|wheel_speed_rear|vehicle_speed|vehicle_accel|imu_accel:stuck|dropout|offset=X|scale=F|"
              "noise=SIGMA|drift=R (imu_accel: the IMU_Accel accelerometer, --estimation on only). Node faults (single-thread lockstep; in realtime over processes too, to the "
              "node's process: SIGKILL, SIGSTOP/SIGCONT): node:ecu:kill|restart|freeze=50ms@T, "
              "node:plant:freeze=50ms@T. @T0-T1 is a window of simulated time [s]. E.g. drop:*:0.1, "
              "delay:EBCM_MotorTorqueReq:5ms@0.5-1.0")


def add_fault_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fault", action="append", default=None, metavar="SPEC", help=FAULT_HELP)
    parser.add_argument("--faults", default=None, metavar="TOML",
                        help="a fault schedule: [[fault]] tables with kind, target, arg, options, window "
                             "(and an optional seed); see the README")
    parser.add_argument("--fault-seed", type=int, default=None, metavar="N",
                        help="seed of every fault (default: the schedule's seed, else --seed)")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    add_output_arguments(parser)
    add_trace_arguments(parser)
    parser.add_argument("--no-report", action="store_true", help="skip the figures and report.md")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="run folder (default runs/<kind>-<scenario>-<law>-<surface>-<time>); must be new or "
                             "empty unless --force")
    parser.add_argument("--force", action="store_true", help="reuse a non-empty --out: clear the files a run writes")


class OutDir:
    """The run folder: checked before any work starts; removed again if the run fails.

    ``prepare()`` refuses a path that is a file or under one, that cannot be created, or a folder
    holding anything (without ``force``; with it, the files a run writes are cleared and nothing
    else is touched). ``failed()`` removes what this run created (the folder, and the parents it had
    to create, e.g. ``runs/``); ``interrupted(reason)`` keeps the
    folder (every log flushed) and marks it with ``interrupted.txt``, which `hil report` reads.
    """

    def __init__(self, path: Path, *, force: bool = False):
        self.path = Path(path)
        self.force = force
        self.created = False
        self.created_root: Path | None = None

    def prepare(self) -> Path:
        path = self.path
        refuse_file_in_path(path)
        if path.is_dir() and any(path.iterdir()):
            if not self.force:
                raise HilError(f"--out {path}: not empty (choose a new folder, or --force to replace the run there)")
            try:
                clear_run_files(path)
            except OSError as exc:
                raise HilError(f"--out {path}: cannot clear the earlier run ({exc.strerror or exc})") from None
        if not path.exists():
            # the topmost folder this run creates (e.g. runs/ of runs/sim-...): failed() removes it
            self.created_root = next((parent for parent in reversed([path, *path.parents]) if not parent.exists()),
                                     path)
            try:
                path.mkdir(parents=True)
            except OSError as exc:
                self._remove_empty_parents()
                raise HilError(f"--out {path}: cannot create it ({exc.strerror or exc})") from None
            self.created = True
        probe = path / ".hil-write-test"
        try:
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            self.failed()
            raise HilError(f"--out {path}: not writable ({exc.strerror or exc})") from None
        return path

    def failed(self) -> None:
        """Remove what this run created (the folder and any parent it had to create)."""
        if self.created:
            self._remove_created()
        self.created = False

    def _remove_created(self) -> None:
        if self.created_root is not None:
            shutil.rmtree(self.created_root, ignore_errors=True)
            self.created_root = None

    def _remove_empty_parents(self) -> None:
        """After a failed mkdir: the (empty) parents it made before failing, up to ``created_root``."""
        root = self.created_root
        if root is None:
            return
        for folder in [self.path, *self.path.parents]:
            try:
                folder.rmdir()
            except OSError:
                pass
            if folder == root:
                break
        self.created_root = None

    def interrupted(self, reason: str) -> None:
        if self.path.is_dir():
            (self.path / "interrupted.txt").write_text(reason + "\n")


def refuse_file_in_path(path: Path) -> None:
    """A one-line error when ``--out path`` is a file, or lies under one."""
    for parent in [path, *path.parents]:
        if parent.exists() and not parent.is_dir():
            where = "exists and is not a directory" if parent == path else f"is under {parent}, which is a file"
            raise HilError(f"--out {path}: {where}")


def clear_run_files(folder: Path, *, depth: int = 2) -> None:
    """Delete the files a run writes in ``folder`` (and in `hil compare`'s subfolders); keep anything else."""
    for pattern in RUN_FILES:
        for item in folder.glob(pattern):
            if item.is_file() or item.is_symlink():
                item.unlink()
    if depth <= 0:
        return
    for name in RUN_SUBFOLDERS:
        sub = folder / name
        if sub.is_dir() and not sub.is_symlink():
            clear_run_files(sub, depth=depth - 1)
            if not any(sub.iterdir()):
                sub.rmdir()


def finish_run(result, out: Path, *, report: bool) -> None:
    """Write the run folder, print the summary table and build the report (unless asked not to)."""
    from hil.analysis.report import format_summary_table

    result.write(out)
    print(format_summary_table(result.summary))
    if report:
        print(f"report: {result.report()}")
    print(f"run folder: {out}")


def add_trace_arguments(parser) -> None:
    """--trace-decimate and --trace-format (`hil sim`, `hil run`, and the nodes a run starts)."""
    parser.add_argument("--trace-decimate", type=int, default=None, metavar="K",
                        help="write trace.csv as the run goes, every K-th control tick (and the last); the "
                             "summary still counts every tick. Full drive cycles always stream (default K 1)")
    parser.add_argument("--trace-format", choices=("csv", "gz"), default=None,
                        help="the streamed trace: trace.csv or trace.csv.gz (the same CSV, gzip-compressed as "
                             "it is written; zcat and pandas.read_csv read it); default gz for the full drive "
                             "cycles (us06-full, cycle), csv otherwise")


def progress_line(quiet: bool):
    from hil.run.progress import Progress

    return Progress(sys.stderr, enabled=not quiet and sys.stderr.isatty())
