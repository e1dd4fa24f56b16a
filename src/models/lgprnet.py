"""LGPRNet: inception network for window-relative LGPR localization (thesis 5.6.2, Fig. 5-7).

Input (B, N_F, N_C, N_D) = (B, 10, 11, 369): the N_W = 9 window frames then the target, frames
as input channels, radar channels x depth bins as the image. Rectangular kernels and pools fit
the 33:1 aspect ratio: first conv (3, 11), second (3, 7), first max-pool (2, 3). The trunk has
20 layers counting each inception block as one (``LGPRNet.layers``):

  conv1 pool1 conv2 conv3 pool2 | 3a 3b pool3 | 4a 4b 4c 4d 4e pool4 | 5a 5b | avgpool flatten dropout fc

Heads: main (after fc) and two auxiliary heads (after 4a and 4d), each 3 sigmoid outputs
(longitudinal, lateral, rotation; see ``src.runtime.lgpr_windows_np``). Beyond the thesis (its
5.6.2 future work), the main fc has a fourth output: the logit that the target lies in the window.

Channel widths are GoogLeNet's (torchvision ``Inception`` blocks are reused) times ``width``
(conv1/conv2 times ``stem_width``); ``width=1`` is the thesis-sized network, smaller values keep
the structure for CPU training.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torchvision.models.googlenet import BasicConv2d, Inception

#: GoogLeNet inception widths (ch1x1, ch3x3red, ch3x3, ch5x5red, ch5x5, pool_proj).
INCEPTION = {
    "3a": (64, 96, 128, 16, 32, 32), "3b": (128, 128, 192, 32, 96, 64),
    "4a": (192, 96, 208, 16, 48, 64), "4b": (160, 112, 224, 24, 64, 64), "4c": (128, 128, 256, 24, 64, 64),
    "4d": (112, 144, 288, 32, 64, 64), "4e": (256, 160, 320, 32, 128, 128),
    "5a": (256, 160, 320, 32, 128, 128), "5b": (384, 192, 384, 48, 128, 128),
}
POSE_NAMES = ("longitudinal", "lateral", "rotation")
N_LAYERS = 20


def _scaled(c: int, width: float) -> int:
    return max(2, round(c * width))


class FramePairing(nn.Module):
    """Beyond the thesis: append target x window-frame products, the terms of the normalised
    correlation (Eq. 5.1) conv1 then sums over (3, 11) patches, at channel shifts ``shifts``
    (lateral offsets of a few array channels). Input (B, N_F, C, D), target last."""

    def __init__(self, shifts: tuple[int, ...]):
        super().__init__()
        self.shifts = tuple(int(k) for k in shifts)

    def forward(self, x: Tensor) -> Tensor:
        maps, target = x[:, :-1], x[:, -1:]
        c = x.shape[2]
        out = [x]
        for k in self.shifts:
            if k == 0:
                shifted = target
            elif k > 0:  # target moved k channels up: channel i of the map meets target channel i - k
                shifted = torch.cat([torch.zeros_like(target[:, :, :k]), target[:, :, : c - k]], 2)
            else:
                shifted = torch.cat([target[:, :, -k:], torch.zeros_like(target[:, :, :(-k)])], 2)
            out.append(maps * shifted)
        return torch.cat(out, 1)


class AuxHead(nn.Module):
    """Auxiliary pose head (5.6.2): pool to (1, 4), 1x1 conv, two fc layers, 3 sigmoids."""

    def __init__(self, in_channels: int, width: float, hidden: int, dropout: float):
        super().__init__()
        self.pool = nn.AdaptiveAvgPool2d((1, 4))
        self.conv = BasicConv2d(in_channels, _scaled(128, width), kernel_size=1)
        self.fc1 = nn.Linear(_scaled(128, width) * 4, hidden)
        self.drop = nn.Dropout(dropout)
        self.fc2 = nn.Linear(hidden, 3)

    def forward(self, x: Tensor) -> Tensor:
        x = torch.flatten(self.conv(self.pool(x)), 1)
        return torch.sigmoid(self.fc2(self.drop(torch.relu(self.fc1(x)))))


class LGPRNet(nn.Module):
    """LGPRNet (5.6.2). ``forward`` returns (pose (B, 3) in [0, 1], in-window logit (B,)) in eval
    mode, and additionally (aux1 (B, 3), aux2 (B, 3)) in training mode."""

    def __init__(self, num_frames: int = 10, num_channels: int = 11, num_depth_bins: int = 369,
                 width: float = 1.0, aux_hidden: int = 1024, dropout: float = 0.4, aux_dropout: float = 0.7,
                 stem_width: float | None = None, conv1_stride: tuple[int, int] = (1, 2),
                 pairing_shifts: tuple[int, ...] = ()):
        super().__init__()
        self.input_shape = (num_frames, num_channels, num_depth_bins)
        # the stem compares the target with every window frame, so it may be kept wider than the rest
        c1, c3 = _scaled(64, stem_width or width), _scaled(192, width)

        def inc(name: str, cin: int) -> tuple[Inception, int]:
            ch = [_scaled(c, width) for c in INCEPTION[name]]
            return Inception(cin, *ch), ch[0] + ch[2] + ch[4] + ch[5]

        i3a, n = inc("3a", c3); i3b, n = inc("3b", n)
        i4a, n4a = inc("4a", n); i4b, n = inc("4b", n4a); i4c, n = inc("4c", n)
        i4d, n4d = inc("4d", n); i4e, n = inc("4e", n4d)
        i5a, n = inc("5a", n); i5b, n = inc("5b", n)
        n_in = num_frames + (num_frames - 1) * len(pairing_shifts)
        conv1 = BasicConv2d(n_in, c1, kernel_size=(3, 11), stride=tuple(conv1_stride), padding=(1, 5))
        if pairing_shifts:
            conv1 = nn.Sequential(FramePairing(tuple(pairing_shifts)), conv1)
        layers = [
            ("conv1", conv1),
            ("pool1", nn.MaxPool2d((2, 3), stride=(1, 2), ceil_mode=True)),
            ("conv2", BasicConv2d(c1, c1, kernel_size=1)),
            ("conv3", BasicConv2d(c1, c3, kernel_size=(3, 7), padding=(1, 3))),
            ("pool2", nn.MaxPool2d((2, 3), stride=(2, 2), ceil_mode=True)),
            ("inception3a", i3a), ("inception3b", i3b),
            ("pool3", nn.MaxPool2d((3, 3), stride=(2, 2), ceil_mode=True)),
            ("inception4a", i4a), ("inception4b", i4b), ("inception4c", i4c), ("inception4d", i4d), ("inception4e", i4e),
            ("pool4", nn.MaxPool2d((2, 3), stride=(2, 2), ceil_mode=True)),
            ("inception5a", i5a), ("inception5b", i5b),
            ("avgpool", nn.AdaptiveAvgPool2d((1, 1))),
            ("flatten", nn.Flatten(1)),
            ("dropout", nn.Dropout(dropout)),
            ("fc", nn.Linear(n, len(POSE_NAMES) + 1)),
        ]
        assert len(layers) == N_LAYERS
        self.layers = nn.ModuleDict(layers)
        self.aux1 = AuxHead(n4a, width, aux_hidden, aux_dropout)
        self.aux2 = AuxHead(n4d, width, aux_hidden, aux_dropout)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.trunc_normal_(m.weight, mean=0.0, std=0.01 if isinstance(m, nn.Linear) else 0.1, a=-2, b=2)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def forward(self, x: Tensor):
        aux = []
        for name, layer in self.layers.items():
            x = layer(x)
            if self.training and name in ("inception4a", "inception4d"):
                aux.append((self.aux1 if name == "inception4a" else self.aux2)(x))
        pose, in_window_logit = torch.sigmoid(x[:, :3]), x[:, 3]
        if self.training:
            return pose, in_window_logit, aux[0], aux[1]
        return pose, in_window_logit
