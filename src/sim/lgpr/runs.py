"""The run catalogue: which runs a synthetic GROUNDED holds (thesis 6.3, 6.4.1, Table 6.2-6.3).

A plan is a list of ``RunPlan`` (one runs.csv row + what the generator needs to make it),
built without generating anything so its counts and proportions can be tested.

``size="default"`` (the embedded CPU-sized default): ``default_road_types`` routes (6: two each
of urban/rural/highway), each driven in clear, rain and snow, ``default_runs_per_weather`` runs
each (pairs, thesis 6.3.1: "every run was collected as a pair"), right lane, the direction
alternating between routes; plus, on ``default_multilane_routes``, one clear run per lane of
``default_multilane_lanes`` for the Multi-lane Mapping Challenge (6.3.2). 44 runs.

``size="full"`` mirrors GROUNDED (108 runs) with the lane, weather and road-type kilometre split
of Table 6.3 at ``full_scale`` times its 449 km. The split has an exact integer structure:
left : center : changing = 16 : 9 : 7 runs of 2.4 km, which with 16 right-lane runs on the same
four routes is exactly the 115.2 km of rural driving, i.e. the rural routes are the multi-lane
test-site routes; highway (316.2 km) and urban (17.6 km) are right-lane routes driven in pairs
in each weather: 9 highway routes x 6 runs of 5.86 km and 1 urban route x 6 runs of 2.93 km.
The 48 multi-lane runs take 17 clear, 14 rain and 17 snow runs, which gives Table 6.3's weather
split (151.8 / 145.4 / 151.8 km) to within 0.3 km at full scale.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, replace

import numpy as np

from src.data.grounded.layout import REQUIRED_SENSORS, RunInfo

#: Table 6.3 of the thesis: total km per category in GROUNDED.
TABLE_6_3_KM = {
    "road_type": {"highway": 316.2, "rural": 115.2, "urban": 17.6},
    "weather": {"clear": 151.8, "rain": 145.4, "snow": 151.8},
    "lane": {"center": 21.6, "changing": 16.8, "left": 38.4, "right": 372.2},
}
GROUNDED_TOTAL_KM = 449.0

# Multi-lane routes of the full plan: (lane, weather) of every run, per route (see module doc).
_FULL_MULTILANE = (
    ("right c c r r", "left c c s s", "center r r s", "changing c"),
    ("right c c s s", "left c c r r", "center s s", "changing r s"),
    ("right c c r r", "left c c s s", "center r r", "changing s s"),
    ("right c c s s", "left c c r r", "center s s", "changing r s"),
)
_W = {"c": "clear", "r": "rain", "s": "snow"}
# Every run is on its own day (its own calibration drift, thesis 6.5.4); days run every other day
# through the season of each weather, without overlap for up to 37 runs per weather.
_FIRST_DATE = {"snow": "2021-01-02", "rain": "2021-03-20", "clear": "2021-05-28"}
_DAY_STEP = 2


@dataclass(frozen=True)
class CatalogueParams:
    default_road_types: tuple = ("urban", "rural", "highway", "urban", "rural", "highway")
    default_route_length_m: float = 170.0
    default_runs_per_weather: int = 2
    default_multilane_routes: tuple = (0, 1)
    default_multilane_lanes: tuple = ("left", "center", "right", "changing")
    full_scale: float = 0.1
    full_highway_routes: int = 9
    full_route_km: tuple = (("highway", 5.856), ("urban", 2.933), ("rural", 2.4))


@dataclass(frozen=True)
class RunPlan:
    """One planned run: its runs.csv row (length/duration nominal until generated) and seeds."""

    info: RunInfo
    route_index: int
    severity: float
    hour: float
    seed: int

    @property
    def run_id(self) -> int:
        return self.info.run_id


@dataclass(frozen=True)
class RoutePlan:
    route_id: int
    road_type: str
    length_m: float
    direction: int


def _date(weather: str, k: int) -> str:
    d = np.datetime64(_FIRST_DATE[weather]) + np.timedelta64(_DAY_STEP * k, "D")
    return str(d)


class _Builder:
    """Accumulates runs, giving each its own date (per weather season), hour, severity and seed."""

    def __init__(self, seed: int, severity_range: tuple[float, float], nominal_speed: dict):
        self.rng = np.random.default_rng([int(seed), 0x2B5])
        self.seed = int(seed)
        self.sev = severity_range
        self.speed = nominal_speed
        self.plans: list[RunPlan] = []
        self._day_index: dict[str, int] = defaultdict(int)

    def add(self, route: RoutePlan, weather: str, lane: str) -> None:
        date = _date(weather, self._day_index[weather])
        self._day_index[weather] += 1
        hour = float(np.round(self.rng.uniform(8.0, 16.0), 2))
        run_id = len(self.plans) + 1
        sev = 0.0 if weather == "clear" else float(self.rng.uniform(*self.sev))
        km = route.length_m / 1000.0
        info = RunInfo(run_id, date, route.road_type, route.route_id, weather, route.direction, lane,
                       round(km, 4), round(route.length_m / self.speed[route.road_type], 1), REQUIRED_SENSORS)
        seed = int(np.random.default_rng([self.seed, run_id, 0x5EED]).integers(2**62))
        self.plans.append(RunPlan(info.validate(), route.route_id, sev, hour, seed))


def default_plan(seed: int, params: CatalogueParams | None = None, severity_range=(0.4, 1.0),
                 nominal_speed: dict | None = None) -> tuple[list[RoutePlan], list[RunPlan]]:
    """Routes and runs of ``size="default"`` (see module doc)."""
    p = params or CatalogueParams()
    speed = nominal_speed or {"urban": 9.0, "rural": 13.5, "highway": 22.0}
    routes = [RoutePlan(k, rt, p.default_route_length_m, 1 if k % 2 == 0 else -1)
              for k, rt in enumerate(p.default_road_types)]
    for k in p.default_multilane_routes:
        if not 0 <= k < len(routes):
            raise ValueError(f"catalogue.default_multilane_routes: route {k} not in 0..{len(routes) - 1}")
    b = _Builder(seed, severity_range, speed)
    for weather in ("clear", "rain", "snow"):
        for r in routes:
            for _ in range(p.default_runs_per_weather):
                b.add(r, weather, "right")
    for k in p.default_multilane_routes:
        for lane in p.default_multilane_lanes:
            b.add(routes[k], "clear", lane)
    return routes, b.plans


def full_plan(seed: int, params: CatalogueParams | None = None, severity_range=(0.4, 1.0),
              nominal_speed: dict | None = None) -> tuple[list[RoutePlan], list[RunPlan]]:
    """Routes and runs of ``size="full"`` (108 runs, Table 6.3 proportions; see module doc)."""
    p = params or CatalogueParams()
    speed = nominal_speed or {"urban": 9.0, "rural": 13.5, "highway": 22.0}
    km = dict(p.full_route_km)
    routes: list[RoutePlan] = []

    def new_route(road_type):
        rid = len(routes)
        routes.append(RoutePlan(rid, road_type, km[road_type] * 1000.0 * p.full_scale, 1 if rid % 2 == 0 else -1))
        return routes[-1]

    b = _Builder(seed, severity_range, speed)
    right_routes = [new_route("highway") for _ in range(p.full_highway_routes)] + [new_route("urban")]
    for weather in ("clear", "rain", "snow"):
        for r in right_routes:
            for _ in range(2):
                b.add(r, weather, "right")
    for spec in _FULL_MULTILANE:
        r = new_route("rural")
        for group in spec:
            lane, *codes = group.split()
            for code in codes:
                b.add(r, _W[code], lane)
    return routes, b.plans


def plan(size: str, seed: int, params: CatalogueParams | None = None, severity_range=(0.4, 1.0),
         nominal_speed: dict | None = None) -> tuple[list[RoutePlan], list[RunPlan]]:
    if size == "default":
        return default_plan(seed, params, severity_range, nominal_speed)
    if size == "full":
        return full_plan(seed, params, severity_range, nominal_speed)
    raise ValueError(f"world.size must be 'default' or 'full', got {size!r}")


def km_by(plans: list[RunPlan], field: str) -> dict[str, float]:
    """Total planned km per value of a runs.csv field (road_type, weather, lane, ...)."""
    out: dict[str, float] = defaultdict(float)
    for pl in plans:
        out[str(getattr(pl.info, field))] += pl.info.length
    return dict(out)


def shares(km: dict[str, float]) -> dict[str, float]:
    total = sum(km.values())
    return {k: v / total for k, v in km.items()}


def with_measured(pl: RunPlan, length_km: float, duration_s: float) -> RunPlan:
    """The plan with the generated run's actual length and duration in its runs.csv row."""
    return replace(pl, info=replace(pl.info, length=round(float(length_km), 4), duration=round(float(duration_s), 3)))
