"""Occluding objects of the BEV world, drawn per map and seed (occlusion by vehicles; thesis 4.3.2, 4.4.2).

All objects are yaw-oriented boxes (the ray caster's one primitive): parked cars along the road
borders (kept clear of every lane centreline so the ego vehicle never drives through one), and off
the road trees (trunk + porous crown), poles, bushes and buildings. Each box has a lidar
reflectivity, an RGB albedo and a porosity (the chance a ray passes a tree crown).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.maps.sd_map import resample_polyline
from src.sim.bev.layout import MapLayout

CAR, BUILDING, TRUNK, CROWN, POLE, BUSH = range(6)
KIND_NAMES = ("car", "building", "trunk", "crown", "pole", "bush")

_CAR_COLOURS = np.array([[0.85, 0.85, 0.85], [0.08, 0.08, 0.09], [0.45, 0.46, 0.48], [0.60, 0.08, 0.07],
                         [0.10, 0.18, 0.45], [0.70, 0.70, 0.72], [0.20, 0.30, 0.20]])
_WALL_COLOURS = np.array([[0.75, 0.70, 0.62], [0.62, 0.35, 0.28], [0.80, 0.80, 0.78], [0.55, 0.55, 0.57]])


@dataclass
class Obstacles:
    center: np.ndarray      # (n, 3) world, box centre
    half: np.ndarray        # (n, 3) half extents along (box x, box y, z)
    yaw: np.ndarray         # (n,)
    kind: np.ndarray        # (n,) int, KIND_NAMES
    reflectivity: np.ndarray  # (n,)
    albedo: np.ndarray      # (n, 3)
    porosity: np.ndarray    # (n,)

    def __len__(self) -> int:
        return len(self.yaw)

    def near(self, xy: np.ndarray, radius: float) -> np.ndarray:
        return np.where(np.hypot(*(self.center[:, :2] - xy).T) <= radius + np.hypot(*self.half[:, :2].T))[0]

    def subset(self, idx: np.ndarray) -> Obstacles:
        return Obstacles(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @staticmethod
    def concat(parts: list[Obstacles]) -> Obstacles:
        return Obstacles(*(np.concatenate([getattr(p, f) for p in parts]) for f in Obstacles.__dataclass_fields__))

    def footprint(self, i: int) -> np.ndarray:
        """(4, 2) world corners of box ``i``."""
        c, s = np.cos(self.yaw[i]), np.sin(self.yaw[i])
        hx, hy = self.half[i, :2]
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return local @ np.array([[c, s], [-s, c]]) + self.center[i, :2]


def _boxes(rows: list[tuple]) -> Obstacles:
    if not rows:
        return Obstacles(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0),
                         np.zeros((0, 3)), np.zeros(0))
    c, h, yaw, kind, refl, rgb, por = zip(*rows)
    return Obstacles(np.array(c, float), np.array(h, float), np.array(yaw, float), np.array(kind, int),
                     np.array(refl, float), np.array(rgb, float), np.array(por, float))


def _corners_clear(layout: MapLayout, centre: np.ndarray, hx: float, hy: float, yaw: float, clear_m: float) -> bool:
    c, s = np.cos(yaw), np.sin(yaw)
    g = np.stack(np.meshgrid(np.linspace(-hx, hx, 3), np.linspace(-hy, hy, 3)), -1).reshape(-1, 2)
    pts = g @ np.array([[c, s], [-s, c]]) + centre
    return bool(np.all(layout.centre_tree.query(pts)[0] >= clear_m))


def parked_cars(layout: MapLayout, ground, rng: np.random.Generator, per_100m: float, lane_clear_m: float) -> Obstacles:
    """Cars ~4.5 x 1.8 x 1.5 m along road borders: in a parking strip where the road is wide enough,
    else half on the kerb, else none; never within ``lane_clear_m`` of a lane centreline."""
    rows = []
    for border in layout.borders:
        p = resample_polyline(border, 1.0)
        if len(p) < 6:
            continue
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        s = rng.uniform(0, 100.0 / max(per_100m, 1e-6))
        while s < arc[-1] - 3.0:
            k = int(np.searchsorted(arc, s))
            k = min(max(k, 1), len(p) - 1)
            t = p[k] - p[k - 1]
            t /= max(np.linalg.norm(t), 1e-9)
            n = np.array([-t[1], t[0]])
            if layout.road_distance(p[k] + 0.8 * n)[0] > 0:   # n points into the road
                n = -n
            hx, hy, hz = rng.uniform(2.1, 2.45), rng.uniform(0.85, 0.95), rng.uniform(0.7, 0.85)
            yaw = float(np.arctan2(t[1], t[0]) + rng.normal(0, 0.03) + (np.pi if rng.random() < 0.5 else 0.0))
            for off in (1.1, 0.35, -1.0):      # parking strip, half on the kerb, on the verge
                c = p[k] + off * n
                if _corners_clear(layout, c, hx, hy, yaw, lane_clear_m):
                    z = float(ground(c[:1], c[1:])[0]) + hz - 0.05
                    rgb = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))] * rng.uniform(0.9, 1.1)
                    rows.append(((c[0], c[1], z), (hx, hy, hz), yaw, CAR, rng.uniform(0.25, 0.5),
                                 np.clip(rgb, 0, 1), 0.0))
                    break
            s += 2 * hx + rng.exponential(100.0 / max(per_100m, 1e-6))
    return _boxes(rows)


def roadside_objects(layout: MapLayout, ground, rng: np.random.Generator, trees_per_ha: float, poles_per_ha: float,
                     bushes_per_ha: float, buildings_per_ha: float, band_m: float) -> Obstacles:
    """Trees, poles, bushes and buildings off the road, within ``band_m`` of it."""
    lo, hi = layout.lo - band_m, layout.hi + band_m
    area_ha = float(np.prod(hi - lo)) / 1e4
    rows, occupied = [], []

    def free(c, r):
        return all(np.hypot(*(c - q)) > r + rq for q, rq in occupied)

    # buildings first (largest), then the rest around them
    cand = rng.uniform(lo, hi, (rng.poisson(buildings_per_ha * area_ha), 2))
    dist = layout.road_distance(cand)
    for c, d in zip(cand, dist):
        hx, hy, hz = rng.uniform(4, 10), rng.uniform(4, 8), rng.uniform(3, 8)
        if not (6.0 + max(hx, hy) <= d <= band_m):
            continue
        j = layout.centre_tree.query(c)[1]
        yaw = float(np.arctan2(*layout.centre_dir[j][::-1]))
        if not free(c, np.hypot(hx, hy)) or np.min(layout.road_distance(_rect(c, hx, hy, yaw))) < 4.0:
            continue
        occupied.append((c, np.hypot(hx, hy)))
        z = float(ground(c[:1], c[1:])[0])
        rows.append(((c[0], c[1], z + hz - 0.3), (hx, hy, hz), yaw, BUILDING, rng.uniform(0.2, 0.45),
                     _WALL_COLOURS[rng.integers(len(_WALL_COLOURS))] * rng.uniform(0.85, 1.1), 0.0))
    for kind, per_ha, dmin, dmax in ((TRUNK, trees_per_ha, 1.5, band_m), (POLE, poles_per_ha, 0.5, 2.5),
                                     (BUSH, bushes_per_ha, 1.0, band_m)):
        cand = rng.uniform(lo, hi, (rng.poisson(per_ha * area_ha), 2))
        dist = layout.road_distance(cand)
        for c in cand[(dist >= dmin) & (dist <= dmax)]:
            if not free(c, 1.0):
                continue
            z = float(ground(c[:1], c[1:])[0])
            yaw = rng.uniform(0, np.pi)
            if kind == TRUNK:
                r, h, crown = rng.uniform(0.12, 0.25), rng.uniform(1.8, 3.5), rng.uniform(1.2, 3.0)
                rows.append(((c[0], c[1], z + h / 2), (r, r, h / 2 + 0.1), yaw, TRUNK, 0.3, (0.30, 0.22, 0.15), 0.0))
                rows.append(((c[0], c[1], z + h + crown * 0.8), (crown, crown, crown * 0.8), yaw, CROWN,
                             rng.uniform(0.4, 0.6), np.array([0.14, 0.33, 0.10]) * rng.uniform(0.8, 1.2), 0.35))
                occupied.append((c, crown))
            elif kind == POLE:
                h = rng.uniform(3.0, 8.0)
                rows.append(((c[0], c[1], z + h / 2), (0.08, 0.08, h / 2), yaw, POLE, 0.45, (0.55, 0.55, 0.55), 0.0))
                occupied.append((c, 0.3))
            else:
                sx, sy, sz = rng.uniform(0.5, 1.5), rng.uniform(0.5, 1.5), rng.uniform(0.3, 0.8)
                rows.append(((c[0], c[1], z + sz), (sx, sy, sz), yaw, BUSH, 0.5,
                             np.array([0.16, 0.32, 0.12]) * rng.uniform(0.8, 1.2), 0.15))
                occupied.append((c, max(sx, sy)))
    return _boxes(rows)


def _rect(c: np.ndarray, hx: float, hy: float, yaw: float) -> np.ndarray:
    cy, sy = np.cos(yaw), np.sin(yaw)
    g = np.stack(np.meshgrid(np.linspace(-hx, hx, 5), np.linspace(-hy, hy, 5)), -1).reshape(-1, 2)
    return g @ np.array([[cy, sy], [-sy, cy]]) + c
