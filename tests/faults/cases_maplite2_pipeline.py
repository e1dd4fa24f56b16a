"""Fault cases of the car-side MapLite 2.0 pipeline (src/runtime/maplite2/pipeline.py, thesis 4.3,
Fig. 4-2): bad poses, times, scans, labels, a failing or NaN-producing segmenter (a tiny ONNX
graph from tests/faults/cases_onnx_runtimes.py), a broken stage. ``step`` never raises: each fault
gives its defined status (module docstring of the pipeline) and leaves the HD map estimate as it
was; ``add_scan`` drops a bad scan and the next result says why."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from tests.faults.harness import Case

C = "maplite2_pipeline"
PARAMS = {"grid_m": 25.6, "resolutions": [0.4, 0.8], "accumulate_s": 4.0, "max_scans": 8}
POSE = (0.0, -1.75, 0.0)
NAN = float("nan")


@lru_cache(maxsize=1)
def scene():
    """The crossroads HD map, its SD map 2 m off, a MapLite prior fitted on three other SD seeds, and a
    label rasterizer (as tests/hdmap/test_maplite2_pipeline.py; built once per process)."""
    from src.maps.hd_raster import LabelRasterizer
    from src.maps.hd_to_sd import derive_sd_map
    from src.runtime.maplite2.hdmap.fit import fit_hd_map
    from src.runtime.maplite2.hdmap.prior import fit_prior
    from tests.helpers.hd_maps import crossroads_map

    hd = crossroads_map()
    prior = fit_prior([fit_hd_map(hd, derive_sd_map(hd, 2.0, seed=s), iou_resolution_m=0) for s in (1, 2, 3)])
    return derive_sd_map(hd, 2.0, seed=0), prior, LabelRasterizer(hd)


def ground_scan(n: int = 3000, seed: int = 0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-12.0, 12.0, (n, 3))
    pts[:, 2] = rng.normal(0.0, 0.02, n)
    return pts, rng.uniform(0.1, 0.9, n)


def oracle_labels(pose, spec):
    rast = scene()[2]
    return rast.labels(np.array(pose[:2]), pose[2], spec.shape, spec.resolution)


def pipeline(segmenter=None, scans: int = 3, **kw):
    from src.runtime.maplite2.pipeline import MapLite2Pipeline

    sd, prior, _ = scene()
    pipe = MapLite2Pipeline(sd, prior, segmenter, PARAMS, **kw)
    for i in range(scans):
        assert pipe.add_scan(*ground_scan(seed=i), POSE, 0.5 * i)
    return pipe


def _step(pose=POSE, t=1.0, labels=None, segmenter=None, scans=3, before_step=None, **kw):
    """Build, remember the map, optionally break something, step once; -> (result, map before, pipe)."""
    def run(tmp):
        pipe = pipeline(segmenter, scans, **kw)
        before = (pipe.model.mean.copy(), pipe.model.var.copy())
        if before_step is not None:
            before_step(pipe)
        lab = labels(pipe) if callable(labels) else labels
        return pipe.step(pose, t, labels=lab), before, pipe
    return run


def kept(status, *words):
    def check(out):
        res, (mean, var), pipe = out
        assert res.status == status, f"status {res.status!r} ({res.message}), expected {status!r}"
        text = res.message + " " + " ".join(res.warnings)
        for w in words:
            assert w in text, f"{w!r} not in {text!r}"
        np.testing.assert_array_equal(pipe.model.mean, mean)
        np.testing.assert_array_equal(pipe.model.var, var)
        assert np.isfinite(res.mean).all() and np.isfinite(res.var).all()
        return True
    return check


def _updated(out):
    res, _, pipe = out
    assert res.status in ("updated", "estimate_kept"), res.message
    assert np.isfinite(pipe.model.mean).all() and (pipe.model.var > 0).all()
    return True


class _Raising:
    def __call__(self, bev):
        raise RuntimeError("onnxruntime session lost")


class _Returns:
    def __init__(self, **fields):
        self.fields = fields

    def __call__(self, bev):
        from src.runtime.maplite2.segmentation.segmenter import BevSegmentation

        return BevSegmentation(**self.fields)


def _nan_onnx_segmenter(tmp_dir):
    from src.runtime.maplite2.segmentation.segmenter import BevSegmenter
    from tests.faults.cases_onnx_runtimes import bev_graph

    return BevSegmenter(bev_graph(tmp_dir / "bev_nan.onnx", add=NAN))


def _onnx_nan_case(tmp):
    pipe = pipeline(_nan_onnx_segmenter(tmp))
    before = (pipe.model.mean.copy(), pipe.model.var.copy())
    return pipe.step(POSE, 1.0), before, pipe


def _scan_then_step(points, intensity=None, t=1.5, want_added=False):
    def run(tmp):
        pipe = pipeline(scans=0, oracle=None)
        before = (pipe.model.mean.copy(), pipe.model.var.copy())
        n = len(points) if hasattr(points, "__len__") else 1
        added = pipe.add_scan(points, np.zeros(n) if intensity is None else intensity, POSE, t)
        assert added == want_added, f"add_scan returned {added}"
        return pipe.step(POSE, t, labels=np.zeros(pipe.spec.shape, np.uint8)), before, pipe
    return run


def _break_sd(pipe):
    pipe.sd = None


def _bad_params(tmp):
    from src.runtime.maplite2.pipeline import load_pipeline_params

    return load_pipeline_params({**PARAMS, "max_scans": 0})


def cases() -> list[Case]:
    F = "The MapLite 2.0 pipeline handled all of its 16 cases"
    shape = lambda pipe: pipe.spec.shape
    return [
        Case(C, "oracle_frame_updates", _step(labels=lambda p: oracle_labels(POSE, p.spec)), "safe", _updated,
             finding="control: a good frame", timeout_s=20),
        Case(C, "no_scan_yet", _step(scans=0, labels=lambda p: np.zeros(shape(p), np.uint8)), "safe",
             kept("no_data", "no scans"), finding=F),
        Case(C, "scans_older_than_the_window", _step(t=100.0, labels=lambda p: np.zeros(shape(p), np.uint8)), "safe",
             kept("no_data", "no scans"), finding=F),
        Case(C, "pose_nan", _step(pose=(NAN, 0.0, 0.0)), "safe", kept("bad_input", "pose"), finding=F),
        Case(C, "pose_two_values", _step(pose=(0.0, 0.0)), "safe", kept("bad_input", "pose"), finding=F),
        Case(C, "pose_text", _step(pose=("a", "b", "c")), "safe", kept("bad_input", "pose"), finding=F),
        Case(C, "t_text", _step(t="soon"), "safe", kept("bad_input", "t="), finding=F),
        Case(C, "t_nan", _step(t=NAN), "safe", kept("bad_input", "t="), finding=F),
        Case(C, "t_inf", _step(t=float("inf")), "safe", kept("bad_input", "t="), finding=F),
        Case(C, "labels_wrong_shape", _step(labels=np.zeros((5, 5), np.uint8)), "safe",
             kept("bad_input", "labels: shape"), finding=F),
        Case(C, "labels_float", _step(labels=lambda p: np.zeros(shape(p), np.float32)), "safe",
             kept("bad_input", "labels"), finding=F),
        Case(C, "labels_class_7", _step(labels=lambda p: np.full(shape(p), 7, np.uint8)), "safe",
             kept("bad_input", "values [7]"), finding=F),
        Case(C, "labels_all_ignored", _step(labels=lambda p: np.full(shape(p), 255, np.uint8)), "safe",
             kept("no_data", "no valid pixels"), finding=F),
        Case(C, "no_segmenter_no_labels", _step(), "safe", kept("no_labels"), finding=F),
        Case(C, "segmenter_raises", _step(segmenter=_Raising()), "safe", kept("segmenter_failed", "session lost"),
             finding=F),
        Case(C, "segmenter_not_ok", _step(segmenter=_Returns(reason="model output not finite (failed inference)",
                                                             valid=np.ones((64, 64), bool))), "safe",
             kept("segmenter_failed", "not finite"), finding=F),
        Case(C, "segmenter_wrong_label_shape", _step(segmenter=_Returns(labels=np.zeros((3, 3), np.uint8), ok=True,
                                                                        valid=np.ones((3, 3), bool))), "safe",
             kept("segmenter_failed", "labels"), finding=F),
        Case(C, "onnx_segmenter_nan_output", _onnx_nan_case, "safe", kept("segmenter_failed", "not finite"),
             finding="Both segmenters report ok=True on NaN model output (here: inside the pipeline)"),
        Case(C, "oracle_raises", _step(oracle=lambda pose, spec: 1 / 0), "safe", kept("error", "ZeroDivisionError"),
             finding=F),
        Case(C, "sd_map_stage_breaks", _step(before_step=_break_sd), "safe", kept("error", "sdt failed"), finding=F),
        Case(C, "scan_points_2_columns", _scan_then_step(np.zeros((4, 2))), "safe", kept("no_data", "dropped", "(N, 3)"),
             finding=F),
        Case(C, "scan_all_nan_points", _scan_then_step(np.full((50, 3), np.nan), want_added=True), "safe",
             kept("no_data", "no lidar point"), finding=F),
        Case(C, "scan_time_nan", _scan_then_step(np.zeros((4, 3)), t=NAN), "safe",
             kept("bad_input", "dropped"), finding=F),
        Case(C, "scan_intensity_short", _scan_then_step(np.zeros((4, 3)), intensity=np.zeros(2)), "safe",
             kept("no_data", "dropped"), finding=F),
        Case(C, "params_max_scans_0", _bad_params, mentions=("max_scans",), finding=F),
    ]
