"""The closed-loop LGPR world, its safety driver and the car-side drive loop (thesis 5.4.3, 5.5, 5.7.3), on known answers.

Control-only cases use the oracle localizer (the true pose as every fix) on hand-made references
(a straight line, a 30 m radius arc) without rendering the radar; the radar cases run on the
generated default dataset (marked slow, skipped without it).
"""

import numpy as np
import pytest

from src.runtime.lgpr.drive import DRIVE, STOP, CorrelationSweep, DriveParams, LgprDrive, ReferencePath, Sweep
from src.runtime.lgpr.tracking import NO_FIX, Fix, TrackerConfig
from src.sim.lgpr.closed_loop import (ClosedLoopParams, LgprClosedLoopWorld, OracleLocalizer, SafetyDriver,
                                      SafetyParams, run_drive)
from tests.helpers.paths import GROUNDED

X0, Y0 = 457100.0, 5430100.0


def straight(length=70.0):
    s = np.arange(0.0, length, 0.1)
    return np.stack([X0 + s, Y0 + 0.0 * s], axis=1)


def arc(length=70.0, radius=30.0):
    a = np.arange(0.0, length, 0.1) / radius
    return np.stack([X0 + radius * np.sin(a), Y0 + radius * (1.0 - np.cos(a))], axis=1)


def oracle_world(ref, start_speed=5.0, **kw):
    world = LgprClosedLoopWorld(ref, params=ClosedLoopParams(render_radar=False, start_speed_mps=start_speed, **kw))
    return world, LgprDrive(ref, OracleLocalizer(world))


class SilentAfter(OracleLocalizer):
    """The oracle until ``t_off`` (s after the world's start), then "no fix" on every sweep."""

    def __init__(self, world, t_off):
        super().__init__(world)
        self.t_off = world.t0 + t_off

    def localize(self, frame, pred):
        if self.world.t >= self.t_off:
            return Fix(status=NO_FIX, reason="silent")
        return super().localize(frame, pred)


@pytest.mark.parametrize("shape", [straight, arc], ids=["straight", "arc_r30"])
def test_perfect_localizer_follows_the_reference_within_centimetres(shape):
    ref = shape()
    world, car = oracle_world(ref)
    log = run_drive(world, car, max_sweeps=1500)
    a = log.arrays()
    settled = a["t"] - a["t"][0] > 1.0
    assert not log.disengagements
    assert np.abs(a["cross_track"][settled]).max() < 0.06
    assert np.abs(a["cross_track"][settled]).mean() < 0.03
    assert log.reached_end                                   # stops at the end of the reference ...
    assert ReferencePath(ref).length - a["s"][-1] < 4.0      # ... within the stop margin
    assert a["speed"].max() <= DriveParams().v_max_mps * 1.05  # the speed law's v_max (15 mph)
    assert set(a["mode"]) == {DRIVE}


def test_speed_law_slows_the_car_in_a_tight_turn():
    world, car = oracle_world(arc(length=60.0, radius=12.0), start_speed=3.0)
    log = run_drive(world, car, max_sweeps=600)
    a = log.arrays()
    # delta ~ atan(L / R) = 0.22 rad: v = alpha v_max / |delta| ~ 0.45 v_max
    v_law = 0.1 * DriveParams().v_max_mps / np.arctan(2.7 / 12.0)
    assert abs(np.median(a["speed"][200:]) - v_law) < 0.5
    assert np.abs(a["cross_track"][200:]).max() < 0.15


def test_big_lateral_offset_gives_one_disengagement_and_a_reset_onto_the_reference():
    ref = straight(90.0)
    world, car = oracle_world(ref)
    safety = SafetyDriver()
    run_drive(world, car, safety, max_sweeps=300, stop_at_end=False)
    x, y, yaw = world.true_pose
    world.vehicle.set_pose((x, y + 1.5, yaw + 0.1))         # a gust: 1.5 m off, heading away
    log = run_drive(world, car, safety, max_sweeps=600, stop_at_end=False)
    assert len(safety.disengagements) == 1
    d = safety.disengagements[0]
    assert d.reason == "cross_track" and d.cross_track_m == pytest.approx(1.5, abs=0.05)
    assert d.y == pytest.approx(Y0 + 1.5, abs=0.05)
    a = log.arrays()
    assert abs(a["cross_track"][1]) < 1e-6 and abs(a["true"][1, 2]) < 1e-6   # back on the reference, along it
    assert np.abs(a["cross_track"][1:]).max() < 0.1          # and the drive goes on, on the path
    assert a["speed"][-1] > 3.0


def test_no_fix_for_two_seconds_while_moving_disengages_once():
    ref = straight(120.0)
    world = LgprClosedLoopWorld(ref, params=ClosedLoopParams(render_radar=False, start_speed_mps=5.0))
    car = LgprDrive(ref, SilentAfter(world, 1.0))
    safety = SafetyDriver()
    log = run_drive(world, car, safety, max_sweeps=900)
    assert len(safety.disengagements) == 1
    d = safety.disengagements[0]
    assert d.reason == "no_fix"
    # the first silent sweep is at t_off; the rule fires on the first sweep more than 2 s later
    t_first_silent = log.t[int(np.argmin(log.fix_ok))]
    assert t_first_silent + 2.0 < d.t <= t_first_silent + 2.0 + 1.5 / 126
    # handed back, the car never gets a fix: it brakes to a stop (standing still is no disengagement)
    a = log.arrays()
    assert a["mode"][-1] == STOP and a["speed"][-1] < 0.05


def test_no_fix_while_standing_is_no_disengagement():
    ref = straight(60.0)
    world = LgprClosedLoopWorld(ref, params=ClosedLoopParams(render_radar=False, start_speed_mps=0.0))
    car = LgprDrive(ref, SilentAfter(world, 0.0))
    log = run_drive(world, car, max_sweeps=400)
    assert not log.disengagements and max(log.speed) < 0.05 and set(log.mode) == {STOP}


def test_car_slows_then_stops_when_the_fixes_stop_and_the_covariance_grows():
    ref = straight(200.0)
    world = LgprClosedLoopWorld(ref, params=ClosedLoopParams(render_radar=False, start_speed_mps=5.0))
    car = LgprDrive(ref, SilentAfter(world, 1.0))
    never = SafetyDriver(SafetyParams(max_cross_track_m=50.0, max_no_fix_s=1e9))
    log = run_drive(world, car, never, max_sweeps=2500, stop_at_end=False)
    a = log.arrays()
    silent = a["t"] >= world.t0 + 1.0
    assert a["mode"][~silent][-1] == DRIVE
    assert "slow" in set(a["mode"][silent])                  # degraded first ...
    first_slow = np.flatnonzero(silent & (a["mode"] != DRIVE))[0]
    assert a["speed"][-1] < 0.05 and a["mode"][-1] == STOP   # ... then stopped, never drifting on
    assert np.abs(a["cross_track"]).max() < 1.0
    assert a["t"][first_slow] - (world.t0 + 1.0) < 3.0


def _sweep(t=1.0, frame=None, **kw):
    return Sweep(t, frame, np.array([X0, Y0, 0.0]), **kw)


def test_drive_loop_never_raises_on_bad_input():
    ref = straight(40.0)
    world, car = oracle_world(ref)
    run_drive(world, car, max_sweeps=50, stop_at_end=False)

    class Raising:
        lever_m, tracker_config = (0.0, 0.0), TrackerConfig(fusion="ekf")

        def localize(self, frame, pred):
            raise RuntimeError("boom")

    bad = LgprDrive(ref, Raising())
    nan_frame = np.full((11, 369), np.nan)
    cases = [_sweep(frame=nan_frame), _sweep(t=float("nan")), _sweep(frame="garbage"),
             Sweep(2.0, None, None), Sweep(2.1, nan_frame, np.full(3, np.nan), encoder=np.full((2, 3), np.nan),
                                           imu=np.full((3, 3), np.inf), steering_angle=float("nan")),
             object()]
    for drive in (car, bad):
        for sw in cases:
            cmd, status = drive.step(sw)
            assert np.isfinite(cmd.steer_rate) and np.isfinite(cmd.accel)
            if drive is bad:
                assert not status.fix.ok and status.mode == STOP
    # a NaN frame through the real correlation localizer: "no fix" with the reason, no exception
    from src.runtime.lgpr.correlation import CorrelationLocalizer
    from src.runtime.lgpr.map import LgprMap

    rng = np.random.default_rng(0)
    s = np.arange(0.0, 10.0, 0.1)
    tunnel = LgprMap(rng.normal(0, 10, (s.size, 11, 369)).astype(np.float32), X0 + s, np.full(s.size, Y0), np.zeros(s.size))
    corr = LgprDrive(ref, CorrelationSweep(CorrelationLocalizer(tunnel)))
    encoder = np.column_stack([np.arange(0.0, 0.5, 0.01), np.zeros(50), np.zeros(50)])
    imu = np.column_stack([np.arange(0.0, 0.5, 0.01), np.zeros(50), np.zeros(50)])
    cmd, status = corr.step(Sweep(0.5, nan_frame, np.array([X0 + 1.0, Y0, 0.0]), encoder, imu))
    assert status.fix.status == NO_FIX and "NaN" in status.fix.reason and status.mode == STOP
    assert status.error == "" and cmd.accel <= 0.0


def test_reference_projection_signs_and_ends():
    ref = ReferencePath(straight(10.0))
    s, lat, _ = ref.project((X0 + 4.0, Y0 + 0.7))
    assert s == pytest.approx(4.0) and lat == pytest.approx(0.7)
    s, lat, _ = ref.project((X0 + 12.0, Y0 - 0.3))     # past the end: the end segment's line
    assert lat == pytest.approx(-0.3)
    np.testing.assert_allclose(ref.pose_at(2.5), [X0 + 2.5, Y0, 0.0], atol=1e-9)


# ---- the radar in the loop: the generator's code path, on the default dataset ----------------------
needs_data = pytest.mark.skipif(not (GROUNDED / "manifest.json").is_file(), reason="default dataset not generated")


@pytest.fixture(scope="module")
def clear_world():
    return LgprClosedLoopWorld.from_dataset(GROUNDED, 0, "clear", params=ClosedLoopParams(start_speed_mps=5.0))


@pytest.mark.slow
@needs_data
def test_radar_at_a_map_pose_correlates_with_the_map_frame(clear_world):
    from src.sim.lgpr.properties import frame_correlation

    w = clear_world
    rs = []
    for i in (400, 900, 1500):
        x, y, yaw, roll, pitch = w.map_poses[i]
        w.vehicle.set_pose((x, y, yaw))
        same = frame_correlation(w.sense().frame.astype(float), w.map_frames[i].astype(float))
        w.vehicle.set_pose((x - 0.5 * np.sin(yaw), y + 0.5 * np.cos(yaw), yaw))
        off = frame_correlation(w.sense().frame.astype(float), w.map_frames[i].astype(float))
        rs.append((same, off))
    rs = np.array(rs)
    assert rs[:, 0].min() > 0.75 and rs[:, 1].max() < 0.5


@pytest.mark.slow
@needs_data
def test_correlation_localizer_drives_the_map_run_in_closed_loop():
    from src.runtime.lgpr.correlation import CorrelationLocalizer
    from src.runtime.lgpr.map import LgprMap

    world = LgprClosedLoopWorld.from_dataset(GROUNDED, 0, "clear", params=ClosedLoopParams(start_speed_mps=5.0))
    tunnel = LgprMap(world.map_frames, *world.map_poses.T)
    car = LgprDrive(world.map_poses[:, :2], CorrelationSweep(CorrelationLocalizer(tunnel)))
    log = run_drive(world, car, max_sweeps=300)
    sm = log.summary()
    assert sm["disengagements"] == 0 and sm["loop_errors"] == 0
    assert sm["fix_rate"] > 0.9
    assert sm["cross_track_mean_m"] < 0.15 and sm["total_mean_m"] < 0.15
