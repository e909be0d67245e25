"""The fault campaign: its CSV columns exactly as specified, the targets on the cases they name
(10 % loss, >= 100 000 fuzzed frames, forged plausible wheel speeds), and its figures and report."""
from __future__ import annotations

import csv

import pytest

from hil.run.campaign import COLUMNS, Case, EnvelopeMonitor, check_targets, quick_cases, run_campaign, run_case
from hil.run.config import RunConfig


def test_quick_campaign_has_at_least_20_cases_and_every_fault_kind():
    cases = quick_cases()
    assert len(cases) >= 20
    assert {case.fault for case in cases} >= {"drop", "duplicate", "corrupt", "delay", "stuck", "forge", "replay",
                                             "babble", "reorder"}


def test_targets_on_loss_fuzz_and_forgery(tmp_path):
    cases = [Case("drop", "*", "0.1", "dry", 1, "drop:*:0.1"),
             Case("babble", "*", "40000/s", "dry", 2, "babble:*:40000/s"),
             Case("forge", "WSS_WheelSpeeds", "0.05", "dry", 1, "forge:WSS_WheelSpeeds:0.05")]
    rows, failed = run_campaign(cases, tmp_path)
    with open(tmp_path / "campaign.csv") as handle:
        table = list(csv.reader(handle))
    assert tuple(table[0]) == COLUMNS and len(table) == 4
    loss, fuzz, forge = rows
    assert loss["distance_ratio"] <= 1.10 and loss["stopped"]
    assert sum(fuzz["_inserted"].values()) >= 100_000 and fuzz["ecu_exit"] == 0
    assert fuzz["_ecu_ticks"] == fuzz["_plant_ticks"] and fuzz["distance_ratio"] <= 1.02
    assert loss["envelope_violations"] == 0 and fuzz["envelope_violations"] == 0
    assert forge["_inserted"]["forge:WSS_WheelSpeeds"] > 30
    assert failed == []
    for name in ("stop_ratio.png", "timeline_drop_all.png", "timeline_forge_WSS_WheelSpeeds.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 500
    assert "Targets: all met." in (tmp_path / "report.md").read_text()


def test_the_envelope_monitor_counts_a_command_past_tau_min(tmp_path):
    """A controller that asks the motors for more regen than the envelope allows is caught (the check can fail)."""
    from hil.run import campaign

    class Greedy(EnvelopeMonitor):
        def compute(self, tick, now_s, frames):
            out = self.ecu.compute(tick, now_s, frames)
            self._remember()
            self._check_motors(-440.0, -440.0)    # peak torque at any speed: past P_peak / omega at speed
            return out

    original = campaign.EnvelopeMonitor
    campaign.EnvelopeMonitor = Greedy
    try:
        row = campaign.run_case(Case("none", "-", "", "dry", 1, ""), campaign.RunConfig("emergency"))
    finally:
        campaign.EnvelopeMonitor = original
    assert row["envelope_violations"] > 100 and "motor_envelope_tau_min" in row["_reasons"]
    assert check_targets([row])


def test_the_battery_limits_are_powers_at_the_limit_currents():
    """The charge (discharge) power the monitor allows is the pack's power AT its BMS current limit: the plant's
    own operating point (Eq. 9-10) at that power draws exactly the limit current."""
    from hil.run.campaign import battery_limit_powers_w
    from plant.battery import CellTable, charge_current_limit_a, discharge_current_limit_a, operating_point

    vehicle = RunConfig("emergency").load().vehicle
    cells = CellTable.of(vehicle)
    for soc in (0.2, 0.5, 0.85, 0.95):
        charge_w, discharge_w = battery_limit_powers_w(soc, vehicle, cells)
        assert operating_point(-charge_w, soc, vehicle.battery, cells).current_a == pytest.approx(
            -charge_current_limit_a(soc, vehicle.battery), rel=1e-9, abs=1e-9)
        assert operating_point(discharge_w, soc, vehicle.battery, cells).current_a == pytest.approx(
            discharge_current_limit_a(soc, vehicle.battery), rel=1e-9)


def test_the_monitor_counts_the_packs_true_current_past_its_limit():
    """A 10 ms delay on every message makes the plant hold torques the ECU sized at a lower motor speed while the
    wheels spin back up: the pack's true charge current passes its BMS limit, and the campaign counts the ticks
    (the check on the plant's truth, beside the commands' envelope); the undisturbed stop stays within it."""
    from hil.run import campaign
    from hil.run.campaign import battery_current_reasons

    setup = RunConfig("emergency").load()
    limit_a = setup.vehicle.battery.max_charge_current_a
    assert battery_current_reasons(-limit_a * 1.01, 0.5, setup.vehicle) == []
    assert battery_current_reasons(-limit_a * 1.01 - 1.5, 0.5, setup.vehicle) == ["battery_charge_current"]
    clean = campaign.run_case(Case("none", "-", "", "dry", 1, ""), RunConfig("emergency"))
    late = campaign.run_case(Case("delay", "*", "10ms", "dry", 1, "delay:*:10ms"), RunConfig("emergency"))
    assert clean["battery_overcurrent_ticks"] == 0 and clean["envelope_violations"] == 0
    assert late["battery_overcurrent_ticks"] > 10


def test_forged_regen_at_the_plant_does_not_make_the_ecu_size_its_share_past_the_limit():
    """Forged regen commands the plant accepts (valid CRC and counter) drive the pack past its charge limit; the
    BMS frame then reports a voltage above the pack's voltage at the limit. The ECU used to size its battery share
    from that voltage (144 of its own commands past the envelope with this schedule, up to 3 %); it now sizes it at the
    voltage at the limit (controller.battery_share), and none of its commands is past the envelope."""
    from hil.run import campaign

    spec = "forge:EBCM_MotorTorqueReq:0.2,MotorTorqueReqFront=-440@0.0-0.5"
    row = campaign.run_case(Case("forge", "EBCM_MotorTorqueReq", "0.2", "dry", 1, spec), RunConfig("emergency"))
    assert row["_inserted"]["forge:EBCM_MotorTorqueReq"] > 30
    assert row["battery_overcurrent_ticks"] > 50           # the forged commands did pass the limit at the plant
    assert row["envelope_violations"] == 0, row["_reasons"]
