"""Ray casting against a scene's height field and primitives (thesis 3.3.2).

``cast`` returns, for each ray, the first hit distance (inf for none), its SemanticKITTI class,
reflectivity and the cosine of the incidence angle. The ground is found by marching the ray at
geometrically spaced distances to the first sign change of ``ray_z - height`` and bisecting;
primitives are intersected analytically. Foliage is porous: a ray passes a crown with its
porosity, so trees give the scattered, rough returns they give a real lidar.
"""

from __future__ import annotations

import numpy as np

from src.geometry.raycast import azimuth_sector, ray_box
from src.sim.lidar.scene import UNLABELED, Primitive, Scene


def _ground(scene: Scene, origin: np.ndarray, d: np.ndarray, t_min: float, t_max: float, samples: int = 48,
            bisections: int = 12) -> np.ndarray:
    t = np.full(len(d), np.inf)
    cand = np.where(d[:, 2] < 0.05)[0]           # rays that can meet the ground within range
    dc = d[cand]
    ts = np.geomspace(t_min, t_max, samples)
    lo = np.full(len(cand), np.nan)
    hi = np.full(len(cand), np.nan)
    active = np.arange(len(cand))             # rays still above the ground at the last sample
    p = origin + ts[0] * dc
    prev_g = p[:, 2] - scene.height(p[:, 0], p[:, 1])
    for k in range(1, samples):
        p = origin + ts[k] * dc[active]
        g = p[:, 2] - scene.height(p[:, 0], p[:, 1])
        crossed = (prev_g > 0) & (g <= 0)
        lo[active[crossed]], hi[active[crossed]] = ts[k - 1], ts[k]
        keep = ~crossed & (g > 0)
        active, prev_g = active[keep], g[keep]
        if len(active) == 0:
            break
    ok = ~np.isnan(lo)
    a, b, dd = lo[ok], hi[ok], dc[ok]
    for _ in range(bisections):
        m = 0.5 * (a + b)
        p = origin + m[:, None] * dd
        above = p[:, 2] - scene.height(p[:, 0], p[:, 1]) > 0
        a = np.where(above, m, a)
        b = np.where(above, b, m)
    t[cand[ok]] = 0.5 * (a + b)
    return t


def _sphere(o, d, c, r):
    oc = o - c
    b = d @ oc
    disc = b * b - (oc @ oc - r * r)
    t = np.full(len(d), np.inf)
    m = disc >= 0
    t0 = -b[m] - np.sqrt(disc[m])
    t[m] = np.where(t0 > 0, t0, np.inf)
    return t


def _cylinder(o, d, base, r, h):
    ox, oy = o[0] - base[0], o[1] - base[1]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (d[:, 0] * ox + d[:, 1] * oy)
    c = ox * ox + oy * oy - r * r
    disc = b * b - 4 * a * c
    t = np.full(len(d), np.inf)
    m = (disc >= 0) & (a > 1e-12)
    t0 = (-b[m] - np.sqrt(disc[m])) / (2 * a[m])
    z = o[2] + t0 * d[m, 2]
    t[m] = np.where((t0 > 0) & (z >= base[2] - 0.5) & (z <= base[2] + h), t0, np.inf)
    return t


def _primitive(o, d, prim: Primitive):
    if prim.kind == "sphere":
        return _sphere(o, d, prim.center, prim.size[0])
    if prim.kind == "cylinder":
        return _cylinder(o, d, prim.center, prim.size[0], prim.size[1])
    return ray_box(o, d, prim.center, prim.size, prim.yaw)[0]


def cast(scene: Scene, origin: np.ndarray, d: np.ndarray, t_min: float, t_max: float, rng: np.random.Generator):
    """First hits of rays ``origin + t d`` (world frame): (t, class, reflectivity, cos incidence)."""
    t = _ground(scene, origin, d, t_min, t_max)
    label = np.full(len(d), UNLABELED, dtype=np.uint16)
    hit_ground = np.isfinite(t)
    p = origin + np.where(hit_ground, t, 0.0)[:, None] * d
    label[hit_ground] = scene.surface(p[hit_ground, 0], p[hit_ground, 1])
    refl = np.zeros(len(d))
    refl[hit_ground] = scene.reflectivity(label[hit_ground], p[hit_ground, 0], p[hit_ground, 1], rng)
    cos_inc = np.abs(d[:, 2]).copy()
    # grass tips and gravel stop the ray above the smooth ground
    rough = np.zeros(len(d))
    rough[hit_ground] = scene.roughness(label[hit_ground], rng)
    t = np.where(hit_ground, t - np.minimum(rough / np.maximum(-d[:, 2], 0.02), 2.0), t)

    # only rays within a primitive's azimuth sector are tested (rays sorted by azimuth once)
    az = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(az)
    az_sorted = az[order]
    for prim in scene.objects:
        rel = prim.center[:2] - origin[:2]
        dist = float(np.hypot(*rel))
        if dist > t_max + 10:
            continue
        radius = float(np.hypot(*prim.size[:2])) if prim.kind == "box" else float(prim.size[0])
        half = np.pi if dist <= radius + 0.5 else np.arcsin(min((radius + 0.3) / dist, 1.0)) + 0.01
        idx = order[azimuth_sector(az_sorted, float(np.arctan2(rel[1], rel[0])), half)]
        if len(idx) == 0:
            continue
        tp = _primitive(origin, d[idx], prim)
        if prim.porosity > 0:
            tp[rng.random(len(idx)) < prim.porosity] = np.inf
        closer = tp < t[idx]
        if closer.any():
            sel = idx[closer]
            t[sel] = tp[closer]
            label[sel] = prim.label
            refl[sel] = np.clip(prim.reflectivity + rng.normal(0, 0.05, len(sel)), 0.02, 1.0)
            cos_inc[sel] = rng.uniform(0.4, 1.0, len(sel))
    t[t > t_max] = np.inf
    label[~np.isfinite(t)] = UNLABELED
    return t, label, refl, cos_inc
