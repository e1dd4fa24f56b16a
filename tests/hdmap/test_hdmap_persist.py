"""Persistent HD maps (thesis 7.4.2 future work, beyond the thesis): a crossroads traversal with
oracle distance transforms is saved, loaded as the prior of the next traversal (bit-exact means and
variances), and the second traversal's road IoU is at least the first's; files for another SD map,
format or version are refused naming the file and field; a partially overlapping SD map (another
local region) reuses the matching edges and ports and keeps the prior elsewhere."""

import json
from dataclasses import replace

import numpy as np
import pytest

from src.maps.sd_map import SDEdge, SDMap, SDNode
from src.runtime.maplite2.hdmap.estimator import HDMapEstimator
from src.runtime.maplite2.hdmap.fit import fit_hd_map, road_region_iou
from src.runtime.maplite2.hdmap.model import HDMapModel
from src.runtime.maplite2.hdmap.persist import (
    FORMAT,
    PosteriorFormatError,
    load_posterior,
    save_posterior,
    structure,
)
from src.runtime.maplite2.hdmap.render import render
from tests.helpers.hd_maps import exact_crossroads_sd
from tests.helpers.hdmap_estimation import drive, perturbed, swath_iou

ALONG_X = [np.array([x, -1.75, 0.0]) for x in np.arange(-40.0, 41.0, 5.0)]           # west -> east
ALONG_Y = [np.array([1.75, y, np.pi / 2]) for y in np.arange(-40.0, 41.0, 5.0)]      # south -> north


@pytest.fixture(scope="module")
def first_pass(tmp_path_factory):
    """The crossroads from a perturbed prior (up to 2 m / 0.1 rad off), driven west -> east, saved."""
    from tests.helpers.hd_maps import crossroads_map

    hd = crossroads_map()
    fit = fit_hd_map(hd, exact_crossroads_sd(), iou_resolution_m=0)
    prior = perturbed(fit, seed=0, knot_m=2.0, port_m=2.0)
    est = HDMapEstimator(prior)
    drive(est, hd, ALONG_X)
    path = save_posterior(est.model, tmp_path_factory.mktemp("persist") / "crossroads.json", {"route": "along x"})
    return hd, prior, est.model, path


def iou(hd, model) -> float:
    return road_region_iou(hd, render(model))


def test_second_traversal_starts_from_the_saved_posterior(first_pass):
    hd, prior, post, path = first_pass
    loaded, rep = load_posterior(path, prior)
    assert rep.exact and rep.params_reused == prior.n_params and rep.params_prior == 0
    np.testing.assert_array_equal(loaded.var, post.var)        # the variances after the first pass
    np.testing.assert_array_equal(loaded.mean, post.mean)
    assert np.all(loaded.var <= prior.var) and np.any(loaded.var < prior.var)
    iou_prior, iou_1 = iou(hd, prior), iou(hd, post)
    # the same route again: measured 0.8923 -> 0.8950; the other road through the crossroads:
    # 0.9476 from the posterior against 0.8941 from the prior alone (seeds 0-2 alike)
    same = HDMapEstimator(loaded)
    drive(same, hd, ALONG_X)
    cross = HDMapEstimator(loaded)
    drive(cross, hd, ALONG_Y)
    fresh = HDMapEstimator(prior)
    drive(fresh, hd, ALONG_Y)
    assert iou_prior < iou_1 <= iou(hd, same.model)
    assert iou(hd, cross.model) > max(iou_1, iou(hd, fresh.model)) + 0.03
    # the loaded prior was not modified by the second pass
    np.testing.assert_array_equal(loaded.var, post.var)


# ---- refusals --------------------------------------------------------------------------------
def _edit(path, tmp_path, **fields):
    data = json.loads(path.read_text())
    data.update(fields)
    out = tmp_path / "edited.json"
    out.write_text(json.dumps(data))
    return out


def test_other_version_format_or_sd_map_is_refused(first_pass, tmp_path, straight_road):
    _, prior, _, path = first_pass
    with pytest.raises(PosteriorFormatError, match=r"edited\.json: field 'version' is 2"):
        load_posterior(_edit(path, tmp_path, version=2), prior)
    with pytest.raises(PosteriorFormatError, match="field 'format' is 'maplite_prior'"):
        load_posterior(_edit(path, tmp_path, format="maplite_prior"), prior)
    with pytest.raises(PosteriorFormatError, match="field 'knot_dist' is 2.5"):
        load_posterior(_edit(path, tmp_path, knot_dist=2.5), prior)
    data = json.loads(path.read_text())
    with pytest.raises(PosteriorFormatError, match="field 'var'.*positive"):
        load_posterior(_edit(path, tmp_path, var=[0.0] * len(data["var"])), prior)
    with pytest.raises(PosteriorFormatError, match="field 'mean'.*shape"):
        load_posterior(_edit(path, tmp_path, mean=data["mean"][:-1]), prior)
    # a file made for another SD map: the straight road's model shares no SD edge with the crossroads
    from src.maps.hd_to_sd import derive_sd_map

    other = HDMapModel(derive_sd_map(straight_road, 0.0))
    with pytest.raises(PosteriorFormatError, match=r"crossroads\.json: field 'sd_key'.*made for another SD map"):
        load_posterior(path, other)
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "' + FORMAT + '", "vers')
    with pytest.raises(PosteriorFormatError, match=r"bad\.json: not JSON"):
        load_posterior(bad, prior)
    with pytest.raises(PosteriorFormatError, match="no such file"):
        load_posterior(tmp_path / "missing.json", prior)
    with pytest.raises(PosteriorFormatError, match="does not exist"):
        save_posterior(prior, tmp_path / "missing" / "p.json")


# ---- another local region of the same map --------------------------------------------------------
def geo(sd: SDMap, shift) -> SDMap:
    """``sd`` geo-referenced in UTM 32N with its local origin moved by ``shift`` metres (the same
    absolute geometry in another local frame, as another crop of the same OSM data would give)."""
    shift = np.asarray(shift, float)
    nodes = {k: replace(n, xy=n.xy - shift) for k, n in sd.nodes.items()}
    edges = [replace(e, polyline=e.polyline - shift) for e in sd.edges]
    return SDMap(nodes, edges, 32632, np.array([457893.0, 5427999.0]) + shift, sd.source)


def test_partly_overlapping_sd_map_reuses_the_matching_edges(first_pass, tmp_path):
    post = first_pass[2]
    here = HDMapModel(geo(post.sd, (0.0, 0.0)), post.knot_dist).copy_values(post.mean, post.var)
    path = save_posterior(here, tmp_path / "region_a.json")
    # region b: arms 0 (east), 1 (north), 2 (west) of region a, renumbered; arm 3 (south) missing;
    # a new arm from the east arm's end further east; local origin 30 m east, 20 m south
    sd = exact_crossroads_sd()
    kept = [sd.edges[2], sd.edges[0], sd.edges[1]]
    nodes = {n: sd.nodes[n] for n in (0, 1, 2, 3)}
    nodes[1] = replace(nodes[1], kind="joint")
    nodes[9] = SDNode(9, np.array([100.0, 0.0]), "terminal")
    new = SDEdge(3, 1, 9, np.array([[60.0, 0.0], [100.0, 0.0]]), lanes_forward=1, lanes_backward=1)
    region_b = geo(SDMap(nodes, [replace(e, id=i) for i, e in enumerate(kept)] + [new]), (30.0, -20.0))
    target = HDMapModel(region_b, post.knot_dist)
    loaded, rep = load_posterior(path, target)
    assert not rep.exact
    # edges 0-2 of region b are arms 2, 0, 1 of region a
    assert rep.edges_reused == [0, 1, 2] and rep.edges_prior == [3]
    assert rep.ports_reused == 3 == rep.ports_total
    for b_edge, a_edge in ((0, 2), (1, 0), (2, 1)):
        ek_b, ek_a = target.edges[b_edge], here.edges[a_edge]
        for fld in ("rb", "lb", "lines"):
            np.testing.assert_array_equal(loaded.mean[getattr(ek_b, fld)], post.mean[getattr(ek_a, fld)])
            np.testing.assert_array_equal(loaded.var[getattr(ek_b, fld)], post.var[getattr(ek_a, fld)])
    for p in target.ports:
        (q,) = [q for q in here.ports if q.edge == {0: 2, 1: 0, 2: 1}[p.edge] and q.end == p.end]
        np.testing.assert_array_equal(loaded.mean[list(p.params)], post.mean[list(q.params)])
    ek_new = target.edges[3]
    new_idx = np.concatenate([ek_new.rb, ek_new.lb, ek_new.lines.ravel()])
    np.testing.assert_array_equal(loaded.mean[new_idx], target.mean[new_idx])   # the prior there
    assert rep.params_reused + len(new_idx) == target.n_params
    assert "partial overlap" in rep.message and f"{rep.params_reused} of {target.n_params}" in rep.message
    # the structure key names what changed: same edge keys, other sd_key
    a, b = structure(here), structure(target)
    assert a["sd_key"] != b["sd_key"] and {e["key"] for e in a["edges"]} & {e["key"] for e in b["edges"]}


# ---- a real map --------------------------------------------------------------------------------
def test_starnberg_second_traversal_from_the_saved_posterior(train_fits, tmp_path):
    """Starnberg (never trained on), MapLite prior, oracle DTs: drive GT lane 78 through intersection 1,
    save, load, drive lane 110 through it; road IoU in the 30 m swath of both drives."""
    from src.maps.hd_loader import load_hd_map
    from src.maps.hd_paths import lane_path
    from src.maps.hd_to_sd import derive_sd_map
    from src.runtime.maplite2.hdmap.prior import fit_prior
    from tests.helpers.paths import need
    from tests.helpers.real_maps import OTHER_MAPS

    hd = load_hd_map(need(OTHER_MAPS["DEU_Starnberg-1_1_T-1"]))
    prior = fit_prior([f for _, f in train_fits.values()], {"train": sorted(train_fits)})
    model, _ = prior.model_for(derive_sd_map(hd, 8.0, seed=0))
    paths = {k: lane_path(hd, k) for k in (78, 110)}

    def poses(path, step=4):
        d = np.diff(path, axis=0)
        return [np.array([*path[i], np.arctan2(*d[i][::-1])]) for i in range(0, len(d), step)]

    first = HDMapEstimator(model)
    drive(first, hd, poses(paths[78]))
    loaded, rep = load_posterior(save_posterior(first.model, tmp_path / "starnberg.json"), model)
    assert rep.exact
    second = HDMapEstimator(loaded)
    drive(second, hd, poses(paths[110]))
    both = np.concatenate(list(paths.values()))
    ious = [swath_iou(hd, m, both) for m in (model, first.model, second.model)]
    # measured: prior 0.774, first pass 0.879, second pass 0.938 (before the estimator's width floor,
    # robust knot prior and 7.5 m step: 0.773 / 0.833 / 0.891, lane 110 from the prior alone 0.857, with
    # any of the intersection's other four lanes second a gain over the first pass of 0.015-0.054)
    assert ious[0] < ious[1] < ious[2] - 0.03, ious
