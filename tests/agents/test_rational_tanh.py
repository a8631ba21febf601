"""The float32 tanh the compiled actors and LSTM kernels share."""

from __future__ import annotations

import numpy as np

from geomagnav.agents.rational_tanh import rational_tanh


def test_tanh_is_within_3_9e_7_of_tanh_and_keeps_nan() -> None:
    x = np.concatenate([np.linspace(-12, 12, 24001), [-1e30, 1e-30, 0.0, 1e30]]).astype(np.float32)
    ours = np.array([rational_tanh(v) for v in x])
    assert np.abs(ours - np.tanh(x.astype(np.float64))).max() <= 3.9e-7
    assert np.all(np.abs(ours) <= 1.0)
    assert np.isnan(rational_tanh(np.float32(np.nan)))
