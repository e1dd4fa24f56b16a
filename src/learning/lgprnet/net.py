"""LGPRNet: inception network for window-relative LGPR localization (thesis 5.6.2, Fig. 5-7).

Input (B, N_F, N_C, N_D) = (B, 10, 11, 369): the N_W = 9 window frames then the target, frames
as input channels, radar channels x depth bins as the image. Rectangular kernels and pools fit
the 33:1 aspect ratio: first conv (3, 11), second (3, 7), first max-pool (2, 3). The trunk has
20 layers counting each inception block as one (``LGPRNet.layers``):

  conv1 pool1 conv2 conv3 pool2 | 3a 3b pool3 | 4a 4b 4c 4d 4e pool4 | 5a 5b | avgpool flatten dropout fc

Heads: main (after fc) and two auxiliary heads (after 4a and 4d), each 3 sigmoid outputs
(longitudinal, lateral, rotation; see ``src.runtime.lgpr.windows``). Beyond the thesis (its
5.6.2 future work), the main fc has a fourth output: the logit that the target lies in the window.

Beyond the thesis, optionally (``corr_shifts``/``corr_stretches``): ``CorrelationFeatures``, the
normalised correlation of Eq. 5.1 between the target and every window frame at sub-channel
lateral shifts and at depth stretches (rain slows the wave and stretches the frame along depth,
5.7.4). ``CorrelationPeak`` locates their peak to a fraction of a frame and of a channel; the
main fc (fed the trunk's pooled features, an MLP of the correlations and the peak) then refines
that peak: its longitudinal and lateral outputs are offsets of the peak's logits, its in-window
logit an offset of a learned affine map of the best correlation. The thesis network
learns such comparisons from 100k windows per run on a GPU; on the CPU budget of the
default training the trunk alone does not (its lateral output stayed at the window-centre
baseline), and the explicit correlations give the heads the peak positions to interpolate.

With ``lateral_refine=False`` (the default config) the lateral output is the correlation peak
itself and the fc has three outputs (longitudinal, rotation, in-window): on held-out windows the
fc's lateral offset made the lateral error worse, while the peak is sub-channel already (its
parabola through the 0.5-channel steps). Measurements: experiments/README.md, "LGPRNet: the
lateral output".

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


def _interp_taps(n: int, src: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Linear interpolation of a length-n signal at positions ``src``: lower tap index, weight of
    the upper tap, and the mask of positions inside [0, n - 1] (as float)."""
    inside = (src >= 0) & (src <= n - 1)
    pos = src.clamp(0, n - 1)
    lo = pos.floor().long().clamp(max=n - 2)
    return lo, (pos - lo).float(), inside.float()


def _taps_matrix(lo: Tensor, w: Tensor, mask: Tensor, n: int) -> Tensor:
    """(M, K, n) matrices applying the taps of ``_interp_taps`` (M sets of K positions)."""
    m = torch.zeros(*lo.shape, n)
    m.scatter_add_(-1, lo[..., None], (1.0 - w)[..., None])
    m.scatter_add_(-1, lo[..., None] + 1, w[..., None])
    return m * mask[..., None]


class CorrelationFeatures(nn.Module):
    """Beyond the thesis: Eq. 5.1, r = sum(A B) / sqrt(sum A^2 sum B^2), between each window frame A
    and the target B moved by ``shifts`` channels (fractional: linear interpolation across
    channels; + moves the target towards higher channel indices) and resampled in depth by
    ``stretches`` (B'(d) = B(d * f)), each over the overlapping channels and bins only.
    Input (B, N_F, C, D), target last; output (B, N_W, len(shifts), len(stretches)). No parameters.
    Two equal implementations (tests/lgprnet): resampling matrices for torch (faster batched) and,
    inside ONNX export, two gathers per axis (1.7 ms instead of 3.0 ms per frame in onnxruntime)."""

    def __init__(self, num_channels: int, num_depth_bins: int, shifts: tuple[float, ...], stretches: tuple[float, ...]):
        super().__init__()
        c = torch.arange(num_channels, dtype=torch.float64)
        d = torch.arange(num_depth_bins, dtype=torch.float64)
        c_lo, c_w, c_mask = _interp_taps(num_channels, c[None, :] - torch.tensor(shifts, dtype=torch.float64)[:, None])
        d_lo, d_w, d_mask = _interp_taps(num_depth_bins, d[None, :] * torch.tensor(stretches, dtype=torch.float64)[:, None])
        for name, v in (("c_lo", c_lo), ("c_w", c_w), ("cmask", c_mask), ("d_lo", d_lo), ("d_w", d_w), ("dmask", d_mask)):
            self.register_buffer(name, v, persistent=False)  # (S, C) for channels, (F, D) for depth
        self.register_buffer("chan", _taps_matrix(c_lo, c_w, c_mask, num_channels), persistent=False)    # (S, C, C)
        self.register_buffer("depth", _taps_matrix(d_lo, d_w, d_mask, num_depth_bins), persistent=False)  # (F, D, D)
        self.shape = (len(shifts), len(stretches))

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_gather(x) if torch.onnx.is_in_onnx_export() else self.forward_dense(x)

    def forward_dense(self, x: Tensor) -> Tensor:
        maps, target = x[:, :-1], x[:, -1]
        t = torch.einsum("bcd,fed->bfce", target, self.depth)
        t = torch.einsum("sgc,bfce->bsfge", self.chan, t)                      # (B, S, F, C, D)
        num = torch.einsum("bwcd,bsfcd->bwsf", maps, t)
        e_t = t.pow(2).sum((-2, -1))                                           # (B, S, F)
        e_m = torch.einsum("bwcd,sc,fd->bwsf", maps.pow(2), self.cmask, self.dmask)
        return num / torch.sqrt(e_m * e_t[:, None] + 1e-6)

    def forward_gather(self, x: Tensor) -> Tensor:
        maps, target = x[:, :-1], x[:, -1]
        b, n_w, n_c, n_d = maps.shape
        n_s, n_f = self.shape
        # depth: (B, C, F, D), zero where d * f falls past the last bin
        t = (target[:, :, self.d_lo] * (1.0 - self.d_w) + target[:, :, self.d_lo + 1] * self.d_w) * self.dmask
        # channels: (B, S, C, F, D), zero where the shifted channel falls outside the array
        w = self.c_w[:, :, None, None]
        t = (t[:, self.c_lo] * (1.0 - w) + t[:, self.c_lo + 1] * w) * self.cmask[:, :, None, None]
        t = t.permute(0, 1, 3, 2, 4).reshape(b, n_s * n_f, n_c * n_d)       # (B, S*F, C*D)
        num = torch.bmm(maps.reshape(b, n_w, n_c * n_d), t.transpose(1, 2))  # (B, N_W, S*F)
        e_t = t.pow(2).sum(-1)                                             # (B, S*F)
        # map energy over the overlap: sum_c,d A^2 cmask[s, c] dmask[f, d]
        e_m = torch.einsum("bwcd,fd->bwcf", maps.pow(2), self.dmask)
        e_m = torch.einsum("bwcf,sc->bwsf", e_m, self.cmask).reshape(b, n_w, n_s * n_f)
        return (num / torch.sqrt(e_m * e_t[:, None] + 1e-6)).reshape(b, n_w, n_s, n_f)


def _subgrid_peak(profile: Tensor) -> Tensor:
    """Peak position (B,) of profiles (B, n) > 0 in index units: the arg-max refined by the vertex
    of a parabola through the logs of it and its two neighbours (exact for a Gaussian peak),
    limited to half a step either way."""
    n = profile.shape[1]
    i = profile.argmax(1, keepdim=True)
    lg = profile.clamp_min(1e-3).log()
    l0 = lg.gather(1, i)
    lm = lg.gather(1, (i - 1).clamp(0, n - 1))
    lp = lg.gather(1, (i + 1).clamp(0, n - 1))
    curv = lm - 2.0 * l0 + lp
    delta = torch.where(curv < -1e-6, 0.5 * (lm - lp) / curv.clamp(max=-1e-6), torch.zeros_like(curv))
    return (i.to(profile.dtype) + delta.clamp(-0.5, 0.5)).squeeze(1)


class CorrelationPeak(nn.Module):
    """Where the correlations of ``CorrelationFeatures`` peak, as pose priors in label units.

    Profiles of the largest r per window frame and per lateral shift give, by ``_subgrid_peak``,
    the target's position in the window (longitudinal label: frame index / (N_W - 1)) and its
    lateral offset (label 0.5 + shift / N_C: channels are array_width / N_C apart). Output
    (B, 5): longitudinal prior, lateral prior, best stretch (0..1), largest r, mean r.
    Input (B, N_W, S, F); ``shifts`` in channels, uniformly spaced."""

    def __init__(self, shifts: tuple[float, ...], num_channels: int, num_window: int, num_stretches: int):
        super().__init__()
        self.shift0 = float(shifts[0])
        self.shift_step = float(shifts[1] - shifts[0]) if len(shifts) > 1 else 0.0
        self.num_channels = num_channels
        self.lon_step = 1.0 / max(num_window - 1, 1)
        self.stretch_step = 1.0 / max(num_stretches - 1, 1)

    def forward(self, r: Tensor) -> Tensor:
        flat = r.flatten(1)
        lon = _subgrid_peak(r.amax((2, 3))) * self.lon_step
        shift = self.shift0 + self.shift_step * _subgrid_peak(r.amax((1, 3)))
        lat = 0.5 + shift / self.num_channels
        stretch = r.amax((1, 2)).argmax(1).to(r.dtype) * self.stretch_step
        return torch.stack([lon, lat, stretch, flat.max(1).values, flat.mean(1)], 1)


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
                 pairing_shifts: tuple[int, ...] = (), corr_shifts: tuple[float, ...] = (),
                 corr_stretches: tuple[float, ...] = (1.0,), corr_hidden: int = 128, lateral_refine: bool = True):
        super().__init__()
        if not lateral_refine and not corr_shifts:
            raise ValueError("lateral_refine=False takes the lateral output from the correlation peak: needs corr_shifts")
        self.lateral_refine = bool(lateral_refine)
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
            ("fc", nn.Linear(n + (corr_hidden // 2 + 5 if corr_shifts else 0), len(POSE_NAMES) + int(self.lateral_refine))),
        ]
        assert len(layers) == N_LAYERS
        self.layers = nn.ModuleDict(layers)
        self.corr = None
        if corr_shifts:
            self.corr = CorrelationFeatures(num_channels, num_depth_bins, tuple(corr_shifts), tuple(corr_stretches))
            n_corr = (num_frames - 1) * len(corr_shifts) * len(corr_stretches)
            steps = torch.diff(torch.tensor([float(v) for v in corr_shifts]))
            if len(steps) and not torch.allclose(steps, steps[0].expand_as(steps)):
                raise ValueError(f"corr_shifts must be uniformly spaced, got {list(corr_shifts)}")
            self.corr_peak = CorrelationPeak(tuple(corr_shifts), num_channels, num_frames - 1, len(corr_stretches))
            # in-window logit prior from the best correlation: a learned affine map of it
            self.in_window_gain = nn.Parameter(torch.tensor(10.0))
            self.in_window_r0 = nn.Parameter(torch.tensor(0.5))
            self.corr_mlp = nn.Sequential(nn.Flatten(1), nn.Linear(n_corr, corr_hidden), nn.ReLU(inplace=True),
                                          nn.Linear(corr_hidden, corr_hidden // 2), nn.ReLU(inplace=True))
        self.aux1 = AuxHead(n4a, width, aux_hidden, aux_dropout)
        self.aux2 = AuxHead(n4d, width, aux_hidden, aux_dropout)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.trunc_normal_(m.weight, mean=0.0, std=0.01 if isinstance(m, nn.Linear) else 0.1, a=-2, b=2)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        if self.corr is not None:  # the correlation MLP needs a normal (not 0.01) init to pass its signal on
            for m in self.corr_mlp:
                if isinstance(m, nn.Linear):
                    nn.init.kaiming_normal_(m.weight, nonlinearity="relu")

    def forward(self, x: Tensor):
        aux = []
        corr = peak = None
        if self.corr is not None:
            r = self.corr(x)
            peak = self.corr_peak(r)
            corr = torch.cat([self.corr_mlp(r), peak], 1)
        for name, layer in self.layers.items():
            if name == "fc" and corr is not None:
                x = torch.cat([x, corr], 1)
            x = layer(x)
            if self.training and name in ("inception4a", "inception4d"):
                aux.append((self.aux1 if name == "inception4a" else self.aux2)(x))
        if peak is None:
            pose, in_window_logit = torch.sigmoid(x[:, :3]), x[:, 3]
        else:  # the fc refines the correlation peak: its outputs are offsets of the priors' logits
            prior = torch.logit(peak[:, :2].clamp(0.01, 0.99))
            if self.lateral_refine:
                pose = torch.sigmoid(torch.cat([x[:, :2] + prior, x[:, 2:3]], 1))
            else:  # fc columns: longitudinal offset, rotation, in-window; lateral: the peak itself
                pose = torch.cat([torch.sigmoid(x[:, :1] + prior[:, :1]), peak[:, 1:2].clamp(0.0, 1.0),
                                  torch.sigmoid(x[:, 1:2])], 1)
            in_window_logit = x[:, -1] + self.in_window_gain * (peak[:, 3] - self.in_window_r0)
        if self.training:
            return pose, in_window_logit, aux[0], aux[1]
        return pose, in_window_logit
