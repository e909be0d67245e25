"""Bounded bus logs with python-can's machinery: gzip, size rotation, every piece readable by the usual tools."""
from __future__ import annotations

import gzip
import json
import subprocess
import sys

import can
import cantools
import pytest

from hil.cli import main
from hil.run.logger import log_pieces
from hil.wire.dbc import default_dbc_path


def _run(tmp_path, name, *options):
    out = tmp_path / name
    assert main(["run", "emergency", "--bus", f"virtual:rotation-{name}", "--clock", "lockstep", "--out", str(out),
                 "--no-report", "--quiet", *options]) == 0
    return out, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("rotation")
    return {"plain": _run(tmp_path, "plain"),
            "gz": _run(tmp_path, "gz", "--bus-log", "gz"),
            "rotated": _run(tmp_path, "rotated", "--bus-log-rotate", "0.1"),
            "rotated-gz": _run(tmp_path, "rotated-gz", "--bus-log", "gz", "--bus-log-rotate", "0.1"),
            "none": _run(tmp_path, "none", "--bus-log", "none")}


def _text(path) -> bytes:
    return gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()


def _frames(text: bytes) -> list[bytes]:
    """candump -L lines without the channel (each run had its own virtual channel)."""
    return [b" ".join(line.split()[::2]) for line in text.splitlines()]


@pytest.mark.parametrize("kind", ["gz", "rotated", "rotated-gz"])
def test_pieces_hold_exactly_the_plain_log(runs, kind):
    plain_out, plain = runs["plain"]
    out, summary = runs[kind]
    pieces = [out / name for name in summary["bus_log_pieces"]]
    assert pieces == log_pieces(out / summary["bus_log"])
    if kind.startswith("rotated"):
        assert len(pieces) >= 3 and all(piece.name.startswith("bus_") for piece in pieces[:-1])
        # python-can rotates once a piece holds 0.1 MB of candump text (checked after each tick's frames)
        assert all(0.1e6 <= len(_text(piece)) < 0.1e6 + 1000 for piece in pieces[:-1])
    if kind.endswith("gz"):
        assert all(piece.suffix == ".gz" and piece.read_bytes()[:2] == b"\x1f\x8b" for piece in pieces)
    assert _frames(b"".join(_text(piece) for piece in pieces)) == _frames((plain_out / "bus.log").read_bytes())
    assert summary["logged_frames"] == plain["logged_frames"] and summary["frames"] == plain["frames"]


def test_every_piece_reads_with_can_player_reader_and_cantools(runs):
    out, summary = runs["rotated-gz"]
    total = 0
    for name in summary["bus_log_pieces"]:
        piece = out / name
        frames = list(can.LogReader(str(piece)))          # what python -m can.player reads
        total += len(frames)
        zcat = subprocess.run(["zcat", str(piece)], capture_output=True, check=True)
        decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(default_dbc_path())],
                                 input=zcat.stdout, capture_output=True, check=True)
        lines = decoded.stdout.decode().splitlines()
        assert len(lines) == len(frames) and all(" :: " in line for line in lines), name
    assert total == summary["logged_frames"]


def test_can_player_replays_a_gz_piece(runs):
    out, summary = runs["gz"]
    result = subprocess.run([sys.executable, "-m", "can.player", "-v", "-i", "virtual", "-c", "replay-check",
                             str(out / summary["bus_log"])], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    replayed = [line for line in result.stdout.splitlines() if "ID:" in line]
    assert len(replayed) == summary["logged_frames"]


def test_no_bus_log_still_counts_every_frame(runs):
    out, summary = runs["none"]
    assert summary["bus_log"] is None and summary["bus_log_pieces"] == []
    assert not list(out.glob("bus*"))
    assert summary["frames"] == runs["plain"][1]["frames"]


def test_force_clears_the_pieces(tmp_path):
    out, first = _run(tmp_path, "again", "--bus-log", "gz", "--bus-log-rotate", "0.1")
    assert len(first["bus_log_pieces"]) > 1
    assert main(["run", "emergency", "--bus", "virtual:rotation-again2", "--clock", "lockstep", "--out", str(out),
                 "--no-report", "--quiet", "--force"]) == 0
    assert sorted(path.name for path in out.glob("bus*")) == ["bus.log"]


@pytest.mark.parametrize("kind", ["rotated", "rotated-gz"])
def test_a_replayed_rotated_log_counts_every_piece(runs, kind):
    """What an interrupted run's salvage (and `hil report` on a by-hand pair) reads back: all the pieces,
    oldest first, not the newest alone."""
    from hil.run.logger import BusLogger

    out, summary = runs[kind]
    notes: list[str] = []
    logger = BusLogger.replay(out / summary["bus_log"], cantools.database.load_file(str(default_dbc_path())), notes)
    assert logger is not None and notes == []
    assert logger.count == summary["logged_frames"] > len(_frames(_text(out / summary["bus_log"])))
