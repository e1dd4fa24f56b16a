"""Procedural road scenes for the lidar world: terrain, road, shoulders, curbs, markings, objects (thesis 3.3.2, 3.4.2).

A scene is a road along world +x with a gently curving centreline ``y = c(x)``, longitudinal grade
and terrain undulation. Three kinds, drawn per scene: ``rural`` (unmarked asphalt, gravel
shoulders, ditches, grass, trees), ``rural_marked`` (the same with edge and centre lines) and
``suburban`` (curbs, grass verge, sidewalks, lawns, buildings, parked cars). The ground is a
height field ``height(x, y)`` with a surface class ``surface(x, y)``; objects are primitives
(spheres, vertical cylinders, boxes) the ray caster intersects. Surface and object classes use
SemanticKITTI ids so one road mapping ({40 road, 44 parking, 60 lane-marking}) serves both the
synthetic and the real data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# SemanticKITTI class ids used by the world
UNLABELED, CAR, ROAD, SIDEWALK, OTHER_GROUND, BUILDING, LANE_MARKING = 0, 10, 40, 48, 49, 50, 60
VEGETATION, TRUNK, TERRAIN, POLE = 70, 71, 72, 80

SCENE_KINDS = ("rural", "rural_marked", "suburban")


@dataclass(frozen=True)
class SceneParams:
    road_width_m: tuple[float, float] = (5.5, 7.5)         # ours: two-lane rural/suburban roads
    shoulder_m: tuple[float, float] = (0.3, 1.5)           # ours: gravel shoulder width (rural)
    ditch_depth_m: tuple[float, float] = (0.1, 0.6)        # ours
    ditch_width_m: tuple[float, float] = (1.5, 3.5)        # ours
    curb_height_m: tuple[float, float] = (0.10, 0.17)      # ours: suburban curbs
    verge_m: tuple[float, float] = (0.0, 2.0)              # ours: grass strip between curb and sidewalk
    sidewalk_m: tuple[float, float] = (1.2, 2.2)           # ours
    grade: float = 0.06                                    # ours: max |longitudinal slope|
    crown: float = 0.02                                    # ours: road cross-slope from the centre
    undulation_m: tuple[float, float] = (0.2, 1.5)         # ours: terrain relief amplitude beside the road
    curve_amplitude_m: tuple[float, float] = (0.0, 25.0)   # ours: lateral sway of the centreline
    curve_wavelength_m: tuple[float, float] = (150.0, 400.0)  # ours
    grass_height_m: tuple[float, float] = (0.05, 0.30)     # ours: grass roughness (per scene)
    asphalt_reflectivity: tuple[float, float] = (0.10, 0.22)  # ours: old/new asphalt, patches
    trees_per_100m: tuple[float, float] = (4.0, 30.0)      # ours: per side (rural); suburban uses a third
    cars: tuple[int, int] = (0, 8)                         # ours: parked/other vehicles per scene
    buildings_per_100m: tuple[float, float] = (2.0, 6.0)   # ours: per side (suburban)
    extent_m: float = 130.0                                # scene half-length around the sensor


@dataclass
class Primitive:
    kind: str            # "sphere" | "cylinder" | "box"
    label: int
    reflectivity: float
    center: np.ndarray   # (3,) world; box: centre; cylinder: base centre
    size: np.ndarray     # sphere (r,), cylinder (r, h), box (half lengths lx, ly, lz)
    yaw: float = 0.0     # box heading
    porosity: float = 0.0  # probability a ray passes through (foliage)


@dataclass
class Scene:
    kind: str
    width: float
    shoulder: float
    ditch_depth: float
    ditch_width: float
    curb: float
    verge: float
    sidewalk: float
    grade: float
    crown: float
    undulation: float
    curve_amp: float
    curve_wl: float
    curve_phase: float
    grass_height: float
    asphalt_refl: float
    terrain_phase: np.ndarray
    objects: list[Primitive] = field(default_factory=list)

    # --- geometry -------------------------------------------------------------------------------
    def centre(self, x: np.ndarray) -> np.ndarray:
        return self.curve_amp * np.sin(2 * np.pi * x / self.curve_wl + self.curve_phase)

    def heading(self, x: float) -> float:
        slope = self.curve_amp * 2 * np.pi / self.curve_wl * np.cos(2 * np.pi * x / self.curve_wl + self.curve_phase)
        return float(np.arctan(slope))

    def _terrain(self, x, y):
        p = self.terrain_phase
        return self.undulation * (0.6 * np.sin(x / 37.0 + p[0]) * np.cos(y / 29.0 + p[1])
                                  + 0.4 * np.sin(x / 13.0 + y / 17.0 + p[2]))

    def road_height(self, x):
        """Height of the road centre: grade plus the terrain along the centreline (smoothed)."""
        return self.grade * x + 0.5 * self.undulation * np.sin(x / 53.0 + self.terrain_phase[3])

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        u = np.abs(y - self.centre(x))
        half = self.width / 2
        base = self.road_height(x)
        z = base - self.crown * np.minimum(u, half)
        edge = base - self.crown * half
        if self.kind == "suburban":
            walk_end = half + self.verge + self.sidewalk
            step = self.curb * np.clip((u - half) / 0.03, 0.0, 1.0)        # a 3 cm wide curb face
            blend = np.clip((u - walk_end) / 6.0, 0.0, 1.0)                 # lawns follow the terrain
            off = edge + step + blend * 0.5 * self._terrain(x, y)
        else:
            s_end = half + self.shoulder
            ditch = np.clip((u - s_end) / self.ditch_width, 0.0, 1.0)
            dip = -self.ditch_depth * np.sin(np.pi * np.minimum(ditch * 2, 1.0)) * (ditch < 0.5)
            blend = np.clip((u - s_end - self.ditch_width / 2) / 8.0, 0.0, 1.0)
            off = edge - 0.02 * (u > half) + dip + blend * (self._terrain(x, y) - 0.0)
        return np.where(u <= half, z, off)

    def surface(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """SemanticKITTI class of the ground at (x, y)."""
        v = y - self.centre(x)
        u = np.abs(v)
        half = self.width / 2
        out = np.full(u.shape, TERRAIN, dtype=np.uint16)
        out[u <= half] = ROAD
        if self.kind in ("rural_marked", "suburban"):
            edge_line = (u > half - 0.35) & (u < half - 0.2)
            dash = (np.abs(v) < 0.075) & (np.mod(x, 12.0) < 3.0)
            out[(edge_line & (self.kind == "rural_marked")) | dash] = LANE_MARKING
        if self.kind == "suburban":
            walk0 = half + self.verge
            out[(u > half) & (u <= half + 0.15)] = SIDEWALK          # curb top counts as sidewalk (SemanticKITTI)
            out[(u > walk0) & (u <= walk0 + self.sidewalk)] = SIDEWALK
        else:
            out[(u > half) & (u <= half + self.shoulder)] = OTHER_GROUND
        return out

    def reflectivity(self, cls: np.ndarray, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Surface reflectivity in [0, 1] (NIR at 905 nm): dark asphalt, bright paint and vegetation."""
        patch = 0.5 + 0.5 * np.sin(x / 7.0 + self.terrain_phase[4]) * np.sin(y / 5.0 + self.terrain_phase[5])
        refl = np.empty(cls.shape, dtype=np.float64)
        table = {ROAD: (self.asphalt_refl, 0.03), LANE_MARKING: (0.65, 0.08), OTHER_GROUND: (0.30, 0.08),
                 SIDEWALK: (0.42, 0.06), TERRAIN: (0.42, 0.12)}
        for c, (mean, std) in table.items():
            m = cls == c
            refl[m] = mean + std * (patch[m] - 0.5) * 2 + rng.normal(0.0, std / 2, m.sum())
        return np.clip(refl, 0.02, 1.0)

    def roughness(self, cls: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Per-return height above the smooth ground at which the ray stops (grass tips, gravel)."""
        r = rng.normal(0.0, 0.004, cls.shape)
        grass = cls == TERRAIN
        r[grass] = rng.uniform(0.0, self.grass_height, grass.sum())
        gravel = cls == OTHER_GROUND
        r[gravel] = rng.uniform(0.0, 0.08, gravel.sum())
        return r


def _u(rng, lohi):
    return float(rng.uniform(*lohi))


def draw_scene(p: SceneParams, rng: np.random.Generator, kind: str | None = None) -> Scene:
    """A random scene of ``kind`` (drawn uniformly from SCENE_KINDS when None) around x = 0."""
    kind = kind or SCENE_KINDS[rng.integers(len(SCENE_KINDS))]
    if kind not in SCENE_KINDS:
        raise ValueError(f"scene kind {kind!r}, expected one of {SCENE_KINDS}")
    s = Scene(kind=kind, width=_u(rng, p.road_width_m), shoulder=_u(rng, p.shoulder_m),
              ditch_depth=_u(rng, p.ditch_depth_m), ditch_width=_u(rng, p.ditch_width_m),
              curb=_u(rng, p.curb_height_m), verge=_u(rng, p.verge_m), sidewalk=_u(rng, p.sidewalk_m),
              grade=float(rng.uniform(-p.grade, p.grade)), crown=p.crown, undulation=_u(rng, p.undulation_m),
              curve_amp=_u(rng, p.curve_amplitude_m), curve_wl=_u(rng, p.curve_wavelength_m),
              curve_phase=float(rng.uniform(0, 2 * np.pi)), grass_height=_u(rng, p.grass_height_m),
              asphalt_refl=_u(rng, p.asphalt_reflectivity), terrain_phase=rng.uniform(0, 2 * np.pi, 6))
    s.objects = _draw_objects(s, p, rng)
    return s


def _ground_point(s: Scene, x: float, v: float) -> np.ndarray:
    y = float(s.centre(np.array(x))) + v
    return np.array([x, y, float(s.height(np.array(x), np.array(y)))])


def _draw_objects(s: Scene, p: SceneParams, rng: np.random.Generator) -> list[Primitive]:
    objs: list[Primitive] = []
    L = p.extent_m
    half = s.width / 2
    margin = half + (s.verge + s.sidewalk + 1.0 if s.kind == "suburban" else s.shoulder + s.ditch_width + 0.5)
    density = _u(rng, p.trees_per_100m) * (0.35 if s.kind == "suburban" else 1.0)
    for side in (-1, 1):
        for _ in range(rng.poisson(density * 2 * L / 100)):
            base = _ground_point(s, rng.uniform(-L, L), side * (margin + rng.exponential(6.0)))
            trunk_r, trunk_h, crown_r = rng.uniform(0.12, 0.4), rng.uniform(1.5, 4.0), rng.uniform(1.5, 4.0)
            objs.append(Primitive("cylinder", TRUNK, rng.uniform(0.15, 0.3), base, np.array([trunk_r, trunk_h + crown_r])))
            objs.append(Primitive("sphere", VEGETATION, rng.uniform(0.3, 0.55), base + [0, 0, trunk_h + crown_r],
                                  np.array([crown_r]), porosity=0.35))
        for _ in range(rng.poisson(density * L / 100)):   # bushes
            r = rng.uniform(0.4, 1.2)
            base = _ground_point(s, rng.uniform(-L, L), side * (margin + rng.exponential(4.0)))
            objs.append(Primitive("sphere", VEGETATION, rng.uniform(0.3, 0.55), base + [0, 0, 0.6 * r], np.array([r]), porosity=0.2))
        if s.kind == "suburban":
            for _ in range(rng.poisson(_u(rng, p.buildings_per_100m) * 2 * L / 100)):
                lx, ly, lz = rng.uniform(4, 8), rng.uniform(4, 7), rng.uniform(1.5, 4.5)
                x = rng.uniform(-L, L)
                base = _ground_point(s, x, side * (margin + rng.uniform(5, 15) + ly))
                objs.append(Primitive("box", BUILDING, rng.uniform(0.2, 0.5), base + [0, 0, lz - 0.2],
                                      np.array([lx, ly, lz]), yaw=s.heading(x) + rng.normal(0, 0.05)))
            for _ in range(rng.poisson(2 * L / 40)):   # street lights / sign poles
                base = _ground_point(s, rng.uniform(-L, L), side * (half + s.verge / 2 + 0.3))
                objs.append(Primitive("cylinder", POLE, rng.uniform(0.2, 0.6), base, np.array([0.1, rng.uniform(3, 8)])))
    for _ in range(rng.integers(p.cars[0], p.cars[1] + 1)):
        x = rng.uniform(-L / 2, L / 2)
        if abs(x) < 8:
            continue
        side = rng.choice([-1, 1])
        v = side * (half - 1.1) if s.kind == "suburban" or rng.random() < 0.5 else side * rng.uniform(0.5, half - 1.0)
        base = _ground_point(s, x, v)
        lz = rng.uniform(0.65, 0.9)
        objs.append(Primitive("box", CAR, rng.uniform(0.1, 0.8), base + [0, 0, 0.25 + lz],
                              np.array([rng.uniform(2.0, 2.6), rng.uniform(0.85, 1.0), lz]),
                              yaw=s.heading(x) + rng.normal(0, 0.03)))
    return objs
