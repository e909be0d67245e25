"""`hil compare`: proposed vs traditional law on the same run; the band metric; the comparison folder."""
from __future__ import annotations

import contextlib
import io
import json

import pytest
from matplotlib import image as mpimg

from hil.cli import main
from hil.analysis.metrics import max_abs_s_by_speed
from hil.commands._options import SURFACES
from synthetic_trace import braking_trace

LAWS = ("proposed", "traditional")
COMPARE_PNGS = {"compare_speed.png", "compare_slip.png", "compare_smc_terms.png", "compare_torques.png"}


def _compare(out_dir, *extra):
    """Run `hil compare emergency ... --out out_dir --quiet` in-process; (exit code, stdout)."""
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["compare", "emergency", *extra, "--out", str(out_dir), "--quiet"])
    return code, stdout.getvalue()


def _summary(run_dir):
    return json.loads((run_dir / "summary.json").read_text())


def _band(summary, low_mps):
    return next(b["max_abs_s"] for b in summary["max_abs_s_by_speed"] if b["low_mps"] == low_mps)


def _table_row(stdout, label):
    """The cells after ``label`` in the printed comparison table."""
    line = next(line for line in stdout.splitlines() if line.startswith(label + "  "))
    return line[len(label):].split()


def _assert_readable_png(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path.name
    pixels = mpimg.imread(path)
    assert pixels.shape[:2] == (700, 1000), path.name
    assert float(pixels.std()) > 0.01, f"{path.name} looks blank"


@pytest.fixture(scope="module")
def disturbed(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "disturbed"
    code, stdout = _compare(out, "--disturbance", "-300")
    assert code == 0
    return out, stdout


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "nominal"
    code, stdout = _compare(out)
    assert code == 0
    return out, stdout


def test_band_metric_known_answer():
    trace = braking_trace(v0_mps=22.0, decel_mps2=8.0, duration_s=3.5)  # 22 -> 0 m/s in 2.75 s
    trace["sliding_front"] = trace["speed_mps"] / 100.0
    trace["sliding_rear"] = -trace["speed_mps"] / 50.0                   # the larger |S|: 2 % of V
    bands = max_abs_s_by_speed(trace, settle_time_s=0.2)                 # settled: V <= 22 - 1.6 = 20.4
    assert [(b["low_mps"], b["high_mps"]) for b in bands] == [(20.0, None), (10.0, 20.0), (5.0, 10.0), (1.0, 5.0)]
    expected = (20.4 / 50, 20.0 / 50, 10.0 / 50, 5.0 / 50)
    assert [b["max_abs_s"] for b in bands] == pytest.approx(expected, abs=0.001)
    trace["brake_pedal"][:] = 0.0
    assert all(b["max_abs_s"] is None for b in max_abs_s_by_speed(trace))


def test_disturbance_traditional_slip_error_larger_than_proposed(disturbed):
    out, stdout = disturbed
    proposed, traditional = (_summary(out / law) for law in LAWS)
    assert traditional["max_abs_slip_error"] > 3.0 * proposed["max_abs_slip_error"]
    assert _band(traditional, 1.0) > 3.0 * _band(proposed, 1.0)
    # the printed table says the same
    cells = _table_row(stdout, "max slip error")
    assert [float(c) for c in cells] == pytest.approx(
        [proposed["max_abs_slip_error"], traditional["max_abs_slip_error"]], abs=1e-4)
    assert stdout.splitlines()[0].split() == list(LAWS)
    assert stdout.rstrip().endswith(f"report: {out / 'report.md'}")


def test_disturbance_traditional_error_grows_as_the_car_slows(disturbed):
    traditional = _summary(disturbed[0] / "traditional")
    high, low = _band(traditional, 20.0), _band(traditional, 1.0)
    assert low > 3.0 * high
    assert _table_row(disturbed[1], "max |S|, V 1–5 m/s")[1] == f"{low:.4f}"


def test_without_disturbance_both_laws_stop_near_the_ideal_and_together(nominal):
    proposed, traditional = (_summary(nominal[0] / law) for law in LAWS)
    for summary in (proposed, traditional):
        assert summary["stopped"] is True
        assert summary["stopping_distance_m"] <= 1.02 * summary["ideal_stopping_distance_m"]
        assert summary["disturbance_nm"] == 0.0
    assert traditional["stopping_distance_m"] == pytest.approx(proposed["stopping_distance_m"], rel=0.01)


def test_same_conditions_for_both_laws(disturbed):
    proposed, traditional = (_summary(disturbed[0] / law) for law in LAWS)
    assert (proposed["controller"], traditional["controller"]) == LAWS
    for key in ("scenario", "surface", "seed", "disturbance_nm", "noise"):
        assert proposed[key] == traditional[key], key
    assert proposed["disturbance_nm"] == -300.0


def test_folder_has_run_folders_report_and_readable_pngs(disturbed):
    out = disturbed[0]
    for law in LAWS:
        assert {"trace.csv", "summary.json", "report.md", "speed.png"} <= {p.name for p in (out / law).iterdir()}
        assert "| max \\|S\\|, V 1–5 m/s |" in (out / law / "report.md").read_text()  # "|" escaped in markdown
    assert {p.name for p in out.glob("*.png")} == COMPARE_PNGS
    for path in out.glob("*.png"):
        _assert_readable_png(path)
    text = (out / "report.md").read_text()
    assert "| quantity | proposed | traditional |" in text
    assert "disturbance -300 N·m" in text
    assert {f"![]({name})" for name in COMPARE_PNGS} <= set(text.splitlines())


@pytest.mark.slow
def test_all_surfaces_runs_both_laws_on_each(tmp_path):
    code, stdout = _compare(tmp_path / "all", "--surface", "all")
    assert code == 0
    summaries = {(surface, law): _summary(tmp_path / "all" / surface / law) for surface in SURFACES for law in LAWS}
    assert len(summaries) == 8
    assert all(summary["surface"] == surface and summary["controller"] == law
               for (surface, law), summary in summaries.items())
    assert len({summary["ideal_stopping_distance_m"] for summary in summaries.values()}) == 4
    text = (tmp_path / "all" / "report.md").read_text()
    assert "| quantity | " + " | ".join(f"{s} {law}" for s in SURFACES for law in LAWS) + " |" in text
    for surface in SURFACES:
        assert {p.name for p in (tmp_path / "all" / surface).glob("*.png")} == COMPARE_PNGS
        assert f"![]({surface}/compare_slip.png)" in text
        assert f"\n{surface}:\n" in stdout


@pytest.mark.parametrize("argv,word", [(["--surface", "mud"], "mud"), (["--surface", "Dry"], "Dry")])
def test_unknown_surface_exits_2_with_one_line(tmp_path, capsys, argv, word):
    assert main(["compare", "emergency", *argv, "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hil: error:") and word in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_unknown_scenario_exits_2_with_one_line(tmp_path, capsys):
    assert main(["compare", "panic-stop", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hil: error:") and "panic-stop" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()
