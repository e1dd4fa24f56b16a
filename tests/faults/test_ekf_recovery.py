"""The global EKF of thesis 5.4.3 through outlier bursts, poisoned values and clock jumps, on a known answer.

A vehicle drives a circle (radius 30 m, 5 m/s) with wheel speed and yaw rate at 50 Hz and good
position fixes (0.3 m noise) at 10 Hz. The goal (src/runtime/ekf.py, "No forced acceptance"):
after a 5 s burst of outlier fixes, within 10 s of good fixes the estimate is within 1 m of the
truth, or health is 'lost'; and at no time is health 'ok' while the estimate is more than 5 m off.
"""

import time

import numpy as np
import pytest

from src.runtime.ekf import DEGRADED, LOST, OK, VX, X, make_local_ekf
from tests.helpers.ekf_circle import BURST_S, BURST_T0, BURSTS, FIX_VAR, SPEED, burst_drive, circle


@pytest.mark.parametrize("kind", list(BURSTS))
def test_recovers_from_a_5_s_outlier_burst_and_is_never_ok_while_far_off(kind):
    f, rows = burst_drive(kind)
    ok_far = [(round(t, 2), round(e, 1)) for t, e, h in rows if h.state == OK and e > 5.0]
    assert not ok_far, f"health 'ok' while more than 5 m off at {ok_far[:5]}"
    end = BURST_T0 + BURST_S
    for t, e, h in rows:
        if t >= end + 10.0:        # 10 s of good fixes after the burst
            assert e < 1.0 or h.state == LOST, f"t={t:.2f}: {e:.2f} m off, health {h}"
    assert all(np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P)) for _ in [0])
    assert rows[-1][2].state == OK and rows[-1][1] < 1.0
    assert f.stats["accepted"] > 0


def test_a_consistent_offset_resets_with_a_flag_and_is_degraded_until_confirmed():
    f, rows = burst_drive("consistent 50 m offset")
    assert f.stats["cluster_resets"] == 2        # into the offset and back out
    assert f.last_reset["sensor"] == "pose_fix" and f.last_reset["jump_m"] == pytest.approx(50.0, abs=2.0)
    states = {h.state for t, e, h in rows if BURST_T0 + 1.0 <= t < BURST_T0 + BURST_S + 10.0}
    assert states == {DEGRADED}
    assert any("unconfirmed" in h.reason for t, e, h in rows if BURST_T0 + 2.0 <= t < BURST_T0 + 3.0)


def test_twelve_bad_fixes_in_a_row_no_longer_diverge():
    """Good fixes every 0.1 s, then 12 fixes at (1e6, 1e6) 0.02 s apart."""
    def extra(f, t):
        k = int(round(t / 0.02))
        if k == 500:                                   # t = 10 s
            for j in range(12):
                f.update_pose_fix(t + 0.02 * j + 0.001, 1e6, 1e6, var_xy=FIX_VAR)
    f, rows = circle(extra=extra, until=60.0)
    assert max(e for t, e, h in rows) < 1.5
    assert rows[-1][1] < 0.5 and f.stats["cluster_resets"] == 0
    assert not any(h.state == OK and e > 5 for t, e, h in rows)


def test_wheel_speeds_of_1e200_do_not_poison_the_state():
    f, rows = circle(until=5.0)
    n_acc = f.stats["accepted"]
    for j in range(12):
        assert not f.update_wheel_speed(5.0 + 0.001 * (j + 1), 1e200)
    assert f.stats["invalid"] >= 12 and np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P))
    assert abs(f.x[VX] - SPEED) < 0.2
    assert f.update_wheel_speed(5.02, SPEED) and f.stats["accepted"] == n_acc + 1


@pytest.mark.parametrize("var", [-1.0, 0.0, np.nan, np.inf, 1e300])
def test_bad_fix_variance_is_rejected(var):
    f, _ = circle(until=2.0)
    P = f.P.copy()
    assert not f.update_pose_fix(2.01, 1.0, 1.0, var_xy=var)
    assert f.last_result == "invalid" and np.array_equal(f.P[:2, :2] > 0, P[:2, :2] > 0)
    assert f.P[X, X] > 0


def test_an_epoch_stamp_returns_fast_and_a_confirmed_clock_jump_resets():
    f = make_local_ekf()
    t0 = time.perf_counter()
    assert not f.update_wheel_speed(1.6e9, 5.0)
    assert not f.predict_to(np.inf) and not f.predict_to(np.nan)
    assert time.perf_counter() - t0 < 0.5
    assert f.t == 0.0 and f.stats["time_jump"] == 1 and f.stats["bad_time"] == 2
    # three stamps on the new time base: the clock moves there, health is lost until a speed is taken
    assert not f.update_wheel_speed(1.6e9 + 0.02, 5.0)
    assert f.update_wheel_speed(1.6e9 + 0.04, 5.0)
    assert f.stats["time_resets"] == 1 and f.t == pytest.approx(1.6e9 + 0.04)
    assert f.health.state == OK                     # the speed that confirmed the jump was accepted
    g = make_local_ekf()
    g.predict_to(1e9)
    g.predict_to(1e9 + 1)
    g.predict_to(1e9 + 2)
    assert g.t == 1e9 + 2 and g.health.state == LOST and "clock jumped" in g.health.reason
    assert g.update_wheel_speed(1e9 + 2.02, 1.0) and g.health.state != LOST


def test_health_is_lost_without_fixes_and_degraded_with_few():
    f, rows = circle(lambda t, p, rng: np.array([np.nan, np.nan]) if t >= 10.0 else None, until=25.0)
    by_t = {round(t, 2): h for t, e, h in rows}
    assert by_t[9.98].state == OK
    assert by_t[13.0].state == DEGRADED and "no accepted position fix" in by_t[13.0].reason
    assert by_t[21.0].state == LOST


def test_backward_and_repeated_stamps():
    f = make_local_ekf()
    for k in range(1, 51):
        assert f.update_wheel_speed(0.02 * k, 2.0)
    assert f.update_wheel_speed(1.0, 2.0)              # repeated stamp: applied without prediction
    assert f.update_wheel_speed(0.95, 2.0)             # late within the history: replayed
    assert not f.update_wheel_speed(-5.0, 2.0) and f.last_result == "too_late"
    assert not f.update_wheel_speed(-50.0, 2.0) and f.last_result == "time"   # a backward clock jump
    assert f.t == pytest.approx(1.0) and f.health.state == OK
