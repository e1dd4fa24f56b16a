"""Vehicle drives along the HD map's lanes for the BEV world (thesis 4.4.1 dataset).

Like the thesis's sequences, each drive is centred on an intersection traversal: it starts
``before_s`` seconds (plus the lidar accumulation time) before the intersection entrance and ends
``after_s`` seconds after the exit, following routing predecessors / successors with random
choices (so turns are driven). Maps without intersections get drives along random lane chains.
The car holds the lane centre with a small smooth lateral wander at a speed of 5-15 m/s.
``Drive.poses`` samples it at the scan times; ``frame_times`` picks the frames, twice as dense
near intersections so that class is well represented.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.geometry.polyline import arc_length
from src.maps.hd_map import HDMap
from src.maps.sd_map import resample_polyline


@dataclass(frozen=True)
class DriveParams:
    speed_mps: tuple[float, float] = (5.0, 15.0)   # ours: urban driving speeds
    before_s: float = 10.0                         # thesis 4.4.1: sequences begin 10 s before the intersection
    after_s: float = 5.0                           # thesis 4.4.1: and end 5 s after the exit
    free_drive_s: tuple[float, float] = (12.0, 20.0)  # ours: drives on maps without intersections
    wander_m: float = 0.2                          # ours: lateral wander amplitude about the lane centre
    wander_length_m: float = 40.0                  # ours
    speed_variation: float = 0.1                   # ours: slow relative speed change
    intersection_slowdown: float = 0.7             # ours: speed factor inside intersections


@dataclass
class Drive:
    path: np.ndarray          # (K, 2) centreline of the lane chain, 0.5 m spacing
    s: np.ndarray             # (K,) arc length
    inside: np.ndarray        # (K,) bool: point lies on an intersection lane
    speed: float
    lanes: list[int]
    seed: int

    def cropped(self, s0: float, s1: float) -> Drive:
        """The part of the drive between arc lengths s0 and s1 (clipped to the drive)."""
        keep = (self.s >= max(s0, 0.0) - 1e-9) & (self.s <= s1 + 1e-9)
        if keep.sum() < 2:
            return self
        return Drive(self.path[keep], self.s[keep] - self.s[keep][0], self.inside[keep], self.speed, self.lanes,
                     self.seed)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def position_at(self, s: np.ndarray, wander: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(s, 0, self.length)
        x, y = np.interp(s, self.s, self.path[:, 0]), np.interp(s, self.s, self.path[:, 1])
        tan = np.gradient(self.path, axis=0)
        tx, ty = np.interp(s, self.s, tan[:, 0]), np.interp(s, self.s, tan[:, 1])
        yaw = np.arctan2(ty, tx)
        return np.stack([x - np.sin(yaw) * wander, y + np.cos(yaw) * wander], 1), yaw

    def times(self, params: DriveParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Scan times and arc lengths: integrate the speed profile (slower in intersections)."""
        rng = np.random.default_rng([self.seed, 21])
        ph = rng.uniform(0, 2 * np.pi, 2)
        s, out_t, out_s, t = 0.0, [], [], 0.0
        while s <= self.length:
            out_t.append(t)
            out_s.append(s)
            inside = bool(self.inside[min(np.searchsorted(self.s, s), len(self.s) - 1)])
            v = self.speed * (1 + params.speed_variation * np.sin(0.2 * t + ph[0]))
            v *= params.intersection_slowdown if inside else 1.0
            s += v * dt
            t += dt
        return np.array(out_t), np.array(out_s)

    def poses(self, params: DriveParams, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(times, arc lengths, xy (n, 2), yaw (n,)) at the scan times."""
        t, s = self.times(params, dt)
        rng = np.random.default_rng([self.seed, 22])
        k = 2 * np.pi / params.wander_length_m * rng.uniform(0.6, 1.4, 2)
        ph = rng.uniform(0, 2 * np.pi, 2)
        wander = params.wander_m * (0.7 * np.sin(k[0] * s + ph[0]) + 0.3 * np.sin(k[1] * s + ph[1]))
        xy, yaw = self.position_at(s, wander)
        return t, s, xy, yaw

    def near_intersection(self, s: np.ndarray, within_m: float) -> np.ndarray:
        si = self.s[self.inside]
        if len(si) == 0:
            return np.zeros(len(s), bool)
        return np.min(np.abs(np.asarray(s)[:, None] - si[None, :]), axis=1) <= within_m


def frame_indices(times: np.ndarray, near: np.ndarray, first_s: float, every_s: float) -> list[int]:
    """Scan indices that become frames: from ``first_s`` on, every ``every_s`` (half that near intersections)."""
    out, last = [], -np.inf
    for i, (t, n) in enumerate(zip(times, near)):
        if t + 1e-9 < first_s:
            continue
        if t - last + 1e-9 >= (0.5 * every_s if n else every_s):
            out.append(i)
            last = t
    return out


def _chain(hd: HDMap, start: int, length_m: float, forward: bool, rng: np.random.Generator) -> list[int]:
    """Lanes from ``start`` (exclusive) for at least ``length_m`` following successors (or predecessors)."""
    out, total, cur = [], 0.0, start
    while total < length_m:
        nxt = hd.lanes[cur].successors if forward else hd.lanes[cur].predecessors
        nxt = [n for n in nxt if n not in out and n != start]
        if not nxt:
            break
        cur = int(nxt[rng.integers(len(nxt))])
        out.append(cur)
        total += hd.lanes[cur].length
    return out if forward else out[::-1]


def _assemble(hd: HDMap, lanes: list[int], speed: float, seed: int) -> Drive:
    pts, inside = [], []
    for k in lanes:
        c = resample_polyline(hd.lanes[k].centerline(), 0.5)
        if pts and np.linalg.norm(c[0] - pts[-1][-1]) < 0.25:
            c = c[1:]
        pts.append(c)
        inside.append(np.full(len(c), hd.lanes[k].in_intersection))
    path, inside = np.concatenate(pts), np.concatenate(inside)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-3])
    path, inside = path[keep], inside[keep]
    s = arc_length(path)
    return Drive(path, s, inside, speed, lanes, seed)


def plan_drives(hd: HDMap, n: int, params: DriveParams, accumulate_s: float, seed: int) -> list[Drive]:
    """``n`` drives on the map, each through an intersection when the map has any."""
    rng = np.random.default_rng([seed, 20])
    through = [k for k, ln in hd.lanes.items() if ln.in_intersection and ln.successors and ln.predecessors]
    drivable = [k for k, ln in hd.lanes.items() if not ln.in_intersection] or list(hd.lanes)
    drives = []
    for i in range(n):
        speed = float(rng.uniform(*params.speed_mps))
        # maps end and chains break: of a few random starts keep the first long enough, else the longest
        best = None
        for _ in range(8):
            d = _one_drive(hd, through, drivable, speed, params, accumulate_s, rng)
            if best is None or d.length > best.length:
                best = d
            if d.length >= speed * (accumulate_s + params.before_s + params.after_s) * 0.9:
                break
        drives.append(best)
    return drives


def _one_drive(hd: HDMap, through: list[int], drivable: list[int], speed: float, params: DriveParams,
               accumulate_s: float, rng: np.random.Generator) -> Drive:
    if through:
        mid = int(through[rng.integers(len(through))])
        lead = speed * (params.before_s + accumulate_s)
        before = _chain(hd, mid, lead, False, rng)
        after = _chain(hd, mid, speed * params.after_s, True, rng)
        lanes = before + [mid] + after
        entry = sum(hd.lanes[k].length for k in before)
        window = (entry - lead, entry + hd.lanes[mid].length + speed * params.after_s)
    else:
        start = int(drivable[rng.integers(len(drivable))])
        dur = rng.uniform(*params.free_drive_s) + accumulate_s
        lanes = [start] + _chain(hd, start, speed * dur - hd.lanes[start].length, True, rng)
        window = (0.0, speed * dur)
    return _assemble(hd, lanes, speed, int(rng.integers(2**31))).cropped(*window)
