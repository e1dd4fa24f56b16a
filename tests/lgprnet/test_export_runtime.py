"""ONNX export (ORT vs torch) and the runtime LGPRNet localizer (src/runtime/lgpr/lgprnet_localizer.py)."""

import numpy as np
import pytest

from src.runtime.lgpr.windows import WindowGeometry
from src.runtime.lgpr.lgprnet_localizer import (
    LGPRNetLocalizer,
    expected_metadata,
    localize_run,
)
from src.runtime.onnx_model import ModelMetadataError, OnnxModel
from tests.helpers.lgprnet import straight_track, tiny_module
from tests.helpers.paths import PACKED, needs_default_data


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
    from src.learning.onnx_export import export_onnx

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
        "past the end": (target, (12.5, 0.0, 0.0)),  # array 2.5 m past the 10 m map (> half a window)
    }
    for reason, (frame, coarse) in cases.items():
        fix = loc.localize(frame, coarse)
        assert not fix.ok and fix.pose is None and reason in fix.reason
    strict = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=1.01)
    fix = strict.localize(target, (5.0, 0.0, 0.0))
    assert not fix.ok and "in-window probability" in fix.reason


@needs_default_data
def test_localize_run_is_causal(tiny_onnx):
    loc = LGPRNetLocalizer.from_packed(tiny_onnx[0], PACKED / "run_0009", min_probability=0.0)
    out = localize_run(loc, PACKED / "run_0010", every=20, velocity_window_s=0.0)
    n = len(out["frame_id"])
    assert n >= 3 and out["estimate"].shape == out["truth"].shape == (n, 3)
    ok = out["ok"]
    assert out["source"][0] == "gps"
    for k in range(1, n):  # without a velocity model the prior is the previous fix while tracking
        if ok[k - 1]:
            assert out["source"][k] == "track"
            np.testing.assert_allclose(out["prior"][k], out["estimate"][k - 1])


def test_constant_velocity_prior_known_answer():
    from src.runtime.lgpr.tracking import velocity as _velocity

    hist = [(t, 1.0 + 2.0 * t, -0.5 * t) for t in np.arange(0.0, 1.0, 0.05)]
    np.testing.assert_allclose(_velocity(hist, 0.25), [2.0, -0.5], atol=1e-9)
    assert hist[0][0] >= 0.95 - 0.25 - 1e-9  # older fixes dropped
    np.testing.assert_array_equal(_velocity([(0.0, 1.0, 1.0)], 0.25), [0.0, 0.0])


def test_acquisition_windows_every_half_window(tiny_onnx):
    frames, poses = straight_track()  # 10 m along +x
    loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.0)
    # track arc length s = array x + 1.1 (the first map frame's array sits at x = -1.1)
    idx, _ = loc.window((6.1, 0.0, 0.0), search_m=2.0)  # array at s = 6.1
    centres = 0.5 * (loc.track.s[idx[:, 0]] + loc.track.s[idx[:, -1]])
    np.testing.assert_allclose(centres, [4.1, 5.1, 6.1, 7.1, 8.1], atol=0.03)  # 2 m in 1 m (< 3.5 / 2) steps
    idx, _ = loc.window((2.1, 0.0, 0.0), search_m=2.0)  # array at s = 2.1: windows moved inward at the map start
    centres = 0.5 * (loc.track.s[idx[:, 0]] + loc.track.s[idx[:, -1]])
    np.testing.assert_allclose(centres, [1.75, 2.1, 3.1, 4.1], atol=0.03)
    idx, _ = loc.window((10.5, 0.0, 0.0))  # array 0.5 m past the map end: the last window of the map
    assert loc.track.s[idx[0, -1]] == pytest.approx(loc.track.length)
    assert len(loc.window((6.1, 0.0, 0.0))[0]) == 1


def test_acquisition_takes_the_most_probable_window(tiny_onnx):
    frames, poses = straight_track()
    loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.5)
    # stand-in model: target at the centre of every window, most probably in the first one
    loc.model = lambda x: (np.full((len(x), 3), 0.5, dtype=np.float32), np.linspace(0.9, 0.1, len(x)))
    fix = loc.localize(frames[100], (6.1, 0.0, 0.0), search_m=2.0)
    assert fix.ok and fix.probability == pytest.approx(0.9)
    np.testing.assert_allclose(fix.pose, [4.1, 0.0, 0.0], atol=0.03)  # first window's centre, s = 4.1
    assert fix.window_s == pytest.approx((2.35, 5.85), abs=0.03)
    loc.model = lambda x: (np.full((len(x), 3), 0.5, dtype=np.float32), np.full(len(x), 0.2))
    fix = loc.localize(frames[100], (6.1, 0.0, 0.0), search_m=2.0)
    assert not fix.ok and "in-window probability 0.20" in fix.reason


def test_window_phases_move_the_frames_by_fractions_of_a_spacing(tiny_onnx):
    frames, poses = straight_track()  # 10 m along +x, frames 5 cm apart
    spacing = 3.5 / 8
    for phases, want in ((2, [0.0, spacing / 2]), (4, [-spacing / 4, 0.0, spacing / 4, spacing / 2])):
        loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.0, phases=phases)
        idx, _ = loc.window((6.1, 0.0, 0.0))
        centres = 0.5 * (loc.track.s[idx[:, 0]] + loc.track.s[idx[:, -1]])
        np.testing.assert_allclose(centres - 6.1, want, atol=0.03)
        idx, _ = loc.window((6.1, 0.0, 0.0), search_m=2.0)
        assert len(idx) == 5 * phases
    loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.0, phases=2)
    assert len(loc.window((0.5, 0.0, 0.0))[0]) == 1  # at the map start both phases clip to the first window
    for bad in (0, 1.5):
        with pytest.raises(ValueError, match="phases"):
            LGPRNetLocalizer(tiny_onnx[0], frames, poses, phases=bad)


def test_the_most_probable_phase_gives_the_fix(tiny_onnx):
    frames, poses = straight_track()
    loc = LGPRNetLocalizer(tiny_onnx[0], frames, poses, min_probability=0.5, phases=2)
    loc.model = lambda x: (np.full((len(x), 3), 0.5, dtype=np.float32), np.array([0.6, 0.9][: len(x)]))
    fix = loc.localize(frames[100], (6.1, 0.0, 0.0))
    assert fix.ok and fix.probability == pytest.approx(0.9)
    np.testing.assert_allclose(fix.pose, [6.1 + 3.5 / 16, 0.0, 0.0], atol=0.03)  # the second phase's centre
