"""Tiny synthetic BEV datasets for the segmenter tests, written through the real writer (no generated world needed)."""

import numpy as np
from src.data.bev.frames import IGNORE_INDEX, BevDatasetWriter


def synthetic_frame(rng, shape=(32, 32), res=0.2):
    """A road along x with a lane line, an intersection square and an occluded corner: labels follow the channels."""
    h, w = shape
    rows, cols = np.mgrid[0:h, 0:w]
    lateral = (cols - w / 2 + rng.uniform(-3, 3)) * res
    sdt = np.abs(lateral)
    road = sdt < 1.6
    line = np.abs(lateral) < 0.15
    inter = road & (np.abs(rows - h / 2 - rng.uniform(-4, 4)) < 4) & (rng.random() < 0.5)
    labels = np.zeros(shape, np.uint8)
    labels[road] = 1
    labels[inter] = 2
    labels[line] = 3
    bev = np.empty((6, h, w), np.float32)
    bev[0] = np.where(line, 0.9, np.where(road, 0.3, 0.5)) + rng.normal(0, 0.03, shape)
    bev[1] = np.where(road, 0.0, 0.12) + rng.normal(0, 0.01, shape)
    grey = np.where(line, 0.95, np.where(road, 0.25, 0.4))
    bev[2], bev[3], bev[4] = grey, np.where(road, grey, 0.6), grey
    bev[5] = np.minimum(sdt, 10.0)
    bev[0] = np.where(inter & ~line, 0.6, bev[0])
    hidden = (rows < h // 4) & (cols < w // 3)
    bev[:5, hidden] = np.nan
    labels[hidden] = IGNORE_INDEX
    return bev, labels


def write_dataset(root, shape=(32, 32), frames=(("t0", "train", 4), ("v0", "val", 2), ("h0", "heldout", 2)), seed=0):
    rng = np.random.default_rng(seed)
    with BevDatasetWriter(root, shape, resolution_m=0.2, sdt_clip_m=10.0, generator={"test": True}) as w:
        for name, split, n in frames:
            w.begin_map(name, f"{name}.osm", split)
            for i in range(n):
                w.append(name, *synthetic_frame(rng, shape), 0.1 * i, float(i), 0.0, 0.0)
            w.end_map(name)
    return root


def normalised_batch(n: int = 2, seed: int = 0):
    """(x, y) torch tensors of ``n`` synthetic frames, x normalised as the runtime does."""
    import torch

    from src.runtime.maplite2.segmentation.segmenter import normalise
    rng = np.random.default_rng(seed)
    frames = [synthetic_frame(rng) for _ in range(n)]
    x = torch.from_numpy(normalise(np.stack([f[0] for f in frames]), np.full(6, 0.4), np.full(6, 0.3)))
    return x, torch.from_numpy(np.stack([f[1] for f in frames]).astype(np.int64))
