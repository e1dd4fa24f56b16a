"""`python evaluate.py benchmark=<name>`: score trajectory estimates on the GROUNDED challenges (thesis 6.3).

Benchmarks ``localization_in_weather`` (Eq. 6.1) and ``multilane_mapping`` (Eq. 6.2) select their
map/target runs with ``src.data.grounded.challenges`` and score each target run's estimates
against the RTK ground truth at its LGPR frames (``src.evaluation.metrics.grounded``). Estimates come
from ``benchmark.estimator``:

- ``lgpr_gps``: the LGPR unit's own GPS fix per frame (lgpr/frames.csv), the coarse-pose baseline
  every localizer must beat;
- ``files``: ``{benchmark.estimates_dir}/run_XXXX.csv`` with header ``timestamp,x,y,yaw`` (UTM m,
  rad) written by any localizer, e.g. ours or a user's.

Writes a JSON with per-run and per-target-weather pooled metrics to ``benchmark.output`` and
prints a table.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.table import Table as RichTable

from src.evaluation.metrics import grounded as benchmarks
from src.data.grounded.challenges import localization_in_weather_pairs, multilane_mapping_pairs
from src.data.grounded.csvio import read_table
from src.data.grounded.layout import LGPR_GPS_COLUMNS
from src.tasks.data import ensure_grounded

ESTIMATE_COLUMNS = ("timestamp", "x", "y", "yaw")
console = Console()


def lgpr_fix_to_vehicle(fix: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """The LGPR unit's fix is the pose of the array; ground truth is the vehicle origin (rear
    axle, thesis 6.5.1). Move the fix by the array's planar offset ``lever`` in the vehicle frame."""
    c, s = np.cos(fix[:, 2]), np.sin(fix[:, 2])
    out = fix.copy()
    out[:, 0] -= c * lever[0] - s * lever[1]
    out[:, 1] -= s * lever[0] + c * lever[1]
    return out


def load_estimates(cfg: DictConfig, run, lever: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps, (N, 3) rows x, y, yaw of the vehicle origin) of the configured estimator.

    ``lever`` is the LGPR array's (x, y) in the vehicle frame (calibration vehicle_to_lgpr).
    """
    estimator = cfg.benchmark.estimator
    if estimator == "lgpr_gps":
        index = run.lgpr_index()
        missing = [c for c in LGPR_GPS_COLUMNS if c not in index]
        if missing:
            raise ValueError(f"{run.dir}/lgpr/frames.csv: no columns {missing}; benchmark.estimator=lgpr_gps needs them")
        return index["timestamp"], lgpr_fix_to_vehicle(np.stack([index[c] for c in LGPR_GPS_COLUMNS], axis=1), lever)
    if estimator == "files":
        if not cfg.benchmark.get("estimates_dir"):
            raise ValueError("benchmark.estimates_dir: not set; estimator=files reads run_XXXX.csv files from it")
        table = read_table(Path(cfg.benchmark.estimates_dir) / f"{run.info.dirname}.csv", ESTIMATE_COLUMNS)
        return table["timestamp"], np.stack([table[c] for c in ESTIMATE_COLUMNS[1:]], axis=1)
    raise ValueError(f"benchmark.estimator: {estimator!r}, expected 'lgpr_gps' or 'files'")


def run(cfg: DictConfig) -> dict:
    if cfg.benchmark.name == "weather":  # both LGPR localizers on Localization in Weather (thesis Table 5.1)
        from src.evaluation.weather import run_weather_benchmark

        return run_weather_benchmark(cfg)
    if cfg.benchmark.name == "road_segmentation":  # lidar benchmark (thesis Table 3.1), no GROUNDED data
        from src.evaluation.road_segmentation import run_benchmark

        return run_benchmark(cfg)
    if cfg.benchmark.name == "bev_segmentation":  # MapLite 2.0 BEV segmenter on a held-out real HD map (Fig. 4-5)
        from src.evaluation.bev_segmentation import run_benchmark as run_bev

        return run_bev(cfg)
    if cfg.benchmark.name == "hdmap":  # MapLite 2.0 HD maps on held-out real maps (thesis Table 4.2, Fig. 4-6)
        from src.evaluation.hdmap import run_benchmark as run_hdmap

        return run_hdmap(cfg)
    if cfg.benchmark.name == "maplite":  # closed-loop MapLite benchmark (thesis Table 3.2), no GROUNDED data
        from src.evaluation.maplite import run_benchmark as run_maplite

        return run_maplite(OmegaConf.to_container(cfg.benchmark, resolve=True))
    dataset = ensure_grounded(cfg)
    name = cfg.benchmark.name
    if name == "localization_in_weather":
        pairs = localization_in_weather_pairs(dataset.runs, target_weathers=list(cfg.benchmark.target_weathers))
        metric = benchmarks.localization_in_weather
    elif name == "multilane_mapping":
        pairs = multilane_mapping_pairs(dataset.runs)
        metric = benchmarks.multilane_mapping
    else:
        raise ValueError(f"benchmark.name: {name!r}, expected 'localization_in_weather' or 'multilane_mapping'")
    if not pairs:
        raise ValueError(f"{dataset.root}/runs.csv: no map/target pairs for {name}")

    lever = dataset.calibration().extrinsic("vehicle_to_lgpr").translation[:2]
    per_run, by_weather = [], defaultdict(list)
    for pair in pairs:
        reader = dataset.run(pair.target.run_id)
        gt = reader.ground_truth()
        est_t, est = load_estimates(cfg, reader, lever)
        matched = benchmarks.match_by_time(est_t, est, gt["timestamp"], np.stack([gt["x"], gt["y"], gt["yaw"]], axis=1))
        result = metric(matched.est, matched.gt)
        by_weather[pair.target.weather].append(result)
        per_run.append({"run_id": pair.target.run_id, "weather": pair.target.weather, "lane": pair.target.lane,
                        "maps": [m.run_id for m in pair.maps], "dropped": matched.dropped, **asdict(result)})
    summary = {w: asdict(benchmarks.aggregate_runs(r).pooled) for w, r in sorted(by_weather.items())}
    summary["all"] = asdict(benchmarks.aggregate_runs([r for rs in by_weather.values() for r in rs]).pooled)
    report = {"benchmark": name, "estimator": cfg.benchmark.estimator, "dataset": str(dataset.root),
              "pooled": summary, "runs": per_run}

    out = Path(cfg.benchmark.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    _print(name, cfg.benchmark.estimator, summary)
    console.print(f"written {out}")
    return report


def _print(name: str, estimator: str, summary: dict) -> None:
    fields = [f for f in next(iter(summary.values())) if f != "n"]
    table = RichTable(title=f"{name} ({estimator})")
    for col in ("target weather", *fields, "n"):
        table.add_column(col)
    for weather, m in summary.items():
        table.add_row(weather, *(f"{m[f]:.4f}" for f in fields), str(m["n"]))
    console.print(table)
