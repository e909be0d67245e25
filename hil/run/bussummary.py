"""The summary of a bus run: the node traces merged into trace.csv, frame counters, timing figures."""
from __future__ import annotations

import numpy as np

from hil.nodes.streamstats import StreamStats, is_stream_stats
from hil.nodes.trace import TRACE_COLUMNS
from hil.run.metadata import run_summary, streamed_run_summary
from hil.wire.dbc import cycle_time_s
from hil.wire.signals import rig_messages


def merge_traces(plant: dict[str, np.ndarray], ecu: dict[str, np.ndarray], clock: str) -> dict[str, np.ndarray]:
    """trace.csv columns: plant rows with the ECU's terms of the same tick (lockstep) or latest by wall time.

    In realtime the two nodes run on separate clocks; their rows are joined on the one time base
    they share, monotonic wall time (``wall_s``): each plant row takes the ECU's latest row.
    """
    rows = len(plant["tick"])
    if clock == "lockstep":
        index = np.searchsorted(ecu["tick"], plant["tick"])
        index = np.clip(index, 0, max(len(ecu["tick"]) - 1, 0))
        matched = (len(ecu["tick"]) > 0) & (ecu["tick"][index] == plant["tick"]) if len(ecu["tick"]) else np.zeros(rows, bool)
    else:
        index = np.searchsorted(ecu["wall_s"], plant["wall_s"], side="right") - 1
        matched = index >= 0
        index = np.clip(index, 0, max(len(ecu["wall_s"]) - 1, 0))
    trace = {}
    for name in TRACE_COLUMNS:
        if name in plant:
            trace[name] = plant[name]
        elif len(ecu.get(name, ())):
            trace[name] = np.where(matched, ecu[name][index], 0.0)
        else:
            trace[name] = np.zeros(rows)
    return trace


def message_cycle_times_ms(intervals: dict, db) -> dict:
    """Per periodic message, the summary of the intervals between consecutive logged frames [ms of the
    log's time base] (:class:`hil.nodes.streamstats.StreamStats`, fixed size)."""
    cycle_ms = {}
    for message in db.messages:
        stamps = intervals.get(message.frame_id)
        if message.cycle_time and stamps is not None and stamps.count > 1:
            cycle_ms[message.name] = stamps.intervals
    return cycle_ms


def frame_counters(plant_stats: dict, ecu_stats: dict, logger, estimation: bool = False) -> dict:
    """Per message: what its sender put on the bus and what its receiver did with it.

    ``sent``: frames of that message on the bus, as the rig's logger saw them (so the frames the
    kernel's broadcast manager sent for the plant count too). At the receiver (the ECU for sensor
    frames, the plant for commands, the rig's logger for the status frames): ``received`` (accepted),
    ``rejected`` (bad CRC, repeated counter, wrong length) and ``dropped`` (frames the alive counter
    says were lost). ``sent - received - rejected`` is what was lost or still in flight at the end.
    """
    on_bus = {}
    for message in logger.codec.db.messages:
        on_bus[message.name] = logger.frames_with_id(message.frame_id)
    counters = {}
    rig = rig_messages(logger.codec.db)
    sensors = rig.sensors(estimation)   # the run's sensor set (``estimation``: the car's)
    for name in list(sensors) + list(rig.command) + list(rig.status):
        if name in rig.status:
            rx = logger.codec.stats().get("rx", {}).get(name, {})
        else:
            receiver = ecu_stats if name in sensors else plant_stats
            rx = receiver.get("codec", {}).get("rx", {}).get(name, {})
        counters[name] = {
            "sender": "plant" if name in sensors else "ecu",
            "receiver": "ecu" if name in sensors else ("plant" if name in rig.command else "rig"),
            "sent": on_bus.get(name, 0),
            "received": rx.get("received", 0),
            "dropped": rx.get("lost_frames", 0),
            "rejected": rx.get("rejected_crc", 0) + rx.get("repeated", 0) + rx.get("malformed", 0)
                          + rx.get("rejected_secoc", 0),
        }
    return counters


def _percentile(summary, q: float) -> float | None:
    """The q-th percentile of a node's stats entry: a StreamStats summary (or an older file's list)."""
    if is_stream_stats(summary):
        return StreamStats.from_dict(summary).percentile(q)
    return float(np.percentile(np.abs(summary), q)) if summary is not None and len(summary) else None


def bus_summary(setup, *, bus: str, clock: str, time_scale: float, trace, plant_stats: dict, ecu_stats: dict,
                logger, loop_wall_s: float, log_time_base: str, stream=None) -> tuple[dict, dict]:
    """(summary.json, timing.json) of a bus run.

    ``log_time_base``: "simulated" when the log's timestamps are simulated time (single-thread
    lockstep), "wall" when they are wall-clock receive times (threads and processes). ``stream``: the
    finished :class:`~hil.analysis.streammetrics.TraceSummary` of a streamed run (``trace`` None).
    """
    if stream is not None:
        summary = streamed_run_summary(setup, stream)
        duration_s = float(summary["duration_s"])
    else:
        summary = run_summary(setup, trace)
        duration_s = float(trace["time_s"][-1]) if len(trace["time_s"]) else 0.0
    compute = ecu_stats.get("compute_us")
    lateness = ecu_stats.get("lateness_abs_us", ecu_stats.get("lateness_us"))
    cycle_ms = message_cycle_times_ms(logger.intervals, setup.db)
    # the cycle each message should show in the log's time base: GenMsgCycleTime in simulated time;
    # in wall time GenMsgCycleTime / K in realtime, and in a lockstep run (as fast as the handshake
    # allows) the cycle shrinks by the run's own speed-up
    if log_time_base == "simulated":
        wall_per_sim = 1.0
    elif clock == "realtime":
        wall_per_sim = 1.0 / time_scale
    else:
        wall_per_sim = loop_wall_s / duration_s if duration_s > 0 else 1.0
    expected_ms = {name: cycle_time_s(setup.db, name) * 1e3 * wall_per_sim for name in cycle_ms}
    summary.update({
        "bus": bus,
        "clock": clock,
        "time_scale": time_scale,
        "log_time_base": log_time_base,
        "plant_finished": plant_stats.get("finished", False),
        "tick_latency_p50_us": _percentile(compute, 50),
        "tick_latency_p99_us": _percentile(compute, 99),
        "cycle_jitter_p99_us": _percentile(lateness, 99),
        "deadline_misses": int(ecu_stats.get("deadline_misses", 0)) + int(plant_stats.get("deadline_misses", 0)),
        "deadline_misses_ecu": ecu_stats.get("deadline_misses"),
        "deadline_misses_plant": plant_stats.get("deadline_misses"),
        "ecu_safe_state_ticks": ecu_stats.get("safe_state_ticks"),
        "controller_faults": ecu_stats.get("controller"),
        "plant_safe_state_ticks": plant_stats.get("safe_state_ticks"),
        "startup_wait_s": plant_stats.get("startup_wait_s"),
        "logged_frames": logger.count,
        "logger_socket_drops": getattr(logger, "socket_drops", None),
        "logger_receive_buffer_bytes": getattr(logger, "receive_buffer_bytes", None),
        # udp_multicast datagrams that held no frame (the logger's reader counts them; None on other buses)
        "logger_undecodable_datagrams": getattr(getattr(logger, "reader", None), "undecodable", None),
        "loop_wall_s": loop_wall_s,
        "frames": frame_counters(plant_stats, ecu_stats, logger, bool(getattr(setup.settings, "estimation", False))),
        "cycle_time_median_ms": {name: stats.percentile(50) for name, stats in cycle_ms.items()},
    })
    # fixed-size summaries (StreamStats.to_dict: count, min, max, mean, percentiles, the bins in use)
    timing = {"tick_latency_summary_us": compute if is_stream_stats(compute) else None,
              "cycle_time_summary_ms": {name: stats.to_dict() for name, stats in cycle_ms.items()},
              "expected_cycle_ms": expected_ms,
              "clock": clock, "log_time_base": log_time_base, "wall_per_simulated_s": wall_per_sim}
    return summary, timing
