"""The HD map model's structure, rendering and vectorised access (thesis 4.3.1, Fig. 4-3, Table 4.1)."""

import numpy as np
import pytest

from src.maps.sd_map import SDEdge
from src.geometry import se2
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.runtime.maplite2.hdmap.model import TYPE_CLASS, TYPES, HDMapModel, HDModelError
from src.runtime.maplite2.hdmap.render import parameter_points, render
from tests.helpers.hd_maps import exact_crossroads_sd
from tests.helpers.sd_maps import y_sd


def test_layers_and_parameter_counts():
    m = HDMapModel(y_sd(), knot_dist=5.0)
    assert len(m.ports) == 3 and sorted(m.intersections) == [0]
    assert sorted(sorted(e for e, _ in r) for r in m.roads) == [[0], [1], [2, 3]]   # joint 3 inside a road
    assert sorted(m.segments) == [(0, -1), (0, 1), (1, 1), (2, -1), (2, 1), (3, -1), (3, 1)]
    for e in m.sd.edges:
        ek = m.edge_knots(e.id)
        assert np.diff(ek.s).max() <= 5.0 + 1e-9 and ek.s[0] == 0 and ek.s[-1] == pytest.approx(e.length)
        assert ek.n_lines == e.lanes_forward + e.lanes_backward - 1
    assert m.n_params == sum(2 * len(ek.s) + ek.lines.size for ek in m.edges.values()) + 4 * len(m.ports)
    for name in TYPES:   # index groups partition the flat vector
        assert np.all(m.type_of(m.groups[name]) == name)
    assert sum(len(g) for g in m.groups.values()) == m.n_params
    assert set(m.class_of(m.groups["port_a"])) == {TYPE_CLASS["port_a"]} == {"intersection"}
    # joint: both sections share the normal there, so the boundaries meet without a wedge
    np.testing.assert_allclose(m.edges[2].normal[-1], m.edges[3].normal[0], atol=1e-12)
    # nominal lateral coordinates: the 2+2 road's divider is line 1, at 0 lanes
    np.testing.assert_allclose(m.edges[3].line_coord, [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(m.edges[1].line_coord, [0.0])   # one-way: the SD line is its middle


def _theta(m: HDMapModel) -> np.ndarray:
    rng = np.random.default_rng(3)
    t = np.zeros(m.n_params)
    for ek in m.edges.values():
        t[ek.rb] = -ek.lanes_right * 3.4 + rng.normal(0, 0.2, len(ek.s))
        t[ek.lb] = ek.lanes_left * 3.4 + rng.normal(0, 0.2, len(ek.s))
        t[ek.lines] = ek.line_coord * 3.4
    for p in m.ports:
        t[list(p.params)] = [12.0 + rng.normal(), rng.normal(0, 0.1), 3.5 * p.lanes_right, 3.5 * p.lanes_left]
    return t


def test_moving_the_basemap_moves_the_geometry_and_keeps_theta():
    m = HDMapModel(y_sd())
    m = m.copy_values(_theta(m))
    pose = (250.0, -80.0, 2.1)
    moved = m.transformed_basemap(*pose)
    np.testing.assert_array_equal(moved.mean, m.mean)
    a, b = render(m), render(moved)
    for ra, rb in ((a.roads, b.roads), (a.intersections, b.intersections), (a.lane_lines, b.lane_lines)):
        assert len(ra) == len(rb) > 0
        for p, q in zip(ra, rb):
            np.testing.assert_allclose(se2.transform_points(pose, p), q, atol=1e-9)
    # rendering in a frame = rendering the basemap moved into that frame
    c = render(m, frame=pose)
    inv = se2.inverse(pose)
    d = render(m.transformed_basemap(*inv))
    for p, q in zip(c.roads + c.intersections, d.roads + d.intersections):
        np.testing.assert_allclose(p, q, atol=1e-9)


def test_parameter_points_and_in_view():
    m = HDMapModel(y_sd())
    theta = _theta(m)
    ek = m.edges[0]
    pts, owner = parameter_points(m, theta, ek.rb[3:5])
    np.testing.assert_allclose(pts, ek.base[3:5] + theta[ek.rb[3:5], None] * ek.normal[3:5])
    np.testing.assert_array_equal(owner, [0, 1])
    # a port parameter: points along its port line, the same for all four parameters of the port
    port = m.ports[0]
    g = m.port_geometry(theta)
    pts, owner = parameter_points(m, theta, [port.params[1]], port_samples=5)
    assert len(pts) == 5 and np.all(owner == 0)
    np.testing.assert_allclose(pts[0], g["right"][0])
    np.testing.assert_allclose(pts[-1], g["left"][0])
    width = np.linalg.norm(g["left"][0] - g["right"][0])
    assert width == pytest.approx(theta[port.params[2]] + theta[port.params[3]])
    # vehicle frame
    pose = (30.0, 2.0, 0.3)
    local, _ = parameter_points(m, theta, ek.rb, frame=pose)
    np.testing.assert_allclose(local, se2.to_frame(pose, m.knot_points(theta, ek.rb)))
    # in view: the anchors inside a 10 m half-extent square around the pose
    view = m.in_view(pose, 10.0, theta)
    anchors = se2.to_frame(pose, m.anchors(theta))
    np.testing.assert_array_equal(view, np.all(np.abs(anchors) <= 10.0, axis=1))
    assert 0 < view.sum() < m.n_params and np.all(m.p_edge[view & (m.p_knot >= 0)] == 0)
    assert not view[m.groups_union((3, 4, 5, 6))].any()   # the node at (0, 0) is 30 m away


def test_bad_input_is_named():
    m = HDMapModel(y_sd())
    with pytest.raises(HDModelError, match="SD edge 99 is not in the HD map model"):
        m.edge_knots(99)
    with pytest.raises(HDModelError, match="SD node 1 is not an intersection"):
        m.node_ports(1)
    with pytest.raises(HDModelError, match=r"theta: shape \(3,\); expected finite"):
        render(m, np.zeros(3))
    with pytest.raises(HDModelError, match="knot_dist"):
        HDMapModel(y_sd(), knot_dist=0.0)
    sd = y_sd()
    sd.edges[1] = SDEdge(1, 2, 0, sd.edges[1].polyline, lanes_forward=0, lanes_backward=0)
    with pytest.raises(HDModelError, match=r"edge 1 lanes_forward/lanes_backward = \(0, 0\)"):
        HDMapModel(sd)
    with pytest.raises(HDModelError, match="idx"):
        parameter_points(m, None, [m.n_params])


def test_fit_rendering_matches_real_map_structure(crossroads):
    fit = fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)
    out = render(fit.model)
    assert len(out.roads) == 4 and len(out.intersections) == 1 and len(out.lane_lines) == 4
    # roads and the intersection share the port corners: no gap at the ports
    ring = out.intersections[0]
    for road in out.roads:
        assert min(np.linalg.norm(ring - road[0], axis=1)) < 1e-9


def test_ports_that_pass_each_other_render_no_road():
    m = HDMapModel(exact_crossroads_sd())
    theta = _theta(m)
    for p in m.ports:
        theta[p.params[0]] = 70.0   # beyond the 60 m edge
    assert render(m, theta).roads == []
