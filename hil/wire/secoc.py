"""Authenticated frames, AUTOSAR SecOC style: AES-128-CMAC, a truncated MAC and a freshness value.

Layout (declared in the DBC, as the E2E layout is): a message is authenticated iff it has the
signals ``<Msg>_Freshness`` and ``<Msg>_MAC``, in this order, byte-aligned, Intel, unsigned raw
fields, the MAC ending the frame. Everything before the freshness field is the *authentic PDU*
(the E2E CRC covers it alone; see :func:`hil.wire.e2e.e2e_layout`). Message attribute
``SecOC_DataID`` (16 bit) names the PDU in the MAC; the database attributes
``SecOC_FreshnessValueLength`` (bits of the full freshness value, 64) and
``SecOC_AcceptanceWindow`` (W, frames) complete it.

Sender: the n-th transmission of a message carries the freshness value FV = n (a per-message
counter from 1, AUTOSAR's counter-based freshness). It writes the FV's low bits into
``<Msg>_Freshness`` and, into ``<Msg>_MAC``, the most significant ``mac_bits`` of::

    MAC = AES-128-CMAC(key, DataID (2 bytes, big-endian) || authentic PDU || FV (8 bytes, big-endian))

(``MAC`` signal value = the first 4 bytes of the CMAC read as a big-endian integer). In lockstep
the sequence of transmissions is a function of the tick sequence, so the freshness values are too,
and runs stay bit for bit reproducible.

Receiver, per message, with L = the last accepted FV (0 before the first): from the received low
bits t it forms the smallest FV > L with those low bits, i.e. ``L + delta`` with
``delta = (t - L) mod 2**b``, and

* ``replayed``: delta == 0 or delta >= 2**b - W (the value is the last one or up to W behind it);
* ``out_of_window``: W < delta < 2**b - W (stale beyond W, or more than W ahead: far future);
* ``mac_failed``: the MAC does not verify for FV = L + delta (a forgery, a bit flip, no key);
* otherwise accepted, and L becomes L + delta.

So an accepted frame always has L < FV <= L + W: up to W - 1 consecutive lost frames are
tolerated. The MAC covers the full 64-bit FV, so a frame recorded 2**b transmissions earlier (same
low bits) fails the MAC. Limits: the freshness is not tied to time (a frame delayed, but never
delivered before, is accepted within W); a receiver restarted mid-run starts again from L = 0.

Key: 128 bit, from ``--key FILE`` (32 hex digits, whitespace ignored) or the environment variable
:data:`KEY_ENV`. :class:`SecocKey` never shows its bytes (``repr``/``str`` are redacted) and is
passed to node processes by the environment, never on a command line or into a run folder.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from hil.errors import HilError
from hil.wire.dbc import dbc_label

KEY_ENV = "HIL_SECOC_KEY"
FRESHNESS_SUFFIX = "_Freshness"
MAC_SUFFIX = "_MAC"
CMAC_BYTES = 16


class SecocKey:
    """A 128-bit AES key whose bytes never appear in a repr, a str, a log or a pickle."""

    __slots__ = ("_key",)

    def __init__(self, key: bytes) -> None:
        if len(key) != 16:
            raise HilError("SecOC key: must be 128 bits (16 bytes)")
        object.__setattr__(self, "_key", bytes(key))

    def __repr__(self) -> str:
        return "SecocKey(<redacted>)"

    __str__ = __repr__

    def __reduce__(self):
        raise TypeError("a SecocKey is not serialised (pass it by the environment)")

    def hex(self) -> str:
        """The key as 32 hex digits: only for handing it to a child process's environment."""
        return self._key.hex()

    def cmac(self):
        """A fresh AES-128-CMAC context on this key (copy it per MAC: the key schedule is done once)."""
        from cryptography.hazmat.primitives import cmac
        from cryptography.hazmat.primitives.ciphers import algorithms

        return cmac.CMAC(algorithms.AES(self._key))


_HEX_KEY = re.compile(r"[0-9a-fA-F]{32}")


def parse_key(text: str, where: str) -> SecocKey:
    """A key from 32 hex digits (whitespace anywhere ignored); a one-line HilError naming ``where``."""
    digits = "".join(text.split())
    if not _HEX_KEY.fullmatch(digits):
        # never echo the text: it may be (most of) a key
        raise HilError(f"{where}: not a 128-bit key (expected 32 hex digits, whitespace ignored; "
                       f"found {len(digits)} non-blank characters)")
    return SecocKey(bytes.fromhex(digits))


def load_key(path: Path | str | None, environ=None) -> SecocKey | None:
    """The key from ``path`` (``--key FILE``), else from ``$HIL_SECOC_KEY``, else None (unauthenticated)."""
    environ = os.environ if environ is None else environ
    if path is not None:
        path = Path(path)
        if path.is_dir():
            raise HilError(f"--key {path}: is a directory")
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise HilError(f"--key {path}: not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise HilError(f"--key {path}: cannot read ({type(exc).__name__})") from None
        return parse_key(text, f"--key {path}")
    value = environ.get(KEY_ENV)
    if value is None or not value.strip():
        return None
    return parse_key(value, f"${KEY_ENV}")


# -- layout (from cantools' model of the DBC) ----------------------------------------------------------


def secoc_trailer(message) -> tuple[int, str, str] | None:
    """``(authentic_length, freshness_signal, mac_signal)`` of an authenticated message, else None.

    Raises HilError (without the file name; the codec prefixes it) for a malformed layout.
    """
    names = {signal.name: signal for signal in message.signals}
    fv_name, mac_name = message.name + FRESHNESS_SUFFIX, message.name + MAC_SUFFIX
    if fv_name not in names and mac_name not in names:
        return None
    if fv_name not in names or mac_name not in names:
        raise HilError(f"CAN message {message.name} needs both {fv_name} and {mac_name} (SecOC)")
    fv, mac = names[fv_name], names[mac_name]
    for signal in (fv, mac):
        if (signal.byte_order != "little_endian" or signal.is_signed or signal.conversion.is_float
                or signal.scale != 1 or signal.offset != 0 or signal.start % 8 or signal.length % 8):
            raise HilError(f"CAN message {message.name}: {signal.name} must be a byte-aligned Intel unsigned raw "
                           "field (SecOC)")
    if mac.start != fv.start + fv.length or mac.start + mac.length != 8 * message.length:
        raise HilError(f"CAN message {message.name}: {mac_name} must follow {fv_name} and end the frame (SecOC)")
    if not 8 <= fv.length <= 64 or not 8 <= mac.length <= 8 * CMAC_BYTES:
        raise HilError(f"CAN message {message.name}: SecOC freshness/MAC lengths out of range")
    data_id = message.dbc.attributes.get("SecOC_DataID") if message.dbc else None
    if data_id is None:
        raise HilError(f"CAN message {message.name} is authenticated but sets no SecOC_DataID")
    return fv.start // 8, fv_name, mac_name


@dataclass(frozen=True)
class SecocLayout:
    """SecOC protection of one message, as declared in the DBC."""

    name: str
    frame_id: int
    data_id: int                 # SecOC_DataID, 16 bit
    authentic_length: int        # bytes before the freshness field
    freshness_bytes: int         # truncated freshness in the frame
    mac_bytes: int               # truncated MAC in the frame
    length: int                  # frame bytes


@dataclass(frozen=True)
class SecocProfile:
    """The database-wide SecOC settings and every authenticated message."""

    freshness_value_bits: int    # full freshness value (SecOC_FreshnessValueLength)
    window: int                  # SecOC_AcceptanceWindow W
    messages: dict[str, SecocLayout]


def secoc_profile(db) -> SecocProfile | None:
    """The DBC's SecOC profile, or None when no message is authenticated."""
    layouts = {}
    for message in db.messages:
        try:
            trailer = secoc_trailer(message)
        except HilError as exc:
            raise HilError(f"{dbc_label(db)}: {exc}") from None
        if trailer is None:
            continue
        authentic, fv_name, mac_name = trailer
        data_id = int(message.dbc.attributes["SecOC_DataID"].value)
        if not 0 <= data_id <= 0xFFFF:
            raise HilError(f"{dbc_label(db)}: CAN message {message.name}: SecOC_DataID {data_id} is not 16 bit")
        fv, mac = message.get_signal_by_name(fv_name), message.get_signal_by_name(mac_name)
        layouts[message.name] = SecocLayout(message.name, message.frame_id, data_id, authentic, fv.length // 8,
                                            mac.length // 8, message.length)
    if not layouts:
        return None
    ids = [layout.data_id for layout in layouts.values()]
    if len(ids) != len(set(ids)):
        raise HilError(f"{dbc_label(db)}: SecOC_DataID values are not unique")
    attributes = db.dbc.attributes if db.dbc else {}
    values = {}
    for name in ("SecOC_FreshnessValueLength", "SecOC_AcceptanceWindow"):
        if name not in attributes:
            raise HilError(f"{dbc_label(db)}: authenticated messages but no {name} attribute")
        values[name] = int(attributes[name].value)
    bits, window = values["SecOC_FreshnessValueLength"], values["SecOC_AcceptanceWindow"]
    if bits != 64:
        raise HilError(f"{dbc_label(db)}: SecOC_FreshnessValueLength must be 64 (got {bits})")
    smallest = min(layout.freshness_bytes for layout in layouts.values())
    if not 1 <= window < (1 << (8 * smallest)) // 2:
        raise HilError(f"{dbc_label(db)}: SecOC_AcceptanceWindow {window} must be in 1..{(1 << (8 * smallest)) // 2 - 1}")
    return SecocProfile(bits, window, layouts)


# -- the authenticator ----------------------------------------------------------------------------------


@dataclass
class SecocCounters:
    """Per-message receive decisions of the SecOC verification."""

    accepted: int = 0
    mac_failed: int = 0
    replayed: int = 0
    out_of_window: int = 0


class _Channel:
    """One authenticated message: its layout, the MAC prefix, the tx freshness and the rx state."""

    __slots__ = ("layout", "prefix", "fv_slice", "mac_slice", "tx_fresh", "rx_last", "counters", "modulus",
                 "window", "mac_len", "cmac")

    def __init__(self, layout: SecocLayout, window: int, cmac) -> None:
        self.layout = layout
        self.prefix = layout.data_id.to_bytes(2, "big")
        auth = layout.authentic_length
        self.fv_slice = slice(auth, auth + layout.freshness_bytes)
        self.mac_slice = slice(auth + layout.freshness_bytes, layout.length)
        self.modulus = 1 << (8 * layout.freshness_bytes)
        self.window = window
        self.mac_len = layout.mac_bytes
        self.tx_fresh = 0
        self.rx_last = 0
        self.counters = SecocCounters()
        self.cmac = cmac

    def mac(self, authentic: bytes, freshness: int) -> bytes:
        """The truncated MAC as it sits in the frame (Intel order of the big-endian MAC prefix)."""
        context = self.cmac.copy()
        context.update(self.prefix + authentic + freshness.to_bytes(8, "big"))
        return context.finalize()[:self.mac_len][::-1]


class SecOC:
    """Protect what a node sends and verify what it receives, for every authenticated message of a DBC.

    ``key`` None: nothing is authenticated (the trailer stays zero and receivers do not check it);
    :attr:`authenticated` says which. One instance per node (it holds the tx/rx freshness state).
    """

    def __init__(self, profile: SecocProfile, key: SecocKey | None) -> None:
        self.profile = profile
        self.authenticated = key is not None
        template = key.cmac() if key is not None else None
        self._by_name = {name: _Channel(layout, profile.window, template) for name, layout in profile.messages.items()}
        self._by_id = {channel.layout.frame_id: channel for channel in self._by_name.values()}

    def messages(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def protect(self, name: str, data: bytes) -> bytes:
        """``data`` (authentic PDU + zero trailer) with the next freshness value and its MAC filled in."""
        channel = self._by_name[name]
        channel.tx_fresh = fresh = channel.tx_fresh + 1
        layout = channel.layout
        authentic = data[:layout.authentic_length]
        return (authentic + (fresh % channel.modulus).to_bytes(layout.freshness_bytes, "little")
                + channel.mac(authentic, fresh))

    def verify(self, frame_id: int, data: bytes) -> bool:
        """Whether a received frame (of the right length) is authentic and fresh; counts the reason."""
        channel = self._by_id[frame_id]
        counters = channel.counters
        last = channel.rx_last
        modulus = channel.modulus
        delta = (int.from_bytes(data[channel.fv_slice], "little") - last) % modulus
        if delta == 0 or delta >= modulus - channel.window:
            counters.replayed += 1
            return False
        if delta > channel.window:
            counters.out_of_window += 1
            return False
        fresh = last + delta
        authentic = data[:channel.layout.authentic_length]
        if channel.mac(authentic, fresh) != data[channel.mac_slice]:
            counters.mac_failed += 1
            return False
        channel.rx_last = fresh
        counters.accepted += 1
        return True

    def mac_matches(self, name: str, data: bytes, freshness: int) -> bool:
        """Whether the MAC in ``data`` (a frame of message ``name``) is the one for the full freshness value
        ``freshness``; no receiver state changes (a checker's view: freshness and MAC judged apart)."""
        channel = self._by_name[name]
        return channel.mac(data[:channel.layout.authentic_length], freshness) == data[channel.mac_slice]

    def stats(self) -> dict:
        """``{"authenticated": bool, "window": W, "messages": {name: counters}}`` (JSON-serialisable)."""
        from dataclasses import asdict

        return {"authenticated": self.authenticated, "window": self.profile.window,
                "messages": {name: {**asdict(channel.counters), "sent": channel.tx_fresh}
                             for name, channel in sorted(self._by_name.items())
                             if channel.tx_fresh or any(asdict(channel.counters).values())}}
