"""Tiny LGPRNet inputs for the learning and runtime tests (thesis 5.6): an untrained small
module and a straight synthetic map track."""

import numpy as np

TINY = {"width": 0.0625, "aux_hidden": 8, "dropout": 0.0, "aux_dropout": 0.0, "pairing_shifts": (-1, 0, 1),
        "corr_shifts": (-1.0, -0.5, 0.0, 0.5, 1.0), "corr_stretches": (0.95, 1.0, 1.05), "corr_hidden": 16}


def tiny_module(seed: int = 0, **geometry):
    """An untrained LGPRNetModule of the TINY size (seeded), window geometry overridable."""
    import torch

    from src.learning.lgprnet.module import LGPRNetModule
    from src.runtime.lgpr.windows import WindowGeometry

    torch.manual_seed(seed)
    geom = {**WindowGeometry().__dict__, **geometry}
    return LGPRNetModule(geometry=geom, **TINY)


def straight_track(n: int = 201, step: float = 0.05, seed: int = 0):
    """A straight map along +x: (frames (n, 11, 369) int8, vehicle poses (n, 3))."""
    rng = np.random.default_rng(seed)
    frames = rng.integers(-100, 100, size=(n, 11, 369), dtype=np.int8)
    poses = np.zeros((n, 3))
    poses[:, 0] = np.arange(n) * step
    return frames, poses
