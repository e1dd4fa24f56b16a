"""EKF of thesis 5.4.3: known answers, gating, late measurements, and the real ROS bag."""

import numpy as np
import pytest

from src.runtime.ekf import (
    EKF,
    THESIS_PROCESS_NOISE,
    VX,
    X,
    Y,
    make_global_ekf,
    make_local_ekf,
)
from tests.helpers.paths import REAL_DATA as REAL


def drive(f, v, w, T, dt=0.02):
    t = f.t
    for _ in range(int(round(T / dt))):
        t += dt
        f.update_wheel_speed(t, v)
        f.update_imu(t, w)
    return f


def test_thesis_process_noise_is_default():
    assert np.allclose(EKF().q, np.array([0.5, 0.5, 6, 2.5, 2.5, 2, 1, 1]) * 1e-2)
    assert THESIS_PROCESS_NOISE[2] == 6e-2


def test_straight_and_circle_known_answer():
    f = drive(make_local_ekf(), 2.0, 0.0, 10.0)
    assert f.pose == pytest.approx([20.0, 0.0, 0.0], abs=0.1)
    g = drive(make_local_ekf(), 2.0, 0.1, 20.0)      # radius 20 m, 2 rad
    assert g.pose == pytest.approx([20 * np.sin(2), 20 * (1 - np.cos(2)), 2.0], abs=0.15)


def test_jacobian_matches_finite_differences():
    x = np.array([1.0, 2.0, 0.7, 3.0, 0.4, 0.2, 0.5, -0.3])
    _, F = EKF.transition(x, 0.1)
    num = np.zeros((8, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = 1e-6
        num[:, j] = (EKF.transition(x + e, 0.1)[0] - EKF.transition(x - e, 0.1)[0]) / 2e-6
    assert np.allclose(F, num, atol=1e-6)


def test_outlier_is_gated_and_counted():
    f = drive(make_local_ekf(), 2.0, 0.0, 2.0)
    assert not f.update_wheel_speed(f.t + 0.02, 40.0)
    assert f.stats["gated"] == 1 and f.x[VX] == pytest.approx(2.0, abs=0.05)
    assert not f.update_wheel_speed(f.t + 0.02, np.nan) and f.stats["invalid"] == 1
    with pytest.raises(ValueError, match="expected z"):
        f.update(f.t, [1.0, 2.0], [X], [1.0])


def test_out_of_order_equals_in_order():
    rng = np.random.default_rng(0)
    meas = [(0.02 * k, 2.0 + rng.normal(0, 0.05), 0.1 + rng.normal(0, 0.01)) for k in range(1, 101)]
    a, b = make_local_ekf(), make_local_ekf()
    for t, v, w in meas:
        a.update_wheel_speed(t, v)
        a.update_imu(t, w)
    late = meas[90]
    for t, v, w in meas:
        b.update_wheel_speed(t, v)
        if (t, v, w) != late:
            b.update_imu(t, w)
    b.update_imu(late[0], late[2])        # arrives 0.2 s late
    assert b.stats["replayed"] > 0
    assert np.allclose(a.x, b.x, atol=1e-9) and np.allclose(a.P, b.P, atol=1e-9)
    c = make_local_ekf(history_s=0.1)
    drive(c, 2.0, 0.0, 1.0)
    assert not c.update_imu(0.1, 0.0) and c.stats["too_late"] == 1


def test_global_instance_converges_to_fixes():
    f = make_global_ekf(x0=[50.0, -30.0, 0, 0, 0, 0, 0, 0])
    t = 0.0
    for k in range(200):
        t += 0.05
        f.update_wheel_speed(t, 1.0)
        f.update_imu(t, 0.0, yaw=0.0)
        if k % 10 == 0:
            f.update_pose_fix(t, t * 1.0, 0.0, var_xy=0.25)
    assert f.pose[:2] == pytest.approx([t, 0.0], abs=0.3)


def test_real_bag_fusion_beats_wheel_odometry():
    bag = REAL / "sensor_logs" / "robot_localization_test1.bag"
    from src.evaluation.ekf_bag import fuse, read_bag

    res = fuse(read_bag(bag))
    assert res["gps_length_m"] > 300
    assert res["imu_axis"] == 1                      # the Husky IMU is mounted with y up
    assert res["rmse_fused_m"] < res["rmse_wheel_m"] < 15.0
    assert res["ekf_stats"]["accepted"] > 15000


def test_gating_cannot_lock_a_sensor_out():
    """No forced acceptance: a run of rejected readings that agree with each other resets the speed."""
    f = drive(make_local_ekf(), 6.0, 0.0, 3.0)
    t = f.t
    for _ in range(30):                      # the car stopped hard: wheel speed 0 from now on
        t += 0.02
        f.update_wheel_speed(t, 0.0)
    assert f.stats["cluster_resets"] >= 1 and abs(f.x[VX]) < 0.5


def test_reset_position_takes_a_far_fix_and_cannot_be_undone():
    """Re-acquisition of an LGPR track (5.4.3): the fix sets x, y ungated however far the state was."""
    f = make_global_ekf(x0=[50.0, -30.0, 0, 0, 0, 0, 0, 0])
    t = 0.0
    for _ in range(100):
        t += 0.05
        f.update_wheel_speed(t, 1.0)
        f.update_imu(t, 0.0, yaw=0.0)
        f.update_pose_fix(t, 50.0 + t, -30.0, var_xy=0.01)
    assert not f.update_pose_fix(t + 0.01, 1050.0, -30.0, var_xy=0.01)  # a fix 1 km away is gated ...
    f.reset_position(1050.0, -30.0, 0.01)                               # ... unless it re-initialises
    assert f.pose[:2] == pytest.approx([1050.0, -30.0]) and f.P[X, X] == pytest.approx(0.01)
    assert np.all(f.P[X, [i for i in range(8) if i != X]] == 0.0) and f.P[Y, Y] == pytest.approx(0.01)
    assert not f.update_wheel_speed(t - 0.2, 1.0) and f.stats["too_late"] == 1  # no rewind past the reset
    f.update_wheel_speed(t + 0.5, 1.0)
    assert f.pose[0] == pytest.approx(1050.5, abs=0.05)
