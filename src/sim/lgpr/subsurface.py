"""The procedural 3-D subsurface reflectivity under the whole world (thesis 5.4: what LGPR sees).

The thesis attributes the LGPR returns to "changes in the dielectric properties of the subsurface
geology due to variations in soil type and density, rocks, roots, or layer boundaries" and a
resolution of 20-30 cm (5.4). This module is that world, evaluated on demand at the horizontal
footprints of the radar channels (UTM metres), never stored as a voxel grid:

- texture: a low-rank field r(x, y, z) = sum_k a_k(x, y) B_k(z) with ``texture_rank`` independent
  smooth horizontal coefficient fields a_k (quadratic B-spline lattice, ~20-30 cm features) and fixed
  random reflectivity-versus-depth patterns B_k: fine heterogeneity of soil type and density;
- layers: interfaces (road asphalt/base/subgrade, then geological horizons) whose depths undulate
  at several scales and whose reflection strength is patchy (horizons pinch out);
- point scatterers: rocks (0.3-2.9 m) and root clusters (shallow), seen through the channel
  footprint at the slant range sqrt(z^2 + h^2), so they form hyperbolas in a B-scan;
- pipes: rare straight segments (utility lines), strong reflectors, also hyperbolic when crossed;
- a regional modulation (~150 m) of texture, scatterer and layer strength, so that distant parts
  of the world have different character.

Depths here are physical (metres below the ground surface); ``src.sim.lgpr.radar`` maps them to
time bins, which is where weather (permittivity) acts. One ``Subsurface`` (one seed) is shared by
every route: routes at different places see different ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from src.sim.lgpr.fields import CellPoints, LatticeField


@dataclass(frozen=True)
class SubsurfaceParams:
    """Statistics of the subsurface. Amplitudes are relative reflectivity (texture std = 1)."""

    texture_cell_m: float = 0.21
    texture_rank: int = 48
    texture_depth_smoothing_m: float = 0.012
    texture_amplitude: float = 1.0
    max_depth_m: float = 3.6
    depth_step_m: float = 0.004
    layer_depths_m: tuple = (0.09, 0.33, 0.75, 1.25, 1.85, 2.45)
    layer_amplitudes: tuple = (2.5, -3.5, 10.0, -10.0, 9.0, -8.0)
    layer_undulation_m: tuple = (0.005, 0.02, 0.10, 0.15, 0.20, 0.25)
    layer_undulation_cell_m: float = 14.0
    layer_medium_m: tuple = (0.003, 0.01, 0.04, 0.05, 0.06, 0.07)
    layer_medium_cell_m: float = 2.5
    layer_patch_cell_m: float = 1.0
    layer_patchiness: float = 0.9
    scatterer_cell_m: float = 0.75
    rocks_per_cell: int = 2
    rock_depth_m: tuple = (0.3, 2.9)
    rock_amplitude: float = 85.0
    roots_per_cell: int = 2
    root_depth_m: tuple = (0.12, 0.7)
    root_amplitude: float = 37.0
    pipe_cell_m: float = 30.0
    pipe_probability: float = 0.3
    pipe_depth_m: tuple = (0.7, 1.6)
    pipe_length_m: tuple = (8.0, 40.0)
    pipe_amplitude: float = 200.0
    region_cell_m: float = 150.0
    region_variation: float = 0.3


@dataclass(frozen=True)
class Footprint:
    """Horizontal sensitivity of one channel to a point at slant offset h and depth z (radar 5.4.1).

    A Gaussian main lobe of width sigma0 + z * spread plus a weak wide side lobe (which draws the
    hyperbola flanks of point scatterers), tapered to exactly zero at ``radius`` (which must not
    exceed the scatterer cell sizes, so that responses stay continuous in the pose).
    """

    sigma0_m: float = 0.06
    spread: float = 0.10
    radius_m: float = 0.75
    side_lobe: float = 0.25
    side_sigma_m: float = 0.30

    def weight(self, h2: np.ndarray, z: np.ndarray) -> np.ndarray:
        sigma = np.minimum(self.sigma0_m + self.spread * z, self.radius_m / 2.5)
        taper = np.clip(1.0 - h2 / (self.radius_m * self.radius_m), 0.0, None)
        main = np.exp(-0.5 * h2 / (sigma * sigma))
        side = self.side_lobe * np.exp(-0.5 * h2 / (self.side_sigma_m * self.side_sigma_m))
        return (main + side) * taper * taper


class Subsurface:
    """The world's subsurface for one seed. Evaluate at channel footprints with the methods below."""

    def __init__(self, seed: int, params: SubsurfaceParams | None = None):
        p = self.params = params or SubsurfaceParams()
        rng = np.random.default_rng([int(seed), 0x5B5])
        n_layers = len(p.layer_depths_m)
        for name in ("layer_amplitudes", "layer_undulation_m", "layer_medium_m"):
            if len(getattr(p, name)) != n_layers:
                raise ValueError(f"subsurface.{name}: expected {n_layers} values (one per layer_depths_m)")
        if p.pipe_length_m[1] / 2.0 + 1.5 >= p.pipe_cell_m:
            raise ValueError(f"subsurface.pipe_length_m: half the longest pipe plus 1.5 m must stay below "
                             f"pipe_cell_m ({p.pipe_cell_m}), got {p.pipe_length_m}")
        self.texture = LatticeField(p.texture_cell_m, p.texture_rank, rng, order=2)
        self.layer_coarse = LatticeField(p.layer_undulation_cell_m, n_layers, rng)
        self.layer_medium = LatticeField(p.layer_medium_cell_m, n_layers, rng)
        self.layer_patch = LatticeField(p.layer_patch_cell_m, n_layers, rng, order=2)
        self.region = LatticeField(p.region_cell_m, 3, rng)
        # rocks and roots share one point process: the first rocks_per_cell slots of a cell are
        # rocks, the others roots; their depth and signed, heavy-tailed strength (a few dominant
        # scatterers, many weak ones) replace the uniform attributes
        self.scatterers = CellPoints(p.scatterer_cell_m, p.rocks_per_cell + p.roots_per_cell, 2, rng)
        self.pipes = CellPoints(p.pipe_cell_m, 1, 5, rng)
        tab = self.scatterers.attr_table
        for slots, (z0, z1), amp in ((slice(0, p.rocks_per_cell), p.rock_depth_m, p.rock_amplitude),
                                     (slice(p.rocks_per_cell, None), p.root_depth_m, p.root_amplitude)):
            u = tab[:, slots, 1].copy()
            tab[:, slots, 0] = z0 + (z1 - z0) * tab[:, slots, 0]
            tab[:, slots, 1] = amp * np.sign(u - 0.5) * (-np.log(np.abs(2.0 * u - 1.0) + 1e-6)) * 0.5
        # depth patterns of the texture on a fine physical depth grid, unit RMS each
        self.depth_grid = np.arange(0.0, p.max_depth_m, p.depth_step_m)
        white = rng.standard_normal((p.texture_rank, self.depth_grid.size))
        basis = gaussian_filter1d(white, p.texture_depth_smoothing_m / p.depth_step_m, axis=1)
        basis /= np.sqrt((basis**2).mean(axis=1, keepdims=True))
        self.texture_basis = (basis * (p.texture_amplitude / np.sqrt(p.texture_rank))).astype(np.float32)
        self._layer_base = np.asarray(p.layer_depths_m, dtype=np.float64)
        self._layer_amp = np.asarray(p.layer_amplitudes, dtype=np.float32)
        self._layer_und = np.asarray(p.layer_undulation_m, dtype=np.float32)
        self._layer_med = np.asarray(p.layer_medium_m, dtype=np.float32)

    def regional(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(..., 3) multiplicative factors (texture, scatterers, layers), 1 +- region_variation."""
        f = _smooth_eval(self.region, x, y)
        return np.clip(1.0 + self.params.region_variation * f, 0.2, None)

    def texture_coefficients(self, x: np.ndarray, y: np.ndarray, regional: np.ndarray | None = None) -> np.ndarray:
        """(..., texture_rank) coefficients a_k at points; ``a @ texture_basis`` is r(z)."""
        a = self.texture(x, y)
        if regional is not None:
            a *= regional[..., :1]
        return a

    def reflectors(self, x: np.ndarray, y: np.ndarray, footprint: Footprint, regional: np.ndarray | None = None):
        """Discrete reflectors seen by channels at points x, y.

        ``x``, ``y`` are (P,) points or (N, C) channel footprints of N frames (then the slowly
        varying layer-depth fields are evaluated at three channels and interpolated across the
        array, which is exact to well under a millimetre at their >= 2.5 m scales).
        Returns three 1-D arrays: ``trace`` (index into the P = x.size points), ``depth`` (slant
        depth, m) and ``amp`` (amplitude, already weighted by the footprint): layers, rocks,
        roots, pipes. Scatterers outside every footprint are left out.
        """
        p = self.params
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if regional is None:
            regional = self.regional(x, y)
        regional = regional.reshape(-1, 3)
        n_l = self._layer_base.size
        depth_l = (self._layer_base + self._layer_und * _smooth_eval(self.layer_coarse, x, y)
                   + self._layer_med * _smooth_eval(self.layer_medium, x, y)).reshape(-1, n_l)
        pipes = self._pipes(x, y, footprint)
        x = x.ravel()
        y = y.ravel()
        n_p = x.size
        depth_l = np.maximum(depth_l, 0.03)
        amp_l = self._layer_amp * (1.0 + p.layer_patchiness * self.layer_patch(x, y)) * regional[:, 2:3]
        traces = [np.repeat(np.arange(n_p), n_l)]
        depths = [depth_l.astype(np.float32).ravel()]
        amps = [amp_l.astype(np.float32).ravel()]
        tr, h2, attr = self.scatterers.near(x, y, footprint.radius_m)
        z = attr[:, 0]
        traces.append(tr)
        depths.append(np.sqrt(z * z + h2).astype(np.float32))
        amps.append((attr[:, 1] * footprint.weight(h2, z) * regional[tr, 1]).astype(np.float32))
        traces.append(pipes[0])
        depths.append(pipes[1])
        amps.append(pipes[2])
        return np.concatenate(traces), np.concatenate(depths), np.concatenate(amps)

    def _pipes(self, x: np.ndarray, y: np.ndarray, footprint: Footprint):
        """Pipes: distance to a finite segment per coarse cell. For (N, C) footprints the cells are
        looked up once per frame at the array centre: every pipe that can reach a channel (half
        length + footprint radius + half the array) lies in the 3x3 cells around the centre."""
        p = self.params
        if x.ndim == 2:
            n, c = x.shape
            cx, cy = x.mean(axis=1), y.mean(axis=1)
            dx, dy, attr = self.pipes.cells(cx, cy)  # (N, 9): pipe centre minus array centre
            frame, cell = np.nonzero(attr[..., 0] < p.pipe_probability)
            trace = (frame[:, None] * c + np.arange(c)[None, :]).ravel()
            qx = ((x[frame] - cx[frame, None]) - dx[frame, cell][:, None]).ravel()
            qy = ((y[frame] - cy[frame, None]) - dy[frame, cell][:, None]).ravel()
            attr = np.repeat(attr[frame, cell], c, axis=0)
        else:
            dx, dy, attr = self.pipes.cells(x.ravel(), y.ravel())
            point, cell = np.nonzero(attr[..., 0] < p.pipe_probability)
            trace, qx, qy, attr = point, -dx[point, cell], -dy[point, cell], attr[point, cell]
        ang = np.pi * attr[:, 1]
        half = 0.5 * (p.pipe_length_m[0] + (p.pipe_length_m[1] - p.pipe_length_m[0]) * attr[:, 2])
        z = p.pipe_depth_m[0] + (p.pipe_depth_m[1] - p.pipe_depth_m[0]) * attr[:, 3]
        cs, sn = np.cos(ang), np.sin(ang)
        t = np.clip(qx * cs + qy * sn, -half, half)
        h2 = (qx - t * cs) ** 2 + (qy - t * sn) ** 2
        keep = h2 < footprint.radius_m ** 2
        sign = np.where(attr[keep, 4] < 0.5, -1.0, 1.0)
        amp = p.pipe_amplitude * sign * footprint.weight(h2[keep], z[keep])
        return trace[keep], np.sqrt(z[keep] ** 2 + h2[keep]).astype(np.float32), amp.astype(np.float32)


def _smooth_eval(field: LatticeField, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Evaluate a field that is smooth at the array scale: at 3 of the C channels, then quadratic
    interpolation across the channel index. (N, C) inputs only; anything else is evaluated fully."""
    if x.ndim != 2 or x.shape[1] < 5 or field.cell < 2.0:
        return field(x, y)
    n_c = x.shape[1]
    cols = [0, n_c // 2, n_c - 1]
    v = field(x[:, cols], y[:, cols])  # (N, 3, dim)
    t = np.arange(n_c) * (2.0 / (n_c - 1))
    lag = np.stack([(t - 1.0) * (t - 2.0) / 2.0, -t * (t - 2.0), t * (t - 1.0) / 2.0], axis=0).astype(np.float32)
    return np.einsum("kc,nkd->ncd", lag, v)
