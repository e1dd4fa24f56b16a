"""Map/target run selection of the two GROUNDED benchmark challenges (thesis 6.3).

- Localization in Weather (6.3.1): the map and the target run follow the same route, lane and
  direction; maps come from clear runs only (ours, as in the example of 6.3.1); targets are the other runs of that
  route in any weather (a clear target against another clear run is the fair-weather reference).
- Multi-lane Mapping (6.3.2): maps are the left/center/right runs of a route (stitched into one
  map); targets are the route's 'changing' runs, which are never used for mapping or training.

Only ``RunInfo`` rows are needed, so this runs before any sensor file is read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

from src.data.grounded.layout import WEATHERS, RunInfo


@dataclass(frozen=True)
class ChallengePair:
    """One target run and the run(s) its map is built from."""

    target: RunInfo
    maps: tuple[RunInfo, ...]


def localization_in_weather_pairs(
    runs: Iterable[RunInfo], target_weathers: Sequence[str] = WEATHERS, map_weather: str = "clear"
) -> list[ChallengePair]:
    """For every target run, the clear runs of the same route, lane and direction as its maps."""
    bad = [w for w in target_weathers if w not in WEATHERS]
    if bad:
        raise ValueError(f"target_weathers: unknown {bad}, expected from {WEATHERS}")
    runs = list(runs)
    pairs = []
    for target in runs:
        if target.weather not in target_weathers or target.lane == "changing":
            continue
        maps = tuple(
            r for r in runs
            if r.run_id != target.run_id and r.weather == map_weather and r.route_id == target.route_id
            and r.lane == target.lane and r.direction == target.direction
        )
        if maps:
            pairs.append(ChallengePair(target, maps))
    return pairs


def multilane_mapping_pairs(runs: Iterable[RunInfo]) -> list[ChallengePair]:
    """For every 'changing' run, the left/center/right runs of its route (either direction) as its map."""
    runs = list(runs)
    pairs = []
    for target in runs:
        if target.lane != "changing":
            continue
        maps = tuple(r for r in runs if r.route_id == target.route_id and r.lane in ("left", "center", "right"))
        if maps:
            pairs.append(ChallengePair(target, maps))
    return pairs
