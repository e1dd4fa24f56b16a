"""Lanelet2 export of the HD map model (thesis 4.3.1 model; ours, beyond the thesis): the export of
the fitted crossroads loads in lanelet2 with no errors, its routing graph (German vehicle rules)
routes every entry lane to every exit of the other arms, and load_hd_map reads back lanes on the
rendered geometry in the SD map's frame; a real map's fit exports, reloads and routes a drive; bad
input is refused and leaves nothing half-written."""

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from src.maps.hd_loader import load_hd_map
from src.maps.hd_paths import lane_path
from src.maps.hd_to_sd import derive_sd_map
from src.maps.lanelet2_reader import first_node_latlon
from src.maps.sd_map import SDEdge, SDMap, SDNode, resample_polyline
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.runtime.maplite2.hdmap.model import HDMapModel
from src.runtime.maplite2.hdmap.render import render
from src.runtime.maplite2.hdmap.lanelet2_export import Lanelet2ExportError, export_lanelet2
from tests.helpers.hd_maps import exact_crossroads_sd
from tests.helpers.hdmap_estimation import perturbed
from tests.helpers.paths import ROOT, need
from tests.helpers.real_maps import OTHER_MAPS, TRAIN_MAPS

lanelet2 = pytest.importorskip("lanelet2")
from lanelet2.io import Origin
from lanelet2.projection import UtmProjector


def load_back(path):
    """lanelet2's own load (origin = the file's first node, as the reader does), its errors, and the
    routing graph under the German vehicle rules."""
    lmap, errors = lanelet2.io.loadRobust(str(path), UtmProjector(Origin(*first_node_latlon(path))))
    rules = lanelet2.traffic_rules.create(lanelet2.traffic_rules.Locations.Germany,
                                          lanelet2.traffic_rules.Participants.Vehicle)
    return lmap, errors, lanelet2.routing.RoutingGraph(lmap, rules)


@pytest.fixture
def crossroads_fit(crossroads):
    return fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)


def geo_sd(sd: SDMap, epsg=32632, origin=(457893.1, 5427999.7)) -> SDMap:
    return SDMap(sd.nodes, sd.edges, epsg, np.array(origin, float), sd.source)


# ---- the crossroads ---------------------------------------------------------------------------
def test_crossroads_export_routes_every_entry_to_every_other_arm(crossroads_fit, tmp_path):
    model = crossroads_fit.model
    rep = export_lanelet2(model, tmp_path / "crossroads.osm")
    lmap, errors, graph = load_back(rep.path)
    assert errors == [] and graph.checkValidity() == []
    assert len(rep.lanes) == 8 and len(rep.connectors) == 4 * 3 and rep.reoriented == [] and rep.rebuilt == []
    assert any("no geo-reference" in w for w in rep.warnings)
    L = lmap.laneletLayer
    # arm i: edge i from the centre (u) outwards; entries drive v -> u (dir -1), exits u -> v (dir +1)
    for i in range(4):
        entry = L[rep.lanes[(i, -1, 0)]]
        turns = []
        for j in range(4):
            exit_ = L[rep.lanes[(j, 1, 0)]]
            path = graph.shortestPath(entry, exit_)
            if j == i:
                assert path is None                                 # no U-turn onto the same arm
                continue
            assert path is not None and len(path) == 3              # entry, intersection lanelet, exit
            assert path[1].id == rep.connectors[(entry.id, exit_.id)]
            turns.append(path[1].attributes["turn_direction"])
        assert sorted(turns) == ["left", "right", "straight"]
    for (e, d, _), lid in rep.lanes.items():
        ll = L[lid]
        assert {k: ll.attributes[k] for k in ("subtype", "location", "one_way")} == {
            "subtype": "road", "location": "urban", "one_way": "yes"}
        assert ll.rightBound.attributes["type"] == "road_border"
        assert (ll.leftBound.attributes["type"], ll.leftBound.attributes["subtype"]) == ("line_thin", "solid")
    for e in range(4):   # the two directions share the centre line
        fwd, back = L[rep.lanes[(e, 1, 0)]], L[rep.lanes[(e, -1, 0)]]
        assert fwd.leftBound.id == back.leftBound.id and back.leftBound.inverted()
    for cid in rep.connectors.values():
        assert L[cid].leftBound.attributes["type"] == "virtual"


def _dist_to(lines: list[np.ndarray], pts: np.ndarray) -> np.ndarray:
    tree = cKDTree(np.concatenate([resample_polyline(p, 0.02) for p in lines]))
    return tree.query(pts)[0]


def test_load_hd_map_reads_back_the_rendered_lanes(crossroads_fit, tmp_path):
    """Geo-referenced SD map: the export comes back in the SD map's local frame and origin, and the
    road lanes' boundaries lie on the rendered borders / lane lines (and cover them)."""
    fit = crossroads_fit
    model = HDMapModel(geo_sd(fit.model.sd), fit.model.knot_dist).copy_values(fit.theta)
    rep = export_lanelet2(model, tmp_path / "geo.osm")
    assert rep.warnings == [] and rep.epsg == 32632
    hd = load_hd_map(rep.path)
    assert hd.epsg == 32632
    np.testing.assert_allclose(hd.origin, model.sd.origin, atol=1e-3)
    rm = render(model)
    rendered = rm.borders + rm.lane_lines
    road = [lane for lane in hd.lanes.values() if not lane.in_intersection]
    assert len(road) == 8 and len(hd.intersections) == 1
    exported = [b for lane in road for b in (lane.left, lane.right)]
    assert _dist_to(rendered, np.concatenate(exported)).max() < 0.03
    assert _dist_to([resample_polyline(b, 0.1) for b in exported], np.concatenate(rendered)).max() < 0.03


def test_the_prior_or_any_theta_exports(crossroads_fit, tmp_path):
    prior = perturbed(crossroads_fit, seed=4)
    rep = export_lanelet2(prior, tmp_path / "prior.osm")
    _, errors, graph = load_back(rep.path)
    assert errors == [] and graph.checkValidity() == [] and rep.n_lanelets == 20
    # theta overrides the model's mean: the file holds the fit, not the prior
    rep2 = export_lanelet2(prior, tmp_path / "fit.osm", theta=crossroads_fit.theta)
    assert rep2.path.read_text() != rep.path.read_text()


def nominal(model: HDMapModel, lane_m: float = 3.5) -> HDMapModel:
    """The model's nominal layout (module doc of hdmap_model): boundaries and lines ``lane_m`` per lane."""
    mean = np.zeros(model.n_params)
    for name, sign in (("rb", -1.0), ("lb", 1.0), ("line", 1.0)):
        idx = model.groups[name]
        mean[idx] = sign * lane_m * model.feature[idx]
    return model.copy_values(mean)


@pytest.mark.parametrize("b_reversed", [False, True])
def test_a_lane_gained_at_a_joint_is_routed(tmp_path, b_reversed):
    """A two-way road along +x, 1 + 1 lanes west of a joint at x = 0 and 2 + 1 east of it (edge B
    drawn either way): the eastbound lane continues into the inner of B's two eastbound lanes (the
    new one on the right is a lane change away), the westbound lane continues straight."""
    nodes = {0: SDNode(0, np.array([-50.0, 0.0]), "terminal"), 1: SDNode(1, np.zeros(2), "joint"),
             2: SDNode(2, np.array([50.0, 0.0]), "terminal")}
    a = SDEdge(0, 0, 1, np.array([[-50.0, 0.0], [0.0, 0.0]]), lanes_forward=1, lanes_backward=1)
    b = (SDEdge(1, 2, 1, np.array([[50.0, 0.0], [0.0, 0.0]]), lanes_forward=1, lanes_backward=2) if b_reversed
         else SDEdge(1, 1, 2, np.array([[0.0, 0.0], [50.0, 0.0]]), lanes_forward=2, lanes_backward=1))
    model = nominal(HDMapModel(SDMap(nodes, [a, b], source="joint road")))
    rep = export_lanelet2(model, tmp_path / "joint.osm")
    assert rep.joints_merged == 3 and rep.reoriented == [] and rep.rebuilt == []
    lmap, errors, graph = load_back(rep.path)
    assert errors == [] and graph.checkValidity() == []
    L = lmap.laneletLayer
    east, west = (-1, 1) if b_reversed else (1, -1)            # B's direction codes for east / west
    inner, outer = L[rep.lanes[(1, east, 1)]], L[rep.lanes[(1, east, 0)]]
    a_east, a_west, b_west = L[rep.lanes[(0, 1, 0)]], L[rep.lanes[(0, -1, 0)]], L[rep.lanes[(1, west, 0)]]
    assert [x.id for x in graph.following(a_east)] == [inner.id]
    assert [x.id for x in graph.following(b_west)] == [a_west.id]
    assert graph.right(inner).id == outer.id                  # the gained lane: a lane change away
    assert graph.getRoute(a_east, outer) is not None
    # the merged points sit on both edges' rendered ends (nominal: the same offsets at the joint)
    np.testing.assert_allclose([a_east.leftBound[len(a_east.leftBound) - 1].y, inner.leftBound[0].y], 0.0,
                               atol=1e-6)


# ---- a real map ------------------------------------------------------------------------------
def lanelets_at(lmap, xy, direction):
    """Lanelets of the export containing ``xy`` whose centre line there runs along ``direction``."""
    out = []
    p = lanelet2.core.BasicPoint2d(*xy)
    for ll in lmap.laneletLayer:
        if lanelet2.geometry.inside(ll, p):
            c = np.array([[q.x, q.y] for q in ll.centerline])
            k = int(np.argmin(np.linalg.norm(c - xy, axis=1)))
            if (c[min(k + 1, len(c) - 1)] - c[max(k - 1, 0)]) @ direction > 0:
                out.append(ll)
    return out


def test_real_map_fit_exports_reloads_and_routes_the_drives(tmp_path):
    hd = load_hd_map(need(OTHER_MAPS["DEU_Starnberg-1_1_T-1"]))
    fit = fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=0), iou_resolution_m=0)
    rep = export_lanelet2(fit.model, tmp_path / "starnberg.osm")
    lmap, errors, graph = load_back(rep.path)
    assert errors == [] and graph.checkValidity() == []
    # measured: 33 road lanes, 82 intersection lanelets; 2 road lanelets fold (ports past their knots)
    assert len(rep.lanes) == 33 and len(rep.connectors) == 82
    assert len(rep.reoriented) <= 0.05 * rep.n_lanelets
    back = load_hd_map(rep.path)
    assert len(back.lanes) == rep.n_lanelets and len(back.intersections) == len(fit.model.intersections)
    # every GT drive through intersection 1 (as the estimator's real-map test drives): the export
    # routes from a lanelet at the drive's start to one at its end (two of them end inside the next
    # intersection)
    for lane_id in hd.intersections[1].lane_ids:
        path = lane_path(hd, lane_id)
        starts = lanelets_at(lmap, path[5], path[6] - path[4])
        ends = lanelets_at(lmap, path[-6], path[-5] - path[-7])
        assert starts and ends, (lane_id, len(starts), len(ends))
        assert any(graph.getRoute(s, e) is not None for s in starts for e in ends), lane_id


def test_karlsruhe_fit_routes_what_the_sd_map_routes(tmp_path):
    """Of the pairs of SD segments (edge, direction) the SD graph connects (through intersections to
    the other arms, along joints), the export's routing graph connects nearly all."""
    hd = load_hd_map(need(TRAIN_MAPS["lanelet2_karlsruhe_mapping_example"]))
    model = fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=0), iou_resolution_m=0).model
    rep = export_lanelet2(model, tmp_path / "karlsruhe.osm")
    lmap, errors, graph = load_back(rep.path)
    assert errors == [] and graph.checkValidity() == []
    segs: dict[tuple[int, int], list[int]] = {}
    for (e, d, _), lid in rep.lanes.items():
        segs.setdefault((e, d), []).append(lid)
    sd = model.sd

    def successors(seg):
        e, d = seg
        node = sd.edges[e].v if d == 1 else sd.edges[e].u
        return [(o.id, dd) for o in sd.edges if o.id != e for dd, start in ((1, o.u), (-1, o.v))
                if start == node and (o.id, dd) in segs]

    pairs = ok = 0
    for s0, lanes in segs.items():
        seen, stack = {s0}, [s0]
        while stack:
            for q in successors(stack.pop()):
                if q not in seen:
                    seen.add(q)
                    stack.append(q)
        reach = {x.id for lid in lanes for x in graph.reachableSet(lmap.laneletLayer[lid], 1e9, 0, True)}
        for s1 in seen - {s0}:
            pairs += 1
            ok += any(lid in reach for lid in segs[s1])
    # measured: 634 of 654; the rest sit behind intersection lanelets whose end points cross
    # (ports overlapping in the fit), which lanelet2 turns around on load (rep.reoriented)
    assert pairs > 600 and ok / pairs > 0.95, (ok, pairs)


# ---- bad input ---------------------------------------------------------------------------------
def test_nan_parameter_is_named_and_nothing_is_written(crossroads_fit, tmp_path):
    model = crossroads_fit.model
    theta = crossroads_fit.theta.copy()
    i = int(model.edges[2].rb[3])
    theta[i] = np.nan
    out = tmp_path / "map.osm"
    out.write_text("previous map")
    with pytest.raises(Lanelet2ExportError, match=rf"theta\[{i}\] \(rb of SD edge 2, knot 3\) is nan"):
        export_lanelet2(model, out, theta=theta)
    port = model.ports[1].params[1]
    theta = crossroads_fit.theta.copy()
    theta[port] = np.inf
    with pytest.raises(Lanelet2ExportError, match=r"port_a of port 1 \(SD node 0, edge 1\)"):
        export_lanelet2(model, out, theta=theta)
    assert out.read_text() == "previous map" and sorted(p.name for p in tmp_path.iterdir()) == ["map.osm"]


def test_bad_paths_are_refused(crossroads_fit, tmp_path):
    model = crossroads_fit.model
    with pytest.raises(Lanelet2ExportError, match="does not exist"):
        export_lanelet2(model, tmp_path / "missing" / "map.osm")
    assert not (tmp_path / "missing").exists()
    with pytest.raises(Lanelet2ExportError, match="expected a .osm file name"):
        export_lanelet2(model, tmp_path / "map.xml")
    with pytest.raises(Lanelet2ExportError, match="origin_latlon"):
        export_lanelet2(model, tmp_path / "map.osm", origin_latlon=(float("nan"), 9.0))


def test_a_failing_write_keeps_the_previous_file(crossroads_fit, tmp_path, monkeypatch):
    out = tmp_path / "map.osm"
    export_lanelet2(crossroads_fit.model, out)
    before = out.read_text()

    def broken(path, lmap, projector):
        with open(path, "w") as f:
            f.write("<osm>half")     # what a crash mid-write leaves
        return ["disk full"]

    monkeypatch.setattr(lanelet2.io, "writeRobust", broken)
    with pytest.raises(Lanelet2ExportError, match="disk full"):
        export_lanelet2(perturbed(crossroads_fit, seed=5), out)
    assert out.read_text() == before and sorted(p.name for p in tmp_path.iterdir()) == ["map.osm"]


@pytest.mark.slow         # runs a fresh interpreter
def test_importing_the_exporter_does_not_need_lanelet2():
    code = "import sys, src.runtime.maplite2.hdmap.lanelet2_export; print('lanelet2' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], check=False, cwd=ROOT, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"
