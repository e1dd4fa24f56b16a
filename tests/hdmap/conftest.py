"""Fixtures of the HD map model tests: known-answer HD maps (a straight two-way road, a 4-way
crossroads) and the real train maps of the BEV world."""

import os
from pathlib import Path

import numpy as np
import pytest

from src.maps.hd_map import HDLane
from src.maps.hd_structure import assemble_hd_map

ROOT = Path(__file__).resolve().parents[2]
REAL = Path(os.environ.get("MAPLITE_REAL_DATA", ROOT.parent / "shared" / "data" / "real"))
HD_DIR = REAL / "hd_maps"
TRAIN_MAPS = {"lanelet2_karlsruhe_mapping_example": HD_DIR / "lanelet2_karlsruhe_mapping_example.osm",
              "DEU_A9-3_1_T-1": HD_DIR / "DEU_A9-3_1_T-1.xml"}
OTHER_MAPS = {"FRA_Anglet-1_1_T-1": HD_DIR / "FRA_Anglet-1_1_T-1.xml",
              "DEU_Starnberg-1_1_T-1": HD_DIR / "DEU_Starnberg-1_1_T-1.xml"}

# the straight road: two 3.5 m lanes along +x (right one 3.5 m, left one 3.5 m) and one 3.25 m lane back
ROAD_Y = {"rb": -7.0, "lines": (-3.5, 0.0), "lb": 3.25}
# the crossroads: arms along +-x, +-y, two-way, 3.5 m per lane, road lanes from r = 10 to 60
ARM_R0, ARM_R1, ARM_W = 10.0, 60.0, 3.5


def _line(x0, x1, y):
    return np.array([[x0, y], [x1, y]], float)


@pytest.fixture
def straight_road():
    """Lanes 1 (right), 2 forward along +x, lane 3 back along -x; x from -50 to 50."""
    y = ROAD_Y
    lanes = {
        1: HDLane(1, left=_line(-50, 50, y["lines"][0]), right=_line(-50, 50, y["rb"]), left_kind="lane_line",
                  right_kind="road_border", left_neighbour=2),
        2: HDLane(2, left=_line(-50, 50, y["lines"][1]), right=_line(-50, 50, y["lines"][0]), right_neighbour=1,
                  left_neighbour=3, left_neighbour_opposite=True),
        3: HDLane(3, left=_line(50, -50, y["lines"][1]), right=_line(50, -50, y["lb"]), right_kind="road_border",
                  left_neighbour=2, left_neighbour_opposite=True),
    }
    return assemble_hd_map(lanes, name="straight")


def _seg(a, b, n=6):
    return np.linspace(a, b, n)


def _lane(k, centre, **kw):
    c = np.asarray(centre, float)
    t = (c[-1] - c[0]) / np.linalg.norm(c[-1] - c[0])
    n = np.array([-t[1], t[0]])
    return HDLane(k, left=c + n * ARM_W / 2, right=c - n * ARM_W / 2, **kw)


@pytest.fixture
def crossroads():
    """Four two-way arms meeting at (0, 0); the intersection is the four straight-through lanes."""
    lanes = {}
    for i in range(4):
        phi = i * np.pi / 2
        d, n = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
        j = (i + 2) % 4
        # incoming (towards the centre) on the +n side, outgoing on the -n side (right-hand traffic)
        lanes[10 + i] = _lane(10 + i, _seg(ARM_R1 * d + 1.75 * n, ARM_R0 * d + 1.75 * n), successors=(30 + i,),
                              left_neighbour=20 + i, left_neighbour_opposite=True, right_kind="road_border")
        lanes[20 + i] = _lane(20 + i, _seg(ARM_R0 * d - 1.75 * n, ARM_R1 * d - 1.75 * n), predecessors=(30 + (j % 4),),
                              left_neighbour=10 + i, left_neighbour_opposite=True, right_kind="road_border")
        lanes[30 + i] = _lane(30 + i, _seg(ARM_R0 * d + 1.75 * n, -ARM_R0 * d + 1.75 * n), predecessors=(10 + i,),
                              successors=(20 + j,), left_kind="virtual", right_kind="virtual")
    return assemble_hd_map(lanes, name="crossroads")


def need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"{path}: real map fixture not present")
    return path


@pytest.fixture(scope="session")
def train_fits():
    """Fits of the BEV world's train maps against their SD maps (perturb_m 8, seed 0), loaded once."""
    from src.maps.hd_loader import load_hd_map
    from src.maps.hd_to_sd import derive_sd_map
    from src.runtime.maplite2.hdmap.fit import fit_hd_map

    out = {}
    for name, path in TRAIN_MAPS.items():
        hd = load_hd_map(need(path))
        out[name] = (hd, fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=0), name=name))
    return out
