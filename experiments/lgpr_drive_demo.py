"""A short closed-loop LGPR drive (thesis 5.5, 5.7.3 "Driving Mode") with the correlation localizer.

On a generated GROUNDED root (default data/grounded_synth) the car drives one route's clear map
run in each asked weather (src.sim.lgpr.closed_loop, src.runtime.lgpr.drive) and the script prints
km, disengagements, cross-track and total error means and the fix rate, and draws the drives into
experiments/results/lgpr_drive_demo.png.

    .venv/bin/python experiments/lgpr_drive_demo.py [--root data/grounded_synth] [--route 0]
        [--weathers clear rain] [--sweeps 1200]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from src.runtime.lgpr.correlation import CorrelationLocalizer, split_config  # noqa: E402
from src.runtime.lgpr.drive import CorrelationSweep, LgprDrive  # noqa: E402
from src.runtime.lgpr.map import LgprMap  # noqa: E402
from src.sim.lgpr.closed_loop import ClosedLoopParams, LgprClosedLoopWorld, run_drive  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(ROOT / "data" / "grounded_synth"))
    ap.add_argument("--route", type=int, default=0)
    ap.add_argument("--weathers", nargs="+", default=["clear", "snow", "rain"])
    ap.add_argument("--sweeps", type=int, default=1200)
    ap.add_argument("--start-speed", type=float, default=5.0)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "lgpr_drive_demo.png"))
    args = ap.parse_args(argv)
    import yaml

    corr_cfg = yaml.safe_load((ROOT / "configs" / "estimator" / "lgpr_correlation.yaml").read_text())
    loc_cfg, run_cfg = split_config(corr_cfg)
    results, logs = {}, {}
    for w in args.weathers:
        world = LgprClosedLoopWorld.from_dataset(args.root, args.route, w,
                                                 params=ClosedLoopParams(start_speed_mps=args.start_speed))
        tunnel = LgprMap(world.map_frames, *world.map_poses.T)
        car = LgprDrive(world.map_poses[:, :2], CorrelationSweep(CorrelationLocalizer(tunnel, loc_cfg), run_cfg))
        log = run_drive(world, car, max_sweeps=args.sweeps)
        results[w] = log.summary()
        results[w]["target_run"] = world.target_info.run_id
        logs[w] = (world, log)
        s = results[w]
        print(f"[lgpr_drive_demo] {w}: {s['km']:.3f} km, {s['disengagements']} disengagements, cross-track mean "
              f"{s['cross_track_mean_m']:.3f} m (max {s['cross_track_max_m']:.3f}), total mean {s['total_mean_m']:.3f} m, "
              f"fix rate {s['fix_rate']:.2f}, loop {s['loop_ms_median']:.1f} ms/sweep (median)")
    _plot(Path(args.out), logs)
    print(json.dumps({w: {k: v for k, v in r.items() if k != "where"} for w, r in results.items()}, indent=1))
    return results


def _plot(out: Path, logs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, figsize=(9, 7))
    for w, (world, log) in logs.items():
        a = log.arrays()
        o = world.reference.xy[0]
        axes[0].plot(*(a["true"][:, :2] - o).T, lw=1, label=f"{w}: true path")
        axes[1].plot(a["s"], a["cross_track"], lw=1, label=w)
        for d in log.disengagements:
            axes[0].plot(d.x - o[0], d.y - o[1], "rx")
    ref = logs[next(iter(logs))][0].reference
    axes[0].plot(*(ref.xy - ref.xy[0]).T, "k--", lw=0.8, label="reference (clear map run)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=7)
    axes[0].set_title("Closed-loop LGPR drive, correlation localizer + dual EKF + pure pursuit")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set_xlabel("along the reference (m)")
    axes[1].set_ylabel("true cross-track (m)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
