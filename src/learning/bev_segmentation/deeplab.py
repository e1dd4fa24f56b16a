"""Six-channel DeepLabv3 for BEV semantic segmentation (thesis 4.3.2, Chen et al. 2017).

Input (B, 6, H, W): the BEV channels {I, Z, R, G, B, SDT}, normalised; output (B, 4, H, W)
logits for {background, road, intersection, lane_line} (bilinearly upsampled to the input size,
as torchvision's DeepLabV3 does). Backbones:

- ``resnet101`` (the thesis) and ``resnet50``: torchvision's deeplabv3_resnet101/50 (output
  stride 8, ASPP rates 12/24/36, 256 head channels);
- ``resnet18`` / ``resnet34`` (CPU-sized): the same DeepLabV3 on a ResNet with BasicBlocks, which
  torchvision builds without dilation, so layers 3-4 are dilated here (``dilate_layer``) for the
  configured output stride;
- ``mobilenet_v3_large``: torchvision's deeplabv3_mobilenet_v3_large (output stride 16).

``decoder: true`` (ours; off by default, the thesis's plain head; on in both model configs) adds a small DeepLabv3+-style decoder
(``FineDecoder``): the head's features are fused with the stride-4 ``layer1`` features and then
with the input frame at full resolution before the classifier. At 0.2 m a lane line is one cell
wide, and logits upsampled bilinearly from stride 8 or 16 cannot resolve it.

The 3-channel first convolution is widened to 6 (``widen_first_conv``). With ``weights_path`` (a
local torchvision checkpoint: a COCO DeepLabV3 state dict, or an ImageNet backbone state dict)
the pretrained RGB filters go to the R, G, B slots and I, Z, SDT start from their mean
("initialize the weights using the pretrained input layer", 4.3.2); tensors whose shape differs
(the 21-class COCO head) are left at their initialisation.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import resnet
from torchvision.models._utils import IntermediateLayerGetter
from torchvision.models.segmentation import deeplabv3 as tv_deeplab
from torchvision.models.segmentation.deeplabv3 import ASPP, DeepLabV3
from torchvision.models.segmentation.fcn import FCNHead

CHANNELS = ("intensity", "height", "red", "green", "blue", "sdt")
RGB_SLOTS = (2, 3, 4)  # where the pretrained R, G, B filters go in CHANNELS
BACKBONES = ("resnet18", "resnet34", "resnet50", "resnet101", "mobilenet_v3_large")


def widen_first_conv(conv: nn.Conv2d, in_channels: int = len(CHANNELS), rgb_slots=RGB_SLOTS) -> nn.Conv2d:
    """A copy of ``conv`` (3 input channels) taking ``in_channels``: the RGB filters in ``rgb_slots``,
    every other slot their mean over the three colours."""
    if conv.in_channels != 3:
        raise ValueError(f"first conv has {conv.in_channels} input channels, expected 3 to widen")
    wide = nn.Conv2d(in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, conv.dilation,
                     conv.groups, conv.bias is not None, conv.padding_mode)
    with torch.no_grad():
        w = conv.weight
        mean = w.mean(dim=1)
        for c in range(in_channels):
            wide.weight[:, c] = mean
        for c, slot in enumerate(rgb_slots):
            wide.weight[:, slot] = w[:, c]
        if conv.bias is not None:
            wide.bias.copy_(conv.bias)
    return wide


def dilate_layer(layer: nn.Sequential, dilation: int) -> None:
    """Turn a strided BasicBlock ResNet stage into a dilated one (stride 1, 3x3 convs dilated)."""
    for i, block in enumerate(layer):
        for name in ("conv1", "conv2"):
            conv: nn.Conv2d = getattr(block, name)
            if conv.kernel_size == (3, 3):
                # the first conv of the first block keeps the previous stage's dilation (DeepLab's "multi-grid" off)
                d = max(dilation // 2, 1) if (i == 0 and name == "conv1") else dilation
                conv.dilation, conv.padding = (d, d), (d, d)
            conv.stride = (1, 1)
        if block.downsample is not None:
            block.downsample[0].stride = (1, 1)


class SegHead(nn.Sequential):
    """DeepLabv3's head (ASPP + 3x3 conv + BN + ReLU + 1x1 classifier) with a chosen width."""

    def __init__(self, in_channels: int, num_classes: int, channels: int = 256, rates=(12, 24, 36)):
        super().__init__(ASPP(in_channels, list(rates), channels), nn.Conv2d(channels, channels, 3, padding=1, bias=False),
                         nn.BatchNorm2d(channels), nn.ReLU(), nn.Conv2d(channels, num_classes, 1))


class ConvBNReLU(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel: int = 3):
        super().__init__(nn.Conv2d(c_in, c_out, kernel, padding=kernel // 2, bias=False), nn.BatchNorm2d(c_out),
                         nn.ReLU())


class FineDecoder(nn.Module):
    """Head features (stride 8/16) + layer1 features (stride 4) + the input (stride 1) -> logits."""

    def __init__(self, head_channels: int, low_channels: int, in_channels: int, num_classes: int,
                 low_proj: int = 48, mid: int = 64, fine: int = 32):
        super().__init__()
        self.low = ConvBNReLU(low_channels, low_proj, 1)
        self.mid = ConvBNReLU(head_channels + low_proj, mid)
        self.fine = nn.Sequential(ConvBNReLU(mid + in_channels, fine), ConvBNReLU(fine, fine))
        self.classify = nn.Conv2d(fine, num_classes, 1)

    def forward(self, head: torch.Tensor, low: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        up = F.interpolate(head, size=low.shape[-2:], mode="bilinear", align_corners=False)
        y = self.mid(torch.cat([up, self.low(low)], dim=1))
        y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return self.classify(self.fine(torch.cat([y, x], dim=1)))


def _small_resnet(name: str, num_classes: int, aux: bool, output_stride: int, head_channels: int,
                  rates) -> DeepLabV3:
    net = getattr(resnet, name)(weights=None)
    if output_stride not in (8, 16, 32):
        raise ValueError(f"model.net.output_stride: {output_stride}, expected 8, 16 or 32")
    if output_stride <= 16:
        dilate_layer(net.layer4, 2 if output_stride == 16 else 4)
    if output_stride == 8:
        dilate_layer(net.layer3, 2)
    layers = {"layer4": "out", **({"layer3": "aux"} if aux else {})}
    backbone = IntermediateLayerGetter(net, return_layers=layers)
    return DeepLabV3(backbone, SegHead(512, num_classes, head_channels, rates), FCNHead(256, num_classes) if aux else None)


def _first_conv_path(backbone: str) -> tuple[str, ...]:
    return ("backbone", "0", "0") if backbone == "mobilenet_v3_large" else ("backbone", "conv1")


def load_pretrained(model: DeepLabV3, path: str | Path, backbone: str) -> int:
    """Load a local torchvision checkpoint into ``model`` (6-channel first conv included); returns tensors loaded."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model.net.weights_path={path}: checkpoint file not found")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, dict) and "state_dict" in state:
        state = state["state_dict"]
    if not isinstance(state, dict) or not state:
        raise ValueError(f"{path}: expected a torchvision state dict (tensor name -> tensor)")
    if not any(k.startswith("backbone.") for k in state):  # an ImageNet backbone checkpoint
        prefix = "backbone.features." if backbone == "mobilenet_v3_large" else "backbone."
        state = {prefix + k: v for k, v in state.items()}
    first = ".".join(_first_conv_path(backbone)) + ".weight"
    own = model.state_dict()
    keep: OrderedDict[str, torch.Tensor] = OrderedDict()
    for key, value in state.items():
        if key == first and value.ndim == 4 and value.shape[1] == 3:
            conv = nn.Conv2d(3, value.shape[0], value.shape[2:], bias=False)
            conv.weight.data.copy_(value)
            value = widen_first_conv(conv, own[key].shape[1]).weight.data
        if key in own and own[key].shape == value.shape:
            keep[key] = value
    if first not in keep:
        raise ValueError(f"{path}: no 3-channel '{first}' tensor; not a {backbone} checkpoint")
    model.load_state_dict(keep, strict=False)
    return len(keep)


class BevDeepLab(nn.Module):
    # Defaults: the net of configs/model/bev_deeplab.yaml (CPU-sized; tests/test_config_defaults.py);
    # DeepLabv3 of the thesis: output stride 8, rates 12/24/36, 256 head channels, no decoder.
    def __init__(self, backbone: str = "resnet18", in_channels: int = len(CHANNELS), num_classes: int = 4,
                 weights_path: str | None = None, aux: bool = False, output_stride: int = 16,
                 head_channels: int = 128, atrous_rates: tuple[int, ...] = (6, 12, 18), decoder: bool = False):
        super().__init__()
        if backbone not in BACKBONES:
            raise ValueError(f"model.net.backbone: {backbone!r}, expected one of {BACKBONES}")
        if backbone in ("resnet50", "resnet101"):
            self.model = getattr(tv_deeplab, f"deeplabv3_{backbone}")(weights=None, weights_backbone=None,
                                                                    num_classes=num_classes, aux_loss=aux)
        elif backbone == "mobilenet_v3_large":
            self.model = tv_deeplab.deeplabv3_mobilenet_v3_large(weights=None, weights_backbone=None,
                                                                 num_classes=num_classes, aux_loss=aux)
        else:
            self.model = _small_resnet(backbone, num_classes, aux, output_stride, head_channels, atrous_rates)
        *parents, last = _first_conv_path(backbone)
        holder = self.model
        for name in parents:
            holder = getattr(holder, name)  # also "0": Sequential / ModuleDict children are attributes
        setattr(holder, last, widen_first_conv(getattr(holder, last), in_channels))
        self.decoder = None
        if decoder:
            if backbone == "mobilenet_v3_large":
                raise ValueError("model.net.decoder: only for the ResNet backbones")
            self.model.backbone.return_layers["layer1"] = "low"
            low = 64 if backbone in ("resnet18", "resnet34") else 256
            width = self.model.classifier[1].out_channels
            self.model.classifier[-1] = nn.Identity()  # the decoder classifies
            self.decoder = FineDecoder(width, low, in_channels, num_classes)
        self.loaded = load_pretrained(self.model, weights_path, backbone) if weights_path else 0

    @property
    def first_conv(self) -> nn.Conv2d:
        holder = self.model
        for name in _first_conv_path(self._backbone_kind()):
            holder = getattr(holder, name)
        return holder

    def _backbone_kind(self) -> str:
        return "mobilenet_v3_large" if not hasattr(self.model.backbone, "conv1") else "resnet"

    def forward(self, x: torch.Tensor, with_aux: bool = False):
        if self.decoder is None:
            out = self.model(x)
            return (out["out"], out.get("aux")) if with_aux else out["out"]
        feats = self.model.backbone(x)
        logits = self.decoder(self.model.classifier(feats["out"]), feats["low"], x)
        aux = None
        if with_aux and self.model.aux_classifier is not None:
            aux = F.interpolate(self.model.aux_classifier(feats["aux"]), size=x.shape[-2:], mode="bilinear",
                                align_corners=False)
        return (logits, aux) if with_aux else logits
