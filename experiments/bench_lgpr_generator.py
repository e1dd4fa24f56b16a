"""Speed of the synthetic LGPR world generator (thesis 5.4, 6.5; medians and
ratios: ARCHITECTURE.md, Tests and experiments).

Measures, single process and one BLAS thread (i.e. per core):
- LGPR frame synthesis (raw .gpr + .gmr, excluding file writing) in frames/s, per weather, median
  of repeats, with the ratio against a reference timed interleaved with it (so both see the same
  machine load): the bare dense 369x369 matrix product per trace (the cost of one wavelet
  convolution of every trace). On a shared machine the ratio is the stable number;
- the GROUNDED writer's frames/s (each frame written as .gpr and .gmr CSV);
- the frame count of the default and full catalogues (every run driven, no rendering) and the
  extrapolated generation time per core and on 2 cores.
Writes experiments/results/bench_lgpr_generator.json and prints a table. Runs in < 1 min.

    python experiments/bench_lgpr_generator.py [--repeats 7] [--batch 512]
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")  # per-core numbers: one BLAS thread, set before numpy loads

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from src.data.grounded.layout import RunInfo  # noqa: E402
from src.data.grounded.writer import GroundedWriter  # noqa: E402
from src.sim.lgpr.calibration import DayCalibration  # noqa: E402
from src.sim.lgpr.dataset import World, WorldParams, build_plan  # noqa: E402
from src.sim.lgpr.vehicle import drive  # noqa: E402
from src.sim.lgpr.weather import ground_state  # noqa: E402


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def synthesis(world: World, batch: int, repeats: int) -> dict:
    """Frames/s per weather and of the reference, measured interleaved (same machine load)."""
    route = world.routes[0]
    traj = drive(route, "right", 1, route.road_type, world.params.vehicle, np.random.default_rng(0))
    tl = np.arange(0.0, traj.duration, 1.0 / 126.0)[:batch]
    pose = traj.at(tl, ("x", "y", "yaw", "roll", "pitch", "heave"))
    day = DayCalibration.for_date("2021-06-07", 0, world.radar.depth)
    rng = np.random.default_rng(1)
    refl = np.random.default_rng(2).standard_normal((len(tl) * 11, 369)).astype(np.float32)
    toe = world.radar.toeplitz(0)
    jobs = {"reference_matmul": lambda: refl @ toe}
    for weather, sev in (("clear", 0.0), ("rain", 0.7), ("snow", 0.7)):
        g = ground_state(weather, sev, world.params.weather)

        def run(g=g):
            raw = world.radar.render(world.subsurface, pose["x"], pose["y"], pose["yaw"], pose["roll"], pose["pitch"],
                                     g, day, rng, heave=pose["heave"])
            day.remove_mean(raw)

        jobs[weather] = run
    times = {k: [] for k in jobs}
    for fn in jobs.values():
        fn()  # warm-up: caches, first touch
    for _ in range(repeats):
        for k, fn in jobs.items():
            times[k].append(_timed(fn))
    rates = {k: len(tl) / float(np.median(v)) for k, v in times.items()}
    ratio = [r / s for w in ("clear", "rain", "snow") for r, s in zip(times["reference_matmul"], times[w])]
    best = {k: len(tl) / float(np.min(v)) for k, v in times.items()}
    return {"median": rates, "best": best, "ratio_to_reference": float(np.median(ratio))}


def writer_rate(batch: int, repeats: int) -> float:
    rng = np.random.default_rng(3)
    frames = rng.integers(-60, 60, (batch, 11, 369)).astype(np.int8)
    tmp = Path(tempfile.mkdtemp(prefix="bench_lgpr_"))
    rates = []
    try:
        for k in range(repeats):
            info = RunInfo(k + 1, "2021-06-07", "urban", 0, "clear", 1, "right", 0.1, 10.0)
            t = time.perf_counter()
            with GroundedWriter(tmp).open_run(info) as run:
                run.write_lgpr(np.arange(batch), 1.6e9 + np.arange(batch) / 126.0, frames, frames)
                rows = np.zeros((20, 17))
                rows[:, 0] = 1.6e9 + np.arange(20) * 0.01
                rows[:, 10] = 1.0
                run.write_gps(rows)
                enc = np.c_[rows[:, :1], np.zeros((20, 2))]
                run.write_encoder(enc)
                run.write_imu(np.c_[rows[:, :1], np.zeros((20, 9)), np.ones(20)])
                run.write_odom(np.c_[rows[:, :1], np.zeros((20, 6)), np.ones(20)])
            rates.append(batch / (time.perf_counter() - t))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return float(np.median(rates))


def catalogue_frames(size: str) -> dict:
    params = WorldParams.build(size=size)
    routes, plans = build_plan(params)
    by_id = {r.route_id: r for r in routes}
    frames, km, seconds = 0, 0.0, 0.0
    for pl in plans:
        traj = drive(by_id[pl.info.route_id], pl.info.lane, pl.info.direction, pl.info.road_type,
                     params.vehicle, np.random.default_rng(pl.seed), rate_hz=50.0)
        frames += int(traj.duration * params.sensors.lgpr_rate_hz)
        km += traj.length_m / 1000.0
        seconds += traj.duration
    return {"runs": len(plans), "frames": frames, "km": round(km, 2), "drive_s": round(seconds, 1)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_lgpr_generator.json"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    params = WorldParams.build()
    routes, _ = build_plan(params)
    world = World(params, routes)
    measured = synthesis(world, args.batch, args.repeats)
    synth = measured["median"]
    write = writer_rate(args.batch, max(3, args.repeats // 2))
    synth_rate = float(np.median([synth[w] for w in ("clear", "rain", "snow")]))
    per_core = 1.0 / (1.0 / synth_rate + 1.0 / write)  # synthesis and writing in one worker
    cats = {size: catalogue_frames(size) for size in ("default", "full")}
    for c in cats.values():
        c["synthesis_s_per_core"] = round(c["frames"] / synth_rate, 1)
        c["generation_s_per_core"] = round(c["frames"] / per_core, 1)
        c["generation_s_2_cores"] = round(c["frames"] / per_core / 2.0, 1)
    best_synth = float(np.median([measured["best"][w] for w in ("clear", "rain", "snow")]))
    result = {
        "synthesis_frames_per_s_per_core": {k: round(v, 1) for k, v in synth.items()},
        "synthesis_median_frames_per_s": round(synth_rate, 1),
        "synthesis_best_frames_per_s": round(best_synth, 1),
        "synthesis_vs_reference_matmul": round(measured["ratio_to_reference"], 3),
        "writer_frames_per_s_per_core": round(write, 1),
        "generate_frames_per_s_per_core": round(per_core, 1),
        "catalogues": cats,
        "target_frames_per_s_per_core": 5000,
        "meets_target_median": synth_rate >= 5000,
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "loadavg_1min": round(os.getloadavg()[0], 2)},
        "bench_seconds": round(time.perf_counter() - t0, 1),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"{'LGPR generator benchmark (per core, 1 BLAS thread)':<52}")
    for w in ("clear", "rain", "snow"):
        print(f"  synthesis {w:<8} {synth[w]:>12,.0f} frames/s")
    print(f"  reference matmul   {synth['reference_matmul']:>12,.0f} frames/s  (synthesis = "
          f"{result['synthesis_vs_reference_matmul']:.3f} x reference, interleaved)")
    print(f"  synthesis best     {best_synth:>12,.0f} frames/s  (least-contended repeat)")
    print(f"  writer (.gpr+.gmr) {write:>12,.0f} frames/s")
    print(f"  synth + write      {per_core:>12,.0f} frames/s")
    print(f"  {'catalogue':<10}{'runs':>6}{'frames':>10}{'km':>8}{'synth s/core':>14}{'gen s/core':>12}{'gen s/2 cores':>15}")
    for size, c in cats.items():
        print(f"  {size:<10}{c['runs']:>6}{c['frames']:>10,}{c['km']:>8.1f}{c['synthesis_s_per_core']:>14.1f}"
              f"{c['generation_s_per_core']:>12.1f}{c['generation_s_2_cores']:>15.1f}")
    print(f"  load average {result['machine']['loadavg_1min']} on {result['machine']['cpus']} CPUs; wrote {out}")
    return result


if __name__ == "__main__":
    main()
