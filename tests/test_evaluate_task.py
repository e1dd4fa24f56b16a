"""`evaluate.py` end to end on a tiny GROUNDED dataset with a known answer (thesis 6.3.1, Eq. 6.1/6.2).

Every run drives a straight road heading 30 deg; the LGPR unit's fix is the array pose (1.1 m
behind the rear axle) displaced 0.5 m to the left, so after the lever-arm correction the
lgpr_gps baseline must score t_lat = 0.5, t_long = 0, theta_rmse = 0, s = 0.5.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from src.data.grounded import layout
from src.data.grounded.layout import RunInfo
from src.data.grounded.writer import GroundedWriter
from src.geometry.rotations import quat_from_rpy
from src.geometry.utm import utm_to_lonlat
from tests.helpers.paths import ROOT

pytestmark = pytest.mark.slow      # every test runs evaluate.py as a subprocess
HEADING, SPEED, LEVER, LATERAL = np.deg2rad(30.0), 8.0, -1.1, 0.5
T0 = 1_600_000_000.0


def _write_run(writer, info, n_frames=200):
    t_gps = T0 + np.arange(int(n_frames / 126 * 100) + 20) * 0.01
    c, s = np.cos(HEADING), np.sin(HEADING)
    x, y = 460_000.0 + SPEED * (t_gps - T0) * c, 5_430_000.0 + SPEED * (t_gps - T0) * s
    lon, lat = utm_to_lonlat(x, y, 32632)
    n = len(t_gps)
    q = quat_from_rpy(np.zeros(n), np.zeros(n), np.full(n, HEADING))
    gps = np.column_stack([t_gps, lon, lat, np.full(n, 110.0), x, y, np.full(n, 110.0), q,
                           np.full(n, SPEED), np.zeros((n, 5))])
    t = T0 + 0.05 + np.arange(n_frames) / 126.0
    xv, yv = 460_000.0 + SPEED * (t - T0) * c, 5_430_000.0 + SPEED * (t - T0) * s
    fix = np.column_stack([xv + LEVER * c - LATERAL * s, yv + LEVER * s + LATERAL * c, np.full(n_frames, HEADING)])
    frames = np.zeros((n_frames, *layout.FRAME_SHAPE), np.int8)
    with writer.open_run(info) as run:
        run.write_lgpr(np.arange(n_frames), t, frames, frames, fix)
        run.write_gps(gps)
        run.write_encoder(np.column_stack([t_gps, SPEED * (t_gps - T0), SPEED * (t_gps - T0)]))
        run.write_imu(np.column_stack([t_gps, np.zeros((n, 6)), q]))
        run.write_odom(np.column_stack([t_gps, x - x[0], y - y[0], np.zeros(n), q]))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("grounded_eval")
    writer = GroundedWriter(root)
    writer.write_calibration({name: ([LEVER, 0.0, 0.02] if name == "vehicle_to_lgpr" else [0, 0, 0], [0, 0, 0, 1])
                              for name in layout.EXTRINSIC_FILES})
    infos = [RunInfo(i + 1, "2026-01-0%d" % (i + 1), "rural", 1, w, 1, lane, 0.01, 1.6)
             for i, (w, lane) in enumerate([("clear", "right"), ("clear", "right"), ("rain", "right"),
                                            ("clear", "left"), ("clear", "changing")])]
    for info in infos:
        _write_run(writer, info)
    writer.write_runs_csv(infos)
    return root


def _evaluate(root, tmp_path, *overrides):
    out = tmp_path / "result.json"
    cmd = [sys.executable, "evaluate.py", f"data.root={root}", "data.generate_if_missing=false",
           f"benchmark.output={out}", f"hydra.run.dir={tmp_path}/run", *overrides]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return json.loads(out.read_text())


def test_localization_in_weather_known_answer(dataset, tmp_path):
    report = _evaluate(dataset, tmp_path, "benchmark=localization_in_weather")
    assert sorted(report["pooled"]) == ["all", "clear", "rain"]
    targets = {r["run_id"]: r["maps"] for r in report["runs"]}
    assert targets == {1: [2], 2: [1], 3: [1, 2]}  # run 4 (clear, left) has no other clear left run
    for metrics in report["pooled"].values():
        assert metrics["t_lat"] == pytest.approx(LATERAL, abs=1e-6)
        assert metrics["t_long"] == pytest.approx(0.0, abs=1e-6)
        assert metrics["theta_rmse"] == pytest.approx(0.0, abs=1e-9)
        assert metrics["score"] == pytest.approx(LATERAL, abs=1e-6)


def test_multilane_mapping_known_answer(dataset, tmp_path):
    report = _evaluate(dataset, tmp_path, "benchmark=multilane_mapping")
    assert [r["run_id"] for r in report["runs"]] == [5]
    assert report["runs"][0]["maps"] == [1, 2, 3, 4]
    assert report["pooled"]["all"]["score"] == pytest.approx(LATERAL, abs=1e-6)  # Eq. 6.2: t_rmse + 10 theta


def test_estimates_from_files_and_missing_file_error(dataset, tmp_path):
    est_dir = tmp_path / "est"
    est_dir.mkdir()
    from src.data.grounded.reader import GroundedDataset

    gt = GroundedDataset(dataset).run(3).ground_truth()
    rows = np.column_stack([gt["timestamp"], gt["x"] + 0.3, gt["y"], gt["yaw"]])
    np.savetxt(est_dir / "run_0003.csv", rows, delimiter=",", header="timestamp,x,y,yaw", comments="", fmt="%.6f")
    report = _evaluate(dataset, tmp_path, "benchmark.estimator=files", f"benchmark.estimates_dir={est_dir}",
                       "benchmark.target_weathers=[rain]")
    assert report["pooled"]["rain"]["t_rmse"] == pytest.approx(0.3, abs=1e-5)
    cmd = [sys.executable, "evaluate.py", f"data.root={dataset}", "benchmark.estimator=files",
           f"benchmark.estimates_dir={est_dir}", f"hydra.run.dir={tmp_path}/run2", f"benchmark.output={tmp_path}/x.json"]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode != 0 and "run_0001.csv" in result.stderr
