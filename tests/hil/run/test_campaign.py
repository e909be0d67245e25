"""The fault campaign: its CSV columns exactly as specified, the targets on the cases they name
(10 % loss, >= 100 000 fuzzed frames, forged plausible wheel speeds), and its figures and report."""
from __future__ import annotations

import csv

from hil.run.campaign import COLUMNS, Case, EnvelopeMonitor, check_targets, quick_cases, run_campaign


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
    assert failed == []
    with open(tmp_path / "campaign.csv") as handle:
        table = list(csv.reader(handle))
    assert tuple(table[0]) == COLUMNS and len(table) == 4
    loss, fuzz, forge = rows
    assert loss["distance_ratio"] <= 1.10 and loss["stopped"]
    assert sum(fuzz["_inserted"].values()) >= 100_000 and fuzz["ecu_exit"] == 0
    assert fuzz["_ecu_ticks"] == fuzz["_plant_ticks"] and fuzz["distance_ratio"] <= 1.02
    assert all(row["envelope_violations"] == 0 for row in rows)
    assert forge["_inserted"]["forge:WSS_WheelSpeeds"] > 30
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
