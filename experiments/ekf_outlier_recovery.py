"""The global EKF (thesis 5.4.3) through 5 s outlier bursts: recovery time, error while 'ok', health.

    .venv/bin/python experiments/ekf_outlier_recovery.py

The known-answer circle drive of tests/helpers/ekf_circle.py, one run per burst kind and seed.
Per kind: the largest error from 10 s after the burst on, the time after the burst until the
estimate stays within 1 m, the largest error while health is 'ok' (goal: never above 5 m), and the
health states seen. Writes experiments/results/ekf_outlier_recovery.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from src.runtime.ekf import OK  # noqa: E402
from src.utils.atomic import atomic_write_text  # noqa: E402
from src.utils.paths import PROJECT_ROOT  # noqa: E402
from tests.helpers.ekf_circle import BURST_S, BURST_T0, BURSTS, burst_drive  # noqa: E402

SEEDS = range(5)


def summarise(rows) -> dict:
    end = BURST_T0 + BURST_S
    after = [(t, e, h) for t, e, h in rows if t >= end]
    far = [t for t, e, h in after if e >= 1.0]
    return {"max_error_10s_after_m": max(e for t, e, h in after if t >= end + 10.0),
            "settle_s": round(far[-1] - end + 0.02, 2) if far else 0.0,
            "max_error_while_ok_m": max((e for t, e, h in rows if h.state == OK), default=0.0),
            "health_seen": sorted({h.state for t, e, h in rows if t >= BURST_T0})}


def main() -> None:
    report = {"scenario": "circle r=30 m at 5 m/s, fixes 10 Hz (0.3 m), burst 20-25 s, 36 s drive",
              "command": "python experiments/ekf_outlier_recovery.py", "kinds": {}}
    for kind in BURSTS:
        runs = [summarise(burst_drive(kind, seed=s)[1]) for s in SEEDS]
        report["kinds"][kind] = {
            "seeds": len(runs),
            "max_error_10s_after_m": round(max(r["max_error_10s_after_m"] for r in runs), 3),
            "settle_s_max": max(r["settle_s"] for r in runs),
            "max_error_while_ok_m": round(max(r["max_error_while_ok_m"] for r in runs), 3),
            "health_seen": sorted({s for r in runs for s in r["health_seen"]}),
        }
        k = report["kinds"][kind]
        print(f"{kind:24s} 10 s after: {k['max_error_10s_after_m']:.2f} m  settled in {k['settle_s_max']:.1f} s  "
              f"max error while ok: {k['max_error_while_ok_m']:.2f} m  health {k['health_seen']}")
    out = PROJECT_ROOT / "experiments" / "results" / "ekf_outlier_recovery.json"
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    print(f"wrote {out.relative_to(PROJECT_ROOT)}")


if __name__ == "__main__":
    main()
