"""`python evaluate.py benchmark=weather`: Localization in Weather for both LGPR localizers.

Thesis Table 5.1 (mean, lateral, longitudinal error per weather for the correlation localizer of
5.4.2 and LGPRNet, plus yaw RMSE and the Eq. 6.1 scores), Fig. 5-9 (correlation histogram per
weather), Fig. 5-11 (LGPRNet error against the target's position in its window) and one
trajectory plot per weather. Test routes ``benchmark.routes``; each target run (clear, snow, rain;
``src.data.grounded.challenges.localization_in_weather_pairs``) is localized causally (6.3.1)
against the first clear map run of the same route, lane and direction.

Errors are over all localized frames: a "no fix" frame carries what the localizer would coast on
(both localizers: their tracker's prediction, ``src.runtime.lgpr.tracking``, or the unit's GPS
once lost). The fix rate is reported beside. Ground truth is read only to score.

``benchmark.fusion``: null scores each localizer as its config says (``fusion`` of
configs/estimator/lgpr_correlation.yaml, ``LGPRNetRunConfig.fusion``: "none", the fixes
directly, as thesis 5.7.4 scores Table 5.1); "ekf" runs both through the dual EKF of 5.4.3 on
each target run's wheel encoders and IMU (read from the GROUNDED dataset ``benchmark.dataset``);
"none" forces the fixes alone.

"mean" is the mean of the per-frame planar error norms (Table 5.1's "mean error");
"lateral_mean" / "longitudinal_mean" the mean absolute error components across / along the lane
(Table 5.1's lateral and longitudinal rows); "lateral" / "longitudinal" their RMSEs, the terms of
Eq. 6.1 (``benchmarks.localization_in_weather``).

Writes ``weather.json``, ``weather_table.md`` and figures to ``benchmark.output_dir``. Without an
LGPRNet ONNX file (``benchmark.lgprnet_onnx`` null or missing) only the correlation localizer is
evaluated and weather.json says ``"lgprnet": null`` with a reason.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from src.data.grounded.challenges import localization_in_weather_pairs
from src.data.grounded.reader import GroundedDataset
from src.evaluation.metrics import grounded as benchmarks
from src.runtime.lgpr.fusion import Odometry
from src.utils.atomic import atomic_write_text
from src.utils.paths import display_path

CONFIG_FILE = "configs/benchmark/weather.yaml"

WEATHER_ORDER = ("clear", "snow", "rain")
# thesis Table 5.1 mean errors (m) and the Eq. 6.1 scores of 5.7.4
THESIS_MEAN = {"correlation": {"clear": 0.34, "snow": 0.39, "rain": 0.77},
               "lgprnet": {"clear": 0.32, "snow": 0.44, "rain": 0.47}}
THESIS_SCORE = {"snow": 0.585, "rain": 0.595}
# Table 5.1's lateral / longitudinal rows: mean absolute components of the error along the lane
THESIS_LATERAL = {"correlation": {"clear": 0.26, "snow": 0.29, "rain": 0.40},
                  "lgprnet": {"clear": 0.16, "snow": 0.26, "rain": 0.26}}
THESIS_LONGITUDINAL = {"correlation": {"clear": 0.17, "snow": 0.21, "rain": 0.57},
                       "lgprnet": {"clear": 0.24, "snow": 0.30, "rain": 0.33}}


def _packed_root(cfg: DictConfig) -> Path:
    b = cfg.benchmark
    if b.get("packed_dir"):
        return Path(b.packed_dir)
    return Path(cfg.data.packed_dir) / Path(cfg.data.root).resolve().name


def _open_runs(root: Path, routes) -> dict:
    from src.data.grounded.packer import open_packed

    runs = {}
    for d in sorted(root.glob("run_*")):
        r = open_packed(d)
        if r.info.route_id in routes:
            runs[r.info.run_id] = (d, r)
    return runs


def _metrics(t, est, gt_t, gt, ok) -> dict:
    """Table 5.1 metrics of one run's (N, 3) estimates against ground truth, all frames."""
    m = benchmarks.match_by_time(t, est, gt_t, gt)
    w = benchmarks.localization_in_weather(m.est, m.gt)
    comp = benchmarks.pose_errors(m.est, m.gt)
    err = np.linalg.norm(m.est[:, :2] - m.gt[:, :2], axis=1)
    return {"mean": float(err.mean()), "lateral": w.t_lat, "longitudinal": w.t_long, "yaw_rmse": w.theta_rmse,
            "lateral_mean": float(np.mean(np.abs(comp["lat"]))), "longitudinal_mean": float(np.mean(np.abs(comp["long"]))),
            "score": w.score, "fix_rate": float(np.mean(ok)), "n": w.n, "_err": err, "_gt": m.gt, "_est": m.est}


def _pool(rows: list[dict]) -> dict:
    """Pool per-run metrics over frames (RMSEs recombined from squared sums)."""
    n = np.array([r["n"] for r in rows], dtype=float)
    rms = lambda k: float(np.sqrt(np.sum(n * np.square([r[k] for r in rows])) / n.sum()))
    lat, lon, yaw = rms("lateral"), rms("longitudinal"), rms("yaw_rmse")
    avg = lambda k: float(np.sum(n * [r[k] for r in rows]) / n.sum())
    return {"mean": avg("mean"), "lateral": lat, "longitudinal": lon,
            "lateral_mean": avg("lateral_mean"), "longitudinal_mean": avg("longitudinal_mean"),
            "yaw_rmse": yaw, "score": benchmarks.weather_score(lat, lon, yaw),
            "fix_rate": float(np.sum(n * [r["fix_rate"] for r in rows]) / n.sum()), "n": int(n.sum()),
            "runs": [r["run_id"] for r in rows]}


def _public(d: dict) -> dict:
    return {k: v for k, v in d.items() if not k.startswith("_")}


def _geometry(b, onnx):
    """Window constants: ``benchmark.lgprnet_geometry`` (WindowGeometry fields), or, when null, those
    the trained model carries in its ONNX metadata (the localizer still checks model name/version)."""
    from src.runtime.lgpr.windows import WindowGeometry
    from src.runtime.onnx_model import ModelMetadataError, read_metadata

    if b.get("lgprnet_geometry"):
        return WindowGeometry(**OmegaConf.to_container(b.lgprnet_geometry, resolve=True))
    md = read_metadata(onnx)
    need = ("window_frames", "window_length_m", "array_width_m", "rot_range_rad", "normalisation")
    missing = [k for k in need if k not in md]
    if missing:
        raise ModelMetadataError(f"{onnx}: ONNX metadata lacks {missing}; set benchmark.lgprnet_geometry")
    return WindowGeometry(n_window=int(md["window_frames"]), length_m=float(md["window_length_m"]),
                          array_width_m=float(md["array_width_m"]), rot_range_rad=float(md["rot_range_rad"]),
                          input_scale=float(md["normalisation"]["scale"]))


def run_weather_benchmark(*, name, routes, target_weathers, run_ids, every, max_frames, fusion, dataset, lgprnet_onnx,
                          lgprnet_min_probability, lgprnet_gate_m, lgprnet_phases, lgprnet_acquire_m, lgprnet_geometry,
                          correlation_config, packed_dir, output_dir, plots) -> dict:
    # the keys of configs/benchmark/weather.yaml (packed_dir: set by the evaluate task when null)
    cfg = OmegaConf.create({"benchmark": dict(locals())})
    from src.runtime.lgpr.correlation import localize_run as correlation_run
    from src.runtime.lgpr.lgprnet_localizer import split_config

    b = cfg.benchmark
    # the LGPRNet localizer's and tracker's keys: lgprnet_<field> of LGPRNetConfig / LGPRNetRunConfig
    lgprnet_keys = {k[len("lgprnet_"):]: v for k, v in OmegaConf.to_container(b, resolve=True).items()
                    if k.startswith("lgprnet_") and k not in ("lgprnet_onnx", "lgprnet_geometry")}
    lgprnet_keys["every"] = int(b.every)
    if fusion is not None:
        lgprnet_keys["fusion"] = fusion
    lgprnet_loc_cfg, lgprnet_run_cfg = split_config(lgprnet_keys, f"{CONFIG_FILE} (lgprnet_*)")
    out_dir = Path(b.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    root = _packed_root(cfg)
    runs = _open_runs(root, list(b.routes))
    if not runs:
        raise ValueError(f"{root}: no packed runs on routes {list(b.routes)}; pack the dataset first "
                         "(python train.py model=lgprnet packs it, or src.tasks.data.pack_grounded)")
    weathers = [w for w in WEATHER_ORDER if w in list(b.target_weathers)]
    pairs = localization_in_weather_pairs([r.info for _, r in runs.values()], target_weathers=weathers)
    if b.get("run_ids"):
        pairs = [p for p in pairs if p.target.run_id in set(b.run_ids)]
    if not pairs:
        raise ValueError(f"{root}: no clear-map/target pairs on routes {list(b.routes)} for {weathers}")

    corr_cfg = OmegaConf.to_container(OmegaConf.load(b.correlation_config), resolve=True)
    corr_cfg["every"] = int(b.every)
    corr_cfg["max_frames"] = int(b.get("max_frames") or 0)
    if fusion is not None:
        corr_cfg["fusion"] = fusion
    corr_fusion = corr_cfg.get("fusion", "none")

    onnx = b.get("lgprnet_onnx")
    lgprnet_reason = None
    if not onnx:
        lgprnet_reason = "benchmark.lgprnet_onnx not set: correlation localizer only"
    elif not Path(onnx).is_file():
        lgprnet_reason = f"benchmark.lgprnet_onnx {onnx} does not exist: correlation localizer only"
    if lgprnet_reason:
        print(f"[weather] {lgprnet_reason}")

    per = {"correlation": {w: [] for w in weathers}, "lgprnet": {w: [] for w in weathers}}
    traj = {w: [] for w in weathers}
    hist = {w: [] for w in weathers}
    window_pos = []  # (position of the target in the window 0..1, LGPRNet planar error) on fixes
    timing = {}
    for pair in pairs:
        tgt_id, map_id = pair.target.run_id, pair.maps[0].run_id
        w = pair.target.weather
        map_dir, map_run = runs[map_id]
        tgt_dir, tgt_run = runs[tgt_id]
        p = tgt_run.poses
        gt_t = np.asarray(p["timestamp"], dtype=float)
        gt = np.stack([p["x"], p["y"], p["yaw"]], -1).astype(float)

        odometry = None
        if "ekf" in (corr_fusion, lgprnet_run_cfg.fusion):  # the dual EKF reads the run's encoders and IMU
            odometry = Odometry.from_run(GroundedDataset(b.dataset).run(tgt_id))

        t0 = time.perf_counter()
        c = correlation_run(map_run, tgt_run, corr_cfg, odometry=odometry if corr_fusion == "ekf" else None)
        timing[f"correlation_run_{tgt_id}_s"] = time.perf_counter() - t0
        est = np.stack([c["x"], c["y"], c["yaw"]], -1).astype(float)
        ok = np.asarray(c["ok"], dtype=bool)
        m = _metrics(c["timestamp"], est, gt_t, gt, ok)
        m.update(run_id=tgt_id, map_run_id=map_id)
        per["correlation"][w].append(m)
        hist[w].append(np.asarray(c["correlation"], dtype=float)[ok])
        entry = {"run_id": tgt_id, "gt": m["_gt"], "correlation": m["_est"], "lgprnet": None}

        if lgprnet_reason is None:
            from src.runtime.lgpr.windows import vehicle_to_array
            from src.runtime.lgpr.lgprnet_localizer import LGPRNetLocalizer
            from src.runtime.lgpr.lgprnet_localizer import localize_run as lgprnet_run

            loc = LGPRNetLocalizer.from_packed(onnx, map_dir, geometry=_geometry(b, onnx), config=lgprnet_loc_cfg)
            t0 = time.perf_counter()
            r = lgprnet_run(loc, tgt_dir, lgprnet_run_cfg,
                            odometry=odometry if lgprnet_run_cfg.fusion == "ekf" else None)
            if corr_cfg["max_frames"]:
                r = {k: v[:corr_cfg["max_frames"]] for k, v in r.items()}
            timing[f"lgprnet_run_{tgt_id}_s"] = time.perf_counter() - t0
            ok_n = np.asarray(r["ok"], dtype=bool)
            est_n = np.where(ok_n[:, None], r["estimate"], r["prior"])  # no fix: the coarse prior it coasts on
            mn = _metrics(r["timestamp"], est_n, gt_t, gt, ok_n)
            mn.update(run_id=tgt_id, map_run_id=map_id)
            per["lgprnet"][w].append(mn)
            entry["lgprnet"] = mn["_est"]
            # Fig. 5-11: where the true target lay in the window the localizer built, and its error
            for k in np.flatnonzero(ok_n):
                s0, s1 = r["window_s"][k]
                s_true = loc.track.project(vehicle_to_array(r["truth"][k][None], loc.array_offset_m)[:, :2])[0][0]
                if s1 > s0:
                    window_pos.append(((s_true - s0) / (s1 - s0),
                                       float(np.hypot(*(r["estimate"][k][:2] - r["truth"][k][:2])))))
        traj[w].append(entry)
        print(f"[weather] run {tgt_id} ({w}) on map {map_id}: correlation mean {m['mean']:.3f} m fix "
              f"{m['fix_rate']:.2f}" + (f"; lgprnet mean {per['lgprnet'][w][-1]['mean']:.3f} m fix "
                                        f"{per['lgprnet'][w][-1]['fix_rate']:.2f}" if lgprnet_reason is None else ""))

    result = {"correlation": {w: _pool(per["correlation"][w]) for w in weathers if per["correlation"][w]}}
    if lgprnet_reason is None:
        result["lgprnet"] = {w: _pool(per["lgprnet"][w]) for w in weathers if per["lgprnet"][w]}
    else:
        result["lgprnet"] = None
        result["lgprnet_reason"] = lgprnet_reason
    result["runs"] = {k: {w: [_public(x) for x in v[w]] for w in weathers} for k, v in per.items()
                      if lgprnet_reason is None or k == "correlation"}
    result["settings"] = {"routes": list(b.routes), "every": int(b.every), "max_frames": corr_cfg["max_frames"],
                          "fusion": {"correlation": corr_fusion, "lgprnet": lgprnet_run_cfg.fusion},
                          "lgprnet_onnx": display_path(onnx) if onnx else None, "packed_dir": display_path(root),
                          "errors_over": "all localized frames (no-fix frames carry the coasting pose)"}
    result["thesis"] = {"mean": THESIS_MEAN, "lateral_mean": THESIS_LATERAL, "longitudinal_mean": THESIS_LONGITUDINAL,
                        "score": THESIS_SCORE}
    result["timing_s"] = timing
    if window_pos:
        wp = np.asarray(window_pos)
        edges = np.linspace(0.0, 1.0, 6)
        bins = np.clip(np.digitize(wp[:, 0], edges) - 1, 0, len(edges) - 2)
        result["lgprnet_error_vs_window_position"] = {
            "bin_edges": edges.tolist(),
            "mean_error": [float(wp[bins == i, 1].mean()) if np.any(bins == i) else None for i in range(len(edges) - 1)],
            "n": [int(np.sum(bins == i)) for i in range(len(edges) - 1)]}

    atomic_write_text(out_dir / "weather.json", json.dumps(result, indent=2))
    atomic_write_text(out_dir / "weather_table.md", _table(result, weathers))
    if b.get("plots", True):
        _plots(out_dir, weathers, hist, traj, window_pos)
    print((out_dir / "weather_table.md").read_text())
    return result


def _table(res: dict, weathers) -> str:
    lines = ["# Localization in Weather (thesis Table 5.1)", "",
             (f"Ours: synthetic GROUNDED, routes {res['settings']['routes']}, frame stride {res['settings']['every']}; "
              "errors over all localized frames (no-fix frames carry the coasting pose). Thesis values in brackets."), "",
             ("| method | weather | mean error (m) | lateral mean (m) | longitudinal mean (m) | lateral RMSE (m) | "
              "longitudinal RMSE (m) | yaw RMSE (rad) | score s (Eq. 6.1) | fix rate | n |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for method in ("correlation", "lgprnet"):
        if res.get(method) is None:
            lines.append(f"| {method} | - | not evaluated: {res.get('lgprnet_reason', '')} | | | | | | | | |")
            continue
        for w in weathers:
            if w not in res[method]:
                continue
            m = res[method][w]
            s_th = f" [{THESIS_SCORE[w]}]" if w in THESIS_SCORE else ""
            lines.append(f"| {method} | {w} | {m['mean']:.3f} [{THESIS_MEAN[method][w]}] | "
                         f"{m['lateral_mean']:.3f} [{THESIS_LATERAL[method][w]}] | "
                         f"{m['longitudinal_mean']:.3f} [{THESIS_LONGITUDINAL[method][w]}] | {m['lateral']:.3f} | "
                         f"{m['longitudinal']:.3f} | {m['yaw_rmse']:.4f} | {m['score']:.3f}{s_th} | "
                         f"{m['fix_rate']:.2f} | {m['n']} |")
    lines.append("")
    lines.append("Thesis score anchors s_snow 0.585, s_rain 0.595 (method as in the thesis text). Lateral/longitudinal "
                 "mean: mean absolute error component across/along the lane (thesis Table 5.1's rows); RMSE: the "
                 "components of Eq. 6.1.")
    return "\n".join(lines) + "\n"


def _plots(out_dir: Path, weathers, hist, traj, window_pos) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for w in weathers:
        v = np.concatenate(hist[w]) if hist[w] else np.zeros(0)
        if v.size:
            ax.hist(v, bins=40, range=(0, 1), histtype="step", density=True, label=f"{w} (n={v.size})")
    ax.set_xlabel("correlation r (Eq. 5.1) of fixes")
    ax.set_ylabel("density")
    ax.set_title("Correlation localizer: correlation per weather (Fig. 5-9)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "weather_correlation_hist.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(weathers), figsize=(5 * len(weathers), 4.5), squeeze=False)
    for ax, w in zip(axes[0], weathers):
        if traj[w]:
            e = traj[w][0]
            o = e["gt"][0, :2]
            ax.plot(*(e["gt"][:, :2] - o).T, "k-", lw=2, label="truth (RTK)")
            ax.plot(*(e["correlation"][:, :2] - o).T, "b.", ms=2, label="correlation")
            if e["lgprnet"] is not None:
                ax.plot(*(e["lgprnet"][:, :2] - o).T, "r.", ms=2, label="LGPRNet")
            ax.set_title(f"{w}: run {e['run_id']}")
            ax.legend(fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(out_dir / "weather_trajectories.png", dpi=120)
    plt.close(fig)

    if window_pos:
        wp = np.asarray(window_pos)
        edges = np.linspace(0.0, 1.0, 11)
        bins = np.clip(np.digitize(wp[:, 0], edges) - 1, 0, len(edges) - 2)
        mid = 0.5 * (edges[1:] + edges[:-1])
        means = [wp[bins == i, 1].mean() if np.any(bins == i) else np.nan for i in range(len(mid))]
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(wp[:, 0], wp[:, 1], ".", ms=2, alpha=0.3, color="gray")
        ax.plot(mid, means, "ro-", label="mean per bin")
        ax.set_xlabel("true target position in window (0 = first map frame, 1 = last)")
        ax.set_ylabel("LGPRNet planar error (m)")
        ax.set_title("LGPRNet error vs target position in window (Fig. 5-11)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out_dir / "weather_error_vs_window_position.png", dpi=120)
        plt.close(fig)
