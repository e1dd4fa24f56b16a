"""Speed of MapLite's parts (thesis 3.3.3-3.3.5, 5.4.3): medians on one core.

`python experiments/bench_maplite.py` -> experiments/results/bench_maplite.json

- registration update (goal <= 5 ms; thesis 20 ms), one scan of 2500 labelled points, s = 300
- fast_update of a 2 km route (goal <= 0.2 ms; thesis 1.5 ms) vs full A* on the same route
- full A* on the largest OSM extract (test.osm.pbf), ours vs networkx, same node pairs (and ours with
  the default junction turn limit, a search over directed edges)
- variational planner (goal <= 50 ms)
- EKF step: predict + wheel-speed update (goal <= 100 us)
Ratios are against the goal and against the thesis's figure in the same run.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from src.utils.paths import real_data_dir  # noqa: E402

REAL = real_data_dir()


def median_time(fn, n=50, warm=3) -> float:
    for _ in range(warm):
        fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main() -> dict:
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})   # one core
    except (AttributeError, OSError):
        pass
    from src.maps import read_osm
    from src.runtime.ekf import make_local_ekf
    from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
    from src.runtime.maplite.localization.registration import TopometricRegistration
    from src.runtime.maplite.planning.replanner import FastReplanner, fast_update
    from src.runtime.maplite.planning.road_graph import RoadGraph
    from src.runtime.maplite.planning.variational_planner import VariationalPlanner
    from src.sim.maplite.closed_loop import Scenario, start_pose_towards
    from src.sim.maplite.sensors import Lidar, SensorParams
    from tests.helpers.networkx_reference import networkx_astar_length

    res = {}
    t = time.perf_counter()
    sd = read_osm(REAL / "sd_maps" / "test.osm.pbf", largest_component=True)
    res["read_osm_pbf_s"] = time.perf_counter() - t
    t = time.perf_counter()
    dmap = RoadDistanceMap(sd, cell=0.5)
    res["distance_transform_s"] = time.perf_counter() - t
    res["distance_transform_km2"] = float(np.prod(dmap.shape) * 0.25 / 1e6)
    sc = Scenario(sd, seed=0)
    rng = np.random.default_rng(0)
    nodes = list(sd.nodes)

    # registration
    from src.runtime.maplite.planning.road_graph import RouteError
    for i in range(5, 300):                     # a start/goal pair with a route between them
        a, goal = sd.nodes[nodes[i]].xy, sd.nodes[nodes[-i]].xy
        try:
            start, _ = start_pose_towards(sc, a, goal)
            break
        except RouteError:
            continue
    lidar = Lidar(sc.roads, SensorParams(), rng)
    scans = [lidar.scan(start) for _ in range(10)]
    reg = TopometricRegistration(sc.dmap, start, seed=0)
    k = [0]

    def reg_step():
        pts, lab, _ = scans[k[0] % 10]
        k[0] += 1
        reg.pose = start.copy()
        reg.update(np.zeros(3), pts, lab)
    res["registration_update_ms"] = median_time(reg_step, 100) * 1e3

    # A*: ours vs networkx on the largest extract. Costs are compared with the turn limit off
    # (max_turn_deg=180: plain shortest paths, as networkx's); the default's turn rule is timed too.
    g = RoadGraph(sd)
    g_plain = RoadGraph(sd, max_turn_deg=180.0)
    pairs = [tuple(rng.choice(nodes, 2, replace=False)) for _ in range(30)]
    ours, turns, nx_t, agree = [], [], [], 0
    for u, v in pairs:
        t = time.perf_counter()
        try:
            _, c = g_plain.astar({u: 0.0}, {v: 0.0})
        except Exception:
            c = None
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        try:
            g.astar({u: 0.0}, {v: 0.0})
        except Exception:
            pass
        turns.append(time.perf_counter() - t)
        t = time.perf_counter()
        try:
            c2 = networkx_astar_length(g, u, v)
        except Exception:
            c2 = None
        nx_t.append(time.perf_counter() - t)
        agree += (c is None and c2 is None) or (c is not None and c2 is not None and abs(c - c2) < 1e-6)
    res["astar_ms_ours"] = float(np.median(ours) * 1e3)
    res["astar_ms_ours_turn_limited"] = float(np.median(turns) * 1e3)
    res["astar_ms_networkx_incl_graph_build"] = float(np.median(nx_t) * 1e3)
    res["astar_agree"] = f"{agree}/{len(pairs)}"
    rp = FastReplanner(g)
    pose = np.array([*a, start[2]])
    res["route_plan_full_ms"] = median_time(lambda: g.plan(a, start[2], goal), 30) * 1e3
    rp.step(goal, pose, np.zeros(3))
    res["route_length_m"] = rp.route.length
    T = np.array([1.0, -2.0, 0.01])
    res["fast_update_ms"] = median_time(lambda: fast_update(rp.route, T), 200) * 1e3
    res["algorithm1_step_ms"] = median_time(lambda: rp.step(goal, pose, T), 200) * 1e3

    # variational planner on real scans from the world
    vp = VariationalPlanner()
    from src.geometry.se2 import to_frame
    ref = to_frame(start, sc.true_route(rp.route.points))

    def vplan():
        pts, lab, _ = scans[k[0] % 10]
        k[0] += 1
        vp.plan(pts, lab, ref)
    res["variational_planner_ms"] = median_time(vplan, 30) * 1e3

    # EKF
    f = make_local_ekf()
    tt = [0.0]

    def ekf_step():
        tt[0] += 0.01
        f.update_wheel_speed(tt[0], 2.0)
    res["ekf_step_us"] = median_time(ekf_step, 2000) * 1e6

    res["ratios"] = {
        "registration_vs_goal_5ms": res["registration_update_ms"] / 5.0,
        "registration_vs_thesis_20ms": res["registration_update_ms"] / 20.0,
        "fast_update_vs_goal_0.2ms": res["fast_update_ms"] / 0.2,
        "fast_update_vs_thesis_1.5ms": res["fast_update_ms"] / 1.5,
        "full_plan_vs_fast_update": res["route_plan_full_ms"] / res["fast_update_ms"],
        "astar_networkx_vs_ours": res["astar_ms_networkx_incl_graph_build"] / res["astar_ms_ours"],
        "variational_vs_goal_50ms": res["variational_planner_ms"] / 50.0,
        "ekf_vs_goal_100us": res["ekf_step_us"] / 100.0,
    }
    out = ROOT / "experiments" / "results" / "bench_maplite.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
