"""`hil sweep`: spec errors, outputs, determinism across workers and chunk sizes, resume."""
from __future__ import annotations

import csv
import json
import math

import pytest

from sweep_testkit import SMALL_SPEC, hil_sweep


def _snapshot(root):
    return {str(path.relative_to(root)) for path in root.rglob("*")}


@pytest.mark.parametrize("spec, key", [
    ('scenario = "emergency"\nspeed = 3\n[grid]\nseed = [1]\n', "speed: unknown key"),
    ('[grid]\nseed = [1]\n', "scenario: missing key"),
    ('scenario = "us06"\n[grid]\nseed = [1]\n', "scenario: 'us06' has no batch form"),
    ('scenario = "emergency"\n[grid]\nfriction = [1.0]\n', "grid.friction: unknown parameter"),
    ('scenario = "emergency"\n[grid]\nmu_scale = [-1.0]\n', "grid.mu_scale: -1.0 is impossible"),
    ('scenario = "emergency"\n[grid]\ncontroller = ["pid"]\n', "grid.controller: 'pid' is impossible"),
    ('scenario = "emergency"\n[grid]\nsurface = ["gravel"]\n', "unknown surface 'gravel'"),
    ('scenario = "emergency"\n[grid]\neta_mps2 = { range = [1.0, 5.0] }\n', "grid.eta_mps2: a range is"),
    ('scenario = "emergency"\n[monte_carlo]\ncases = 0\nseed = 1\n', "monte_carlo.cases: must be a positive"),
    ('scenario = "emergency"\n[monte_carlo]\ncases = 2\nseed = 1\nmass_kg = { normal = [2600.0, -1.0] }\n',
     "monte_carlo.mass_kg.normal: std -1.0 is negative"),
    ('scenario = "emergency"\n[monte_carlo]\ncases = 50\nseed = 1\ninitial_soc = { normal = [0.9, 0.5] }\n',
     "monte_carlo.initial_soc (draw"),
    ('scenario = "emergency"\n[grid\n', "not a TOML file"),
    ('scenario = "emergency"\n[grid]\ncontrol_period_s = [0.002, 0.0025]\n',
     "grid.control_period_s: 0.0025 is impossible (must be a whole number of milliseconds"),
    ('scenario = "emergency"\n[grid]\nactuators = ["slow"]\n', "grid.actuators: 'slow' is impossible (must be ideal or"),
    ('scenario = "emergency"\n[grid]\nmismatch = ["mass=+x%"]\n', "grid.mismatch: 'mass=+x%' is impossible"),
    ('scenario = "emergency"\n[grid]\nestimation = ["on"]\n', "grid.estimation: 'on' is impossible (must be true"),
    ('scenario = "emergency"\n[grid]\nlag_fill = [1]\n', "grid.lag_fill: 1 is impossible"),
])
def test_a_bad_spec_is_one_line_naming_the_key_and_leaves_nothing(tmp_path, spec, key):
    (tmp_path / "spec.toml").write_text(spec)
    before = _snapshot(tmp_path)
    result = hil_sweep(tmp_path, "spec.toml", "--out", "out", "--quiet")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: spec.toml: ") and key in lines[0], result.stderr
    assert _snapshot(tmp_path) == before


def test_help_documents_the_spec_format(tmp_path):
    result = hil_sweep(tmp_path, "--help")
    assert result.returncode == 0
    for text in ("[grid]", "[monte_carlo]", "uniform", "normal", "range", "count", "--scheduler", "--workers",
                 "eta_mps2", "boundary_layer"):
        assert text in result.stdout, text


def test_results_do_not_depend_on_workers_or_chunks_and_a_sweep_resumes(tmp_path):
    from hil.analysis.metrics import summarize
    from hil.run.batchsummary import metric_inputs
    from hil.run.sim import simulate
    from hil.run.sweep import case_run_setup

    (tmp_path / "spec.toml").write_text(SMALL_SPEC)
    runs = {"one-worker": ("--workers", "1", "--chunk-size", "3"), "two-workers": ("--workers", "2", "--chunk-size", "3"),
            "one-chunk": ("--workers", "2", "--chunk-size", "8")}
    texts = {}
    for name, options in runs.items():
        result = hil_sweep(tmp_path, "spec.toml", "--out", name, "--quiet", *options)
        assert result.returncode == 0, result.stderr
        texts[name] = (tmp_path / name / "results.csv").read_text()
    assert texts["one-worker"] == texts["two-workers"] == texts["one-chunk"]

    folder = tmp_path / "two-workers"
    rows = list(csv.DictReader(texts["two-workers"].splitlines()))
    assert len(rows) == 8 and [int(row["case"]) for row in rows] == list(range(8))
    for column in ("surface", "controller", "mu_scale", "seed", "stopped", "stopping_distance_m",
                   "ideal_stopping_distance_m", "distance_ratio", "max_abs_slip_error", "time_unstable_s",
                   "recovery_time_s", "regen_energy_j", "friction_energy_j"):
        assert column in rows[0], column
    assert len({row["seed"] for row in rows}) == 2 and len({row["mu_scale"] for row in rows}) == 2
    # a row is its case: the scalar hil sim of row 5's parameters gives its metrics
    row = rows[5]
    case = {"initial_speed_mps": 5.0, "surface": row["surface"], "controller": row["controller"],
            "mu_scale": float(row["mu_scale"]), "seed": int(row["seed"])}
    setup = case_run_setup("emergency", False, case)
    scalar = summarize(simulate(setup.config, setup=setup).trace, **metric_inputs(setup))
    for key in ("stopping_distance_m", "max_abs_slip_error", "time_unstable_s", "regen_energy_j"):
        assert math.isclose(float(row[key]), scalar[key], rel_tol=1e-9), key
    record = json.loads((folder / "sweep.json").read_text())
    assert record["cases"] == 8 and record["chunks"] == 3 and record["chunk_size"] == 3
    assert record["spec"]["monte_carlo"]["cases"] == 2 and "distributed" in record["versions"]
    assert record["simulated_vehicle_s"] == pytest.approx(sum(float(r["simulated_s"]) for r in rows))
    assert record["wall_s"] > 0 and record["cpu_s"] > 0
    assert record["kernel"] in ("numba", "numpy") and record["kernel_note"].startswith("batch kernel: ")
    # the folder read back as a SweepResult: the same cases, the same calibration cell
    from hil.run.sweep import SweepResult

    loaded = SweepResult.load(folder)
    assert [row["case"] for row in loaded.rows] == list(range(8)) and loaded.record == record
    assert loaded.calibration == record["calibration"]
    for figure in ("heatmap_ratio.png", "ratio_distribution.png"):
        assert (folder / figure).stat().st_size > 1000
        assert figure in (folder / "report.md").read_text()

    # resume: a chunk and the results gone (an interrupted sweep); the rerun runs only that chunk
    chunks = sorted((folder / "chunks").glob("cases-*.json"))
    assert len(chunks) == 3
    chunks[1].unlink()
    (folder / "results.csv").unlink()
    kept = {path.name: path.stat().st_mtime_ns for path in (chunks[0], chunks[2])}
    result = hil_sweep(tmp_path, "spec.toml", "--out", "two-workers", "--quiet", "--workers", "2", "--chunk-size", "3")
    assert result.returncode == 0, result.stderr
    assert (folder / "results.csv").read_text() == texts["two-workers"]
    assert {name: (folder / "chunks" / name).stat().st_mtime_ns for name in kept} == kept
    assert chunks[1].exists()

    # another spec (or chunk size) into the same folder is refused, one line, nothing changed
    before = {path: path.stat().st_mtime_ns for path in folder.rglob("*")}
    result = hil_sweep(tmp_path, "spec.toml", "--out", "two-workers", "--quiet", "--chunk-size", "4")
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1
    assert "another spec or chunk size" in result.stderr
    assert {path: path.stat().st_mtime_ns for path in folder.rglob("*")} == before


def test_the_shipped_specs_plan():
    from pathlib import Path

    from hil.run.sweep import load_spec, plan_cases

    root = Path(__file__).resolve().parents[3] / "examples" / "sweeps"
    sample = load_spec(root / "sample.toml")
    cases = plan_cases(sample)
    assert len(cases) == sample.case_count == 2 * 2 * 3 * 2 * 20
    assert {case["seed"] for case in cases} == {1, 2, 3}            # the grid's seeds win over derived ones
    assert all(0.8 <= case["mu_scale"] <= 1.0 for case in cases)
    assert plan_cases(sample) == cases                              # fixed by the spec alone
    calibration = load_spec(root / "calibration_eta_phi.toml")
    assert calibration.case_count == 4 * 4 * 4 * 3
    assert calibration.varied[:2] == ["eta_mps2", "boundary_layer"]   # the heatmap's axes


def test_monte_carlo_seeds_derive_from_the_spec_seed_and_the_case():
    from hil.run.sweep import case_seed, parse_spec, plan_cases

    spec = parse_spec({"scenario": "emergency", "monte_carlo": {"cases": 4, "seed": 7,
                                                                "mass_kg": {"normal": [2600.0, 10.0]}}})
    cases = plan_cases(spec)
    assert [case["seed"] for case in cases] == [case_seed(7, k) for k in range(4)]
    assert len({case["seed"] for case in cases}) == 4 and len({case["mass_kg"] for case in cases}) == 4
    other = plan_cases(parse_spec({"scenario": "emergency", "monte_carlo": {"cases": 4, "seed": 8,
                                                                            "mass_kg": {"normal": [2600.0, 10.0]}}}))
    assert [case["seed"] for case in other] != [case["seed"] for case in cases]


def test_a_user_controller_runs_its_cases_on_the_scalar_core_and_equals_the_batch():
    """controller.protocol:proposed is the built-in law behind a module:factory spec: not a batch law, so
    its case runs through the scalar tick core; its row must equal the batch row of 'proposed'."""
    from hil.run.sweep import run_chunk

    cases = [{"surface": "wet", "controller": "proposed", "seed": 3},
             {"surface": "wet", "controller": "controller.protocol:proposed", "seed": 3}]
    batch, scalar = run_chunk("emergency", False, 0, cases)["rows"]
    metrics = set(batch) - {"case", "controller"}
    assert set(scalar) == set(batch) and "stopping_distance_m" in metrics
    for key in metrics:
        if isinstance(batch[key], float):
            assert math.isclose(scalar[key], batch[key], rel_tol=1e-9, abs_tol=1e-12) or (
                math.isnan(scalar[key]) and math.isnan(batch[key])), key
        else:
            assert scalar[key] == batch[key], key


def test_the_control_period_is_a_sweep_parameter_and_each_case_equals_hil_sim_on_its_dbc():
    """control_period_s runs a case on the rig's DBC retimed to that period: one chunk of mixed periods (one
    batch per period), every row equal to `hil sim --dbc <retimed>` of its case."""
    from hil.analysis.metrics import summarize
    from hil.run.batchsummary import metric_inputs
    from hil.run.config import RunConfig
    from hil.run.sim import simulate
    from hil.run.sweep import parse_spec, plan_cases, run_chunk
    from hil.wire.retime import retimed_dbc_file

    spec = parse_spec({"scenario": "emergency", "grid": {"control_period_s": [0.005, 0.002, 0.001],
                                                         "seed": [4], "initial_speed_mps": [4.0]}})
    cases = plan_cases(spec)
    rows = run_chunk("emergency", False, 0, cases)["rows"]
    assert [row["control_period_s"] for row in rows] == [0.005, 0.002, 0.001]
    assert len({row["stopping_distance_m"] for row in rows}) == 3     # the period changes the stop
    for row in rows:
        period = row["control_period_s"]
        config = RunConfig("emergency", surface="dry", seed=4, dbc_file=str(retimed_dbc_file(period)))
        setup = config.load()
        assert setup.settings.control_period_s == period == setup.controller.control_period_s
        from hil.run.batch import Overrides, case_setup

        setup = case_setup(setup, Overrides(initial_speed_mps=4.0))
        scalar = summarize(simulate(config, setup=setup).trace, **metric_inputs(setup))
        for key in ("stopping_distance_m", "max_abs_slip_error", "time_unstable_s", "regen_energy_j"):
            assert math.isclose(row[key], scalar[key], rel_tol=1e-9, abs_tol=1e-12), (period, key)
        assert row["simulated_s"] == pytest.approx(round(row["simulated_s"] / period) * period)


def test_a_retimed_dbc_keeps_the_slower_frames_on_whole_ticks():
    from hil.errors import HilError
    from hil.nodes.plant_side import sensor_schedule
    from hil.wire.dbc import load_dbc
    from hil.wire.retime import retimed_dbc_file
    from hil.wire.signals import control_period_from_dbc

    db = load_dbc(retimed_dbc_file(0.003))
    assert control_period_from_dbc(db) == 0.003
    # 2 ms frames run with the loop; 10 / 20 / 100 ms ones take the next multiple of 3 ms
    assert sensor_schedule(db, 0.003) == {"WSS_WheelSpeeds": 1, "REF_VehicleMotion": 1, "DRV_Pedals": 4,
                                          "MCU_MotorSpeeds": 4, "BMS_PackStatus": 7, "BMS_Limits": 34}
    for bad in (0.0025, 0.0, 0.2):
        with pytest.raises(HilError, match="control_period_s.*whole number of milliseconds"):
            retimed_dbc_file(bad)


def test_a_sweep_result_plots_and_reports(tmp_path):
    """SweepResult of a 2 x 2 calibration grid run in-process: .plot() draws the heatmap, .report() the folder."""
    from hil.run.sweep import SweepResult, parse_spec, plan_cases, run_chunk

    spec = parse_spec({"scenario": "emergency", "grid": {"eta_mps2": [100.0, 200.0], "boundary_layer": [0.05, 0.1],
                                                         "initial_speed_mps": [3.0]}})
    rows = run_chunk("emergency", False, 0, plan_cases(spec))["rows"]
    result = SweepResult(spec, rows, {"spec": spec.source, "cases": 4, "chunks": 1, "chunk_size": 4,
                                      "scheduler": "in-process", "wall_s": 1.0, "cpu_s": 1.0,
                                      "simulated_vehicle_s": sum(row["simulated_s"] for row in rows)})
    xs, ys, table = result.worst_ratio()
    assert xs == [100.0, 200.0] and ys == [0.05, 0.1] and table.shape == (2, 2)
    best = result.calibration
    assert best["worst_distance_ratio"] == table.min() and best["cases_per_cell"] == 1
    figures = result.plot(tmp_path / "figures")
    assert [path.name for path in figures] == ["heatmap_ratio.png"] and figures[0].stat().st_size > 1000
    report = result.report(tmp_path / "sweep")
    assert report == tmp_path / "sweep" / "report.md" and "heatmap_ratio.png" in report.read_text()
    # the report's table of the worst ratio per cell, the best in bold
    assert "| boundary_layer \\ eta_mps2 | 100.0 | 200.0 |" in report.read_text()
    assert f"**{best['worst_distance_ratio']:.4f}**" in report.read_text()
    assert (tmp_path / "sweep" / "results.csv").read_text().count("\n") == 5
    assert result.record["calibration"] == best


# the hil sim options the batch kernel does not hold, and a road of pieces: each case on the scalar core
OPTIONS_SPEC = """\
scenario = "emergency"
[grid]
initial_speed_mps = [6.0]
surface = ["wet", "ice:dry@2"]
estimation = [false, true]
actuators = ["ideal", "lagged"]
lag_fill = [true]
mismatch = ["mass=+20%"]
"""


def test_a_sweep_takes_the_sim_options_and_each_row_equals_hil_sim_with_them(tmp_path):
    from hil.analysis.sweep import METRIC_COLUMNS, OPTION_METRIC_COLUMNS
    from hil.run.batch import Overrides, case_setup
    from hil.run.config import RunConfig
    from hil.run.sim import simulate

    (tmp_path / "spec.toml").write_text(OPTIONS_SPEC)
    result = hil_sweep(tmp_path, "spec.toml", "--out", "out", "--quiet", "--workers", "1", "--chunk-size", "8")
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").read_text().splitlines()))
    assert len(rows) == 8
    for column in ("estimation", "actuators", "lag_fill", "mismatch", *OPTION_METRIC_COLUMNS):
        assert column in rows[0], column
    seen = set()
    for row in rows:
        options = dict(estimation=row["estimation"] == "true", actuators=row["actuators"],
                       lag_fill=row["lag_fill"] == "true", mismatch=row["mismatch"])
        config = RunConfig("emergency", surface=row["surface"], **options)
        setup = case_setup(config.load(), Overrides(initial_speed_mps=6.0))
        summary = simulate(config, setup=setup).summary
        for key in (*METRIC_COLUMNS, *OPTION_METRIC_COLUMNS):
            if key == "simulated_s":
                continue
            value = summary.get(key)
            if value is None or isinstance(value, bool):
                assert row[key] == ("" if value is None else str(value).lower()), (row["case"], key)
            else:
                assert math.isclose(float(row[key]), value, rel_tol=1e-9, abs_tol=1e-12), (row["case"], key)
        seen.add((row["surface"], options["estimation"], options["actuators"], row["jump_recovery_s"] != "",
                  row["max_speed_estimate_error"] != "", row["net_torque_tracking_rms_nm"] != ""))
    # the options reached the runs: the estimate's keys only with estimation, the road's only on the road
    assert {(s, e, a) for s, e, a, *_ in seen} == {(s, e, a) for s in ("wet", "ice:dry@2") for e in (False, True)
                                                   for a in ("ideal", "lagged")}
    assert all(jump == (surface != "wet") and estimate == estimation and actuation for surface, estimation, _,
               jump, estimate, actuation in seen)
    stops = {(r["surface"], r["estimation"], r["actuators"]): float(r["stopping_distance_m"]) for r in rows}
    assert stops[("wet", "false", "ideal")] != stops[("wet", "false", "lagged")] != stops[("wet", "true", "lagged")]
