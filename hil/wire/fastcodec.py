"""Fast wire codec: per-message encoder/decoder functions generated from cantools' model.

Why: cantools' ``Message.encode(strict=True)`` / ``Message.decode`` plus crccheck's bitwise
CRC cost ~25 us per frame, a large share of a 2 ms control period on the realtime nodes.
:func:`compile_message` reads cantools' ``Message`` / ``Signal`` objects (start bit, length,
byte order, signedness, conversion scale/offset, minimum/maximum, VAL_ choices, message
length) and writes one straight-line Python encoder and one decoder for that message, compiled
once with ``exec``. Nothing is laid out by hand per message, so any DBC works (classical CAN
or CAN FD lengths, Intel and Motorola byte order, signed signals). Messages the generator does
not cover (multiplexed, container, float-typed signals, signals longer than 64 bits) get
``None``; :class:`hil.wire.codec.FrameCodec` keeps the cantools path for those.

The generated code mirrors cantools 45 operation by operation, because equality with it is
the contract (``tests/hil/wire/test_codec_equivalence.py`` checks bytes, values and every
accept/reject decision over >= 100 000 random frames):

* raw value = ``conversion.numeric_scaled_to_raw(value)`` with the same expression per
  conversion class: ``round(v)`` (identity), ``round((v - offset) / scale)`` (linear), and
  for integer scale/offset the ``divmod`` form cantools uses to avoid a division when the
  value is an exact multiple. ``round`` is Python's: exact halves go to the even raw value.
* strict range check on the *physical* value against ``minimum - |scale| * 1e-6`` and
  ``maximum + |scale| * 1e-6`` (cantools' tolerance), skipped when the raw value is in the
  signal's VAL_ table; the error text is cantools' own. Checked signal by signal in the
  message's signal order, each after its raw value is computed (so ``inf`` fails with the
  same ``OverflowError`` from ``round``).
* the raw value must then fit the bit field (bitstruct raises ``OverflowError`` otherwise);
  that check is only generated where the DBC range does not already guarantee it.
* decode: ``float(raw * scale + offset)`` in that order (int arithmetic for integer
  conversions, ``+ offset`` kept wherever dropping it could turn ``-0.0`` into ``0.0``).

E2E Profile 2: the CRC and counter signals are encoded as ordinary signals (value 0 and the
alive counter), then byte 0 is set to CRC8H2F over bytes 1..len-1 followed by the data ID,
computed with a 256-entry table (:data:`CRC8H2F_TABLE`) unrolled into the generated code.
"""
from __future__ import annotations

import linecache
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping

from cantools.database.can import Message
from cantools.database.utils import start_bit

try:
    from cantools.database.conversion import (IdentityConversion, LinearConversion,
                                              LinearIntegerConversion)
    _CONVERSIONS: tuple[type, ...] = (IdentityConversion, LinearIntegerConversion, LinearConversion)
except ImportError:     # a cantools without conversion classes: every message stays on cantools
    _CONVERSIONS = ()

from hil.errors import HilError

if TYPE_CHECKING:
    from hil.wire.e2e import E2eLayout

# Encoder: (signals, alive counter, clamp, clamped counts) -> frame bytes.
Encoder = Callable[[Mapping[str, float], int, bool, dict], bytes]
# Decoder: frame bytes (length already checked) -> (payload values, counter, out-of-range
# names), or None when the E2E CRC does not match.
Decoder = Callable[[bytes], "tuple[dict[str, float], int | None, tuple[str, ...]] | None"]


def _crc8h2f_table() -> tuple[int, ...]:
    """CRC8H2F (AUTOSAR, poly 0x2F, not reflected) of every single byte from register 0."""
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


CRC8H2F_TABLE: tuple[int, ...] = _crc8h2f_table()


def profile2_crc(payload: bytes, data_id: int) -> int:
    """E2E Profile 2 CRC: CRC8H2F (init 0xFF, xor-out 0xFF) over ``payload[1:]`` + data ID."""
    table = CRC8H2F_TABLE
    crc = 0xFF
    for byte in payload[1:]:
        crc = table[crc ^ byte]
    return table[crc ^ data_id] ^ 0xFF


def check_number(message_name: str, signal_name: str, value: Any) -> Any:
    """The codec's type rule for a physical value: a real int or float, not bool, not NaN."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise HilError(f"encode {message_name}: signal {signal_name} is not a number ({value!r})")
    return value


def signal_set_error(message_name: str, expected: tuple[str, ...], given: Mapping[str, Any]) -> HilError:
    """One-line error naming the missing and the unexpected signals of an encode call."""
    parts = []
    missing, unexpected = set(expected) - set(given), set(given) - set(expected)
    if missing:
        parts.append("missing " + ", ".join(sorted(missing)))
    if unexpected:
        parts.append("unexpected " + ", ".join(sorted(unexpected)))
    return HilError(f"encode {message_name}: {'; '.join(parts)}")


@dataclass(frozen=True)
class CompiledMessage:
    """Generated codec of one message; ``source`` is kept for inspection and tracebacks."""

    name: str
    frame_id: int
    length: int                    # payload bytes
    payload: tuple[str, ...]       # signals the caller passes (CRC/Counter excluded)
    encode: Encoder
    decode: Decoder
    source: str


def unsupported_reason(message: Message) -> str | None:
    """Why the generator leaves ``message`` to cantools, or ``None`` if it handles it."""
    if message.is_container:
        return "container message"
    if message.is_multiplexed():
        return "multiplexed message"
    for signal in message.signals:
        if signal.conversion.is_float:
            return f"float signal {signal.name}"
        if signal.length > 64:
            return f"signal {signal.name} longer than 64 bits"
        if not isinstance(_base_conversion(signal), _CONVERSIONS):
            return f"signal {signal.name} has conversion {type(signal.conversion).__name__}"
    return None


def _base_conversion(signal):
    """The numeric conversion behind a VAL_ table (cantools wraps it in NamedSignalConversion)."""
    return getattr(signal.conversion, "_conversion", signal.conversion)


class _Source:
    """Generated-code builder: indented lines plus the constants they refer to by name."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.namespace: dict[str, Any] = {}

    def add(self, indent: int, line: str) -> None:
        self.lines.append("    " * indent + line)

    def const(self, value: Any, hint: str = "k") -> str:
        """A literal for exact ints/finite floats (round-trips via repr), else a bound name."""
        if type(value) is int or (type(value) is float and math.isfinite(value)):
            return repr(value)
        name = f"_{hint}{len(self.namespace)}"
        self.namespace[name] = value
        return name


@dataclass
class _Field:
    """One signal as the generator needs it; derived only from cantools' Signal."""

    signal: Any
    index: int
    view: str          # "le" or "be": which integer view of the payload holds it
    shift: int         # bit position of its LSB in that view
    mask: int

    @property
    def name(self) -> str:
        return self.signal.name


def _fields(message: Message) -> list[_Field]:
    total_bits = 8 * message.length
    fields = []
    for index, signal in enumerate(message.signals):
        if signal.byte_order == "little_endian":
            view, shift = "le", signal.start
        else:
            view, shift = "be", total_bits - start_bit(signal) - signal.length
        fields.append(_Field(signal, index, view, shift, (1 << signal.length) - 1))
    return fields


def _raw_limits(signal) -> tuple[int, int]:
    """Raw values the bit field can hold (what bitstruct accepts when packing)."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


def _range_thresholds(signal) -> tuple[Any, Any]:
    """cantools' strict-encode bounds: DBC range widened by |scale| * 1e-6 (None = open)."""
    tolerance = abs(signal.conversion.scale) * 1e-6
    low = None if signal.minimum is None else signal.minimum - tolerance
    high = None if signal.maximum is None else signal.maximum + tolerance
    return low, high


def _fits_without_check(signal) -> bool:
    """True if every value strict encoding accepts yields a raw value inside the bit field.

    ``numeric_scaled_to_raw`` is monotonic in the value (correctly rounded arithmetic and
    ``round`` are), so the raw values at the two tolerance bounds bracket all accepted ones;
    VAL_ entries bypass the range check and so must fit on their own.
    """
    low, high = _range_thresholds(signal)
    if low is None or high is None:
        return False
    raw_min, raw_max = _raw_limits(signal)
    try:
        ends = [signal.conversion.numeric_scaled_to_raw(low), signal.conversion.numeric_scaled_to_raw(high)]
    except (OverflowError, ValueError):
        return False
    choices = signal.conversion.choices or {}
    return all(raw_min <= raw <= raw_max for raw in [*ends, *choices])


def _decoded_expression(src: _Source, signal, raw: str) -> str:
    """``float(raw_to_scaled(raw))`` as cantools computes it, for the base conversion."""
    conversion = _base_conversion(signal)
    if isinstance(conversion, IdentityConversion):
        return f"float({raw})"
    scale, offset = conversion.scale, conversion.offset
    product = f"{raw} * {src.const(scale)}"
    # x + 0 is x unless x is -0.0, which int raw * negative scale can give for raw 0.
    expression = product if offset == 0 and scale > 0 else f"{product} + {src.const(offset)}"
    if isinstance(scale, float) or isinstance(offset, float):
        return f"({expression})"
    return f"float({expression})"


def _raw_statements(src: _Source, signal, value: str, raw: str) -> list[str]:
    """``raw = conversion.numeric_scaled_to_raw(value)``, the same operations as cantools."""
    conversion = _base_conversion(signal)
    if isinstance(conversion, IdentityConversion):
        return [f"{raw} = round({value})"]
    scale, offset = src.const(conversion.scale), src.const(conversion.offset)
    if isinstance(conversion, LinearIntegerConversion):
        # cantools: _raw = v - offset; q, r = divmod(_raw, scale); q if r == 0 else _raw / scale
        shifted = value if conversion.offset == 0 else f"({value} - {offset})"
        return [f"_t = {shifted}",
                f"_q, _m = divmod(_t, {scale})",
                f"{raw} = round(_q) if _m == 0 else round(_t / {scale})"]
    shifted = value if conversion.offset == 0 else f"({value} - {offset})"
    return [f"{raw} = round({shifted} / {scale})"]


def _crc_lines(table: str, data: str, length: int, data_id: int, target: str) -> list[str]:
    """Unrolled CRC8H2F over ``data[1:length]`` then the data ID; result (xor-out) in ``target``."""
    lines, expression, depth = [], "255", 0
    for position in range(1, length):
        expression = f"{table}[{expression} ^ {data}[{position}]]"
        depth += 1
        if depth == 8:            # keep nesting shallow for the parser on 64-byte frames
            lines.append(f"{target} = {expression}")
            expression, depth = target, 0
    lines.append(f"{target} = {table}[{expression} ^ {data_id}] ^ 255")
    return lines


@dataclass
class _Plan:
    """What the generated code needs of one message, derived from cantools' model only."""

    message: Message
    layout: "E2eLayout | None"
    fields: list[_Field]
    payload: list[_Field]                 # the caller's signals (all but CRC/Counter)
    value: dict[str, str]                 # physical value expression per signal
    raw: dict[str, str]                   # raw value expression per signal
    views: list[str]                      # integer views used for packing: "be", "le"
    view: str                             # byte order of the packed integer: "big"/"little"
    trailer: tuple[str, ...] = ()         # SecOC trailer signals (encoded as 0)

    @classmethod
    def of(cls, message: Message, layout: "E2eLayout | None", trailer: tuple[str, ...] = ()) -> _Plan:
        fields = _fields(message)
        # E2E signals: CRC encoded as 0, Counter as the alive counter; the E2E layout
        # guarantees both are identity conversions, so the raw value is the value. The SecOC
        # trailer (freshness, MAC; raw fields too) is encoded as 0: hil.wire.secoc fills it in.
        special = {} if layout is None else {layout.crc_signal: ("0", "0"),
                                             layout.counter_signal: ("counter", "_rc")}
        special.update({name: ("0", "0") for name in trailer})
        value = {f.name: special.get(f.name, (f"v{f.index}",))[0] for f in fields}
        raw = {f.name: special.get(f.name, (None, f"r{f.index}"))[1] for f in fields}
        views = sorted({f.view for f in fields} or {"le"})
        view = "little" if views == ["le"] else "big"    # mixed orders pack in the big view
        return cls(message, layout, fields, [f for f in fields if f.name not in special],
                   value, raw, views, view, tuple(trailer))

    def is_crc(self, field: _Field) -> bool:
        return self.layout is not None and field.name == self.layout.crc_signal

    @property
    def crc_length(self) -> int:
        """Bytes the E2E CRC covers (1..n-1): the authentic PDU, i.e. the frame without a SecOC trailer."""
        length = self.layout.length if self.layout is not None else None
        return self.message.length if length is None else length

    def is_counter(self, field: _Field) -> bool:
        return self.layout is not None and field.name == self.layout.counter_signal


# Generated codecs by everything the generator reads (see _model_key): the functions hold no
# state, so every FrameCodec built on the same DBC shares them instead of compiling again.
_COMPILED: dict[tuple, CompiledMessage] = {}


def compile_message(message: Message, layout: "E2eLayout | None",
                    trailer: tuple[str, ...] = ()) -> CompiledMessage | None:
    """The generated encoder/decoder of ``message`` (compiled once per model); ``None`` if unsupported.

    ``trailer``: the SecOC trailer's signals, encoded as 0 and not decoded (see hil.wire.secoc).
    """
    if unsupported_reason(message) is not None:
        return None
    key = (_model_key(message, layout), tuple(trailer))
    compiled = _COMPILED.get(key)
    if compiled is None:
        compiled = _COMPILED[key] = _compile(message, layout, tuple(trailer))
    return compiled


def _model_key(message: Message, layout: "E2eLayout | None") -> tuple:
    """Every input of the generator: equal keys generate identical code."""
    def signal_key(signal) -> tuple:
        base = _base_conversion(signal)
        return (signal.name, signal.start, signal.length, signal.byte_order, signal.is_signed,
                type(base).__name__, repr(base.scale), repr(base.offset), repr(signal.conversion.scale),
                repr(signal.minimum), repr(signal.maximum),
                tuple(sorted(signal.conversion.choices or ())))
    return (message.name, message.frame_id, message.length, layout,
            tuple(signal_key(signal) for signal in message.signals))


def _compile(message: Message, layout: "E2eLayout | None", trailer: tuple[str, ...] = ()) -> CompiledMessage:
    plan = _Plan.of(message, layout, trailer)
    payload_names = tuple(f.name for f in plan.payload)
    src = _Source()
    src.namespace.update(_T=CRC8H2F_TABLE, _check=check_number, _set_error=signal_set_error,
                         _names=payload_names, _msg=message.name)
    _write_encoder(src, plan)
    src.add(0, "")
    _write_decoder(src, plan)
    source = "\n".join(src.lines) + "\n"
    filename = f"<fastcodec {message.name} #{len(_COMPILED)}>"     # unique per model, for tracebacks
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    exec(compile(source, filename, "exec"), src.namespace)
    return CompiledMessage(message.name, message.frame_id, message.length, payload_names,
                           src.namespace["encode"], src.namespace["decode"], source)


def _write_encoder(src: _Source, plan: _Plan) -> None:
    """``encode(signals, counter, clamp, clamped) -> bytes`` with FrameCodec's strict rules."""
    name, length = plan.message.name, plan.message.length
    src.add(0, "def encode(signals, counter, clamp, clamped):")
    src.add(1, f"if len(signals) != {len(plan.payload)}:")
    src.add(2, "raise _set_error(_msg, _names, signals)")
    if plan.payload:
        src.add(1, "try:")
        for f in plan.payload:
            src.add(2, f"{plan.value[f.name]} = signals[{f.name!r}]")
        src.add(1, "except KeyError:")
        src.add(2, "raise _set_error(_msg, _names, signals) from None")
    # Phase 1, per payload signal in order: type/NaN check, then (clamp=True) saturation
    # to [minimum, maximum] without tolerance, counted per "Message.Signal".
    for clamping in (True, False) if plan.payload else ():
        src.add(1, "if clamp:" if clamping else "else:")
        for f in plan.payload:
            v = plan.value[f.name]
            src.add(2, f"if {v}.__class__ is not float:")
            src.add(3, f"{v} = _check(_msg, {f.name!r}, {v})")
            src.add(2, f"elif {v} != {v}:")
            src.add(3, f"_check(_msg, {f.name!r}, {v})")
            if not clamping:
                continue
            key = f"{name}.{f.name}"
            bounds = [(op, bound) for op, bound in (("<", f.signal.minimum), (">", f.signal.maximum))
                      if bound is not None]
            for number, (op, bound) in enumerate(bounds):
                literal = src.const(bound, "bound")
                src.add(2, f"{'if' if number == 0 else 'elif'} {v} {op} {literal}:")
                src.add(3, f"{v} = {literal}")
                src.add(3, f"clamped[{key!r}] = clamped.get({key!r}, 0) + 1")
    if plan.layout is not None:
        src.add(1, "_rc = counter if counter.__class__ is int else round(counter)")
    # Phase 2, every signal in the message's order: raw value, then the strict range check.
    for f in plan.fields:
        value = plan.value[f.name]
        if f.name in plan.trailer:
            continue                                   # 0, filled in by SecOC after encoding
        if not (plan.is_crc(f) or plan.is_counter(f)):
            for line in _raw_statements(src, f.signal, value, plan.raw[f.name]):
                src.add(1, line)
        low, high = _range_thresholds(f.signal)
        if plan.is_crc(f) and (low is None or low <= 0) and (high is None or high >= 0):
            continue                                   # 0 always passes
        if plan.is_counter(f) and (low is None or low <= 0) and (high is None or high >= 15):
            continue                                   # 0..15 always pass
        tests = [f"{value} {op} {src.const(bound, 'limit')}"
                 for op, bound in (("<", low), (">", high)) if bound is not None]
        if not tests:
            continue
        condition = " or ".join(tests)
        if f.signal.conversion.choices:
            choices = src.const(frozenset(f.signal.conversion.choices), "choices")
            condition = f"({condition}) and {plan.raw[f.name]} not in {choices}"
        error = src.const(_range_error_factory(name, f.signal), "range_error")
        src.add(1, f"if {condition}:")
        src.add(2, f"raise {error}({value})")
    # Phase 3: raw values must fit their bit fields (where the DBC range does not ensure it).
    for f in plan.payload:
        if _fits_without_check(f.signal):
            continue
        raw_min, raw_max = _raw_limits(f.signal)
        raw = plan.raw[f.name]
        src.add(1, f"if not {raw_min} <= {raw} <= {raw_max}:")
        src.add(2, f"raise OverflowError('signal {f.name}: raw value ' + str({raw}) + "
                   f"' does not fit in {f.signal.length} bits')")
    # Phase 4: pack into the integer view(s), then bytes; E2E CRC into byte 0.
    for wanted in plan.views:
        terms = []
        for f in plan.fields:
            raw = plan.raw[f.name]
            if f.view != wanted or raw == "0":         # the CRC byte is filled in below
                continue
            if f.signal.is_signed:
                raw = f"({raw} & {f.mask})"
            terms.append(f"{raw} << {f.shift}" if f.shift else raw)
        src.add(1, f"_x{wanted} = " + (" | ".join(terms) if terms else "0"))
    if len(plan.views) == 2:
        src.add(1, f"_x = _xbe | int.from_bytes(_xle.to_bytes({length}, 'little'), 'big')")
    else:
        src.add(1, f"_x = _x{plan.views[0]}")
    if plan.layout is None:
        src.add(1, f"return _x.to_bytes({length}, {plan.view!r})")
        return
    src.add(1, f"_b = _x.to_bytes({length}, {plan.view!r})")
    for line in _crc_lines("_T", "_b", plan.crc_length, plan.layout.data_id, "_c"):
        src.add(1, line)
    crc = "_c" if plan.view == "little" else f"_c << {8 * (length - 1)}"
    src.add(1, f"return (_x | {crc}).to_bytes({length}, {plan.view!r})")


def _write_decoder(src: _Source, plan: _Plan) -> None:
    """``decode(data) -> (values, counter, out_of_range) | None`` (None: CRC mismatch)."""
    length = plan.message.length
    src.add(0, "def decode(d):")
    if plan.layout is not None:
        for line in _crc_lines("_T", "d", plan.crc_length, plan.layout.data_id, "_c"):
            src.add(1, line)
        src.add(1, "if _c != d[0]:")
        src.add(2, "return None")
    counter_field = next((f for f in plan.fields if plan.is_counter(f)), None)
    used = plan.payload + ([counter_field] if counter_field else [])
    for wanted in sorted({f.view for f in used}):
        src.add(1, f"_x{wanted} = int.from_bytes(d, {'little' if wanted == 'le' else 'big'!r})")

    def extract(f: _Field) -> str:
        x = f"_x{f.view}"
        shifted = f"{x} >> {f.shift}" if f.shift else x
        if f.shift + f.signal.length < 8 * length:
            shifted = f"{shifted} & {f.mask}"
        if f.signal.is_signed:
            sign = 1 << (f.signal.length - 1)
            return f"((({shifted}) ^ {sign}) - {sign})"
        return f"({shifted})"

    checks = []
    for f in plan.payload:
        v = plan.value[f.name]
        src.add(1, f"{v} = {_decoded_expression(src, f.signal, extract(f))}")
        check = _out_of_range_check(src, f.signal, v)
        if check:
            checks.append((f.name, check))
    counter = extract(counter_field) if counter_field else "None"
    values = "{" + ", ".join(f"{f.name!r}: {plan.value[f.name]}" for f in plan.payload) + "}"
    if not checks:
        src.add(1, f"return {values}, {counter}, ()")
        return
    src.add(1, "if " + " or ".join(check for _, check in checks) + ":")
    flagged = ", ".join(f"({name!r}, {check})" for name, check in checks)
    src.add(2, f"_oor = tuple(name for name, bad in ({flagged},) if bad)")
    src.add(1, "else:")
    src.add(2, "_oor = ()")
    src.add(1, f"return {values}, {counter}, _oor")


def _out_of_range_check(src: _Source, signal, value: str) -> str | None:
    """Condition for codec.decode's out-of-range report, or None if the field cannot exceed it.

    Same bounds as the codec's receive check: DBC range widened by |scale| * 1e-6.
    """
    low, high = _range_thresholds(signal)
    raw_min, raw_max = _raw_limits(signal)
    ends = [float(signal.conversion.raw_to_scaled(raw, decode_choices=False)) for raw in (raw_min, raw_max)]
    tests = []
    if low is not None and min(ends) < low:
        tests.append(f"{value} < {src.const(low, 'lo')}")
    if high is not None and max(ends) > high:
        tests.append(f"{value} > {src.const(high, 'hi')}")
    return " or ".join(tests) if tests else None


def _range_error_factory(message_name: str, signal) -> Callable[[Any], HilError]:
    """cantools' strict range-error text for ``signal``, as FrameCodec reports it."""
    low, _ = _range_thresholds(signal)

    def error(value: Any) -> HilError:
        if low is not None and value < low:
            text = (f'Expected signal "{signal.name}" value greater than or equal to '
                    f'{signal.minimum} in message "{message_name}", but got {value}.')
        else:
            text = (f'Expected signal "{signal.name}" value smaller than or equal to '
                    f'{signal.maximum} in message "{message_name}", but got {value}.')
        return HilError(f"encode {message_name}: {' '.join(text.split())}")
    return error
