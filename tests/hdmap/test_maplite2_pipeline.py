"""The car-side MapLite 2.0 pipeline (src.runtime.maplite2.pipeline; thesis 4.3, Fig. 4-2): a synthetic
drive through the crossroads fixture (lidar points on the ground, intensity per ground-truth class)
run end to end with oracle labels improves the map over the MapLite prior; the same with a tiny
exported ONNX segmenter runs without error; the SDT channel agrees with the BEV world's; every fault
gives its defined status and leaves the map as it was (ARCHITECTURE.md, Errors and safety)."""

import numpy as np
import pytest
from scipy.optimize import OptimizeResult

from src.maps.hd_raster import (
    BACKGROUND,
    LabelRasterizer,
    fill_polygons,
    grid_coordinates,
    world_to_pixel,
)
from src.maps.hd_to_sd import derive_sd_map
from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.estimator import problems as hdmap_estimator
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.runtime.maplite2.hdmap.prior import fit_prior
from src.runtime.maplite2.hdmap.render import render
from src.runtime.maplite2.bev.grid import BevGridSpec
from src.runtime.maplite2.bev.sdt import sd_distance_channel
from src.runtime.maplite2.segmentation.segmenter import BevSegmentation
from src.runtime.maplite2.pipeline import (
    STAGES,
    MapLite2Pipeline,
    PipelineParams,
    load_pipeline_params,
)
from tests.helpers.hd_maps import ARM_R1, crossroads_map
from tests.helpers.paths import ROOT

RES = 0.4
PARAMS = {"grid_m": 51.2, "resolutions": [0.4, 0.8], "accumulate_s": 4.0, "max_scans": 8}
INTENSITY = {0: 0.12, 1: 0.35, 2: 0.42, 3: 0.9}     # grass, asphalt, intersection asphalt, paint
SCAN_PERIOD, SPEED = 0.5, 5.0
PATH_Y = -1.75


@pytest.fixture(scope="module")
def scene():
    """The crossroads HD map, its SD map off by up to 2 m, and a MapLite prior fitted on three other SD seeds."""
    hd = crossroads_map()
    prior = fit_prior([fit_hd_map(hd, derive_sd_map(hd, 2.0, seed=s), iou_resolution_m=0) for s in (1, 2, 3)])
    return hd, derive_sd_map(hd, 2.0, seed=0), prior, LabelRasterizer(hd)


def ground_scan(rast: LabelRasterizer, pose, rng, radius=26.0, cell=0.4):
    """Lidar points on the ground around ``pose`` (vehicle frame, z = 0), intensity by the GT class of
    their cell plus noise, a blind sector behind-left (occlusion) and a grey colour per class."""
    n = int(2 * radius / cell)
    lab = rast.labels(pose[:2], pose[2], (n, n), cell)
    r, c = np.mgrid[0:n, 0:n]
    x = radius - (r + 0.5) * cell + rng.uniform(-cell / 2, cell / 2, r.shape)
    y = radius - (c + 0.5) * cell + rng.uniform(-cell / 2, cell / 2, r.shape)
    keep = (np.hypot(x, y) < radius) & ~((x < -4) & (y > 4) & (y < 12))
    cls = lab[keep]
    pts = np.stack([x[keep], y[keep], rng.normal(0, 0.02, cls.shape)], axis=1)
    inten = np.vectorize(INTENSITY.get)(cls) + rng.normal(0, 0.02, cls.shape)
    grey = 255 * np.clip(inten, 0, 1)
    return pts, inten, np.stack([grey, grey, grey], axis=1)


def drive(pipe: MapLite2Pipeline, rast, x0=-40.0, x1=40.0, frame_every=2, labels=None):
    """Scans every SCAN_PERIOD along y = PATH_Y; a step every ``frame_every`` scans once 4 s are stored."""
    rng = np.random.default_rng(0)
    results = []
    xs = np.arange(x0, x1 + 1e-9, SPEED * SCAN_PERIOD)
    for i, x in enumerate(xs):
        pose = (float(x), PATH_Y, 0.0)
        t = i * SCAN_PERIOD
        pts, inten, rgb = ground_scan(rast, pose, rng)
        assert pipe.add_scan(pts, inten, pose, t, rgb=rgb)
        if i >= 7 and i % frame_every == 0:
            results.append(pipe.step(pose, t, labels=None if labels is None else labels(pose)))
    return results


def road_iou(rendered, rast: LabelRasterizer, half_width=15.0, x0=-40.0, x1=40.0, res=0.2) -> float:
    """Road-region IoU (roads + intersections vs the GT drivable cells) within ``half_width`` of the path."""
    centre = np.array([0.0, PATH_Y])
    shape = (int((x1 - x0 + 2 * half_width) / res), int(2 * half_width / res))
    truth = rast.labels(centre, 0.0, shape, res) != BACKGROUND
    est = fill_polygons(shape, [world_to_pixel(r, centre, 0.0, shape, res) for r in rendered.road_region()])
    xy = grid_coordinates(centre, 0.0, shape, res)
    dx = np.maximum(np.maximum(x0 - xy[..., 0], xy[..., 0] - x1), 0)
    swath = np.hypot(dx, xy[..., 1] - PATH_Y) <= half_width
    e, g = est & swath, truth & swath
    return float((e & g).sum() / (e | g).sum())


def oracle_for(rast):
    return lambda pose, spec: rast.labels(np.array(pose[:2]), pose[2], spec.shape, spec.resolution)


# ---- end to end ---------------------------------------------------------------------------------
def test_oracle_drive_improves_the_map_over_the_prior(scene):
    _hd, sd, prior, rast = scene
    pipe = MapLite2Pipeline(sd, prior, None, PARAMS, oracle=oracle_for(rast))
    before = road_iou(render(pipe.model), rast)
    results = drive(pipe, rast)
    assert len(results) >= 10
    assert all(r.status in ("updated", "estimate_kept") for r in results), [r.message for r in results]
    assert sum(r.ok for r in results) >= 0.8 * len(results)
    assert all(r.n_scans == PARAMS["max_scans"] for r in results)
    # the blind sector and the disc's corners are missing data: valid < 1, but most of the grid
    assert all(0.5 < r.valid_fraction < 0.95 for r in results)
    after = road_iou(results[-1].render(), rast)
    # measured: prior 0.788 -> posterior 0.900 (13 frames, all "updated")
    assert after > before + 0.04, (before, after)
    last = results[-1]
    assert set(STAGES) <= set(last.cpu_s) and last.timings_s["total"] >= last.timings_s["estimator"]
    assert last.warnings == []
    # each result holds its own frame's map: later frames do not change it
    np.testing.assert_array_equal(last.model.mean, pipe.model.mean)
    assert not np.array_equal(results[0].mean, last.mean)
    assert road_iou(results[0].render(), rast) < after


def test_labels_argument_equals_the_oracle_hook(scene):
    _hd, sd, prior, rast = scene
    a = MapLite2Pipeline(sd, prior, None, PARAMS, oracle=oracle_for(rast))
    b = MapLite2Pipeline(sd, prior, None, PARAMS)
    ra = drive(a, rast, -20.0, -5.0)
    rb = drive(b, rast, -20.0, -5.0, labels=lambda pose: oracle_for(rast)(pose, b.spec))
    assert [r.status for r in ra] == [r.status for r in rb]
    np.testing.assert_array_equal(a.model.mean, b.model.mean)


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory):
    """A tiny untrained DeepLabv3 (tests/bev's TINY_NET) exported with its metadata, as the runtime loads it."""
    torch = pytest.importorskip("torch")
    from src.learning.bev_segmentation.module import BevSegmentationModule
    from src.learning.onnx_export import export_onnx

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = {"backbone": "resnet18", "head_channels": 8, "output_stride": 16, "atrous_rates": [2, 4, 6]}
    module = BevSegmentationModule(net=net, example_shape=(64, 64))
    module.set_stats({"mean": [0.3, 0.0, 0.3, 0.3, 0.3, 5.0], "std": [0.2, 0.1, 0.2, 0.2, 0.2, 5.0],
                      "resolution_m": RES})
    module.eval()
    path = tmp_path_factory.mktemp("onnx") / "bev.onnx"
    export_onnx(module, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    torch.set_num_threads(threads)
    return path


def test_onnx_segmenter_runs_end_to_end(scene, tiny_onnx):
    from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

    _hd, sd, prior, rast = scene
    pipe = MapLite2Pipeline(sd, prior, BevSegmenter(tiny_onnx, resolution_m=RES), PARAMS, keep_frames=True)
    results = drive(pipe, rast, -20.0, 0.0)
    assert results and all(r.status in ("updated", "estimate_kept") for r in results), [r.message for r in results]
    for r in results:
        assert r.cpu_s["segmenter"] > 0 and np.isfinite(r.mean).all() and np.all(r.var > 0)
        f = r.frame
        assert f["bev"].shape == (6, 128, 128) and np.isfinite(f["bev"][5]).all()
        assert f["labels"].shape == (128, 128) and f["valid"].any()
        assert set(f["dts"]) == {"road", "intersection", "lane_line"}
    assert results[-1].render().roads


# ---- the SDT channel ------------------------------------------------------------------------------
def test_sdt_channel_known_answers(scene):
    hd, _sd, _prior, _rast = scene
    # known answer: on the exact SD map's x arm at y = 3 m, the cells on the vehicle's row are 3 m off
    exact = derive_sd_map(hd, 0.0)
    d = sd_distance_channel(exact, (30.0, 3.0, 0.0), BevGridSpec.square(51.2, (0.2,)), 20.0)
    assert d[100:156, 127:129].mean() == pytest.approx(3.0, abs=0.15)
    assert sd_distance_channel(exact, (400.0, 400.0, 0.0), BevGridSpec.square(51.2, (0.2,)), 20.0).min() == 20.0


# ---- faults -----------------------------------------------------------------------------------------
def _star(degree: int, no_lanes=()) -> SDMap:
    nodes = {0: SDNode(0, np.zeros(2), "intersection")}
    edges = []
    for i in range(degree):
        d = np.array([np.cos(i * np.pi / 2), np.sin(i * np.pi / 2)])
        nodes[i + 1] = SDNode(i + 1, ARM_R1 * d, "terminal")
        f, b = (0, 0) if i in no_lanes else (1, 1)
        edges.append(SDEdge(i, 0, i + 1, np.stack([np.zeros(2), ARM_R1 * d]), lanes_forward=f, lanes_backward=b))
    return SDMap(nodes, edges, source="star")


def test_no_lane_counts_and_an_unseen_degree_are_warned_and_run(scene):
    _hd, _sd, prior, rast = scene      # the prior saw degree-4 intersections only
    pipe = MapLite2Pipeline(_star(3, no_lanes=(0, 2)), prior, None, PARAMS, oracle=oracle_for(rast))
    results = drive(pipe, rast, -20.0, 0.0)
    text = "\n".join(results[-1].warnings)
    assert "SD edge 0: no lane count" in text and "SD edge 2: no lane count" in text and "default" in text
    assert "degree 3" in text and "never seen in training" in text
    assert all(r.status in ("updated", "estimate_kept") for r in results) and any(r.ok for r in results)
    assert pipe.model.lane_counts[0] == pipe.model.lane_counts[2]


def _primed(scene, n=8, **kw):
    _hd, sd, prior, rast = scene
    pipe = MapLite2Pipeline(sd, prior, kw.pop("segmenter", None), PARAMS, **kw)
    rng = np.random.default_rng(1)
    for i in range(n):
        pose = (-20.0 + SPEED * SCAN_PERIOD * i, PATH_Y, 0.0)
        pipe.add_scan(*ground_scan(rast, pose, rng)[:2], pose, i * SCAN_PERIOD)
    return pipe, pose, (n - 1) * SCAN_PERIOD, rast


def _kept(pipe, res, status, before, text):
    assert res.status == status and not res.ok, res.message
    assert text in res.message, res.message
    np.testing.assert_array_equal(pipe.model.mean, before[0])
    np.testing.assert_array_equal(pipe.model.var, before[1])
    np.testing.assert_array_equal(res.mean, before[0])


def test_frames_without_valid_pixels(scene):
    _hd, sd, prior, rast = scene
    pipe = MapLite2Pipeline(sd, prior, None, PARAMS, oracle=oracle_for(rast))
    before = (pipe.model.mean.copy(), pipe.model.var.copy())
    res = pipe.step((0.0, PATH_Y, 0.0), 0.0)                      # no scan yet
    _kept(pipe, res, "no_data", before, "no scans in the last 4.0 s")
    assert res.report is not None and not res.report.ok
    pipe, pose, t, rast = _primed(scene)
    before = (pipe.model.mean.copy(), pipe.model.var.copy())
    res = pipe.step(pose, t, labels=np.full(pipe.spec.shape, 255, np.uint8))   # every label ignored
    _kept(pipe, res, "no_data", before, "no valid pixels")
    res = pipe.step(pose, t + 10.0)                               # the stored scans are older than 4 s
    _kept(pipe, res, "no_data", before, "no scans")
    assert res.n_scans == 0 and len(pipe.accumulator) == 0


class _Failing:
    def __init__(self, raises: bool):
        self.raises = raises

    def __call__(self, bev):
        if self.raises:
            raise RuntimeError("onnxruntime session lost")
        return BevSegmentation(reason="segmentation failed: InvalidArgument: bad input")


@pytest.mark.parametrize("raises", [False, True])
def test_a_segmenter_failure_keeps_the_map(scene, raises):
    pipe, pose, t, _ = _primed(scene, segmenter=_Failing(raises))
    before = (pipe.model.mean.copy(), pipe.model.var.copy())
    res = pipe.step(pose, t)
    _kept(pipe, res, "segmenter_failed", before, "session lost" if raises else "InvalidArgument")
    assert res.report is None and "projection" in res.cpu_s and "dts" not in res.cpu_s


def test_a_diverging_optimisation_keeps_the_previous_estimate(scene, monkeypatch):
    pipe, pose, t, _rast = _primed(scene, oracle=oracle_for(scene[3]))
    assert pipe.step(pose, t).ok                                     # a good frame first
    before = (pipe.model.mean.copy(), pipe.model.var.copy())

    def diverging(fun, x0, jac, method, bounds, options):
        return OptimizeResult(x=np.full_like(x0, np.nan), nit=3, nfev=5, success=False)

    monkeypatch.setattr(hdmap_estimator, "minimize", diverging)
    res = pipe.step(pose, t)
    _kept(pipe, res, "estimate_kept", before, "non-finite")
    assert res.report.n_in_view > 0 and not res.report.ok


def test_bad_input_never_raises(scene):
    pipe, pose, t, _rast = _primed(scene, oracle=oracle_for(scene[3]))
    before = (pipe.model.mean.copy(), pipe.model.var.copy())
    _kept(pipe, pipe.step((np.nan, 0.0, 0.0), t), "bad_input", before, "pose")
    _kept(pipe, pipe.step((0.0, 0.0), t), "bad_input", before, "pose")
    _kept(pipe, pipe.step(pose, "soon"), "bad_input", before, "t=")
    _kept(pipe, pipe.step(pose, t, labels=np.zeros((5, 5), np.uint8)), "bad_input", before, "labels: shape")
    _kept(pipe, pipe.step(pose, t, labels=np.full(pipe.spec.shape, 7, np.uint8)), "bad_input", before, "values [7]")
    # a broken stage is caught and named
    pipe.sd = None
    _kept(pipe, pipe.step(pose, t), "error", before, "sdt failed")
    # a bad scan is dropped, and the next frame says so
    pipe, pose, t, _ = _primed(scene)
    assert not pipe.add_scan(np.zeros((4, 2)), np.zeros(4), pose, t + 0.5)
    res = pipe.step(pose, t + 0.5)
    assert res.status == "no_labels" and any("dropped" in w and "(N, 3)" in w for w in res.warnings)
    # time running backwards restarts the scan window
    assert pipe.add_scan(np.zeros((4, 3)), np.zeros(4), pose, 0.0)
    assert len(pipe.accumulator) == 1 and any("restarts" in w for w in pipe.step(pose, 0.0).warnings)


def test_config_file_and_bad_params():
    import yaml

    p = load_pipeline_params(yaml.safe_load((ROOT / "configs" / "maplite2" / "pipeline.yaml").read_text()), ROOT)
    assert p.spec().shape == (256, 256) and p.max_scans == 40 and p.estimator.delta_max == 10.0
    assert load_pipeline_params({"estimator": {"w_smooth": 0.0}}).estimator.w_smooth == 0.0
    assert isinstance(load_pipeline_params(None), PipelineParams)
    with pytest.raises(ValueError, match="unknown keys.*grid"):
        load_pipeline_params({"grid": 10})
    with pytest.raises(ValueError, match="max_scans"):
        load_pipeline_params({"max_scans": 0})
    with pytest.raises(ValueError, match="estimator_config"):
        load_pipeline_params({"estimator_config": "nope.yaml"}, ROOT)
    with pytest.raises(ValueError, match="w_sigma"):
        load_pipeline_params({"estimator": {"w_sigma": 2.0}})
