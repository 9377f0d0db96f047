"""The versioned estimates message: round trip, and every kind of bad message rejected with its kind."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fuse_helpers import make_estimate

from occpos.fuse.messages import ESTIMATES_FORMAT, MessageError, decode_estimates, encode_estimates


def test_round_trip_with_and_without_keypoints():
    kp = np.c_[np.arange(17) * 10.0, np.arange(17) * 5.0, np.linspace(0, 1, 17)]
    e = make_estimate([1.23456, -2.5], camera="cam7", cov=np.array([[0.02, 0.005], [0.005, 0.03]]),
                      keypoints=kp, height=1.81, height_known=True, score=0.77, extra={"height_measurement": 1.8})
    payload = encode_estimates("cam7", 12, 1765569600.125, [e], sent=1765569600.2)
    m = decode_estimates(payload)
    assert (m.camera, m.frame, m.time, m.sent) == ("cam7", 12, 1765569600.125, 1765569600.2)
    (d,) = m.estimates
    assert d.xy == pytest.approx(e.xy, abs=1e-5) and np.allclose(d.cov, e.cov)
    assert np.allclose(d.keypoints, kp, atol=0.01)
    assert d.height == pytest.approx(1.81) and d.height_known and d.camera == "cam7" and d.frame == 12
    assert d.extra["height_measurement"] == pytest.approx(1.8)
    no_kp = decode_estimates(encode_estimates("cam7", 1, 0.0, [e], include_keypoints=False))
    assert no_kp.estimates[0].extra.get("no_keypoints")
    assert len(encode_estimates("c", 1, 0.0, [e], include_keypoints=False)) < 300  # compact (seed: ~108 kbit/s)


def _obj(**over):
    d = json.loads(encode_estimates("c1", 3, 1.0, [make_estimate([0, 0])]))
    d.update(over)
    return json.dumps(d).encode()


@pytest.mark.parametrize("payload,kind", [
    (b"\xff\xfe not json", "malformed"),
    (b"[1, 2]", "malformed"),
    (_obj(format="occpos-estimates/2"), "version"),
    (_obj(format="something-else"), "malformed"),
    (_obj(camera=""), "malformed"),
    (_obj(frame=-1), "malformed"),
    (_obj(time="soon"), "malformed"),
    (_obj(people=[{"xy": [0, 0], "cov": [1, 2, 1]}]), "malformed"),      # not positive definite
    (_obj(people=[{"xy": [0], "cov": [1, 0, 1]}]), "malformed"),
    (_obj(people=[{"xy": [0, 0], "cov": [1, 0, 1], "keypoints": [[1, 2]]}]), "malformed"),
    (b"{" * 100_000, "malformed"),
])
def test_bad_messages(payload, kind):
    with pytest.raises(MessageError) as ei:
        decode_estimates(payload)
    assert ei.value.kind == kind


def test_oversized():
    payload = encode_estimates("c1", 0, 0.0, [make_estimate([0, 0])] * 50)
    with pytest.raises(MessageError) as ei:
        decode_estimates(payload, max_bytes=1000)
    assert ei.value.kind == "oversized"
    assert json.loads(payload)["format"] == ESTIMATES_FORMAT
