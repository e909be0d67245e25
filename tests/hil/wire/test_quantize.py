"""The batch's vectorised wire quantisation equals the fast codec's encode(clamp=True) + decode, value by value."""
from __future__ import annotations

import numpy as np
import pytest

from hil.run.config import RunConfig
from hil.wire.codec import FrameCodec
from hil.wire.dbc import get_message
from hil.wire.quantize import message_quantizers
from hil.wire.signals import rig_messages

_MESSAGES = rig_messages(RunConfig().load_dbc())
MESSAGES = {**_MESSAGES.sensor, **_MESSAGES.command}


@pytest.mark.parametrize("message_name", sorted(MESSAGES))
def test_quantizer_equals_the_codec(message_name):
    db = RunConfig().load_dbc()
    codec, receiver = FrameCodec(db), FrameCodec(db)
    signals = tuple(MESSAGES[message_name])
    quantizers = message_quantizers(db, message_name, signals)
    message = get_message(db, message_name)
    rng = np.random.default_rng(7)
    columns = {}
    for signal in message.signals:
        if signal.name not in signals:
            continue
        low, high, scale = float(signal.minimum), float(signal.maximum), float(signal.conversion.scale)
        span = high - low
        # inside the range, beyond both ends (clamped), exact halves of a step (round half to even), zeros
        values = np.concatenate([rng.uniform(low - 0.2 * span, high + 0.2 * span, 300),
                                 (np.arange(-20, 21) + 0.5) * scale, [0.0, -0.0, low, high]])
        columns[signal.name] = values
    count = len(next(iter(columns.values())))
    expected = {name: [] for name in signals}
    for k in range(count):
        frame_id, data = codec.encode(message_name, {name: float(columns[name][k]) for name in signals}, clamp=True)
        decoded = receiver.decode(frame_id, data, 0.0)
        for name in signals:
            expected[name].append(decoded.signals[name])
    for name in signals:
        got = quantizers[name](columns[name])
        assert np.array_equal(got, np.array(expected[name])), name
