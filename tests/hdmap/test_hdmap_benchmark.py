"""The Table 4.2 harness (src.evaluation.hdmap, src.sim.bev.sequences): Raw OSM known answer,
a synthetic crossroads sequence through the Raw OSM and Prior rows, the outputs, the sequences and
SD prior rebuilt from the BEV world, and `evaluate.py benchmark=hdmap` end to end on it."""

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from src.data.bev.frames import BevMap
from src.sim.bev.sequences import MapContext, Sequence, split_drives
from src.maps.hd_raster import LabelRasterizer
from src.maps.hd_to_sd import derive_sd_map, sd_error_field
from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.evaluation.metrics.hdmap import EvalGrid
from src.runtime.maplite2.hdmap.prior import fit_prior
from src.evaluation import hdmap as hb
from tests.helpers.paths import BEV_OSM, MAPLITE_PRIOR, ROOT
SETTINGS = OmegaConf.create({"raw_osm_lane_width_m": 3.5, "swath_half_width_m": 15.0, "eval_resolution_m": 0.2,
                             "delta_max_m": 10.0, "corner_round": None})


def test_raw_osm_inflates_by_lanes_per_direction():
    nodes = {0: SDNode(0, np.array([0.0, 0.0]), "terminal"), 1: SDNode(1, np.array([100.0, 0.0]), "terminal")}
    line = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    grid = EvalGrid.around(line, 15.0, 0.1)
    for f, b, lo, hi in ((2, 1, -7.0, 3.5), (1, 1, -3.5, 3.5), (2, 0, -3.5, 3.5)):
        sd = SDMap(nodes, [SDEdge(0, 0, 1, line, lanes_forward=f, lanes_backward=b, oneway=b == 0)])
        mask = grid.fill(hb.raw_osm_rings(sd, 3.5))
        y = grid.cells()[..., 1]
        x = grid.cells()[..., 0]
        along = (x > 0.1) & (x < 99.9)
        assert mask[along & (y > lo + 0.06) & (y < hi - 0.06)].all()
        assert not mask[(y < lo - 0.06) | (y > hi + 0.06) | (x < -0.06) | (x > 100.06)].any()


def test_raw_osm_closes_the_outside_of_a_bend():
    nodes = {0: SDNode(0, np.array([0.0, 0.0]), "terminal"), 1: SDNode(1, np.array([50.0, 50.0]), "terminal")}
    line = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0]])       # a left turn of 90 degrees at (50, 0)
    sd = SDMap(nodes, [SDEdge(0, 0, 1, line, lanes_forward=1, lanes_backward=1)])
    grid = EvalGrid.around(line, 10.0, 0.1)
    mask = grid.fill(hb.raw_osm_rings(sd, 3.5))
    assert grid.lookup(mask, np.array([[52.0, -2.0], [51.0, -3.0]])).all()   # outer corner, within 3.5 m
    assert not grid.lookup(mask, np.array([[53.4, -3.4]])).any()             # beyond the rounded corner


def _crossroads_sequence(hd, n=4, shape=(128, 128), res=0.4):
    """A drive eastwards through the crossroads fixture on its lane (y = -1.75), labels from the HD map."""
    x = np.linspace(-45.0, 45.0, n)
    poses = np.stack([x, np.full(n, -1.75), np.zeros(n)], axis=1)
    lab = LabelRasterizer(hd)
    labels = np.stack([lab.labels(p[:2], p[2], shape, res) for p in poses])
    rng = np.random.default_rng(0)
    bev = rng.uniform(0, 1, (n, 6) + shape).astype(np.float16)
    t = 3.5 + np.arange(n, dtype=float)
    m = BevMap("crossroads", "", "heldout", bev, labels,
               {"frame": np.arange(n), "timestamp": t, "x": poses[:, 0], "y": poses[:, 1], "yaw": poses[:, 2]})
    path = np.array([[-45.0, -1.75], [45.0, -1.75]])
    return Sequence("crossroads", "heldout", 0, np.arange(n), poses, t, path, "frame_poses", m)


@pytest.fixture
def crossroads_case(crossroads):
    hd = crossroads
    prior = fit_prior([fit_hd_map(hd, derive_sd_map(hd, 2.0, seed=s)) for s in (1, 2, 3)])
    sd = derive_sd_map(hd, 2.0, seed=0)
    return hd, prior, MapContext("crossroads", "heldout", 0, hd, sd, {}), _crossroads_sequence(hd)


def test_sequence_rows_and_outputs(crossroads_case, tmp_path):
    hd, prior, ctx, seq = crossroads_case
    res, fig = hb.evaluate_sequence(seq, ctx, prior, ["raw_osm", "prior"], SETTINGS, 0.4)
    for row in ("raw_osm", "prior"):
        for m in ("trace_accuracy", "iou"):
            assert 0.0 <= res["metrics"][row][m] <= 1.0
    # SD off by <= 2 m: the prior (fitted on this crossroads) holds the whole drive and most of the road
    assert res["metrics"]["prior"]["trace_accuracy"] == 1.0
    assert res["metrics"]["prior"]["iou"] > 0.75
    # this crossroads is exactly its centrelines inflated by 3.5 m lanes: with an exact SD map Raw OSM is
    # right, and the 2 m SD error costs it
    exact = MapContext("crossroads", "heldout", 0, hd, derive_sd_map(hd, 0.0), {})
    res0, _ = hb.evaluate_sequence(seq, exact, prior, ["raw_osm"], SETTINGS, 0.4)
    assert res0["metrics"]["raw_osm"] == {"trace_accuracy": 1.0, "iou": pytest.approx(1.0, abs=0.02)}
    assert res["metrics"]["raw_osm"]["iou"] < res0["metrics"]["raw_osm"]["iou"] - 0.05
    assert fig.posterior is None and fig.road_dt is not None and fig.road_dt.shape == (128, 128)
    report = hb.summarise([res, res], ["raw_osm", "prior"])
    assert report["prior"]["iou"] == [res["metrics"]["prior"]["iou"], 0.0]
    report.update({"sequences": [res], "settings": {"swath_half_width_m": 15.0, "eval_resolution_m": 0.2,
                                                    "raw_osm_lane_width_m": 3.5, "prior": "p.json",
                                                    "prior_train_maps": ["crossroads"]},
                   "maps": {"crossroads": {**report, "sequences": 1, "split": "heldout"}},
                   "runtime": {"wall_s": 1.0, "cpu_s": 1.0}})
    md = hb.table_markdown(report, ["raw_osm", "prior"])
    assert "| MapLite Prior |" in md and "crossroads/drive0" in md
    hb.figure(tmp_path / "fig.png", [(seq, fig)], {"crossroads": ctx}, {"crossroads": LabelRasterizer(hd)}, 0.4)
    assert (tmp_path / "fig.png").stat().st_size > 10_000


def test_prior_bound_is_the_truth_on_the_sd_map(crossroads_case):
    """``truth_on_sd``: with the exact SD map it is the ground truth itself (1 / 1); with the 2 m error
    that made ctx.sd it is the truth moved off, no worse than the prior fitted on this crossroads."""
    hd, prior, ctx, seq = crossroads_case
    exact = MapContext("crossroads", "heldout", 0, hd, derive_sd_map(hd, 0.0), {})
    res0, _ = hb.evaluate_sequence(seq, exact, prior, ["prior"], SETTINGS, 0.4,
                                   sd_field=sd_error_field(hd, perturb_m=0.0))
    assert res0["bound"] == {hb.BOUND: {"trace_accuracy": 1.0, "iou": 1.0}}
    res, _ = hb.evaluate_sequence(seq, ctx, prior, ["prior"], SETTINGS, 0.4,
                                  sd_field=sd_error_field(hd, perturb_m=2.0, seed=0))
    bound = res["bound"][hb.BOUND]
    assert 0.8 < bound["iou"] < 1.0 and bound["iou"] >= res["metrics"]["prior"]["iou"]
    assert hb.summarise_bound([res, res0])[hb.BOUND]["iou"] == [round((bound["iou"] + 1.0) / 2, 4),
                                                             round(abs(1.0 - bound["iou"]) / 2, 4)]
    assert hb.summarise_bound([{"metrics": {}}]) == {}
    assert "bound" not in hb.evaluate_sequence(seq, ctx, prior, ["prior"], SETTINGS, 0.4)[0]


def test_unknown_row_is_named(crossroads_case):
    _, prior, ctx, seq = crossroads_case
    with pytest.raises(ValueError, match="benchmark.rows"):
        hb.evaluate_sequence(seq, ctx, prior, ["posterior"], SETTINGS, 0.4)


def test_class_dts_ignore_no_data():
    labels = np.zeros((40, 40), np.uint8)
    labels[:, 10:20] = 1
    labels[30:] = 255
    dts = hb.class_dts(labels, labels != 255, 0.2, 10.0)
    assert set(dts) == {"road", "intersection", "lane_line"}
    assert np.isnan(dts["road"][30:]).all() and np.isfinite(dts["road"][:30]).all()
    assert dts["road"][5, 15] > 0 > dts["road"][5, 2]


def test_split_drives_by_the_world_clock():
    t = np.array([3.5, 5.0, 6.0, 1003.5, 1004.5, 3003.5])
    assert [(k, list(i)) for k, i in split_drives(t)] == [(0, [0, 1, 2]), (1, [3, 4]), (3, [5])]
    with pytest.raises(ValueError, match="timestamps"):
        split_drives(np.array([3.0, 2.0]))


def _need_world():
    """The BEV world generated in data/ (the tests calling this are marked slow), else a skip."""
    if not (BEV_OSM / "manifest.json").is_file():
        pytest.skip(f"{BEV_OSM}: no BEV world (python simulate.py world=bev_osm)")
    try:
        from src.sim.bev.sequences import read_sequences

        return read_sequences(BEV_OSM, maps=["FRA_Anglet-1_1_T-1"])
    except FileNotFoundError as err:
        pytest.skip(f"real HD map missing: {err}")


@pytest.mark.slow
def test_rebuilt_sd_map_reproduces_the_stored_sdt_channel():
    from src.runtime.maplite2.bev.grid import BevGridSpec
    from src.runtime.maplite2.bev.sdt import sd_distance_channel

    dataset, contexts, seqs = _need_world()
    ctx = contexts["FRA_Anglet-1_1_T-1"]
    g = dataset.manifest["generator"]["frame"]
    spec = BevGridSpec.square(g["grid_m"], tuple(g["resolutions"]))
    seq = seqs[0]
    x, y, yaw = seq.poses[3]
    mine = sd_distance_channel(ctx.sd, (x, y, yaw), spec, g["sdt_clip_m"]).astype(np.float16)
    assert np.array_equal(mine, dataset.maps[ctx.name].bev[seq.frames[3], 5])
    other = derive_sd_map(ctx.hd, perturb_m=g["perturb_m"], seed=ctx.seed + 1)      # another seed does not
    assert not np.array_equal(sd_distance_channel(other, (x, y, yaw), spec, g["sdt_clip_m"]).astype(np.float16),
                              mine)


@pytest.mark.slow
def test_world_sequences_are_whole_drives():
    dataset, _, seqs = _need_world()
    m = dataset.maps["FRA_Anglet-1_1_T-1"]
    assert sum(len(s) for s in seqs) == len(m)
    for s in seqs:
        assert s.path_source == "drive_plan"                 # the re-planned drive reproduced the poses
        assert np.allclose(s.path[0], s.poses[0, :2]) and np.allclose(s.path[-1], s.poses[-1, :2])
        step = np.linalg.norm(np.diff(s.path, axis=0), axis=1)
        assert step.max() < 1.0
        # every frame pose is a vertex of the dense path
        d = np.linalg.norm(s.poses[:, None, :2] - s.path[None], axis=2).min(1)
        assert d.max() < 1e-9


@pytest.mark.slow
def test_evaluate_hdmap_end_to_end(tmp_path):
    """`python evaluate.py benchmark=hdmap` on the world's val map, Raw OSM and Prior rows."""
    from hydra import compose, initialize_config_dir

    from src.tasks.evaluate import run

    _need_world()
    if not MAPLITE_PRIOR.is_file():
        pytest.skip(f"{MAPLITE_PRIOR}: no prior (python train.py model=maplite_prior)")
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = compose("evaluate", overrides=["benchmark=hdmap", "benchmark.rows=[raw_osm,prior]",
                                             "benchmark.maps=[FRA_Anglet-1_1_T-1]", f"paths.root_dir={ROOT}",
                                             f"benchmark.output_dir={tmp_path}", "benchmark.figure_sequences=1"])
    report = run(cfg)
    data = json.loads((tmp_path / "hdmap.json").read_text())
    for row in ("raw_osm", "prior"):
        assert set(data[row]) == {"trace_accuracy", "iou"} and len(data[row]["iou"]) == 2
        assert 0.0 < data[row]["iou"][0] <= 1.0
    drives = json.loads((BEV_OSM / "manifest.json").read_text())["generator"]["drives"]["val"]   # one sequence per drive
    assert len(data["sequences"]) == drives and data["maps"]["FRA_Anglet-1_1_T-1"]["sequences"] == drives
    assert "FRA_Anglet-1_1_T-1" not in data["settings"]["prior_train_maps"]
    assert report["prior"] == data["prior"]
    # the world records its SD error, so the prior row's bound comes with it (tests above: its values)
    assert set(data[hb.BOUND]) == {"trace_accuracy", "iou"} and 0.0 < data[hb.BOUND]["iou"][0] <= 1.0
    assert all(hb.BOUND in q["bound"] for q in data["sequences"])
    assert (tmp_path / "hdmap_table.md").is_file() and (tmp_path / "hdmap_fig4_6.png").is_file()


@pytest.mark.slow
def test_a_drive_plan_that_does_not_reproduce_the_poses_falls_back_to_them():
    from dataclasses import replace

    from src.sim.bev.sequences import map_sequences

    dataset, contexts, _ = _need_world()
    ctx = contexts["FRA_Anglet-1_1_T-1"]
    seqs = map_sequences(dataset, replace(ctx, seed=ctx.seed + 1))      # another plan: other drives
    assert seqs and all(s.path_source == "frame_poses" for s in seqs)
    assert all(np.array_equal(s.path, s.poses[:, :2]) for s in seqs)


class _LabelSegmenter:
    """The segmenter interface (src.runtime.maplite2.segmentation.segmenter) answering with the sequence's ground truth;
    frame ``fail`` answers ok=False."""

    def __init__(self, seq, fail=-1):
        self.seq, self.fail, self.calls = seq, fail, 0

    def __call__(self, bev):
        from src.runtime.maplite2.segmentation.segmenter import BevSegmentation

        i, self.calls = self.calls, self.calls + 1
        if i == self.fail:
            return BevSegmentation(reason="no sensor data in the frame")
        lab = self.seq.labels(i)
        return BevSegmentation(lab, np.zeros((4,) + lab.shape, np.float32), lab != 255, True)


def test_estimator_rows_feed_the_estimator(crossroads_case):
    """maplite2 with a segmenter that answers the ground truth is the oracle; a failed frame is skipped."""
    pytest.importorskip("src.runtime.maplite2.hdmap.estimator")
    _, prior, ctx, seq = crossroads_case
    params = hb.load_params(OmegaConf.create({"estimator_config": None, "estimator": {}}))
    res, fig = hb.evaluate_sequence(seq, ctx, prior, ["prior", "oracle", "maplite2"], SETTINGS, 0.4,
                                    segmenter=_LabelSegmenter(seq), params=params)
    assert res["metrics"]["maplite2"] == res["metrics"]["oracle"]
    assert res["metrics"]["oracle"]["iou"] > res["metrics"]["prior"]["iou"]    # ground-truth frames improve the map
    up = res["updates"]["oracle"]
    assert up["frames"] == len(seq) and up["skipped"] == 0 and up["ok"] >= 1
    assert fig.posterior is not None and fig.posterior_row == "maplite2"
    assert not np.array_equal(fig.posterior.mean, fig.prior.mean)         # the frames moved the map
    res2, _ = hb.evaluate_sequence(seq, ctx, prior, ["maplite2"], SETTINGS, 0.4,
                                   segmenter=_LabelSegmenter(seq, fail=1), params=params)
    assert res2["updates"]["maplite2"]["skipped"] == 1
    assert "frame 1: segmenter: no sensor data" in res2["updates"]["maplite2"]["messages"][0]
