"""The BEV world's scene built from a real HD map: ground materials, height and obstacles (thesis 4.3.2, 4.4.1).

``Scene`` (one per map and seed) holds the map layout, the terrain and the obstacles. The ground
is rasterised on demand for a rectangle (``Scene.region``) at ``cell_m``: a material raster
(asphalt with patches and cracks on road and intersection polygons, painted lines, and off the
road sidewalk / grass / dirt / low vegetation from world-anchored noise) and a height raster
(terrain + a curb step beside the road + per-material offset and roughness). Everything is a
function of world coordinates and the seed, so overlapping regions agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from src.geometry.polyline import arc_length
from src.maps.hd_map import HDMap
from src.maps.sd_map import resample_polyline
from src.sim.bev import materials as M
from src.sim.bev.layout import MapLayout, build_layout, distance_to, fill_polygons
from src.sim.bev.noise import Elevation, fractal_noise, value_noise
from src.sim.bev.obstacles import Obstacles, parked_cars, roadside_objects


@dataclass(frozen=True)
class SceneParams:
    cell_m: float = 0.1                     # ours: ground raster cell (paint is ~0.15 m wide)
    terrain_amplitude_m: float = 2.0        # ours: gentle rolling terrain (grades of ~2-3 %)
    curb_height_m: tuple[float, float] = (0.12, 0.15)   # ours: curb step along road borders
    sidewalk_width_m: tuple[float, float] = (1.5, 3.5)  # ours
    sidewalk_share: float = 0.55            # ours: share of road edge with a sidewalk (else verge)
    line_width_m: float = 0.2               # ours: lane lines are 0.12 (thin) to 0.3 m (thick) wide
    dash_m: tuple[float, float] = (3.0, 6.0)  # ours: urban dash / gap lengths
    patches_per_ha: float = 30.0            # ours: asphalt repairs
    cracks_per_ha: float = 60.0             # ours
    parked_cars_per_100m: float = 4.0       # ours: per road border
    lane_clear_m: float = 1.4               # ours: parked car box to any lane centreline (> ego half width + wander)
    trees_per_ha: float = 25.0              # ours: within band_m of the roads
    poles_per_ha: float = 8.0               # ours
    bushes_per_ha: float = 30.0             # ours
    buildings_per_ha: float = 6.0           # ours
    object_band_m: float = 35.0             # ours: objects up to this far from the road


@dataclass
class Region:
    """Ground rasters over a rectangle: rows = y, cols = x, cell (0, 0) corner at ``origin``."""

    origin: np.ndarray
    cell_m: float
    material: np.ndarray    # (H, W) uint8, materials.NAMES
    height: np.ndarray      # (H, W) float32, world z
    texture: np.ndarray     # (2, H, W) float16 in [-1, 1]: reflectivity texture, brightness texture
    tint: np.ndarray        # (H, W) float16 in [-1, 1]: slow colour drift

    def __post_init__(self) -> None:
        # the outermost cells are -inf: rays leaving the region pass under nothing (no return)
        self.height[[0, -1], :] = -np.inf
        self.height[:, [0, -1]] = -np.inf
        inner = self.height[1:-1, 1:-1]
        self.z_range = (float(inner.min()), float(inner.max())) if inner.size else (0.0, 0.0)
        self._flat = self.height.ravel()

    @property
    def shape(self) -> tuple[int, int]:
        return self.material.shape

    def index(self, x: np.ndarray, y: np.ndarray):
        c = np.floor((x - self.origin[0]) / self.cell_m).astype(np.int64)
        r = np.floor((y - self.origin[1]) / self.cell_m).astype(np.int64)
        h, w = self.material.shape
        ok = (c >= 0) & (c < w) & (r >= 0) & (r < h)
        return np.clip(r, 0, h - 1), np.clip(c, 0, w - 1), ok

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground z (nearest cell, so curbs stay sharp); -inf at and beyond the region's edge."""
        h, w = self.height.shape
        inv = 1.0 / self.cell_m
        c = np.clip((x - self.origin[0]) * inv, 0, w - 1).astype(np.intp)
        r = np.clip((y - self.origin[1]) * inv, 0, h - 1).astype(np.intp)
        return self._flat.take(r * w + c)

    def reflectivity_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r, c, _ = self.index(x, y)
        return M.ground_reflectivity(self.material[r, c], self.texture[0, r, c].astype(np.float64))

    def colour_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r, c, _ = self.index(x, y)
        return M.ground_colour(self.material[r, c], self.texture[1, r, c].astype(np.float64),
                               self.tint[r, c].astype(np.float64))


class Scene:
    def __init__(self, hd: HDMap, params: SceneParams = SceneParams(), seed: int = 0):
        self.hd, self.params, self.seed = hd, params, int(seed)
        rng = np.random.default_rng([self.seed, 1])
        self.layout: MapLayout = build_layout(hd)
        self.elevation = Elevation(self.seed, params.terrain_amplitude_m)
        self.curb_m = float(rng.uniform(*params.curb_height_m))
        ground = self.elevation
        cars = parked_cars(self.layout, ground, np.random.default_rng([self.seed, 2]), params.parked_cars_per_100m,
                           params.lane_clear_m)
        # off-road objects stand on the raised ground beside the curb
        raised = lambda x, y: ground(x, y) + self.curb_m
        rest = roadside_objects(self.layout, raised, np.random.default_rng([self.seed, 3]), params.trees_per_ha,
                                params.poles_per_ha, params.bushes_per_ha, params.buildings_per_ha,
                                params.object_band_m)
        self.obstacles: Obstacles = Obstacles.concat([cars, rest])
        self._repairs = self._draw_repairs(np.random.default_rng([self.seed, 4]))

    def _draw_repairs(self, rng):
        """Asphalt patches (rotated rectangles) and cracks (random walks), map-wide, kept on the road."""
        lo, hi = self.layout.lo, self.layout.hi
        area_ha = float(np.prod(hi - lo)) / 1e4
        patches, cracks = [], []
        centres = rng.uniform(lo, hi, (rng.poisson(self.params.patches_per_ha * area_ha), 2))
        for c in centres[self.layout.road_distance(centres) <= 0]:
            a, b, t = rng.uniform(0.5, 2.5), rng.uniform(0.4, 1.5), rng.uniform(0, np.pi)
            R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
            patches.append(np.array([[a, b], [-a, b], [-a, -b], [a, -b]]) @ R.T + c)
        centres = rng.uniform(lo, hi, (rng.poisson(self.params.cracks_per_ha * area_ha), 2))
        for c in centres[self.layout.road_distance(centres) <= 0]:
            steps = rng.integers(4, 16)
            head = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 0.5, steps))
            pts = c + np.cumsum(np.stack([np.cos(head), np.sin(head)], 1) * rng.uniform(0.2, 0.6, (steps, 1)), 0)
            cracks.append(np.concatenate([c[None], pts]))
        return patches, cracks

    # ---------------------------------------------------------------- ground rasters
    def region(self, lo: np.ndarray, hi: np.ndarray) -> Region:
        p = self.params
        cell = p.cell_m
        origin = np.floor(np.asarray(lo, float) / cell) * cell
        w, h = (np.ceil((np.asarray(hi, float) - origin) / cell).astype(int) + 1)
        noise = self._noise_fields(origin, cell, h, w)
        road = np.zeros((h, w), np.uint8)
        fill_polygons(road, self.layout.road_polygons + self.layout.intersection_polygons, origin, cell)
        road = road.astype(bool)
        material = np.full((h, w), M.GRASS, np.uint8)
        # off road: a band (sidewalk or verge) beside the road, then grass / dirt / low vegetation
        d = distance_to(road) * cell
        band_w = p.sidewalk_width_m[0] + (p.sidewalk_width_m[1] - p.sidewalk_width_m[0]) * (0.5 + 0.5 * noise["band"])
        has_sidewalk = noise["sidewalk"] > (2 * p.sidewalk_share - 1)
        terrain = noise["terrain"]
        material[terrain < -0.5] = M.DIRT
        material[terrain > 0.55] = M.VEGETATION
        verge = (d > 0) & (d <= band_w)
        material[verge & ~has_sidewalk & (terrain < 0.0)] = M.GRAVEL
        material[verge & ~has_sidewalk & (terrain >= 0.0)] = M.GRASS
        material[verge & has_sidewalk] = M.SIDEWALK
        # road: asphalt, patches, cracks, paint
        onroad = np.zeros((h, w), np.uint8)
        patches, cracks = self._repairs
        near = lambda q: np.all((q.max(0) >= origin) & (q.min(0) <= origin + np.array([w, h]) * cell))
        fill_polygons(onroad, [q for q in patches if near(q)], origin, cell, M.PATCH + 1)
        self._draw_lines(onroad, [q for q in cracks if near(q)], origin, cell, M.CRACK + 1, 1)
        lw = max(round(p.line_width_m / cell), 1)
        for line in self.layout.lines:
            if not near(line.points):
                continue
            self._draw_lines(onroad, self._dashes(line.points) if line.dashed else [line.points], origin, cell,
                             M.PAINT_WHITE + 1, lw)
        material[road] = np.where(onroad[road] > 0, onroad[road] - 1, M.ASPHALT)
        # height: terrain + curb step off the road + material offset + roughness
        z = noise["elevation"]
        z += np.where(road, np.float32(0.0), np.float32(self.curb_m))
        z += (M.HEIGHT_OFFSET[material] + M.HEIGHT_ROUGHNESS[material] * noise["rough"]).astype(np.float32)
        texture = np.stack([noise["refl"], noise["bright"]]).astype(np.float16)
        return Region(origin, cell, material, z.astype(np.float32), texture, noise["tint"].astype(np.float16))

    def _noise_fields(self, origin: np.ndarray, cell: float, h: int, w: int, factor: int = 4) -> dict:
        """The region's noise fields, evaluated every ``factor`` cells and upsampled bilinearly
        (their finest features are 0.3 m, a few cells)."""
        hc, wc = h // factor + 2, w // factor + 2
        step = cell * factor
        # cv2.resize puts output cell c at input coordinate (c + 0.5) / factor - 0.5, so input sample j
        # sits at world origin + (j + 0.5) step to land output cell centres on origin + (c + 0.5) cell
        X, Y = np.meshgrid(origin[0] + (np.arange(wc) + 0.5) * step, origin[1] + (np.arange(hc) + 0.5) * step)
        s = self.seed
        coarse = {
            "band": value_noise(X, Y, 40.0, s + 31),
            "sidewalk": value_noise(X, Y, 30.0, s + 37),
            "terrain": value_noise(X, Y, 10.0, s + 41) + 0.4 * value_noise(X, Y, 3.0, s + 43),
            "rough": value_noise(X, Y, 0.6, s + 47),
            "refl": 0.6 * fractal_noise(X, Y, 6.0, s + 11) + 0.4 * value_noise(X, Y, 0.5, s + 13),
            "bright": 0.6 * fractal_noise(X, Y, 8.0, s + 17) + 0.4 * value_noise(X, Y, 0.5, s + 19),
            "tint": value_noise(X, Y, 15.0, s + 23),
            "elevation": self.elevation(X, Y),
        }
        out = {}
        for k, v in coarse.items():
            up = cv2.resize(v.astype(np.float32), (wc * factor, hc * factor), interpolation=cv2.INTER_LINEAR)
            out[k] = up[:h, :w]
        return out

    def _dashes(self, poly: np.ndarray) -> list[np.ndarray]:
        dash, gap = self.params.dash_m
        pts = resample_polyline(poly, 0.25)
        s = arc_length(pts)
        on = (s % (dash + gap)) < dash
        out, start = [], None
        for i, flag in enumerate(on):
            if flag and start is None:
                start = i
            if (not flag or i == len(on) - 1) and start is not None:
                if i - start >= 1:
                    out.append(pts[start:i + 1])
                start = None
        return out

    @staticmethod
    def _draw_lines(mask, polys, origin, cell, value, thickness):
        shift = 2
        lines = [np.round((np.asarray(q) - origin) / cell * (1 << shift) - 0.5 * (1 << shift)).astype(np.int32)
                 for q in polys if len(q) >= 2]
        if lines:
            cv2.polylines(mask, lines, False, int(value), thickness=int(thickness), lineType=cv2.LINE_8, shift=shift)

    # ---------------------------------------------------------------- vehicle on the ground
    def ground_pose(self, x: float, y: float, yaw: float) -> np.ndarray:
        """4x4 world-from-vehicle: origin on the road surface, pitch and roll following the terrain."""
        z = float(self.elevation(np.array([x]), np.array([y]))[0])
        gx, gy = self.elevation.gradient(x, y)
        up = np.array([-gx, -gy, 1.0])
        up /= np.linalg.norm(up)
        fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        fwd -= up * (fwd @ up)
        fwd /= np.linalg.norm(fwd)
        left = np.cross(up, fwd)
        T = np.eye(4)
        T[:3, :3] = np.stack([fwd, left, up], axis=1)
        T[:3, 3] = (x, y, z)
        return T
