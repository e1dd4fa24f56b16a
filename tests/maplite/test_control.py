"""Pure pursuit (5.5.1), speed law (5.5.2), dynamic speed controller (3.4.1), PID: known answers."""

import numpy as np
import pytest

from src.runtime.control.pid import PID
from src.runtime.control.pure_pursuit import PurePursuit, lookahead_point, scheduled_lookahead, steering_angle
from src.runtime.control.speed_control import (
    DynamicSpeedController,
    SpeedLimits,
    simulate_pure_pursuit,
    speed_law,
)


def circle(R, n=400, span=np.pi):
    a = np.linspace(0, span, n)
    return np.stack([R * np.sin(a), R * (1 - np.cos(a))], axis=1)      # starts at origin heading +x, turns left


def test_pure_pursuit_equation_and_lookahead():
    assert steering_angle(1.0, 2.7, 8.0) == pytest.approx(np.arctan(2 * 1.0 * 2.7 / 64))
    straight = np.stack([np.linspace(-5, 50, 56), np.zeros(56)], 1)
    assert lookahead_point(straight, 8.0) == pytest.approx([8.0, 0.0])
    pp = PurePursuit(wheelbase=2.7, lookahead=8.0)
    assert pp.command(straight) == pytest.approx(0.0)
    # on a circle of radius R the lookahead arc is the circle itself: delta = atan(L / R)
    R = 30.0
    assert pp.command(circle(R)) == pytest.approx(np.arctan(2.7 / R), rel=1e-3)
    assert pp.command(np.zeros((1, 2))) is None
    # path to the right of the car -> negative (right) steering
    assert pp.command(straight + [0.0, -2.0]) < 0


def test_speed_scheduled_lookahead_cuts_a_corner_less():
    assert scheduled_lookahead(8.0, 8.0, 4.0, 1.0) == 8.0 and scheduled_lookahead(12.0, 8.0, 4.0, 1.0) == 8.0
    assert scheduled_lookahead(5.0, 8.0, 4.0, 1.0) == pytest.approx(5.0)
    assert scheduled_lookahead(1.0, 8.0, 4.0, 1.0) == 4.0 and scheduled_lookahead(1.0, 8.0, 4.0, 0.0) == 8.0
    pp = PurePursuit(2.7, 8.0, 0.55, min_lookahead=4.0, lookahead_time=1.0)
    assert pp.set_speed(3.0) == 4.0 and pp.d == 4.0
    # a 90-degree left corner 6 m ahead: with d = 8 the lookahead point is already 2 m into the
    # side road (atan(2 * 2 * 2.7 / 64)); with d = 4 it is still on the straight ahead (no cutting)
    corner = np.vstack([np.stack([np.arange(0, 6.5, 0.5), np.zeros(13)], 1),
                        np.stack([np.full(20, 6.0), np.arange(0.5, 10.5, 0.5)], 1)])
    assert pp.command(corner) == pytest.approx(0.0)
    pp.set_speed(8.0)
    x, y = 6.0, np.sqrt(64 - 36)
    assert pp.command(corner) == pytest.approx(np.arctan(2 * y * 2.7 / 64), rel=1e-6)


def test_speed_law():
    assert speed_law(0.0, 8.0) == 8.0
    assert speed_law(0.2, 8.0, alpha=0.1) == pytest.approx(4.0)
    assert speed_law(-0.05, 8.0, alpha=0.1) == 8.0


def test_forward_simulated_curvature_on_a_circle():
    pp = PurePursuit(wheelbase=2.7, lookahead=8.0)
    s, k = simulate_pure_pursuit(circle(25.0, span=2 * np.pi * 0.9), pp, 40.0)
    assert np.median(k[5:]) == pytest.approx(1 / 25.0, rel=0.05)


def test_dynamic_speed_limits():
    lim = SpeedLimits(v_max=8.0, a_accel=1.0, a_decel=2.0, a_lat=1.5, horizon=40.0)
    pp = PurePursuit(wheelbase=2.7, lookahead=8.0)
    ctl = DynamicSpeedController(lim, pp)
    R = 20.0
    # centripetal limit on a circle: v = sqrt(a_lat R)
    ctl.last = 8.0
    assert ctl.command(circle(R, span=2 * np.pi * 0.9), 8.0, 0.05) == pytest.approx(np.sqrt(1.5 * R), rel=0.05)
    straight = np.stack([np.linspace(0, 100, 101), np.zeros(101)], 1)
    # acceleration limit ramps the set-point
    ctl.last = 0.0
    assert ctl.command(straight, 0.0, 0.1) == pytest.approx(0.1)
    # max speed on a straight, and the stop: v <= sqrt(2 a_decel s_stop)
    ctl.last = 8.0
    assert ctl.command(straight, 8.0, 0.1) == pytest.approx(8.0)
    assert ctl.command(straight, 8.0, 0.1, s_stop=4.0) == pytest.approx(4.0)
    # deceleration limit: a 90-degree corner 15 m ahead caps the speed now
    corner = np.vstack([straight[:16], np.stack([np.full(50, 15.0), np.arange(1, 51)], 1)])
    ctl.last = 8.0
    v = ctl.command(corner, 8.0, 0.1)
    assert v < 8.0
    assert ctl.command(None, 5.0, 0.1) == 0.0


def test_pid_known_answers_and_antiwindup():
    p = PID(2.0)
    assert p.step(1.0, 0.0, 0.1) == pytest.approx(2.0)
    # integral removes steady-state error on a first-order plant x' = -x + u
    pid, x = PID(1.0, 2.0, 0.0), 0.0
    for _ in range(3000):
        x += (-x + pid.step(1.0, x, 0.01)) * 0.01
    assert x == pytest.approx(1.0, abs=1e-3)
    # saturated for a long time: the integral does not wind up
    sat = PID(1.0, 1.0, u_min=-1.0, u_max=1.0)
    for _ in range(1000):
        sat.step(10.0, 0.0, 0.01)
    assert sat.integral < 0.5
    assert sat.step(float("nan"), 0.0, 0.01) == sat.u and sat.faults == 1
    with pytest.raises(ValueError):
        PID(1.0, u_min=1.0, u_max=0.0)
