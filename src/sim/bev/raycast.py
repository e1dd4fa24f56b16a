"""Ray casting against the BEV world's ground raster and obstacle boxes (thesis 4.3.2, occlusion).

``cast(region, obstacles, origin, d, t_min, t_max, rng)`` returns per ray the first hit distance
(inf for none), the obstacle hit (-1 = ground) and the hit surface's normal. The ground is found by
marching each ray at geometrically spaced distances, restricted to where its height can meet the
region's height range, to the first sample below the ground, then bisecting; boxes are intersected
by the slab method, only for rays inside each box's azimuth sector. Porous boxes (tree crowns,
bushes) let a ray through with their porosity.
"""

from __future__ import annotations

import numpy as np

from src.geometry.raycast import azimuth_sector, ray_box
from src.sim.bev.obstacles import Obstacles
from src.sim.bev.scene import Region


def ground_hits(region: Region, origin: np.ndarray, d: np.ndarray, t_min: float, t_max: float, samples: int = 32,
                bisections: int = 10) -> np.ndarray:
    t = np.full(len(d), np.inf)
    zmin, zmax = region.z_range
    dz = d[:, 2]
    cand = np.where(dz < -1e-4)[0]    # terrain is gentle: rising rays leave it
    if len(cand) == 0:
        return t
    dc = d[cand]
    lo = np.clip((origin[2] - zmax) / -dc[:, 2], t_min, t_max)
    hi = np.clip((origin[2] - zmin) / -dc[:, 2], t_min, t_max)
    frac = np.geomspace(1.0, 2.0, samples) - 1.0    # denser near the start of the interval
    a = np.full(len(cand), np.nan)
    b = np.full(len(cand), np.nan)
    active = np.arange(len(cand))
    prev = lo.copy()
    for k in range(samples):
        tk = lo[active] + frac[k] * (hi[active] - lo[active])
        p = origin + tk[:, None] * dc[active]
        below = p[:, 2] <= region.height_at(p[:, 0], p[:, 1])
        hit = active[below]
        a[hit], b[hit] = prev[hit], tk[below]
        prev[active] = tk
        active = active[~below]
        if len(active) == 0:
            break
    ok = np.where(~np.isnan(a))[0]
    aa, bb, dd = a[ok], b[ok], dc[ok]
    for _ in range(bisections):
        m = 0.5 * (aa + bb)
        p = origin + m[:, None] * dd
        above = p[:, 2] > region.height_at(p[:, 0], p[:, 1])
        aa = np.where(above, m, aa)
        bb = np.where(above, bb, m)
    t[cand[ok]] = 0.5 * (aa + bb)
    return t


def cast(region: Region, obstacles: Obstacles, origin: np.ndarray, d: np.ndarray, t_min: float, t_max: float,
         rng: np.random.Generator):
    """First hits of rays ``origin + t d`` (world, d unit): (t, obstacle index or -1, normal (n, 3))."""
    origin = np.asarray(origin, float)
    t = ground_hits(region, origin, d, t_min, t_max)
    which = np.full(len(d), -1, np.int64)
    normal = np.zeros((len(d), 3))
    normal[:, 2] = 1.0
    az = np.arctan2(d[:, 1], d[:, 0])
    slope = d[:, 2] / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    order = np.argsort(az)
    az_sorted = az[order]
    # per box: skip those outside the rendered ground (rays there return nothing anyway)
    cand = obstacles.near(origin[:2], t_max)
    c_all, h_all = obstacles.center[cand], obstacles.half[cand]
    radius = np.hypot(h_all[:, 0], h_all[:, 1])
    lo = region.origin
    hi = region.origin + np.array(region.shape[::-1]) * region.cell_m
    inside = np.all((c_all[:, :2] + radius[:, None] >= lo) & (c_all[:, :2] - radius[:, None] <= hi), axis=1)
    rel = c_all[:, :2] - origin[:2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    centre_az = np.arctan2(rel[:, 1], rel[:, 0])
    half_az = np.where(dist <= radius + 0.3, np.pi, np.arcsin(np.minimum(radius / np.maximum(dist, 1e-9), 1.0)) + 0.01)
    near_edge = np.maximum(dist - radius - 0.5, 0.0)
    top = c_all[:, 2] + h_all[:, 2]
    for j in np.flatnonzero(inside):
        i = cand[j]
        c, half = c_all[j], h_all[j]
        idx = order[azimuth_sector(az_sorted, float(centre_az[j]), float(half_az[j]))]
        # rays already stopped before the box can start, or rising and already above its top there
        above = (slope[idx] >= 0) & (origin[2] + near_edge[j] * slope[idx] > top[j])
        idx = idx[(t[idx] > near_edge[j]) & ~above]
        if len(idx) == 0:
            continue
        tb, axis, sign, rot = ray_box(origin, d[idx], c, half, float(obstacles.yaw[i]))
        if obstacles.porosity[i] > 0:
            tb[rng.random(len(idx)) < obstacles.porosity[i]] = np.inf
        closer = tb < t[idx]
        if closer.any():
            sel = idx[closer]
            t[sel] = tb[closer]
            which[sel] = i
            nl = np.zeros((int(closer.sum()), 3))
            nl[np.arange(len(nl)), axis[closer]] = sign[closer]
            normal[sel] = nl @ rot        # box -> world
    far = t > t_max
    t[far] = np.inf
    which[far] = -1
    return t, which, normal
