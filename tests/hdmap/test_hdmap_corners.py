"""Curved intersection corners of the HD map model (ours, beyond the thesis's straight port-to-port
lines, 4.3.1 / 4.4.3): src.runtime.maplite2.hdmap.render.corner_curve, HDMapModel.corner_round and the
prior's fitted value (src.runtime.maplite2.hdmap.prior, src.runtime.maplite2.hdmap.fit.fit_corner_round)."""

import json

import numpy as np
import pytest

from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.geometry import se2
from src.runtime.maplite2.hdmap.fit import fit_corner_round, fit_hd_map
from src.evaluation.metrics.hdmap import EvalGrid
from src.runtime.maplite2.hdmap.model import HDMapModel, HDModelError
from src.runtime.maplite2.hdmap.prior import MapLitePrior, PriorFormatError, fit_prior
from src.runtime.maplite2.hdmap.render import corner_curve, render
from tests.helpers.hd_maps import ARM_R0, ARM_W
from tests.helpers.hd_maps import exact_crossroads_sd

HALF = ARM_W          # the crossroads' road half width (one 3.5 m lane each way)
KERB_R = ARM_R0 - HALF  # its GT road ends at r = 10 are the tangent points of a kerb of radius 6.5 m


def _chord_rings(model: HDMapModel, theta=None) -> list[np.ndarray]:
    """The thesis's intersection polygons: port ends in order, straight lines between them."""
    g = model.port_geometry(theta)
    rings = []
    for order in model.intersections.values():
        p = np.concatenate([[g["right"][i], g["left"][i]] for i in order])
        rings.append(np.concatenate([p, p[:1]]))
    return rings


@pytest.fixture
def crossroads_fit(crossroads):
    return fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)


def test_right_angle_corner_lies_on_the_kerb_arc(crossroads_fit):
    model = crossroads_fit.model.copy_values(crossroads_fit.theta, corner_round=1.0)
    ring = render(model).intersections[0]
    assert len(ring) > 9   # 8 port ends + curve vertices + closing point
    centres = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * ARM_R0
    d = np.linalg.norm(ring[:, None, :] - centres[None], axis=2).min(axis=1)
    np.testing.assert_allclose(d, KERB_R, atol=1e-6)   # every vertex (port ends included) on a kerb arc
    # rasterised (0.2 m cells, the benchmark's): in the corner quadrant, road exactly outside the arc,
    # up to one cell at the arc
    res = 0.2
    grid = EvalGrid(np.array([6.75, 6.75]), (40, 40), res)
    road = grid.fill(render(model).road_region())
    r = np.linalg.norm(grid.cells() - centres[0], axis=-1)
    cells = grid.cells()
    quad = (cells[..., 0] > HALF + res) & (cells[..., 1] > HALF + res) & (cells[..., 0] < ARM_R0) & (cells[..., 1] < ARM_R0)
    far = np.abs(r - KERB_R) > res
    assert quad[far].sum() > 200
    np.testing.assert_array_equal(road[quad & far], (r > KERB_R)[quad & far])
    # the chord (k = 0) draws road inside the kerb circle there: the error the curve removes
    chord = grid.fill(render(model, corner_round=0.0).road_region())
    assert np.count_nonzero(chord & quad & far & (r < KERB_R)) > 100


def test_chord_option_reproduces_the_thesis_polygon(crossroads_fit, train_fits):
    for model in [crossroads_fit.model] + [f.model for _, f in train_fits.values()]:
        assert model.corner_round == 0.0   # the default
        want = _chord_rings(model)
        for got in (render(model).intersections, render(model, corner_round=0.0).intersections):
            assert len(got) == len(want)
            for a, b in zip(got, want):
                np.testing.assert_array_equal(a, b)


def test_corners_leave_roads_borders_and_lane_lines_unchanged(crossroads_fit, train_fits):
    """Only the intersection polygons change (so the Lanelet2 export, which reads the roads, does not)."""
    for model in [crossroads_fit.model, train_fits["lanelet2_karlsruhe_mapping_example"][1].model]:
        a, b = render(model, corner_round=0.0), render(model, corner_round=1.0)
        for name in ("roads", "borders", "lane_lines"):
            for x, y in zip(getattr(a, name), getattr(b, name), strict=True):
                np.testing.assert_array_equal(x, y)
        assert sum(len(r) for r in b.intersections) > sum(len(r) for r in a.intersections)


def test_moving_the_basemap_moves_the_corners_and_keeps_theta(crossroads_fit):
    model = crossroads_fit.model.copy_values(crossroads_fit.theta, corner_round=1.0)
    x, y, yaw = 123.0, -45.0, 0.7
    moved = model.transformed_basemap(x, y, yaw)
    np.testing.assert_array_equal(moved.mean, model.mean)
    assert moved.corner_round == model.corner_round
    a, b = render(model).intersections[0], render(moved).intersections[0]
    assert a.shape == b.shape
    np.testing.assert_allclose(se2.to_frame(np.array([x, y, yaw]), b), a, atol=1e-6)
    assert np.linalg.norm(a - b, axis=1).min() > 10.0   # it did move


def test_degenerate_corners_fall_back_to_the_chord():
    ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    p0, p1 = np.array([10.0, 3.5]), np.array([3.5, 10.0])
    assert len(corner_curve(p0, ex, p1, ey, 1.0)) >= 4             # the regular right-angle corner
    assert corner_curve(p0, ex, p1, ey, 0.0).shape == (0, 2)       # k = 0: the chord
    # collinear roads (the straight kerb of a T-junction): parallel tangents
    assert corner_curve(np.array([10.0, 3.5]), ex, np.array([-10.0, 3.5]), -ex, 1.0).shape == (0, 2)
    # nearly collinear (170 degrees between the boundaries)
    u1 = np.array([np.cos(np.radians(170)), np.sin(np.radians(170))])
    assert corner_curve(np.array([10.0, 3.5]), ex, np.array([-10.0, 3.5 + 20 * np.tan(np.radians(5))]), u1,
                        1.0).shape == (0, 2)
    # tangents that meet behind a port (the boundaries diverge towards the node)
    assert corner_curve(p0, -ex, p1, ey, 1.0).shape == (0, 2)
    # a reflex corner: the tangents meet outside the ring (on the right of p0 -> p1)
    assert corner_curve(p1, ey, p0, ex, 1.0).shape == (0, 2)
    # coincident ends
    assert corner_curve(p0, ex, p0, ey, 1.0).shape == (0, 2)


def _t_junction_sd() -> SDMap:
    nodes = {0: SDNode(0, np.zeros(2), "intersection")}
    edges = []
    for i, phi in enumerate((0.0, np.pi / 2, np.pi)):
        d = np.array([np.cos(phi), np.sin(phi)])
        nodes[i + 1] = SDNode(i + 1, 60 * d, "terminal")
        edges.append(SDEdge(i, 0, i + 1, np.stack([np.zeros(2), 60 * d]), lanes_forward=1, lanes_backward=1))
    return SDMap(nodes, edges, source="T")


def test_t_junction_curves_its_two_kerbs_and_keeps_the_straight_side():
    m = HDMapModel(_t_junction_sd(), corner_round=1.0)
    theta = np.zeros(m.n_params)
    for ek in m.edges.values():
        theta[ek.rb], theta[ek.lb] = -HALF, HALF
    for p in m.ports:
        theta[list(p.params)] = [ARM_R0, 0.0, HALF, HALF]
    ring = render(m, theta).intersections[0]
    chord = _chord_rings(m, theta)[0]
    assert len(ring) > len(chord)
    # the side opposite the stem (y = -3.5, from (-10, -3.5) to (10, -3.5)) stays one straight line
    low = ring[ring[:, 1] < -HALF + 1e-9]
    assert len(low) == 2 or (len(low) == 3 and np.allclose(low[0], low[-1]))
    np.testing.assert_allclose(np.sort(low[:, 0])[[0, -1]], [-ARM_R0, ARM_R0])
    # the two kerbs next to the stem lie on their arcs
    upper = ring[ring[:, 1] > HALF + 1e-9]
    assert len(upper) == len(ring) - len(chord) + 2   # every curve vertex, and the stem's two port ends
    d = np.linalg.norm(upper[:, None, :] - np.array([[ARM_R0, ARM_R0], [-ARM_R0, ARM_R0]])[None], axis=2).min(1)
    np.testing.assert_allclose(d, KERB_R, atol=1e-6)


def test_bad_corner_round_is_named():
    with pytest.raises(HDModelError, match="corner_round"):
        HDMapModel(_t_junction_sd(), corner_round=-1.0)
    m = HDMapModel(_t_junction_sd())
    with pytest.raises(HDModelError, match="corner_round"):
        render(m, corner_round=float("nan"))
    with pytest.raises(HDModelError, match="corner_round"):
        m.copy_values(m.mean, corner_round="round")


def test_fit_corner_round_finds_the_sharp_crossroads_corner(crossroads, crossroads_fit):
    """The crossroads' GT junction is the four straight-through lanes: square corners (k large)."""
    best, table = fit_corner_round([(crossroads, crossroads_fit)], grid=(0.0, 1.0, 3.0), resolution_m=0.2)
    assert best == 3.0
    assert table["0"] < table["1"] < table["3"]
    with pytest.raises(ValueError, match="fit_corner_round"):
        fit_corner_round([(crossroads, crossroads_fit)], grid=(-1.0,))


def test_prior_carries_corner_round_through_its_file(tmp_path, crossroads_fit):
    prior = fit_prior([crossroads_fit], corner_round=0.5)
    assert prior.model_for(exact_crossroads_sd())[0].corner_round == 0.5
    back = MapLitePrior.load(prior.save(tmp_path / "p.json"))
    assert back.corner_round == 0.5
    data = json.loads((tmp_path / "p.json").read_text())
    data.pop("corner_round")   # a file written before the field: the thesis's chords
    assert MapLitePrior.from_json(data).corner_round == 0.0
    data["corner_round"] = "round"
    with pytest.raises(PriorFormatError, match="corner_round"):
        MapLitePrior.from_json(data)
