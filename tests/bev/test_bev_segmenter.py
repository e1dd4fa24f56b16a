"""Six-channel DeepLabv3 BEV segmenter (thesis 4.3.2): data pipeline, loss mask, widened input layer,
training, ONNX export vs torch, the runtime segmenter, the train.py / export.py entry points and the
held-out benchmark, all on tiny synthetic frames written through the dataset writer."""

import json
import subprocess
import sys

import lightning as L
import numpy as np
import pytest
import torch
from torch import nn

from src.learning.bev_segmentation.datamodule import BevDataModule, SeededSampler
from src.data.bev.frames import IGNORE_INDEX
from src.learning.bev_segmentation.deeplab import BevDeepLab, widen_first_conv
from src.learning.bev_segmentation.module import (BevSegmentationModule, confusion, masked_cross_entropy,
                                                masked_dice_loss, scores)
from src.learning.onnx_export import export_onnx
from src.runtime.maplite2.segmentation.segmenter import BevSegmenter, normalise, window_starts
from src.runtime.onnx_model import ModelMetadataError
from tests.helpers.paths import ROOT
from tests.helpers.synthetic_bev import normalised_batch, synthetic_frame, write_dataset

TINY_NET = {"backbone": "resnet18", "head_channels": 8, "output_stride": 16, "atrous_rates": [2, 4, 6]}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_bev(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("bev_world"))


def _dm(root, **kw):
    args = dict(root=str(root), crop=16, batch_size=4, crops_per_epoch=8, limit_val=2, seed=3)
    dm = BevDataModule(**{**args, **kw})
    dm.setup("fit")
    return dm


# ---- data ---------------------------------------------------------------------------
def test_datamodule_stats_mask_and_determinism(tiny_bev):
    dm = _dm(tiny_bev)
    m = dm.dataset.maps["t0"]
    bev = np.asarray(m.bev[:], np.float32)
    np.testing.assert_allclose(dm.stats["mean"], np.nanmean(bev, axis=(0, 2, 3)), rtol=1e-4, atol=1e-4)
    assert abs(sum(dm.stats["class_frequency"]) - 1) < 1e-9 and dm.stats["shape"] == [32, 32]
    a = next(iter(dm.train_dataloader()))
    b = next(iter(_dm(tiny_bev).train_dataloader()))
    assert a["x"].shape == (4, 6, 16, 16) and a["y"].dtype == torch.int64
    assert torch.equal(a["x"], b["x"]) and torch.equal(a["y"], b["y"])  # deterministic by seed
    assert torch.isfinite(a["x"]).all()  # NaN -> 0
    loader = dm.train_dataloader()
    first, second = next(iter(loader)), next(iter(loader))
    assert not torch.equal(first["x"], second["x"])  # each epoch draws new crops
    full = dm.val_set[0]
    assert full["x"].shape == (6, 32, 32) and (full["y"][:8, :10] == IGNORE_INDEX).all()


def test_augmentation_keeps_channels_and_labels_aligned(tiny_bev):
    dm = _dm(tiny_bev, crop=20)
    thr = (0.7 - dm.stats["mean"][0]) / dm.stats["std"][0]  # lane-line intensity 0.9, the rest <= 0.6
    rotated = 0
    for k in range(24):
        item = dm.train_set[(k % len(dm.train_set), 1000 + k)]
        x, y = item["x"].numpy(), item["y"].numpy()
        ok = y != IGNORE_INDEX
        np.testing.assert_array_equal((x[0] > thr)[ok], (y == 3)[ok])
        np.testing.assert_array_equal((x[:5] == 0).all(0)[~ok], np.ones((~ok).sum(), bool))
        rotated += bool((y == 3).any(0).sum() < (y == 3).any(1).sum())  # the line runs across: turned by 90 deg
    assert rotated > 0


def test_missing_dataset_is_reported_and_written_by_the_train_task(tmp_path, monkeypatch):
    """The datamodule only reads its world and names the command that writes it; the train task's
    data step runs that command (the simulate task, in process) first, when data.generate_if_missing."""
    from omegaconf import OmegaConf

    from src.tasks.requirements import training_data

    root = tmp_path / "none"
    with pytest.raises(FileNotFoundError, match=f"simulate.py world=bev world.root={root} world.seed=5"):
        BevDataModule(root=str(root), world="bev", world_overrides=["world.seed=5"]).prepare_data()
    calls = []
    monkeypatch.setattr("src.tasks.simulate.run", calls.append)
    data = {"_target_": "src.learning.bev_segmentation.datamodule.BevDataModule", "root": str(root), "world": "bev",
            "world_overrides": ["world.seed=5"], "generate_if_missing": True}
    training_data(OmegaConf.create({"data": data}))
    assert len(calls) == 1 and calls[0].world._target_ == "src.sim.bev.world.generate"
    assert calls[0].world.root == str(root) and calls[0].world.seed == 5
    training_data(OmegaConf.create({"data": {**data, "generate_if_missing": False}}))
    assert len(calls) == 1   # left to the datamodule's error
    write_dataset(root)
    training_data(OmegaConf.create({"data": data}))
    assert len(calls) == 1   # a world in place is read as it is


def test_sampler_draws_new_seeds_each_epoch():
    s = SeededSampler(5, 7, seed=1)
    e0, e1 = list(s), list(s)
    assert len(e0) == 7 and sorted({i for i, _ in e0}) == [0, 1, 2, 3, 4] and e0 != e1
    assert list(SeededSampler(5, 7, seed=1)) == e0


# ---- loss and metrics -----------------------------------------------------------------
def test_loss_ignores_invalid_cells():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 6, 6, generator=g, requires_grad=True)
    y = torch.randint(0, 4, (2, 6, 6), generator=g)
    y[:, :2] = IGNORE_INDEX
    loss = masked_cross_entropy(logits, y, torch.tensor([1.0, 2.0, 1.0, 3.0]))
    loss.backward()
    changed = logits.detach().clone()
    changed[:, :, :2] = torch.randn(2, 4, 2, 6, generator=g) * 100
    assert torch.allclose(masked_cross_entropy(changed, y, torch.tensor([1.0, 2.0, 1.0, 3.0])), loss)
    assert (logits.grad[:, :, :2] == 0).all() and logits.grad[:, :, 2:].abs().sum() > 0
    none = torch.full((1, 6, 6), IGNORE_INDEX)
    assert masked_cross_entropy(logits[:1], none).item() == 0.0


def test_dice_loss_known_answer_and_mask():
    y = torch.tensor([[[3, 3, 1, IGNORE_INDEX]]])  # (1, 1, 4): two lane-line cells, one road, one without data
    perfect = torch.full((1, 4, 1, 4), -20.0)
    perfect[0, 3, 0, :2] = perfect[0, 1, 0, 2] = 20.0
    perfect[0, 3, 0, 3] = 20.0  # a confident lane line where there is no data: masked out
    assert masked_dice_loss(perfect, y, [3], eps=0.0).item() == pytest.approx(0.0, abs=1e-6)
    half = perfect.clone()
    half[0, 3, 0, 1], half[0, 1, 0, 1] = -20.0, 20.0  # one of the two lane cells missed: Dice 2*1/(1+2)
    assert masked_dice_loss(half, y, [3], eps=0.0).item() == pytest.approx(1 - 2 / 3, abs=1e-6)
    logits = torch.zeros(1, 4, 1, 4, requires_grad=True)
    masked_dice_loss(logits, y, [3]).backward()
    assert (logits.grad[..., 3] == 0).all() and logits.grad[..., :3].abs().sum() > 0


def test_dice_term_enters_the_training_loss():
    torch.manual_seed(0)
    x, y = normalised_batch()
    plain_ce = BevSegmentationModule(net=TINY_NET).eval()
    with_dice = BevSegmentationModule(net=TINY_NET, dice_weight=0.5).eval()
    with_dice.load_state_dict(plain_ce.state_dict())
    (a, logits), (b, _) = plain_ce._loss(x, y), with_dice._loss(x, y)
    assert b.item() == pytest.approx(a.item() + 0.5 * masked_dice_loss(logits, y, [3]).item(), rel=1e-5)
    with pytest.raises(ValueError, match="dice_classes"):
        BevSegmentationModule(net=TINY_NET, dice_classes=["lane"])


def test_inputs_at_no_data_cells_do_not_reach_the_network():
    rng = np.random.default_rng(0)
    bev, _ = synthetic_frame(rng)
    other = bev.copy()
    hole = np.isnan(bev[:5])
    other[:5][hole] = 1e6  # what a sensor would never report, where the frame had no data
    mean, std = np.zeros(6, np.float32), np.ones(6, np.float32)
    a, b = normalise(bev, mean, std), normalise(np.where(np.isnan(other), np.inf, bev), mean, std)
    np.testing.assert_array_equal(a, b)
    assert (a[:5][hole] == 0).all()


def test_confusion_and_scores_known_answer():
    y = torch.tensor([0, 0, 1, 1, 2, 3, IGNORE_INDEX])
    p = torch.tensor([0, 1, 1, 1, 2, 1, 3])
    c = confusion(p, y, 4).numpy()
    np.testing.assert_array_equal(c, [[1, 1, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0]])
    s = scores(c)
    assert s["accuracy"] == pytest.approx(4 / 6)
    np.testing.assert_allclose(s["per_class"], [0.5, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(s["iou"], [0.5, 0.5, 1.0, 0.0])


# ---- network ------------------------------------------------------------------------
def test_widened_first_conv_copies_rgb_weights(tmp_path):
    conv = nn.Conv2d(3, 5, 3, bias=False)
    wide = widen_first_conv(conv)
    w = conv.weight.detach()
    assert wide.in_channels == 6
    for slot, c in ((2, 0), (3, 1), (4, 2)):  # R, G, B slots of {I, Z, R, G, B, SDT}
        assert torch.equal(wide.weight[:, slot], w[:, c])
    for slot in (0, 1, 5):
        assert torch.allclose(wide.weight[:, slot], w.mean(1))

    import torchvision

    rgb = torchvision.models.resnet18(weights=None)  # stands in for a local ImageNet checkpoint file
    torch.save(rgb.state_dict(), tmp_path / "resnet18.pth")
    net = BevDeepLab(**TINY_NET, weights_path=str(tmp_path / "resnet18.pth"))
    first = net.first_conv.weight.detach()
    assert torch.equal(first[:, 2:5], rgb.conv1.weight.detach())
    assert torch.allclose(first[:, 5], rgb.conv1.weight.detach().mean(1))
    assert torch.equal(net.model.backbone.layer2[0].conv1.weight, rgb.layer2[0].conv1.weight)
    with pytest.raises(FileNotFoundError, match="weights_path"):
        BevDeepLab(**TINY_NET, weights_path=str(tmp_path / "missing.pth"))


def test_coco_deeplab_checkpoint_loads_except_the_head(tmp_path):
    import torchvision

    coco = torchvision.models.segmentation.deeplabv3_mobilenet_v3_large(weights=None, weights_backbone=None,
                                                                        num_classes=21)
    torch.save(coco.state_dict(), tmp_path / "coco.pth")
    net = BevDeepLab(backbone="mobilenet_v3_large", weights_path=str(tmp_path / "coco.pth"))
    w = coco.backbone["0"][0].weight.detach()
    assert torch.equal(net.first_conv.weight[:, 2:5], w) and net.first_conv.in_channels == 6
    assert net.model.classifier[4].out_channels == 4 and net.loaded > 100
    assert net.eval()(torch.zeros(1, 6, 32, 32)).shape == (1, 4, 32, 32)


@pytest.mark.parametrize("kw", [TINY_NET, {**TINY_NET, "decoder": True, "aux": True}, {"backbone": "resnet101"}])
def test_output_shape_and_backbones(kw):
    net = BevDeepLab(**kw).eval()
    with torch.no_grad():
        assert net(torch.zeros(1, 6, 24, 40)).shape == (1, 4, 24, 40)
        logits, aux = net(torch.zeros(1, 6, 24, 40), with_aux=True)
    assert (aux is not None) == bool(kw.get("aux")) and logits.shape == (1, 4, 24, 40)
    assert net.first_conv.in_channels == 6


def test_one_training_step_reduces_the_loss():
    torch.manual_seed(0)
    x, y = normalised_batch(4)
    module = BevSegmentationModule(net=TINY_NET, lr=1e-3, schedule="constant")
    opt = module.configure_optimizers()
    module.train()
    before, _ = module._loss(x, y)
    opt.zero_grad()
    before.backward()
    opt.step()
    after, _ = module._loss(x, y)
    assert after.item() < before.item()


def test_bf16_channels_last_training_on_cpu(tiny_bev, tmp_path):
    """trainer=cpu_bf16 + model.channels_last: NHWC weights, float32 losses, and the export still
    matches torch in float32."""
    torch.manual_seed(0)
    dm = _dm(tiny_bev)
    module = BevSegmentationModule(net=TINY_NET, lr=1e-3, schedule="constant", channels_last=True, ema_decay=0.9)
    trainer = L.Trainer(accelerator="cpu", precision="bf16-mixed", max_steps=3, limit_val_batches=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=tmp_path)
    trainer.fit(module, datamodule=dm)
    for net in (module.net, module.ema_net):
        assert net.first_conv.weight.is_contiguous(memory_format=torch.channels_last)
    assert torch.isfinite(trainer.callback_metrics["train/loss"]) and int(module.ema_updates) == 3
    x, y = normalised_batch(2)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, logits = module._loss(x, y)
    assert loss.dtype == torch.float32 and logits.dtype == torch.float32
    module.eval()
    report = export_onnx(module, module.example_input_array, tmp_path / "nhwc.onnx", *module.onnx_io_names(),
                         metadata=module.onnx_metadata())
    assert report.max_abs_diff <= 1e-4


# ---- export and runtime ----------------------------------------------------------------
@pytest.fixture(scope="module")
def exported(tiny_bev, tmp_path_factory):
    dm = _dm(tiny_bev)
    module = BevSegmentationModule(net=TINY_NET, class_weights="auto")
    module.set_stats(dm.stats)
    module.eval()
    path = tmp_path_factory.mktemp("onnx") / "bev.onnx"
    report = export_onnx(module, module.example_input_array, path, *module.onnx_io_names(),
                         metadata=module.onnx_metadata())
    return module, path, report, dm


def test_onnx_matches_torch(exported):
    module, path, report, dm = exported
    assert report.max_abs_diff <= 1e-4
    seg = BevSegmenter(path)
    m = dm.dataset.maps["h0"]
    bev = np.asarray(m.bev[0], np.float32)
    out = seg(bev)
    assert out.ok, out.reason
    with torch.no_grad():
        want = module(torch.from_numpy(normalise(bev, dm.stats["mean"], dm.stats["std"]))[None])[0].numpy()
    assert np.abs(out.probabilities - want).max() <= 1e-4
    labels = want.argmax(0).astype(np.uint8)
    labels[np.isnan(bev[:5]).all(0)] = IGNORE_INDEX
    np.testing.assert_array_equal(out.labels, labels)
    assert (out.labels[:8, :10] == IGNORE_INDEX).all() and not out.valid[:8, :10].any()
    assert seg.model.metadata["norm_mean"] == pytest.approx(dm.stats["mean"])
    # a decision rule with log-prior shifts labels the same probabilities by argmax(log p + b)
    shifted = BevSegmenter(path, class_log_bias=[0.0, 0.0, 0.0, 3.0])(bev)
    np.testing.assert_array_equal(shifted.probabilities, out.probabilities)
    want_shifted = (np.log(np.clip(out.probabilities, 1e-6, None)) + np.array([0, 0, 0, 3.0])[:, None, None]).argmax(0)
    keep = out.valid
    np.testing.assert_array_equal(shifted.labels[keep], want_shifted[keep])
    assert (shifted.labels[keep] == 3).sum() >= (out.labels[keep] == 3).sum()


def test_runtime_windows_frames_of_other_sizes(exported):
    _, path, _, _ = exported
    seg = BevSegmenter(path)  # the graph takes 32 x 32
    rng = np.random.default_rng(1)
    big = np.concatenate([synthetic_frame(rng)[0], synthetic_frame(rng)[0][:, :, :13]], axis=2)  # 32 x 45
    out = seg(big)
    assert out.ok and out.labels.shape == (32, 45) and out.probabilities.shape == (4, 32, 45)
    np.testing.assert_allclose(out.probabilities.sum(0), 1.0, atol=1e-5)
    small = seg(synthetic_frame(rng)[0][:, :20, :17])
    assert small.ok and small.labels.shape == (20, 17)
    assert window_starts(45, 32) == [0, 13] and window_starts(20, 32) == [0] and window_starts(70, 32) == [0, 19, 38]


def test_runtime_refuses_mismatched_model_and_bad_frames(exported, tmp_path):
    module, path, _, _ = exported
    with pytest.raises(ModelMetadataError, match="classes"):
        BevSegmenter(path, classes=("background", "road", "lane_line", "intersection"))
    with pytest.raises(ModelMetadataError, match="channels"):
        BevSegmenter(path, channels=("red", "green", "blue", "intensity", "height", "sdt"))
    with pytest.raises(ModelMetadataError, match="resolution_m"):
        BevSegmenter(path, resolution_m=0.1)
    for bias in ([0.0, 1.0], [0.0, np.nan, 0.0, 0.0]):
        with pytest.raises(ValueError, match="class_log_bias"):
            BevSegmenter(path, class_log_bias=bias)
    meta = {**module.onnx_metadata(), "format_version": 99}
    old = tmp_path / "old.onnx"
    export_onnx(module, module.example_input_array, old, *module.onnx_io_names(), metadata=meta)
    with pytest.raises(ModelMetadataError, match="format_version"):
        BevSegmenter(old)
    seg = BevSegmenter(path)
    nan = seg(np.full((6, 32, 32), np.nan, np.float32))
    assert not nan.ok and "no sensor data" in nan.reason and (nan.labels == IGNORE_INDEX).all()
    for bad in (np.zeros((5, 32, 32)), np.zeros((32, 32)), np.zeros((6, 0, 4)), "not an array"):
        out = seg(bad)
        assert not out.ok and out.reason


# ---- entry points (slow: train.py runs as a subprocess) ---------------------------------
def _run(*args, timeout=300):
    result = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                            env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


TINY_OVERRIDES = ["model.net.head_channels=8", "model.net.output_stride=16", "model.net.atrous_rates=[2,4,6]",
                  "model.epochs=1", "data.crop=16", "data.batch_size=4", "data.crops_per_epoch=8",
                  "data.limit_val=2", "data.generate_if_missing=false", "trainer=cpu", "trainer.max_epochs=1"]


@pytest.fixture(scope="module")
def trained(tiny_bev, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bev_train")
    result = _run("train.py", "model=bev_deeplab", f"data.root={tiny_bev}", *TINY_OVERRIDES,
                  f"paths.log_dir={tmp}/logs", f"hydra.run.dir={tmp}/run")
    return tmp, tmp / "run" / "checkpoints" / "best.ckpt", result


@pytest.mark.slow
def test_train_py_model_bev_deeplab(trained, tiny_bev):
    tmp, ckpt, result = trained
    assert "val/acc_lane_line" in result.stdout and ckpt.is_file()
    module = BevSegmentationModule.load_from_checkpoint(str(ckpt), map_location="cpu")
    dm = _dm(tiny_bev)
    assert bool(module.has_stats) and module.norm_mean.tolist() == pytest.approx(dm.stats["mean"])
    assert module.grid_shape.tolist() == [32, 32]


@pytest.mark.slow
def test_export_task_model_bev_deeplab(trained):
    """`export.py model=bev_deeplab ckpt_path=...`: the export task on the composed export config (in process)."""
    from hydra import compose, initialize_config_dir

    from src.tasks.export import run
    from src.tasks.entry import CONFIG_DIR

    tmp, ckpt, _ = trained
    out = tmp / "bev.onnx"
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("export", overrides=["model=bev_deeplab", f"ckpt_path={ckpt}", f"output_path={out}"])
    assert run(cfg) == str(out)
    seg = BevSegmenter(out)
    assert seg.model.metadata["backbone"] == "resnet18" and seg.window == (32, 32)


@pytest.mark.slow
def test_benchmark_on_the_heldout_map(trained, tiny_bev, tmp_path):
    from src.evaluation.bev_segmentation import run_benchmark

    _, ckpt, _ = trained
    benchmark = {"name": "bev_segmentation", "data_root": str(tiny_bev), "checkpoint": str(ckpt),
                 "runs_dir": str(tmp_path), "train_overrides": [], "threads": 1, "figure_frame": 0, "delta_max_m": 5.0,
                 "limit_frames": None, "calibrate": True, "output_dir": str(tmp_path / "results")}
    with pytest.raises(FileNotFoundError, match="train.py model=bev_deeplab"):   # the benchmark trains nothing
        run_benchmark(**{**benchmark, "checkpoint": str(tmp_path / "none.ckpt")})
    report = run_benchmark(**benchmark)
    saved = json.loads((tmp_path / "results" / "bev_segmentation.json").read_text())
    assert saved["heldout_map"] == "h0" and saved["frames"] == 2
    conf = np.array(saved["confusion"])
    counts = np.array(saved["counts"])
    assert conf.shape == (4, 4) and counts.sum() == saved["valid_cells"]
    rows = counts.sum(1) > 0
    np.testing.assert_allclose(conf[rows].sum(1), 1.0, atol=1e-9)
    assert saved["overall_accuracy"] == pytest.approx(np.trace(counts) / counts.sum(), abs=1e-4)
    assert set(saved["per_class"]) == {"background", "road", "intersection", "lane_line"}
    assert report["overall_accuracy"] == saved["overall_accuracy"] and saved["decision"] == "argmax"
    # the calibrated rule: fitted on the val map, scored on the same held-out cells
    cal = saved["calibrated"]
    assert cal["fitted_on"] == "v0" and cal["class_log_bias"][0] == 0.0 and len(cal["class_log_bias"]) == 4
    assert cal["balanced_accuracy"] >= cal["balanced_accuracy_argmax"]
    assert np.array(cal["counts"]).sum() == saved["valid_cells"]
    if not any(cal["class_log_bias"]):
        assert cal["counts"] == saved["counts"]
    # intersection cells by depth: every held-out intersection cell with data, in one bin
    depth = saved["intersection_by_depth"]
    assert len(depth["cells"]) == len(depth["edges_m"]) - 1
    assert sum(depth["cells"]) == counts[2].sum()
    if sum(depth["cells"]):
        assert {"argmax", "calibrated"} <= set(depth) and len(depth["argmax"]["recall"]) == len(depth["cells"])
    for fig in ("bev_segmentation_confusion.png", "bev_segmentation_confusion_calibrated.png",
                "bev_segmentation_frame.png"):
        assert (tmp_path / "results" / fig).stat().st_size > 10_000


def test_intersection_recall_by_depth_known_answer():
    from src.evaluation.bev_segmentation import DepthRecall, intersection_depth_m

    # a road strip (rows 0-9) feeding a junction (rows 10-39), 0.2 m cells: junction cell r lies
    # (r - 9) cells = 0.2 (r - 9) m from the nearest road cell
    y = np.zeros((40, 20), np.int64)
    y[:10] = 1
    y[10:] = 2
    depth = intersection_depth_m(y, 0.2)
    np.testing.assert_allclose(depth[10:, 5], 0.2 * np.arange(1, 31), atol=1e-3)
    assert np.isinf(intersection_depth_m(np.full((4, 4), 2), 0.2)).all()    # no road: no mouth
    pred = y.copy()
    pred[10:15] = 1                  # the first metre of the junction labelled road (its rim)
    rec = DepthRecall(0.2)
    rec.add(y, np.ones_like(y, bool), {"argmax": pred})
    out = rec.report()
    assert out["cells"][:3] == [80, 100, 100] and sum(out["cells"]) == 600
    a = out["argmax"]
    assert a["recall"][0] == 0.0 and a["to_road"][0] == 1.0       # 0.2-0.8 m: all labelled road
    assert a["recall"][1] == pytest.approx(0.8) and a["to_road"][1] == pytest.approx(0.2)  # the 1.0 m row
    assert a["recall"][2:4] == [1.0, 1.0] and a["misses_within_2m"] == 1.0
