"""LGPR correlation localizer: Eq. 5.1 maximised by an adaptive particle swarm (thesis 5.4.2).

For a live sweep A and a hypothesis pose, the map sweep B is interpolated from the tunnel
(``src.runtime.lgpr.map``) and scored by the normalised correlation of Eq. 5.1,

    r_AB = sum_{i,d} A_id B_id / sqrt( sum_{i,d} A_id^2  sum_{i,d} B_id^2 ),

with i over the channels that overlap the map (their number is the overlap u in 1..11). A
particle swarm over the 5-DOF pose (x, y, yaw, roll, pitch) maximises r_AB. "The number of
particles, the size of the search region, and the number of iterations are tuned online to
ensure fast operation when the correlations are high, with a more exhaustive search if the
correlations indicate a poor match" (5.4.2): the search runs through ``levels`` (tracking around
the prior -> local -> wide), stopping at the first whose best r reaches its ``accept`` value.
A result below ``min_correlation`` or ``min_overlap`` is returned as status "no fix" with a
reason, never as a silent wrong pose.

Speed (ours, not the thesis's): B is linear in the map channels, so the numerator of Eq. 5.1
for any hypothesis is a weighted sum of inner products of live channel i with map channel (j, k)
at a depth lag. ``_Scorer`` computes all of those for the search region with one matrix product
per sweep; a particle then costs a few gathers per channel. ||B||^2 comes from the map's
precomputed neighbour inner products (``LgprMap.predicted_energy``). ``correlation`` and
``LgprMap.interpolate`` are the direct reference, and a test checks the two agree.

``localize_run`` runs the localizer causally along a whole target run against a map run (the
evaluation of thesis 6.3.1: each estimate uses only sweeps up to its time).

Faults (ARCHITECTURE.md "Errors and safety"): a live sweep with NaN or inf (or values beyond
``src.runtime.lgpr.map.MAX_ABS_VALUE``) is "no fix" with that reason; a map with them is refused
when the ``LgprMap`` is built. A search level whose region, swarm or lattice is absurd (a 1e9 m
region, a lattice of more than ``MAX_LATTICE_POINTS``) is refused when the config is built
(``ConfigError``), before any allocation. ``write_estimates_csv`` writes atomically
(``src.utils.atomic``): a reader sees the old file or the whole new one.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from src.geometry.angles import wrap_to_pi
from src.runtime.lgpr.fusion import Odometry
from src.runtime.lgpr.map import MAX_ABS_VALUE, LgprMap
from src.runtime.lgpr.tracking import NO_FIX, OK, Fix, Tracker, TrackerConfig
from src.utils.atomic import atomic_open
from src.utils.config import ConfigError, from_mapping

CONFIG_FILE = "configs/estimator/lgpr_correlation.yaml"
# ours: hard limits of one search level, far beyond any configured one (the widest is +-2 m, 16 x 5)
MAX_REGION_M = 50.0
MAX_PARTICLES = 10_000
MAX_ITERATIONS = 1_000
MAX_LATTICE_POINTS = 1_000_000


def correlation(a, b, mask=None) -> float:
    """Eq. 5.1 between frames a, b (C, D) over the channels in ``mask`` (default: all)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if mask is not None:
        a, b = a[np.asarray(mask, dtype=bool)], b[np.asarray(mask, dtype=bool)]
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 0 else 0.0


@dataclass(frozen=True)
class SearchLevel:
    """One search effort: region half-widths about the prior, swarm size and iterations."""

    name: str
    along_m: float
    lateral_m: float
    yaw_rad: float
    roll_rad: float
    pitch_rad: float
    particles: int
    iterations: int
    accept: float  # stop escalating once the best correlation reaches this
    min_correlation: float = 0.4  # a fix from this level needs at least this r (wider: more chances of a false peak)
    lattice_step_m: float = 0.0  # > 0: the swarm starts from the best points of an (along, lateral) lattice
    min_overlap: int = 0  # > 0: this level's own overlap floor (fewer channels: noisier r, more false peaks)

    def __post_init__(self):
        def number(name, lo, hi, lo_open=False):
            v = getattr(self, name)
            if (isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v)
                    or v < lo or (lo_open and v == lo) or v > hi):
                raise ConfigError(f"search level {self.name!r}: {name}={v!r}; expected a number in "
                                  f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")
        for name in ("along_m", "lateral_m"):
            number(name, 0.0, MAX_REGION_M, lo_open=True)
        for name in ("yaw_rad", "roll_rad", "pitch_rad"):
            number(name, 0.0, np.pi)
        for name in ("accept", "min_correlation"):  # r is in [-1, 1]; above 1: never reached
            number(name, -1.0, 2.0)
        number("lattice_step_m", 0.0, MAX_REGION_M)
        for name, lo, hi in (("particles", 1, MAX_PARTICLES), ("iterations", 0, MAX_ITERATIONS), ("min_overlap", 0, 1000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ConfigError(f"search level {self.name!r}: {name}={v!r}; expected an integer in [{lo}, {hi}]")
        if self.lattice_step_m > 0:
            points = (2 * self.along_m / self.lattice_step_m + 1) * (2 * self.lateral_m / self.lattice_step_m + 1)
            if points > MAX_LATTICE_POINTS:
                raise ConfigError(f"search level {self.name!r}: lattice_step_m={self.lattice_step_m} over +-{self.along_m} "
                                  f"x +-{self.lateral_m} m is {points:.3g} points; expected at most {MAX_LATTICE_POINTS}")


@dataclass(frozen=True)
class CorrelationConfig:
    """Tunables; defaults and sections in configs/estimator/lgpr_correlation.yaml."""

    levels: tuple = (
        SearchLevel("tracking", 0.25, 0.25, np.radians(1.0), np.radians(1.0), np.radians(1.0), 24, 5, 0.4, 0.4),
        SearchLevel("local", 0.8, 0.8, np.radians(3.0), np.radians(1.0), np.radians(1.0), 16, 5, 0.6, 0.5, 0.16, 6),
        SearchLevel("wide", 2.0, 2.0, np.radians(3.0), np.radians(1.0), np.radians(1.0), 16, 5, 0.0, 0.6, 0.2, 8),
    )
    min_overlap: int = 4
    escalation_margin: float = 0.05  # a wider level's fix must beat a narrower one's r by this
    inertia: float = 0.729
    cognitive: float = 1.494
    social: float = 1.494
    max_velocity: float = 0.5  # per iteration, in units of the region half-width
    max_lag_bins: int = 3
    yaw_polish_deg: float = 1.0  # 0 disables the final yaw parabola fit
    seed: int = 0

    @classmethod
    def from_dict(cls, d, where: str = CONFIG_FILE) -> CorrelationConfig:
        """From a config mapping (``src.utils.config.from_mapping``: unknown keys are an error);
        a level's ``yaw_deg``, ``roll_deg``, ``pitch_deg`` become its radians."""
        d = dict(d or {})
        if "levels" in d:
            levels = []
            for n, lv in enumerate(d["levels"]):
                lv = dict(lv)
                for k in ("yaw_deg", "roll_deg", "pitch_deg"):
                    if k in lv:
                        lv[k.replace("_deg", "_rad")] = float(np.radians(lv.pop(k)))
                levels.append(from_mapping(SearchLevel, lv, f"{where}: levels[{n}]"))
            if not levels:
                raise ConfigError(f"{where}: levels is empty; expected at least one search level")
            d["levels"] = tuple(levels)
        return from_mapping(cls, d, where)


class _Scorer:
    """Eq. 5.1 for many hypotheses against map sweeps [lo, hi], from precomputed inner products."""

    def __init__(self, tunnel: LgprMap, frame: np.ndarray, lo: int, hi: int, max_lag: int, j_ref: int):
        g = tunnel.geometry
        self.map, self.lo, self.hi, self.max_lag, self.j_ref = tunnel, lo, hi, max_lag, j_ref
        c, d = g.n_channels, g.n_bins
        a = np.asarray(frame, dtype=np.float32)
        self.a2 = np.einsum("cd,cd->c", a, a).astype(np.float64)
        n_lag = 2 * max_lag + 1
        pad = np.zeros((c, d + 2 * max_lag), dtype=np.float32)
        pad[:, max_lag:max_lag + d] = a
        # a_lag[l, i, :] = A_i[d + (l - max_lag)]: B_i[d] = M[d - shift] <=> <A_i[. + shift], M>
        a_lag = np.stack([pad[:, l:l + d] for l in range(n_lag)])
        m = tunnel.frames[lo:hi + 1]
        self.n_j = m.shape[0]
        self.g = (a_lag.reshape(n_lag * c, d) @ m.reshape(-1, d).T).ravel()  # [(lag, i), (j, k)]
        self.c = c
        i = np.arange(c)
        self.base_i = (i * self.n_j * c)[None, :]
        self.lag_stride = c * self.n_j * c
        self.evaluations = 0

    def score(self, x, y, yaw, roll, pitch, min_overlap: int):
        """(r, u) for hypothesis vehicle poses (P,); r = -1 where u < min_overlap."""
        lk = self.map.lookup(x, y, yaw, roll, pitch, self.j_ref)
        inside = lk.inside & (lk.j >= self.lo) & (lk.j < self.hi)
        jr = np.clip(lk.j - self.lo, 0, self.n_j - 2)
        s = np.clip(lk.shift, -self.max_lag, self.max_lag - 1e-9)
        l0 = np.floor(s)
        f = s - l0
        c = self.c
        idx = (l0.astype(np.int64) + self.max_lag) * self.lag_stride + self.base_i + jr * c + lk.k
        g, t, w = self.g, lk.t, lk.w
        corners = ((1 - t) * (1 - w), 0), ((1 - t) * w, 1), (t * (1 - w), c), (t * w, c + 1)
        num = np.zeros_like(t)
        ls = self.lag_stride
        for wt, off in corners:
            num += wt * ((1 - f) * g[idx + off] + f * g[idx + off + ls])
        num = np.where(inside, num, 0.0).sum(axis=1)
        eb = np.where(inside, self.map.predicted_energy(lk), 0.0).sum(axis=1)
        ea = (self.a2[None, :] * inside).sum(axis=1)
        u = inside.sum(axis=1)
        r = num / np.sqrt(np.maximum(ea * eb, 1e-12))
        r = np.where(u >= max(min_overlap, 1), r, -1.0)
        self.evaluations += int(np.size(r))
        return r, u


class CorrelationLocalizer:
    """Localize single LGPR sweeps against an ``LgprMap`` (thesis 5.4.2)."""

    def __init__(self, tunnel: LgprMap, config: CorrelationConfig | dict | None = None):
        self.map = tunnel
        self.cfg = config if isinstance(config, CorrelationConfig) else CorrelationConfig.from_dict(config)
        self.rng = np.random.default_rng(self.cfg.seed)
        g = tunnel.geometry
        # footprints lie within half the array (+ yaw) of the array centre, which the search moves
        self._reach = float(g.array_width_m / 2.0 * np.sin(np.radians(10.0)) + 0.2)

    # -- public ---------------------------------------------------------------------------------
    def localize(self, frame, prior, levels=None) -> Fix:
        """Best pose for one .gmr sweep (C, D) near ``prior`` (x, y, yaw[, roll, pitch]) of the
        vehicle origin. ``levels`` (names or SearchLevel) restricts the escalation."""
        g = self.map.geometry
        frame = np.asarray(frame)
        if frame.shape != (g.n_channels, g.n_bins):
            return self._no_fix(prior, f"frame shape {frame.shape}, expected ({g.n_channels}, {g.n_bins})")
        prior = np.asarray(prior, dtype=np.float64).ravel()
        if prior.size not in (3, 5) or not np.all(np.isfinite(prior)):
            return self._no_fix(prior, "prior must be 3 or 5 finite values (x, y, yaw[, roll, pitch])")
        if not np.issubdtype(frame.dtype, np.number) or np.issubdtype(frame.dtype, np.complexfloating):
            return self._no_fix(prior, f"frame dtype {frame.dtype}, expected int8 GMR or real-valued counts")
        if np.issubdtype(frame.dtype, np.floating) and not (np.abs(frame) <= MAX_ABS_VALUE).all():
            n_bad = int((~np.isfinite(frame)).sum())
            return self._no_fix(prior, f"frame has {n_bad} NaN or inf values" if n_bad else
                                f"frame has values beyond +-{MAX_ABS_VALUE:g}")
        if not np.any(frame):
            return self._no_fix(prior, "empty frame (all zeros)")
        x0, y0, yaw0 = prior[:3]
        roll0, pitch0 = (prior[3], prior[4]) if prior.size == 5 else (0.0, 0.0)
        ax0, ay0 = g.array_centre(x0, y0, yaw0)
        chosen = self._levels(levels)
        span = max(max(lv.along_m, lv.lateral_m) for lv in chosen) + self._reach
        j_ref = int(self.map.nearest(ax0, ay0))
        if np.hypot(*(self.map.centre[j_ref] - (ax0, ay0))) > span + g.array_width_m:
            return self._no_fix(prior, f"prior is {np.hypot(*(self.map.centre[j_ref] - (ax0, ay0))):.1f} m from the "
                                       f"map, beyond the search region (+-{span - self._reach:.1f} m)")
        lo, hi = self.map.arc_window(j_ref, span, span)
        scorer = _Scorer(self.map, frame, lo, hi, self.cfg.max_lag_bins, j_ref)
        frame_of = (ax0, ay0, yaw0, roll0, pitch0)

        best, valid = None, None  # best overall (reported on no fix) and best acceptable fix
        for lv in chosen:
            r, q, u = self._swarm(scorer, lv, frame_of)
            cand = (r, q, u, lv)
            if best is None or r > best[0]:
                best = cand
            acceptable = r >= lv.min_correlation and u >= max(self.cfg.min_overlap, lv.min_overlap)
            if acceptable and (valid is None or r > valid[0] + self.cfg.escalation_margin):
                valid = cand
            if r >= lv.accept:
                break
        r, q, u, lv = valid or best
        # the reason is judged on the search result itself, before the yaw polish moves r and u
        status, reason = OK, ""
        if not np.isfinite(r):
            status, reason = NO_FIX, f"correlation {r} is not finite"
        elif u < self.cfg.min_overlap:
            status, reason = NO_FIX, f"overlap u={u} < min_overlap={self.cfg.min_overlap}"
        elif valid is None:
            floor = max(self.cfg.min_overlap, lv.min_overlap)
            status, reason = NO_FIX, (f"correlation {r:.3f} below min_correlation of level {lv.name!r} "
                                      f"({lv.min_correlation})" if r < lv.min_correlation else
                                      f"overlap u={u} below level {lv.name!r}'s floor {floor}")
        if self.cfg.yaw_polish_deg > 0:
            r, q, u = self._polish_yaw(scorer, lv, frame_of, r, q, u)
            if status == OK and u < self.cfg.min_overlap:
                status, reason = NO_FIX, f"overlap u={u} < min_overlap={self.cfg.min_overlap} after the yaw polish"
        pose = self._pose(q[None, :], frame_of, lv)
        x, y, yaw, roll, pitch = (float(v[0]) for v in pose)
        name = lv.name
        return Fix(x, y, float(wrap_to_pi(yaw)), roll, pitch, status, reason, correlation=float(r), overlap=int(u),
                   evaluations=scorer.evaluations, level=name)

    # -- internals ------------------------------------------------------------------------------
    def _levels(self, levels):
        if levels is None:
            return list(self.cfg.levels)
        by_name = {lv.name: lv for lv in self.cfg.levels}
        unknown = [lv for lv in levels if not isinstance(lv, SearchLevel) and lv not in by_name]
        if unknown:
            raise ConfigError(f"levels: unknown level(s) {unknown}; configured {sorted(by_name)}")
        out = [lv if isinstance(lv, SearchLevel) else by_name[lv] for lv in levels]
        if not out:
            raise ConfigError("levels: empty; expected at least one search level")
        return out

    def _no_fix(self, prior, reason: str) -> Fix:
        p = np.full(5, np.nan)
        pr = np.asarray(prior, dtype=np.float64).ravel()[:5]
        p[:pr.size] = pr
        return Fix(*(float(v) for v in p), status=NO_FIX, reason=reason)

    @staticmethod
    def _scale(lv: SearchLevel) -> np.ndarray:
        return np.array([lv.along_m, lv.lateral_m, lv.yaw_rad, lv.roll_rad, lv.pitch_rad])

    def _pose(self, q, frame_of, lv: SearchLevel):
        """Normalised particles (P, 5) -> vehicle poses (x, y, yaw, roll, pitch), each (P,).

        Particles move the array centre (along, lateral in the prior's heading) and rotate about
        it, which decouples yaw from translation (the array is 1.1 m behind the rear axle)."""
        ax0, ay0, yaw0, roll0, pitch0 = frame_of
        d = q * self._scale(lv)
        c, s = np.cos(yaw0), np.sin(yaw0)
        ax = ax0 + c * d[:, 0] - s * d[:, 1]
        ay = ay0 + s * d[:, 0] + c * d[:, 1]
        yaw = yaw0 + d[:, 2]
        x, y = self.map.geometry.vehicle_from_array(ax, ay, yaw)
        return x, y, yaw, roll0 + d[:, 3], pitch0 + d[:, 4]

    def _polish_yaw(self, scorer, lv, frame_of, r, q, u):
        """Yaw is weakly observable in one sweep (edge channels move 1.3 cm per degree): sample it
        about the best array centre and take the vertex of a parabola through the samples."""
        step = np.radians(self.cfg.yaw_polish_deg) / lv.yaw_rad
        offs = np.arange(-3, 4) * step
        cand = np.repeat(q[None, :], offs.size, axis=0)
        cand[:, 2] = q[2] + offs
        rs, us = self._eval(scorer, cand, frame_of, lv)
        if np.any(rs < -0.5):
            return r, q, u
        a, b, _ = np.polyfit(offs, rs, 2)
        if a >= 0:
            return r, q, u
        dq = float(np.clip(-b / (2 * a), offs[0], offs[-1]))
        best = q.copy()
        best[2] = q[2] + dq
        # r of the vertex is not evaluated again (the profile is flat to < 0.01 over +-2 deg):
        # the reported r is the best evaluated one, the overlap that of the nearest sample
        k = int(np.argmin(np.abs(offs - dq)))
        return max(r, float(rs.max())), best, int(us[k])

    def _eval(self, scorer, q, frame_of, lv):
        return scorer.score(*self._pose(q, frame_of, lv), self.cfg.min_overlap)

    def _swarm(self, scorer: _Scorer, lv: SearchLevel, frame_of):
        """Particle swarm over the normalised region [-1, 1]^5 of level ``lv``; returns (r, q, u)."""
        cfg, rng, n = self.cfg, self.rng, lv.particles
        if lv.lattice_step_m > 0:
            ga = np.arange(-lv.along_m, lv.along_m + 1e-9, lv.lattice_step_m) / lv.along_m
            gl = np.arange(-lv.lateral_m, lv.lateral_m + 1e-9, lv.lattice_step_m) / lv.lateral_m
            qa, ql = np.meshgrid(ga, gl, indexing="ij")
            lattice = np.zeros((qa.size, 5))
            lattice[:, 0], lattice[:, 1] = qa.ravel(), ql.ravel()
            r_lat, u_lat = self._eval(scorer, lattice, frame_of, lv)
            top = np.argsort(-r_lat)[:n]
            q, r, u = lattice[top], r_lat[top], u_lat[top]
        else:
            q = rng.uniform(-1.0, 1.0, (n, 5))
            q[0] = 0.0  # the prior itself
            r, u = self._eval(scorer, q, frame_of, lv)
        v = rng.uniform(-0.1, 0.1, q.shape)
        pbest, pr, pu = q.copy(), r.copy(), u.copy()
        for _ in range(lv.iterations):
            b = int(np.argmax(pr))
            r1, r2 = rng.random(q.shape), rng.random(q.shape)
            v = cfg.inertia * v + cfg.cognitive * r1 * (pbest - q) + cfg.social * r2 * (pbest[b] - q)
            np.clip(v, -cfg.max_velocity, cfg.max_velocity, out=v)
            q = np.clip(q + v, -1.0, 1.0)
            r, u = self._eval(scorer, q, frame_of, lv)
            better = r > pr
            pbest[better], pr[better], pu[better] = q[better], r[better], u[better]
        b = int(np.argmax(pr))
        return float(pr[b]), pbest[b], int(pu[b])


# ---- causal run along a target run (thesis 6.3.1) ---------------------------------------------
@dataclass(frozen=True)
class RunConfig(TrackerConfig):
    """How ``localize_run`` drives the localizer, and its tracker's settings (TrackerConfig of
    src.runtime.lgpr.tracking); values and reasons in configs/estimator/lgpr_correlation.yaml."""

    map_poses: str = "ground_truth"
    every: int = 1  # localize every k-th sweep (1: all, the sensor's 126 Hz)
    max_frames: int = 0  # 0: the whole run
    track_levels: tuple = ("tracking", "local")
    gps_levels: tuple = ("local", "wide")
    # the tracker as measured for this localizer (TrackerConfig's defaults are the plain one)
    velocity_outlier_m: float | None = 0.2
    yaw_smoothing: float = 0.2
    yaw_rate_window_s: float = 0.75


def split_config(cfg, where: str = CONFIG_FILE):
    """One flat mapping (the YAML's keys) -> (CorrelationConfig, RunConfig)."""
    if isinstance(cfg, CorrelationConfig):
        return cfg, RunConfig()
    d = dict(cfg or {})
    run_names = {f.name for f in fields(RunConfig)}
    names = run_names | {f.name for f in fields(CorrelationConfig)}
    if set(d) - names:
        raise ConfigError(f"{where}: unknown keys {sorted(set(d) - names)}; expected some of {sorted(names)}")
    run = {k: v for k, v in d.items() if k in run_names}
    loc = {k: v for k, v in d.items() if k not in run_names}
    return CorrelationConfig.from_dict(loc, where), from_mapping(RunConfig, run, where)


def localize_run(map_run, target_run, cfg=None, odometry: Odometry | None = None) -> dict:
    """Localize every sweep of ``target_run`` against ``map_run``, causally; per-frame estimates.

    ``map_run``: an ``LgprMap`` or a packed GROUNDED run (``open_packed``; poses from
    ``cfg.map_poses``). ``target_run``: a packed run whose poses table has timestamp and the LGPR
    unit's GPS columns lgpr_utm_x, lgpr_utm_y, lgpr_yaw (the array pose, ~1.2 m error). Ground
    truth of the target is never read. ``cfg``: a mapping with the keys of CorrelationConfig and
    RunConfig (configs/estimator/lgpr_correlation.yaml), or None for the defaults. ``odometry``:
    the target run's wheel encoders and IMU, for ``fusion: ekf`` (the dual EKF of 5.4.3).

    The tracker (``src.runtime.lgpr.tracking``) gives each sweep its prior: while tracking, the
    motion model's prediction, searched with ``track_levels``; at the start and after
    ``lost_after_s`` without a fix, the unit's GPS fix of the sweep, searched with ``gps_levels``.
    The tracked point is the array centre, about which the search moves.

    Returns a dict of equal-length arrays, one row per localized sweep: frame_id, timestamp,
    x, y, yaw (vehicle origin, map frame), roll, pitch, correlation, overlap, ok (bool), status,
    reason, level, evaluations, prior ('gps' or 'track'). On a "no fix" sweep x, y, yaw are the
    motion model's prediction (what a consumer coasts on) and ok is False.
    """
    loc_cfg, run_cfg = split_config(cfg)
    tunnel = map_run if isinstance(map_run, LgprMap) else LgprMap.from_packed(map_run, run_cfg.map_poses)
    g = tunnel.geometry
    poses = target_run.poses
    missing = [c for c in ("timestamp", "lgpr_utm_x", "lgpr_utm_y", "lgpr_yaw") if c not in poses]
    if missing:
        raise ValueError(f"target run: poses lack {missing}; localize_run needs the LGPR unit's GPS columns")
    frames = target_run.frames("gmr")
    t_all = np.asarray(poses["timestamp"], dtype=np.float64)
    ids = np.asarray(poses["frame_id"]).astype(np.int64) if "frame_id" in poses else np.arange(t_all.size)
    gx, gy = g.vehicle_from_array(poses["lgpr_utm_x"], poses["lgpr_utm_y"], poses["lgpr_yaw"])
    gyaw = np.asarray(poses["lgpr_yaw"], dtype=np.float64)
    sel = np.arange(0, t_all.size, max(int(run_cfg.every), 1))
    if run_cfg.max_frames:
        sel = sel[:run_cfg.max_frames]
    localizer = CorrelationLocalizer(tunnel, loc_cfg)
    tracker = Tracker(run_cfg, lever_m=(g.lever_x_m, g.lever_y_m), odometry=odometry)
    rows = []
    for i in sel:
        t = t_all[i]
        pred = tracker.predict(t, (gx[i], gy[i], gyaw[i]))
        levels = run_cfg.track_levels if pred.source == "track" else run_cfg.gps_levels
        fix, (x, y, yaw) = tracker.update(localizer.localize(frames[i], pred.pose, list(levels)))
        rows.append((ids[i], t, float(x), float(y), float(wrap_to_pi(yaw)), fix.roll, fix.pitch, fix.correlation,
                     fix.overlap, fix.ok, fix.status, fix.reason, fix.level, fix.evaluations, pred.source))
    names = ("frame_id", "timestamp", "x", "y", "yaw", "roll", "pitch", "correlation", "overlap", "ok", "status",
             "reason", "level", "evaluations", "prior")
    cols = list(zip(*rows)) if rows else [[] for _ in names]
    return {n: np.asarray(c) for n, c in zip(names, cols)}


def write_estimates_csv(estimates: dict, path, only_fixes: bool = False) -> None:
    """Write ``timestamp,x,y,yaw`` (the format ``evaluate.py benchmark.estimator=files`` reads).

    Atomic (``src.utils.atomic``): killed mid-write, the path holds the old file or none, never
    a prefix of the rows. Every row ends in a newline, which the reader
    (``src.evaluation.grounded.read_estimates_csv``) checks to find a file cut mid-row."""
    keep = estimates["ok"].astype(bool) if only_fixes else np.ones(len(estimates["timestamp"]), dtype=bool)
    data = np.column_stack([estimates[k][keep].astype(np.float64) for k in ("timestamp", "x", "y", "yaw")])
    with atomic_open(path, "w", newline="\n") as fh:
        np.savetxt(fh, data, delimiter=",", header="timestamp,x,y,yaw", comments="", fmt="%.6f")
