"""`hil conformance --self-test`: the check against the built-in ECU (must pass) and five broken variants of it.

Each variant breaks one rule the way a real ECU gets it wrong, on top of the built-in EBCM running
as a realtime node on python-can's virtual bus in this process (the checker does not know which):

- ``wrong-cycle-time``: the ECU's loop runs at 1.25 x its control period;
- ``frozen-counter``: the alive counter of its fastest message stays at 0 (CRC recomputed, valid);
- ``bad-crc``: the CRC byte of its fastest message is wrong;
- ``out-of-range-torque``: its fastest message carries a value 20 % beyond its first payload signal's DBC
  maximum (a motor torque request above the DBC's 500 N*m);
- ``no-safe-state``: it ignores stale inputs and keeps controlling on the last frames it had.

With a key (an authenticated profile) the built-in ECU runs authenticated with that key, a broken
variant still authenticates what it sends (the ECU's bug is in the PDU, not in its MAC: the changed
frame gets a valid MAC for its freshness), and one more variant is added (:data:`KEY_VARIANTS`):

- ``bad-mac``: its fastest message carries a wrong MAC (valid CRC, counter and freshness);
- ``frozen-freshness``: its fastest message carries freshness value 1 in every frame (a counter that is
  never advanced or restarts; the MAC valid for it): a receiver takes each as a replay.
"""
from __future__ import annotations

import itertools
import threading

from hil.run.conformance import DEFAULT_NODE, SensorDriver, check_record, frame_table
from hil.wire.e2e import e2e_layout
from hil.wire.fastcodec import profile2_crc
from hil.wire.secoc import secoc_trailer

VARIANTS = ("wrong-cycle-time", "frozen-counter", "bad-crc", "out-of-range-torque", "no-safe-state")
KEY_VARIANTS = ("bad-mac", "frozen-freshness")     # only with a key
# the check each variant must fail (the name of a conformance row starts with it)
EXPECTED_FAILURE = {"wrong-cycle-time": "cycle time", "frozen-counter": "alive counter", "bad-crc": "E2E CRC",
                    "out-of-range-torque": "signal ranges", "no-safe-state": "sensor timeout: safe state",
                    "bad-mac": "SecOC MAC", "frozen-freshness": "SecOC freshness"}
_channels = itertools.count()


def _fastest_tx(db, node: str):
    rows = [row.message for row in frame_table(db, node) if row.direction == "TX" and row.message.cycle_time]
    return min(rows, key=lambda m: m.cycle_time)


def variants(key=None) -> tuple[str, ...]:
    """The broken variants the self-test runs: the five, and with a key :data:`KEY_VARIANTS` too."""
    return VARIANTS + (KEY_VARIANTS if key is not None else ())


def ecu_codec(db, key=None):
    """The built-in ECU's codec, with SecOC on ``key`` attached on an authenticated profile (as a node's)."""
    from hil.wire.codec import FrameCodec
    from hil.wire.secoc import SecOC, secoc_profile

    codec = FrameCodec(db)
    profile = secoc_profile(db)
    if profile is not None:
        codec.attach_secoc(SecOC(profile, key))
    return codec


def _mutator(variant: str, db, node: str, key=None):
    """A function frames -> frames that breaks the fastest TX message as ``variant`` says, or None."""
    from hil.wire.secoc import SecOC, secoc_profile

    message = _fastest_tx(db, node)
    layout = e2e_layout(message)
    trailer = secoc_trailer(message)
    crc_span = trailer[0] if trailer else message.length   # E2E covers the authentic PDU, not a SecOC trailer
    profile = secoc_profile(db) if key is not None else None
    # with a key the broken ECU authenticates the changed PDU: the same freshness sequence (one call per frame)
    sender = SecOC(profile, key) if profile is not None and message.name in profile.messages else None

    def authenticate(data: bytes) -> bytes:
        return sender.protect(message.name, data) if sender is not None else data

    def reseal(data: bytes) -> bytes:
        return authenticate(bytes([profile2_crc(data[:crc_span], layout.data_id)]) + data[1:] if layout else data)

    if variant == "frozen-counter":
        def change(data):
            return reseal(data[:1] + bytes([data[1] & 0xF0]) + data[2:])
    elif variant == "bad-crc":
        def change(data):
            return authenticate(bytes([data[0] ^ 0x5A]) + data[1:])
    elif variant in KEY_VARIANTS and sender is None:
        raise ValueError(f"{variant} needs a key and an authenticated fastest message")
    elif variant == "bad-mac":
        def change(data):
            return data[:-1] + bytes([data[-1] ^ 0xA5])
    elif variant == "frozen-freshness":
        def change(data):
            return SecOC(profile, key).protect(message.name, data)    # a sender fresh each time: FV = 1
    elif variant == "out-of-range-torque":
        skip = ((layout.crc_signal, layout.counter_signal) if layout else ()) + (trailer[1:] if trailer else ())
        target = next(s for s in message.signals if s.name not in skip and s.maximum is not None)
        too_high = target.maximum + 0.2 * abs(target.maximum)

        def change(data):
            signals = message.decode(data, decode_choices=False)
            signals[target.name] = too_high
            raw = message.encode(signals, strict=False)
            return reseal(raw[:1] + bytes([(raw[1] & 0xF0) | (data[1] & 0x0F)]) + raw[2:])
    else:
        return None

    def mutate(frames):
        return [(i, change(d)) if i == message.frame_id else (i, d) for i, d in frames]
    return mutate


def run_builtin(db, variant: str | None = None, *, node: str = DEFAULT_NODE, time_scale: float = 1.0,
                controller_file: str | None = None, key=None):
    """Run the conformance drive against the built-in ECU (``variant``: one of :func:`variants`); the checks.
    ``key``: the rig and the ECU authenticate with it (an authenticated profile), and the checks verify it."""
    from hil.nodes.ecu_node import EcuNode
    from hil.run.clock import RealtimeClock
    from hil.run.config import RunConfig
    from hil.wire.bus import BusSpec, open_bus

    params = RunConfig(controller_file=controller_file).load_controller(db)
    driver = SensorDriver(None, db, node, time_scale, key)    # refuses a key for a profile without SecOC
    spec = BusSpec("virtual", f"conformance-{next(_channels)}", "self-test")
    ecu_bus, driver_bus = open_bus(spec), open_bus(spec)
    driver.bus = driver_bus
    node_ = EcuNode(ecu_bus, db, params, codec=ecu_codec(db, key))
    core = node_.core
    compute = core.compute
    mutate = _mutator(variant, db, node, key) if variant else None
    state = {"first": True}

    def broken_compute(tick, now_s, frames):
        if variant == "no-safe-state" and state["first"]:
            core.supervisor.stale_names = lambda names, now: ()   # from the first tick on: never stale
            state["first"] = False
        out = compute(tick, now_s, frames)
        return mutate(out) if mutate is not None else out
    core.compute = broken_compute
    period = params.control_period_s * (1.25 if variant == "wrong-cycle-time" else 1.0)
    clock = RealtimeClock(period, time_scale)
    stop = threading.Event()
    errors: list[BaseException] = []

    def ecu_main():
        try:
            node_.run(clock, stop, 10.0)
        except BaseException as exc:  # reported below
            errors.append(exc)
    thread = threading.Thread(target=ecu_main, name="EBCM-under-test", daemon=True)
    thread.start()
    try:
        record = driver.run()
    finally:
        stop.set()
        thread.join(timeout=5.0)
        node_.close()
        ecu_bus.shutdown()
        driver_bus.shutdown()
    if errors:
        raise errors[0]
    return check_record(record, db, node, key)


def self_test(db, *, node: str = DEFAULT_NODE, time_scale: float = 1.0, key=None):
    """(checks of the built-in ECU, {variant: checks}) for the built-in and each broken variant."""
    builtin = run_builtin(db, node=node, time_scale=time_scale, key=key)
    return builtin, {variant: run_builtin(db, variant, node=node, time_scale=time_scale, key=key)
                     for variant in variants(key)}


def simulate_builtin(db, variant: str | None = None, *, node: str = DEFAULT_NODE, controller_file: str | None = None,
                     timeout_cycles: float = 3.0, key=None, rig_silences: tuple = ()):
    """The same drive in simulated time, no bus and no threads (deterministic): the ECU core's frames stamped
    with the instant of the ECU tick that computed them. For tests of the checks and the variants.

    ``rig_silences``: ``(start, end, recorded)`` [s] intervals in which the rig sends nothing, as a stall of its
    process would; a recorded one goes into the record's ``stalls`` as the realtime driver records its own."""
    from hil.nodes.ecu_side import EcuCore
    from hil.run.config import RunConfig
    from hil.run.conformance import Record

    params = RunConfig(controller_file=controller_file).load_controller(db)
    driver = SensorDriver(None, db, node, key=key)
    core = EcuCore(db, params, ecu_codec(db, key), timeout_cycles)
    mutate = _mutator(variant, db, node, key) if variant else None
    ecu_period = params.control_period_s * (1.25 if variant == "wrong-cycle-time" else 1.0)
    record = Record(stopped_input=driver.stopped.name)
    pending: list = []
    ecu_tick = 0
    started = False
    last_sent, silent = None, None
    for tick in range(driver.ticks):
        now = tick * driver.period_s
        silence = next((entry for entry in rig_silences if entry[0] <= now < entry[1]), None)
        if silence is not None:   # the rig sends nothing; the ECU goes on ticking
            silent = silence
        else:
            if silent is not None and silent[2]:
                driver.note_gap(record, last_sent, now)
            last_sent, silent = now, None
            pending += driver.frames_for(tick)
        while ecu_tick * ecu_period <= now + 1e-12:
            ecu_now = ecu_tick * ecu_period
            if not started:    # like the ECU node: start once every input is valid
                for arbitration_id, data in pending:
                    if arbitration_id in core.input_ids:
                        core.supervisor.receive(arbitration_id, data, ecu_now)
                started = core.supervisor.all_valid(core.inputs, ecu_now)
                pending = []
                ecu_tick += 1
                if started and variant == "no-safe-state":
                    core.supervisor.stale_names = lambda names, now_s: ()
                continue
            out = core.compute(ecu_tick, ecu_now, pending)
            pending = []
            for arbitration_id, data in (mutate(out) if mutate else out):
                record.frames.append((ecu_now, arbitration_id, data))
            ecu_tick += 1
    record.events = driver.events_s(lambda tick: tick * driver.period_s)
    return check_record(record, db, node, key)
