"""BEV segmenter training options (thesis 4.3.2, ours): per-class Dice weights in the loss,
class-weighted frame sampling in the datamodule and the EMA of the weights, on tiny synthetic frames."""

import lightning
import numpy as np
import pytest
import torch

from src.learning.bev_segmentation.datamodule import BevDataModule, SeededSampler, frame_weights
from src.data.bev.frames import IGNORE_INDEX
from src.learning.bev_segmentation.module import BevSegmentationModule, WeightEma, masked_dice_loss
from tests.helpers.synthetic_bev import normalised_batch, write_dataset

TINY_NET = {"backbone": "resnet18", "head_channels": 8, "output_stride": 16, "atrous_rates": [2, 4, 6]}


def test_dice_class_weights_scale_each_class_term():
    y = torch.tensor([[[3, 3, 2, 1, IGNORE_INDEX]]])
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(1, 4, 1, 5, generator=g)
    inter, lane = masked_dice_loss(logits, y, [2]), masked_dice_loss(logits, y, [3])
    assert masked_dice_loss(logits, y, [2, 3]).item() == pytest.approx((inter + lane).item() / 2, rel=1e-6)
    weighted = masked_dice_loss(logits, y, [2, 3], weights=torch.tensor([1.5, 0.5]))
    assert weighted.item() == pytest.approx((1.5 * inter + 0.5 * lane).item() / 2, rel=1e-6)


def test_dice_class_weights_enter_the_training_loss_and_are_checked():
    torch.manual_seed(0)
    x, y = normalised_batch()
    classes = ["intersection", "lane_line"]
    equal = BevSegmentationModule(net=TINY_NET, dice_weight=1.0, dice_classes=classes).eval()
    weighted = BevSegmentationModule(net=TINY_NET, dice_weight=1.0, dice_classes=classes,
                                     dice_class_weights=[2.0, 0.0]).eval()
    weighted.load_state_dict(equal.state_dict())
    (a, logits), (b, _) = equal._loss(x, y), weighted._loss(x, y)
    d_inter, d_lane = masked_dice_loss(logits, y, [2]).item(), masked_dice_loss(logits, y, [3]).item()
    ce = a.item() - (d_inter + d_lane) / 2
    assert b.item() == pytest.approx(ce + d_inter, rel=1e-5)  # (2 x inter + 0 x lane) / 2
    with pytest.raises(ValueError, match="dice_class_weights"):
        BevSegmentationModule(net=TINY_NET, dice_classes=classes, dice_class_weights=[1.0])


def test_weighted_sampler_favours_heavy_frames_and_is_deterministic():
    w = np.r_[np.full(10, 4.0), np.ones(30)]
    s = SeededSampler(40, 20, seed=5, weights=w)
    e0, e1 = list(s), list(s)
    assert len(e0) == 20 and e0 != e1 and list(SeededSampler(40, 20, seed=5, weights=w)) == e0
    assert len({k for k, _ in e0}) == 20  # without replacement while per_epoch <= n
    heavy = np.mean([k < 10 for _ in range(20) for k, _ in s])
    assert heavy > 0.35  # uniform draws would give 0.25
    over = list(SeededSampler(3, 7, seed=1, weights=np.array([1.0, 0.0, 1.0])))
    assert len(over) == 7 and all(k != 1 for k, _ in over)  # with replacement beyond n; weight 0 never drawn
    with pytest.raises(ValueError, match="weights"):
        SeededSampler(3, 2, seed=0, weights=np.array([1.0, -1.0, 1.0]))


def test_oversample_weights_frames_that_contain_the_class(tmp_path):
    root = write_dataset(tmp_path / "bev", frames=(("t0", "train", 8), ("v0", "val", 2), ("h0", "heldout", 2)))
    dm = BevDataModule(root=str(root), crop=None, batch_size=2, crops_per_epoch=8, limit_val=2, seed=3,
                       oversample={"intersection": 3.0})
    dm.setup("fit")
    has = np.array([(np.asarray(m.labels[i]) == 2).any() for m, i in dm.train_set.index])
    assert 0 < has.sum() < len(has)  # the synthetic frames have an intersection about half the time
    np.testing.assert_array_equal(dm.train_weights, np.where(has, 3.0, 1.0))
    assert dm.train_dataloader().sampler.p is not None
    plain = BevDataModule(root=str(root), crop=None, batch_size=2, crops_per_epoch=8, limit_val=2, seed=3)
    plain.setup("fit")
    assert plain.train_weights is None and plain.train_dataloader().sampler.p is None
    assert frame_weights(dm.train_set.index, list(dm.dataset.classes), None) is None
    with pytest.raises(ValueError, match="data.oversample"):
        frame_weights(dm.train_set.index, list(dm.dataset.classes), {"crossing": 2.0})
    with pytest.raises(ValueError, match="data.oversample"):
        BevDataModule(root=str(root), oversample={"intersection": 0})


def test_weight_ema_known_answer_first_copy_and_integer_buffers():
    ema = WeightEma(0.9)
    assert ema.rate(0) == 0.0 and ema.rate(1) == ema.rate(1000) == pytest.approx(0.9)  # the first update copies
    net, shadow = torch.nn.BatchNorm1d(2), torch.nn.BatchNorm1d(2)
    with torch.no_grad():
        net.weight.fill_(3.0)
        shadow.weight.fill_(1.0)
    net.num_batches_tracked.fill_(7)
    ema.update(shadow, net, n_updates=1000)
    np.testing.assert_allclose(shadow.weight.detach().numpy(), 0.9 * 1.0 + 0.1 * 3.0, rtol=1e-6)
    assert int(shadow.num_batches_tracked) == 7  # integer buffers are copied, not averaged
    with pytest.raises(ValueError, match="model.ema_decay"):
        WeightEma(1.0)


def test_ema_module_trains_raw_weights_scores_the_average_and_round_trips(tmp_path):
    torch.manual_seed(0)
    x, y = normalised_batch()
    module = BevSegmentationModule(net=TINY_NET, lr=1e-2, schedule="constant", ema_decay=0.5)
    assert BevSegmentationModule(net=TINY_NET).ema_net is None
    opt = module.configure_optimizers()
    assert all(p.requires_grad for g in opt.param_groups for p in g["params"])  # the EMA copy is not optimised
    start = {k: v.clone() for k, v in module.ema_net.state_dict().items()}
    module.train()
    for step in range(2):
        loss, _ = module._loss(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        module.on_train_batch_end(None, None, step)
    assert int(module.ema_updates) == 2
    raw, avg = module.net.state_dict(), module.ema_net.state_dict()
    name = "first_conv.weight" if "first_conv.weight" in raw else next(k for k, v in raw.items() if v.dim() == 4)
    assert not torch.equal(raw[name], avg[name]) and not torch.equal(start[name], avg[name])
    module.eval()
    with torch.no_grad():
        np.testing.assert_allclose(module(x).numpy(), torch.softmax(module.ema_net(x), 1).numpy(), rtol=1e-5)
        assert not torch.allclose(module.ema_net(x), module.net(x))
    path = tmp_path / "ema.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams),
                "pytorch-lightning_version": lightning.__version__}, path)
    loaded = BevSegmentationModule.load_from_checkpoint(str(path), map_location="cpu").eval()
    with torch.no_grad():
        np.testing.assert_allclose(loaded(x).numpy(), module(x).numpy(), rtol=1e-5, atol=1e-6)
    assert int(loaded.ema_updates) == 2
