"""No wheel ever turns backwards: every scenario x road surface x law of `hil sim`, through the CLI.

The car does not reverse, friction brakes only oppose rotation and a motor regenerates only against
forward rotation (plant.motor.delivered_torque_nm), so both axle speeds stay >= 0 exactly. Before
the motor controllers applied the regen fade at the instantaneous motor speed, the ECU's regen
request (planned on a motor-speed frame up to 10 ms old) drove stopped wheels backwards: on ice
in the locked-wheel scenario the rear axle reached -3.65 rad/s at t = 25.27 s in LOW_SPEED_HOLD.
"""
from __future__ import annotations

import numpy as np
import pytest

from hil.cli import main
from hil.run.runlog import read_trace

SCENARIOS = ("emergency", "locked", "us06")
SURFACES = ("dry", "wet", "snow", "ice")
LAWS = ("proposed", "traditional")


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("surface", SURFACES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_no_wheel_turns_backwards(tmp_path, scenario, surface, law):
    out = tmp_path / f"{scenario}-{surface}-{law}"
    main(["sim", scenario, "--surface", surface, "--controller", law, "--out", str(out), "--no-report", "--quiet"])
    trace = read_trace(out / "trace.csv")
    assert len(trace["time_s"]) > 100
    for axle in ("front", "rear"):
        omega = trace[f"omega_{axle}_radps"]
        assert np.all(np.isfinite(omega))
        lowest = int(np.argmin(omega))
        assert omega[lowest] >= 0.0, (f"{axle} axle at {omega[lowest]:.4g} rad/s at t = {trace['time_s'][lowest]:.3f} s "
                                      f"(mode {trace['mode'][lowest]:.0f})")
    # the runs do brake the wheels down to rest (or lock them), so the bound is tested where it matters
    assert min(trace["omega_front_radps"].min(), trace["omega_rear_radps"].min()) < 0.5
