"""The BMS frames' plausibility at the ECU (hil.nodes.pack_plausibility): a genuine frame always passes with a wide
margin, a bound holds at +-eps, and a forged pack voltage with a valid CRC no longer steers the regen past the
battery's limit."""
from __future__ import annotations

import pytest

from hil.nodes import pack_plausibility
from hil.nodes.pack_plausibility import PackPlausibility
from hil.nodes.tick import run_ticks
from hil.run.campaign import Case, RunConfig, run_case
from hil.run.faultrun import faulted_run
from hil.run.sim import build_cores
from hil.wire.signals import rig_messages

CLASSICAL = RunConfig("emergency")


def _pack(config: RunConfig = CLASSICAL):
    setup = config.load()
    db = config.load_dbc()
    return PackPlausibility(setup.vehicle, rig_messages(db).sensors(False), db), setup.vehicle


@pytest.mark.parametrize("config", [RunConfig("emergency"), RunConfig("emergency", surface="ice", disturbance_nm=4000.0),
                                    RunConfig("us06", surface="dry"), RunConfig("locked"),
                                    RunConfig("emergency", dbc_file="fd", estimation=True)],
                         ids=["dry", "ice+4000", "us06", "locked", "fd-estimation"])
def test_genuine_bms_frames_pass_with_a_wide_margin(config):
    plant, ecu = build_cores(config.load(), exact=False)
    pack = ecu.plausibility.pack
    residuals, seen = [], [0]
    original = pack.reason

    def recorded(check, signals):
        if check[0] == "status":
            soc = signals[check[1]]
            residuals.append(abs(pack.voltage_residual_v(soc, signals[check[2]], signals[check[3]]))
                             / pack.voltage_bound_v(soc))
        seen[0] += 1
        return original(check, signals)

    pack.reason = recorded

    class _Enough(Exception):
        pass

    def stop_after(_now_s, _speed, _distance):
        if plant.tick >= 3000:
            raise _Enough

    try:
        run_ticks(plant, ecu, on_tick=stop_after)
    except _Enough:
        pass
    assert len(residuals) > 50 and seen[0] > len(residuals)          # both BMS messages were checked
    assert max(residuals) < 0.05                                      # > 20x inside the bound
    assert not {"pack_voltage_vs_model", "bms_limit_over_rating"} & ecu.plausibility.rejected.keys()


@pytest.mark.parametrize("eps, refused", [(-1e-6, False), (1e-6, True)])
def test_the_pack_voltage_bound_holds_at_plus_minus_eps(eps, refused):
    pack, _vehicle = _pack()
    name, check = next((name, check) for name, check in pack.checks.items() if check[0] == "status")
    soc, current = 0.62, -310.0
    model = pack.voltage_residual_v(soc, 0.0, current) * -1.0          # n_s OCV - R i
    for sign in (1.0, -1.0):
        voltage = model + sign * pack.voltage_bound_v(soc) * (1.0 + eps)
        signals = {check[1]: soc, check[2]: voltage, check[3]: current}
        assert (pack.reason(check, signals) == "pack_voltage_vs_model") is refused


def test_at_a_clamped_current_only_the_side_the_clamp_cannot_explain_is_refused():
    pack, _vehicle = _pack()
    db = CLASSICAL.load_dbc()
    _name, check = next((name, check) for name, check in pack.checks.items() if check[0] == "status")
    wire = next(message.get_signal_by_name(check[3]) for message in db.messages
                if check[3] in [signal.name for signal in message.signals])
    soc = 0.5
    for current, explained in ((wire.maximum, -1.0), (wire.minimum, 1.0)):   # discharging past the range: V lower
        model = -pack.voltage_residual_v(soc, 0.0, current)
        far = 20.0 * pack.voltage_bound_v(soc)
        assert pack.reason(check, {check[1]: soc, check[2]: model + explained * far, check[3]: current}) is None
        assert pack.reason(check, {check[1]: soc, check[2]: model - explained * far, check[3]: current}) \
            == "pack_voltage_vs_model"


@pytest.mark.parametrize("eps, refused", [(-1e-6, False), (1e-6, True)])
def test_a_bms_limit_above_the_packs_rating_is_refused_at_plus_minus_eps(eps, refused):
    pack, vehicle = _pack()
    _name, check = next((name, check) for name, check in pack.checks.items() if check[0] == "limits")
    battery = vehicle.battery
    ratings = {"charge_current_limit_a": battery.max_charge_current_a,
               "discharge_current_limit_a": battery.max_discharge_current_a}
    signals = {signal: 0.5 * bound for signal, bound in check[1]}
    assert pack.reason(check, signals) is None
    for signal, bound in check[1]:
        field = next(field for field, rating in ratings.items()
                     if bound == pytest.approx(rating * (1 + pack_plausibility.REL) + pack_plausibility.ABS_A))
        assert field in ratings
        over = dict(signals, **{signal: bound * (1.0 + eps)})
        assert (pack.reason(check, over) == "bms_limit_over_rating") is refused
        assert pack.reason(check, dict(signals, **{signal: -0.1})) == "bms_limit_over_rating"


def test_a_forged_pack_voltage_with_a_valid_crc_is_refused_and_the_regen_stays_in_the_envelope():
    # the frame a realtime fuzz let through (499.65 V for a pack at ~372 V): at 20 % of the BMS_PackStatus frames
    case = Case("forge", "BMS_PackStatus", "0.2", "dry", 1, "forge:BMS_PackStatus:0.2,PackVoltage=499.65")
    row = run_case(case, RunConfig("emergency"))
    assert row["envelope_violations"] == 0
    assert row["stopped"] and row["distance_ratio"] < 1.02
    run = faulted_run(case.spec)
    assert run.ecu_stats["implausible"].get("pack_voltage_vs_model", 0) > 20
