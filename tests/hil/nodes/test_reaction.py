"""The ECU's reaction timeline: written to its file as it goes (none of it held), read back equal to the
in-memory one, capped, and a line a killed ECU cut short is dropped."""
from __future__ import annotations

import pytest

from hil.nodes import reaction
from hil.nodes.reaction import REACTION_FILE, ReactionTimeline, reaction_intervals, reaction_points


def _drive(timeline: ReactionTimeline, ticks: int = 400) -> None:
    for k in range(ticks):   # a fault flag that toggles, a safe-state spell and a mode change
        safe = 100 <= k < 130
        timeline.record(k * 0.002, 5 if safe else 3, (1 if safe else 0) | (2 if k % 7 == 0 else 0), safe)


def test_a_file_backed_timeline_holds_no_points_and_reads_back_as_the_in_memory_one(tmp_path):
    memory, streamed = ReactionTimeline(), ReactionTimeline(tmp_path / REACTION_FILE)
    _drive(memory)
    _drive(streamed)
    assert streamed.points == []                       # nothing kept: constant memory over a long run
    streamed.close()
    streamed.close()                                   # idempotent (every way out closes it)
    record = streamed.to_json()
    assert record["file"] == REACTION_FILE and "points" not in record
    assert record["count"] == memory.count == len(memory.points) > 100
    points = reaction_points(record, tmp_path)
    assert points == memory.points
    assert reaction_points(memory.to_json(), tmp_path) == memory.points
    bits = {"InputStale": 1, "CrcError": 2}
    assert reaction_intervals({**record, "points": points}, bits, 0.002) == \
        reaction_intervals(memory.to_json(), bits, 0.002)


def test_each_point_is_on_disk_before_close_so_a_killed_ecu_keeps_its_reaction(tmp_path):
    memory, streamed = ReactionTimeline(), ReactionTimeline(tmp_path / REACTION_FILE)
    _drive(memory)
    _drive(streamed)
    # never closed (a SIGKILL): the file already holds every point
    assert reaction_points({"file": REACTION_FILE}, tmp_path) == memory.points
    streamed.close()


def test_the_file_is_capped_and_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(reaction, "MAX_FILE_POINTS", 10)
    timeline = ReactionTimeline(tmp_path / REACTION_FILE)
    _drive(timeline)
    timeline.close()
    record = timeline.to_json()
    assert record["truncated"] and record["count"] == 10
    assert len(reaction_points(record, tmp_path)) == 10
    assert record["end_s"] == pytest.approx(399 * 0.002)   # the end is the last tick's, capped or not


def test_a_line_cut_short_by_a_kill_is_dropped_and_a_missing_file_reads_empty(tmp_path):
    timeline = ReactionTimeline(tmp_path / REACTION_FILE)
    _drive(timeline, 50)
    timeline.close()
    path = tmp_path / REACTION_FILE
    whole = reaction_points(timeline.to_json(), tmp_path)
    path.write_text(path.read_text() + "0.1")          # a SIGKILL mid-write
    assert reaction_points(timeline.to_json(), tmp_path) == whole
    assert reaction_points(timeline.to_json(), tmp_path / "elsewhere") == []
