"""The GROUNDED challenges (thesis 6.3): `python evaluate.py benchmark=localization_in_weather | multilane_mapping`.

``localization_in_weather`` (6.3.1, Eq. 6.1) and ``multilane_mapping`` (6.3.2, Eq. 6.2) select
their map/target runs with ``src.data.grounded.challenges`` and score each target run's estimates
against the RTK ground truth at its LGPR frames (``src.evaluation.metrics.grounded``). Estimates
come from ``estimator``:

- ``lgpr_gps``: the LGPR unit's own GPS fix per frame (lgpr/frames.csv), the coarse-pose baseline
  every localizer must beat;
- ``files``: ``{estimates_dir}/run_XXXX.csv`` with header ``timestamp,x,y,yaw`` (UTM m, rad)
  written by any localizer, e.g. ours or a user's.

Writes a JSON with per-run and per-target-weather pooled metrics to ``output`` and prints a table.
The dataset at ``dataset`` (``data.root``) is read as it is; the evaluate task generates the
synthetic default there first when it is missing (src/tasks/data.py).
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table as RichTable

from src.data.grounded.challenges import localization_in_weather_pairs, multilane_mapping_pairs
from src.data.grounded.csvio import read_table
from src.data.grounded.layout import LGPR_GPS_COLUMNS
from src.data.grounded.reader import GroundedDataset
from src.evaluation.metrics import grounded as benchmarks
from src.utils.paths import display_path

ESTIMATE_COLUMNS = ("timestamp", "x", "y", "yaw")
ESTIMATORS = ("lgpr_gps", "files")
console = Console()


def lgpr_fix_to_vehicle(fix: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """The LGPR unit's fix is the pose of the array; ground truth is the vehicle origin (rear
    axle, thesis 6.5.1). Move the fix by the array's planar offset ``lever`` in the vehicle frame."""
    c, s = np.cos(fix[:, 2]), np.sin(fix[:, 2])
    out = fix.copy()
    out[:, 0] -= c * lever[0] - s * lever[1]
    out[:, 1] -= s * lever[0] + c * lever[1]
    return out


def load_estimates(estimator: str, estimates_dir: str | None, run, lever: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps, (N, 3) rows x, y, yaw of the vehicle origin) of ``estimator`` on ``run``.

    ``lever`` is the LGPR array's (x, y) in the vehicle frame (calibration vehicle_to_lgpr).
    """
    if estimator == "lgpr_gps":
        index = run.lgpr_index()
        missing = [c for c in LGPR_GPS_COLUMNS if c not in index]
        if missing:
            raise ValueError(f"{run.dir}/lgpr/frames.csv: no columns {missing}; "
                             "benchmark.estimator=lgpr_gps needs them")
        return index["timestamp"], lgpr_fix_to_vehicle(np.stack([index[c] for c in LGPR_GPS_COLUMNS], axis=1), lever)
    if estimator == "files":
        if not estimates_dir:
            raise ValueError("benchmark.estimates_dir: not set; estimator=files reads run_XXXX.csv files from it")
        table = read_table(Path(estimates_dir) / f"{run.info.dirname}.csv", ESTIMATE_COLUMNS)
        return table["timestamp"], np.stack([table[c] for c in ESTIMATE_COLUMNS[1:]], axis=1)
    raise ValueError(f"benchmark.estimator: {estimator!r}, expected one of {list(ESTIMATORS)}")


def localization_in_weather(*, name: str, dataset: str, estimator: str, estimates_dir: str | None,
                            target_weathers: list[str], output: str) -> dict:
    """Localization in Weather (thesis 6.3.1): clear maps, targets in ``target_weathers``, Eq. 6.1."""
    data = GroundedDataset(dataset)
    pairs = localization_in_weather_pairs(data.runs, target_weathers=list(target_weathers))
    return score_challenge(name, data, pairs, benchmarks.localization_in_weather, estimator, estimates_dir, output)


def multilane_mapping(*, name: str, dataset: str, estimator: str, estimates_dir: str | None, output: str) -> dict:
    """Multi-lane Mapping (thesis 6.3.2): maps from the left/center/right runs, targets the
    'changing' runs, Eq. 6.2."""
    data = GroundedDataset(dataset)
    pairs = multilane_mapping_pairs(data.runs)
    return score_challenge(name, data, pairs, benchmarks.multilane_mapping, estimator, estimates_dir, output)


def score_challenge(name: str, dataset: GroundedDataset, pairs, metric, estimator: str, estimates_dir: str | None,
                    output: str) -> dict:
    """Score every pair's target run with ``metric``, pool per target weather, write ``output`` and print the table."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"benchmark.estimator: {estimator!r}, expected one of {list(ESTIMATORS)}")
    if not pairs:
        raise ValueError(f"{dataset.root}/runs.csv: no map/target pairs for {name}")

    lever = dataset.calibration().extrinsic("vehicle_to_lgpr").translation[:2]
    per_run, by_weather = [], defaultdict(list)
    for pair in pairs:
        reader = dataset.run(pair.target.run_id)
        gt = reader.ground_truth()
        est_t, est = load_estimates(estimator, estimates_dir, reader, lever)
        matched = benchmarks.match_by_time(est_t, est, gt["timestamp"], np.stack([gt["x"], gt["y"], gt["yaw"]], axis=1))
        result = metric(matched.est, matched.gt)
        by_weather[pair.target.weather].append(result)
        per_run.append({"run_id": pair.target.run_id, "weather": pair.target.weather, "lane": pair.target.lane,
                        "maps": [m.run_id for m in pair.maps], "dropped": matched.dropped, **asdict(result)})
    summary = {w: asdict(benchmarks.aggregate_runs(r).pooled) for w, r in sorted(by_weather.items())}
    summary["all"] = asdict(benchmarks.aggregate_runs([r for rs in by_weather.values() for r in rs]).pooled)
    report = {"benchmark": name, "estimator": estimator, "dataset": display_path(dataset.root),
              "pooled": summary, "runs": per_run}

    out = Path(output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    _print(name, estimator, summary)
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
