"""The EKF of thesis 5.4.3 on a real ROS bag: wheel odometry + IMU fused by the local filter, against GPS.

The bag (robot_localization's test1.bag, a Clearpath Husky) has /husky_velocity_controller/odom
(wheel odometry: forward speed, yaw rate), /imu/data (mounted rotated, gravity on its y axis: the
body yaw rate is taken from the IMU axis whose rate correlates best with the wheel yaw rate), and
/fix (NavSatFix). ``fuse`` starts the filter at the first GPS fix with the heading of the first
10 m of GPS track (the IMU has no usable absolute yaw in this frame) and reports the RMSE of the
fused track and of raw wheel dead reckoning against GPS. Reading the bag needs ``rosbags`` (the dev
extra). ``experiments/maplite_ekf_bag.py`` draws the figure; tests/maplite/test_ekf.py checks it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_bag(path) -> dict:
    """{'odom': (t, v, w), 'imu': (t, (N, 3) angular velocity), 'fix': (t, lat, lon, status)}."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such ROS bag")
    odom, imu, fix = [], [], []
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if conn.msgtype == "nav_msgs/msg/Odometry":
                odom.append((t, msg.twist.twist.linear.x, msg.twist.twist.angular.z))
            elif conn.msgtype == "sensor_msgs/msg/Imu":
                a = msg.angular_velocity
                imu.append((t, a.x, a.y, a.z))
            elif conn.msgtype == "sensor_msgs/msg/NavSatFix":
                fix.append((t, msg.latitude, msg.longitude, msg.status.status))
    odom, imu, fix = (np.array(sorted(x)) for x in (odom, imu, fix))
    if not len(odom) or not len(imu) or not len(fix):
        raise ValueError(f"{path}: needs Odometry, Imu and NavSatFix messages")
    return {"odom": odom, "imu": imu, "fix": fix}


def imu_yaw_axis(data) -> tuple[int, float]:
    """(IMU axis, sign) whose angular rate best matches the wheel-odometry yaw rate."""
    t, w = data["odom"][:, 0], data["odom"][:, 2]
    best = (2, 1.0, -np.inf)
    for ax in range(3):
        r = np.interp(t, data["imu"][:, 0], data["imu"][:, 1 + ax])
        c = np.corrcoef(r, w)[0, 1]
        if abs(c) > best[2]:
            best = (ax, float(np.sign(c)), abs(c))
    return best[0], best[1]


def fuse(data, process_noise=None) -> dict:
    from src.runtime.ekf import THESIS_PROCESS_NOISE, make_local_ekf
    from src.geometry.utm import lonlat_to_utm

    fix = data["fix"][data["fix"][:, 3] >= 0]
    e, n, epsg = lonlat_to_utm(fix[:, 2], fix[:, 1])
    gps = np.stack([fix[:, 0], e - e[0], n - n[0]], axis=1)
    dist = np.hypot(gps[:, 1], gps[:, 2])
    k = int(np.argmax(dist > 10.0))
    heading0 = float(np.arctan2(gps[k, 2], gps[k, 1]))
    ax, sign = imu_yaw_axis(data)
    t0 = max(gps[0, 0], data["odom"][0, 0])
    events = [(t, 0, v) for t, v, _ in data["odom"] if t >= t0] + \
             [(row[0], 1, sign * row[1 + ax]) for row in data["imu"] if row[0] >= t0]
    events.sort(key=lambda x: x[0])
    f = make_local_ekf(x0=[0, 0, heading0, 0, 0, 0, 0, 0], t0=t0, process_noise=process_noise or THESIS_PROCESS_NOISE)
    out = []
    for t, kind, val in events:
        if kind == 0:
            f.update_wheel_speed(t, val, 0.02 ** 2)
        else:
            f.update_imu(t, val, 0.02 ** 2)
        out.append((t, *f.pose))
    fused = np.array(out)
    # raw wheel odometry dead reckoning (speed and yaw rate from the wheels only)
    o = data["odom"][data["odom"][:, 0] >= t0]
    th = heading0 + np.concatenate([[0], np.cumsum(o[1:, 2] * np.diff(o[:, 0]))])
    x = np.concatenate([[0], np.cumsum(o[1:, 1] * np.cos(th[1:]) * np.diff(o[:, 0]))])
    y = np.concatenate([[0], np.cumsum(o[1:, 1] * np.sin(th[1:]) * np.diff(o[:, 0]))])
    wheel = np.stack([o[:, 0], x, y], axis=1)

    def rmse(track):
        gx = np.interp(gps[:, 0], track[:, 0], track[:, 1])
        gy = np.interp(gps[:, 0], track[:, 0], track[:, 2])
        ok = (gps[:, 0] >= track[0, 0]) & (gps[:, 0] <= track[-1, 0])
        return float(np.sqrt(np.mean((gx[ok] - gps[ok, 1]) ** 2 + (gy[ok] - gps[ok, 2]) ** 2)))

    return {"gps": gps, "fused": fused, "wheel": wheel, "epsg": epsg, "imu_axis": ax, "imu_sign": sign,
            "rmse_fused_m": rmse(fused), "rmse_wheel_m": rmse(wheel), "gps_length_m": float(np.sum(np.hypot(
                np.diff(gps[:, 1]), np.diff(gps[:, 2])))), "ekf_stats": f.stats}
