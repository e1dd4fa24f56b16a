"""Known-answer tests of the online structured HD map estimator (thesis 4.3.3 "Belief Update"):
perfect SD maps plus ground-truth ("oracle") distance transforms recover the true parameters from a
perturbed prior; out-of-view parameters stay unchanged; the smoothness term removes a kink; bad
frames and a diverging optimisation leave the estimate as it was; on a real map the posterior's
road-region IoU beats the MapLite prior's."""

import numpy as np
import pytest
import yaml
from scipy.optimize import OptimizeResult

from src.maps.hd_loader import load_hd_map
from src.maps.hd_paths import intersection_traversal
from src.maps.hd_raster import ROAD, LabelRasterizer, grid_coordinates
from src.maps.hd_to_sd import derive_sd_map
from src.runtime.maplite2.hdmap.estimator import HDMapEstimator, HDMapEstimatorParams, load_estimator_params
from src.runtime.maplite2.hdmap.estimator import problems as estimator_problems
from src.runtime.maplite2.hdmap.fit import fit_hd_map
from src.runtime.maplite2.hdmap.model import LB, LINE, PORT_D, PORT_L, PORT_R, RB
from src.runtime.maplite2.hdmap.prior import fit_prior
from tests.helpers.hd_maps import exact_crossroads_sd
from tests.helpers.hdmap_estimation import RES, SHAPE, drive, oracle_dts, perturbed, swath_iou
from tests.helpers.paths import ROOT, need
from tests.helpers.real_maps import OTHER_MAPS


def terminal_knots(model) -> np.ndarray:
    """(P,) bool: knots at a road's terminal end, where the knot's normal runs along the road's end
    edge: every offset there has delta = 0, so the frame cannot measure them."""
    out = np.zeros(model.n_params, bool)
    deg = model.degree
    for ek in model.edges.values():
        e = model.sd.edges[ek.edge]
        for k, node in ((0, e.u), (-1, e.v)):
            if deg[node] == 1:
                out[ek.rb[k]] = out[ek.lb[k]] = True
                out[ek.lines[k]] = True
    return out


# ---- config ---------------------------------------------------------------------------------
def test_config_file_loads_and_names_bad_keys():
    cfg = yaml.safe_load((ROOT / "configs" / "estimator" / "hdmap.yaml").read_text())
    p = load_estimator_params(cfg)
    assert p.delta_max == 10.0 and p.w_mu == (1.0, 0.2) and p.w_smooth == 0.05
    assert load_estimator_params(None) == HDMapEstimatorParams()
    with pytest.raises(ValueError, match="unknown key.*w_prior"):
        load_estimator_params({"w_prior": 1.0})
    with pytest.raises(ValueError, match="w_sigma"):
        load_estimator_params({"w_sigma": 1.5})


# ---- known answers ----------------------------------------------------------------------------
def test_crossroads_recovers_the_true_parameters(crossroads):
    fit = fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)
    prior = perturbed(fit)
    est = HDMapEstimator(prior)
    poses = [np.array([x, -1.75, 0.0]) for x in np.arange(-40.0, 41.0, 5.0)]   # along the x arms
    seen, reports = drive(est, crossroads, poses)
    m, post = est.model, est.model.mean
    err = np.abs(post - fit.theta)
    knots = (seen >= 2) & np.isin(m.ptype, (RB, LB, LINE)) & ~terminal_knots(m)
    assert knots.sum() >= 60
    assert np.abs(prior.mean - fit.theta)[knots].max() > 0.9          # the prior was off by up to 1 m
    # measured: max 0.13 / median 0.05 m (0.1 m = half a 0.2 m cell: the raster's own quantisation)
    assert err[knots].max() <= 0.15 and np.median(err[knots]) <= 0.08
    ports = m.groups_union((PORT_D, PORT_R, PORT_L))
    assert (seen[ports] >= 2).all()
    # measured: port_d 0.06, port_r / port_l 0.12 / 0.20 m, port_a 0.006 rad
    assert err[ports].max() <= 0.3
    assert err[m.groups["port_a"]].max() <= 0.02
    assert np.all(est.model.var[seen > 0] < prior.var[seen > 0])       # measured -> more certain
    assert all(r.cost_after <= r.cost_before for r in reports)
    # the prior the estimator was built from is not modified
    assert not np.shares_memory(est.model.mean, prior.mean)


def test_straight_road_recovers_boundaries_and_lane_lines(straight_road):
    sd = derive_sd_map(straight_road, 0.0)
    fit = fit_hd_map(straight_road, sd, iou_resolution_m=0)
    est = HDMapEstimator(perturbed(fit, seed=1))
    seen, _ = drive(est, straight_road, [np.array([x, -3.3, 0.0]) for x in np.arange(-30.0, 31.0, 5.0)])
    m = est.model
    err = np.abs(m.mean - fit.theta)
    for types in ((RB, LB), (LINE,)):
        sel = (seen >= 2) & np.isin(m.ptype, types) & ~terminal_knots(m)
        assert sel.sum() >= 30
        assert err[sel].max() <= 0.15, (types, err[sel].max())     # measured: 0.11 (rb / lb), 0.09 m (lines)



def test_boundaries_far_off_find_their_own_edge_not_the_nearest_one(straight_road):
    """A prior shifted sideways by more than half the road: its right boundary starts inside the road,
    nearer the LEFT edge. An unsigned |E| pulls it onto that edge (the road collapses off the driven
    lane, as seen on Anglet drive2); the oriented boundary cost only accepts an edge with the road on the
    boundary's inner side, so rb and lb each return to their own edge."""
    sd = derive_sd_map(straight_road, 0.0)
    fit = fit_hd_map(straight_road, sd, iou_resolution_m=0)
    m = fit.model
    knot = np.isin(m.ptype, (RB, LB, LINE))
    shift = 6.5                                      # road 10.25 m wide: rb at -0.5 m is 3.75 m from lb's edge
    prior = m.copy_values(fit.theta + shift * knot, np.where(knot, 9.0, 1.0))
    rb_edge = fit.theta[m.groups["rb"]]
    assert np.all(rb_edge + shift > 0.5 * (rb_edge + fit.theta[m.groups["lb"]]))   # nearer the wrong edge
    est = HDMapEstimator(prior)
    poses = [np.array([x, -3.3, 0.0]) for x in np.arange(-30.0, 31.0, 5.0)]
    seen, _ = drive(est, straight_road, poses)
    err = np.abs(est.model.mean - fit.theta)
    # two 5 m steps needed: knots seen in 4+ frames (a knot at the grid's border sees only part of its normal)
    sel = (seen >= 4) & np.isin(m.ptype, (RB, LB)) & ~terminal_knots(m)
    assert sel.sum() >= 30
    # measured: max 0.10 m; with the unsigned |E| rb ends on the left edge, ~10 m off
    assert err[sel].max() <= 0.15, err[sel].max()
    # the driven lane (y = -3.3; the SD line is y = 0, knot normals +y) lies inside the estimated road
    (ek,) = m.edges.values()
    driven = np.abs(ek.s - 50.0) <= 30.0
    assert np.all(est.model.mean[ek.rb[driven]] < -3.3) and np.all(est.model.mean[ek.lb[driven]] > -3.3)

def test_a_prior_beyond_the_far_edge_does_not_fold_the_road(straight_road):
    """A prior shifted sideways by more than the road's width: both boundaries start right of the
    road. The right boundary walks inwards (left) towards the road, its left partner walks inwards
    (right), away from it, and without the width floor they cross: a folded, bow-tie cross-section
    (seen with the world's SD error on Anglet). With it (w_fold, min_width_m) no cross-section seen
    by the frames is narrower than about the floor, and the driven lane stays inside the road."""
    sd = derive_sd_map(straight_road, 0.0)
    fit = fit_hd_map(straight_road, sd, iou_resolution_m=0)
    m = fit.model
    knot = np.isin(m.ptype, (RB, LB, LINE))
    shift = -12.0                                    # road 10.25 m wide: lb starts ~1.75 m right of the road
    prior = m.copy_values(fit.theta + shift * knot, np.where(knot, 9.0, 1.0))
    (ek,) = m.edges.values()
    assert np.all(prior.mean[ek.lb] < fit.theta[ek.rb])          # the premise: lb right of the true rb
    poses = [np.array([x, -3.3, 0.0]) for x in np.arange(-30.0, 31.0, 5.0)]
    widths = {}
    for w_fold in (0.0, 1.0):
        est = HDMapEstimator(prior, HDMapEstimatorParams(w_fold=w_fold, min_width_m=3.0).validate())
        seen, _ = drive(est, straight_road, poses)
        sel = (seen[ek.rb] >= 2) & (seen[ek.lb] >= 2) & (np.abs(ek.s - 50.0) <= 30.0)
        assert sel.sum() >= 8
        widths[w_fold] = (est.model.mean[ek.lb] - est.model.mean[ek.rb])[sel]
    assert widths[0.0].min() < 0.0                                # folded without the floor (measured -27.5 m)
    assert widths[1.0].min() >= 2.5, widths[1.0].min()            # measured: 2.95 m


def test_a_robust_prior_lets_one_frame_move_a_knot_past_the_gaussian_cap(straight_road):
    """Boundaries 7 m off, prior variance 9 m^2, one frame. With the thesis's Gaussian prior the pull
    of a consistent measurement (w_mu[0] / delta_max per metre) balances the prior's at
    e = w_mu[0] / delta_max * sigma^2 / w_mu[1] = 0.1 * 9 / 0.2 = 4.5 m, so the boundaries stop
    there; with the Huber prior (linear beyond 0.5 sigma: slope 0.2 * 0.5 / 3 = 0.033 < 0.1 per
    metre) they go on to the frame's step bound, here min(3 sigma, max_step_m = 5 m) = 5 m. Within
    0.5 sigma the two priors are the same term."""
    sd = derive_sd_map(straight_road, 0.0)
    fit = fit_hd_map(straight_road, sd, iou_resolution_m=0)
    m = fit.model
    knot = np.isin(m.ptype, (RB, LB, LINE))
    prior = m.copy_values(fit.theta - 7.0 * knot, np.where(knot, 9.0, 1.0))
    pose = np.array([0.0, -3.3, 0.0])
    moved = {}
    for c in (0.0, 0.5):
        est = HDMapEstimator(prior, HDMapEstimatorParams(prior_huber_sigmas=c, max_step_m=5.0).validate())
        seen, _ = drive(est, straight_road, [pose])
        sel = (seen == 1) & np.isin(m.ptype, (RB, LB)) & ~terminal_knots(m)
        assert sel.sum() >= 10
        moved[c] = (est.model.mean - prior.mean)[sel]
    np.testing.assert_allclose(moved[0.0], 4.5, atol=0.01)      # the Gaussian cap (measured 4.498 m)
    np.testing.assert_allclose(moved[0.5], 5.0, atol=1e-6)      # the step bound


def test_out_of_view_parameters_stay_exactly_unchanged(crossroads):
    fit = fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)
    prior = perturbed(fit, seed=2)
    est = HDMapEstimator(prior)
    pose = np.array([35.0, -1.75, 0.0])                 # on the +x arm, the intersection behind, out of view
    rep = est.update(oracle_dts(LabelRasterizer(crossroads), pose), RES, pose)
    assert rep.ok and rep.n_ports == 0 and rep.n_in_view == rep.in_view.size > 10
    out = np.setdiff1d(np.arange(prior.n_params), rep.in_view)
    np.testing.assert_array_equal(est.model.mean[out], prior.mean[out])
    np.testing.assert_array_equal(est.model.var[out], prior.var[out])
    assert np.all(est.model.mean[rep.in_view] != prior.mean[rep.in_view])
    # every in-view parameter's anchor (its knot point) lies in the 51.2 m grid
    assert est.model.in_view(pose, 25.6, theta=prior.mean)[rep.in_view].all()


def _kinked_labels(hd, model, pose, knot, bump_m):
    """GT labels with the road region pushed out by ``bump_m`` over +-2.4 m around one knot's point."""
    rast = LabelRasterizer(hd)
    lab = rast.labels(pose[:2], pose[2], SHAPE, RES)
    xy = grid_coordinates(pose[:2], pose[2], SHAPE, RES)
    base, n, off = model.base[knot], model.normal[knot], model.mean[knot]
    rel = xy - base
    lateral = rel @ n
    along = rel @ np.array([n[1], -n[0]])
    out = np.sign(off)
    bump = (np.abs(along) <= 2.4) & (out * lateral > abs(off)) & (out * lateral <= abs(off) + bump_m)
    lab[bump] = ROAD
    return lab


def test_smoothness_removes_the_kink_of_one_corrupted_knot(straight_road):
    fit = fit_hd_map(straight_road, derive_sd_map(straight_road, 0.0), iou_resolution_m=0)
    m = fit.model
    (ek,) = m.edges.values()
    knot = int(ek.rb[10])                          # mid-road
    pose = np.array([*m.base[knot], 0.0])
    truth = m.copy_values(fit.theta, np.full(m.n_params, 4.0))     # an uncertain prior: sigma 2 m
    lab = _kinked_labels(straight_road, truth, pose, knot, bump_m=1.5)
    dts = oracle_dts(None, pose, labels=lab)
    moved = {}
    for w in (0.0, 0.05):
        est = HDMapEstimator(truth, HDMapEstimatorParams(w_smooth=w))
        assert est.update(dts, RES, pose).ok
        moved[w] = np.abs(est.model.mean[ek.rb] - fit.theta[ek.rb])
    # without the term the corrupted knot follows the bump (a 1.5 m kink); with it the boundary stays
    # straight: measured 1.55 m vs 0.22 m at the knot, neighbours within 0.05 m
    assert moved[0.0][10] > 1.2
    assert moved[0.05][10] < 0.3 and np.delete(moved[0.05], 10)[5:16].max() < 0.15


# ---- faults: ok=False, estimate unchanged ------------------------------------------------------
@pytest.fixture
def crossroads_estimator(crossroads):
    fit = fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)
    pose = np.array([-5.0, -1.75, 0.0])
    return HDMapEstimator(perturbed(fit, seed=3)), oracle_dts(LabelRasterizer(crossroads), pose), pose


def _unchanged(est, rep, before, want):
    assert not rep.ok and want in rep.message and "unchanged" in rep.message, rep.message
    np.testing.assert_array_equal(est.model.mean, before[0])
    np.testing.assert_array_equal(est.model.var, before[1])


def test_bad_frames_keep_the_estimate(crossroads_estimator):
    est, dts, pose = crossroads_estimator
    before = (est.model.mean.copy(), est.model.var.copy())
    nan = {k: np.full_like(v, np.nan) for k, v in dts.items()}
    _unchanged(est, est.update(nan, RES, pose), before, "no valid pixels")
    _unchanged(est, est.update({**dts, "road": dts["road"][:100]}, RES, pose), before, "shapes")
    _unchanged(est, est.update({k: dts[k] for k in ("road", "lane_line")}, RES, pose), before, "intersection")
    _unchanged(est, est.update({**dts, "road": dts["road"][0]}, RES, pose), before, "expected (H, W)")
    _unchanged(est, est.update(dts, -0.2, pose), before, "resolution")
    _unchanged(est, est.update(dts, RES, np.array([0.0, np.nan, 0.0])), before, "pose")
    _unchanged(est, est.update(dts, RES, np.array([500.0, 500.0, 0.0])), before, "no parameters in view")
    # one valid pixel: nothing in view either
    one = {k: np.where(np.arange(v.size).reshape(v.shape) == 0, v, np.nan) for k, v in dts.items()}
    _unchanged(est, est.update(one, RES, pose), before, "no parameters in view")


@pytest.mark.parametrize("result", ["nan", "far", "worse"])
def test_a_diverging_optimisation_keeps_the_estimate(crossroads_estimator, monkeypatch, result):
    est, dts, pose = crossroads_estimator
    before = (est.model.mean.copy(), est.model.var.copy())

    def broken(fun, x0, jac, method, bounds, options):
        x = {"nan": np.full_like(x0, np.nan), "far": x0 + 1e3,
             "worse": np.clip(x0 + 0.5 * (bounds[:, 1] - x0), None, bounds[:, 1])}[result]
        return OptimizeResult(x=x, nit=1, nfev=1, success=False)

    monkeypatch.setattr(estimator_problems, "minimize", broken)     # the solver of every problem
    want = {"nan": "non-finite", "far": "step bounds", "worse": "cost rose"}[result]
    _unchanged(est, est.update(dts, RES, pose), before, want)


# ---- a real map ---------------------------------------------------------------------------------
def drive_through(hd, intersection_id, before_m=50.0, after_m=35.0, step_m=4.0):
    """Poses (x, y, yaw) every ``step_m`` along a lane path through one intersection, and the path."""
    return intersection_traversal(hd, intersection_id, before_m, after_m, step_m)


def test_real_map_posterior_beats_the_prior(train_fits):
    hd = load_hd_map(need(OTHER_MAPS["DEU_Starnberg-1_1_T-1"]))
    prior = fit_prior([f for _, f in train_fits.values()], {"train": sorted(train_fits)})
    model, _ = prior.model_for(derive_sd_map(hd, 8.0, seed=0))
    poses, path = drive_through(hd, 1)
    est = HDMapEstimator(model)
    _, reports = drive(est, hd, poses)
    assert max(r.n_ports for r in reports) >= 3                # the intersection's ports were in view
    iou_prior, iou_post = swath_iou(hd, model, path), swath_iou(hd, est.model, path)
    # measured: prior 0.754, posterior 0.925 (0.825 before the width floor, robust knot prior and 7.5 m step;
    # the IoU fit of the GT itself, fit_hd_map, reaches 0.886 here)
    assert iou_post > iou_prior + 0.03, (iou_prior, iou_post)
