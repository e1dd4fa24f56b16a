"""The true road network behind an SD map (thesis 3.3.1, 3.4.1).

The SD map (a real OSM extract) is what the car is given. The true roads are that network moved by
a smooth random displacement field D(p) (OSM's metre-level errors in rural areas, up to about
``max_displacement`` m): a large-scale part (wavelengths ``long_wavelength``, mostly a local
translation/rotation that registration can remove) plus a small-scale part (shape errors that it
cannot). Each true road has a width drawn in ``width_range`` (5-7 m, 3.3.3), unmarked and single
carriageway. Truth queries (distance to the nearest true centreline and that road's half width)
use a KD-tree over centreline points every ``truth_step`` m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from src.maps.sd_map import SDMap, resample_polyline


@dataclass
class WorldParams:
    max_displacement: float = 10.0        # 3.4: OSM errors "up to about 10 m"; max |D| over the map
    long_wavelength: tuple = (400.0, 1200.0)   # ours: large-scale error wavelengths (m)
    short_wavelength: tuple = (60.0, 150.0)    # ours: shape-error wavelengths (m)
    short_amplitude: float = 0.6          # ours: rms of the shape errors (m)
    modes: int = 8                        # ours: Fourier modes per scale
    width_range: tuple = (5.0, 7.0)       # 3.3.3: roads 5-7 m wide
    truth_step: float = 0.25              # ours


class DisplacementField:
    """D(p) = sum_k a_k cos(w_k . p + phi_k), two independent components, two scales."""

    def __init__(self, rng: np.random.Generator, p: WorldParams, bounds):
        self.terms = []
        for (lo, hi), amp in ((p.long_wavelength, 1.0), (p.short_wavelength, p.short_amplitude)):
            lam = rng.uniform(lo, hi, size=(2, p.modes))
            ang = rng.uniform(0, 2 * np.pi, size=(2, p.modes))
            w = 2 * np.pi / lam
            k = np.stack([w * np.cos(ang), w * np.sin(ang)], axis=-1)      # (2, modes, 2)
            phase = rng.uniform(0, 2 * np.pi, size=(2, p.modes))
            a = rng.normal(0, 1, size=(2, p.modes))
            a *= amp / np.sqrt(0.5 * np.sum(a ** 2, axis=1, keepdims=True))   # rms per component = amp
            self.terms.append([k, phase, a])
        # scale the large-scale part so that max |D| over the map is max_displacement
        lo, hi = bounds
        g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 40)), -1).reshape(-1, 2)
        big = np.linalg.norm(self._part(0, g), axis=1).max()
        small = np.linalg.norm(self._part(1, g), axis=1).max()
        self.terms[0][2] *= max(p.max_displacement - small, 0.0) / max(big, 1e-9)

    def _part(self, i, pts):
        k, phase, a = self.terms[i]
        arg = np.einsum("nd,cmd->cnm", pts, k) + phase[:, None, :]
        return np.einsum("cnm,cm->nc", np.cos(arg), a)

    def __call__(self, pts) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(pts, dtype=float))
        return self._part(0, pts) + self._part(1, pts)


class TrueRoads:
    def __init__(self, sd_map: SDMap, params: WorldParams | None = None, seed: int = 0):
        self.p = params or WorldParams()
        rng = np.random.default_rng(seed)
        self.sd_map = sd_map
        self.field = DisplacementField(rng, self.p, sd_map.bounds())
        self.width = {e.id: rng.uniform(*self.p.width_range) for e in sd_map.edges}
        pts, ids = sd_map.sample_points(self.p.truth_step)
        self.sd_points = pts
        self.points = pts + self.field(pts)
        self.half_width = np.array([self.width[i] / 2 for i in ids])
        self.edge_of = ids
        self.tree = cKDTree(self.points)

    def true_polyline(self, poly_sd: np.ndarray, step: float = 1.0) -> np.ndarray:
        """The true road of an SD polyline: the same points moved by D."""
        p = resample_polyline(poly_sd, step)
        return p + self.field(p)

    def query(self, pts) -> tuple[np.ndarray, np.ndarray]:
        """(distance to the nearest true centreline, half width of that road) for points (N, 2)."""
        d, i = self.tree.query(np.atleast_2d(pts))
        return d, self.half_width[i]

    def on_road(self, pts) -> np.ndarray:
        d, hw = self.query(pts)
        return d <= hw
