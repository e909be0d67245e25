"""No single frame stops, resets or steers the ECU: RIG_Sync E2E, lockstep Stop rules, the realtime
end-of-run protocol ("Stop, then silence"), and the plausibility checks on its inputs."""
from __future__ import annotations

import threading
from types import SimpleNamespace

import can
import pytest

from controller.brake_controller import Mode
from controller.params import load_controller
from hil.nodes.ecu_side import EcuCore
from hil.nodes.plant_side import sensor_frames, sensor_schedule
from hil.nodes.plausibility import PlausibilityBounds
from hil.wire.codec import FrameCodec
from hil.wire.dbc import default_dbc_path, get_message, load_dbc
from hil.wire.protocol import ProtocolConstants
from hil.wire.signals import control_period_from_dbc, rig_messages
from plant.params import load_vehicle

DB = load_dbc()
PERIOD = 0.002
PROTOCOL = ProtocolConstants.from_dbc(DB)
SENSORS = {
    "wheel_speed_front_radps": 62.0, "wheel_speed_rear_radps": 61.0, "vehicle_speed_mps": 25.0,
    "vehicle_accel_mps2": -9.0, "motor_speed_front_radps": 682.0, "motor_speed_rear_radps": 671.0,
    "soc": 0.5, "battery_voltage_v": 360.0, "battery_current_a": -100.0, "charge_current_limit_a": 550.0,
    "discharge_current_limit_a": 1500.0, "brake_pedal": 0.8, "accel_pedal": 0.0,
}
SYNC_MESSAGE, SYNC_ACK_MESSAGE = rig_messages(DB).sync, rig_messages(DB).sync_ack
SYNC_ID = get_message(DB, SYNC_MESSAGE).frame_id


def _messages(frames):
    return [can.Message(arbitration_id=i, data=d, is_extended_id=False) for i, d in frames]


def test_wheel_rate_bound_is_the_axle_torque_over_the_axle_inertia():
    vehicle = load_vehicle()
    bounds = PlausibilityBounds.from_vehicle(vehicle, DB)
    body = vehicle.body
    road = 1.0 * body.mass_kg * body.gravity_mps2 * vehicle.front_wheel.loaded_radius_m   # mu_max = 1 (dry)
    torque = vehicle.friction_brake.max_torque_front_nm + 2 * 440.0 * 11.0 + road
    inertia = 2 * 1.0 + 0.035 * 11.0 ** 2
    assert bounds.wheel_accel_front_radps2 == pytest.approx(torque / inertia)
    assert 4000.0 < bounds.wheel_accel_front_radps2 < 5000.0   # ~9 rad/s in one 2 ms cycle


def _core_ticks(core, sensors, values, ticks, start=0, override=None):
    """Run ``ticks`` ECU ticks on the DBC schedule; ``override(tick, frames)`` may rewrite the frames."""
    period = core.params.control_period_s
    for tick in range(start, start + ticks):
        frames = sensor_frames(tick, values, sensors.schedule, sensors.codec)
        if override is not None:
            frames = override(tick, frames)
        core.compute(tick, tick * period, frames)
    return start + ticks


def _sensors(db=DB):
    return SimpleNamespace(codec=FrameCodec(db), schedule=sensor_schedule(db, control_period_from_dbc(db)))


FD_DB = load_dbc(default_dbc_path().with_name("brake_hil_fd.dbc"))


@pytest.mark.parametrize("db", [DB, FD_DB], ids=["classical", "fd"])
def test_an_impossible_wheel_speed_step_is_rejected_counts_toward_staleness_and_the_sender_is_back_after(db):
    wheels = rig_messages(db).message_of("WheelSpeedFront")
    core = EcuCore(db, load_controller(control_period_from_dbc(db), "dry"), FrameCodec(db))
    sensors = _sensors(db)
    tick = _core_ticks(core, sensors, SENSORS, 30)
    assert not core.in_safe_state
    # +90 rad/s: the axle bound (~4.5e3 rad/s^2) needs 20 ms for it, so it stays rejected past the 6 ms timeout;
    # both wheels (one alone is read from its motor speed: the next test)
    jumped = dict(SENSORS, wheel_speed_front_radps=62.0 + 90.0, wheel_speed_rear_radps=61.0 + 90.0)
    entered = None
    for k in range(6):
        _core_ticks(core, sensors, jumped, 1, start=tick + k)
        if core.in_safe_state and entered is None:
            entered = k
    assert entered is not None and entered <= 3                  # safe state within 3 cycles, as for loss
    assert core.plausibility.rejected["wheel_speed_rate"] >= 6
    assert core.codec.rx[wheels].implausible >= 6
    assert core.fault_flags & PROTOCOL.fault_input_out_of_range
    _core_ticks(core, sensors, SENSORS, 5, start=tick + 6)       # the genuine value again
    assert not core.in_safe_state and core.supervisor.latest(wheels)["WheelSpeedFront"] == 62.0


@pytest.mark.parametrize("db", [DB, FD_DB], ids=["classical", "fd"])
def test_an_impossible_step_of_one_wheel_speed_is_read_from_its_motor_without_a_safe_state(db):
    """One wheel +90 rad/s (hil.nodes.plausibility, *Substitution*): the frame is accepted, the front wheel read
    from the front motor's speed over the gear ratio, the rear wheel's own reading in use, InputOutOfRange raised
    while it lasts, no safe state; the genuine value again is the sensor's own (within the bound of the substitute)."""
    core = EcuCore(db, load_controller(control_period_from_dbc(db), "dry"), FrameCodec(db))
    sensors = _sensors(db)
    tick = _core_ticks(core, sensors, SENSORS, 30)
    jumped = dict(SENSORS, wheel_speed_front_radps=62.0 + 90.0, wheel_speed_rear_radps=61.5)
    for k in range(6):
        _core_ticks(core, sensors, jumped, 1, start=tick + k)
        assert not core.in_safe_state and core.fault_flags & PROTOCOL.fault_input_out_of_range
    measured = core._measurements()
    gear = core.params.model.front_motor.gear_ratio
    assert measured.wheel_speed_front_radps == pytest.approx(682.0 / gear, abs=0.01)
    assert measured.wheel_speed_rear_radps == pytest.approx(61.5, abs=0.01)
    assert core.plausibility.rejected == {} and core.plausibility.rate_substitutions["wheel_speed_front_radps"] >= 6
    _core_ticks(core, sensors, SENSORS, 5, start=tick + 6)       # the genuine value again
    assert not core.plausibility.substituted and not core.fault_flags & PROTOCOL.fault_input_out_of_range
    assert core._measurements().wheel_speed_front_radps == pytest.approx(62.0, abs=0.01)


def test_a_value_outside_its_dbc_range_is_rejected_not_only_counted():
    core = EcuCore(DB, load_controller(PERIOD, "dry"), FrameCodec(DB))
    sensors = _sensors()
    _core_ticks(core, sensors, SENSORS, 30)
    before = core.supervisor.latest("BMS_PackStatus")
    # PackSoc's raw field reaches 6.5535 but its DBC range is [0, 1]
    frame = sensors.codec.encode("BMS_PackStatus", {"PackSoc": 0.5, "PackVoltage": 360.0, "PackCurrent": -100.0})
    raw = bytearray(frame[1])
    raw[2:4] = (20000).to_bytes(2, "little")                       # PackSoc = 2.0
    from hil.wire.fastcodec import profile2_crc
    raw[0] = profile2_crc(bytes(raw), 23)
    assert core.supervisor.receive(frame[0], bytes(raw), 0.07) is None
    assert core.codec.rx["BMS_PackStatus"].out_of_range == 1 and core.codec.rx["BMS_PackStatus"].implausible == 1
    assert core.supervisor.latest("BMS_PackStatus") == before


def test_a_forged_plausible_vehicle_speed_step_is_bounded():
    core = EcuCore(DB, load_controller(PERIOD, "dry"), FrameCodec(DB))
    sensors = _sensors()
    tick = _core_ticks(core, sensors, SENSORS, 30)
    _core_ticks(core, sensors, dict(SENSORS, vehicle_speed_mps=5.0), 1, start=tick)   # 25 -> 5 m/s in 2 ms
    assert core.plausibility.rejected["vehicle_speed_rate"] == 1
    assert core.supervisor.latest("REF_VehicleMotion")["VehicleSpeed"] == 25.0


# ---------------------------------------------------------------- the node: lockstep and realtime ends
def _ack_ticks(bus, want: int, timeout_s: float = 5.0) -> list[int]:
    codec, ack_id, acks = FrameCodec(DB), get_message(DB, SYNC_ACK_MESSAGE).frame_id, []
    while (message := bus.recv(timeout=timeout_s)) is not None:
        if message.arbitration_id == ack_id:
            tick = int(codec.decode(ack_id, bytes(message.data), 0.0).signals["AckTick"])
            if tick != PROTOCOL.ready_tick:
                acks.append(tick)
                if tick == want:
                    break
    return acks


def test_lockstep_ends_only_on_an_e2e_valid_stop_for_the_last_acknowledged_tick(ecu_and_peer):
    node, plant_bus = ecu_and_peer
    thread = threading.Thread(target=node.run, kwargs={"startup_timeout_s": 10.0}, daemon=True)
    thread.start()
    sensors, rig = _sensors(), FrameCodec(DB)
    forger = FrameCodec(DB)
    for tick in range(3):
        for message in _messages(sensor_frames(tick, SENSORS, sensors.schedule, sensors.codec)):
            plant_bus.send(message)
        plant_bus.send(_messages([rig.encode(SYNC_MESSAGE, {"SyncTick": tick, "RunState": PROTOCOL.run_state_run})])[0])
        assert _ack_ticks(plant_bus, tick)[-1] == tick
    # the flood probe's frame: the old unprotected layout (SyncTick, RunState = Stop): bad CRC now
    plant_bus.send(can.Message(arbitration_id=SYNC_ID, data=bytes([2, 0, 0, 0, 2, 0, 0, 0]), is_extended_id=False))
    # a Stop for another tick and a replayed tick, with the right CRC and the next alive counters (3, 4)
    plant_bus.send(_messages([forger.encode(SYNC_MESSAGE, {"SyncTick": 999, "RunState": PROTOCOL.run_state_stop},
                                            counter=3)])[0])
    plant_bus.send(_messages([forger.encode(SYNC_MESSAGE, {"SyncTick": 1, "RunState": PROTOCOL.run_state_run})])[0])
    rig.encode(SYNC_MESSAGE, {"SyncTick": 0, "RunState": 0}, counter=4)   # the plant's sequence goes on from 5
    thread.join(timeout=0.5)
    assert thread.is_alive() and node.end_reason is None
    from hil.wire.e2e import SYNC_FRAMES

    for _ in range(SYNC_FRAMES + 1):   # the plant's Stop, as it sends it (E2E resync after the forged frames)
        plant_bus.send(_messages([rig.encode(SYNC_MESSAGE, {"SyncTick": 2, "RunState": PROTOCOL.run_state_stop})])[0])
    thread.join(timeout=5.0)
    assert not thread.is_alive()
    assert node.end_reason == "plant's Stop after tick 2 (lockstep)"
    assert node.ignored_syncs == 2 and node.codec.rx[SYNC_MESSAGE].rejected_crc == 1


class _Clock:
    period_s = PERIOD


def test_realtime_a_forged_stop_ends_nothing_while_the_plant_talks_and_stop_then_silence_ends_the_run(
        ecu_and_peer):
    node, plant_bus = ecu_and_peer
    sensors, forger = _sensors(), FrameCodec(DB)
    stop = {"SyncTick": 10, "RunState": PROTOCOL.run_state_stop}
    tick = 0
    for tick in range(40):
        for message in _messages(sensor_frames(tick, SENSORS, sensors.schedule, sensors.codec)):
            plant_bus.send(message)
        if tick in (10, 20):
            plant_bus.send(_messages([forger.encode(SYNC_MESSAGE, stop)])[0])   # forged, right CRC
        assert node._tick(tick, _Clock()) is False
    assert node.stops_cancelled == 2 and node.core.output.mode != Mode.SAFE_STATE
    # the plant's end of run: its Stop, then nothing
    plant_bus.send(_messages([forger.encode(SYNC_MESSAGE, stop)])[0])
    ended = [node._tick(tick, _Clock()) for tick in range(40, 50)]
    assert True in ended and ended.index(True) <= 4               # three cycles of silence, then the end
    assert node.end_reason.startswith("plant's Stop at t = 0.080 s")
