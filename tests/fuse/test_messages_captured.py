"""The optional ``captured`` wall clock of occpos-estimates/1 (issue 16: end-to-end latency)."""

from __future__ import annotations

import json
import math

import pytest

from fuse_helpers import make_estimate
from occpos.fuse.messages import MessageError, decode_estimates, encode_estimates


def test_captured_round_trip_and_messages_without_it_are_accepted():
    m = decode_estimates(encode_estimates("c1", 4, 12.5, [make_estimate([0, 0])], sent=1765569600.2,
                                          captured=1765569600.125))
    assert m.captured == 1765569600.125 and m.sent == 1765569600.2
    old = decode_estimates(encode_estimates("c1", 4, 12.5, [make_estimate([0, 0])]))
    assert math.isnan(old.captured)
    assert "captured" not in json.loads(encode_estimates("c1", 4, 12.5, [], captured=float("nan")))


@pytest.mark.parametrize("value", ["soon", True, None, 1e11, -1e11, [1.0]])
def test_a_bad_captured_is_malformed(value):
    d = json.loads(encode_estimates("c1", 3, 1.0, [make_estimate([0, 0])]))
    d["captured"] = value
    payload = json.dumps(d).encode()
    if value is None:  # null = absent
        assert math.isnan(decode_estimates(payload).captured)
        return
    with pytest.raises(MessageError) as exc:
        decode_estimates(payload)
    assert exc.value.kind == "malformed" and "captured" in str(exc.value)


def test_nan_and_infinite_captured_are_malformed():
    for text in ("NaN", "Infinity"):
        d = encode_estimates("c1", 3, 1.0, []).decode().replace('"people"', f'"captured":{text},"people"')
        with pytest.raises(MessageError) as exc:
            decode_estimates(d.encode())
        assert exc.value.kind == "malformed"
