"""Small inputs for the BEV world tests (thesis 4.3.2): a straight two-lane road HD map and CPU-tiny
sensor settings."""

from __future__ import annotations

import numpy as np

from src.maps.hd_map import LANE_LINE, ROAD_BORDER, HDLane
from src.maps.hd_structure import assemble_hd_map
from src.sim.bev.cameras import CameraParams
from src.sim.bev.drive import DriveParams
from src.sim.bev.lidar import LidarParams
from src.sim.bev.scene import SceneParams
from src.sim.bev.world import FrameParams, _Job

LANE_W = 3.5


def straight_road(length: float = 300.0):
    """Two opposite lanes along x in [-length/2, length/2]: lane 1 drives +x on y in [-3.5, 0],
    lane 2 drives -x on y in [0, 3.5]; the painted line is y = 0, road borders y = +-3.5."""
    x = np.linspace(-length / 2, length / 2, 31)
    line = lambda y: np.stack([x, np.full_like(x, y)], 1)
    lanes = {
        1: HDLane(1, left=line(0.0), right=line(-LANE_W), left_kind=LANE_LINE, right_kind=ROAD_BORDER,
                  left_neighbour=2, left_neighbour_opposite=True),
        2: HDLane(2, left=line(0.0)[::-1], right=line(LANE_W)[::-1], left_kind=LANE_LINE, right_kind=ROAD_BORDER,
                  left_neighbour=1, left_neighbour_opposite=True),
    }
    return assemble_hd_map(lanes, source="straight_road", name="straight_road")


TINY = {
    "scene": SceneParams(terrain_amplitude_m=0.0),
    "lidar": LidarParams(beams=16, columns=360),
    "cameras": CameraParams(width=64, height=48),
    "drive": DriveParams(before_s=1.5, after_s=1.0, free_drive_s=(2.0, 2.5)),
    "frame": FrameParams(grid_m=25.6, accumulate_s=1.0, frame_every_s=2.0, near_intersection_m=5.0, region_margin_m=25.0),
}


def tiny_job(source: str = "", seed: int = 0, drives: int = 1, name: str = "tiny") -> _Job:
    return _Job(name, str(source), drives, seed, **TINY)


def tiny_config() -> dict:
    """The same settings as `generate` keyword arguments."""
    from dataclasses import asdict
    return {k: {f: list(v) if isinstance(v, tuple) else v for f, v in asdict(p).items()} for k, p in TINY.items()}
