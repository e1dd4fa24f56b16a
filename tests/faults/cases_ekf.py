"""Fault cases of the 8-state EKF of thesis 5.4.3 (src/runtime/ekf.py): clock jumps forward, backward,
repeated and non-finite stamps; NaN / inf / 1e200 values for every ``update_*`` method; zero,
negative, NaN and infinite variances; outlier bursts of several lengths and kinds; speed glitches;
``reset_position`` with bad values; a state poisoned from outside; bad constructor parameters.

A runtime loop never raises for a sensor value: each case checks the returned bool, the state's
finiteness and the health the stack and the LGPR tracker act on. Bad constructor parameters and
wrong measurement shapes (a caller's bug) are clear project errors."""

from __future__ import annotations

import time

import numpy as np

from tests.faults.harness import Case

C = "ekf"
NAN, INF = float("nan"), float("inf")


def _finite(f) -> bool:
    assert np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P)), f"state not finite: x={f.x}"
    return True


def local(T: float = 1.0, v: float = 2.0, w: float = 0.0, rate: float = 50.0):
    """A local (odometry) filter driven for T s at speed v, yaw rate w."""
    from src.runtime.ekf import make_local_ekf

    f = make_local_ekf()
    dt = 1.0 / rate
    for k in range(1, int(round(T * rate)) + 1):
        f.update_wheel_speed(k * dt, v)
        f.update_imu(k * dt, w)
    return f


def straight(bad=None, T: float = 17.0, v: float = 5.0, seed: int = 0):
    """A global filter on a straight drive at v m/s along x: odometry at 20 Hz, fixes at 10 Hz
    (0.3 m noise, var 0.25). ``bad(t, true_x, rng)`` replaces a fix where it returns one.
    Returns (filter, rows of (t, error m, health state))."""
    from src.runtime.ekf import make_global_ekf

    rng = np.random.default_rng(seed)
    f = make_global_ekf(x0=[0, 0, 0, v, 0, 0, 0, 0])
    rows = []
    for k in range(1, int(round(T / 0.05)) + 1):
        t = k * 0.05
        f.update_wheel_speed(t, v + rng.normal(0, 0.05))
        f.update_imu(t, rng.normal(0, 0.01))
        if k % 2 == 0:
            z = np.array([v * t, 0.0]) + rng.normal(0, 0.3, 2)
            b = bad(t, v * t, rng) if bad is not None else None
            f.update_pose_fix(t, *(z if b is None else b), var_xy=0.25)
        rows.append((t, float(np.hypot(f.x[0] - v * t, f.x[1])), f.health.state))
    return f, rows


def never_ok_far(rows, limit=5.0) -> bool:
    bad = [(round(t, 2), round(e, 1)) for t, e, h in rows if h == "ok" and e > limit]
    assert not bad, f"health 'ok' while more than {limit} m off at {bad[:3]}"
    return True


def _safe(name, run, check, finding=""):
    return Case(C, name, run, expect="safe", check=check, finding=finding, timeout_s=5)


def _err(name, run, mentions, finding=""):
    return Case(C, name, run, expect="error", mentions=mentions, finding=finding, timeout_s=5)


# ---- time ------------------------------------------------------------------------------------
def _epoch_stamp(tmp):
    from src.runtime.ekf import make_local_ekf

    f = make_local_ekf()
    t0 = time.perf_counter()
    ok = f.update_wheel_speed(1.6e9, 5.0)
    return ok, time.perf_counter() - t0, f


def _predict_to(value):
    def run(tmp):
        f = local()
        return f.predict_to(value), f
    return run


def _stamp(value):
    def run(tmp):
        f = local()
        return f.update_wheel_speed(value, 2.0), f
    return run


def _confirmed_jump(tmp):
    f = local()
    res = [f.update_wheel_speed(1e9 + 0.02 * k, 2.0) for k in range(3)]
    h_after = f.health
    return res, f, h_after


def _single_glitch_stamp(tmp):
    f = local()
    glitch = f.update_wheel_speed(1e9, 2.0)
    res = [f.update_wheel_speed(1.0 + 0.02 * k, 2.0) for k in range(1, 20)]
    return glitch, res, f


def _alternating_glitches(tmp):
    f = local()
    res = []
    for k in range(1, 40):
        t = 1.0 + 0.02 * k
        res.append(f.update_wheel_speed(1e9 + t if k % 2 else t, 2.0))
    return res, f


def _repeated_stamps(tmp):
    f = local()
    t = f.t
    return [f.update_wheel_speed(t, 2.0) for _ in range(5)] + [f.update_imu(t, 0.0) for _ in range(5)], f


def _late_in_history(tmp):
    f = local()
    return f.update_imu(f.t - 0.3, 0.0), f


def _late_beyond_history(tmp):
    f = local(T=3.0)
    return f.update_imu(f.t - 2.5, 0.0), f


def _flood_same_stamp(tmp):
    from src.runtime.ekf import MAX_HISTORY

    f = local()
    t0 = time.perf_counter()
    for _ in range(3000):
        f.update_wheel_speed(f.t, 2.0)
    return f, time.perf_counter() - t0, MAX_HISTORY


def _time_jump_global(tmp):
    f, _ = straight(T=3.0)
    f.predict_to(5e8)
    f.predict_to(5e8 + 1)
    f.predict_to(5e8 + 2)
    return f


# ---- values ----------------------------------------------------------------------------------
def _wheel(values, var=0.05 ** 2):
    def run(tmp):
        f = local()
        vx = f.x[3]
        res = [f.update_wheel_speed(f.t + 0.02 * (k + 1), v, var) for k, v in enumerate(values)]
        return res, f, vx
    return run


def _imu(rate=0.0, yaw=None, var_rate=0.01 ** 2, var_yaw=0.02 ** 2):
    def run(tmp):
        f = local()
        return f.update_imu(f.t + 0.02, rate, var_rate, yaw, var_yaw), f
    return run


def _fix(x=10.0, y=0.0, theta=None, var_xy=0.25, var_theta=0.05 ** 2):
    def run(tmp):
        f, _ = straight(T=2.0)
        P = f.P.copy()
        return f.update_pose_fix(f.t + 0.01, x, y, theta, var_xy, var_theta), f, P
    return run


def _update(z, idx, R):
    def run(tmp):
        f = local()
        return f.update(f.t + 0.02, z, idx, R, "test"), f
    return run


def _rejected(res) -> bool:
    ok, f = res[0], res[1]
    assert ok is False, f"accepted: {ok}"
    assert f.last_result in ("invalid", "time", "gated", "too_late"), f.last_result
    return _finite(f)


def _fix_rejected(res) -> bool:
    ok, f, P = res
    assert ok is False and f.last_result == "invalid", (ok, f.last_result)
    assert np.array_equal(f.P, P) or np.all(np.diag(f.P) > 0)
    return _finite(f) and f.P[0, 0] > 0


# ---- outliers and recovery ---------------------------------------------------------------------
def _twelve_bad_fixes(tmp):
    """Good fixes every 0.1 s, then 12 fixes at (1e6, 1e6) 0.02 s apart."""
    f, rows = straight(T=6.0)
    t = f.t
    res = [f.update_pose_fix(t + 0.02 * k + 0.001, 1e6, 1e6, var_xy=0.25) for k in range(12)]
    tail = []
    for k in range(1, 41):
        tk = t + 0.3 + 0.05 * k
        f.update_wheel_speed(tk, 5.0)
        if k % 2 == 0:
            f.update_pose_fix(tk, 5.0 * tk, 0.0, var_xy=0.25)
        tail.append(float(np.hypot(f.x[0] - 5.0 * tk, f.x[1])))
    return res, f, tail


def _burst(kind, start=2.0, length=5.0):
    def bad(t, x, rng):
        if not (start <= t < start + length):
            return None
        if kind == "1e6":
            return np.array([1e6, 1e6])
        if kind == "offset":
            return np.array([x + 50.0, 0.0]) + rng.normal(0, 0.3, 2)
        if kind == "random":
            return np.array([x, 0.0]) + rng.uniform(-300, 300, 2)
        if kind == "nan":
            return np.array([NAN, NAN])
        if kind == "lateral":
            return np.array([x, 6.0]) + rng.normal(0, 0.3, 2)
        raise ValueError(kind)

    def run(tmp):
        return straight(bad, T=start + length + 10.0)
    return run


def _recovered(res) -> bool:
    f, rows = res
    never_ok_far(rows)
    t_end, e_end, h_end = rows[-1]
    assert e_end < 1.0 or h_end == "lost", f"{e_end:.2f} m off at the end, health {h_end}"
    return _finite(f)


def _long_offset_flagged(res) -> bool:
    """A consistent offset longer than the reset hold cannot be told from a true jump (ekf.py):
    the reset into it is flagged for the whole hold, and the filter comes back after it ends."""
    f, rows = res
    first = next(t for t, e, h in rows if e > 5.0)
    held = {h for t, e, h in rows if first + 0.1 <= t < first + 9.9}
    assert held == {"degraded"}, f"health during the hold after the reset: {held}"
    assert rows[-1][1] < 1.0 and f.stats["cluster_resets"] == 2
    return _finite(f)


def _long_silence(tmp):
    f, rows = straight(lambda t, x, rng: np.array([NAN, NAN]) if t >= 2.0 else None, T=13.0)
    return f, rows


def _speed_glitch(v_glitch, seconds=1.5):
    def run(tmp):
        f = local(T=2.0, v=5.0)
        x0 = f.x[0]
        res = []
        t = f.t
        for k in range(int(round(seconds / 0.02))):
            t += 0.02
            res.append(f.update_wheel_speed(t, v_glitch))
            f.update_imu(t, 0.0)
        moved = f.x[0] - x0
        return res, f, moved, seconds
    return run


def _no_glitch_odometry(res) -> bool:
    ok, f, moved, seconds = res
    assert not any(ok), "a glitch reading was taken"
    assert moved < 5.0 * seconds + 2.0, f"odometry moved {moved:.1f} m in {seconds} s"
    return _finite(f)


def _hard_stop(tmp):
    f = local(T=3.0, v=6.0)
    t = f.t
    for _ in range(30):
        t += 0.02
        f.update_wheel_speed(t, 0.0)
    return f


def _reset_position(x, y, var):
    def run(tmp):
        f, _ = straight(T=2.0)
        before = f.x.copy()
        return f.reset_position(x, y, var), f, before
    return run


def _reset_refused(res) -> bool:
    ok, f, before = res
    assert ok is False and np.array_equal(f.x, before), "reset_position changed the state"
    return _finite(f)


def _poisoned_from_outside(tmp):
    f = local()
    f.x[3] = NAN                                        # e.g. a harness writing the state
    ok = f.update_wheel_speed(f.t + 0.02, 2.0)
    return ok, f


def _constructor(**kw):
    def run(tmp):
        from src.runtime.ekf import EKF, EkfGuards

        if "guards" in kw:
            return EKF(guards=EkfGuards(**kw["guards"]))
        return EKF(**kw)
    return run


def cases() -> list[Case]:
    F1 = "One timestamp jump hangs the EKF"
    F2 = "12 bad pose fixes in a row (0.24 s) make the global EKF diverge"
    F3 = "The EKF can be poisoned into a permanent NaN state"
    F5 = "A short speed glitch is force-accepted into odometry"
    F6 = "The EKF accepts a negative measurement variance"
    return [
        # time
        _safe("epoch_stamp_on_filter_started_at_0", _epoch_stamp,
              lambda r: r[0] is False and r[1] < 0.5 and r[2].t == 0.0 and _finite(r[2]), F1),
        _safe("predict_to_inf", _predict_to(INF), lambda r: r[0] is False and _finite(r[1]), F1),
        _safe("predict_to_minus_inf", _predict_to(-INF), lambda r: r[0] is False and _finite(r[1]), F1),
        _safe("predict_to_nan", _predict_to(NAN), lambda r: r[0] is False and _finite(r[1]), F1),
        _safe("nan_stamp", _stamp(NAN), lambda r: r[0] is False and r[1].stats["bad_time"] == 1 and _finite(r[1]), F1),
        _safe("inf_stamp", _stamp(INF), lambda r: r[0] is False and _finite(r[1]), F1),
        _safe("backward_clock_jump", _stamp(-1e6), lambda r: r[0] is False and r[1].last_result == "time"
              and r[1].t == 1.0 and _finite(r[1]), F1),
        _safe("confirmed_forward_jump_resets_clock", _confirmed_jump,
              lambda r: r[1].stats["time_resets"] == 1 and r[1].t == 1e9 + 0.04 and r[2].state != "lost"
              and _finite(r[1]), F1),
        _safe("single_glitch_stamp_ignored", _single_glitch_stamp,
              lambda r: r[0] is False and all(r[1]) and r[2].stats["time_resets"] == 0 and r[2].health.ok, F1),
        _safe("alternating_glitch_stamps_never_reset", _alternating_glitches,
              lambda r: r[1].stats["time_resets"] == 0 and sum(r[0]) >= 19 and _finite(r[1]), F1),
        _safe("repeated_stamps_applied", _repeated_stamps, lambda r: all(r[0]) and _finite(r[1])),
        _safe("late_within_history_replayed", _late_in_history,
              lambda r: r[0] is True and r[1].stats["replayed"] > 0 and _finite(r[1])),
        _safe("late_beyond_history_dropped", _late_beyond_history,
              lambda r: r[0] is False and r[1].last_result == "too_late" and _finite(r[1])),
        _safe("flood_of_one_stamp_bounded", _flood_same_stamp,
              lambda r: len(r[0]._history) <= r[2] and r[1] < 3.0 and _finite(r[0])),
        _safe("confirmed_jump_global_is_lost", _time_jump_global,
              lambda r: r.health.state == "lost" and "clock jumped" in r.health.reason and _finite(r), F1),
        # values, every update_* method
        _safe("wheel_speed_nan", _wheel([NAN]), lambda r: r[0] == [False] and r[1].x[3] == r[2] and _finite(r[1]), F3),
        _safe("wheel_speed_inf", _wheel([INF]), lambda r: r[0] == [False] and _finite(r[1]), F3),
        _safe("wheel_speed_1e200_x12", _wheel([1e200] * 12),
              lambda r: not any(r[0]) and abs(r[1].x[3] - 2.0) < 0.1 and _finite(r[1]), F3),
        _safe("wheel_speed_minus_1e4", _wheel([-1e4] * 5), lambda r: not any(r[0]) and _finite(r[1]), F5),
        _safe("wheel_speed_var_zero", _wheel([2.0], var=0.0), lambda r: r[0] == [False] and _finite(r[1]), F6),
        _safe("wheel_speed_var_negative", _wheel([2.0], var=-0.01), lambda r: r[0] == [False] and _finite(r[1]), F6),
        _safe("imu_rate_nan", _imu(rate=NAN), _rejected, F3),
        _safe("imu_rate_1e200", _imu(rate=1e200), _rejected, F3),
        _safe("imu_yaw_inf", _imu(yaw=INF), _rejected, F3),
        _safe("imu_yaw_var_nan", _imu(yaw=0.0, var_yaw=NAN), _rejected, F6),
        _safe("imu_rate_var_negative", _imu(var_rate=-1e-4), _rejected, F6),
        _safe("pose_fix_nan_x", _fix(x=NAN), _fix_rejected, F3),
        _safe("pose_fix_inf_y", _fix(y=INF), _fix_rejected, F3),
        _safe("pose_fix_1e300", _fix(x=1e300, y=1e300), _fix_rejected, F3),
        _safe("pose_fix_nan_heading", _fix(theta=NAN), _fix_rejected, F3),
        _safe("pose_fix_var_negative", _fix(var_xy=-1.0), _fix_rejected, F6),
        _safe("pose_fix_var_zero", _fix(var_xy=0.0), _fix_rejected, F6),
        _safe("pose_fix_var_nan", _fix(var_xy=NAN), _fix_rejected, F6),
        _safe("pose_fix_var_inf", _fix(var_xy=INF), _fix_rejected, F6),
        _safe("pose_fix_var_theta_negative", _fix(theta=0.0, var_theta=-1.0), _fix_rejected, F6),
        _safe("update_covariance_not_symmetric", _update([1.0, 0.0], [3, 4], [[1.0, 0.5], [0.0, 1.0]]), _rejected, F6),
        _safe("update_covariance_not_positive_definite", _update([1.0, 0.0], [3, 4], [[1.0, 2.0], [2.0, 1.0]]),
              _rejected, F6),
        _err("update_wrong_shape", _update([1.0, 2.0], [3], [1.0]), ("EKF.update", "expected z")),
        _err("update_index_out_of_range", _update([1.0], [9], [1.0]), ("EKF.update", "state indices")),
        # outliers, recovery
        _safe("twelve_bad_fixes_in_0_24_s", _twelve_bad_fixes,
              lambda r: not any(r[0]) and r[1].stats["cluster_resets"] == 0 and max(r[2]) < 1.5 and _finite(r[1]), F2),
        _safe("burst_5s_fixed_point_1e6", _burst("1e6"), _recovered, F2),
        _safe("burst_5s_consistent_50m_offset", _burst("offset"), _recovered, F2),
        _safe("burst_5s_random_300m", _burst("random"), _recovered, F2),
        _safe("burst_5s_nan_fixes", _burst("nan"), _recovered, F2),
        _safe("burst_1s_lateral_6m", _burst("lateral", length=1.0), _recovered, F2),
        _safe("burst_12s_consistent_offset", _burst("offset", length=12.0), _long_offset_flagged, F2),
        _safe("no_fix_for_11s_is_lost", _long_silence,
              lambda r: r[1][-1][2] == "lost" and never_ok_far(r[1]) and _finite(r[0]), F2),
        _safe("speed_glitch_1e4_for_1_5s", _speed_glitch(1e4), _no_glitch_odometry, F5),
        _safe("speed_glitch_40mps_for_1_5s", _speed_glitch(40.0), _no_glitch_odometry, F5),
        _safe("hard_stop_recovers_by_cluster_reset", _hard_stop,
              lambda f: f.stats["cluster_resets"] >= 1 and abs(f.x[3]) < 0.5 and _finite(f)),
        _safe("reset_position_nan", _reset_position(NAN, 0.0, 1.0), _reset_refused),
        _safe("reset_position_1e300", _reset_position(1e300, 0.0, 1.0), _reset_refused),
        _safe("reset_position_negative_var", _reset_position(1.0, 0.0, -1.0), _reset_refused, F6),
        _safe("reset_position_inf_var", _reset_position(1.0, 0.0, INF), _reset_refused, F6),
        _safe("state_poisoned_from_outside_restored", _poisoned_from_outside,
              lambda r: r[1].stats["restored"] == 1 and _finite(r[1]), F3),
        # constructor
        _err("negative_process_noise", _constructor(process_noise=[-1.0] * 8), ("EKF process_noise",)),
        _err("nan_x0", _constructor(x0=[NAN] * 8), ("EKF x0",)),
        _err("nan_P0", _constructor(P0=np.full((8, 8), NAN)), ("EKF P0",)),
        _err("zero_max_dt", _constructor(max_dt=0.0), ("EKF max_dt",)),
        _err("nan_t0", _constructor(t0=NAN), ("EKF t0",)),
        _err("gate_probability_2", _constructor(gate_probability=2.0), ("EKF gate_probability",)),
        _err("guards_cluster_size_fraction", _constructor(guards={"cluster_size": 2.5}), ("EkfGuards.cluster_size",)),
        _err("guards_time_jump_inf", _constructor(guards={"max_time_jump_s": INF}), ("EkfGuards.max_time_jump_s",)),
    ]
