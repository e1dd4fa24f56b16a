"""Summary of one default LGPRNet training run (thesis 5.6.3; our 15-minute CPU budget).

Reads a run directory of ``python train.py model=lgprnet`` (its CSV log and Hydra config) and the
wall clock measured around the command (``/usr/bin/time -v`` log, or ``--wall-s``), and writes the
validation curve, the last epoch's metrics and the ratio against "predict the window centre".

python experiments/lgprnet_train_summary.py --run logs/train/runs/<time> --time-log train.log
Writes experiments/results/lgprnet_train_default.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def wall_clock_s(time_log: Path) -> float:
    """Elapsed seconds from a ``/usr/bin/time -v`` log ("Elapsed (wall clock) time ...: [h:]m:s")."""
    m = re.search(r"Elapsed \(wall clock\) time \([^)]*\): ([\d:.]+)", time_log.read_text(errors="replace"))
    if m is None:
        raise ValueError(f"{time_log}: no 'Elapsed (wall clock) time' line (expected a /usr/bin/time -v log)")
    secs = 0.0
    for part in m.group(1).split(":"):
        secs = secs * 60.0 + float(part)
    return secs


def cpu_time_s(time_log: Path) -> float | None:
    """User + system seconds from a ``/usr/bin/time -v`` log (None without them)."""
    text = time_log.read_text(errors="replace")
    parts = [re.search(rf"{k} time \(seconds\): ([\d.]+)", text) for k in ("User", "System")]
    return sum(float(m.group(1)) for m in parts) if all(parts) else None


def summary(run: Path, wall_s: float | None) -> dict:
    logs = sorted(run.glob("csv/version_*/metrics.csv"))
    if not logs:
        raise ValueError(f"{run}: no csv/version_*/metrics.csv (not a train.py run directory?)")
    rows = list(csv.DictReader(logs[-1].open()))
    val = [r for r in rows if r.get("val/mean")]
    if not val:
        raise ValueError(f"{logs[-1]}: no validation rows (column val/mean)")
    last = {k: float(v) for k, v in val[-1].items() if k.startswith("val/") and v}
    steps = max(int(r["step"]) for r in rows if r.get("step")) + 1
    curve = [{"epoch": int(r["epoch"]), "mean": float(r["val/mean"]), "baseline_mean": float(r["val/baseline_mean"]),
              "lateral": float(r["val/lateral"]), "in_window_auc": float(r["val/in_window_auc"])} for r in val]
    return {"command": "python train.py model=lgprnet (default, CPU)", "run_dir": str(run.relative_to(ROOT) if run.is_absolute() else run),
            "wall_clock_s": wall_s, "steps": steps, "val_last_epoch": last,
            "val_ratio_window_centre_over_lgprnet": last["val/baseline_mean"] / last["val/mean"], "val_curve": curve}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument("--time-log", type=Path, default=None)
    ap.add_argument("--wall-s", type=float, default=None)
    ap.add_argument("--note", default="shared 2-core CPU, other engineers' jobs running; wall clock by /usr/bin/time")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/lgprnet_train_default.json")
    args = ap.parse_args()
    wall = wall_clock_s(args.time_log) if args.time_log else args.wall_s
    out = summary(args.run.resolve(), wall)
    if args.time_log:
        out["cpu_time_s"] = cpu_time_s(args.time_log)
    out["note"] = args.note
    args.out.write_text(json.dumps(out, indent=2))
    print(json.dumps({k: v for k, v in out.items() if k != "val_curve"}, indent=2))


if __name__ == "__main__":
    main()
