"""hil.analysis.figures writes readable, fixed-size, non-blank PNGs; optional figures only when asked."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib import image as mpimg

from hil.analysis.figures import make_comparison_figures, make_figures
from synthetic_trace import braking_trace, run_summary

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BASE_FIGURES = {"speed.png", "slip.png", "smc_terms.png", "torques.png", "energy.png"}


def _timing():
    rng = np.random.default_rng(3)
    return {
        "tick_latency_us": 150.0 + 20.0 * rng.standard_normal(500),
        "cycle_times_ms": {"VCU_BrakeCmd": 5.0 + 0.05 * rng.standard_normal(500),
                           "PLANT_WheelSpeeds": 10.0 + 0.1 * rng.standard_normal(250)},
        "expected_cycle_ms": {"VCU_BrakeCmd": 5.0, "PLANT_WheelSpeeds": 10.0},
    }


def _us06():
    t = np.arange(0.0, 601.0)
    return t, 20.0 * np.abs(np.sin(t / 60.0))


def _assert_readable_png(path):
    assert path.read_bytes()[:8] == PNG_MAGIC, path.name
    pixels = mpimg.imread(path)
    assert pixels.shape[:2] == (700, 1000), path.name
    assert float(pixels.std()) > 0.01, f"{path.name} looks blank"
    rgb = np.round(pixels[..., :3] * 255).astype(np.int64)
    colours = np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2])
    assert len(colours) > 10, f"{path.name} has only {len(colours)} colours"


def test_base_figures_only_without_timing_or_cycle(tmp_path):
    written = make_figures(tmp_path, braking_trace(), run_summary())
    assert {p.name for p in written} == BASE_FIGURES
    assert {p.name for p in tmp_path.glob("*.png")} == BASE_FIGURES
    for path in written:
        _assert_readable_png(path)


def test_timing_and_us06_figures_when_given(tmp_path):
    summary = run_summary(scenario="us06", window_start_s=565.0, window_end_s=600.0)
    written = make_figures(tmp_path, braking_trace(), summary, timing=_timing(), us06_cycle=_us06())
    assert {p.name for p in written} == BASE_FIGURES | {"us06_cycle.png", "timing.png"}
    for path in written:
        _assert_readable_png(path)


def test_only_the_requested_optional_figure_appears(tmp_path):
    written = make_figures(tmp_path, braking_trace(), run_summary(), timing=_timing())
    names = {p.name for p in written}
    assert "timing.png" in names and "us06_cycle.png" not in names


def test_figures_differ_between_traces(tmp_path):
    slow, fast = tmp_path / "slow", tmp_path / "fast"
    slow.mkdir(), fast.mkdir()
    make_figures(slow, braking_trace(decel_mps2=4.0, duration_s=5.5), run_summary())
    make_figures(fast, braking_trace(decel_mps2=9.0), run_summary())
    assert not np.array_equal(mpimg.imread(slow / "speed.png"), mpimg.imread(fast / "speed.png"))


def test_figures_need_the_wheel_radius(tmp_path):
    summary = run_summary()
    del summary["wheel_radius_m"]
    with pytest.raises(KeyError):
        make_figures(tmp_path, braking_trace(), summary)


def test_comparison_figures(tmp_path):
    runs = {"proposed": (braking_trace(decel_mps2=8.0), run_summary()),
            "traditional": (braking_trace(decel_mps2=6.0, duration_s=3.5),
                            run_summary(controller="traditional", stop_time_s=3.33))}
    written = make_comparison_figures(tmp_path / "cmp", runs)
    assert {p.name for p in written} == {"compare_speed.png", "compare_slip.png",
                                         "compare_smc_terms.png", "compare_torques.png"}
    for path in written:
        _assert_readable_png(path)
