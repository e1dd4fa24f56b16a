"""LGPRNet window samples from packed GROUNDED runs (thesis 5.6.1, 5.6.3, Table A.1).

Map/target pairs are chosen by rule from runs.csv (``select_pairs``), in the spirit of Table A.1:
routes are split into train / val / test with no geographic overlap; training pairs are two runs
of one training route, lane and direction with *different* weather; validation and test pairs
take the first clear run of a held-out route as the map and every other run of that route,
lane and direction (clear, rain, snow) as targets.

A sample (``WindowSampler.batch``): a target frame, its true array pose projected on the map
track, and a window of N_W map frames whose centre is placed so that the target lies uniformly
anywhere in it; with probability ``miss_fraction`` the window is moved off the target instead
(in-window label 0, beyond 5.6.2). Windows and labels come from ``src.runtime.lgpr.windows``.
Every batch is a pure function of (seed, batch index): deterministic whatever the workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.data.grounded.layout import WEATHERS, RunInfo
from src.data.grounded.packer import open_packed
from src.runtime.lgpr.windows import (
    MapTrack,
    WindowGeometry,
    build_inputs,
    vehicle_to_array,
    window_labels,
)

WEATHER_INDEX = {w: i for i, w in enumerate(WEATHERS)}


@dataclass(frozen=True)
class RouteSplit:
    """Route ids per split; they must not overlap (no geographic overlap, Table A.1)."""

    train: tuple[int, ...]
    val: tuple[int, ...]
    test: tuple[int, ...]

    def __post_init__(self):
        seen: dict[int, str] = {}
        for name in ("train", "val", "test"):
            for r in getattr(self, name):
                if r in seen:
                    raise ValueError(f"route {r} is in both {seen[r]} and {name}; splits must be disjoint")
                seen[r] = name


def _same_track(a: RunInfo, b: RunInfo) -> bool:
    return a.route_id == b.route_id and a.lane == b.lane and a.direction == b.direction and a.lane != "changing"


def select_pairs(runs: Sequence[RunInfo], split: RouteSplit, which: str) -> list[tuple[RunInfo, RunInfo]]:
    """(map, target) run pairs of one split by the rule in the module docstring."""
    routes = set(getattr(split, which))
    runs = [r for r in runs if r.route_id in routes and r.lane != "changing"]
    pairs = []
    if which == "train":
        for m in runs:
            pairs += [(m, t) for t in runs if t.run_id != m.run_id and _same_track(m, t) and t.weather != m.weather]
        return pairs
    for route in sorted(routes):
        clear = sorted((r for r in runs if r.route_id == route and r.weather == "clear"), key=lambda r: r.run_id)
        used = set()
        for m in clear:
            key = (m.lane, m.direction)
            if key in used:
                continue
            used.add(key)
            pairs += [(m, t) for t in runs if t.run_id != m.run_id and _same_track(m, t)]
    return pairs


@dataclass
class _Pair:
    track: MapTrack
    target_frames: np.ndarray
    target_array: np.ndarray   # true array poses (N, 3)
    valid_targets: np.ndarray  # target frame indices whose projection lies on the map
    weather: int
    proj_s: np.ndarray         # arc length of every target frame on the map track
    proj_d: np.ndarray         # its lateral offset (left +)


@dataclass
class WindowSampler:
    """Samples window batches from (map, target) pairs of packed runs; see module docstring."""

    pairs: Sequence[tuple[RunInfo, RunInfo]]
    packed_root: Path
    geom: WindowGeometry = field(default_factory=WindowGeometry)
    miss_fraction: float = 0.25
    miss_margin_m: tuple[float, float] = (0.5, 3.5)  # gap between a missed target and the window edge
    kind: str = "gmr"
    array_offset_m: float = 1.10
    pairs_per_batch: int = 8  # ours: a batch draws from this many pairs (fewer gathers per batch)

    def __post_init__(self):
        if not self.pairs:
            raise ValueError("WindowSampler: no map/target pairs (check the route split against runs.csv)")
        self.packed_root = Path(self.packed_root)
        self._cache: dict[int, tuple] = {}
        self._pairs = [self._load(m, t) for m, t in self.pairs]
        sizes = np.array([len(p.valid_targets) for p in self._pairs], dtype=float)
        self._weights = sizes / sizes.sum()

    def _run(self, info: RunInfo):
        if info.run_id not in self._cache:
            packed = open_packed(self.packed_root / info.dirname)
            p = packed.poses
            vehicle = np.stack([p["x"], p["y"], p["yaw"]], axis=-1)
            self._cache[info.run_id] = (packed.frames(self.kind), vehicle_to_array(vehicle, self.array_offset_m))
        return self._cache[info.run_id]

    def _load(self, m: RunInfo, t: RunInfo) -> _Pair:
        mf, mp = self._run(m)
        tf, tp = self._run(t)
        track = MapTrack(mf, mp)
        s, d, _ = track.project(tp[:, :2])
        half = 0.5 * self.geom.length_m
        ok = (s > half + 0.1) & (s < track.length - half - 0.1) & (np.abs(d) < 0.5 * self.geom.array_width_m)
        return _Pair(track, tf, tp, np.flatnonzero(ok), WEATHER_INDEX[t.weather], s, d)

    def __len__(self) -> int:
        return int(sum(len(p.valid_targets) for p in self._pairs))

    def batch(self, rng: np.random.Generator, size: int) -> dict[str, np.ndarray]:
        """One batch: x (B, N_F, 11, 369), y (B, 3), inside (B,), scale (B, 3), weather (B,)."""
        g = self.geom
        groups = rng.choice(len(self._pairs), size=min(self.pairs_per_batch, size), p=self._weights)
        which = np.sort(groups[rng.integers(len(groups), size=size)])
        x = np.empty((size, g.n_frames, 11, 369), dtype=np.float32)
        y = np.empty((size, 3), dtype=np.float32)
        scale = np.empty((size, 3), dtype=np.float32)
        inside = np.empty(size, dtype=np.float32)
        weather = np.empty(size, dtype=np.int64)
        for k in np.unique(which):
            hit = np.flatnonzero(which == k)
            rows = slice(int(hit[0]), int(hit[-1]) + 1)  # contiguous: `which` is sorted
            pair = self._pairs[k]
            n = len(hit)
            ti = pair.valid_targets[rng.integers(len(pair.valid_targets), size=n)]
            s_t = pair.proj_s[ti]
            centre = s_t + (rng.random(n) - 0.5) * g.length_m
            miss = rng.random(n) < self.miss_fraction
            gap = rng.uniform(*self.miss_margin_m, size=n) + 0.5 * g.length_m
            centre = np.where(miss, s_t + np.where(rng.random(n) < 0.5, -gap, gap), centre)
            idx, valid = pair.track.window_indices(centre, g)
            # a missed window off the map end is mirrored to the other side of the target
            flip = miss & ~valid
            if flip.any():
                idx[flip], _ = pair.track.window_indices(2 * s_t[flip] - centre[flip], g)
            build_inputs(pair.track, idx, pair.target_frames[ti], g, out=x[rows])
            lab, ins, sc = window_labels(pair.track, idx, pair.target_array[ti], g, (s_t, pair.proj_d[ti]))
            y[rows], inside[rows], scale[rows] = lab, ins, sc
            weather[rows] = pair.weather
        return {"x": x, "y": y, "inside": inside, "scale": scale, "weather": weather}
