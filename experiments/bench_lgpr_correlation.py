"""Speed of the LGPR correlation localizer (thesis 5.4.2: it must keep up with the 126 Hz sensor).

On one core (BLAS threads pinned to 1): sweeps per second in tracking mode (prior within a few
cm, the 'tracking' level) and in wide search (prior anywhere within +-2 m, the 'wide' level),
against the sensor's 126 Hz; and correlation evaluations of the particle swarm against an
exhaustive grid search of the same accuracy over the same +-2 m region. Timings are medians over
sweeps of the thread's CPU time (one core: BLAS pinned to one thread; wall-clock medians are
reported too, they include waiting for a shared CPU); the reference in the same run is one
direct Eq. 5.1 evaluation on a frame interpolated from the tunnel (``LgprMap.interpolate`` +
``correlation``), so ratios survive a busy machine.

Data: the packed default synthetic dataset (map run 1, target run 2, clear) when present, else
a drive rendered from the simulated world. Writes experiments/results/bench_lgpr_correlation.json.

    python experiments/bench_lgpr_correlation.py [--frames 150] [--grid-frames 8]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from src.runtime.lgpr.correlation import CorrelationLocalizer, _Scorer, correlation
from src.runtime.lgpr.map import LgprMap

SENSOR_HZ = 126.0
PACKED = ROOT / "data" / "cache" / "grounded_packed" / "grounded_synth"


def load_scene():
    """(map, target frames (N, C, D), true vehicle poses (N, 5), description)."""
    if (PACKED / "run_0002" / "manifest.json").exists():
        from src.data.grounded.packer import open_packed

        m, t = open_packed(PACKED / "run_0001"), open_packed(PACKED / "run_0002")
        p = t.poses
        truth = np.stack([p[c] for c in ("x", "y", "yaw", "roll", "pitch")], axis=1)
        return LgprMap.from_packed(m), np.asarray(t.frames("gmr")), truth, "packed grounded_synth map run 1, target run 2 (clear, urban)"
    from src.sim.lgpr.properties import WorldProbe

    probe = WorldProbe(0)
    s = np.arange(0.0, 60.0, 0.08)
    x, y, yaw = 457100.0 + s, 5430100.0 + 0.5 * np.sin(s / 20.0), np.arctan(0.025 * np.cos(s / 20.0))
    m = LgprMap(probe.frames(x, y, yaw, date="2021-06-07", rng_seed=1), x, y, yaw)
    st = s[20:-20] + 0.04
    tx, ty, tyaw = 457100.0 + st, 5430100.0 + 0.5 * np.sin(st / 20.0) + 0.1, np.arctan(0.025 * np.cos(st / 20.0))
    frames = probe.frames(tx, ty, tyaw, date="2021-07-19", rng_seed=2)
    z = np.zeros_like(tx)
    return m, frames, np.stack([tx, ty, tyaw, z, z], axis=1), "simulated world (straight-ish 60 m drive)"


def array_error(m, fix_xyyaw, truth):
    g = m.geometry
    a = g.array_centre(*fix_xyyaw)
    b = g.array_centre(truth[0], truth[1], truth[2])
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def run_mode(loc, frames, truth, idx, priors, level):
    times, cpu, errs, evals, ok, vehicle = [], [], [], [], [], []
    for n, i in enumerate(idx):
        t0, c0 = time.perf_counter(), time.thread_time()
        fix = loc.localize(frames[i], priors[n], levels=[level])
        cpu.append(time.thread_time() - c0)
        times.append(time.perf_counter() - t0)
        errs.append(array_error(loc.map, (fix.x, fix.y, fix.yaw), truth[i]))
        vehicle.append(float(np.hypot(fix.x - truth[i, 0], fix.y - truth[i, 1])))
        evals.append(fix.evaluations)
        ok.append(fix.ok)
    med, med_wall = float(np.median(cpu)), float(np.median(times))
    return {"median_cpu_s": med, "frames_per_s": 1.0 / med, "vs_sensor_126hz": 1.0 / med / SENSOR_HZ,
            "median_wall_s": med_wall, "frames_per_s_wall": 1.0 / med_wall,
            "median_array_error_m": float(np.median(errs)), "p90_array_error_m": float(np.percentile(errs, 90)),
            "median_vehicle_error_m": float(np.median(vehicle)), "fix_rate": float(np.mean(ok)),
            "median_evaluations": float(np.median(evals)), "frames": len(idx)}


def grid_search(m, frame, prior, half_m, step_m, yaw_half, yaw_step):
    """Exhaustive grid over array-centre (along, lateral) x yaw about the prior; the same Eq. 5.1
    evaluation as the swarm (roll = pitch = 0: the grid is given the easier 3-DOF problem)."""
    g = m.geometry
    ax0, ay0 = g.array_centre(prior[0], prior[1], prior[2])
    j = int(m.nearest(ax0, ay0))
    reach = np.hypot(abs(g.lever_x_m), g.array_width_m / 2)
    lo, hi = m.arc_window(j, half_m + reach, half_m + reach)
    scorer = _Scorer(m, frame, lo, hi, 4, j)
    da = np.arange(-half_m, half_m + 1e-9, step_m)
    dyaw = np.arange(-yaw_half, yaw_half + 1e-9, yaw_step)
    best, best_pose = -np.inf, None
    c, s = np.cos(prior[2]), np.sin(prior[2])
    for dy in dyaw:  # one batch per yaw
        A, L = np.meshgrid(da, da, indexing="ij")
        ax, ay = ax0 + c * A.ravel() - s * L.ravel(), ay0 + s * A.ravel() + c * L.ravel()
        yaw = np.full(ax.size, prior[2] + dy)
        vx, vy = g.vehicle_from_array(ax, ay, yaw)
        z = np.zeros_like(ax)
        r, _ = scorer.score(vx, vy, yaw, z, z, 4)
        k = int(np.argmax(r))
        if r[k] > best:
            best, best_pose = r[k], (vx[k], vy[k], yaw[k])
    return best_pose, scorer.evaluations


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--grid-frames", type=int, default=8)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_lgpr_correlation.json"))
    args = ap.parse_args(argv)

    m, frames, truth, scene = load_scene()
    rng = np.random.default_rng(0)
    n = min(args.frames, frames.shape[0] - 200)
    idx = np.linspace(100, frames.shape[0] - 100, n).astype(int)
    g = m.geometry

    def priors(half_m, yaw_half):
        out = []
        for i in idx:
            ax, ay = g.array_centre(truth[i, 0], truth[i, 1], truth[i, 2])
            da, dl = rng.uniform(-half_m, half_m, 2)
            yaw = truth[i, 2] + rng.uniform(-yaw_half, yaw_half)
            c, s = np.cos(yaw), np.sin(yaw)
            out.append((*g.vehicle_from_array(ax + c * da - s * dl, ay + s * da + c * dl, yaw), yaw))
        return out

    # reference: one direct Eq. 5.1 evaluation on an interpolated frame
    ref = []
    for i in idx[:50]:
        t0 = time.thread_time()
        b, mask = m.interpolate(*truth[i])
        correlation(frames[i], b, mask)
        ref.append(time.thread_time() - t0)
    ref_s = float(np.median(ref))

    loc = CorrelationLocalizer(m)
    loc.localize(frames[idx[0]], truth[idx[0], :3])  # warm-up
    tracking = run_mode(loc, frames, truth, idx, priors(0.05, np.radians(0.5)), "tracking")
    wide_priors = priors(2.0, np.radians(1.0))
    wide = run_mode(loc, frames, truth, idx, wide_priors, "wide")
    for mode in (tracking, wide):
        mode["median_cpu_s_over_reference_eval"] = mode["median_cpu_s"] / ref_s

    # exhaustive grid of the same accuracy on a subset of the wide-search sweeps
    sub = np.arange(min(args.grid_frames, n))
    target = wide["median_array_error_m"]
    grid = []
    for step in (0.08, 0.04, 0.02):
        errs, evals = [], []
        for k in sub:
            pose, ev = grid_search(m, frames[idx[k]], wide_priors[k], 2.0, step, np.radians(3.0), np.radians(1.0))
            errs.append(array_error(m, pose, truth[idx[k]]))
            evals.append(ev)
        grid.append({"step_m": step, "yaw_step_deg": 1.0, "median_array_error_m": float(np.median(errs)),
                     "evaluations": int(np.median(evals))})
        if np.median(errs) <= target:
            break
    same = next((gr for gr in grid if gr["median_array_error_m"] <= target), grid[-1])
    ratio = same["evaluations"] / wide["median_evaluations"]

    report = {
        "benchmark": "lgpr_correlation", "scene": scene, "one_core": True, "cpu_count_visible": os.cpu_count(),
        "reference_eval_s": ref_s, "tracking": tracking, "wide_2m": wide, "grid": grid,
        "grid_same_accuracy": same, "grid_evals_over_swarm_evals": ratio,
        "goals": {"tracking_hz>=126": tracking["frames_per_s"] >= SENSOR_HZ,
                  "wide_hz>=126": wide["frames_per_s"] >= SENSOR_HZ, "grid/swarm>=20": ratio >= 20.0},
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(json.dumps({k: report[k] for k in ("tracking", "wide_2m", "grid_same_accuracy", "grid_evals_over_swarm_evals", "goals")}, indent=1))
    print(f"written {out}")
    return report


if __name__ == "__main__":
    main()
