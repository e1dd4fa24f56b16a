"""Along-road re-anchoring of the topometric registration (ours, on thesis 3.3.3): known answers.

The car drives east at 1 m per scan with exact odometry, its registered pose 12 m off along the
road. A junction, a corner or a road end in view pins the along-road position: the update must
recover the true pose; a straight featureless road (or a periodic, ambiguous one) must not jump.
"""

import numpy as np
import pytest

from src.runtime.maplite.localization.road_distance_map import RoadDistanceMap
from src.runtime.maplite.localization.registration import RegistrationParams, TopometricRegistration
from tests.helpers.road_scans import scan_at
from tests.helpers.sd_maps import make_map


def t_map():
    """East-west road along y = 0 with a side road north at x = 100 (a T junction)."""
    return make_map({0: (-150.0, 0.0), 1: (100.0, 0.0), 2: (200.0, 0.0), 3: (100.0, 100.0)},
                    [(0, 1), (1, 2), (1, 3)])


def l_map():
    """East along y = 0, then north along x = 100 (a corner)."""
    return make_map({0: (-150.0, 0.0), 1: (100.0, 0.0), 2: (100.0, 100.0)}, [(0, 1), (1, 2)])


def dead_end_map():
    """A road along y = 0 that ends at x = 100 in the map."""
    return make_map({0: (-150.0, 0.0), 1: (100.0, 0.0)}, [(0, 1)])


def straight_map():
    return make_map({0: (-150.0, 0.0), 1: (150.0, 0.0)}, [(0, 1)])


def ladder_map(spacing=16.0):
    """A road along y = 0 with a side road north every ``spacing`` m: periodic along the road."""
    xs = np.arange(-112.0, 113.0, spacing)
    nodes = {i: (float(x), 0.0) for i, x in enumerate(xs)}
    nodes.update({100 + i: (float(x), 60.0) for i, x in enumerate(xs)})
    edges = [(i, i + 1) for i in range(len(xs) - 1)] + [(i, 100 + i) for i in range(len(xs))]
    return make_map(nodes, edges)


MAPS, DMAPS = {}, {}


def _dmap(sd_map):
    if id(sd_map) not in DMAPS:
        DMAPS[id(sd_map)] = RoadDistanceMap(sd_map)
    return DMAPS[id(sd_map)]


def cached(make):
    """One map object per maker: scan_at's fine distance map is built once per map object."""
    if make not in MAPS:
        MAPS[make] = make()
    return MAPS[make]


def drive(sd_map, true0, offset, steps, params=None, seed=3):
    """Drive east 1 m per scan from ``true0``; the registration starts ``offset`` m along the road
    off (positive: ahead). Returns (true poses, registered poses, statuses)."""
    rng = np.random.default_rng(seed)
    true = np.array(true0, dtype=float)
    reg = TopometricRegistration(_dmap(sd_map), true + [offset, 0.0, 0.0], params, seed=0)
    trues, poses, status = [], [], []
    for _ in range(steps):
        true = true + [1.0, 0.0, 0.0]
        pts, lab = scan_at(true, sd_map, rng, n=2500, flip=0.1)
        res = reg.update([1.0, 0.0, 0.0], pts, lab)
        trues.append(true.copy())
        poses.append(res.pose.copy())
        status.append(res.status)
    return np.array(trues), np.array(poses), status


@pytest.mark.parametrize("make, offset", [(t_map, -12.0), (t_map, 12.0), (l_map, -12.0)])
def test_junction_in_view_recovers_along_road_offset(make, offset):
    # true pose 30 m before the junction / corner: it comes into view within the next scans. The
    # jump is taken with the junction 22-27 m ahead, near the 30 m range edge, where one scan fixes
    # the along-road position to ~1 m (the odometry prior then holds it): each < 2 m, mean < 1.5 m
    errs = []
    for seed in (3, 4, 5):
        trues, poses, status = drive(cached(make), [70.0, 0.4, 0.0], offset, steps=12, seed=seed)
        assert "reanchored" in status
        err = poses[-1] - trues[-1]
        errs.append(np.hypot(err[0], err[1]))
        assert errs[-1] < 2.0 and abs(err[2]) < 0.05
    assert np.mean(errs) < 1.5


def test_without_reanchoring_the_offset_stays():
    """The same T-junction drive with re-anchoring off keeps most of the 12 m error (what the
    feature fixes: the grid search and max_correction cannot)."""
    trues, poses, status = drive(cached(t_map), [70.0, 0.4, 0.0], -12.0, steps=12,
                                 params=RegistrationParams(along_range=0.0))
    assert "reanchored" not in status
    assert abs(poses[-1][0] - trues[-1][0]) > 6.0


def test_straight_featureless_road_does_not_jump():
    trues, poses, status = drive(cached(straight_map), [0.0, 0.4, 0.0], -12.0, steps=20)
    assert "reanchored" not in status
    # along the road the pose stays at the prediction; across it the lateral fit holds it
    assert poses[:, 0] - trues[:, 0] == pytest.approx(np.full(20, -12.0), abs=0.5)
    assert np.abs(poses[:, 1] - trues[:, 1]).max() < 0.75


def test_periodic_road_is_ambiguous_and_does_not_jump():
    """Side roads every 16 m, the pose 8 m off: shifts of -8 and +8 m fit equally -> no jump;
    with the uniqueness test switched off the same drive does jump."""
    trues, poses, status = drive(cached(ladder_map), [-40.0, 0.4, 0.0], -8.0, steps=10)
    assert "reanchored" not in status
    _, _, loose = drive(cached(ladder_map), [-40.0, 0.4, 0.0], -8.0, steps=10,
                        params=RegistrationParams(along_unique=-np.inf))
    assert "reanchored" in loose


def test_single_candidate_needs_confirmation():
    """One scan showing the junction is not enough (along_confirm = 2): the first update keeps
    the local pose; the second, with the same shift, jumps."""
    m = cached(t_map)
    rng = np.random.default_rng(5)
    true = np.array([85.0, 0.4, 0.0])
    reg = TopometricRegistration(_dmap(m), true + [-12.0, 0.0, 0.0], seed=0)
    pts, lab = scan_at(true, m, rng, n=2500, flip=0.1)
    assert reg.update([0.0, 0.0, 0.0], pts, lab).status == "ok"
    pts, lab = scan_at(true, m, rng, n=2500, flip=0.1)
    res = reg.update([0.0, 0.0, 0.0], pts, lab)
    assert res.status == "reanchored" and np.hypot(*(res.pose[:2] - true[:2])) < 1.0
    assert len(reg.reanchors) == 1


def test_bad_reanchoring_params_raise():
    with pytest.raises(ValueError, match="along_step"):
        TopometricRegistration(_dmap(cached(t_map)), [0.0, 0.0, 0.0], RegistrationParams(along_step=0.0))
    TopometricRegistration(_dmap(cached(t_map)), [0.0, 0.0, 0.0], RegistrationParams(along_range=0.0, along_step=0.0))


def test_road_beyond_the_map_end_is_a_slope_not_a_feature():
    """The true road runs on east past the map road's end at x = 100 and the car is at x = 110-120:
    shifting back always puts more map road under the scan, the profile falls to the window's
    edge; that is no located feature, the pose must not jump (it walked back 22 m at a time)."""
    sd = cached(dead_end_map)
    truth = cached(straight_map)
    rng = np.random.default_rng(7)
    true = np.array([110.0, 0.3, 0.0])
    reg = TopometricRegistration(_dmap(sd), true, seed=0)
    status = []
    for _ in range(10):
        true = true + [1.0, 0.0, 0.0]
        pts, lab = scan_at(true, truth, rng, n=2500, flip=0.1)
        status.append(reg.update([1.0, 0.0, 0.0], pts, lab).status)
    assert "reanchored" not in status
    assert abs(reg.pose[0] - true[0]) < 2.0
