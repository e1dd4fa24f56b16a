"""HD maps synthesised from real OSM extracts for the BEV world (src/sim/bev/osm_hd_maps.py, ours)."""

import numpy as np
import pytest

from src.maps.errors import MapFormatError
from src.maps.hd_loader import load_hd_map
from src.maps.osm_reader import read_osm
from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.model import TYPES
from src.runtime.maplite2.hdmap.prior import OPTIONAL_TYPES, MapLitePrior
from src.sim.bev.osm_hd_maps import (
    SynthParams,
    _params,
    choose_windows,
    clear_ports,
    crop_sd_map,
    sample_theta,
    synthesise,
    widen_lanes,
)
from src.sim.bev.world import generate
from tests.helpers.real_maps import OAKLAND, SD_DIR

PLANET = SD_DIR / "planet_10.068_48.135_10.071_48.137.osm"
pytestmark = pytest.mark.skipif(not OAKLAND.is_file(), reason="real SD map fixtures not present")
LANE_W = 3.6
SMALL = {"crops_per_source": 3, "wide_prob": 0.0}   # fewer windows, OSM lane counts: a quicker fixture


def _prior() -> MapLitePrior:
    """A hand-made prior shaped like the fitted one (3.6 m lanes, metre-scale variances), with one
    global corner shape (no per-corner type, which a prior may leave out)."""
    reg = lambda a, b, v: {"all": {"mean": [a, b], "var": [v, 0.0], "n": 10, "pooled": False}}
    spec = {"rb": ("lanes_right", reg(0.0, -LANE_W, 8.0)), "lb": ("lanes_left", reg(0.0, LANE_W, 8.0)),
            "line": ("line_coordinate", reg(0.0, LANE_W, 7.0)), "port_d": ("cross_lanes", reg(3.0, 0.3, 10.0)),
            "port_a": ("none", reg(0.0, 0.0, 0.4)), "port_r": ("lanes_right", reg(1.0, 3.0, 9.0)),
            "port_l": ("lanes_left", reg(1.0, 3.0, 9.0))}
    assert set(spec) == set(TYPES) - OPTIONAL_TYPES
    return MapLitePrior.from_json({
        "format": "maplite_prior", "version": 1, "knot_dist": 5.0,
        "default_lanes": {"oneway": [1, 0], "twoway": [1, 1]},
        "types": {k: {"feature": f, "by_degree": k in ("port_d", "port_a"), "groups": g} for k, (f, g) in spec.items()},
        "provenance": {}}, "test prior")


@pytest.fixture(scope="module")
def prior_file(tmp_path_factory):
    return _prior().save(tmp_path_factory.mktemp("prior") / "prior.json")


@pytest.fixture(scope="module")
def synth(tmp_path_factory, prior_file):
    root = tmp_path_factory.mktemp("osm_maps")
    return root, synthesise(str(root), {"oakland": str(OAKLAND)}, str(prior_file), SMALL, seed=3)


def test_synthesised_map_loads_with_intersections_and_connected_lanes(synth):
    root, man = synth
    assert man["maps"] and (root / "manifest.json").is_file()
    m = man["maps"][0]
    hd = load_hd_map(root / m["file"], name=m["name"])
    assert len(hd.intersections) >= 4 and m["hd_intersections"] == len(hd.intersections)
    assert m["km"] > 0.5 and m["sd_intersections"] >= SynthParams().min_intersections
    # routing: road lanes run into junction lanes and on into other road lanes
    succ = hd.routing_successors()
    through = [k for k, ln in hd.lanes.items() if ln.in_intersection and ln.predecessors and succ.get(k)]
    assert len(through) >= 2 * len(hd.intersections)
    big = max(hd.routing_components(), key=len)
    assert len(big) >= 0.5 * len(hd.lanes)


def test_crop_keeps_edges_inside_the_window():
    p = SynthParams()
    sd = read_osm(OAKLAND, highways=frozenset(p.highways))
    c = choose_windows(sd, p)[0]
    crop = crop_sd_map(sd, c, p)
    pts = np.concatenate([e.polyline for e in crop.edges])
    assert np.all(np.abs(pts - c) <= p.crop_m / 2 + 1e-6)
    assert sum(1 for d in crop.degree().values() if d >= 3) >= p.min_intersections


def test_sampled_lane_widths_stay_in_range_and_vary_smoothly():
    p = SynthParams(sigma_scale=1.0)        # the prior's full sigma: clipping must hold the widths
    sd = crop_sd_map(read_osm(OAKLAND, highways=frozenset(p.highways)),
                     choose_windows(read_osm(OAKLAND, highways=frozenset(p.highways)), p)[0], p)
    model, _ = _prior().model_for(sd)
    theta = sample_theta(model, p, seed=1)
    lo, hi = p.lane_width_m
    widths, steps = [], []
    for ek in model.edges.values():
        cols = np.concatenate([ek.rb[:, None], ek.lines, ek.lb[:, None]], axis=1)
        w = np.diff(theta[cols], axis=1)
        widths.append(w.ravel())
        steps.append(np.abs(np.diff(theta[cols].mean(1))))
    w = np.concatenate(widths)
    assert np.all(w >= lo - 1e-9) and np.all(w <= hi + 1e-9)
    assert np.ptp(w) > 0.3                   # not all clipped to one value
    # correlated along the edge: knot-to-knot changes of the road's offset are small against its sigma
    assert np.median(np.concatenate(steps)) < 0.5 * np.sqrt(8.0)
    ports = model.groups["port_a"]
    assert np.all(np.abs(theta[ports]) <= p.port_a_max_rad + 1e-12)


def test_widening_gives_two_lanes_per_direction_to_the_named_classes_only():
    sd = read_osm(OAKLAND, highways=frozenset(SynthParams().highways))
    assert widen_lanes(sd, SynthParams(wide_prob=0.0), 0) is sd   # off with probability 0
    assert widen_lanes(sd, SynthParams(wide_classes=()), 0) is sd
    wide = widen_lanes(sd, SynthParams(wide_classes=("secondary",), wide_prob=1.0), 0)
    for a, b in zip(sd.edges, wide.edges):
        default = a.lanes_forward == 1 and a.lanes_backward in (0, 1)
        if a.highway == "secondary" and default:
            assert (b.lanes_forward, b.lanes_backward) == (2, 2 * a.lanes_backward)
        else:
            assert (b.lanes_forward, b.lanes_backward) == (a.lanes_forward, a.lanes_backward)
    assert any(e.highway == "secondary" for e in sd.edges)
    half = [widen_lanes(sd, SynthParams(wide_classes=("secondary", "residential"), wide_prob=0.5), s) for s in (1, 1, 2)]
    counts = [[e.lanes_forward for e in m.edges] for m in half]
    assert counts[0] == counts[1] and counts[0] != counts[2]
    model, _ = _prior().model_for(wide)
    two = [ek for ek in model.edges.values() if ek.lanes[0] == 2]
    assert two and all(ek.n_lines == 1 + 2 * (ek.lanes[1] == 2) for ek in two)   # 2+2: 3 lines, 2+0: 1


def test_same_seed_gives_the_same_files_other_seed_differs(synth, prior_file, tmp_path):
    root, man = synth
    a = synthesise(str(tmp_path / "a"), {"oakland": str(OAKLAND)}, str(prior_file), SMALL, seed=3)
    b = synthesise(str(tmp_path / "b"), {"oakland": str(OAKLAND)}, str(prior_file), SMALL, seed=4)
    f = man["maps"][0]["file"]
    assert (tmp_path / "a" / f).read_bytes() == (root / f).read_bytes()
    assert (tmp_path / "b" / f).read_bytes() != (root / f).read_bytes()
    assert a["maps"][0]["seed"] == man["maps"][0]["seed"] != b["maps"][0]["seed"]


def test_complete_folder_is_not_rewritten(synth, prior_file):
    root, man = synth
    before = (root / "manifest.json").stat().st_mtime_ns
    again = synthesise(str(root), {"oakland": str(OAKLAND)}, str(prior_file), SMALL, seed=3)
    assert man["rewritten"] and not again["rewritten"]
    assert {**again, "rewritten": True} == man and (root / "manifest.json").stat().st_mtime_ns == before


def test_bad_sd_sources_give_clear_errors(tmp_path, prior_file):
    with pytest.raises(MapFormatError, match="no_such.osm.*no such file"):
        synthesise(str(tmp_path / "x"), {"gone": str(tmp_path / "no_such.osm")}, str(prior_file))
    junk = tmp_path / "junk.osm"
    junk.write_text("this is not OSM")
    with pytest.raises(MapFormatError, match="junk.osm"):
        synthesise(str(tmp_path / "y"), {"junk": str(junk)}, str(prior_file))
    if PLANET.is_file():   # a real extract with one junction once service ways are dropped
        with pytest.raises(MapFormatError, match="planet_.*no 300 m window holds 4 intersections"):
            synthesise(str(tmp_path / "z"), {"planet": str(PLANET)}, str(prior_file))
    with pytest.raises(ValueError, match="lane_width_m"):
        _params({"lane_width_m": [4.0, 3.0]})
    with pytest.raises(ValueError, match="wide_prob"):
        _params({"wide_prob": 1.5})
    with pytest.raises(ValueError, match="unknown parameter"):
        _params({"crop": 100})
    assert not (tmp_path / "x" / "manifest.json").exists()


def test_extra_train_map_may_not_clash_with_a_world_map(tmp_path):
    with pytest.raises(ValueError, match="extra train map 'a' clashes"):
        generate(str(tmp_path), maps={"a": "a.osm"}, split={"train": ["a"]}, extra_train={"a": "b.osm"},
                 sizes={"default": {"drives": {"train": 1}}}, progress=False)


def _t_junction() -> SDMap:
    """A 2+2 through road (x axis) with a 1+1 side road leaving its node at (0, 0) along +y."""
    nodes = {0: SDNode(0, np.zeros(2), "intersection"), 1: SDNode(1, np.array([-80.0, 0.0]), "terminal"),
             2: SDNode(2, np.array([80.0, 0.0]), "terminal"), 3: SDNode(3, np.array([0.0, 80.0]), "terminal")}
    line = lambda a, b: np.linspace(nodes[a].xy, nodes[b].xy, 9)
    return SDMap(nodes, [SDEdge(0, 0, 1, line(0, 1), lanes_forward=2, lanes_backward=2),
                         SDEdge(1, 0, 2, line(0, 2), lanes_forward=2, lanes_backward=2),
                         SDEdge(2, 0, 3, line(0, 3), lanes_forward=1, lanes_backward=1)], source="T junction")


def test_cleared_ports_leave_the_crossing_carriageway_known_answer():
    model, _ = _prior().model_for(_t_junction())
    theta = model.mean.copy()
    port_of = {p.edge: p for p in model.ports}
    d = lambda t, e: t[port_of[e].params[0]]
    half = lambda e, side: theta[port_of[e].params[2 if side == "right" else 3]]
    # the prior's port distance (3 + 0.3 x crossing lanes) lies inside the 2+2 road (port lines 7 m each side)
    assert d(theta, 2) == pytest.approx(3.0 + 0.3 * 4) and d(theta, 2) < half(0, "left")
    cleared = clear_ports(model, theta)
    # the side road's port clears the through road's half-strips (widths = their port lines), to 0.25 m
    need = max(half(0, "left"), half(0, "right"), half(1, "left"), half(1, "right"))
    assert need < d(cleared, 2) <= need + 0.25 + 1e-9
    # the through road's ports clear the side road's strip (its port line: 4 m each side), the side
    # road's far end is no constraint
    side = max(half(2, "left"), half(2, "right"))
    for e in (0, 1):
        assert side < d(cleared, e) <= max(side + 0.25, d(theta, e)) + 1e-9
    # everything else untouched, and a cleared theta is a fixed point
    others = np.setdiff1d(np.arange(model.n_params), [p.params[0] for p in model.ports])
    np.testing.assert_array_equal(cleared[others], theta[others])
    np.testing.assert_array_equal(clear_ports(model, cleared), cleared)
