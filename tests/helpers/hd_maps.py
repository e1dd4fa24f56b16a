"""Known-answer HD maps built in memory for the map and HD map model tests (thesis 4.3.1, 4.3.3):
straight lanes, lanes around a centreline, a straight two-way road and a 4-way crossroads (with its
exact SD map)."""

import numpy as np

from src.maps.hd_map import HDLane
from src.maps.hd_structure import assemble_hd_map
from src.maps.sd_map import SDEdge, SDMap, SDNode

# the straight road: two 3.5 m lanes along +x (right one 3.5 m, left one 3.5 m) and one 3.25 m lane back
ROAD_Y = {"rb": -7.0, "lines": (-3.5, 0.0), "lb": 3.25}
# the crossroads: arms along +-x, +-y, two-way, 3.5 m per lane, road lanes from r = 10 to 60
ARM_R0, ARM_R1, ARM_W = 10.0, 60.0, 3.5


def straight_lane(lane_id: int, y_right: float, y_left: float, x0: float = -50.0, x1: float = 50.0, **kw) -> HDLane:
    """A straight lane along +x between y_right and y_left (reversed when x1 < x0)."""
    x = np.array([x0, x1])
    return HDLane(lane_id, left=np.stack([x, [y_left] * 2], 1), right=np.stack([x, [y_right] * 2], 1), **kw)


def lane_from_centre(lane_id: int, centre, width: float = 3.5, **kw) -> HDLane:
    """A lane of constant width around a centreline polyline (boundaries offset along its normals,
    road borders unless given)."""
    kw.setdefault("left_kind", "road_border")
    kw.setdefault("right_kind", "road_border")
    c = np.asarray(centre, float)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n = np.stack([-t[:, 1], t[:, 0]], 1)
    return HDLane(lane_id, left=c + n * width / 2, right=c - n * width / 2, **kw)


def _line(x0, x1, y):
    return np.array([[x0, y], [x1, y]], float)


def straight_two_way_road():
    """Lanes 1 (right), 2 forward along +x, lane 3 back along -x; x from -50 to 50 (ROAD_Y)."""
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


def crossroads_map():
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


def exact_crossroads_sd() -> SDMap:
    """The crossroads' true SD map: four straight two-way edges from the arm ends to a node at (0, 0)."""
    nodes = {0: SDNode(0, np.zeros(2), "intersection")}
    edges = []
    for i in range(4):
        phi = i * np.pi / 2
        d = np.array([np.cos(phi), np.sin(phi)])
        nodes[i + 1] = SDNode(i + 1, ARM_R1 * d, "terminal")
        edges.append(SDEdge(i, 0, i + 1, np.stack([np.zeros(2), ARM_R1 * d]), lanes_forward=1, lanes_backward=1))
    return SDMap(nodes, edges, source="crossroads SD")
