"""World-anchored procedural fields for the BEV world (thesis 4.3.2 BEV features).

Every texture and the terrain are functions of world coordinates and a seed, not stored grids, so
the scene regions rendered for different sequences of one map agree wherever they overlap, and the
same seed gives the same world.

``value_noise``: smooth noise in [-1, 1] from a hashed integer lattice (bilinear, smoothstep).
``elevation``: the gentle terrain, a sum of a few long-wavelength sinusoids.
"""

from __future__ import annotations

import numpy as np

_M1, _M2, _M3 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def _hash(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """splitmix64 of (ix, iy, seed) -> uniform floats in [-1, 1)."""
    with np.errstate(over="ignore"):
        h = (ix.astype(np.int64).astype(np.uint64) * _M1) ^ (iy.astype(np.int64).astype(np.uint64) * _M2)
        h ^= np.uint64(seed & 0xFFFFFFFF) * _M3
        h ^= h >> np.uint64(30)
        h *= _M2
        h ^= h >> np.uint64(27)
        h *= _M3
        h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) * (2.0 / 2**53) - 1.0


def value_noise(x: np.ndarray, y: np.ndarray, cell_m: float, seed: int) -> np.ndarray:
    """Smooth noise of feature size ``cell_m`` at world points (x, y); same shape as x, in [-1, 1]."""
    u, v = np.asarray(x, dtype=np.float64) / cell_m, np.asarray(y, dtype=np.float64) / cell_m
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    iu, iv = iu.astype(np.int64), iv.astype(np.int64)
    a, b = _hash(iu, iv, seed), _hash(iu + 1, iv, seed)
    c, d = _hash(iu, iv + 1, seed), _hash(iu + 1, iv + 1, seed)
    return (a + (b - a) * fu) * (1 - fv) + (c + (d - c) * fu) * fv


def fractal_noise(x: np.ndarray, y: np.ndarray, cell_m: float, seed: int, octaves: int = 3) -> np.ndarray:
    """Sum of ``octaves`` value-noise layers at halving scales, normalised to about [-1, 1]."""
    total, norm, amp = 0.0, 0.0, 1.0
    for k in range(octaves):
        total = total + amp * value_noise(x, y, cell_m / 2**k, seed + 7919 * k)
        norm += amp
        amp *= 0.5
    return total / norm


class Elevation:
    """Gentle smooth terrain z(x, y): ``n`` sinusoids of wavelength 150-600 m (grades of a few %)."""

    def __init__(self, seed: int, amplitude_m: float, n: int = 4):
        rng = np.random.default_rng([seed, 101])
        ang = rng.uniform(0, 2 * np.pi, n)
        wavelength = rng.uniform(150.0, 600.0, n)   # ours: long rolling terrain
        self.k = np.stack([np.cos(ang), np.sin(ang)], axis=1) * (2 * np.pi / wavelength)[:, None]
        self.phase = rng.uniform(0, 2 * np.pi, n)
        self.amp = amplitude_m * rng.uniform(0.5, 1.0, n) / np.sqrt(n)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        z = np.zeros(np.broadcast(x, y).shape)
        for (kx, ky), ph, a in zip(self.k, self.phase, self.amp):
            z = z + a * np.sin(kx * x + ky * y + ph)
        return z

    def gradient(self, x: float, y: float) -> np.ndarray:
        g = np.zeros(2)
        for (kx, ky), ph, a in zip(self.k, self.phase, self.amp):
            g += a * np.cos(kx * x + ky * y + ph) * np.array([kx, ky])
        return g
