"""What a DBC signal does to a value on its way over the wire, elementwise over numpy arrays.

The batch kernel (:mod:`hil.run.batch`) cannot afford a frame per vehicle per tick, so with
``quantize`` it applies to each value what the fast codec's encode (``clamp=True``) and decode do
(:mod:`hil.wire.fastcodec`, held to cantools by its property test): saturate to the DBC's
[minimum, maximum], raw = round((value - offset) / scale) with round-half-even (Python's ``round``;
the ``divmod`` form for integer conversions, as cantools), then raw * scale + offset.
tests/hil/wire/test_quantize.py holds it to the codec itself, value by value.
"""
from __future__ import annotations

import numpy as np
from cantools.database.conversion import IdentityConversion, LinearIntegerConversion

from hil.wire.dbc import get_message


class SignalQuantizer:
    """One DBC signal's encode(clamp) + decode, for arrays of physical values."""

    def __init__(self, signal):
        self.name = signal.name
        conversion = signal.conversion
        self.identity = isinstance(conversion, IdentityConversion)
        self.integer = isinstance(conversion, LinearIntegerConversion)
        self.scale = conversion.scale
        self.offset = conversion.offset
        self.minimum = signal.minimum
        self.maximum = signal.maximum

    def __call__(self, values: np.ndarray) -> np.ndarray:
        value = np.asarray(values, dtype=float)
        if self.minimum is not None:
            value = np.where(value < self.minimum, float(self.minimum), value)
        if self.maximum is not None:
            value = np.where(value > self.maximum, float(self.maximum), value)
        if self.identity:
            return np.rint(value)
        shifted = value if self.offset == 0 else value - self.offset
        if self.integer:
            quotient, remainder = np.divmod(shifted, self.scale)
            raw = np.where(remainder == 0, quotient, np.rint(shifted / self.scale))
        else:
            raw = np.rint(shifted / self.scale)
        product = raw * float(self.scale)
        return product if self.offset == 0 and self.scale > 0 else product + float(self.offset)


def message_quantizers(db, message_name: str, signals: tuple[str, ...]) -> dict[str, SignalQuantizer]:
    """{signal: quantizer} for the named signals of one message."""
    message = get_message(db, message_name)
    by_name = {signal.name: signal for signal in message.signals}
    return {name: SignalQuantizer(by_name[name]) for name in signals}
