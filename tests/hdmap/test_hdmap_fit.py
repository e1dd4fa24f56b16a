"""Known-answer fits (thesis 4.3.1 model, 4.3.3 "HD Map Initialization"): a straight two-way road and
a 4-way crossroads with known widths, lane lines and ports; rendering the fit gives back the GT."""

import numpy as np
import pytest

from src.maps.hd_raster import fill_polygons, world_to_pixel
from src.maps.hd_to_sd import derive_sd_map
from src.runtime.maplite2.hdmap.fit import fit_hd_map, road_region_iou
from src.runtime.maplite2.hdmap.render import render
from tests.helpers.hd_maps import ARM_R0, ARM_R1, ARM_W, ROAD_Y, exact_crossroads_sd


def test_straight_road_recovers_widths_and_lane_lines(straight_road):
    sd = derive_sd_map(straight_road, 0.0)
    fit = fit_hd_map(straight_road, sd, knot_dist=5.0, iou_resolution_m=0.1)
    (e,) = sd.edges
    ek = fit.model.edges[e.id]
    sign = float(ek.normal[0, 1])                      # +1 when the edge runs along +x
    assert abs(sign) == pytest.approx(1.0)
    y = ROAD_Y
    want_rb, want_lb = (y["rb"], y["lb"]) if sign > 0 else (-y["lb"], -y["rb"])
    want_lines = np.array(y["lines"]) * sign
    assert fit.measured.all()
    np.testing.assert_allclose(fit.theta[ek.rb], want_rb, atol=0.02)
    np.testing.assert_allclose(fit.theta[ek.lb], want_lb, atol=0.02)
    np.testing.assert_allclose(fit.theta[ek.lines], np.broadcast_to(np.sort(want_lines), ek.lines.shape), atol=0.02)
    assert fit.iou > 0.995
    # the rendered road is the GT rectangle and the lane lines lie on the GT lines
    (ring,) = render(fit.model).roads
    assert ring[:, 1].min() == pytest.approx(y["rb"], abs=0.02) and ring[:, 1].max() == pytest.approx(y["lb"], abs=0.02)
    lines = render(fit.model).lane_lines
    assert sorted(round(float(l[:, 1].mean()), 2) for l in lines) == sorted(y["lines"])


def test_crossroads_recovers_ports_and_knots(crossroads):
    sd = exact_crossroads_sd()
    fit = fit_hd_map(crossroads, sd, knot_dist=5.0, iou_resolution_m=0.1)
    m = fit.model
    assert len(m.ports) == 4 and fit.stats["ports_measured"] == 4
    for p in m.ports:
        d, a, r, l = fit.theta[list(p.params)]
        assert d == pytest.approx(ARM_R0, abs=0.02)
        assert a == pytest.approx(0.0, abs=0.005)
        assert r == pytest.approx(ARM_W, abs=0.02) and l == pytest.approx(ARM_W, abs=0.02)
    for ek in m.edges.values():
        inside = (ek.s > ARM_R0 + 0.5) & (ek.s < ARM_R1 - 0.5)
        # the edges run from the node outwards: right of them is the -n (outgoing) lane
        np.testing.assert_allclose(fit.theta[ek.rb[inside]], -ARM_W, atol=0.02)
        np.testing.assert_allclose(fit.theta[ek.lb[inside]], ARM_W, atol=0.02)
        np.testing.assert_allclose(fit.theta[ek.lines[inside]], 0.0, atol=0.02)
        assert fit.measured[ek.rb[inside]].all()


def test_crossroads_rendering_reproduces_the_gt(crossroads):
    fit = fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0.1)
    out = render(fit.model)
    # intersection polygon = the 8 GT road-end corners, each on the GT intersection polygon's boundary
    (ring,) = out.intersections
    corners = {(round(x, 1) + 0.0, round(y, 1) + 0.0) for x, y in ring[:-1]}
    want = set()
    for k in range(4):
        c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
        for x, y in [(ARM_R0, ARM_W), (ARM_R0, -ARM_W)]:
            want.add((round(c * x - s * y, 1) + 0.0, round(s * x + c * y, 1) + 0.0))
    assert len(ring) == 9 and corners == want
    # roads: the GT arm rectangles (IoU of the rendered roads alone against the GT road lanes)
    lo, hi = np.array([-62.0, -62.0]), np.array([62.0, 62.0])
    shape, centre, res = (1240, 1240), np.zeros(2), 0.1
    gt_roads = fill_polygons(shape, [world_to_pixel(p, centre, 0.0, shape, res) for p in crossroads.road_polygons()])
    est_roads = fill_polygons(shape, [world_to_pixel(p, centre, 0.0, shape, res) for p in out.roads])
    assert np.count_nonzero(gt_roads & est_roads) / np.count_nonzero(gt_roads | est_roads) > 0.99
    # the whole road region: only the chamfered intersection corners differ (thesis 4.4.3's model limit)
    assert road_region_iou(crossroads, out, 0.1, (lo, hi)) == pytest.approx(fit.iou, abs=1e-9)
    assert fit.iou > 0.93


def test_fit_on_a_perturbed_sd_map_still_reproduces_the_roads(crossroads):
    sd = derive_sd_map(crossroads, perturb_m=3.0, seed=4)
    fit = fit_hd_map(crossroads, sd, iou_resolution_m=0.1)
    assert fit.stats["ports_measured"] == 4
    assert fit.iou > 0.9
    # every rendered boundary vertex along the arms lies on a GT road border (|lateral| = 3.5 m)
    pts = np.concatenate(render(fit.model).borders)
    along, lateral = np.abs(pts).max(axis=1), np.abs(pts).min(axis=1)
    sel = (along > ARM_R0 + 2) & (along < ARM_R1 - 2)
    assert sel.sum() > 60
    np.testing.assert_allclose(lateral[sel], ARM_W, atol=0.02)


def test_fit_is_frame_invariant(straight_road, crossroads):
    """Moving GT and SD together leaves the fitted Theta unchanged (the parameters are relative)."""
    x, y, yaw = 123.0, -45.0, 0.7
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    sd = exact_crossroads_sd()
    a = fit_hd_map(crossroads, sd, iou_resolution_m=0)
    b = fit_hd_map(crossroads.transformed(R, [x, y]), sd.transformed(x, y, yaw), iou_resolution_m=0)
    np.testing.assert_allclose(a.theta, b.theta, atol=1e-6)
    sd2 = derive_sd_map(straight_road, 0.0)
    a = fit_hd_map(straight_road, sd2, iou_resolution_m=0)
    b = fit_hd_map(straight_road.transformed(R, [x, y]), sd2.transformed(x, y, yaw), iou_resolution_m=0)
    np.testing.assert_allclose(a.theta, b.theta, atol=1e-6)


def test_region_port_fit_pulls_the_ports_to_the_kerb_corners(crossroads):
    """The crossroads' GT junction is a plus (the straight-through lanes): the chords between GT road
    ends (10 m out) cut across its corners; the region fit moves each port to the corner of the
    crossing road (3.5 m out; the 1 m grid and the 0.5 m refinement raster leave 4-6 m) and
    recovers the plus almost exactly."""
    sd = exact_crossroads_sd()
    geo = fit_hd_map(crossroads, sd, iou_resolution_m=0.1)
    reg = fit_hd_map(crossroads, sd, iou_resolution_m=0.1, ports="region")
    assert reg.stats["port_fit"] == "region" and reg.stats["port_refine_nodes"] == 1
    assert reg.iou > geo.iou + 0.03 and reg.iou > 0.98
    for p in reg.model.ports:
        d, a, r, l = reg.theta[list(p.params)]
        assert 3.0 <= d <= 6.0 < ARM_R0
        assert a == pytest.approx(0.0, abs=1e-9)
        assert r == pytest.approx(ARM_W, abs=0.05) and l == pytest.approx(ARM_W, abs=0.05)
    # the knots are the geometric fit's: only ports move
    knots = reg.model.groups_union((0, 1, 2))
    np.testing.assert_allclose(reg.theta[knots], geo.theta[knots])


def test_unknown_port_fit_is_an_error(straight_road):
    with pytest.raises(ValueError, match="ports='best'"):
        fit_hd_map(straight_road, derive_sd_map(straight_road, 0.0), ports="best")
