"""The SD map derived from an HD map keeps its topology, and its perturbation is bounded and smooth
(thesis 4.3.1: SD prior with ~10 m centreline errors, correct topology; the BEV worlds' SD maps)."""

import numpy as np
import pytest

from src.maps.hd_structure import assemble_hd_map
from src.maps.hd_to_sd import DisplacementField, derive_sd_map, sd_error_field
from src.maps.sd_map import SDMap

NAMES = ["lanelet2_karlsruhe_mapping_example", "FRA_Anglet-1_1_T-1", "DEU_A9-3_1_T-1", "DEU_Starnberg-1_1_T-1"]
# name: (SD nodes, SD edges, connected components)
EXPECTED = {
    "lanelet2_karlsruhe_mapping_example": (55, 66, 5),
    "FRA_Anglet-1_1_T-1": (5, 4, 1),
    "DEU_A9-3_1_T-1": (8, 7, 1),
    "DEU_Starnberg-1_1_T-1": (14, 15, 1),
}


def point_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", p[:, None] - a[None], ab) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - q, axis=2).min(axis=1)


def lane_pieces(hd):
    """Per road: the (lanes_forward, lanes_backward) of each run of equal-count sections."""
    out = {}
    for road in hd.roads.values():
        runs = []
        for s in road.section_ids:
            sec = hd.sections[s]
            n = [len(hd.segments[g].lane_ids) for g in sec.segment_ids]
            c = (n[0], n[1] if len(n) > 1 else 0) if sec.forward else (0, n[0])
            if not runs or runs[-1] != c:
                runs.append(c)
        out[road.id] = runs
    return out


@pytest.mark.parametrize("name", NAMES)
def test_exact_sd_map_keeps_topology_and_centrelines(hd_maps, name):
    hd = hd_maps[name]
    sd = derive_sd_map(hd, perturb_m=0.0)
    assert isinstance(sd, SDMap) and sd.epsg == hd.epsg and np.array_equal(sd.origin, hd.origin)
    n_nodes, n_edges, n_comp = EXPECTED[name]
    assert (len(sd.nodes), len(sd.edges), len(sd.components())) == (n_nodes, n_edges, n_comp)
    # one edge per run of equal lane counts, carrying those counts
    pieces = lane_pieces(hd)
    assert len(sd.edges) == sum(len(v) for v in pieces.values())
    by_road = {}
    for e in sd.edges:
        by_road.setdefault(e.osm_way_id, []).append(e)
        assert e.oneway == (e.lanes_backward == 0) and e.lanes_forward >= 1
    for rid, runs in pieces.items():
        got = sorted((e.lanes_forward, e.lanes_backward) for e in by_road[rid])
        want = sorted((f, b) if f else (b, 0) for f, b in runs)
        assert got == want
    # node degree at every intersection = road ends meeting there
    deg = sd.degree()
    x_nodes = list(sd.nodes)[: len(hd.intersections)]   # intersections are numbered first
    for x, n in zip(hd.intersections.values(), x_nodes):
        ends = sum(r.ends.count(x.id) for r in hd.roads.values())
        assert deg[n] == ends
        np.testing.assert_allclose(sd.nodes[n].xy, x.centroid)
    # the centreline of every road lies on its edges (within 0.5 m)
    for rid, edges in by_road.items():
        c = hd.road_centerline(rid)
        d = np.min([point_to_polyline(c, e.polyline) for e in edges], axis=0)
        assert d.max() < 0.5, (rid, d.max())
    # edges start and end at their nodes
    for e in sd.edges:
        np.testing.assert_allclose(e.polyline[0], sd.nodes[e.u].xy)
        np.testing.assert_allclose(e.polyline[-1], sd.nodes[e.v].xy)


@pytest.mark.parametrize("name", NAMES)
def test_perturbation_bounded_smooth_topology_kept(hd_maps, name):
    hd = hd_maps[name]
    exact = derive_sd_map(hd, perturb_m=0.0)
    noisy = derive_sd_map(hd, perturb_m=10.0, correlation_length_m=50.0, seed=3)
    assert [(e.u, e.v, e.lanes_forward, e.lanes_backward) for e in noisy.edges] == \
           [(e.u, e.v, e.lanes_forward, e.lanes_backward) for e in exact.edges]
    assert noisy.degree() == exact.degree()
    disp = np.concatenate([b.polyline - a.polyline for a, b in zip(exact.edges, noisy.edges)])
    mag = np.linalg.norm(disp, axis=1)
    assert mag.max() <= 10.0 + 1e-9
    assert mag.max() > 5.0                       # OSM-like: metres, not centimetres
    for a, b in zip(exact.edges, noisy.edges):   # smooth: neighbouring vertices move alike
        step = np.linalg.norm(np.diff(a.polyline, axis=0), axis=1)
        change = np.linalg.norm(np.diff(b.polyline - a.polyline, axis=0), axis=1)
        ok = step > 1e-6
        assert np.all(change[ok] <= 0.6 * step[ok] + 1e-9)   # |grad d| ~ 10 m / 50 m
    np.testing.assert_array_equal(derive_sd_map(hd, seed=3).edges[0].polyline,
                                  derive_sd_map(hd, seed=3).edges[0].polyline)
    assert not np.allclose(derive_sd_map(hd, seed=4).edges[0].polyline, derive_sd_map(hd, seed=3).edges[0].polyline)


@pytest.mark.parametrize("name", ["FRA_Anglet-1_1_T-1", "DEU_Starnberg-1_1_T-1"])
def test_sd_error_field_is_the_displacement_derive_sd_map_applies(hd_maps, name):
    """Exact centreline vertices moved by ``sd_error_field`` are the derived SD map's vertices, and its
    peak over them is perturb_m (the experiments read the SD error itself from it)."""
    hd = hd_maps[name]
    exact = derive_sd_map(hd, perturb_m=0.0, seed=7)
    noisy = derive_sd_map(hd, perturb_m=8.0, seed=7)
    field = sd_error_field(hd, perturb_m=8.0, seed=7)
    pts = np.concatenate([e.polyline for e in exact.edges])
    np.testing.assert_allclose(pts + field(pts), np.concatenate([e.polyline for e in noisy.edges]), atol=1e-9)
    assert np.linalg.norm(field(pts), axis=1).max() == pytest.approx(8.0, abs=1e-6)
    assert np.all(sd_error_field(hd, perturb_m=0.0, seed=7)(pts) == 0.0)
    with pytest.raises(ValueError, match="perturb_m"):
        sd_error_field(hd, perturb_m=-1.0)


def test_displacement_field_correlation_length():
    """Displacements decorrelate over the correlation length: close points agree, far ones do not."""
    rng = np.random.default_rng(0)
    f = DisplacementField(50.0, rng, n=256)
    p = rng.uniform(-2000, 2000, size=(4000, 2))
    d0, d5, d200 = f(p), f(p + [5.0, 0.0]), f(p + [200.0, 0.0])
    corr = lambda a, b: np.corrcoef(a[:, 0], b[:, 0])[0, 1]
    assert corr(d0, d5) > 0.95                   # exp(-25/5000) = 0.995
    assert abs(corr(d0, d200)) < 0.1             # exp(-8) ~ 0
    with pytest.raises(ValueError, match="correlation_length_m"):
        DisplacementField(0.0, rng)


def test_derived_sd_maps_are_usable_by_the_stack(hd_maps):
    from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
    from src.runtime.maplite.planning.road_graph import RoadGraph

    sd = derive_sd_map(hd_maps["FRA_Anglet-1_1_T-1"], perturb_m=5.0)
    dm = RoadDistanceMap(sd)
    assert dm.lookup(sd.edges[0].polyline[len(sd.edges[0].polyline) // 2]) <= 0.5
    g = RoadGraph(sd)
    # from edge 0 towards the junction (its u end; its v end is a terminal, and the planner makes
    # no U-turns) onto edge 2, the next arm
    assert sd.degree()[sd.edges[0].u] >= 3 and sd.edges[2].u == sd.edges[0].u
    a, b = sd.edges[0].polyline[2], sd.edges[2].polyline[-2]
    route = g.plan(a, float(np.arctan2(*(sd.edges[0].polyline[1] - a)[::-1])), b)
    assert route is not None and route.length < sd.edges[0].length + sd.edges[2].length


def test_t_junction_collapses_to_one_node(t_junction_lanes):
    hd = assemble_hd_map(t_junction_lanes)
    sd = derive_sd_map(hd, perturb_m=0.0)
    assert len(sd.edges) == 3 and len(sd.nodes) == 4
    kinds = sorted(n.kind for n in sd.nodes.values())
    assert kinds == ["intersection", "terminal", "terminal", "terminal"]
    assert all(e.oneway and e.lanes_forward == 1 for e in sd.edges)


def test_lane_split_gives_a_joint(lane_split_lanes):
    sd = derive_sd_map(assemble_hd_map(lane_split_lanes), perturb_m=0.0)
    assert sorted(n.kind for n in sd.nodes.values()) == ["joint", "terminal", "terminal"]
    assert sorted(e.lanes_forward for e in sd.edges) == [1, 2]
    with pytest.raises(ValueError, match="perturb_m"):
        derive_sd_map(assemble_hd_map(lane_split_lanes), perturb_m=-1.0)
