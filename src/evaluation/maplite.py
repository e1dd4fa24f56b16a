"""The MapLite benchmark of thesis 3.4.3-3.4.4 in the closed-loop world (src/sim/maplite/).

- ``run_benchmark`` (`python evaluate.py benchmark=maplite`): Table 3.2 on a ~1.2 km test route
  (precision = RMSD between two runs, accuracy = RMSE against the reference path = the true
  centreline of the route, interventions per km) for the reference driver, MapLite and the four
  ablations of 3.4.4; Fig. 3-5 (map RMSE before/after registration over time); the random-
  destination test (>= 16 km, >= 100 intersections); a picture of one run; ``maplite.json``.

(`python simulate.py world=maplite`, one random-destination drive, is src.sim.maplite.generate.)

Every MapLite configuration runs with the same latency model (src/sim/maplite/latency.py: perception, then
100 ms when A* ran or 1.5 ms for fast_update, 3.3.4, in a serial pipeline that skips scans when
busy); the ablation 'no_smart_replanning' runs A* on every map update, so it pays 100 ms on every
scan, falls behind the 10 Hz lidar and drives on older paths.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from src.maps.sd_map import resample_polyline
from src.runtime.maplite.stack import StackParams
from src.runtime.maplite.planning.road_graph import RouteError
from src.sim.maplite.closed_loop import (
    RunLog,
    Scenario,
    drive,
    random_goal_sampler,
    start_pose_towards,
)
from src.sim.maplite.generate import load_scenario, plot_run, single_thread
from src.utils.atomic import atomic_write_text
from src.utils.config import from_mapping
from src.utils.paths import display_path

ABLATIONS = {
    "maplite": {},
    "no_registration": {"registration": False},
    "no_variational_planner": {"variational": False},
    "neither": {"registration": False, "variational": False},
    "no_smart_replanning": {"smart_replanning": False},
}


def pick_test_route(sc: Scenario, rng, length=(1000.0, 1500.0), min_intersections=8, tries=400,
                    start_offset: float = 30.0):
    """A route of the given length with the most intersections among random node pairs.

    The start is moved ``start_offset`` m along the route (ours): a node is often an intersection
    and the thesis's test route starts on a road, not inside a junction, where the first seconds
    (GPS-only map pose, registration still converging) would coincide with a sharp turn.
    """
    ids = list(sc.map.nodes)
    best = None
    for _ in range(tries):
        a, b = rng.choice(len(ids), 2, replace=False)
        pa, pb = sc.map.nodes[ids[a]].xy, sc.map.nodes[ids[b]].xy
        try:
            start, L = start_pose_towards(sc, pa, pb)
            r = sc.graph.plan(pa, start[2], pb)
        except RouteError:
            continue
        if not (length[0] <= r.length <= length[1]):
            continue
        n_int = sum(1 for n in r.nodes if n in sc.intersections)
        if best is None or n_int > best[3]:
            best = (start, pb, r, n_int)
        if n_int >= min_intersections + 4:
            break
    if best is None:
        raise RouteError(f"no route of {length} m found on {sc.map.source}")
    start, pb, r, _ = best
    if start_offset > 0 and r.length > 2 * start_offset:
        i = int(np.searchsorted(r.s, start_offset))
        d = r.points[i + 5] - r.points[i]
        r = sc.graph.plan(r.points[i], float(np.arctan2(d[1], d[0])), pb)       # on along the same route
        true = sc.true_route(r.points, 1.0)
        d = true[5] - true[0]
        start = np.array([true[0, 0], true[0, 1], np.arctan2(d[1], d[0])])
    return start, pb, r, sum(1 for n in r.nodes if n in sc.intersections)


def path_rmse(path: np.ndarray, reference: np.ndarray) -> float:
    """RMS of each path point's distance to the reference polyline (densely resampled)."""
    ref = resample_polyline(reference, 0.1)
    d, _ = cKDTree(ref).query(path)
    return float(np.sqrt(np.mean(d ** 2)))


# ---- worker plumbing: the scenario is built once and inherited by forked workers ------------
_SC: Scenario | None = None
_PARTS: dict = {}


def _run_job(job):
    single_thread()
    kind, stack_cfg, seed, kw = job
    params = StackParams.from_dict(stack_cfg)
    t0 = time.perf_counter()
    log = drive(_SC, driver=kind, params=params, seed=seed, sim=_PARTS["sim"], sensors=_PARTS["sensors"],
                vehicle=_PARTS["vehicle"], **kw)
    return log, time.perf_counter() - t0


def _map_jobs(jobs, workers):
    if workers <= 1 or len(jobs) == 1:
        return [_run_job(j) for j in jobs]
    with mp.get_context("fork").Pool(min(workers, len(jobs))) as pool:
        return pool.map(_run_job, jobs, chunksize=1)


def _prepare(bench: MapLiteBenchmarkKeys):
    global _SC, _PARTS
    single_thread()
    _SC, _PARTS = load_scenario(bench.scenario, int(bench.seed))
    StackParams.from_dict(bench.stack)          # validate before any run
    return _SC, int(bench.seed)


# ---- plotting ----------------------------------------------------------------------------
def plot_rmse(log: RunLog, path: Path, t_max: float = 380.0) -> None:
    """Fig. 3-5 over the first ``t_max`` s of driving (the thesis shows 380 s), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(log.rmse_t)
    k = t <= t_max
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(t[k], np.array(log.rmse_before)[k], "b-", label="odometry only (before registration)")
    ax.semilogy(t[k], np.array(log.rmse_after)[k], "g-", label="after topometric registration")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("map RMSE in sensor range (m)")
    ax.set_title(f"Fig. 3-5: map RMSE before and after registration (first {t_max:.0f} s)")
    ax.legend()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


@dataclass(frozen=True)
class MapLiteBenchmarkKeys:
    """The keys of configs/benchmark/maplite.yaml, their only source (its comments say what each
    means): a key not here is a misspelling, a key missing an error."""

    name: str
    scenario: dict
    stack: dict
    output: str
    seed: int
    route_length: tuple
    route_min_intersections: int
    random_km: float
    random_min_intersections: int
    random_seed_offsets: tuple
    min_goal_distance: float
    ablations: tuple
    full_replan_latency_s: float
    fast_update_latency_s: float
    perception_latency_s: float
    workers: int


def run_benchmark(cfg_dict: dict | None = None, **kwargs) -> dict:
    """`python evaluate.py benchmark=maplite`: Table 3.2, Fig. 3-5, random destinations, picture."""
    bench = from_mapping(MapLiteBenchmarkKeys, {**(cfg_dict or {}), **kwargs}, "configs/benchmark/maplite.yaml")
    sc, seed = _prepare(bench)
    out = Path(bench.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    route_length = tuple(float(x) for x in bench.route_length)
    route_min_intersections = int(bench.route_min_intersections)
    start, goal, route, n_int = pick_test_route(sc, rng, route_length, route_min_intersections)
    reference_path = sc.true_route(route.points)
    base = dict(bench.stack or {})
    latency = {"full_replan_latency": float(bench.full_replan_latency_s),
               "fast_update_latency": float(bench.fast_update_latency_s),
               "perception_latency": float(bench.perception_latency_s)}
    _PARTS["sim"] = replace(_PARTS["sim"], **latency)     # emulated compute time of every MapLite run
    names = list(bench.ablations)
    unknown = [n for n in names if n != "reference" and n not in ABLATIONS]
    if unknown:
        raise ValueError(f"benchmark.ablations: {unknown}; expected some of {['reference', *ABLATIONS]}")
    jobs, keys = [], []
    for name in names:
        stack = dict(base, **ABLATIONS.get(name, {}))
        kind = "reference" if name == "reference" else "maplite"
        for run in range(2):
            jobs.append((kind, stack, 1000 * seed + 10 * run + 1, {"start_pose": start, "goals": [goal]}))
            keys.append((name, run))
    random_km = float(bench.random_km)
    sampler = random_goal_sampler(sc, float(bench.min_goal_distance))
    offsets = [int(o) for o in bench.random_seed_offsets] if random_km > 0 else []
    if offsets and offsets[0] != 0:
        raise ValueError(f"benchmark.random_seed_offsets: {offsets}; expected a list starting with 0 "
                         "(the benchmark's own random run, reported as random_destinations)")
    for o in reversed(offsets):
        # offset 0 uses the test route's rng as it stands; offset o replays that recipe from seed + o
        r_rng, r_route = rng, route
        if o:
            r_rng = np.random.default_rng(seed + o)
            r_route = pick_test_route(sc, r_rng, route_length, route_min_intersections)[2]
        g0 = sampler(r_rng, np.array([*r_route.points[0], 0.0]))
        s0, _ = start_pose_towards(sc, r_route.points[0], g0)
        jobs.insert(0, ("maplite", dict(base), seed + o + 7, {"start_pose": s0, "goals": [g0], "min_km": random_km,
                                                         "goal_sampler": sampler,
                                                         "min_intersections": int(bench.random_min_intersections)}))
        keys.insert(0, ("random", o))
    t0 = time.perf_counter()
    results = _map_jobs(jobs, int(bench.workers))
    logs = {k: r[0] for k, r in zip(keys, results)}
    walls = {f"{k[0]}/{k[1]}": round(r[1], 1) for k, r in zip(keys, results)}

    table = {}
    for name in names:
        a, b = logs[(name, 0)], logs[(name, 1)]
        pa, pb = np.array(a.true_xy), np.array(b.true_xy)
        km = (a.distance_m + b.distance_m) / 1000
        table[name] = {"precision_m": path_rmse(pb, pa), "accuracy_m": float(np.mean([path_rmse(pa, reference_path),
                                                                                        path_rmse(pb, reference_path)])),
                       "interventions_per_km": (len(a.interventions) + len(b.interventions)) / max(km, 1e-9),
                       "goals_reached": a.goals_reached + b.goals_reached, "km": km}
    report = {"table_3_2": table, "test_route": {"length_m": route.length, "intersections": n_int}}
    ml = logs[("maplite", 0)] if ("maplite", 0) in logs else None
    rmse_logs = [logs[k] for k in logs if k[0] in ("maplite", "random")]
    rb = np.concatenate([np.array(l.rmse_before) for l in rmse_logs])
    ra = np.concatenate([np.array(l.rmse_after) for l in rmse_logs])
    ok = np.isfinite(rb) & np.isfinite(ra)
    report["registration_rmse_reduction"] = float(1 - ra[ok].mean() / rb[ok].mean()) if ok.any() else None
    report["registration_max_rmse_reduction"] = float(1 - ra[ok].max() / rb[ok].max()) if ok.any() else None
    report["registration_rmse_m"] = {"before_mean": float(rb[ok].mean()), "after_mean": float(ra[ok].mean())}
    if ("random", 0) in logs:        # as Fig. 3-5: the first 380 s of one drive
        rl = logs[("random", 0)]
        k = np.array(rl.rmse_t) <= 380.0
        b, a = np.array(rl.rmse_before)[k], np.array(rl.rmse_after)[k]
        f = np.isfinite(a) & np.isfinite(b)
        report["registration_first_380s"] = {"before_mean": float(b[f].mean()), "after_mean": float(a[f].mean()),
                                             "reduction": float(1 - a[f].mean() / b[f].mean()),
                                             "max_reduction": float(1 - a[f].max() / b[f].max())}
    if ("random", 0) in logs:
        rl = logs[("random", 0)]
        report["random_destinations"] = {"km": rl.distance_m / 1000, "intersections": len(rl.traversals),
                                         "interventions": len(rl.interventions), "goals_reached": rl.goals_reached,
                                         "goals_failed": rl.goals_failed, "faults": len(rl.faults), "aborted": rl.aborted}
        report["random_destinations_by_seed"] = {
            str(o): {"km": logs[("random", o)].distance_m / 1000, "intersections": len(logs[("random", o)].traversals),
                     "interventions": len(logs[("random", o)].interventions),
                     "goals_reached": logs[("random", o)].goals_reached, "goals_failed": logs[("random", o)].goals_failed,
                     "aborted": logs[("random", o)].aborted} for o in offsets}
        plot_run(sc, rl, out.parent / "maplite_random_destinations.png",
                 f"MapLite random destinations: {rl.distance_m / 1000:.1f} km, {len(rl.traversals)} intersections, "
                 f"{len(rl.interventions)} interventions")
        plot_rmse(rl, out.parent / "maplite_fig3_5.png")
    if ml is not None:
        plot_run(sc, ml, out.parent / "maplite_run.png", "MapLite on the test route: SD map, true road, driven and odometry paths")
    report["wall_s"] = {"total": round(time.perf_counter() - t0, 1), **walls}
    report["map"] = display_path(sc.map.source)
    report["config"] = {k: getattr(bench, k) for k in ("seed", "route_length", "route_min_intersections", "random_km",
                                                    "full_replan_latency_s", "fast_update_latency_s",
                                                    "perception_latency_s")}
    atomic_write_text(out, json.dumps(report, indent=2, default=float))
    _write_table(report, out.with_suffix(".md"))
    return report


def _write_table(report: dict, path: Path) -> None:
    lines = ["| | Precision (m) | Accuracy (m) | Interventions/km |", "|---|---|---|---|"]
    for name, row in report["table_3_2"].items():
        lines.append(f"| {name} | {row['precision_m']:.2f} | {row['accuracy_m']:.2f} | {row['interventions_per_km']:.2f} |")
    rd = report.get("random_destinations")
    lines.append("")
    lines.append(f"Registration map-RMSE reduction: {report['registration_rmse_reduction']:.3f}")
    f = report.get("registration_first_380s")
    if f:
        lines.append(f"First 380 s (Fig. 3-5): RMSE {f['before_mean']:.2f} m -> {f['after_mean']:.2f} m, "
                     f"reduction {f['reduction']:.3f} (max {f['max_reduction']:.3f})")
    if rd:
        lines.append(f"Random destinations: {rd['km']:.1f} km, {rd['intersections']} intersections, "
                     f"{rd['interventions']} interventions")
        for o, r in report.get("random_destinations_by_seed", {}).items():
            if o != "0":
                lines.append(f"- seed offset +{o}: {r['km']:.1f} km, {r['intersections']} intersections, "
                             f"{r['interventions']} interventions, {r['goals_reached']} goals reached, "
                             f"{r['goals_failed']} given up")
    atomic_write_text(path, "\n".join(lines) + "\n")
