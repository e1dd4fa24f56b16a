"""Fault cases of the MapLite navigation stack (src/runtime/maplite/stack.py, thesis 3.3, Fig. 3-2):
NaN / inf / glitching wheel speeds and yaw rates, clock jumps into ``control``, non-finite control
inputs, broken scans, non-finite goals, a registered pose that is NaN or far off the road graph, a
lost odometry EKF. The control loop never raises and never hangs; an invalid measurement is a
missing one (the dropout logic sees it); every stop says why ('localization_lost' is not
'no_route')."""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from tests.faults.harness import Case

C = "maplite_stack"
NAN, INF = float("nan"), float("inf")
START = (20.0, 0.0, 0.0)
GOAL = (140.0, 0.0)


@lru_cache(maxsize=1)
def world():
    """A 300 x 200 m block with a cross street and a detached road (as tests/maplite/test_closed_loop.py)."""
    from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
    from src.runtime.maplite.planning.road_graph import RoadGraph
    from tests.helpers.sd_maps import make_map

    nodes = {0: (0, 0), 1: (150, 0), 2: (300, 0), 3: (300, 200), 4: (150, 200), 5: (0, 200),
             6: (800, 0), 7: (900, 0)}
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4), (6, 7)]
    m = make_map(nodes, edges)
    return m, RoadDistanceMap(m, cell=0.5), RoadGraph(m)


def stack(goal=GOAL, **params):
    from src.runtime.maplite.stack import MapLiteStack, StackParams

    m, dmap, graph = world()
    p = StackParams.from_dict({"variational": False, **params})
    s = MapLiteStack(m, START, p, distance_map=dmap, graph=graph)
    if goal is not None:
        assert s.set_goal(goal)
    return s


def scan(seed=0, n=600):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-25, 25, (n, 2))
    return pts, np.abs(pts[:, 1]) < 3.0


def drive(s, t, seconds, wheel=lambda t: 5.0, imu=lambda t: 0.0, scan_every=0.5, v_meas=5.0):
    """Tick at 20 Hz for ``seconds``: wheel / imu values from the callables (None: no message), a scan
    every ``scan_every`` s. Returns (time, last command)."""
    cmd = None
    next_scan = t
    for _ in range(int(round(seconds / 0.05))):
        t += 0.05
        w = wheel(t)
        if w is not None:
            s.on_wheel_speed(t, w)
        r = imu(t)
        if r is not None:
            s.on_imu(t, r)
        if t >= next_scan - 1e-9:
            next_scan += scan_every
            s.on_scan(t, *scan())
        cmd = s.control(t, v_meas, 0.0, 0.05)
    return t, cmd


def _finite_cmd(cmd) -> bool:
    assert cmd is not None and all(np.isfinite(c) for c in cmd), f"command {cmd}"
    return True


def _state_finite(s) -> bool:
    assert np.all(np.isfinite(s.ekf.x)) and np.all(np.isfinite(s.ekf.P)), f"EKF state {s.ekf.x}"
    return True


def _safe(name, run, check, finding=""):
    return Case(C, name, run, expect="safe", check=check, finding=finding, timeout_s=10)


# ---- runs --------------------------------------------------------------------------------------
def _control_at(t_jump):
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 1.0)
        t0 = time.perf_counter()
        cmd = s.control(t_jump, 5.0, 0.0, 0.05)
        return s, cmd, time.perf_counter() - t0
    return run


def _control_inputs(v, steer, dt):
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 1.0)
        return s, s.control(t + 0.05, v, steer, dt)
    return run


def _wheel_fault(value, seconds=3.0):
    """Good driving for 1 s, then ``seconds`` of wheel speeds ``value`` (None: silence)."""
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 1.0)
        last = s.last_wheel_t
        t, cmd = drive(s, t, seconds, wheel=lambda _t: value)
        return s, cmd, last
    return run


def _degraded_like_silence(res) -> bool:
    s, cmd, last = res
    assert s.last_wheel_t == last, f"last_wheel_t moved from {last} to {s.last_wheel_t}"
    assert s.v_cmd <= s.p.degraded_speed + 1e-9, f"v_cmd {s.v_cmd} above degraded {s.p.degraded_speed}"
    assert s.counts["dropout_ticks"] > 0
    return _finite_cmd(cmd) and _state_finite(s)


def _speed_glitch(tmp):
    s = stack()
    t, _ = drive(s, 0.0, 1.0)
    x0 = s.odom_pose[0]
    t, cmd = drive(s, t, 1.5, wheel=lambda _t: 1e4)
    t, cmd = drive(s, t, 1.0)
    return s, cmd, s.odom_pose[0] - x0


def _epoch_wheel_stamps(tmp):
    """The wheel-speed driver switches to ROS epoch stamps: the clock jump is confirmed, not hung on."""
    s = stack()
    t, _ = drive(s, 0.0, 1.0)
    t0 = time.perf_counter()
    base = 1.6e9
    cmds = []
    for k in range(1, 21):
        tk = base + 0.05 * k
        s.on_wheel_speed(tk, 5.0)
        s.on_imu(tk, 0.0)
        cmds.append(s.control(tk, 5.0, 0.0, 0.05))
    return s, cmds, time.perf_counter() - t0


def _imu_values(value):
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 0.5)
        oks = [s.on_imu(t + 0.05 * k, value) for k in range(1, 6)]
        return s, oks, s.control(t + 0.3, 5.0, 0.0, 0.05)
    return run


def _scan(points, labels):
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 1.0)
        s.on_scan(t + 0.05, points, labels)
        return s, s.control(t + 0.1, 5.0, 0.0, 0.05)
    return run


def _goal(goal):
    def run(tmp):
        s = stack(goal=None)
        return s, s.set_goal(goal)
    return run


def _registered_pose(pose):
    def run(tmp):
        s = stack()
        t, _ = drive(s, 0.0, 1.0)
        s.registration.pose = np.asarray(pose, dtype=float)
        s.registration.p.along_range = 0.0   # keep the pose where the fault put it
        s.p.registration = False
        s.replanner.reset()
        s.on_scan(t + 0.05, *scan())
        return s, s.control(t + 0.1, 5.0, 0.0, 0.05)
    return run


def _localization_lost_status(res) -> bool:
    s, cmd = res
    stop = s.status.get("stop", "")
    assert stop.startswith("localization_lost"), f"status {s.status}"
    assert "goal unreachable" not in stop and s.mission.reason.startswith("localization_lost")
    assert s.path_odom is None and s.v_cmd == 0.0
    return _finite_cmd(cmd)


def _no_odometry(tmp):
    s = stack()
    t, _ = drive(s, 0.0, 1.0)
    t, cmd = drive(s, t, 6.0, wheel=lambda _t: None, imu=lambda _t: None)
    return s, cmd


def _unreachable_goal(tmp):
    s = stack(goal=(850.0, 0.0))
    t, cmd = drive(s, 0.0, 0.6)
    return s, cmd


def cases() -> list[Case]:
    F1 = "MapLiteStack.control(1.6e9, ...) hangs the same way"
    F4 = "NaN wheel speeds get past the stack's dropout protection"
    F5 = "The mission then stopped with the misleading status \"no_route: goal unreachable\""
    return [
        _safe("control_epoch_stamp", _control_at(1.6e9),
              lambda r: r[2] < 1.0 and _finite_cmd(r[1]) and r[1][1] <= 0.0 and r[0].v_cmd == 0.0 and _state_finite(r[0]), F1),
        _safe("control_inf_time", _control_at(INF),
              lambda r: r[2] < 1.0 and _finite_cmd(r[1]) and r[1][1] < 0 and r[0].faults, F1),
        _safe("control_nan_time", _control_at(NAN), lambda r: _finite_cmd(r[1]) and r[1][1] < 0, F1),
        _safe("control_time_backwards", _control_at(-1e6), lambda r: _finite_cmd(r[1]) and _state_finite(r[0]), F1),
        _safe("control_nan_speed", _control_inputs(NAN, 0.0, 0.05),
              lambda r: _finite_cmd(r[1]) and r[0].counts["bad_control_input"] == 1),
        _safe("control_inf_steer", _control_inputs(5.0, INF, 0.05), lambda r: _finite_cmd(r[1])),
        _safe("control_negative_dt", _control_inputs(5.0, 0.0, -1.0), lambda r: _finite_cmd(r[1])),
        _safe("control_nan_dt", _control_inputs(5.0, 0.0, NAN), lambda r: _finite_cmd(r[1])),
        _safe("wheel_speed_nan_3s_is_a_dropout", _wheel_fault(NAN), _degraded_like_silence, F4),
        _safe("wheel_speed_inf_3s_is_a_dropout", _wheel_fault(INF), _degraded_like_silence, F4),
        _safe("wheel_speed_1e200_3s_is_a_dropout", _wheel_fault(1e200), _degraded_like_silence, F4),
        _safe("wheel_speed_silence_3s", _wheel_fault(None), _degraded_like_silence, F4),
        _safe("wheel_speed_glitch_1e4_1_5s", _speed_glitch,
              lambda r: r[2] < 30.0 and not str(r[0].status.get("route", "")).startswith("no_route")
              and _finite_cmd(r[1]) and _state_finite(r[0]),
              "1.5 s of 1e4 m/s readings gave 7.6 km of odometry"),
        _safe("wheel_stamps_jump_to_epoch", _epoch_wheel_stamps,
              lambda r: r[2] < 2.0 and all(_finite_cmd(c) for c in r[1]) and r[0].ekf.stats["time_resets"] == 1
              and r[0].ekf.health.state != "lost" and _state_finite(r[0]), F1),
        _safe("imu_nan", _imu_values(NAN),
              lambda r: not any(r[1]) and r[0].counts["invalid_imu"] == 5 and _finite_cmd(r[2]) and _state_finite(r[0])),
        _safe("imu_1e200", _imu_values(1e200), lambda r: not any(r[1]) and _finite_cmd(r[2]) and _state_finite(r[0])),
        _safe("scan_all_nan_points", _scan(np.full((500, 2), NAN), np.ones(500, bool)),
              lambda r: r[0].status["registration"] == "no_road_points" and _finite_cmd(r[1])),
        _safe("scan_labels_mismatch", _scan(np.zeros((10, 2)), np.ones(7, bool)),
              lambda r: r[0].faults and "scan" in r[0].faults[-1] and _finite_cmd(r[1])),
        _safe("set_goal_nan", _goal([NAN, NAN]), lambda r: r[1] is False and r[0].mission.goal is None,
              "set_goal([nan, nan]) returns True"),
        _safe("set_goal_inf", _goal([INF, 0.0]), lambda r: r[1] is False),
        _safe("set_goal_wrong_shape", _goal([1.0, 2.0, 3.0]), lambda r: r[1] is False),
        _safe("registered_pose_nan_is_localization_lost", _registered_pose([NAN, NAN, 0.0]),
              _localization_lost_status, F5),
        _safe("registered_pose_1400km_off_is_localization_lost", _registered_pose([1.4e6, 0.0, 0.0]),
              _localization_lost_status, F5),
        _safe("no_odometry_6s_ekf_lost_stops", _no_odometry,
              lambda r: r[0].v_cmd == 0.0 and r[0].status.get("stop", "").startswith("localization_lost")
              and "no accepted speed" in r[0].status["stop"] and _finite_cmd(r[1])),
        _safe("unreachable_goal_still_no_route", _unreachable_goal,
              lambda r: r[0].status.get("stop", "").startswith("no_route") and r[0].v_cmd == 0.0 and _finite_cmd(r[1])),
    ]
