"""The pytest plugin from the outside: a fresh folder, a user's ten-line test file, and `pytest` (pytester).

Each case runs pytest in a subprocess, so the plugin is found the way a user's pytest finds it: by its
``pytest11`` entry point of the installed package, with no conftest.
"""
from __future__ import annotations

import pytest

pytest_plugins = ["pytester"]

TEN_LINES = """
from controller.protocol import SlidingModeLaw
from hil.testing import assert_stable, assert_stops_within

def make(params):                      # my controller: the traditional law, say
    return SlidingModeLaw(params.with_law("traditional"))

def test_my_controller(hil_rig):
    result = hil_rig.run("emergency", controller=make, surface="wet")
    assert_stops_within(result, 1.02)
    assert_stable(result)
"""

BAD_CONTROLLER = """
from controller.protocol import SlidingModeLaw
from hil.testing import assert_no_controller_faults

class Broken(SlidingModeLaw):
    def step(self, meas, state):
        if meas.vehicle_speed_mps < 15.0:
            raise KeyError("slip_table")
        return super().step(meas, state)
"""


def test_ten_line_test_file_passes(pytester):
    pytester.makepyfile(test_user=TEN_LINES)
    assert len(TEN_LINES.strip().splitlines()) == 10
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)


def test_bad_controller_fails_with_a_readable_message(pytester):
    pytester.makepyfile(mine=BAD_CONTROLLER, test_user="""
from hil.testing import assert_no_controller_faults, assert_stops_within

def test_broken(hil_rig):
    assert_no_controller_faults(hil_rig.run("emergency", controller="mine:Broken"))

def test_broken_still_stops(hil_rig):
    assert_stops_within(hil_rig.run("emergency", controller="mine:Broken"), 1.01)
""")
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=2)
    text = result.stdout.str()
    assert "controller fault: mine:Broken raised an exception" in text
    assert "KeyError: 'slip_table'" in text and "ECU safe state" in text
    assert "run folder: " in text and "stopping distance" in text
    result.stdout.fnmatch_lines(["*stopping distance * m is * x the ideal 36.432 m, more than 1.01 x*"])
    # the rig's frames are hidden: the user sees their test line and the reason, not the rig's internals
    assert "hil/testing/asserts.py" not in text and "hil/nodes/" not in text


def test_unknown_controller_and_unknown_option_fail_in_one_line(pytester):
    pytester.makepyfile(test_user="""
def test_typo(hil_rig):
    hil_rig.run("emergency", controller="mine:Nope")

def test_option(hil_rig):
    hil_rig.run("emergency", surfce="wet")
""")
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=2)
    result.stdout.fnmatch_lines(["*hil: --controller mine:Nope: no module named 'mine'*"])
    result.stdout.fnmatch_lines(["*unknown option 'surfce'*"])
    assert "Traceback" not in result.stdout.str()


def test_keep_runs_writes_reports_and_hil_bus_is_honoured(pytester, tmp_path):
    pytester.makepyfile(test_user="""
def test_run(hil_rig):
    result = hil_rig.run("emergency", noise=False)
    assert result.summary["bus"].startswith("virtual") and result.summary["clock"] == "lockstep"
""")
    keep = tmp_path / "kept"
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", f"--hil-keep-runs={keep}")
    result.assert_outcomes(passed=1)
    (report,) = keep.glob("*/*/report.md")
    assert "emergency" in report.read_text() and (report.parent / "trace.csv").is_file()
    # a bus the machine lacks: the option reaches the rig, which says what is missing in one line
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--hil-bus=socketcan:vcan0")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*hil: *vcan0*"])


def test_example_user_suite_passes(pytester):
    """examples/my_ecu: a user's controller and its five tests, run as a user runs them (their folder, pytest)."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[3] / "examples" / "my_ecu"
    for name in ("my_controller.py", "test_my_controller.py"):
        pytester.path.joinpath(name).write_text(example.joinpath(name).read_text())
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=6)   # five tests, one of them on two surfaces
