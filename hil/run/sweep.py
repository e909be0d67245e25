"""`hil sweep`: plan the cases of a sweep spec, run them in chunks on dask.distributed, write the results.

The spec (TOML; `hil sweep --help` prints the format, :data:`SPEC_HELP`)::

    scenario = "emergency"          # a stop scenario (emergency, locked)
    quantize = false                # optional: every value through its DBC encoding (hil sim --quantize)
    [grid]                          # every combination; a list, or { range = [low, high], count = n }
    surface = ["dry", "ice"]
    controller = ["proposed", "traditional"]
    seed = [1, 2, 3]
    disturbance_nm = [0.0, -300.0]
    estimation = [false, true]      # also actuators = ["ideal", "lagged"], lag_fill = [false, true],
                                    # mismatch = ["none", "mass=+20%"] (the `hil sim` options)
    [monte_carlo]                   # optional: `cases` random draws, crossed with the grid
    cases = 1000
    seed = 7                        # case k's noise seed derives from this and k (unless the grid sets seed)
    mu_scale = { uniform = [0.8, 1.0] }
    mass_kg = { normal = [2650.0, 50.0] }

A grid's control_period_s (e.g. [0.001, 0.002, 0.005]) runs each case on the rig's DBC retimed to
that period (hil.wire.retime; written to DIR/dbc/ for `hil sim --dbc`); each batch holds one period.

Cases are numbered grid-major (case = grid_index * mc_cases + mc_index). Every parameter value of
every case is fixed by the spec alone (the Monte Carlo draws come from one generator seeded by
``monte_carlo.seed``, drawn in spec order before anything runs), so a case's result does not depend
on how the cases are split into chunks or which worker runs them; and the batch kernel computes
each vehicle independently of the others in its batch (tests/hil/run/test_sweep.py checks that
1 and 2 workers and two chunk sizes give the same results.csv).

Running: chunks of ``chunk_size`` cases are tasks on a ``dask.distributed`` Client: a LocalCluster
(one worker process per core, bound to 127.0.0.1) by default, or an existing scheduler's address.
No other code path differs. The batch kernel runs the built-in laws on a uniform road with the paper's
ECU and plant; a case with a user's controller, a road of pieces (``surface = "dry:ice@20"``) or any of
estimation / actuators / lag_fill / mismatch off its default runs on the scalar tick core (`hil sim`'s)
and its row is `hil sim`'s summary with the same options. Each finished chunk is written to ``chunks/`` at once, so a sweep
interrupted and run again into the same folder runs only the chunks it lacks.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hil.errors import HilError
from plant.params import ParameterError, read_toml

SPEC_HELP = __doc__.split("::", 1)[1].split("Cases are numbered")[0]

# parameter -> (kind, check, what a valid value is); kind: "str", "int", "bool", "float"
RUN_CONFIG_KEYS = ("surface", "controller", "seed", "noise", "disturbance_nm")
# the `hil sim` options the batch kernel does not hold (a case with any off its default runs on the scalar core)
OPTION_KEYS = {"estimation": False, "actuators": "ideal", "lag_fill": False, "mismatch": "none"}
OVERRIDE_KEYS = ("mu_scale", "initial_soc", "eta_mps2", "boundary_layer", "max_gain_per_tick", "mass_kg",
                 "wheel_inertia_kgm2", "initial_speed_mps")
PARAMETERS: dict[str, tuple[str, Callable[[object], bool], str]] = {
    "surface": ("str", lambda v: True, "a surface of the vehicle file, or a road of pieces A:B@X / A:B@X/L"),
    "controller": ("str", lambda v: _controller_resolves(v),
                   "a built-in law, an entry point of brake_hil.controllers or package.module:factory"),
    "seed": ("int", lambda v: 0 <= v < 2 ** 63, "an integer in 0..2^63-1"),
    "noise": ("bool", lambda v: True, "true or false"),
    "disturbance_nm": ("float", lambda v: -5000.0 <= v <= 5000.0, "an axle torque in [-5000, 5000] N*m"),
    "mu_scale": ("float", lambda v: 0.0 < v <= 2.0, "in (0, 2]"),
    "initial_soc": ("float", lambda v: 0.0 <= v <= 1.0, "in [0, 1]"),
    "eta_mps2": ("float", lambda v: v > 0.0, "> 0 m/s^2"),
    "boundary_layer": ("float", lambda v: v > 0.0, "> 0"),
    "max_gain_per_tick": ("float", lambda v: 0.0 < v <= 1.0, "in (0, 1]"),
    "mass_kg": ("float", lambda v: v > 0.0, "> 0 kg"),
    "wheel_inertia_kgm2": ("float", lambda v: v > 0.0, "> 0 kg*m^2"),
    "initial_speed_mps": ("float", lambda v: 0.0 < v <= 60.0, "in (0, 60] m/s"),
    "control_period_s": ("float", lambda v: _whole_ms(v), "a whole number of milliseconds in [0.001, 0.1] s"),
    "estimation": ("bool", lambda v: True, "true (the ECU estimates speed and road) or false (the paper's)"),
    "actuators": ("str", lambda v: v in ("ideal", "lagged"), "ideal or lagged"),
    "lag_fill": ("bool", lambda v: True, "true or false"),
    "mismatch": ("str", lambda v: _mismatch_parses(v), "none or KEY=+N%,... (keys mass, jw, rw, tyre_b, tyre_c, "
                                                        "tyre_e, eta_m)"),
}
TOP_KEYS = ("scenario", "quantize", "grid", "monte_carlo")
RESULT_FILES = ("results.csv", "sweep.json", "report.md")


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec: the scenario, the grid and the Monte Carlo part."""

    scenario: str
    quantize: bool
    grid: dict[str, list]             # parameter -> values (lists, ranges expanded)
    mc_cases: int                     # 0: no Monte Carlo part
    mc_seed: int
    mc_distributions: dict[str, dict]  # parameter -> {"uniform": [a, b]} | {"normal": [mean, std]}
    source: dict                       # the TOML as read

    @property
    def varied(self) -> list[str]:
        """The parameters that take more than one value, in spec order."""
        names = [name for name, values in self.grid.items() if len(values) > 1]
        names += [name for name in self.mc_distributions if name not in names]
        if self.mc_cases and "seed" not in self.grid and "seed" not in names:
            names.append("seed")
        return names

    @property
    def case_count(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * max(self.mc_cases, 1)

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.source, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_spec(path: Path | str) -> SweepSpec:
    """Read and check a spec file; HilError (one line naming the key) on anything wrong."""
    path = Path(path)
    try:
        data = read_toml(path)
    except ParameterError as exc:
        raise HilError(str(exc)) from None
    try:
        return parse_spec(data)
    except HilError as exc:
        raise HilError(f"{path}: {exc}") from None


def parse_spec(data: dict) -> SweepSpec:
    for key in data:
        if key not in TOP_KEYS:
            raise HilError(f"{key}: unknown key (known: {', '.join(TOP_KEYS)})")
    scenario = data.get("scenario")
    if scenario is None:
        raise HilError("scenario: missing key")
    if scenario not in ("emergency", "locked"):
        raise HilError(f"scenario: {scenario!r} has no batch form (known: emergency, locked)")
    quantize = data.get("quantize", False)
    if not isinstance(quantize, bool):
        raise HilError(f"quantize: must be true or false, got {quantize!r}")
    grid_table = data.get("grid", {})
    if not isinstance(grid_table, dict):
        raise HilError("grid: must be a table")
    grid = {name: _grid_values(name, value) for name, value in grid_table.items()}
    mc = data.get("monte_carlo", {})
    if not isinstance(mc, dict):
        raise HilError("monte_carlo: must be a table")
    mc_cases, mc_seed, distributions = 0, 0, {}
    if mc:
        mc_cases = mc.get("cases")
        if isinstance(mc_cases, bool) or not isinstance(mc_cases, int) or mc_cases < 1:
            raise HilError(f"monte_carlo.cases: must be a positive integer, got {mc_cases!r}")
        mc_seed = mc.get("seed")
        if isinstance(mc_seed, bool) or not isinstance(mc_seed, int) or not 0 <= mc_seed < 2 ** 63:
            raise HilError(f"monte_carlo.seed: must be an integer in 0..2^63-1, got {mc_seed!r}")
        for name, value in mc.items():
            if name in ("cases", "seed"):
                continue
            distributions[name] = _distribution(name, value)
            if name in grid:
                raise HilError(f"monte_carlo.{name}: also in [grid]; a parameter is either swept or drawn")
    if not grid and not mc_cases:
        raise HilError("grid: empty, and no monte_carlo: nothing to sweep")
    return SweepSpec(scenario, quantize, grid, mc_cases, mc_seed, distributions, data)


def _accepted_by(check: Callable[[object], object], value, errors=HilError) -> bool:
    """True when ``check(value)`` raises none of ``errors`` (default HilError: the module's own one-line
    validators)."""
    try:
        check(value)
    except errors:
        return False
    return True


def _whole_ms(value: float) -> bool:
    from hil.wire.retime import period_ms

    return _accepted_by(period_ms, value)


def _mismatch_parses(text: str) -> bool:
    from plant.mismatch import parse_mismatch

    return _accepted_by(parse_mismatch, text, ParameterError)


def _options(case: dict) -> dict:
    """The case's `hil sim` options beyond the batch kernel's (:data:`OPTION_KEYS`), defaults filled in."""
    return {key: case.get(key, default) for key, default in OPTION_KEYS.items()}


def _controller_resolves(spec: str) -> bool:
    from hil.nodes.controllers import resolve_controller

    return _accepted_by(resolve_controller, spec)


def _check_value(where: str, name: str, value):
    kind, check, what = PARAMETERS[name]
    if kind == "str":
        ok = isinstance(value, str)
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "bool":
        ok = isinstance(value, bool)
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    if not ok or not check(value):
        raise HilError(f"{where}: {value!r} is impossible (must be {what})")
    return value


def _grid_values(name: str, value) -> list:
    where = f"grid.{name}"
    if name not in PARAMETERS:
        raise HilError(f"{where}: unknown parameter (known: {', '.join(PARAMETERS)})")
    if isinstance(value, dict):
        if set(value) != {"range", "count"}:
            raise HilError(f"{where}: a range is {{ range = [low, high], count = n }}, got keys {sorted(value)}")
        bounds, count = value["range"], value["count"]
        if PARAMETERS[name][0] != "float":
            raise HilError(f"{where}: a range needs a numeric parameter")
        if (not isinstance(bounds, list) or len(bounds) != 2
                or not all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)):
            raise HilError(f"{where}.range: must be [low, high]")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise HilError(f"{where}.count: must be a positive integer, got {count!r}")
        value = [float(v) for v in np.linspace(float(bounds[0]), float(bounds[1]), count)]
    if not isinstance(value, list) or not value:
        raise HilError(f"{where}: must be a non-empty list or a range")
    values = [_check_value(where, name, v) for v in value]
    if len(set(values)) != len(values):
        raise HilError(f"{where}: repeats a value")
    return values


def _distribution(name: str, value) -> dict:
    where = f"monte_carlo.{name}"
    if name not in PARAMETERS:
        raise HilError(f"{where}: unknown parameter (known: {', '.join(PARAMETERS)}, cases, seed)")
    if PARAMETERS[name][0] != "float":
        raise HilError(f"{where}: only numeric parameters can be drawn")
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in ("uniform", "normal"):
        raise HilError(f"{where}: must be {{ uniform = [low, high] }} or {{ normal = [mean, std] }}")
    kind, args = next(iter(value.items()))
    if (not isinstance(args, list) or len(args) != 2
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args)):
        raise HilError(f"{where}.{kind}: must be two numbers")
    if kind == "uniform" and not args[0] <= args[1]:
        raise HilError(f"{where}.uniform: low {args[0]} exceeds high {args[1]}")
    if kind == "normal" and not args[1] >= 0:
        raise HilError(f"{where}.normal: std {args[1]} is negative")
    return {kind: [float(a) for a in args]}


# --- planning ------------------------------------------------------------------------------------


def plan_cases(spec: SweepSpec) -> list[dict]:
    """Every case's parameters ({parameter: value}), numbered grid-major; checks every drawn value."""
    draws: dict[str, np.ndarray] = {}
    seeds: list[int] = []
    if spec.mc_cases:
        rng = np.random.default_rng(spec.mc_seed)
        for name, dist in spec.mc_distributions.items():
            (kind, (a, b)), = dist.items()
            draws[name] = rng.uniform(a, b, spec.mc_cases) if kind == "uniform" else rng.normal(a, b, spec.mc_cases)
            for k, value in enumerate(draws[name]):
                _check_value(f"monte_carlo.{name} (draw {k})", name, float(value))
        seeds = [case_seed(spec.mc_seed, k) for k in range(spec.mc_cases)]
    names = list(spec.grid)
    cases = []
    for combo in itertools.product(*(spec.grid[n] for n in names)):
        base = dict(zip(names, combo))
        if not spec.mc_cases:
            cases.append(base)
            continue
        for k in range(spec.mc_cases):
            case = dict(base)
            for name, values in draws.items():
                case[name] = float(values[k])
            if "seed" not in case:
                case["seed"] = seeds[k]
            cases.append(case)
    return cases


def case_seed(mc_seed: int, k: int) -> int:
    """The noise seed of Monte Carlo case k: from numpy's SeedSequence of (seed, k), in 0..2^63-1."""
    return int(np.random.SeedSequence((mc_seed, k)).generate_state(1, np.uint64)[0] >> np.uint64(1))


def check_cases(spec: SweepSpec, cases: list[dict]) -> None:
    """Load every distinct (surface, controller, control period) once: unknown surfaces fail here, before
    anything runs."""
    from hil.run.config import RunConfig

    for surface, law, period in sorted({(c.get("surface", "dry"), c.get("controller"), c.get("control_period_s"))
                                        for c in cases}, key=str):
        try:
            RunConfig(spec.scenario, law=law, surface=surface, dbc_file=_period_dbc(period)).load()
        except HilError as exc:
            raise HilError(f"grid.surface: {exc}") from None
    for options in sorted({tuple(_options(c).items()) for c in cases}, key=str):
        changed = [key for key, value in options if value != OPTION_KEYS[key]]
        if changed:
            try:
                RunConfig(spec.scenario, **dict(options)).load()
            except HilError as exc:
                raise HilError(f"grid.{changed[0]}: {exc}") from None


def _period_dbc(control_period_s: float | None) -> str | None:
    """The DBC of a case's control period: the rig's own (None) or the rig's retimed (hil.wire.retime)."""
    if control_period_s is None:
        return None
    from hil.wire.retime import retimed_dbc_file

    return str(retimed_dbc_file(control_period_s))


# --- one chunk (runs on a dask worker) -----------------------------------------------------------

_BASE_SETUPS: dict = {}


def _base_setup(scenario: str, surface: str, law: str | None, quantize: bool, control_period_s: float | None = None,
                options: dict | None = None):
    from hil.run.config import RunConfig

    key = (scenario, surface, law, quantize, control_period_s, tuple(sorted(options.items())))
    if key not in _BASE_SETUPS:
        _BASE_SETUPS[key] = RunConfig(scenario, law=law, surface=surface, quantize=quantize,
                                      dbc_file=_period_dbc(control_period_s), **options).load()
    return _BASE_SETUPS[key]


def case_run_setup(scenario: str, quantize: bool, case: dict):
    """The :class:`RunSetup` of one case: what `hil sim` (and the batch) runs for it."""
    import dataclasses

    from hil.run.batch import Overrides, case_setup

    base = _base_setup(scenario, case.get("surface", "dry"), case.get("controller"), quantize,
                       case.get("control_period_s"), _options(case))
    config = base.config.replace(seed=case.get("seed", base.config.seed), noise=case.get("noise", True),
                                 disturbance_nm=case.get("disturbance_nm", 0.0))
    settings = dataclasses.replace(base.settings, seed=config.seed, disturbance_nm=config.disturbance_nm,
                                   noise=dataclasses.replace(base.settings.noise, enabled=config.noise))
    setup = dataclasses.replace(base, config=config, settings=settings)
    return case_setup(setup, Overrides(**{k: case[k] for k in OVERRIDE_KEYS if k in case}))


def run_chunk(scenario: str, quantize: bool, first: int, cases: list[dict], kernel: str = "auto") -> dict:
    """Run one chunk of cases as one batch on ``kernel`` (hil.run.batch.choose_kernel); its rows (case
    parameters + metrics) and its CPU time."""
    from hil.run.batch import simulate_batch

    from hil.nodes.controllers import is_builtin

    started = time.process_time()
    setups = [case_run_setup(scenario, quantize, case) for case in cases]
    # the batch kernel holds the built-in laws on a uniform road with the paper's ECU and plant; a user's
    # controller, a road of pieces and the options of OPTION_KEYS run through the scalar tick core (`hil sim`),
    # whose metrics the batch equals (tests/hil/run/test_batch.py)
    batched = [i for i, case in enumerate(cases) if is_builtin(case.get("controller") or "proposed")
               and _options(case) == OPTION_KEYS and _uniform_road(setups[i])]
    summaries: list = [None] * len(cases)
    # one batch per control period (a batch shares its period; the cases' order is kept)
    for period in sorted({setups[i].settings.control_period_s for i in batched}):
        group = [i for i in batched if setups[i].settings.control_period_s == period]
        for i, summary in zip(group, simulate_batch([setups[i] for i in group], quantize=quantize, kernel=kernel)):
            summaries[i] = summary
    for i in sorted(set(range(len(cases))) - set(batched)):
        summaries[i] = _scalar_summary(setups[i], quantize)
    rows = []
    for offset, (case, summary) in enumerate(zip(cases, summaries)):
        row = {"case": first + offset, **case}
        row.update(summary)
        rows.append(row)
    return {"first": first, "rows": rows, "cpu_s": time.process_time() - started}


def _uniform_road(setup) -> bool:
    from plant.road import parse_road

    return parse_road(setup.settings.surface_name, tuple(setup.vehicle.surfaces)).uniform


def _scalar_summary(setup, quantize: bool) -> dict:
    """One case on the scalar tick core: `hil sim`'s summary figures (run_summary without the run's
    description): the metrics simulate_batch gives for a built-in law, plus those of the options (the speed
    and road estimates, the actuation, the recovery after a road change)."""
    from hil.run.metadata import run_metadata, run_summary
    from hil.run.sim import run_cores

    run = run_cores(setup, exact=not quantize)
    described = set(run_metadata(setup)) | set(OPTION_KEYS)
    summary = {key: value for key, value in run_summary(setup, run.trace).items() if key not in described}
    summary["simulated_s"] = float(len(run.trace["time_s"]) * setup.controller.control_period_s)
    return summary


# --- the whole sweep ------------------------------------------------------------------------------


def make_client(scheduler: str | None, workers: int | None):
    """A dask.distributed Client: of ``scheduler`` (an existing cluster), or of a LocalCluster on 127.0.0.1
    with ``workers`` worker processes (default: one per core), one thread each."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise HilError("hil sweep needs dask.distributed: pip install 'brake-hil[sweep]'") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise HilError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    count = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=40)
    return Client(cluster)


def chunk_file(out: Path, first: int) -> Path:
    return out / "chunks" / f"cases-{first:07d}.json"


def run_sweep(spec: SweepSpec, cases: list[dict], out: Path, *, chunk_size: int, scheduler: str | None,
              workers: int | None, on_progress: Callable[[int, int], None] | None = None,
              kernel: str = "auto", on_kernel: Callable[[str], None] | None = None) -> "SweepResult":
    """Run the chunks ``out/chunks`` lacks, then write results.csv, sweep.json, the figures and report.md.

    ``kernel`` (auto, numba, numpy) is resolved here, once (:func:`hil.run.batch.choose_kernel`: numba where
    it imports, else numpy, said through ``on_kernel``), and every chunk runs on that one: the two kernels
    give the same results, and the cluster's workers need what the client chose. Returns the
    :class:`SweepResult` (its ``record`` is sweep.json)."""
    from hil.run.batch import choose_kernel

    kernel, kernel_note = choose_kernel(kernel)
    if on_kernel:
        on_kernel(kernel_note)
    from distributed import as_completed

    from hil.analysis.sweep import write_sweep_outputs
    from hil.run.metadata import versions

    started_wall, started_cpu = time.perf_counter(), time.process_time()
    (out / "chunks").mkdir(exist_ok=True)
    firsts = list(range(0, len(cases), chunk_size))
    todo = [first for first in firsts if not chunk_file(out, first).exists()]
    done_count = len(cases) - sum(len(cases[f:f + chunk_size]) for f in todo)
    worker_cpu = sum(json.loads(chunk_file(out, f).read_text())["cpu_s"] for f in firsts if f not in todo)
    if on_progress:
        on_progress(done_count, len(cases))
    if todo:
        client = make_client(scheduler, workers)
        try:
            futures = [client.submit(run_chunk, spec.scenario, spec.quantize, first, cases[first:first + chunk_size],
                                     kernel, pure=False, key=f"hil-sweep-{spec.digest()}-{first}") for first in todo]
            for future in as_completed(futures):
                chunk = future.result()
                target = chunk_file(out, chunk["first"])
                temporary = target.with_suffix(".tmp")
                temporary.write_text(json.dumps(chunk))
                temporary.replace(target)
                worker_cpu += chunk["cpu_s"]
                done_count += len(chunk["rows"])
                if on_progress:
                    on_progress(done_count, len(cases))
        finally:
            _close(client)
    rows = []
    for first in firsts:
        rows.extend(json.loads(chunk_file(out, first).read_text())["rows"])
    from hil.wire.retime import retimed_dbc_file

    for period in sorted({case["control_period_s"] for case in cases if "control_period_s" in case}):
        retimed_dbc_file(period, folder=out / "dbc")    # what `hil sim --dbc` runs for these cases
    record = {
        "spec": spec.source,
        "versions": {**versions(), **_dask_versions()},
        "cases": len(cases),
        "chunk_size": chunk_size,
        "chunks": len(firsts),
        "scheduler": scheduler or "LocalCluster",
        "workers": workers or (os.cpu_count() if scheduler is None else None),
        "wall_s": None,
        "cpu_s": None,
        "simulated_vehicle_s": float(sum(row["simulated_s"] for row in rows)),
        "varied": spec.varied,
        "kernel": kernel,
        "kernel_note": kernel_note,
    }
    record["wall_s"] = time.perf_counter() - started_wall
    record["cpu_s"] = worker_cpu + (time.process_time() - started_cpu)
    return SweepResult(spec, rows, write_sweep_outputs(out, spec, rows, record), out)


@dataclass
class SweepResult:
    """A sweep's cases and what it measured, with ``.plot()`` and ``.report()`` (like :class:`RunResult`)::

        result = run_sweep(spec, plan_cases(spec), Path("runs/cal"), chunk_size=96, scheduler=None, workers=None)
        result.calibration                       # the best (x, y) cell and its worst-case ratio
        result.worst_ratio()                     # (x values, y values, worst ratio table)
        result.plot("figures/")                  # the PNG figures only
        result.report()                          # the sweep folder: results.csv, sweep.json, figures, report.md
        SweepResult.load("runs/cal")             # a finished sweep folder, read back
    """

    spec: SweepSpec
    rows: list[dict]        # one per case: "case", its parameters, summarize()'s metrics, simulated_s
    record: dict            # sweep.json: the spec, versions, kernel, cases, wall_s, cpu_s, simulated_vehicle_s, ...
    out_dir: Path | None = None

    @property
    def calibration(self) -> dict | None:
        from hil.analysis.sweep import best_cell

        return best_cell(self.spec, self.rows)

    def worst_ratio(self):
        """(x values, y values, worst stopping-distance ratio [len(y), len(x)]) over the first two varied
        grid parameters (worst case over all the others), or None when fewer than two vary."""
        from hil.analysis.sweep import worst_ratio_table

        return worst_ratio_table(self.spec, self.rows)

    def plot(self, out_dir: Path | str | None = None) -> list[Path]:
        """Draw the figures the varied parameters call for into ``out_dir`` (default: the sweep folder)."""
        from hil.analysis.sweep import write_figures

        folder = Path(out_dir) if out_dir is not None else self.out_dir
        if folder is None:
            raise ValueError("SweepResult.plot() needs an out_dir")
        folder.mkdir(parents=True, exist_ok=True)
        return [folder / name for name in write_figures(folder, self.spec, sorted(self.rows, key=lambda r: r["case"]))]

    def report(self, out_dir: Path | str | None = None) -> Path:
        """Write results.csv, sweep.json, the figures and report.md into ``out_dir`` (default: the sweep folder);
        returns report.md."""
        from hil.analysis.sweep import write_sweep_outputs

        folder = Path(out_dir) if out_dir is not None else self.out_dir
        if folder is None:
            raise ValueError("SweepResult.report() needs an out_dir")
        folder.mkdir(parents=True, exist_ok=True)
        self.record = write_sweep_outputs(folder, self.spec, self.rows, self.record)
        self.out_dir = folder
        return folder / "report.md"

    @classmethod
    def load(cls, folder: Path | str) -> "SweepResult":
        """A finished sweep folder (its sweep.json and chunks/) read back."""
        folder = Path(folder)
        try:
            record = json.loads((folder / "sweep.json").read_text())
        except (OSError, ValueError) as exc:
            raise HilError(f"{folder}: no finished sweep there ({exc})") from None
        rows = []
        for path in sorted((folder / "chunks").glob("cases-*.json")):
            rows.extend(json.loads(path.read_text())["rows"])
        if len(rows) != record["cases"]:
            raise HilError(f"{folder}: {len(rows)} of {record['cases']} cases in chunks/")
        return cls(parse_spec(record["spec"]), sorted(rows, key=lambda row: row["case"]), record, folder)


def _close(client) -> None:
    """Close the Client (and a LocalCluster it made) without waiting long for busy workers: a worker
    process whose parent has gone exits by itself (dask's nanny watches its parent)."""
    cluster = getattr(client, "cluster", None)
    for closing in (client.close, getattr(cluster, "close", None)):
        if closing is None:
            continue
        try:
            closing(timeout=5)
        except Exception:   # a timeout, or a connection already gone: nothing left to save
            pass


def _dask_versions() -> dict:
    from importlib import metadata

    found = {}
    for package in ("dask", "distributed"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def plan_file_matches(out: Path, spec: SweepSpec, chunk_size: int) -> bool | None:
    """None: no earlier plan in ``out``; True/False: its plan is / is not this spec with this chunk size."""
    plan = out / "chunks" / "plan.json"
    if not plan.exists():
        return None
    try:
        earlier = json.loads(plan.read_text())
    except (OSError, ValueError):
        return False
    return earlier == {"digest": spec.digest(), "chunk_size": chunk_size}


def write_plan(out: Path, spec: SweepSpec, chunk_size: int) -> None:
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    (out / "chunks" / "plan.json").write_text(json.dumps({"digest": spec.digest(), "chunk_size": chunk_size}))
