#!/usr/bin/env python3
"""A brake ECU that is not the rig's: python-can and cantools only, no brake-hil code.

It speaks the DBC and nothing else, the way an ECU in another language or on real hardware does:

- receives every periodic message the DBC gives node EBCM as a receiver, checks its AUTOSAR E2E
  Profile 2 protection (CRC8H2F over bytes 1..7 and the message's E2E_DataID; alive counter) and
  its age (stale after 3 of its cycle times);
- sends EBCM_MotorTorqueReq and EBCM_FrictionBrakeReq every 2 ms (their GenMsgCycleTime) and
  EBCM_Status every 20 ms (Mode and FaultFlags from the DBC's value tables), each E2E protected;
  not the inspection frames (sliding variable, SMC terms): it has none;
- control: the brake pedal asks a net axle torque (front 3500 N*m, rear 2500 N*m at full pedal),
  cut back proportionally when the axle's slip exceeds 0.15 (a simple slip limiter), served by
  the motors first (up to 400 N*m at the shaft through the 11:1 gear, only above 2.5 rad/s of
  motor speed) and the friction brakes for the rest; SAFE_STATE (no regen, pedal friction) while
  any input is stale or its CRC is bad.

    python3 examples/external_ecu/minimal_ecu.py --bus socketcan:vcan0 --dbc dbc/brake_hil.dbc
    hil plant emergency --bus socketcan:vcan0 --external-ecu --out runs/ext && hil report runs/ext
    hil conformance --bus socketcan:vcan0
"""
from __future__ import annotations

import argparse
import signal
import sys
import time

import can
import cantools

NODE = "EBCM"
WHEEL_RADIUS_M = 0.37
GEAR = 11.0
PEDAL_TORQUE_NM = {"front": 3500.0, "rear": 2500.0}      # net axle torque at full pedal (an estimate)
MOTOR_LIMIT_NM = 400.0
SLIP_LIMIT = 0.15
REGEN_MIN_SPEED_RADPS = 2.5


def crc8h2f_table():
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


TABLE = crc8h2f_table()


def profile2_crc(data: bytes, data_id: int) -> int:
    crc = 0xFF
    for byte in data[1:]:
        crc = TABLE[crc ^ byte]
    return TABLE[crc ^ data_id] ^ 0xFF


class Protected:
    """One E2E-protected message: encode with counter and CRC, or check and decode."""

    def __init__(self, db, message):
        self.message = message
        self.data_id = int(message.dbc.attributes["E2E_DataID"].value)
        self.counter = 0

    def encode(self, signals: dict) -> can.Message:
        values = {s.name: 0 for s in self.message.signals}
        values.update(signals)
        values[f"{self.message.name}_Counter"] = self.counter
        self.counter = (self.counter + 1) % 16
        data = bytearray(self.message.encode(values, strict=False))
        data[0] = profile2_crc(bytes(data), self.data_id)
        return can.Message(arbitration_id=self.message.frame_id, data=bytes(data), is_extended_id=False)

    def check(self, data: bytes):
        if len(data) != self.message.length or profile2_crc(data, self.data_id) != data[0]:
            return None
        return self.message.decode(data, decode_choices=False)


def choice(message, signal_name: str, label: str) -> int:
    signal = message.get_signal_by_name(signal_name)
    return next(int(value) for value, name in signal.choices.items() if str(name) == label)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bus", default="socketcan:vcan0", help="interface:channel (python-can)")
    parser.add_argument("--dbc", required=True)
    parser.add_argument("--time-scale", type=float, default=1.0, help="simulated per wall time (slow machines)")
    args = parser.parse_args()
    interface, _, channel = args.bus.partition(":")
    db = cantools.database.load_file(args.dbc)
    inputs = {m.frame_id: m for m in db.messages if m.cycle_time and NODE not in m.senders
              and any(NODE in s.receivers for s in m.signals)}
    rx = {frame_id: Protected(db, m) for frame_id, m in inputs.items()}
    torque = Protected(db, db.get_message_by_name("EBCM_MotorTorqueReq"))
    friction = Protected(db, db.get_message_by_name("EBCM_FrictionBrakeReq"))
    status_message = db.get_message_by_name("EBCM_Status")
    status = Protected(db, status_message)
    safe_mode = choice(status_message, "Mode", "SAFE_STATE")
    braking_mode, standby_mode = choice(status_message, "Mode", "SMC_BRAKING"), choice(status_message, "Mode", "STANDBY")
    stale_bit, crc_bit = choice(status_message, "FaultFlags", "InputStale"), choice(status_message, "FaultFlags", "CrcError")
    period_s = torque.message.cycle_time / 1000.0 / args.time_scale
    status_every = round(status_message.cycle_time / torque.message.cycle_time)

    bus = can.Bus(interface=interface, channel=channel or None)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    latest: dict[int, tuple[float, dict, int]] = {}   # frame id -> (receive time, signals, counter)
    crc_errors = 0
    tick = 0
    next_deadline = time.monotonic()
    try:
        while not stop:
            while True:
                frame = bus.recv(timeout=0)
                if frame is None:
                    break
                protected = rx.get(frame.arbitration_id)
                if protected is None:
                    continue
                signals = protected.check(bytes(frame.data))
                if signals is None:
                    crc_errors += 1
                    continue
                counter = frame.data[1] & 0x0F
                previous = latest.get(frame.arbitration_id)
                if previous is not None and previous[2] == counter:
                    continue   # a repeated counter is no new frame
                latest[frame.arbitration_id] = (time.monotonic(), signals, counter)
            now = time.monotonic()
            stale = any(frame_id not in latest or now - latest[frame_id][0] > 3 * m.cycle_time / 1000.0 / args.time_scale
                        for frame_id, m in inputs.items())
            values = {}
            for _, signals, _ in latest.values():
                values.update(signals)
            pedal = values.get("BrakePedal", 0.0)
            motor, brake = {"front": 0.0, "rear": 0.0}, {"front": 0.0, "rear": 0.0}
            mode = standby_mode
            if stale:
                mode = safe_mode
                for axle in motor:
                    brake[axle] = pedal * PEDAL_TORQUE_NM[axle]
            elif pedal > 0.0:
                mode = braking_mode
                speed = max(values["VehicleSpeed"], 0.5)
                for axle, name in (("front", "WheelSpeedFront"), ("rear", "WheelSpeedRear")):
                    slip = (values[name] * WHEEL_RADIUS_M - values["VehicleSpeed"]) / speed
                    demand = pedal * PEDAL_TORQUE_NM[axle]
                    if -slip > SLIP_LIMIT:   # a wheel locking up: back off in proportion
                        demand *= max(0.0, 1.0 - 5.0 * (-slip - SLIP_LIMIT))
                    motor_speed = values.get("MotorSpeedFront" if axle == "front" else "MotorSpeedRear", 0.0)
                    regen = min(demand / GEAR, MOTOR_LIMIT_NM) if motor_speed > REGEN_MIN_SPEED_RADPS else 0.0
                    motor[axle] = -regen
                    brake[axle] = demand - regen * GEAR
            bus.send(torque.encode({"MotorTorqueReqFront": motor["front"], "MotorTorqueReqRear": motor["rear"]}))
            bus.send(friction.encode({"FrictionTorqueReqFront": brake["front"], "FrictionTorqueReqRear": brake["rear"]}))
            if tick % status_every == 0:
                faults = (stale_bit if stale else 0) | (crc_bit if crc_errors else 0)
                crc_errors = 0
                bus.send(status.encode({"Mode": mode, "FaultFlags": faults}))
            tick += 1
            next_deadline += period_s
            delay = next_deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period_s:
                next_deadline = time.monotonic()   # late: skip, don't bunch
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
