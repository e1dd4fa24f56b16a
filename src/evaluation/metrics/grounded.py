"""GROUNDED benchmark metrics (thesis 6.3.1 Eq. 6.1, 6.3.2 Eq. 6.2) and the closed-loop mean
relative error of thesis 5.7.2 with its cross-track / along-track split.

Planar poses are rows ``(x, y, yaw)`` in metres and radians (UTM frame, yaw counter-clockwise
from east, see ``src.geometry.frames``); timed planar paths are rows ``(timestamp, x, y)``.

Localization in Weather (6.3.1): absolute trajectory error of an estimate against RTK ground
truth, matched one-to-one. ``t_rmse`` is the RMSE of the planar position error, ``theta_rmse``
the RMSE of the wrapped yaw difference, and ``t_lat`` / ``t_long`` the RMSE of the position error
projected on the lane direction, taken as the ground-truth heading of travel (see
``lane_direction``). Score ``s = t_lat + 0.1 t_long + 10 theta_rmse`` (Eq. 6.1, theta in rad).

Multi-lane Mapping (6.3.2): ``s = t_rmse + 10 theta_rmse`` (Eq. 6.2).

Several runs (``aggregate_runs``): the benchmark number is the metric of all runs' scans pooled
(as if concatenated, each scan weighing the same; the lane direction of each run is its own),
reported as ``pooled``; ``mean_score`` is the unweighted mean of the per-run scores, reported
alongside because it is what a per-run table averages.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.spatial import cKDTree

from src.geometry.angles import angle_diff
from src.geometry.poses import interpolate_pose2d

#: Eq. 6.1 weights: 10 cm lateral ~ 1 m longitudinal ~ 0.57 deg of yaw.
W_LAT, W_LONG, W_THETA = 1.0, 0.1, 10.0
#: Eq. 6.2 weights.
W_T_MULTILANE, W_THETA_MULTILANE = 1.0, 10.0
#: Chords shorter than this (m) count as stationary: an RTK fix is good to about 2 cm (5.6.3),
#: so a shorter displacement says nothing about the direction of travel.
MIN_CHORD_M = 0.01

POSE_FORM = "an (N, 3) array of rows (x, y, yaw) with N >= 2, finite"
PATH_FORM = "an (N, 3) array of rows (timestamp, x, y) with N >= 2, finite, timestamps strictly increasing"


# ---- input checks ---------------------------------------------------------------------------
def _as_rows(a, name: str, form: str, ncols: int = 3) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not numeric; expected {form}") from exc
    if arr.ndim != 2 or arr.shape[1] != ncols:
        raise ValueError(f"{name}: got shape {arr.shape}; expected {form}")
    if arr.shape[0] < 2:
        raise ValueError(f"{name}: got {arr.shape[0]} pose(s); expected {form}")
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise ValueError(f"{name}: rows {bad[:5].tolist()} contain NaN or inf; expected {form}")
    return arr


def _check_increasing(t: np.ndarray, name: str) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name}: timestamps not strictly increasing at row {i + 1} ({t[i]!r} -> {t[i + 1]!r}); "
            "expected strictly increasing timestamps"
        )


def _as_path(a, name: str) -> np.ndarray:
    arr = _as_rows(a, name, PATH_FORM)
    _check_increasing(arr[:, 0], name)
    return arr


def _same_length(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape[0] != b.shape[0]:
        raise ValueError(
            f"{name_a} has {a.shape[0]} poses but {name_b} has {b.shape[0]}; expected the same number "
            "(matched one-to-one; use match_by_time to match by timestamp)"
        )


# ---- directions -----------------------------------------------------------------------------
def _chords(xy: np.ndarray) -> np.ndarray:
    """Centred finite differences p[i+1] - p[i-1], one-sided at the two ends."""
    d = np.empty_like(xy)
    d[1:-1] = xy[2:] - xy[:-2]
    d[0] = xy[1] - xy[0]
    d[-1] = xy[-1] - xy[-2]
    return d


def lane_direction(gt, min_chord_m: float = MIN_CHORD_M) -> np.ndarray:
    """Lane direction per ground-truth pose (rad): the heading of travel.

    The tangent of the ground-truth path by centred finite differences; where the vehicle is
    stationary (chord shorter than ``min_chord_m``) the ground-truth yaw is used instead.
    Reversing gives the reversed direction, which leaves lateral/longitudinal RMSEs unchanged.
    """
    gt = _as_rows(gt, "gt", POSE_FORM)
    d = _chords(gt[:, :2])
    heading = np.arctan2(d[:, 1], d[:, 0])
    still = np.hypot(d[:, 0], d[:, 1]) < min_chord_m
    heading[still] = gt[still, 2]
    return heading


def _unit_tangents(xy: np.ndarray, min_chord_m: float, name: str) -> np.ndarray:
    """Unit tangents by centred differences; stationary points take the nearest moving tangent."""
    d = _chords(xy)
    norm = np.hypot(d[:, 0], d[:, 1])
    moving = np.flatnonzero(norm >= min_chord_m)
    if moving.size == 0:
        raise ValueError(f"{name}: the vehicle never moves (all chords < {min_chord_m} m); expected a driven path")
    u = d / np.where(norm >= min_chord_m, norm, 1.0)[:, None]
    idx = np.arange(len(xy))
    after = np.clip(np.searchsorted(moving, idx), 0, moving.size - 1)
    before = np.clip(after - 1, 0, moving.size - 1)
    nearest = np.where(idx - moving[before] <= moving[after] - idx, moving[before], moving[after])
    return np.where((norm >= min_chord_m)[:, None], u, u[nearest])


# ---- Localization in Weather / Multi-lane Mapping ---------------------------------------------
@dataclass(frozen=True)
class WeatherMetrics:
    """Localization in Weather metrics (6.3.1): RMSEs in m and rad, Eq. 6.1 score, scan count."""

    t_rmse: float
    theta_rmse: float
    t_lat: float
    t_long: float
    score: float
    n: int


@dataclass(frozen=True)
class MultiLaneMetrics:
    """Multi-lane Mapping metrics (6.3.2): RMSEs in m and rad, Eq. 6.2 score, scan count."""

    t_rmse: float
    theta_rmse: float
    score: float
    n: int


def weather_score(t_lat: float, t_long: float, theta_rmse: float) -> float:
    """Eq. 6.1: s = t_lat + 0.1 t_long + 10 theta_rmse."""
    return W_LAT * t_lat + W_LONG * t_long + W_THETA * theta_rmse


def multilane_score(t_rmse: float, theta_rmse: float) -> float:
    """Eq. 6.2: s = t_rmse + 10 theta_rmse."""
    return W_T_MULTILANE * t_rmse + W_THETA_MULTILANE * theta_rmse


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def pose_errors(est, gt, min_chord_m: float = MIN_CHORD_M) -> dict[str, np.ndarray]:
    """Per-scan errors of ``est`` against ``gt`` (both (N, 3) rows (x, y, yaw), matched one-to-one).

    Returns arrays ``dxy`` (N, 2) est - gt, ``dyaw`` wrapped est - gt, and ``lat`` (positive to the
    left of the lane direction) / ``long`` (positive ahead) components of ``dxy``.
    """
    est = _as_rows(est, "est", POSE_FORM)
    gt = _as_rows(gt, "gt", POSE_FORM)
    _same_length(est, gt, "est", "gt")
    dxy = est[:, :2] - gt[:, :2]
    h = lane_direction(gt, min_chord_m)
    c, s = np.cos(h), np.sin(h)
    return {
        "dxy": dxy,
        "dyaw": angle_diff(est[:, 2], gt[:, 2]),
        "long": dxy[:, 0] * c + dxy[:, 1] * s,
        "lat": -dxy[:, 0] * s + dxy[:, 1] * c,
    }


def localization_in_weather(est, gt, min_chord_m: float = MIN_CHORD_M) -> WeatherMetrics:
    """Localization in Weather metrics (6.3.1, Eq. 6.1) of one run; est/gt matched one-to-one."""
    e = pose_errors(est, gt, min_chord_m)
    t_lat, t_long, theta = _rms(e["lat"]), _rms(e["long"]), _rms(e["dyaw"])
    return WeatherMetrics(
        t_rmse=float(np.sqrt(np.mean(np.sum(e["dxy"] ** 2, axis=1)))),
        theta_rmse=theta,
        t_lat=t_lat,
        t_long=t_long,
        score=weather_score(t_lat, t_long, theta),
        n=int(e["dxy"].shape[0]),
    )


def multilane_mapping(est, gt) -> MultiLaneMetrics:
    """Multi-lane Mapping metrics (6.3.2, Eq. 6.2) of one run; est/gt matched one-to-one."""
    est = _as_rows(est, "est", POSE_FORM)
    gt = _as_rows(gt, "gt", POSE_FORM)
    _same_length(est, gt, "est", "gt")
    t_rmse = float(np.sqrt(np.mean(np.sum((est[:, :2] - gt[:, :2]) ** 2, axis=1))))
    theta = _rms(angle_diff(est[:, 2], gt[:, 2]))
    return MultiLaneMetrics(t_rmse=t_rmse, theta_rmse=theta, score=multilane_score(t_rmse, theta), n=int(est.shape[0]))


@dataclass(frozen=True)
class RunAggregate:
    """Several runs: ``pooled`` = metrics of all scans pooled (the benchmark number);
    ``mean_score`` = unweighted mean of per-run scores; ``per_run`` = the inputs."""

    pooled: WeatherMetrics | MultiLaneMetrics
    mean_score: float
    per_run: tuple


def aggregate_runs(results: Sequence[WeatherMetrics] | Sequence[MultiLaneMetrics]) -> RunAggregate:
    """Pool per-run metrics exactly: the pooled RMSE is sqrt(sum n_i rmse_i^2 / sum n_i), which is
    the RMSE of the concatenated runs (each run keeping its own lane direction)."""
    results = tuple(results)
    if not results:
        raise ValueError("results: empty; expected at least one WeatherMetrics or MultiLaneMetrics")
    kind = type(results[0])
    if kind not in (WeatherMetrics, MultiLaneMetrics) or any(type(r) is not kind for r in results):
        raise ValueError("results: expected all WeatherMetrics or all MultiLaneMetrics")
    n = np.array([r.n for r in results], dtype=float)

    def pool(field: str) -> float:
        v = np.array([getattr(r, field) for r in results], dtype=float)
        return float(np.sqrt(np.sum(n * v**2) / np.sum(n)))

    total = int(n.sum())
    if kind is WeatherMetrics:
        t_lat, t_long, theta = pool("t_lat"), pool("t_long"), pool("theta_rmse")
        pooled = WeatherMetrics(pool("t_rmse"), theta, t_lat, t_long, weather_score(t_lat, t_long, theta), total)
    else:
        t_rmse, theta = pool("t_rmse"), pool("theta_rmse")
        pooled = MultiLaneMetrics(t_rmse, theta, multilane_score(t_rmse, theta), total)
    return RunAggregate(pooled=pooled, mean_score=float(np.mean([r.score for r in results])), per_run=results)


@dataclass(frozen=True, eq=False)
class MatchedPoses:
    """Estimates paired with ground truth interpolated at their timestamps."""

    t: np.ndarray
    est: np.ndarray
    gt: np.ndarray
    dropped: int  # estimates outside the ground-truth time span


def match_by_time(est_t, est, gt_t, gt) -> MatchedPoses:
    """Match estimates to ground truth by interpolating GT (x, y linear, yaw wrap-aware, via
    ``src.geometry.poses``) at the estimate timestamps. Estimates outside the GT span are dropped."""
    est = _as_rows(est, "est", POSE_FORM)
    gt = _as_rows(gt, "gt", POSE_FORM)
    est_t = np.asarray(est_t, dtype=float).ravel()
    gt_t = np.asarray(gt_t, dtype=float).ravel()
    for t, poses, name in ((est_t, est, "est_t"), (gt_t, gt, "gt_t")):
        if t.shape[0] != poses.shape[0]:
            raise ValueError(f"{name}: {t.shape[0]} timestamps for {poses.shape[0]} poses; expected one per pose")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"{name}: contains NaN or inf; expected finite timestamps")
        _check_increasing(t, name)
    keep = (est_t >= gt_t[0]) & (est_t <= gt_t[-1])
    if keep.sum() < 2:
        raise ValueError(
            f"est_t: only {int(keep.sum())} estimate(s) inside the ground-truth span "
            f"[{gt_t[0]:.3f}, {gt_t[-1]:.3f}] s; expected at least 2"
        )
    x, y, yaw = interpolate_pose2d(est_t[keep], gt_t, gt[:, 0], gt[:, 1], gt[:, 2])
    return MatchedPoses(t=est_t[keep], est=est[keep], gt=np.column_stack([x, y, yaw]), dropped=int((~keep).sum()))


# ---- mean relative error (5.7.2) --------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MeanRelativeError:
    """Closed-loop mean relative error (5.7.2). Distances in m, offsets in s.

    ``offset_map_s`` / ``offset_test_s``: LGPR clock minus RTK-GNSS clock of the map / test run
    (an event at GNSS time t carries LGPR time t + offset). Per-scan arrays are over the ``n``
    scans used: ``errors`` (n, 2), signed ``cross_track`` (positive left of the direction of
    travel) and ``along_track`` (positive ahead), ``scan_times`` on the LGPR test clock.
    """

    mean_error: float
    mean_cross_track: float
    mean_along_track: float
    offset_map_s: float
    offset_test_s: float
    n: int
    errors: np.ndarray
    cross_track: np.ndarray
    along_track: np.ndarray
    scan_times: np.ndarray
    alignment: str


def _interp_xy(tq: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions of a (t, x, y) path at times ``tq`` and the mask of queries inside its span."""
    inside = (tq >= path[0, 0]) & (tq <= path[-1, 0])
    xy = np.column_stack([np.interp(tq, path[:, 0], path[:, 1]), np.interp(tq, path[:, 0], path[:, 2])])
    return xy, inside


def _alignment_cost(offset: float, gnss: np.ndarray, lgpr: np.ndarray) -> float:
    """Mean squared residual between the LGPR path and the GNSS path read at LGPR time - offset,
    after removing the mean residual: the LGPR frame (map built on the unit's own GPS) is offset
    from the RTK frame by a metre-level translation that must not pull on the clock."""
    g, inside = _interp_xy(lgpr[:, 0] - offset, gnss)
    if inside.sum() < max(2, lgpr.shape[0] // 2):
        return np.inf
    r = lgpr[inside, 1:] - g[inside]
    return float(np.mean(np.sum((r - r.mean(axis=0)) ** 2, axis=1)))


def clock_offset(gnss, lgpr, max_offset_s: float = 5.0, grid_step_s: float = 0.05) -> float:
    """Scalar clock offset (LGPR minus GNSS, s) that best aligns one run's LGPR path with its RTK
    path, up to a constant translation: a grid search over [-max_offset_s, max_offset_s] then a
    bounded Brent refinement around the best grid point. Needs speed changes or curvature: on a
    straight road at constant speed a clock shift and an along-track translation are the same."""
    gnss = _as_path(gnss, "gnss")
    lgpr = _as_path(lgpr, "lgpr")
    grid = np.arange(-max_offset_s, max_offset_s + 0.5 * grid_step_s, grid_step_s)
    costs = np.array([_alignment_cost(o, gnss, lgpr) for o in grid])
    if not np.isfinite(costs).any():
        raise ValueError(
            f"lgpr: its time span never overlaps the GNSS span by half within +-{max_offset_s} s; "
            "expected LGPR and RTK-GNSS paths of the same run"
        )
    best = grid[int(np.argmin(costs))]
    res = minimize_scalar(
        _alignment_cost, bounds=(best - grid_step_s, best + grid_step_s), args=(gnss, lgpr),
        method="bounded", options={"xatol": 1e-6},
    )
    return float(res.x) if res.fun <= costs.min() else float(best)


def _closest_on_path(points: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Time on ``path`` (t, x, y) of the closest point of its polyline to each point, and a mask
    of points whose closest point lies strictly inside the path (not clamped to an end)."""
    xy, t = path[:, 1:], path[:, 0]
    k = cKDTree(xy).query(points)[1]
    best_d = np.full(len(points), np.inf)
    best_t = np.zeros(len(points))
    interior = np.zeros(len(points), dtype=bool)
    last = len(xy) - 1
    for seg_start in (k - 1, k):  # the two segments touching the nearest vertex
        valid = (seg_start >= 0) & (seg_start < last)
        a = np.clip(seg_start, 0, last - 1)
        p0, p1 = xy[a], xy[a + 1]
        v = p1 - p0
        vv = np.maximum(np.sum(v * v, axis=1), 1e-18)
        s = np.clip(np.sum((points - p0) * v, axis=1) / vv, 0.0, 1.0)
        d = np.hypot(*(p0 + s[:, None] * v - points).T)
        better = valid & (d < best_d)
        best_d[better] = d[better]
        best_t[better] = t[a[better]] + s[better] * (t[a[better] + 1] - t[a[better]])
        interior[better] = ~(((a[better] == 0) & (s[better] <= 0.0)) | ((a[better] == last - 1) & (s[better] >= 1.0)))
    return best_t, interior


def _relative_errors(off_map, off_test, gnss_map, gnss_test, lgpr_map, lgpr_test):
    g_test, ok = _interp_xy(lgpr_test[:, 0] - off_test, gnss_test)
    tau, interior = _closest_on_path(g_test, gnss_map)
    g_map, _ = _interp_xy(tau, gnss_map)
    l_map, ok_map = _interp_xy(tau + off_map, lgpr_map)
    ok &= interior & ok_map
    e = (g_test - g_map) - (lgpr_test[:, 1:] - l_map)
    return e, ok


def mean_relative_error(
    gnss_map,
    gnss_test,
    lgpr_map,
    lgpr_test,
    *,
    max_offset_s: float = 5.0,
    grid_step_s: float = 0.05,
    alignment: str = "per_run",
    min_chord_m: float = MIN_CHORD_M,
) -> MeanRelativeError:
    """Mean relative error of a closed-loop test (thesis 5.7.2).

    Inputs are the four trajectories of one test, each (N, 3) rows (timestamp, x, y) on its own
    clock: RTK-GNSS and LGPR of the mapping run, RTK-GNSS and LGPR of the test run. The LGPR paths
    live in the map's frame (built on the unit's uncorrected GPS), the GNSS paths in the RTK frame.

    Our reading of 5.7.2:
      1. Clocks. Within one run both sensors recorded the same drive, so one scalar offset per
         run relates its LGPR clock to its GNSS clock. ``alignment="per_run"`` (default) finds
         each by numerical optimisation (``clock_offset``): the offset minimising the spread of
         LGPR minus GNSS position, translation removed. ``"joint"`` instead minimises the mean
         relative error itself over both offsets (Nelder-Mead from the per-run answer); that
         reading can hide a genuine along-track bias in a clock shift, hence not the default.
      2. Map/test association. Each scan i of the test run (the LGPR test estimates) is placed
         on the GNSS test path at its GNSS time, and associated with the closest point of the
         GNSS map path (closest point of the polyline, giving a map GNSS time tau_i). Scans whose
         closest point is an end of the map path, or whose times fall outside a path, are left out.
      3. e_i = (T_gnss_test,i - T_gnss_map,i) - (T_lgpr_test,i - T_lgpr_map,i), with T_lgpr_map
         read at tau_i + offset_map; the mean of ||e_i|| over the n scans is the mean error.
      4. e_i = e_perp + e_par with the unit tangent of T_gnss_test by centred finite difference
         (along its samples, interpolated to the scan; stationary stretches take the nearest
         moving tangent). Reported: means of ||e||, |e_perp| (cross-track), |e_par| (along-track).
    """
    gnss_map = _as_path(gnss_map, "gnss_map")
    gnss_test = _as_path(gnss_test, "gnss_test")
    lgpr_map = _as_path(lgpr_map, "lgpr_map")
    lgpr_test = _as_path(lgpr_test, "lgpr_test")
    if alignment not in ("per_run", "joint"):
        raise ValueError(f"alignment: got {alignment!r}; expected 'per_run' or 'joint'")

    off_map = clock_offset(gnss_map, lgpr_map, max_offset_s, grid_step_s)
    off_test = clock_offset(gnss_test, lgpr_test, max_offset_s, grid_step_s)
    args = (gnss_map, gnss_test, lgpr_map, lgpr_test)
    if alignment == "joint":
        def cost(p):
            e, ok = _relative_errors(p[0], p[1], *args)
            return float(np.mean(np.hypot(*e[ok].T))) if ok.sum() >= 2 else np.inf

        res = minimize(cost, x0=[off_map, off_test], method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-10, "initial_simplex": [
                           [off_map, off_test], [off_map + grid_step_s, off_test], [off_map, off_test + grid_step_s]]})
        off_map, off_test = float(res.x[0]), float(res.x[1])

    e, ok = _relative_errors(off_map, off_test, *args)
    if ok.sum() < 2:
        raise ValueError(
            f"lgpr_test: only {int(ok.sum())} scan(s) could be associated with the map run; "
            "expected test and map runs over the same route"
        )
    tangents = _unit_tangents(gnss_test[:, 1:], min_chord_m, "gnss_test")
    tq = lgpr_test[ok, 0] - off_test
    u = np.column_stack([np.interp(tq, gnss_test[:, 0], tangents[:, k]) for k in range(2)])
    u /= np.maximum(np.hypot(u[:, 0], u[:, 1]), 1e-12)[:, None]
    e = e[ok]
    along = np.sum(e * u, axis=1)
    cross = -e[:, 0] * u[:, 1] + e[:, 1] * u[:, 0]
    return MeanRelativeError(
        mean_error=float(np.mean(np.hypot(e[:, 0], e[:, 1]))),
        mean_cross_track=float(np.mean(np.abs(cross))),
        mean_along_track=float(np.mean(np.abs(along))),
        offset_map_s=off_map,
        offset_test_s=off_test,
        n=int(ok.sum()),
        errors=e,
        cross_track=cross,
        along_track=along,
        scan_times=lgpr_test[ok, 0],
        alignment=alignment,
    )
