"""Per-corner intersection shapes in Theta (ours, beyond the thesis's straight port-to-port lines,
4.3.1 / 4.4.3): the ``corner`` parameter type of src.runtime.maplite2.hdmap.model, its fit
(src.runtime.maplite2.hdmap.fit.fit_corners), prior (src.runtime.maplite2.hdmap.prior), online estimate
(src.runtime.maplite2.hdmap.estimator) and persistence; a prior without the type keeps the global k."""

import numpy as np
import pytest

from src.maps.hd_raster import (
    BACKGROUND,
    INTERSECTION,
    ROAD,
    fill_polygons,
    world_to_pixel,
)
from src.geometry import se2
from src.runtime.maplite2.hdmap.estimator import CLASSES, HDMapEstimator
from src.runtime.maplite2.hdmap.fit import fit_corners, fit_hd_map
from src.runtime.maplite2.hdmap.model import CORNER, CORNER_K_MAX, HDMapModel
from src.runtime.maplite2.hdmap.persist import load_posterior, save_posterior
from src.runtime.maplite2.hdmap.prior import MapLitePrior, PriorFormatError, fit_prior
from src.runtime.maplite2.hdmap.render import _boundary_out, corner_curve, render
from src.runtime.maplite2.distance_transforms import class_distance_transforms
from tests.helpers.hd_maps import exact_crossroads_sd
from tests.helpers.hdmap_estimation import RES, SHAPE

TRUE_K = np.array([0.5, 1.5, 0.5, 1.5])   # two different known shapes, alternating around the node


@pytest.fixture
def crossroads_fit(crossroads):
    return fit_hd_map(crossroads, exact_crossroads_sd(), iou_resolution_m=0)


def corner_model(fit, ks, var=None) -> HDMapModel:
    """The fitted crossroads in the per-corner mode with corner shapes ``ks`` (the other parameters
    keep their indices: corners are appended)."""
    m = HDMapModel(exact_crossroads_sd(), fit.model.knot_dist, corner_params=True)
    assert m.n_params == fit.model.n_params + 4 and len(m.corners) == 4
    theta = np.concatenate([fit.theta, ks])
    v = np.full(m.n_params, 1e-4) if var is None else var
    return m.copy_values(theta, v)


def region_of(model: HDMapModel):
    """GT region callable for fit_corners: the model's own rendered road region."""
    rings = render(model).road_region()

    def region(centre, shape, res):
        return fill_polygons(shape, [world_to_pixel(r, centre, 0.0, shape, res) for r in rings])
    return region


def rendered_dts(model: HDMapModel, pose) -> dict:
    """Perfect distance transforms of the rendered model around ``pose`` (road + intersection
    classes; no lane-line cells, so lane-line knots see a flat field)."""
    rm = render(model)
    lab = np.full(SHAPE, BACKGROUND, np.uint8)
    for rings, cls in ((rm.roads, ROAD), (rm.intersections, INTERSECTION)):
        mask = fill_polygons(SHAPE, [world_to_pixel(r, pose[:2], pose[2], SHAPE, RES) for r in rings])
        lab[mask] = cls
    d = class_distance_transforms(lab, np.ones(SHAPE, bool), resolution=RES, classes=(1, 2, 3))
    return dict(zip(CLASSES, d))


def corner_idx(model) -> np.ndarray:
    return np.array([c.param for c in model.corners])


def test_layout_appends_one_corner_per_consecutive_port_pair(crossroads_fit):
    m = corner_model(crossroads_fit, TRUE_K)
    assert (m.ptype[corner_idx(m)] == CORNER).all() and m.groups["corner"].tolist() == corner_idx(m).tolist()
    order = m.intersections[0]
    assert [(c.left_of, c.right_of) for c in m.corners] == list(zip(order, order[1:] + order[:1]))
    np.testing.assert_allclose([c.angle for c in m.corners], np.pi / 2, atol=1e-6)
    np.testing.assert_allclose(m.feature[corner_idx(m)], np.pi / 2, atol=1e-6)
    # each corner is drawn with its own k: the ring equals one built corner by corner
    g = m.port_geometry()
    parts = []
    for c, k in zip(m.corners, TRUE_K):
        i, j = c.left_of, c.right_of
        parts += [g["right"][i][None], g["left"][i][None],
                  corner_curve(g["left"][i], _boundary_out(m, m.mean, i, "left"), g["right"][j],
                               _boundary_out(m, m.mean, j, "right"), k)]
    want = np.concatenate(parts)
    np.testing.assert_array_equal(render(m).intersections[0], np.concatenate([want, want[:1]]))
    # values beyond the range are clipped when rendered
    wild = m.copy_values(np.concatenate([crossroads_fit.theta, [-1.0, 9.0, 0.5, 1.5]]))
    np.testing.assert_allclose(wild.corner_values(), [0.0, CORNER_K_MAX, 0.5, 1.5])


def test_fit_recovers_two_known_corner_shapes(crossroads_fit):
    truth = corner_model(crossroads_fit, TRUE_K)
    m = HDMapModel(exact_crossroads_sd(), crossroads_fit.model.knot_dist, corner_params=True)
    theta = np.concatenate([crossroads_fit.theta, np.zeros(4)])
    measured = np.zeros(m.n_params, bool)
    stats = fit_corners(m, theta, measured, region_of(truth))
    assert stats == {"corners": 4, "corners_measured": 4}
    assert measured[corner_idx(m)].all() and not measured[: crossroads_fit.model.n_params].any()
    # measured: exact on the 0.125 grid; tolerance one grid step
    np.testing.assert_allclose(theta[corner_idx(m)], TRUE_K, atol=0.13)
    np.testing.assert_array_equal(theta[: crossroads_fit.model.n_params], crossroads_fit.theta)   # only corners move
    with pytest.raises(ValueError, match="corner parameters"):
        fit_corners(crossroads_fit.model, crossroads_fit.theta.copy(), measured, region_of(truth))


def test_estimator_moves_an_out_of_prior_corner_toward_the_truth(crossroads_fit):
    truth = corner_model(crossroads_fit, TRUE_K)
    var = np.full(truth.n_params, 1e-4)   # everything else known: the test isolates the corners
    var[corner_idx(truth)] = 0.4          # the fitted prior's corner variance (about 0.42)
    prior = corner_model(crossroads_fit, np.full(4, 0.25), var)
    est = HDMapEstimator(prior)
    pose = np.array([0.0, 0.0, 0.3])
    for _ in range(4):
        rep = est.update(rendered_dts(truth, pose), RES, pose)
        assert rep.ok, rep.message
        assert rep.n_corners == 4 and set(corner_idx(truth)) <= set(rep.in_view)
    k = est.model.mean[corner_idx(truth)]
    err0, err1 = np.abs(0.25 - TRUE_K), np.abs(k - TRUE_K)
    assert err0[1] == pytest.approx(1.25) and err0[3] == pytest.approx(1.25)   # out of the prior: ~2 sigma
    # measured: 0.03 / 0.02 off after 4 frames (the shape sees the 0.2 m raster's quantisation)
    assert np.all(err1 < 0.1)
    assert np.all(est.model.var[corner_idx(truth)] < 0.4)
    np.testing.assert_array_equal(prior.mean[corner_idx(prior)], 0.25)   # the caller's prior is not modified


def test_corners_out_of_view_stay_unchanged(crossroads_fit):
    truth = corner_model(crossroads_fit, TRUE_K)
    var = np.where(truth.ptype == CORNER, 0.4, 0.5)
    prior = corner_model(crossroads_fit, np.full(4, 0.25), var)
    est = HDMapEstimator(prior)
    pose = np.array([45.0, -1.75, 0.0])    # far out on the +x arm: the grid ends 19 m from the node
    rep = est.update(rendered_dts(truth, pose), RES, pose)
    assert rep.ok, rep.message
    assert rep.n_corners == 0 and rep.n_knots > 0
    c = corner_idx(prior)
    assert not np.isin(c, rep.in_view).any()
    np.testing.assert_array_equal(est.model.mean[c], prior.mean[c])
    np.testing.assert_array_equal(est.model.var[c], prior.var[c])


def test_moving_the_basemap_keeps_the_corner_parameters(crossroads_fit):
    m = corner_model(crossroads_fit, TRUE_K)
    x, y, yaw = -310.0, 77.0, -2.2
    moved = m.transformed_basemap(x, y, yaw)
    assert moved.corner_params and len(moved.corners) == 4
    np.testing.assert_array_equal(moved.mean, m.mean)
    np.testing.assert_array_equal(moved.ptype, m.ptype)
    np.testing.assert_allclose(moved.feature, m.feature, atol=1e-9)
    a, b = render(m).intersections[0], render(moved).intersections[0]
    assert a.shape == b.shape
    np.testing.assert_allclose(se2.to_frame(np.array([x, y, yaw]), b), a, atol=1e-6)


def _corner_fits(crossroads_fit):
    """Per-corner fits of the crossroads with known corner values, as fit_prior takes them."""
    out = []
    for ks in (TRUE_K, TRUE_K[::-1] * 0.5, np.array([0.25, 0.5, 0.75, 1.0])):
        m = corner_model(crossroads_fit, ks)
        f = type(crossroads_fit)(m.copy_values(m.mean, np.zeros(m.n_params)),
                                 np.concatenate([crossroads_fit.measured, np.ones(4, bool)]), 1.0, "x")
        out.append(f)
    return out


def test_prior_regresses_the_corner_type_and_old_files_keep_the_global_k(crossroads_fit, tmp_path):
    fits = _corner_fits(crossroads_fit)
    prior = fit_prior(fits, corner_round=0.25)
    assert prior.has_corner_params
    reg = prior.types["corner"].groups["all"]
    all_k = np.concatenate([f.theta[corner_idx(f.model)] for f in fits])
    assert reg.mean[0] == pytest.approx(np.mean(all_k)) and reg.mean[1] == 0.0   # one angle: a constant
    back = MapLitePrior.load(prior.save(tmp_path / "p.json"))
    m, _ = back.model_for(exact_crossroads_sd())
    assert m.corner_params and len(m.corners) == 4
    np.testing.assert_allclose(m.mean[corner_idx(m)], reg.mean[0])
    np.testing.assert_allclose(m.var[corner_idx(m)], max(reg.var[0], 1e-4))
    # an old file (no corner type): the global-k model, exactly the pre-corner layout and drawing
    data = back.to_json()
    del data["types"]["corner"]
    old = MapLitePrior.from_json(data)
    assert not old.has_corner_params
    g, _ = old.model_for(exact_crossroads_sd())
    assert not g.corner_params and g.corners == [] and g.n_params == crossroads_fit.model.n_params
    assert g.corner_round == 0.25 and (g.ptype != CORNER).all()
    ref = HDMapModel(exact_crossroads_sd(), g.knot_dist, corner_round=0.25).copy_values(g.mean, g.var)
    for a, b in zip(render(g).intersections, render(ref).intersections, strict=True):
        np.testing.assert_array_equal(a, b)
    # the config switch: a per-corner prior forced to the global k gives that same model
    f, _ = back.model_for(exact_crossroads_sd(), corner_params=False)
    np.testing.assert_array_equal(f.mean, g.mean)
    np.testing.assert_array_equal(f.var, g.var)
    with pytest.raises(PriorFormatError, match="no 'corner' type"):
        old.model_for(exact_crossroads_sd(), corner_params=True)
    with pytest.raises(ValueError, match="one kind"):
        fit_prior(fits + [crossroads_fit])


def test_corner_posterior_round_trips_and_skips_the_other_layout(crossroads_fit, tmp_path):
    m = corner_model(crossroads_fit, TRUE_K, np.full(crossroads_fit.model.n_params + 4, 0.3))
    path = save_posterior(m, tmp_path / "post.json")
    prior = corner_model(crossroads_fit, np.zeros(4), np.ones(m.n_params))
    back, rep = load_posterior(path, prior)
    assert rep.exact
    np.testing.assert_array_equal(back.mean, m.mean)
    # a global-k prior model of the same SD map: every non-corner parameter reused, by key
    glob = crossroads_fit.model.copy_values(crossroads_fit.theta * 0, np.ones(crossroads_fit.model.n_params))
    back, rep = load_posterior(path, glob)
    assert not rep.exact and rep.params_reused == glob.n_params
    np.testing.assert_array_equal(back.mean, crossroads_fit.theta)
