"""ONNX export (ORT vs torch) and the runtime LGPRNet localizer (src/runtime/lgprnet_localizer.py)."""

import numpy as np
import pytest

from src.runtime.lgpr_windows_np import WindowGeometry
from src.runtime.lgprnet_localizer import (
    LGPRNetLocalizer,
    expected_metadata,
    localize_run,
)
from src.runtime.onnx_model import ModelMetadataError, OnnxModel
from tests.lgprnet.conftest import PACKED, needs_data, straight_track, tiny_module


def test_export_matches_torch(tiny_onnx):
    path, report = tiny_onnx
    assert report.max_abs_diff <= 1e-4
    model = OnnxModel(path, expected=expected_metadata(WindowGeometry()))
    assert model.input_names == ["windows"] and model.output_names == ["pose", "in_window"]
    pose, prob = model(np.zeros((2, 10, 11, 369), dtype=np.float32))
    assert pose.shape == (2, 3) and prob.shape == (2,) and ((prob >= 0) & (prob <= 1)).all()


def test_runtime_refuses_mismatching_metadata(tiny_onnx, tmp_path):
    path, _ = tiny_onnx
    frames, poses = straight_track()
    with pytest.raises(ModelMetadataError, match="window_length_m"):
        LGPRNetLocalizer(path, frames, poses, WindowGeometry(length_m=2.5))
    with pytest.raises(ModelMetadataError, match="not a loadable ONNX"):
        bad = tmp_path / "bad.onnx"
        bad.write_bytes(b"not onnx")
        LGPRNetLocalizer(bad, frames, poses)


def test_other_model_refused(tmp_path):
    from src.models.onnx_export import export_onnx

    module = tiny_module(n_window=5).eval()  # another window size: input (B, 6, 11, 369)
    path = tmp_path / "other.onnx"
    export_onnx(module, module.example_input_array, path, *module.onnx_io_names(), metadata=module.onnx_metadata())
    frames, poses = straight_track()
    with pytest.raises(ModelMetadataError, match="input_shape"):
        LGPRNetLocalizer(path, frames, poses)


def test_map_too_short_refused(tiny_onnx):
    frames, poses = straight_track(n=40)  # 1.95 m
    with pytest.raises(ValueError, match="shorter than one"):
        LGPRNetLocalizer(tiny_onnx[0], frames, poses)


def test_no_fix_cases(tiny_onnx):
    frames, poses = straight_track()
    loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.0)
    target = frames[100]
    ok = loc.localize(target, (5.0, 0.0, 0.0))
    assert ok.ok and ok.pose.shape == (3,) and abs(ok.pose[1]) <= 0.77
    cases = {
        "shape": (target.T, (5.0, 0.0, 0.0)),
        "non-finite": (np.full((11, 369), np.nan), (5.0, 0.0, 0.0)),
        "coarse pose": (target, (5.0, np.nan, 0.0)),
        "from the map track": (target, (5.0, 4.0, 0.0)),
        "past the end": (target, (10.5, 0.0, 0.0)),
    }
    for reason, (frame, coarse) in cases.items():
        fix = loc.localize(frame, coarse)
        assert not fix.ok and fix.pose is None and reason in fix.reason
    strict = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=1.01)
    fix = strict.localize(target, (5.0, 0.0, 0.0))
    assert not fix.ok and "in-window probability" in fix.reason


@needs_data
def test_localize_run_is_causal(tiny_onnx):
    loc = LGPRNetLocalizer.from_packed(tiny_onnx[0], PACKED / "run_0009", min_probability=0.0)
    out = localize_run(loc, PACKED / "run_0010", every=400)
    n = len(out["frame_id"])
    assert n >= 3 and out["estimate"].shape == out["truth"].shape == (n, 3)
    ok = out["ok"]
    for k in range(1, n):  # the prior of each frame is the previous estimate when there was one
        if ok[k - 1]:
            np.testing.assert_allclose(out["prior"][k], out["estimate"][k - 1])
