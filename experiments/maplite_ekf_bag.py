"""EKF (thesis 5.4.3) on a real ROS bag: wheel odometry + IMU fused by the local instance, compared
with the GPS track. `python experiments/maplite_ekf_bag.py [--bag PATH]`

The bag (robot_localization's test1.bag, a Clearpath Husky) has /husky_velocity_controller/odom
(wheel odometry: forward speed, yaw rate), /imu/data (mounted rotated, gravity on its y axis: the
body yaw rate is taken from the IMU axis whose rate correlates best with the wheel yaw rate, +y
here), and /fix (NavSatFix). The EKF fuses the wheel speed and the IMU yaw rate, starting at
the first GPS fix with the heading of the first 10 m of GPS track (the IMU has no usable absolute
yaw in this frame). Writes experiments/results/maplite_ekf_bag.{png,json}: the GPS track, the
fused track, the raw wheel-odometry dead reckoning, and RMSE of each against GPS.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from src.evaluation.ekf_bag import fuse, read_bag  # noqa: E402
from src.utils.paths import real_data_dir  # noqa: E402

DEFAULT_BAG = real_data_dir() / "sensor_logs" / "robot_localization_test1.bag"


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bag", default=os.environ.get("MAPLITE_BAG", str(DEFAULT_BAG)))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"))
    args = ap.parse_args()
    res = fuse(read_bag(args.bag))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    ax.plot(res["gps"][:, 1], res["gps"][:, 2], "k.", ms=3, label="GPS /fix")
    ax.plot(res["fused"][:, 1], res["fused"][:, 2], "b-", label=f"EKF wheel+IMU (RMSE {res['rmse_fused_m']:.2f} m)")
    ax.plot(res["wheel"][:, 1], res["wheel"][:, 2], "r--", label=f"wheel odometry only (RMSE {res['rmse_wheel_m']:.2f} m)")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("robot_localization test1.bag: EKF (thesis 5.4.3) vs GPS")
    ax.legend()
    fig.savefig(out / "maplite_ekf_bag.png", dpi=120, bbox_inches="tight")
    summary = {k: res[k] for k in ("rmse_fused_m", "rmse_wheel_m", "gps_length_m", "imu_axis", "imu_sign", "ekf_stats", "epsg")}
    (out / "maplite_ekf_bag.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
