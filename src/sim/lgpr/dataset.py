"""Generate the synthetic GROUNDED dataset: the project's embedded LGPR default (thesis 6.4).

``generate_dataset`` plans the runs (``runs``), cuts the routes (``routes``), and in a process
pool drives every run (``vehicle``), renders its LGPR frames from the shared procedural world
(``subsurface``, ``weather``, ``calibration``, ``radar``) and writes it through
``src.data.grounded.writer`` (each worker its own ``GroundedWriter``, distinct runs); the main
process writes the calibration files, runs.csv and, last, ``manifest.json`` with the generation
parameters and per-run world truth (weather severity, time-depth stretch, day). A root whose
manifest has the same parameters is complete and is skipped; ``overwrite=True`` regenerates.
An interrupted generation resumes: runs already published by the writer are kept if the
parameters recorded in ``manifest.partial.json`` match.

Workers are started with the 'spawn' method (safe with BLAS threads), so a script calling
``generate_dataset`` with ``workers > 1`` needs the usual ``if __name__ == "__main__":`` guard
(``simulate.py`` has it).

Conventions written into the dataset: gps.csv is the pose of the vehicle origin (rear-axle
centre); lgpr/frames.csv carries the LGPR unit's own GPS fix of the array centre
(lgpr_utm_x, lgpr_utm_y, lgpr_yaw); vehicle_to_lgpr.yaml places the array centre
``radar.offset_behind_axle_m`` behind the rear axle, at 32 cm above the ground.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from src.data.grounded import layout
from src.sim.lgpr.calibration import DayCalibration, DriftParams
from src.utils.atomic import atomic_write_text
from src.utils.config import as_plain, from_mapping
from src.sim.lgpr.radar import RadarModel, RadarParams
from src.sim.lgpr.routes import Route, RouteParams, default_routes, full_routes
from src.sim.lgpr.runs import CatalogueParams, RunPlan, plan, with_measured
from src.sim.lgpr.subsurface import Subsurface, SubsurfaceParams
from src.sim.lgpr.vehicle import SensorParams, VehicleParams, drive, epoch_seconds, record
from src.sim.lgpr.weather import WeatherParams, ground_state

GENERATOR = "src.sim.lgpr/1"
MANIFEST = "manifest.json"
PARTIAL_MANIFEST = "manifest.partial.json"


@dataclass(frozen=True)
class WorldParams:
    """Every parameter that changes the generated content."""

    size: str
    seed: int
    subsurface: SubsurfaceParams
    radar: RadarParams
    weather: WeatherParams
    calibration: DriftParams
    vehicle: VehicleParams
    sensors: SensorParams
    routes: RouteParams
    catalogue: CatalogueParams
    batch_frames: int = 512

    @classmethod
    def build(cls, size="default", seed=0, subsurface=None, radar=None, weather=None, calibration=None,
              vehicle=None, sensors=None, routes=None, catalogue=None, batch_frames=512) -> "WorldParams":
        if size not in ("default", "full"):
            raise ValueError(f"world.size must be 'default' or 'full', got {size!r}")
        return cls(size, int(seed),
                   from_mapping(SubsurfaceParams, subsurface, "world.subsurface"),
                   from_mapping(RadarParams, radar, "world.radar"),
                   from_mapping(WeatherParams, weather, "world.weather"),
                   from_mapping(DriftParams, calibration, "world.calibration"),
                   from_mapping(VehicleParams, vehicle, "world.vehicle"),
                   from_mapping(SensorParams, sensors, "world.sensors"),
                   from_mapping(RouteParams, routes, "world.routes"),
                   from_mapping(CatalogueParams, catalogue, "world.catalogue"),
                   int(batch_frames))

    def as_json(self) -> dict:
        out = {"generator": GENERATOR, "size": self.size, "seed": self.seed, "batch_frames": self.batch_frames}
        for name in ("subsurface", "radar", "weather", "calibration", "vehicle", "sensors", "routes", "catalogue"):
            out[name] = as_plain(getattr(self, name))
        return out


def nominal_speeds(params: WorldParams) -> dict:
    return dict(params.vehicle.cruise_speed_mps)


def build_plan(params: WorldParams) -> tuple[list[Route], list[RunPlan]]:
    """Routes (with geometry) and the run plan of a world, without generating anything."""
    route_plans, plans = plan(params.size, params.seed, params.catalogue, params.weather.severity_range,
                              nominal_speeds(params))
    types = tuple(r.road_type for r in route_plans)
    if params.size == "default":
        routes = default_routes(types, params.catalogue.default_route_length_m, params.routes)
    else:
        routes = full_routes(types, tuple(r.length_m for r in route_plans), params.routes, params.seed)
    return routes, plans


def extrinsics(radar: RadarParams) -> dict:
    """Calibration transforms (child pose in parent frame). LGPR: ours, behind the rear axle."""
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    cam = Rotation.from_matrix(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])).as_quat()
    return {
        "vehicle_to_lgpr": (np.array([-radar.offset_behind_axle_m, 0.0, radar.mount_height_m - radar.axle_height_m]), ident),
        "vehicle_to_gps": (np.array([0.25, -0.30, 1.25]), ident),
        "vehicle_to_velodyne": (np.array([1.20, 0.0, 1.65]), ident),
        "velodyne_to_camera": (np.array([0.30, 0.0, -0.45]), cam),
    }


# ---- one run (runs inside worker processes) -------------------------------------------------
class World:
    """Per-process world: subsurface, radar and routes (built once, reused for every run)."""

    def __init__(self, params: WorldParams, routes: list[Route]):
        self.params = params
        self.subsurface = Subsurface(params.seed, params.subsurface)
        self.radar = RadarModel(params.radar)
        self.routes = {r.route_id: r for r in routes}


def generate_run(world: World, root: Path, run: RunPlan, overwrite: bool = False) -> dict:
    """Drive, sense, render and write one run; returns its measured runs.csv row and world truth."""
    from src.data.grounded.writer import GroundedWriter

    p = world.params
    info = run.info
    route = world.routes[info.route_id]
    rng = np.random.default_rng(run.seed)
    traj = drive(route, info.lane, info.direction, info.road_type, p.vehicle, rng)
    t0 = epoch_seconds(info.date, run.hour)
    rec = record(traj, route, info.road_type, t0, p.radar.offset_behind_axle_m, p.sensors, rng)
    measured = with_measured(run, rec.length_m / 1000.0, rec.duration)
    ground = ground_state(info.weather, run.severity, p.weather)
    day = DayCalibration.for_date(info.date, p.seed, world.radar.depth, p.radar.n_channels, p.calibration)
    n = rec.lgpr_t.size
    ids = np.arange(n, dtype=np.int64)
    pose = rec.lgpr_pose
    with GroundedWriter(root).open_run(measured.info, overwrite=overwrite) as out:
        for a in range(0, n, p.batch_frames):
            b = min(n, a + p.batch_frames)
            raw = world.radar.render(world.subsurface, pose["x"][a:b], pose["y"][a:b], pose["yaw"][a:b],
                                     pose["roll"][a:b], pose["pitch"][a:b], ground, day, rng, heave=pose["heave"][a:b])
            out.write_lgpr(ids[a:b], rec.lgpr_t[a:b], raw, day.remove_mean(raw), rec.lgpr_gps[a:b])
        out.write_gps(rec.gps)
        out.write_encoder(rec.encoder)
        out.write_imu(rec.imu)
        out.write_odom(rec.odom)
    return {"info": measured.info.as_row(), "frames": int(n), "severity": run.severity, "hour": run.hour,
            "ground": ground.as_dict(), "seed": run.seed}


_WORLD: World | None = None


def _init_worker(params: WorldParams, routes: list[Route]) -> None:
    global _WORLD
    _WORLD = World(params, routes)


def _work(args) -> dict:
    root, run, overwrite = args
    return generate_run(_WORLD, Path(root), run, overwrite)


# ---- the dataset ------------------------------------------------------------------------------
def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _write_json(path: Path, doc) -> None:
    atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True))


def _progress(total: int, enabled: bool):
    """A rich progress bar when available and wanted, else plain prints; returns (advance, close)."""
    if enabled:
        try:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            prog = Progress(TextColumn("lgpr world"), BarColumn(), TextColumn("{task.completed}/{task.total} runs"),
                            TextColumn("{task.fields[frames]} frames"), TimeElapsedColumn())
            prog.start()
            task = prog.add_task("runs", total=total, frames=0)
            state = {"frames": 0}

            def advance(res):
                state["frames"] += res["frames"]
                prog.update(task, advance=1, frames=state["frames"])

            return advance, prog.stop
        except ImportError:
            pass

    def advance(res):
        if enabled:
            print(f"  run {res['info']['run_id']:4d}: {res['frames']} frames", flush=True)

    return advance, lambda: None


def generate_dataset(root, size: str = "default", seed: int = 0, workers: int = 2, overwrite: bool = False,
                     subsurface=None, radar=None, weather=None, calibration=None, vehicle=None, sensors=None,
                     routes=None, catalogue=None, batch_frames: int = 512, progress: bool = True) -> dict:
    """Generate (or find complete) the synthetic GROUNDED dataset at ``root``.

    Args:
        root: dataset directory (GROUNDED layout).
        size: 'default' (44 short runs, minutes on 2 cores) or 'full' (108 runs, Table 6.3 split).
        seed: world seed (subsurface, plan, every run).
        workers: processes; each writes distinct runs with its own GroundedWriter.
        overwrite: regenerate even if ``root`` holds a complete dataset with the same parameters.
        subsurface, radar, weather, calibration, vehicle, sensors, routes, catalogue: parameter
            overrides (mappings) of the dataclasses in the module of the same name.
        batch_frames: frames rendered and written per chunk.
        progress: show a rich progress bar (or plain prints without rich).

    Returns:
        {'root', 'size', 'runs', 'frames', 'seconds', 'skipped'}.
    """
    t_start = time.perf_counter()
    root = Path(root)
    params = WorldParams.build(size, seed, subsurface, radar, weather, calibration, vehicle, sensors, routes,
                               catalogue, batch_frames)
    wanted = params.as_json()
    manifest = _read_json(root / MANIFEST)
    partial = _read_json(root / PARTIAL_MANIFEST)
    if manifest is not None and not overwrite:
        if manifest.get("params") != wanted:
            raise FileExistsError(f"{root} holds a generated dataset with other parameters ({root / MANIFEST}); "
                                  "pass overwrite=true to replace it or choose another root")
        truth = manifest.get("run_truth", {})
        if (root / layout.RUNS_CSV).is_file() and all(layout.run_path(root, int(k)).is_dir() for k in truth):
            if progress:
                print(f"lgpr world: {root} already holds this dataset ({manifest['runs']} runs); skipping "
                      "(overwrite=true regenerates)")
            return {"root": str(root), "size": size, "runs": manifest["runs"], "frames": manifest["frames"],
                    "seconds": round(time.perf_counter() - t_start, 3), "skipped": True}
        partial = {"params": wanted, "done": truth}  # same parameters, damaged: redo what is missing
    route_list, plans = build_plan(params)
    from src.data.grounded.writer import GroundedWriter

    writer = GroundedWriter(root)
    resume = (not overwrite) and partial is not None and partial.get("params") == wanted
    if overwrite:
        (root / MANIFEST).unlink(missing_ok=True)
        (root / layout.RUNS_CSV).unlink(missing_ok=True)
        for old in (root / layout.RUNS_DIR).glob("run_*"):
            shutil.rmtree(old)
    elif not resume and any((root / layout.RUNS_DIR).glob("run_*")):
        raise FileExistsError(f"{root}/{layout.RUNS_DIR} holds runs not made with these parameters; "
                              "pass overwrite=true to replace them or choose another root")
    done = {}
    if resume:
        done = {int(k): v for k, v in partial.get("done", {}).items()
                if layout.run_path(root, int(k)).is_dir() and "info" in v}
    _write_json(root / PARTIAL_MANIFEST, {"params": wanted, "done": done})
    writer.write_calibration(extrinsics(params.radar))
    replace_runs = overwrite or resume  # a run published but not recorded before an interruption is redone
    todo = [pl for pl in plans if pl.run_id not in done]
    todo.sort(key=lambda pl: -pl.info.duration)  # longest first balances the pool
    advance, close = _progress(len(plans), progress)
    results = dict(done)
    try:
        if workers <= 1 or len(todo) <= 1:
            world = World(params, route_list)
            for pl in todo:
                res = generate_run(world, root, pl, replace_runs)
                results[pl.run_id] = res
                advance(res)
                _write_json(root / PARTIAL_MANIFEST, {"params": wanted, "done": results})
        else:
            env = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
            os.environ.update({k: "1" for k in env})  # one BLAS thread per worker process
            try:
                ctx = mp.get_context("spawn")
                with ctx.Pool(int(workers), initializer=_init_worker, initargs=(params, route_list)) as pool:
                    for res in pool.imap_unordered(_work, [(str(root), pl, replace_runs) for pl in todo]):
                        results[res["info"]["run_id"]] = res
                        advance(res)
                        _write_json(root / PARTIAL_MANIFEST, {"params": wanted, "done": results})
            finally:
                for k, v in env.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
    finally:
        close()
    _write_json(root / PARTIAL_MANIFEST, {"params": wanted, "done": results})
    infos = [layout.RunInfo(**{**r["info"], "sensors": tuple(r["info"]["sensors"].split(","))})
             for r in (results[k] for k in sorted(results))]
    writer.write_runs_csv(infos)
    frames = int(sum(r["frames"] for r in results.values()))
    seconds = round(time.perf_counter() - t_start, 3)
    doc = {"params": wanted, "runs": len(results), "frames": frames, "seconds": seconds,
           "routes": [{"route_id": r.route_id, "road_type": r.road_type, "length_m": round(r.length_m, 2),
                       "epsg": r.epsg, "source": r.source} for r in route_list],
           "run_truth": {str(k): results[k] for k in sorted(results)}}
    _write_json(root / MANIFEST, doc)
    (root / PARTIAL_MANIFEST).unlink(missing_ok=True)
    if progress:
        print(f"lgpr world: wrote {len(results)} runs, {frames} frames to {root} in {seconds:.1f} s")
    return {"root": str(root), "size": size, "runs": len(results), "frames": frames, "seconds": seconds,
            "skipped": False}


def load_manifest(root) -> dict:
    """The generation manifest of a synthetic dataset (params, routes, per-run world truth)."""
    doc = _read_json(Path(root) / MANIFEST)
    if doc is None:
        raise FileNotFoundError(f"{Path(root) / MANIFEST} missing or unreadable; not a generated dataset?")
    return doc
