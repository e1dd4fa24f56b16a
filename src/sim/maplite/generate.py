"""`python simulate.py world=maplite`: MapLite driving to random destinations in the closed-loop world (thesis 3.4).

A real OSM network is the SD map, the true roads are it displaced by a smooth random field
(src.sim.maplite.world), and the stack drives from a GPS start to random goals for ``km``; writes
``maplite_sim.json`` (the run's summary) and ``maplite_sim.png`` (a picture of the run) into
``root``. ``load_scenario`` (the world from ``configs/maplite/world.yaml``) and ``plot_run`` are
shared with the MapLite benchmark (src/evaluation/maplite.py, thesis 3.4.3-3.4.4).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from src.maps import read_osm
from src.maps.osm_reader import DRIVABLE
from src.runtime.maplite.stack import StackParams
from src.sim.maplite.closed_loop import RunLog, Scenario, SimParams, drive, random_goal_sampler, start_pose_towards
from src.sim.maplite.sensors import SensorParams
from src.sim.maplite.vehicle import VehicleParams
from src.sim.maplite.world import WorldParams
from src.utils.atomic import atomic_write_text
from src.utils.config import from_mapping
from src.utils.paths import display_path


def single_thread() -> None:
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)      # tiny matrices: BLAS threads only contend (2-core machine)
    except ImportError:
        pass


def load_scenario(scenario_cfg: dict, seed: int) -> tuple[Scenario, dict]:
    """The closed-loop world of ``scenario_cfg`` (configs/maplite/world.yaml) and its sensor,
    vehicle and simulator parameters (``{"sensors", "vehicle", "sim"}``)."""
    cfg = dict(scenario_cfg)
    path = cfg.get("map")
    if not path:
        raise ValueError("scenario.map: not set; expected an OSM .osm/.osm.bz2/.osm.pbf path")
    highways = DRIVABLE - set(cfg.get("exclude_highways", []))
    sd = read_osm(path, highways=highways, largest_component=True)
    sc = Scenario(sd, from_mapping(WorldParams, cfg.get("world"), "scenario.world"), seed=seed)
    parts = {"sensors": from_mapping(SensorParams, cfg.get("sensors"), "scenario.sensors"),
             "vehicle": from_mapping(VehicleParams, cfg.get("vehicle"), "scenario.vehicle"),
             "sim": from_mapping(SimParams, cfg.get("sim"), "scenario.sim")}
    return sc, parts


def plot_run(sc: Scenario, log: RunLog, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T = np.array(log.true_xy)
    fig, ax = plt.subplots(figsize=(9, 9))
    lo, hi = T.min(0) - 80, T.max(0) + 80
    sel = np.all((sc.roads.points > lo) & (sc.roads.points < hi), axis=1)
    ax.scatter(*sc.roads.points[sel].T, s=0.3, c="0.75", label="true road (centre)")
    for e in sc.map.edges:
        ax.plot(*e.polyline.T, "k-", lw=0.6)
    ax.plot([], [], "k-", lw=0.6, label="SD map (OSM)")
    ax.plot(*T.T, "b-", lw=1.2, label="driven path (MapLite)")
    if log.odom_xy:
        O = np.array(log.odom_xy)
        ax.plot(*O.T, "g--", lw=1.0, label="odometry only (GPS start)")
    if log.interventions:
        iv = np.array(log.interventions)
        ax.plot(iv[:, 1], iv[:, 2], "rx", ms=8, label="intervention")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel("x (m, local UTM)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def simulate_world(**cfg) -> dict:
    """`python simulate.py world=maplite`: MapLite to random destinations for ``km`` (module doc)."""
    single_thread()
    seed = int(cfg.get("seed", 0))
    sc, parts = load_scenario(cfg.get("scenario", {}), seed)
    params = StackParams.from_dict(cfg.get("stack"))
    root = Path(cfg.get("root", "experiments/results"))
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    sampler = random_goal_sampler(sc, float(cfg.get("min_goal_distance", 400.0)))
    ids = list(sc.map.nodes)
    a = sc.map.nodes[ids[int(rng.integers(len(ids)))]].xy
    goal = sampler(rng, np.array([*a, 0.0]))
    start, _ = start_pose_towards(sc, a, goal)
    t0 = time.perf_counter()
    log = drive(sc, driver="maplite", params=params, seed=seed, sim=parts["sim"], sensors=parts["sensors"],
                vehicle=parts["vehicle"], start_pose=start, goals=[goal], min_km=float(cfg.get("km", 2.0)),
                goal_sampler=sampler, max_time=float(cfg.get("max_time", 1e9)))
    wall = time.perf_counter() - t0
    summary = {**log.summary(), "wall_s": round(wall, 1), "map": display_path(sc.map.source), "counts": log.counts}
    atomic_write_text(root / "maplite_sim.json", json.dumps(summary, indent=2, default=float))
    plot_run(sc, log, root / "maplite_sim.png", f"MapLite closed loop: {summary['km']:.2f} km, "
             f"{summary['interventions']} interventions")
    return summary
