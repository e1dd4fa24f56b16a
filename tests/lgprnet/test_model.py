"""LGPRNet structure, outputs and one training step (thesis 5.6.2-5.6.3)."""

import pytest
import torch

from src.learning.lgprnet.net import N_LAYERS, LGPRNet
from tests.helpers.lgprnet import tiny_module


def test_structure_20_layers_rectangular_kernels():
    net = LGPRNet(width=0.0625, aux_hidden=8)
    assert len(net.layers) == N_LAYERS == 20
    assert net.layers["conv1"].conv.kernel_size == (3, 11)
    assert net.layers["conv3"].conv.kernel_size == (3, 7)
    assert net.layers["pool1"].kernel_size == (2, 3)
    assert sum(type(m).__name__ == "Inception" for m in net.layers.values()) == 9


def test_output_shapes_and_ranges():
    net = LGPRNet(width=0.0625, aux_hidden=8)
    x = torch.randn(3, 10, 11, 369) * 3
    net.train()
    pose, logit, aux1, aux2 = net(x)
    assert pose.shape == aux1.shape == aux2.shape == (3, 3) and logit.shape == (3,)
    for p in (pose, aux1, aux2):
        assert ((p >= 0) & (p <= 1)).all()
    net.eval()
    out = net(x)
    assert len(out) == 2 and out[0].shape == (3, 3)


def test_thesis_size_builds():
    net = LGPRNet(width=1.0)
    assert net.layers["inception5b"].branch1.conv.out_channels == 384
    assert sum(p.numel() for p in net.parameters()) > 5_000_000


def _batch(seed=0, b=8):
    g = torch.Generator().manual_seed(seed)
    return {"x": torch.randn(b, 10, 11, 369, generator=g), "y": torch.rand(b, 3, generator=g),
            "inside": (torch.arange(b) % 4 != 0).float(), "scale": torch.tensor([[3.5, 1.52, 0.1]]).repeat(b, 1),
            "weather": torch.zeros(b, dtype=torch.long)}


def test_loss_weights_and_training_step_decreases_loss():
    module = tiny_module()
    batch = _batch()
    module.train()
    parts = module.losses(batch)
    w = module.hparams.loss_weights
    expected = w[0] * parts["main"] + w[1] * parts["aux1"] + w[2] * parts["aux2"] + 0.5 * parts["in_window"]
    assert torch.isclose(parts["loss"], expected)
    opt = torch.optim.Adam(module.parameters(), lr=3e-3)
    first = None
    for _ in range(8):
        loss = module.losses(batch)["loss"]
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert module.losses(batch)["loss"].item() < first


def test_pose_loss_ignores_missed_windows():
    module = tiny_module()
    batch = _batch()
    pred = batch["y"].clone()
    pred[batch["inside"] < 0.5] = 0.0  # wrong only where the target is not in the window
    assert module.pose_loss(pred, batch).item() == 0.0


def test_frame_pairing_products_known_answer():
    from src.learning.lgprnet.net import FramePairing

    x = torch.zeros(1, 3, 4, 2)
    x[0, 0] = 2.0                                  # map frame 0
    x[0, 1, 1] = 1.0                               # map frame 1: only channel 1
    x[0, 2] = torch.arange(4.0)[:, None]           # target: channel i holds i
    out = FramePairing((0, 1))(x)
    assert out.shape == (1, 3 + 2 * 2, 4, 2)
    torch.testing.assert_close(out[0, :3], x[0])
    torch.testing.assert_close(out[0, 3, :, 0], torch.tensor([0.0, 2, 4, 6]))   # frame 0 x target
    torch.testing.assert_close(out[0, 6, :, 0], torch.tensor([0.0, 0, 0, 0]))   # frame 1 x target shifted by 1: 0 at ch 1
    torch.testing.assert_close(out[0, 5, :, 0], torch.tensor([0.0, 0, 2, 4]))   # frame 0 x target shifted: ch i meets i-1
    torch.testing.assert_close(out[0, 4, :, 0], torch.tensor([0.0, 1, 0, 0]))   # frame 1 x target


def test_pairing_keeps_20_layers():
    net = LGPRNet(width=0.0625, aux_hidden=8, pairing_shifts=(0,))
    assert len(net.layers) == 20
    assert net.layers["conv1"][1].conv.in_channels == 10 + 9


def test_hparams_are_plain_for_weights_only_checkpoints():
    from omegaconf import OmegaConf

    from src.learning.lgprnet.module import LGPRNetModule
    from src.runtime.lgpr.windows import WindowGeometry

    module = LGPRNetModule(geometry=OmegaConf.create(WindowGeometry().__dict__), width=0.0625, aux_hidden=8,
                           pairing_shifts=OmegaConf.create([0]))
    assert not any(OmegaConf.is_config(v) for v in module.hparams.values())


def test_a_misspelt_model_key_is_an_error():
    """``model.widht=...`` must not train the default width silently (no catch-all **kwargs)."""
    from src.learning.lgprnet.module import LGPRNetModule
    from src.runtime.lgpr.windows import WindowGeometry

    with pytest.raises(TypeError, match="widht"):
        LGPRNetModule(geometry=WindowGeometry().__dict__, widht=0.0625)


def test_correlation_features_known_answers():
    from src.learning.lgprnet.net import CorrelationFeatures

    g = torch.Generator().manual_seed(1)
    target = torch.randn(11, 369, generator=g)
    x = torch.randn(1, 4, 11, 369, generator=g)
    x[0, 3] = target
    x[0, 0] = target                                # frame 0: the target itself
    x[0, 1] = 0.0
    x[0, 1, 2:] = target[:-2]                       # frame 1: the target 2 channels higher
    d = torch.arange(369.0)
    src = (d / 1.05).clamp(max=368)                 # frame 2: the target stretched by 5% in depth
    lo = src.floor().long().clamp(max=367)
    x[0, 2] = target[:, lo] * (1 - (src - lo)) + target[:, lo + 1] * (src - lo)
    shifts, stretches = (-2.0, -1.0, 0.0, 1.0, 2.0), (1 / 1.05, 1.0, 1.05)
    r = CorrelationFeatures(11, 369, shifts, stretches)(x)
    assert r.shape == (1, 3, 5, 3)
    assert r[0, 0, 2, 1].item() == pytest.approx(1.0, abs=1e-5)
    assert r[0, 1, 4, 1].item() == pytest.approx(1.0, abs=1e-5)  # shift +2 over the 9 overlapping channels
    assert r[0, 0].abs().flatten().topk(2).values[1] < 0.6       # elsewhere: no match
    best = divmod(int(r[0, 2].argmax()), 3)
    assert best == (2, 0) and r[0, 2, 2, 0].item() > 0.95         # undone by sampling the target at d / 1.05
    cf = CorrelationFeatures(11, 369, (-1.5, 0.0, 0.5, 2.0), (0.93, 1.0, 1.08))
    torch.testing.assert_close(cf.forward_gather(x * 3.0), cf.forward_dense(x * 3.0), atol=1e-5, rtol=0)  # ONNX path


def test_correlation_peak_known_answers():
    from src.learning.lgprnet.net import CorrelationPeak

    w = torch.arange(9.0)[:, None, None]
    sh = torch.linspace(-2.0, 2.0, 9)[None, :, None]
    r = torch.exp(-0.5 * ((w - 3.3) / 0.8) ** 2 - 0.5 * ((sh - 0.7) / 0.6) ** 2).expand(9, 9, 3).clone()
    r[:, :, 2] *= 0.5                        # stretch 1 of 3 holds the best correlations
    r[:, :, 0] *= 0.25
    peak = CorrelationPeak(tuple(torch.linspace(-2.0, 2.0, 9).tolist()), 11, 9, 3)(r[None])
    lon, lat, stretch, best, mean = peak[0].tolist()
    assert lon == pytest.approx(3.3 / 8, abs=1e-4)           # sub-frame: exact for a Gaussian peak
    assert lat == pytest.approx(0.5 + 0.7 / 11, abs=1e-4)    # 0.7 channels = 0.7 / 11 of the array
    assert stretch == pytest.approx(0.5) and best == pytest.approx(float(r.max()))
    assert mean == pytest.approx(float(r.mean()))


def test_lateral_from_the_correlation_peak_without_refinement():
    from src.learning.lgprnet.net import LGPRNet

    kw = dict(width=0.0625, aux_hidden=8, corr_shifts=(-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0),
              corr_stretches=(0.95, 1.0, 1.05))
    net = LGPRNet(lateral_refine=False, **kw).eval()
    assert net.layers["fc"].out_features == 3            # longitudinal, rotation, in-window
    assert LGPRNet(**kw).layers["fc"].out_features == 4  # the refining fc also offsets the lateral peak
    g = torch.Generator().manual_seed(3)
    x = torch.randn(2, 10, 11, 369, generator=g)
    x[:, 4, 1:] = x[:, -1, :-1]                           # frame 4: the target one channel higher
    pose, _ = net(x)
    peak = net.corr_peak(net.corr(x))
    torch.testing.assert_close(pose[:, 1], peak[:, 1])
    assert pose[:, 1].tolist() == pytest.approx([0.5 + 1.0 / 11] * 2, abs=0.02)  # +1 channel = +1/11 label
    with pytest.raises(ValueError, match="lateral_refine=False"):
        LGPRNet(width=0.0625, aux_hidden=8, lateral_refine=False)


def test_lateral_peak_model_exports_to_onnx(tmp_path):
    from src.learning.onnx_export import export_onnx
    from tests.helpers.lgprnet import TINY

    module = tiny_module()
    module = type(module)(geometry=module.geometry, **{**TINY, "lateral_refine": False}).eval()
    report = export_onnx(module, module.example_input_array, tmp_path / "m.onnx", *module.onnx_io_names(),
                         metadata=module.onnx_metadata())
    assert report.max_abs_diff <= 1e-4
