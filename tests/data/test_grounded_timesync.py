"""Time synchronisation (thesis 6.5.3): Eq. 6.3 known answers and LGPR offset recovery."""

from __future__ import annotations

import numpy as np
import pytest

from src.data.grounded.csvio import Table
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.timesync import estimate_lgpr_offset, lgpr_frame_times, synchronise_lgpr, sys_to_gps

RATE = 126.0


def test_eq_6_3_known_answer():
    t_sys = [10.0, 11.0, 12.0]
    t_gps = [100.0, 102.0, 103.0]
    s = [10.0, 10.5, 11.0, 11.25, 12.0]
    np.testing.assert_allclose(sys_to_gps(s, t_sys, t_gps), [100.0, 101.0, 102.0, 102.25, 103.0])
    np.testing.assert_allclose(sys_to_gps([9.0, 13.0], t_sys, t_gps, extrapolate=True), [98.0, 104.0])
    with pytest.raises(ValueError, match="leave the reference span"):
        sys_to_gps([12.5], t_sys, t_gps)


@pytest.mark.parametrize("t_sys", [[10.0, 12.0, 11.0], [10.0, 11.0, 11.0]])
def test_eq_6_3_rejects_non_monotonic_reference(t_sys):
    with pytest.raises(GroundedFormatError, match="t_sys not strictly increasing at index 2"):
        sys_to_gps([10.5], t_sys, [100.0, 101.0, 102.0], source="pairs.csv")


def trajectory(t):
    """Varying speed and heading so the velocity signals have structure to correlate."""
    dt = 1e-3
    tt = np.arange(t.min() - 1.0, t.max() + 1.0, dt)
    # Incommensurate periods plus one slowdown, so no shift but the true one lines the speeds up.
    sp = (8.0 + 3.0 * np.sin(2 * np.pi * tt / 7.3) + 1.5 * np.sin(2 * np.pi * tt / 2.9)
          - 6.0 * np.exp(-(((tt - 1022.0) / 1.5) ** 2)))
    hd = 0.25 * tt + 0.6 * np.sin(tt / 3.0)
    x = np.cumsum(sp * np.cos(hd)) * dt
    y = np.cumsum(sp * np.sin(hd)) * dt
    return np.interp(t, tt, x) + 330_000.0, np.interp(t, tt, y) + 4_700_000.0


@pytest.fixture(scope="module")
def streams():
    rng = np.random.default_rng(3)
    gps_t = 1000.0 + np.arange(0, 60.0, 0.01)
    gx, gy = trajectory(gps_t)
    true_offset = 1005.0 + 0.37  # GPS time of LGPR frame 0
    n = int(40 * RATE)
    lt = lgpr_frame_times(n, true_offset, RATE)
    lx, ly = trajectory(lt)
    # The LGPR unit's own GPS: biased and noisy.
    lgpr_xy = np.column_stack([lx + 1.2 + rng.normal(0, 0.05, n), ly - 0.8 + rng.normal(0, 0.05, n)])
    return gps_t, np.column_stack([gx, gy]), lgpr_xy, true_offset


@pytest.mark.parametrize("signal", ["velocity", "speed"])
def test_offset_recovered_within_one_frame(streams, signal):
    gps_t, gps_xy, lgpr_xy, true_offset = streams
    res = estimate_lgpr_offset(lgpr_xy, gps_t, gps_xy, rate_hz=RATE, signal=signal)
    assert abs(res.offset - true_offset) < 1.0 / RATE
    assert res.correlation > 0.95 and res.n_overlap == len(lgpr_xy)
    ts = res.timestamps(len(lgpr_xy))
    assert ts[0] == res.offset and np.allclose(np.diff(ts), 1.0 / RATE)


def test_synchronise_lgpr_labels_every_frame(streams):
    gps_t, gps_xy, lgpr_xy, true_offset = streams
    n = len(lgpr_xy)
    index = Table(("frame_id", "timestamp", "lgpr_utm_x", "lgpr_utm_y", "lgpr_yaw"),
                  np.column_stack([np.arange(n), np.zeros(n), lgpr_xy, np.zeros(n)]))
    gps = Table(("timestamp", "utm_x", "utm_y"), np.column_stack([gps_t, gps_xy]))
    res, synced = synchronise_lgpr(index, gps, rate_hz=RATE)
    np.testing.assert_allclose(synced["timestamp"], true_offset + np.arange(n) / RATE, atol=1.0 / RATE)
    np.testing.assert_array_equal(synced["lgpr_utm_x"], index["lgpr_utm_x"])
    with pytest.raises(GroundedFormatError, match="lgpr_utm_x"):
        synchronise_lgpr(index.select(("frame_id", "timestamp")), gps)
