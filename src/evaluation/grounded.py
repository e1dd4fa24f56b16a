"""The GROUNDED challenges (thesis 6.3): `python evaluate.py benchmark=localization_in_weather | multilane_mapping`.

``localization_in_weather`` (6.3.1, Eq. 6.1) and ``multilane_mapping`` (6.3.2, Eq. 6.2) select
their map/target runs with ``src.data.grounded.challenges`` and score each target run's estimates
against the RTK ground truth at its LGPR frames (``src.evaluation.metrics.grounded``). Estimates
come from ``estimator``:

- ``lgpr_gps``: the LGPR unit's own GPS fix per frame (lgpr/frames.csv), the coarse-pose baseline
  every localizer must beat;
- ``files``: ``{estimates_dir}/run_XXXX.csv`` with header ``timestamp,x,y,yaw`` (UTM m, rad)
  written by any localizer, e.g. ours or a user's (``src.runtime.lgpr.correlation.write_estimates_csv``).
  ``read_estimates_csv`` refuses, with ``GroundedFormatError`` naming the file, line and column,
  a file cut mid-row (every row, the last included, must end in a newline: a file cut exactly
  at a row boundary cannot be told from a shorter one, which is why the writer is atomic), a
  ragged or non-numeric row, NaN / inf values, coordinates beyond ``MAX_ABS_COORDINATE_M`` and
  timestamps that do not increase.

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
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.layout import LGPR_GPS_COLUMNS
from src.data.grounded.reader import GroundedDataset
from src.evaluation.metrics import grounded as benchmarks
from src.utils.atomic import atomic_write_text
from src.utils.paths import display_path

ESTIMATE_COLUMNS = ("timestamp", "x", "y", "yaw")
ESTIMATE_FORM = "CSV rows 'timestamp,x,y,yaw' (s, UTM m, rad) under that header, each row ending in a newline"
MAX_ABS_COORDINATE_M = 1e8  # ours: beyond any UTM or local map coordinate (the earth is 4e7 m round)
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
        return read_estimates_csv(Path(estimates_dir) / f"{run.info.dirname}.csv")
    raise ValueError(f"benchmark.estimator: {estimator!r}, expected one of {list(ESTIMATORS)}")


def read_estimates_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,), (N, 3) x, y, yaw) of an estimates file; a broken file raises
    GroundedFormatError naming the file, the line and the column (module docstring)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, 2)
            if size:
                fh.seek(size - 1)
                last = fh.read(1)
    except FileNotFoundError:
        raise GroundedFormatError(path, "file is missing", expected=ESTIMATE_FORM) from None
    except IsADirectoryError:
        raise GroundedFormatError(path, "is a directory", expected=ESTIMATE_FORM) from None
    except OSError as err:
        raise GroundedFormatError(path, f"cannot be read ({err.strerror or err})", expected=ESTIMATE_FORM) from None
    if size and last != b"\n":
        with open(path, "rb") as fh:
            n_lines = fh.read().count(b"\n") + 1
        raise GroundedFormatError(path, "the last row does not end in a newline: the file was cut mid-row "
                                  "(a writer killed mid-write?)", line=n_lines, expected=ESTIMATE_FORM)
    table = read_table(path, ESTIMATE_COLUMNS)
    if len(table) == 0:
        raise GroundedFormatError(path, "no estimate rows", expected=ESTIMATE_FORM)
    a = table.array[:, :len(ESTIMATE_COLUMNS)]
    limit = np.array([np.inf, MAX_ABS_COORDINATE_M, MAX_ABS_COORDINATE_M, np.inf])
    bad = ~np.isfinite(a) | (np.abs(a) > limit)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise GroundedFormatError(path, f"value {a[i, j]!r}", line=table.line0 + i, field=ESTIMATE_COLUMNS[j],
                                  expected="finite numbers" + (f" within +-{MAX_ABS_COORDINATE_M:g} m" if j in (1, 2) else "")
                                  + " (leave rows without a fix out: write_estimates_csv(only_fixes=True))")
    t = a[:, 0]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise GroundedFormatError(path, f"timestamp {t[i]!r} after {t[i - 1]!r}", line=table.line0 + i,
                                  field="timestamp", expected="strictly increasing timestamps")
    return t.copy(), a[:, 1:].copy()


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
    atomic_write_text(out, json.dumps(report, indent=2))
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
