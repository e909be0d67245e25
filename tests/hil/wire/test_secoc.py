"""SecOC-style authentication of the FD profile: the MAC is AUTOSAR's, the window is the documented one,
forgeries and replays never pass (100 000 attack frames), and the key never reaches a run folder."""
from __future__ import annotations

import pickle
import random
import subprocess
import sys
from pathlib import Path

import pytest
from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms

from hil.errors import HilError
from hil.wire.codec import FrameCodec
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.fastcodec import profile2_crc
from hil.wire.secoc import KEY_ENV, SecOC, SecocKey, load_key, parse_key, secoc_profile

FD_DBC = Path(default_dbc_path()).with_name("brake_hil_fd.dbc")
DB = load_dbc(FD_DBC)
PROFILE = secoc_profile(DB)
KEY_HEX = "2b7e151628aed2a6abf7158809cf4f3c"     # the AES-128 key of RFC 4493's CMAC examples
KEY = SecocKey(bytes.fromhex(KEY_HEX))
WINDOW = PROFILE.window


def _codec(key=KEY) -> FrameCodec:
    codec = FrameCodec(DB)
    codec.attach_secoc(SecOC(PROFILE, key))
    return codec


def _payload(name: str, rng: random.Random) -> dict[str, float]:
    message = DB.get_message_by_name(name)
    values = {}
    for signal_name in FrameCodec(DB).payload_signals(name):
        signal = message.get_signal_by_name(signal_name)
        values[signal_name] = rng.uniform(signal.minimum, signal.maximum)
    return values


def _independent_cmac(data: bytes) -> bytes:
    context = cmac.CMAC(algorithms.AES(bytes.fromhex(KEY_HEX)))
    context.update(data)
    return context.finalize()


def test_cmac_is_rfc_4493():
    # RFC 4493, example 2 (16-byte message): the primitive the MAC is built on
    assert _independent_cmac(bytes.fromhex("6bc1bee22e409f96e93d7e117393172a")).hex() == \
        "070a16b46b4d4144f79bdd9dd04a287c"


@pytest.mark.parametrize("name", sorted(PROFILE.messages))
def test_mac_is_truncated_cmac_over_data_id_authentic_pdu_and_full_freshness(name):
    rng = random.Random(name)
    codec = _codec()
    layout = PROFILE.messages[name]
    message = DB.get_message_by_name(name)
    for freshness in range(1, 4):
        frame_id, data = codec.encode(name, _payload(name, rng), clamp=True)
        authentic = data[:layout.authentic_length]
        expected = _independent_cmac(layout.data_id.to_bytes(2, "big") + authentic + freshness.to_bytes(8, "big"))
        decoded = message.decode(data, decode_choices=False)
        assert decoded[f"{name}_Freshness"] == freshness % 65536
        assert decoded[f"{name}_MAC"] == int.from_bytes(expected[:4], "big")
        assert (frame_id, len(data)) == (message.frame_id, message.length)


def test_acceptance_window_and_the_counted_reasons():
    rng = random.Random(3)
    sender, receiver = _codec(), _codec()
    frames = [sender.encode("EBCM_BrakeCmd", _payload("EBCM_BrakeCmd", rng)) for _ in range(2 * WINDOW + 5)]
    assert receiver.decode(*frames[0], 0.0) is not None                  # FV 1 after 0
    assert receiver.decode(*frames[0], 0.0) is None                      # the same again: replayed
    assert receiver.decode(*frames[WINDOW], 0.0) is not None             # FV 1 + W: the window's far edge
    assert receiver.decode(*frames[WINDOW - 1], 0.0) is None             # older than the last: replayed
    assert receiver.decode(*frames[2 * WINDOW + 2], 0.0) is None         # more than W ahead: out of window
    assert receiver.decode(*frames[WINDOW + 1], 0.0) is not None
    counters = receiver.stats()["secoc"]["messages"]["EBCM_BrakeCmd"]
    assert counters == {"accepted": 3, "mac_failed": 0, "replayed": 2, "out_of_window": 1, "sent": 0}
    assert receiver.stats()["rx"]["EBCM_BrakeCmd"]["rejected_secoc"] == 3


def test_the_mac_covers_all_64_freshness_bits():
    """A frame recorded 2**16 transmissions earlier has the same 16 freshness bits in the frame: the MAC fails."""
    rng = random.Random(4)
    sender, receiver = _codec(), _codec()
    values = _payload("DRV_Pedals", rng)
    frames = [sender.encode("DRV_Pedals", values) for _ in range(65536 + 2)]
    for frame in frames[:65536]:
        assert receiver.decode(*frame, 0.0) is not None
    # the receiver's last FV is 65536 (low bits 0); frame 0 (FV 1) and frame 65537 (FV 65538) share
    # low bits with FVs 65537 / 65538: the old one fails the MAC, the genuine one passes
    assert receiver.decode(*frames[0], 0.0) is None
    assert receiver.stats()["secoc"]["messages"]["DRV_Pedals"]["mac_failed"] == 1
    assert receiver.decode(*frames[65536], 0.0) is not None


def test_100000_attack_frames_none_accepted_and_every_genuine_frame_is():
    """Random payloads, one-bit flips of genuine frames, replays of recorded genuine frames, stale and
    far-future freshness (with a MAC valid for it), and frames with a valid E2E CRC made without the key."""
    rng = random.Random(2026)
    names = sorted(PROFILE.messages)
    sender, receiver = _codec(), _codec()
    keyless = _codec(key=None)                       # an attacker: the DBC, the E2E data IDs, no key
    minted = {name: SecOC(PROFILE, KEY) for name in names}   # a MAC oracle, to isolate the freshness rule
    recorded: list[tuple[int, bytes]] = []
    accepted = genuine = 0
    attacks = {"random": 0, "bit_flip": 0, "replay": 0, "stale": 0, "future": 0, "no_key": 0}

    def attack(kind: str, frame_id: int, data: bytes) -> None:
        nonlocal accepted
        attacks[kind] += 1
        if receiver.decode(frame_id, data, 0.0) is not None:
            accepted += 1

    while sum(attacks.values()) < 100_000:
        name = rng.choice(names)
        layout = PROFILE.messages[name]
        frame_id, data = sender.encode(name, _payload(name, rng), clamp=True)
        for bit in rng.sample(range(8 * len(data)), 3):                  # one-bit flips of the next genuine frame
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            attack("bit_flip", frame_id, bytes(flipped))
        for _ in range(2):
            attack("random", frame_id, rng.randbytes(len(data)))
        forged = keyless.encode(name, _payload(name, rng), clamp=True)[1]   # valid E2E CRC, zero trailer
        last = receiver.secoc._by_id[frame_id].rx_last
        fresh = (last + 1) % 65536
        forged = bytearray(forged)
        forged[layout.authentic_length:layout.authentic_length + 2] = fresh.to_bytes(2, "little")
        forged[layout.authentic_length + 2:] = rng.randbytes(layout.mac_bytes)
        assert profile2_crc(bytes(forged[:layout.authentic_length]), DB.get_message_by_name(name).dbc.attributes[
            "E2E_DataID"].value) == forged[0]
        attack("no_key", frame_id, bytes(forged))
        # a correctly MACed frame whose freshness is stale (at or behind the last) or far ahead (> W)
        oracle = minted[name]._by_name[name]
        for kind, value in (("stale", last - rng.randrange(0, 3 * WINDOW) if last > 3 * WINDOW else last),
                            ("future", last + WINDOW + 1 + rng.randrange(0, 20_000))):
            if value < 0:
                continue
            authentic = data[:layout.authentic_length]
            frame = authentic + (value % 65536).to_bytes(2, "little") + oracle.mac(authentic, value)
            attack(kind, frame_id, frame)
        if recorded and rng.random() < 0.9:
            attack("replay", *rng.choice(recorded))
        assert receiver.decode(frame_id, data, 0.0) is not None, name    # the genuine frame still passes
        genuine += 1
        recorded.append((frame_id, data))
    assert sum(attacks.values()) >= 100_000 and min(attacks.values()) > 5_000, attacks
    assert accepted == 0, attacks
    counters = receiver.stats()["secoc"]["messages"]
    assert sum(c["accepted"] for c in counters.values()) == genuine
    rejected = sum(c["mac_failed"] + c["replayed"] + c["out_of_window"] for c in counters.values())
    assert rejected == sum(attacks.values())
    assert all(c["mac_failed"] > 0 and c["replayed"] > 0 and c["out_of_window"] > 0 for c in counters.values())


def test_key_parsing():
    assert parse_key(" 2b7e1516 28aed2a6\nabf71588 09cf4f3c\n", "x").hex() == KEY_HEX
    assert parse_key(KEY_HEX.upper(), "x").hex() == KEY_HEX
    for bad in ("", "2b7e", KEY_HEX + "00", "g" * 32, KEY_HEX[:-1] + "z"):
        with pytest.raises(HilError) as caught:
            parse_key(bad, "--key k.txt")
        message = str(caught.value)
        assert message.startswith("--key k.txt: not a 128-bit key") and "\n" not in message
        assert KEY_HEX[:8] not in message           # the text of a (near-)key is never echoed
    assert load_key(None, environ={}) is None
    assert load_key(None, environ={KEY_ENV: KEY_HEX}).hex() == KEY_HEX
    with pytest.raises(HilError, match=rf"^\${KEY_ENV}: not a 128-bit key"):
        load_key(None, environ={KEY_ENV: "123"})


def test_a_key_never_shows_its_bytes():
    assert KEY_HEX not in repr(KEY) and KEY_HEX not in str(KEY) and KEY_HEX not in f"{KEY}"
    with pytest.raises(TypeError):
        pickle.dumps(KEY)


def _hil(cwd: Path, *args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil", *args], cwd=cwd, capture_output=True, text=True, timeout=600,
                          env=env)


@pytest.mark.parametrize("bad", ["missing", "malformed", "classical"])
def test_a_bad_key_is_one_line_exit_2_and_leaves_nothing(tmp_path, bad):
    (tmp_path / "k.txt").write_text("not a key\n" if bad == "malformed" else KEY_HEX)
    key = "nope.txt" if bad == "missing" else "k.txt"
    dbc = [] if bad == "classical" else ["--dbc", str(FD_DBC)]
    result = _hil(tmp_path, "sim", "emergency", *dbc, "--key", key, "--out", "run")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: --key "), result.stderr
    assert not (tmp_path / "run").exists()


def test_the_key_never_reaches_a_run_folder_or_the_output(tmp_path):
    import os

    key_file = tmp_path / "secret.key"
    key_file.write_text(KEY_HEX + "\n")
    env = {**os.environ, KEY_ENV: KEY_HEX}
    runs = [("file", ["--key", str(key_file)], None), ("env", [], env)]
    for label, extra, environ in runs:
        result = _hil(tmp_path, "run", "emergency", "--dbc", str(FD_DBC), "--bus", "virtual", "--clock", "lockstep",
                      "--quiet", "--out", label, *extra, env=environ)
        assert result.returncode == 0, result.stderr
        assert "SecOC" in result.stdout and "authenticated (AES-128-CMAC)" in result.stdout
        needles = [KEY_HEX, KEY_HEX.upper(), bytes.fromhex(KEY_HEX)]
        for path in (tmp_path / label).rglob("*"):
            if path.is_file():
                content = path.read_bytes()
                for needle in needles:
                    needle = needle if isinstance(needle, bytes) else needle.encode()
                    assert needle not in content, (label, path.name)
        assert KEY_HEX not in result.stdout + result.stderr
        assert KEY_HEX.upper() not in result.stdout + result.stderr


def test_without_a_key_the_summary_says_unauthenticated(tmp_path):
    import json
    import os

    env = {name: value for name, value in os.environ.items() if name != KEY_ENV}
    result = _hil(tmp_path, "sim", "emergency", "--dbc", str(FD_DBC), "--quantize", "--quiet", "--no-report",
                  "--out", "run", env=env)
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["secoc"] == "unauthenticated (no key)"
    assert "unauthenticated (no key)" in result.stdout
