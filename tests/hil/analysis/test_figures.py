"""hil.analysis.figures writes readable, fixed-size, non-blank PNGs; optional figures only when asked."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib import image as mpimg

import matplotlib.pyplot as plt

from hil.analysis.figures import (BOUNDARY_LAYER_GID, COMPARISON_FIGURE_NAMES, FIGURE_NAMES, HANDOVER_GID,
                                  compare_slip_figure, figure_caption, make_comparison_figures, make_figures,
                                  slip_figure, sliding_figure, smc_figure, speed_figure, torque_figure)
from synthetic_trace import BOUNDARY_LAYER, HANDOVER_TIME_S, braking_trace, run_summary

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BASE_FIGURES = {"speed.png", "slip.png", "sliding.png", "smc_terms.png", "torques.png", "energy.png"}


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


def _lines(fig, gid):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == gid]


def _two_laws():
    return {"proposed": (braking_trace(decel_mps2=8.0), run_summary()),
            "traditional": (braking_trace(decel_mps2=6.0, duration_s=3.5), run_summary(controller="traditional"))}


@pytest.mark.parametrize("phi", [BOUNDARY_LAYER, 0.035])
def test_sliding_figure_draws_plus_minus_phi_from_the_summary(phi):
    fig = sliding_figure({"": (braking_trace(), run_summary(boundary_layer=phi))}, "t")
    try:
        levels = sorted(float(line.get_ydata()[0]) for line in _lines(fig, BOUNDARY_LAYER_GID))
        assert levels == pytest.approx([-phi, phi])
        for line in _lines(fig, BOUNDARY_LAYER_GID):
            assert len(set(np.asarray(line.get_ydata(), dtype=float))) == 1   # horizontal
        labels = [line.get_label() for line in fig.axes[0].get_lines()]
        assert "S_front" in labels and "S_rear" in labels
    finally:
        plt.close(fig)


def test_sliding_figure_without_phi_draws_no_boundary_lines():
    summary = run_summary()
    del summary["boundary_layer"]
    fig = sliding_figure({"": (braking_trace(), summary)}, "t")
    try:
        assert _lines(fig, BOUNDARY_LAYER_GID) == []
    finally:
        plt.close(fig)


def test_speed_and_slip_figures_mark_the_handover_to_low_speed_hold():
    trace, summary = braking_trace(), run_summary()
    for fig in (speed_figure(trace, summary, "t"), slip_figure({"": (trace, summary)}, "t")):
        try:
            marks = _lines(fig, HANDOVER_GID)
            assert len(marks) == 1
            assert float(marks[0].get_xdata()[0]) == pytest.approx(HANDOVER_TIME_S)
        finally:
            plt.close(fig)
    trace["mode"][:] = 3.0                                  # never handed over: no mark
    fig = speed_figure(trace, summary, "t")
    try:
        assert _lines(fig, HANDOVER_GID) == []
    finally:
        plt.close(fig)


def test_torque_axes_print_the_normalisation_and_friction_is_negative():
    summary = run_summary(motor_peak_torque_nm=440.0, gear_ratio=11.0)
    fig = torque_figure({"": (braking_trace(), summary)}, "t")
    try:
        assert "4840 N·m" in fig.get_supylabel() and "440 N·m × 11" in fig.get_supylabel()
        friction = fig.axes[2].get_lines()
        values = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in friction
                                 if line.get_label() in ("front", "rear")])
        assert values.max() <= 0.0 and values.min() == pytest.approx(-600.0 / 4840.0)   # −τ_b / τ_peak·G
        motor = np.asarray(fig.axes[1].get_lines()[0].get_ydata(), dtype=float)
        assert motor.min() == pytest.approx(-150.0 * 11.0 / 4840.0)                   # τ_m·G / τ_peak·G
    finally:
        plt.close(fig)
    fig = smc_figure({"": (braking_trace(), summary)}, "t")
    try:
        assert "4840 N·m" in fig.get_supylabel()
    finally:
        plt.close(fig)


def test_compare_slip_shows_each_laws_reference_the_stable_band_and_s_with_phi():
    fig = compare_slip_figure(_two_laws(), "t")
    try:
        slip_ax, sliding_ax = fig.axes[:2]
        labels = [line.get_label() for line in slip_ax.get_lines()]
        for law in ("proposed", "traditional"):
            assert f"{law}: λ_front" in labels and f"{law}: λ_ref,front" in labels
        assert any("stable region" in patch.get_label() for patch in slip_ax.patches)
        s_labels = [line.get_label() for line in sliding_ax.get_lines()]
        assert {"proposed: S_front", "traditional: S_rear"} <= set(s_labels)
        assert sorted(float(line.get_ydata()[0]) for line in _lines(fig, BOUNDARY_LAYER_GID)) == \
            pytest.approx([-BOUNDARY_LAYER, BOUNDARY_LAYER])
        assert len(_lines(fig, HANDOVER_GID)) == 4          # each law, on both panels
    finally:
        plt.close(fig)


def test_every_figure_has_a_caption_saying_what_it_shows():
    summary = run_summary(motor_peak_torque_nm=440.0, gear_ratio=11.0)
    captions = {name: figure_caption(name, summary) for name in FIGURE_NAMES + COMPARISON_FIGURE_NAMES}
    for name, caption in captions.items():
        assert len(caption) > 60 and caption != name.replace("_", " "), name
    assert len(set(captions.values())) == len(captions)
    assert "±φ = ±0.1" in captions["sliding"] and "±φ = ±0.1" in captions["compare_slip"]
    for name in ("torques", "smc_terms", "compare_torques", "compare_smc_terms"):
        assert "4840 N·m" in captions[name] and "negative brakes" in captions[name], name
    for name in ("speed", "slip", "sliding", "compare_speed", "compare_slip"):
        assert "hand-over" in captions[name], name


def test_on_a_road_of_pieces_the_slip_figure_scales_by_the_piece_under_the_car():
    """-1 is the tyre-curve peak of the piece the wheels are on (the trace's slip_opt_road), not the first piece's."""
    trace, summary = braking_trace(), run_summary()
    n = len(trace["time_s"])
    trace["slip_opt_road"] = np.where(np.arange(n) < n // 2, 0.389, 0.180)      # ice, then dry
    summary = {**summary, "surface": "ice:dry@20", "road_jumps_m": [20.0], "slip_opt": -0.389}
    fig = slip_figure({"": (trace, summary)}, "t")
    try:
        solid = [line for line in fig.axes[0].get_lines() if line.get_label() == "λ_front"]
        np.testing.assert_allclose(np.asarray(solid[0].get_ydata(), dtype=float),
                                   trace["slip_front"] / trace["slip_opt_road"])
    finally:
        plt.close(fig)
    assert "piece under the car" in figure_caption("slip", summary)
    assert "on this surface" in figure_caption("slip", run_summary())
