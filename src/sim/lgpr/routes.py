"""Road geometry of the synthetic GROUNDED routes, cut from a real drive (thesis 6.4.1).

Route shapes come from the KITTI odometry sequence 00 ground truth (a real car drive through
Karlsruhe, ``trajectories/KITTI_00_gt.txt`` in the real data folder: 3x4 left-camera poses, z forward, x right,
y down, so the ground plane is x-z). The drive is geo-referenced to a plausible place in
Karlsruhe (``origin_lon``/``origin_lat``; KITTI does not publish it, so this is ours) with the
camera's start heading north, and cut into pieces that never come within ``min_separation_m`` of
each other nor of themselves: KITTI 00 revisits streets, and a later split holds routes out
for validation with no geographic overlap.

The default routes sit where KITTI drove. The full catalogue needs more and longer routes than
KITTI's 3.7 km can give disjointly, so each full route is a KITTI piece scaled per road type
(gentler curves on fast roads) and transplanted to its own tile ``tile_spacing_m`` apart,
rotated; the world subsurface is shared, so every tile sees different ground.

A ``Route`` is a smoothed centreline (the lane divider of a two-lane road) resampled every
``step_m`` in UTM, with arc length, heading and curvature.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from src.geometry.utm import lonlat_to_utm, utm_to_lonlat
from src.utils.paths import real_data_dir

KITTI_FILE = Path("trajectories") / "KITTI_00_gt.txt"   # inside the real data folder


@dataclass(frozen=True)
class RouteParams:
    kitti_path: str = ""
    origin_lon: float = 8.3980
    origin_lat: float = 49.0120
    altitude_m: float = 115.0
    step_m: float = 0.25
    smoothing_m: float = 2.0
    min_separation_m: float = 25.0
    tile_spacing_m: float = 4000.0
    full_shape_scale: tuple = (("urban", 1.0), ("rural", 1.6), ("highway", 3.0))


@dataclass(frozen=True)
class Route:
    """A route centreline in UTM: points (K, 2), arc length s (K,), heading (K,), curvature (K,)."""

    route_id: int
    road_type: str
    epsg: int
    xy: np.ndarray = field(repr=False)
    s: np.ndarray = field(repr=False)
    heading: np.ndarray = field(repr=False)
    curvature: np.ndarray = field(repr=False)
    altitude_m: float = 115.0
    source: str = ""

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def lonlat(self) -> tuple[np.ndarray, np.ndarray]:
        return utm_to_lonlat(self.xy[:, 0], self.xy[:, 1], self.epsg)


def resolve_kitti_path(path: str | Path | None = None) -> Path:
    """The KITTI trajectory file: ``path`` when given, else ``trajectories/KITTI_00_gt.txt`` in the
    real data folder (src.utils.paths.real_data_dir: $MAPLITE_REAL_DATA, else ../shared/data/real)."""
    candidate = Path(path) if path else real_data_dir() / KITTI_FILE
    if not candidate.is_file():
        raise FileNotFoundError(f"{candidate}: KITTI_00_gt.txt not found "
                                "(set world.routes.kitti_path or MAPLITE_REAL_DATA)")
    return candidate


@lru_cache(maxsize=4)
def kitti_ground_track(path: str) -> np.ndarray:
    """(N, 2) ground-plane track (east = camera x, north = camera z) of a KITTI pose file."""
    try:
        poses = np.loadtxt(path, dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{path}: expected 12 numbers per line (3x4 pose matrix): {exc}") from exc
    if poses.ndim != 2 or poses.shape[1] != 12:
        raise ValueError(f"{path}: expected 12 numbers per line (3x4 pose matrix), got shape {poses.shape}")
    return np.stack([poses[:, 3], poses[:, 11]], axis=1)


def resample_polyline(xy: np.ndarray, step: float, smoothing: float) -> tuple[np.ndarray, np.ndarray]:
    """Uniform arc-length resampling with Gaussian smoothing (removes pose jitter); returns xy, s."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.r_[True, seg > 1e-6]
    xy = xy[keep]
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    su = np.arange(0.0, s[-1], step)
    pts = np.stack([np.interp(su, s, xy[:, 0]), np.interp(su, s, xy[:, 1])], axis=1)
    if smoothing > 0:
        pts = gaussian_filter1d(pts, smoothing / step, axis=0, mode="nearest")
    s2 = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    su2 = np.arange(0.0, s2[-1], step)
    pts = np.stack([np.interp(su2, s2, pts[:, 0]), np.interp(su2, s2, pts[:, 1])], axis=1)
    return pts, su2


def heading_curvature(xy: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.gradient(xy, s, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    curvature = np.gradient(heading, s)
    return heading, curvature


def _self_separated(xy: np.ndarray, step: float, min_sep: float) -> bool:
    """No two points more than 3 * min_sep apart along the piece come closer than min_sep."""
    tree = cKDTree(xy)
    gap = int(3 * min_sep / step)
    for i, j in tree.query_pairs(min_sep, output_type="ndarray"):
        if abs(int(j) - int(i)) > gap:
            return False
    return True


def cut_disjoint_pieces(track: np.ndarray, length_m: float, count: int, step: float, min_sep: float,
                        start_step_m: float = 10.0, taken: list[np.ndarray] | None = None) -> list[tuple[int, int]]:
    """Greedily cut ``count`` pieces of ``length_m`` (index ranges into ``track``, resampled) that are
    at least ``min_sep`` from each other, from any array in ``taken``, and from themselves."""
    n_piece = int(round(length_m / step))
    taken = list(taken or [])
    trees = [cKDTree(t) for t in taken]
    out: list[tuple[int, int]] = []
    i = 0
    stride = max(1, int(start_step_m / step))
    while i + n_piece <= len(track) and len(out) < count:
        piece = track[i:i + n_piece]
        ok = all(tr.query(piece, distance_upper_bound=min_sep)[0].min() > min_sep for tr in trees)
        if ok and _self_separated(piece, step, min_sep):
            out.append((i, i + n_piece))
            trees.append(cKDTree(piece))
            i += n_piece
        else:
            i += stride
    return out


def _make_route(route_id: int, road_type: str, xy_local: np.ndarray, params: RouteParams, origin_xy: np.ndarray,
                epsg: int, source: str) -> Route:
    xy = xy_local + origin_xy
    # re-smooth lightly after transplanting and recompute derived quantities on a fresh grid
    xy, s = resample_polyline(xy, params.step_m, 0.0)
    heading, curvature = heading_curvature(xy, s)
    return Route(route_id, road_type, epsg, xy, s, heading, curvature, params.altitude_m, source)


def _georeferenced_track(params: RouteParams):
    path = resolve_kitti_path(params.kitti_path or None)
    track = kitti_ground_track(str(path))
    ox, oy, epsg = lonlat_to_utm(params.origin_lon, params.origin_lat)
    xy, _ = resample_polyline(track, params.step_m, params.smoothing_m)
    return xy, np.array([float(ox), float(oy)]), int(epsg), path.name


def default_routes(road_types: tuple[str, ...], length_m: float, params: RouteParams | None = None) -> list[Route]:
    """One route per entry of ``road_types``, each ``length_m`` long, cut from KITTI 00 in place."""
    p = params or RouteParams()
    xy, origin, epsg, name = _georeferenced_track(p)
    pieces = cut_disjoint_pieces(xy, length_m, len(road_types), p.step_m, p.min_separation_m)
    if len(pieces) < len(road_types):
        raise ValueError(f"KITTI 00 yields only {len(pieces)} disjoint pieces of {length_m} m "
                         f"(need {len(road_types)}); shorten world.catalogue.default_route_length_m")
    return [_make_route(k, rt, xy[a:b], p, origin, epsg, f"{name}[{a * p.step_m:.0f}m:{b * p.step_m:.0f}m]")
            for k, (rt, (a, b)) in enumerate(zip(road_types, pieces))]


def full_routes(road_types: tuple[str, ...], lengths_m: tuple[float, ...], params: RouteParams | None = None,
                seed: int = 0) -> list[Route]:
    """Routes of the full catalogue: scaled KITTI pieces, each on its own tile (see module doc)."""
    p = params or RouteParams()
    xy, origin, epsg, name = _georeferenced_track(p)
    scale_of = dict(p.full_shape_scale)
    rng = np.random.default_rng([int(seed), 0x707])
    grid = int(np.ceil(np.sqrt(len(road_types))))
    routes = []
    for k, (rt, length) in enumerate(zip(road_types, lengths_m)):
        scale = float(scale_of.get(rt, 1.0))
        piece = None
        for _ in range(8):  # a route longer than any self-disjoint KITTI piece gets a larger shape scale
            piece = _random_piece(xy, length / scale, p, rng)
            if piece is not None:
                break
            scale *= 1.5
        if piece is None:
            raise ValueError(f"no self-disjoint KITTI piece for full route {k} ({rt}, {length:.0f} m)")
        ang = rng.uniform(0, 2 * np.pi)
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        local = (piece - piece.mean(axis=0)) @ rot.T * scale
        tile = np.array([(k % grid) - (grid - 1) / 2, (k // grid) - (grid - 1) / 2]) * p.tile_spacing_m
        routes.append(_make_route(k, rt, local, p, origin + tile, epsg, f"{name} x{scale:g} tile {k}"))
    return routes


def _random_piece(xy: np.ndarray, need: float, p: RouteParams, rng: np.random.Generator, tries: int = 40):
    """A self-separated piece of ``need`` metres starting at a random place of the track, or None."""
    n = int(round(need / p.step_m))
    starts = np.arange(0, max(1, len(xy) - n), int(20 / p.step_m))
    for a in rng.permutation(starts)[:tries]:
        piece = xy[a:a + n]
        if len(piece) == n and _self_separated(piece, p.step_m, p.min_separation_m):
            return piece
    return None


def min_route_distance(routes: list[Route]) -> float:
    """Smallest distance between points of two different routes (m)."""
    best = np.inf
    trees = [cKDTree(r.xy) for r in routes]
    for i in range(len(routes)):
        for j in range(i + 1, len(routes)):
            d, _ = trees[j].query(routes[i].xy, k=1)
            best = min(best, float(d.min()))
    return best
