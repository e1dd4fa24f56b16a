"""Fault cases of the three ONNX runtimes: the LGPRNet localizer (thesis 5.6), the road segmenter
(3.3.2) and the BEV segmenter (4.3.2), against src/runtime/onnx_model.py's load checks.

Every model is a tiny graph built here with ``onnx.helper`` (no torch): the right form, and
variations of it that a careless export produces - graph inputs and outputs whose names, ranks,
element types or fixed sizes differ from the metadata or from how the runtime calls them,
outputs that are NaN / inf / out of range, metadata with missing, NaN or degenerate
normalisation fields. At load the runtime must refuse with ``ModelMetadataError`` naming the
file and the tensor or field; at run time a failed inference is ``ok=False`` with a reason.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx  # at collection: the first case would otherwise pay for importing onnx and onnxruntime
import onnxruntime

from tests.faults.harness import Case

FLOAT, DOUBLE, INT64 = onnx.TensorProto.FLOAT, onnx.TensorProto.DOUBLE, onnx.TensorProto.INT64
ORT_VERSION = onnxruntime.__version__
NAN = float("nan")


# ---- graph building ----------------------------------------------------------------------------
def _save(path: Path, nodes, inputs, outputs, inits=(), metadata: dict | None = None, raw_metadata: dict | None = None):
    """Write an opset-17 model; ``metadata`` values are JSON-encoded under the maplite prefix."""
    from onnx import helper

    from src.runtime.onnx_model import METADATA_PREFIX

    used = {i for n in nodes for i in n.input}
    graph = helper.make_graph(nodes, "fault", inputs, outputs, initializer=[t for t in inits if t.name in used])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = METADATA_PREFIX + k, json.dumps(v)
    for k, v in (raw_metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = METADATA_PREFIX + k, v
    onnx.save(model, str(path))
    return path


def _vi(name, elem, shape):
    from onnx import helper

    return helper.make_tensor_value_info(name, elem, shape)


def _const(name, value, elem=FLOAT):
    from onnx import numpy_helper

    return numpy_helper.from_array(np.asarray(value, dtype=np.float64 if elem == DOUBLE else np.float32), name)


def _node(op, ins, outs, **attrs):
    from onnx import helper

    return helper.make_node(op, ins, outs, **attrs)


# ---- LGPRNet -------------------------------------------------------------------------------------
def _lgpr_meta(**changes):
    from src.runtime.lgpr.lgprnet_localizer import expected_metadata
    from src.runtime.lgpr.windows import WindowGeometry

    meta = expected_metadata(WindowGeometry())
    meta.update({"input_names": ["windows"], "output_names": {"pose": ["longitudinal", "lateral", "rotation"],
                                                              "in_window": "probability"}})
    for k, v in changes.items():
        if v is None:
            meta.pop(k, None)
        else:
            meta[k] = v
    return meta


def lgprnet_graph(path: Path, frames: int = 10, batch="batch", in_dtype=FLOAT, pose_cols: int = 3,
                  swap: bool = False, names=("pose", "in_window"), pose_add=0.0, prob_add=0.0, logit=2.0,
                  prob_sigmoid: bool = True, prob_rank2: bool = False, n_inputs: int = 1, rank: int = 4,
                  metadata: dict | None = None, raw_metadata: dict | None = None) -> Path:
    """pose = sigmoid(0) + pose_add = 0.5 (+ pose_add) per column, in_window = sigmoid(logit) (+ prob_add).

    The input is reduced to its batch axis (a ReduceMean times 0), so the outputs follow the batch."""
    in_shape = [batch, frames, 11, 369] if rank == 4 else [batch, frames, 11 * 369]
    axes = list(range(1, len(in_shape)))
    ft = DOUBLE if in_dtype == DOUBLE else FLOAT
    nodes = [_node("ReduceMean", ["windows"], ["m"], axes=axes, keepdims=0),  # [B]
             _node("Mul", ["m", "zero"], ["m0"]),
             _node("Unsqueeze", ["m0", "ax1"], ["col"]),                     # [B, 1]
             _node("Tile", ["col", "reps"], ["wide"]),                       # [B, pose_cols]
             _node("Sigmoid", ["wide"], ["p0"]),
             _node("Add", ["p0", "pose_add"], ["p1"]),
             _node("Add", ["m0", "logit"], ["l0"])]
    if prob_sigmoid:
        nodes.append(_node("Sigmoid", ["l0"], ["q0"]))
    else:
        nodes.append(_node("Identity", ["l0"], ["q0"]))
    nodes.append(_node("Add", ["q0", "prob_add"], ["q1"]))
    if ft == DOUBLE:
        nodes += [_node("Cast", ["p1"], ["p2"], to=FLOAT), _node("Cast", ["q1"], ["q2"], to=FLOAT)]
        p_out, q_out = "p2", "q2"
    else:
        p_out, q_out = "p1", "q1"
    pose_name, prob_name = names
    nodes.append(_node("Identity", [p_out], [pose_name]))
    if prob_rank2:
        nodes.append(_node("Unsqueeze", [q_out, "ax1"], [prob_name]))
    else:
        nodes.append(_node("Identity", [q_out], [prob_name]))
    from onnx import numpy_helper

    inits = [_const("zero", 0.0, ft), _const("pose_add", pose_add, ft), _const("prob_add", prob_add, ft),
             _const("logit", logit, ft), numpy_helper.from_array(np.array([1], np.int64), "ax1"),
             numpy_helper.from_array(np.array([1, pose_cols], np.int64), "reps")]
    inputs = [_vi("windows", in_dtype, in_shape)] + [_vi(f"extra{i}", FLOAT, [batch, 1]) for i in range(n_inputs - 1)]
    outs = [_vi(pose_name, FLOAT, [batch, pose_cols]), _vi(prob_name, FLOAT, [batch, 1] if prob_rank2 else [batch])]
    if swap:
        outs = outs[::-1]
    return _save(path, nodes, inputs, outs, inits, _lgpr_meta() if metadata is None else metadata, raw_metadata)


def _localizer(path: Path, **kw):
    from src.runtime.lgpr.lgprnet_localizer import LGPRNetLocalizer
    from tests.helpers.lgprnet import straight_track

    frames, poses = kw.pop("track", None) or straight_track()
    return LGPRNetLocalizer(path, frames, poses, **kw), frames


def _lgpr_load(**graph):
    def run(tmp: Path):
        return _localizer(lgprnet_graph(tmp / "lgprnet.onnx", **graph))[0]
    return run


def _lgpr_fix(graph: dict | None = None, frame=None, coarse=(5.0, 0.0, 0.0), search_m=0.0, stub=None, **loc):
    def run(tmp: Path):
        loc_, frames = _localizer(lgprnet_graph(tmp / "lgprnet.onnx", **(graph or {})), **loc)
        if stub is not None:
            loc_.model = stub
        return loc_.localize(frames[100] if frame is None else frame, coarse, search_m=search_m)
    return run


def _no_fix(*words):
    def check(fix):
        assert not fix.ok and fix.pose is None, f"ok={fix.ok} pose={fix.pose}"
        for w in words:
            assert w in fix.reason, f"reason {fix.reason!r} lacks {w!r}"
        return True
    return check


def _good_fix(fix):
    assert fix.ok and np.isfinite(fix.pose).all(), fix.reason
    return True


def _raise(*_):
    raise RuntimeError("onnxruntime session lost")


def lgprnet_cases() -> list[Case]:
    F7 = "LGPRNetLocalizer.localize raises although its docstring says it never does"
    C = "lgprnet_runtime"
    f = "lgprnet.onnx"
    geometry_nan = lambda tmp: __import__("src.runtime.lgpr.windows", fromlist=["x"]).WindowGeometry(length_m=NAN)
    nan_frames = lambda tmp: _nan_map_localizer(tmp)
    return [
        Case(C, "good_graph_gives_a_fix", _lgpr_fix(), "safe", _good_fix, finding="control: the right form"),
        Case(C, "input_5_frames_metadata_10", _lgpr_load(frames=5), mentions=(f, "windows", "axis 1", "10"), finding=F7),
        Case(C, "fixed_batch_1_with_search", _lgpr_load(batch=1), mentions=(f, "windows", "axis 0"), finding=F7),
        Case(C, "double_input", _lgpr_load(in_dtype=DOUBLE), mentions=(f, "windows", "tensor(double)"), finding=F7),
        Case(C, "pose_output_2_columns", _lgpr_load(pose_cols=2), mentions=(f, "pose", "axis 1"), finding=F7),
        Case(C, "outputs_swapped_in_graph_order", _lgpr_fix({"swap": True}), "safe", _good_fix,
             finding=F7 + " (swapped outputs): read by name"),
        Case(C, "outputs_renamed", _lgpr_load(names=("out0", "out1")), mentions=(f, "pose"), finding=F7),
        Case(C, "outputs_swapped_names", _lgpr_load(names=("in_window", "pose"), pose_cols=3, prob_rank2=False),
             mentions=(f, "pose"), finding=F7 + " (swapped outputs)"),
        Case(C, "in_window_rank2_accepted", _lgpr_fix({"prob_rank2": True}), "safe", _good_fix,
             finding="an [N, 1] probability output is the same"),
        Case(C, "input_rank_3", _lgpr_load(rank=3), mentions=(f, "windows", "rank 3"), finding=F7),
        Case(C, "two_inputs", _lgpr_load(n_inputs=2), mentions=(f, "2 inputs"), finding=F7),
        Case(C, "nan_pose_output", _lgpr_fix({"pose_add": NAN}), "safe", _no_fix("not finite"),
             finding="non-finite model output is a failed inference"),
        Case(C, "nan_probability_output", _lgpr_fix({"prob_add": NAN}), "safe", _no_fix("not finite"),
             finding="non-finite model output is a failed inference"),
        Case(C, "inf_pose_output", _lgpr_fix({"pose_add": float("inf")}), "safe", _no_fix("not finite"),
             finding="non-finite model output is a failed inference"),
        Case(C, "probability_without_sigmoid", _lgpr_fix({"prob_sigmoid": False, "logit": 5.0}), "safe",
             _no_fix("out of range"), finding="a logit output read as a probability"),
        Case(C, "pose_labels_1e6", _lgpr_fix({"pose_add": 1e6}), "safe", _no_fix("out of range"),
             finding="a pose output far outside the window"),
        Case(C, "session_raises_at_run_time", _lgpr_fix(stub=_raise), "safe", _no_fix("localization failed", "lost"),
             finding=F7),
        Case(C, "stub_returns_one_output", _lgpr_fix(stub=lambda x: [np.zeros((len(x), 3))]), "safe",
             _no_fix("1 outputs"), finding=F7 + " (IndexError on a wrong output)"),
        Case(C, "search_m_1e9", _lgpr_fix(search_m=1e9), "safe", _no_fix("max_search_m"),
             finding="search_m=1e9 tries to allocate 8.5 GiB"),
        Case(C, "search_m_nan", _lgpr_fix(search_m=NAN), "safe", _no_fix("search_m"),
             finding="search_m=1e9 tries to allocate 8.5 GiB"),
        Case(C, "search_m_text", _lgpr_fix(search_m="far"), "safe", _no_fix("search_m"), finding=F7),
        Case(C, "acquire_m_1e9_in_localize_run", _acquire_run, mentions=("acquire_m", "max_search_m"),
             finding="search_m=1e9 tries to allocate 8.5 GiB"),
        Case(C, "coarse_pose_1e300", _lgpr_fix(coarse=(1e300, 0.0, 0.0)), "safe", _no_fix("past the end of the map"), finding=F7),
        Case(C, "target_frame_text", _lgpr_fix(frame=np.full((11, 369), "x")), "safe", _no_fix("non-finite"),
             finding=F7),
        Case(C, "target_frame_inf", _lgpr_fix(frame=np.full((11, 369), np.inf)), "safe", _no_fix("non-finite"),
             finding=F7),
        Case(C, "metadata_window_frames_missing", _lgpr_load(metadata=_lgpr_meta(window_frames=None)),
             mentions=(f, "window_frames"), finding="the load check compares only metadata"),
        Case(C, "metadata_input_shape_5_frames", _lgpr_load(metadata=_lgpr_meta(input_shape=[6, 11, 369]), frames=6),
             mentions=(f, "input_shape"), finding="the load check compares only metadata"),
        Case(C, "metadata_scale_nan", _lgpr_load(metadata=_lgpr_meta(normalisation={"scale": NAN, "offset": 0.0})),
             mentions=(f, "normalisation"), finding="normalisation metadata is validated"),
        Case(C, "metadata_not_json", _lgpr_load(raw_metadata={"model": "lgprnet{"}), mentions=(f, "JSON"),
             finding="metadata decoding raises a bare exception"),
        Case(C, "not_an_onnx_file", _not_onnx(lambda p: _localizer(p)), mentions=("junk.onnx", "not a loadable"),
             finding="a broken model file"),
        Case(C, "model_file_missing", lambda tmp: _localizer(tmp / "none.onnx"), mentions=("none.onnx", "not found"),
             finding="a missing model file"),
        Case(C, "model_path_is_a_directory", lambda tmp: _localizer(tmp), mentions=("directory",),
             finding="a directory in place of a file"),
        Case(C, "nan_frames_in_the_map", nan_frames, mentions=("map frames", "NaN"), finding="NaN frames in a map"),
        Case(C, "geometry_length_nan", geometry_nan, mentions=("length_m",), finding="normalisation metadata is validated"),
        Case(C, "min_probability_nan", lambda tmp: _localizer(lgprnet_graph(tmp / f), min_probability=NAN),
             mentions=("min_probability",), finding="impossible values accepted silently"),
    ]


def _not_onnx(load):
    def run(tmp: Path):
        p = tmp / "junk.onnx"
        p.write_bytes(b"\x08\x07garbage, not protobuf" * 10)
        return load(p)
    return run


def _nan_map_localizer(tmp: Path):
    from tests.helpers.lgprnet import straight_track

    frames, poses = straight_track()
    frames = frames.astype(np.float32)
    frames[50, 3, 7] = np.nan
    return _localizer(lgprnet_graph(tmp / "lgprnet.onnx"), track=(frames, poses))


def _acquire_run(tmp: Path):
    from src.runtime.lgpr.lgprnet_localizer import localize_run

    loc, _ = _localizer(lgprnet_graph(tmp / "lgprnet.onnx"))
    return localize_run(loc, tmp / "no_such_packed_run", acquire_m=1e9)


# ---- road segmenter ------------------------------------------------------------------------------
def _road_meta(**changes):
    meta = {"model": "svm", "input": "features", "input_shape": [None, 5], "n_lasers": 64, "window": [1, 9],
            "class_names": ["not_road", "road"], "threshold": 0.0}
    for k, v in changes.items():
        if v is None:
            meta.pop(k, None)
        else:
            meta[k] = v
    return meta


def road_graph(path: Path, n_in: int = 5, points="N", in_dtype=FLOAT, out_cols: int | None = None, add=0.0,
               zero_div: bool = False, label_only: bool = False, rank: int = 2,
               metadata: dict | None = None) -> Path:
    """scores = features @ w + add ([N] or [N, out_cols]); ``zero_div``: z / z (NaN where z == 0, the
    non-returns); ``label_only``: an int64 output only."""
    w = np.zeros((n_in, out_cols or 1), np.float32)
    w[0] = 1.0
    in_shape = [points, n_in] if rank == 2 else [points, n_in, 1]
    x = "features"
    nodes = []
    if rank == 3:
        nodes.append(_node("Squeeze", ["features", "ax2"], ["f2"]))
        x = "f2"
    if in_dtype == DOUBLE:
        nodes.append(_node("Cast", [x], ["fc"], to=FLOAT))
        x = "fc"
    nodes += [_node("MatMul", [x, "w"], ["s0"]), _node("Add", ["s0", "add"], ["s1"])]
    if zero_div:
        nodes += [_node("Div", ["s1", "s1"], ["s2"])]
    else:
        nodes += [_node("Identity", ["s1"], ["s2"])]
    from onnx import numpy_helper

    inits = [numpy_helper.from_array(w, "w"), _const("add", add), numpy_helper.from_array(np.array([1], np.int64), "ax1"),
             numpy_helper.from_array(np.array([2], np.int64), "ax2")]
    if out_cols is None:
        nodes.append(_node("Squeeze", ["s2", "ax1"], ["scores"]))
        out = _vi("scores", FLOAT, [points])
    else:
        nodes.append(_node("Identity", ["s2"], ["scores"]))
        out = _vi("scores", FLOAT, [points, out_cols])
    outs = [out]
    if label_only:
        nodes.append(_node("Cast", ["scores"], ["label"], to=INT64))
        outs = [_vi("label", INT64, [points])]
    return _save(path, nodes, [_vi("features", in_dtype, in_shape)], outs, inits,
                 _road_meta() if metadata is None else metadata)


def _scan(n: int = 600, seed: int = 0):
    """A small synthetic scan: ground points (z < 0) around the sensor and some above it."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(3.0, 30.0, n)
    z = np.where(rng.random(n) < 0.7, -1.7, rng.uniform(-1.0, 2.0, n))
    return np.stack([r * np.cos(az), r * np.sin(az), z], 1).astype(np.float32), rng.uniform(0, 1, n).astype(np.float32)


def _road_load(**graph):
    def run(tmp: Path):
        from src.runtime.maplite.perception.road_segmenter import RoadSegmenter

        return RoadSegmenter(road_graph(tmp / "road.onnx", **graph))
    return run


def _road_run(graph: dict | None = None, returned=None, stub=None):
    def run(tmp: Path):
        from src.runtime.maplite.perception.road_segmenter import RoadSegmenter

        seg = RoadSegmenter(road_graph(tmp / "road.onnx", **(graph or {})))
        if stub is not None:
            seg.model = stub
        xyz, intensity = _scan()
        ret = None if returned is None else returned(len(xyz))
        return seg(xyz, intensity, returned=ret)
    return run


def _seg_failed(*words):
    def check(out):
        assert not out.ok, f"ok=True: {out.reason}"
        for w in words:
            assert w in out.reason, f"reason {out.reason!r} lacks {w!r}"
        return True
    return check


def _road_ok(out):
    assert out.ok and out.road.shape == out.scores.shape and np.isfinite(out.scores).all(), out.reason
    assert 0 < out.road.mean() < 1, out.road.mean()
    return True


def road_cases() -> list[Case]:
    F8 = "Both segmenters report ok=True on NaN model output"
    F8b = "Zero norm_std, NaN norm_mean or threshold, and window [0, 0] are accepted"
    C, f = "road_segmenter", "road.onnx"
    some_non_returns = lambda n: np.arange(n) % 7 != 0
    return [
        Case(C, "good_graph_labels_the_scan", _road_run(), "safe", _road_ok, finding="control: the right form"),
        Case(C, "nan_scores", _road_run({"add": NAN}), "safe", _seg_failed("not finite"), finding=F8),
        Case(C, "inf_scores", _road_run({"add": float("inf")}), "safe", _seg_failed("not finite"), finding=F8),
        Case(C, "nan_scores_at_non_returns", _road_run({"zero_div": True}, returned=some_non_returns), "safe",
             _seg_failed("not finite"), finding=F8),
        Case(C, "one_score_for_the_scan", _road_run(stub=lambda feats: [np.zeros(1, np.float32)]), "safe", _seg_failed("scores for"),
             finding="a misshapen output is a failed inference"),
        Case(C, "metadata_model_missing", _road_load(metadata=_road_meta(model=None)), mentions=(f, "'model'"),
             finding="metadata field missing"),
        Case(C, "metadata_model_sparseconv", _road_load(metadata=_road_meta(model="sparseconv")),
             mentions=(f, "'model'"), finding="a model the runtime cannot run"),
        Case(C, "window_0_0", _road_load(metadata=_road_meta(window=[0, 0])), mentions=(f, "window"), finding=F8b),
        Case(C, "window_one_value", _road_load(metadata=_road_meta(window=[9])), mentions=(f, "window"), finding=F8b),
        Case(C, "window_huge", _road_load(metadata=_road_meta(window=[1, 100000])), mentions=(f, "window"),
             finding=F8b),
        Case(C, "threshold_nan", _road_load(metadata=_road_meta(threshold=NAN)), mentions=(f, "threshold"),
             finding=F8b),
        Case(C, "threshold_text", _road_load(metadata=_road_meta(threshold="high")), mentions=(f, "threshold"),
             finding=F8b),
        Case(C, "n_lasers_32", _road_load(metadata=_road_meta(n_lasers=32)), mentions=(f, "n_lasers"),
             finding="metadata vs config"),
        Case(C, "input_4_features", _road_load(n_in=4), mentions=(f, "features", "axis 1"),
             finding="the graph's real inputs vs the runtime"),
        Case(C, "input_double", _road_load(in_dtype=DOUBLE), mentions=(f, "features", "tensor(double)"),
             finding="a double input when the runtime feeds float32"),
        Case(C, "input_rank_3", _road_load(rank=3), mentions=(f, "features", "rank 3"),
             finding="the graph's real inputs vs the runtime"),
        Case(C, "input_fixed_1000_points", _road_load(points=1000), mentions=(f, "features", "axis 0"),
             finding="a fixed size where the runtime varies it"),
        Case(C, "output_2_columns", _road_load(out_cols=2), mentions=(f, "scores", "axis 1"),
             finding="the graph's real outputs vs the runtime"),
        Case(C, "output_int64_label_only", _road_load(label_only=True), mentions=(f, "label", "tensor(int64)"),
             finding="the graph's real outputs vs the runtime"),
        Case(C, "expanded_metadata_5_inputs", _road_load(metadata=_road_meta(input="expanded")),
             mentions=(f, "features", "68"), finding="metadata vs the graph"),
        Case(C, "not_an_onnx_file", _not_onnx(_road_seg), mentions=("junk.onnx", "not a loadable"),
             finding="a broken model file"),
        Case(C, "model_file_missing", lambda tmp: _road_seg(tmp / "none.onnx"), mentions=("none.onnx", "not found"),
             finding="a missing model file"),
    ]


def _road_seg(path):
    from src.runtime.maplite.perception.road_segmenter import RoadSegmenter

    return RoadSegmenter(path)


# ---- BEV segmenter -------------------------------------------------------------------------------
def _bev_meta(**changes):
    from src.data.bev.frames import CHANNELS, CLASSES, VERSION

    meta = {"model": "bev_deeplab", "format": "maplite-bev-segmenter", "format_version": VERSION, "input": "bev",
            "channels": list(CHANNELS), "classes": list(CLASSES), "ignore_index": 255,
            "input_shape": [None, 6, 16, 16], "norm_mean": [0.3, 0.0, 0.3, 0.3, 0.3, 5.0],
            "norm_std": [0.2, 0.1, 0.2, 0.2, 0.2, 5.0], "resolution_m": 0.4, "grid_shape": [16, 16],
            "nan_fill": 0.0, "output": "probabilities"}
    for k, v in changes.items():
        if v is None:
            meta.pop(k, None)
        else:
            meta[k] = v
    return meta


def bev_graph(path: Path, channels: int = 6, classes: int = 4, batch="batch", hw=(16, 16), in_dtype=FLOAT,
              add=0.0, zero_div: bool = False, out_rank: int = 4,
              metadata: dict | None = None) -> Path:
    """probabilities = softmax(conv1x1(bev)) over the class axis (+ add); ``zero_div``: x / x of the
    first channel before the conv (NaN where the normalised intensity is exactly 0)."""
    from onnx import numpy_helper

    x = "bev"
    nodes = []
    if in_dtype == DOUBLE:
        nodes.append(_node("Cast", [x], ["xc"], to=FLOAT))
        x = "xc"
    if zero_div:
        nodes.append(_node("Div", [x, x], ["xd"]))
        x = "xd"
    w = np.zeros((classes, channels, 1, 1), np.float32)
    w[1, 0] = 1.0
    nodes += [_node("Conv", [x, "w", "b"], ["c0"]), _node("Softmax", ["c0"], ["s0"], axis=1),
              _node("Add", ["s0", "add"], ["s1"])]
    inits = [numpy_helper.from_array(w, "w"), numpy_helper.from_array(np.zeros(classes, np.float32), "b"),
             _const("add", add)]
    h, wd = hw
    if out_rank == 3:
        nodes.append(_node("ReduceMean", ["s1"], ["probabilities"], axes=[1], keepdims=0))
        out = _vi("probabilities", FLOAT, [batch, h, wd])
    else:
        nodes.append(_node("Identity", ["s1"], ["probabilities"]))
        out = _vi("probabilities", FLOAT, [batch, classes, h, wd])
    return _save(path, nodes, [_vi("bev", in_dtype, [batch, channels, h, wd])], [out], inits,
                 _bev_meta() if metadata is None else metadata)


def _bev_frame(h: int = 24, w: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    bev = rng.uniform(0, 1, (6, h, w)).astype(np.float32)
    bev[:5, :4, :5] = np.nan  # cells without sensor data
    bev[0, 10:14, :] = 0.3    # normalised intensity exactly 0 (the channel mean) on some rows
    return bev


def _bev_load(**graph):
    def run(tmp: Path):
        from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

        return BevSegmenter(bev_graph(tmp / "bev.onnx", **graph))
    return run


def _bev_run(graph: dict | None = None, frame=None, stub=None, **kw):
    def run(tmp: Path):
        from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

        seg = BevSegmenter(bev_graph(tmp / "bev.onnx", **(graph or {})), **kw)
        if stub is not None:
            seg.model = stub
        return seg(_bev_frame() if frame is None else frame)
    return run


def _bev_ok(out):
    assert out.ok and out.labels.shape == (24, 20) and np.isfinite(out.probabilities).all(), out.reason
    assert (out.labels[:4, :5] == 255).all() and (out.labels[4:] != 255).all()
    return True


def bev_cases() -> list[Case]:
    F8 = "Both segmenters report ok=True on NaN model output. BevSegmenter labels everything background"
    F8b = "Zero norm_std, NaN norm_mean or threshold, and window [0, 0] are accepted"
    F8c = "Metadata without norm_mean raises a bare KeyError"
    C, f = "bev_segmenter", "bev.onnx"
    return [
        Case(C, "good_graph_windowed_frame", _bev_run(), "safe", _bev_ok, finding="control: the right form"),
        Case(C, "nan_output", _bev_run({"add": NAN}), "safe", _seg_failed("not finite"), finding=F8),
        Case(C, "inf_output", _bev_run({"add": float("inf")}), "safe", _seg_failed("not finite"), finding=F8),
        Case(C, "nan_output_in_some_cells", _bev_run({"zero_div": True}), "safe", _seg_failed("not finite"),
             finding=F8),
        Case(C, "output_fewer_classes_at_run_time", _bev_run(stub=lambda x: [np.full((1, 3, 16, 16), 1 / 3, np.float32)]), "safe",
             _seg_failed("output shape"), finding="a misshapen output is a failed inference"),
        Case(C, "norm_mean_missing", _bev_load(metadata=_bev_meta(norm_mean=None)), mentions=(f, "norm_mean"),
             finding=F8c),
        Case(C, "norm_std_missing", _bev_load(metadata=_bev_meta(norm_std=None)), mentions=(f, "norm_std"),
             finding=F8c),
        Case(C, "norm_std_zero", _bev_load(metadata=_bev_meta(norm_std=[0.2, 0.0, 0.2, 0.2, 0.2, 5.0])),
             mentions=(f, "norm_std"), finding=F8b),
        Case(C, "norm_std_negative", _bev_load(metadata=_bev_meta(norm_std=[-0.2, 0.1, 0.2, 0.2, 0.2, 5.0])),
             mentions=(f, "norm_std"), finding=F8b),
        Case(C, "norm_std_float32_underflow", _bev_load(metadata=_bev_meta(norm_std=[1e-50, 0.1, 0.2, 0.2, 0.2, 5.0])),
             mentions=(f, "norm_std"), finding=F8b),
        Case(C, "norm_mean_nan", _bev_load(metadata=_bev_meta(norm_mean=[NAN, 0.0, 0.3, 0.3, 0.3, 5.0])),
             mentions=(f, "norm_mean"), finding=F8b),
        Case(C, "norm_mean_text", _bev_load(metadata=_bev_meta(norm_mean="zero")), mentions=(f, "norm_mean"),
             finding=F8b),
        Case(C, "norm_std_5_values", _bev_load(metadata=_bev_meta(norm_std=[0.2] * 5)), mentions=(f, "norm_std"),
             finding=F8b),
        Case(C, "resolution_nan", _bev_load(metadata=_bev_meta(resolution_m=NAN)), mentions=(f, "resolution_m"),
             finding="impossible values accepted silently"),
        Case(C, "input_5_channels", _bev_load(channels=5), mentions=(f, "bev", "axis 1"),
             finding="the graph's real inputs vs the runtime"),
        Case(C, "input_double", _bev_load(in_dtype=DOUBLE), mentions=(f, "bev", "tensor(double)"),
             finding="a double input when the runtime feeds float32"),
        Case(C, "input_fixed_batch_2", _bev_load(batch=2), mentions=(f, "bev", "axis 0"),
             finding="the graph's real inputs vs the runtime"),
        Case(C, "input_window_0_0", _bev_load(hw=(0, 0)), mentions=(f, "window"),
             finding="a degenerate window like [0, 0]"),
        Case(C, "output_3_classes", _bev_load(classes=3), mentions=(f, "probabilities", "axis 1"),
             finding="the graph's real outputs vs the runtime"),
        Case(C, "output_rank_3", _bev_load(out_rank=3), mentions=(f, "probabilities", "rank 3"),
             finding="the graph's real outputs vs the runtime"),
        Case(C, "class_log_bias_nan", lambda tmp: _bev_load()(tmp).__class__(bev_graph(tmp / f), class_log_bias=[NAN] * 4),
             mentions=("class_log_bias",), finding="impossible values accepted silently"),
        Case(C, "metadata_classes_3", _bev_load(metadata=_bev_meta(classes=["a", "b", "c"])), mentions=(f, "classes"),
             finding="metadata vs config"),
        Case(C, "all_nan_frame", _bev_run(frame=np.full((6, 24, 20), np.nan, np.float32)), "safe",
             _seg_failed("no sensor data"), finding="an all-NaN frame"),
        Case(C, "not_an_onnx_file", _not_onnx(_bev_seg), mentions=("junk.onnx", "not a loadable"),
             finding="a broken model file"),
    ]


def _bev_seg(path):
    from src.runtime.maplite2.segmentation.segmenter import BevSegmenter

    return BevSegmenter(path)


def cases() -> list[Case]:
    return lgprnet_cases() + road_cases() + bev_cases()
