"""hil.wire.bus: --bus specs in python-can's terms, the default choice, and one-line errors."""
from __future__ import annotations

import pytest

from hil.wire.bus import BusSpec, check_available, open_bus, parse_bus_spec, resolve_bus, vcan_state
from hil.cli import main
from hil.errors import HilError


@pytest.mark.parametrize("spec, interface, channel", [
    ("socketcan:vcan0", "socketcan", "vcan0"),
    ("socketcan", "socketcan", "vcan0"),
    ("virtual", "virtual", "brake-hil"),
    ("virtual:rig-7", "virtual", "rig-7"),
    ("udp_multicast", "udp_multicast", "239.74.163.2"),
    ("udp_multicast:239.1.2.3", "udp_multicast", "239.1.2.3"),
])
def test_specs_use_python_can_terms(spec, interface, channel):
    parsed = parse_bus_spec(spec)
    assert (parsed.interface, parsed.channel, parsed.source) == (interface, channel, "--bus")
    assert parsed.crosses_processes is (interface != "virtual")


def test_unknown_interface_is_a_one_line_error():
    with pytest.raises(HilError, match="unknown bus interface 'carrier-pigeon'"):
        parse_bus_spec("carrier-pigeon:0")


def test_default_without_vcan0_or_config_is_the_virtual_bus(monkeypatch, tmp_path):
    for name in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    if vcan_state("vcan0") == "up":
        assert resolve_bus(None) == BusSpec("socketcan", "vcan0", "default")
    else:
        assert resolve_bus(None) == BusSpec("virtual", "brake-hil", "default")


def test_python_can_environment_is_honoured(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    spec = resolve_bus(None)
    assert (spec.interface, spec.channel, spec.source) == ("virtual", "from-env", "python-can config")


@pytest.mark.skipif(vcan_state("vcan9") != "missing", reason="vcan9 exists here")
def test_missing_socketcan_interface_names_the_commands_that_create_it():
    with pytest.raises(HilError) as info:
        check_available(parse_bus_spec("socketcan:vcan9"))
    message = str(info.value)
    assert "\n" not in message
    assert "vcan9 does not exist" in message and "ip link add dev vcan0 type vcan" in message


@pytest.mark.skipif(vcan_state("vcan0") != "missing", reason="vcan0 exists on this machine")
def test_hil_run_on_a_missing_vcan0_is_one_line_on_stderr(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)   # no --out: a default runs/ folder must never land in the checkout
    assert main(["run", "emergency", "--bus", "socketcan:vcan0", "--no-report", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hil: error: CAN interface vcan0 does not exist")


def test_virtual_buses_of_one_channel_see_each_other():
    import can

    spec = BusSpec("virtual", "test-bus-module", "test")
    sender, receiver = open_bus(spec), open_bus(spec)
    try:
        sender.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
        message = receiver.recv(timeout=1.0)
        assert message is not None and message.arbitration_id == 0x123 and bytes(message.data) == b"\x01\x02"
    finally:
        sender.shutdown()
        receiver.shutdown()


@pytest.mark.parametrize("args, fragment", [
    (["sim", "nosuch"], "unknown scenario 'nosuch' (known: emergency, us06, us06-full, cycle, locked)"),
    (["sim", "emergency", "--surface", "mud"], "unknown surface 'mud'"),
    (["run", "emergency", "--bus", "virtual", "--time-scale", "0"], "--time-scale must be in"),
])
def test_bad_input_is_one_line(capsys, tmp_path, args, fragment):
    assert main(args + ["--out", str(tmp_path / "x"), "--no-report", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]
