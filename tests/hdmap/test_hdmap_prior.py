"""The MapLite prior (thesis 4.3.3 "HD Map Initialization"): regression of mean and variance per
parameter type, the JSON file, the prior model of any SD map and its fallbacks."""

import json

import numpy as np
import pytest

from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.fit import FitResult
from src.runtime.maplite2.hdmap.model import TYPES, HDMapModel
from src.runtime.maplite2.hdmap.prior import (
    MapLitePrior,
    PriorFormatError,
    fit_prior,
    regress,
)
from tests.helpers.sd_maps import y_sd


def test_regression_recovers_known_mean_and_variance():
    rng = np.random.default_rng(0)
    x = rng.integers(1, 5, 40000).astype(float)
    a, b, v0, v1 = 0.3, -3.4, 0.25, 0.04
    y = a + b * x + rng.normal(0, np.sqrt(v0 + v1 * x ** 2))
    r = regress(x, y)
    assert r.mean == pytest.approx((a, b), abs=0.02)
    assert r.var[0] == pytest.approx(v0, rel=0.15) and r.var[1] == pytest.approx(v1, rel=0.1)
    mu, var = r.predict([2.0])
    assert mu[0] == pytest.approx(a + 2 * b, abs=0.02) and var[0] == pytest.approx(v0 + 4 * v1, rel=0.05)
    # one feature value: the sample mean and mean squared residual
    c = regress(np.ones(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert c.mean == (3.0, 0.0) and c.var == (2.0, 0.0)
    with pytest.raises(ValueError, match="regress"):
        regress([], [])


def _synthetic_fits(seed=0, n_maps=3):
    """Fits whose values follow known laws: boundaries 3.4 m per lane, lines 3.4 m per coordinate,
    port distance 8 + 1.5 per cross lane at degree 3, angles N(0, 0.1^2), widths 3.5 per lane."""
    rng = np.random.default_rng(seed)
    fits = []
    for _ in range(n_maps):
        m = HDMapModel(y_sd())
        t = np.zeros(m.n_params)
        g = m.groups
        t[g["rb"]] = -3.4 * m.feature[g["rb"]] + rng.normal(0, 0.5, len(g["rb"]))
        t[g["lb"]] = 3.4 * m.feature[g["lb"]] + rng.normal(0, 0.5, len(g["lb"]))
        t[g["line"]] = 3.4 * m.feature[g["line"]] + rng.normal(0, 0.2, len(g["line"]))
        t[g["port_d"]] = 8 + 1.5 * m.feature[g["port_d"]] + rng.normal(0, 1.0, len(g["port_d"]))
        t[g["port_a"]] = rng.normal(0, 0.1, len(g["port_a"]))
        for k in ("port_r", "port_l"):
            t[g[k]] = 3.5 * m.feature[g[k]] + rng.normal(0, 0.3, len(g[k]))
        fits.append(FitResult(m.copy_values(t, np.zeros(m.n_params)), np.ones(m.n_params, bool), 1.0, "synthetic"))
    return fits


def test_fit_prior_and_model_for():
    prior = fit_prior(_synthetic_fits(n_maps=40), {"what": "synthetic"})
    assert prior.types["rb"].groups["all"].mean == pytest.approx((0.0, -3.4), abs=0.1)
    assert prior.types["line"].groups["all"].mean[1] == pytest.approx(3.4, abs=0.05)
    assert prior.types["port_a"].groups["3"].var[0] == pytest.approx(0.01, rel=0.3)
    model, warnings = prior.model_for(y_sd())
    assert warnings == []
    ek = model.edges[3]   # 2 + 2 lanes: boundary 2 lanes out
    np.testing.assert_allclose(model.mean[ek.rb], -6.8, atol=0.3)
    np.testing.assert_allclose(model.mean[ek.lines[:, 1]], 0.0, atol=0.2)   # the centre divider
    assert np.all(model.var > 0) and np.all(np.isfinite(model.mean))
    assert model.var[ek.rb].mean() == pytest.approx(0.25, rel=0.5)


def test_unknown_lane_count_and_unseen_degree_fall_back_with_warnings():
    prior = fit_prior(_synthetic_fits(n_maps=4))
    nodes = {0: SDNode(0, np.zeros(2), "intersection")}
    edges = []
    for i in range(5):   # degree 5: never seen (training has degree 3 only)
        phi = 2 * np.pi * i / 5
        nodes[i + 1] = SDNode(i + 1, 50 * np.array([np.cos(phi), np.sin(phi)]), "terminal")
        lanes = (0, 0) if i == 2 else (1, 1)
        edges.append(SDEdge(i, 0, i + 1, np.stack([np.zeros(2), nodes[i + 1].xy]), lanes_forward=lanes[0],
                            lanes_backward=lanes[1]))
    model, warnings = prior.model_for(SDMap(nodes, edges, source="star"))
    text = "\n".join(warnings)
    assert "SD edge 2: no lane count" in text and "twoway default 1+1" in text
    assert "degree 5" in text and "using degree 3" in text
    assert model.lane_counts[2] == (1, 1)
    d = model.groups["port_d"]
    mu3, _ = prior.types["port_d"].groups["3"].predict(model.feature[d])
    np.testing.assert_allclose(model.mean[d], mu3)


def test_save_load_roundtrip_and_bad_files(tmp_path):
    prior = fit_prior(_synthetic_fits(n_maps=2), {"maps": ["a"]})
    path = prior.save(tmp_path / "prior.json")
    back = MapLitePrior.load(path)
    assert back.to_json() == prior.to_json()
    a, _ = prior.model_for(y_sd())
    b, _ = back.model_for(y_sd())
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.var, b.var)
    assert path.stat().st_size < 20000

    good = json.loads(path.read_text())

    def write(data, name):
        p = tmp_path / name
        p.write_text(json.dumps(data) if not isinstance(data, str) else data)
        return p

    bad = dict(good, version=2)
    with pytest.raises(PriorFormatError, match=r"v2.json: field 'version' is 2; expected 1"):
        MapLitePrior.load(write(bad, "v2.json"))
    bad = json.loads(json.dumps(good))
    bad["types"]["rb"]["groups"]["all"]["mean"] = [1.0, 2.0, 3.0]
    with pytest.raises(PriorFormatError, match=r"shape.json: field 'types.rb.groups.all.mean' is \[1.0, 2.0, 3.0\]; "
                                                "expected a list of 2"):
        MapLitePrior.load(write(bad, "shape.json"))
    bad = json.loads(json.dumps(good))
    del bad["types"]["port_a"]
    with pytest.raises(PriorFormatError, match="missing.json: field 'types.port_a'"):
        MapLitePrior.load(write(bad, "missing.json"))
    with pytest.raises(PriorFormatError, match="text.json: not JSON"):
        MapLitePrior.load(write("{nope", "text.json"))
    with pytest.raises(PriorFormatError, match="nothing.json: no such file"):
        MapLitePrior.load(tmp_path / "nothing.json")
    assert set(good["types"]) == set(TYPES) - {"corner"}   # a global-corner prior: no per-corner type


def test_prior_ports_on_a_short_edge_do_not_fold():
    """Two 3-way nodes 12 m apart: the degree-3 prior (about 11 m per port) would put the two ports
    of the short edge past each other, so the road between them would vanish; model_for clips them
    to 0.45 of the edge (no warning: lane counts and degrees are known), leaving every other port
    at the regression's value."""
    from src.runtime.maplite2.hdmap.render import render

    prior = fit_prior(_synthetic_fits(n_maps=4))
    nodes = {0: SDNode(0, np.zeros(2), "intersection"), 1: SDNode(1, np.array([12.0, 0.0]), "intersection")}
    edges = [SDEdge(0, 0, 1, np.array([[0.0, 0.0], [12.0, 0.0]]), lanes_forward=1, lanes_backward=1)]
    for k, (node, xy) in enumerate([(0, (-60.0, 0.0)), (0, (0.0, 60.0)), (1, (72.0, 0.0)), (1, (12.0, -60.0))]):
        nodes[k + 2] = SDNode(k + 2, np.array(xy), "terminal")
        edges.append(SDEdge(k + 1, node, k + 2, np.stack([nodes[node].xy, nodes[k + 2].xy]),
                            lanes_forward=1, lanes_backward=1))
    model, warnings = prior.model_for(SDMap(nodes, edges, source="short"))
    assert warnings == []
    short = [model.ports[p].params[0] for p in model.edges[0].ports]
    np.testing.assert_allclose(model.mean[short], 0.45 * 12.0)
    d = model.groups["port_d"]
    others = np.setdiff1d(d, short)
    mu3, _ = prior.types["port_d"].groups["3"].predict(model.feature[others])
    assert mu3.min() > 0.45 * 12.0                    # the test's premise: the plain prior folds
    np.testing.assert_allclose(model.mean[others], mu3)
    assert 0 in render(model).road_edges
