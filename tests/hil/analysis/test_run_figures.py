"""The figures of real run folders: `hil sim SCENARIO` per scenario, and a lockstep bus run (timing.png).

Also the terminal summary of a bus run: the frame counters take one line, report.md has them per message.
"""
from __future__ import annotations

import contextlib
import io
import json
import re
import uuid

import numpy as np
import pytest
from matplotlib import image as mpimg

from hil.cli import main
from hil.wire.dbc import load_dbc
from hil.wire.signals import rig_messages

_RIG = rig_messages(load_dbc())
SENSOR_MESSAGES, COMMAND_MESSAGES, STATUS_MESSAGES = _RIG.sensor, _RIG.command, _RIG.status

BASE_FIGURES = {"speed.png", "slip.png", "sliding.png", "smc_terms.png", "torques.png", "energy.png"}
FIGURE_PX = (700, 1000)  # rows, columns: hil.analysis.figures FIGURE_SIZE_IN at FIGURE_DPI


def _cli(*argv):
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(list(argv))
    return code, stdout.getvalue()


def _assert_readable_png(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path.name
    pixels = mpimg.imread(path)
    assert pixels.shape[:2] == FIGURE_PX, path.name
    assert float(pixels.std()) > 0.01, f"{path.name} looks blank"
    rgb = np.round(pixels[..., :3] * 255).astype(np.int64)
    assert len(np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2])) > 10, f"{path.name} has few colours"


def _linked_pngs(report_text):
    return set(re.findall(r"!\[\]\(([^)]+\.png)\)", report_text))


@pytest.mark.parametrize("scenario,extra", [
    pytest.param("emergency", set(), id="emergency"),
    pytest.param("locked", set(), id="locked"),
    pytest.param("us06", {"us06_cycle.png"}, id="us06", marks=pytest.mark.slow),
])
def test_sim_writes_every_figure_readable_and_linked(tmp_path, scenario, extra):
    out = tmp_path / scenario
    code, stdout = _cli("sim", scenario, "--out", str(out), "--quiet")
    assert code == 0 and f"report: {out / 'report.md'}" in stdout
    pngs = {path.name for path in out.glob("*.png")}
    assert pngs == BASE_FIGURES | extra
    for name in pngs:
        _assert_readable_png(out / name)
    text = (out / "report.md").read_text()
    assert _linked_pngs(text) == pngs
    summary = json.loads((out / "summary.json").read_text())
    if scenario == "locked":
        assert summary["locked_start"] is True and 0.0 < summary["recovery_time_s"] < 0.2
        assert re.search(r"^\| recovery time \| 0\.1\d\d s \|$", text, re.M)
    else:
        assert summary["recovery_time_s"] is None
        assert "| recovery time | — |" in text
    if scenario == "us06":
        assert summary["drive_cycle"] is True and summary["stopping_distance_m"] is None
        assert "stopping distance" not in text and "stopping distance" not in stdout
        assert re.search(r"^\| distance driven \| 3\d\d\.\d m \|$", text, re.M)
        assert summary["friction_used"] is False and summary["friction_energy_moving_j"] <= 1.0
    else:
        assert summary["drive_cycle"] is False and summary["stopping_distance_m"] > 0


def test_sim_figures_differ_between_scenarios(tmp_path):
    for scenario in ("emergency", "locked"):
        assert _cli("sim", scenario, "--out", str(tmp_path / scenario), "--quiet")[0] == 0
    emergency, locked = (mpimg.imread(tmp_path / s / "slip.png") for s in ("emergency", "locked"))
    assert not np.array_equal(emergency, locked)


@pytest.fixture(scope="module")
def bus_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bus") / "run"
    code, stdout = _cli("run", "emergency", "--bus", f"virtual:figures-{uuid.uuid4().hex[:8]}",
                        "--clock", "lockstep", "--out", str(out), "--quiet")
    assert code == 0
    return out, stdout


def test_bus_run_has_a_readable_timing_figure(bus_run):
    out, _ = bus_run
    pngs = {path.name for path in out.glob("*.png")}
    assert pngs == BASE_FIGURES | {"timing.png"}
    for name in pngs:
        _assert_readable_png(out / name)
    assert "timing.png" in _linked_pngs((out / "report.md").read_text())


def test_bus_run_terminal_summary_prints_frames_in_one_line(bus_run):
    _, stdout = bus_run
    messages = len(SENSOR_MESSAGES) + len(COMMAND_MESSAGES) + len(STATUS_MESSAGES)
    frame_lines = [line for line in stdout.splitlines() if line.startswith("frames")]
    assert len(frame_lines) == 1, frame_lines                 # lockstep on a virtual bus loses nothing
    assert re.fullmatch(rf"frames: (\d+) sent, \1 received, 0 dropped, 0 rejected \({messages} messages\)",
                        frame_lines[0]), frame_lines[0]
    assert not any(name in stdout for name in SENSOR_MESSAGES)


def test_bus_run_report_keeps_the_per_message_frame_table(bus_run):
    text = (bus_run[0] / "report.md").read_text()
    assert "| message | sent | received | dropped | rejected |" in text
    for name in list(SENSOR_MESSAGES) + list(COMMAND_MESSAGES) + list(STATUS_MESSAGES):
        assert re.search(rf"^\| {name} \| [1-9]\d* \| [1-9]\d* \| 0 \| 0 \|$", text, re.M), name
    assert re.search(r"^\| total \| \d+ \| \d+ \| 0 \| 0 \|$", text, re.M)
