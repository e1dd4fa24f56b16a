"""Variational trajectory planner (thesis 3.3.5): goal point and B-spline, known answers."""

import numpy as np
import pytest

from src.runtime.maplite.planning.variational_planner import (
    RoadGrid,
    VariationalParams,
    VariationalPlanner,
    clip_reference,
)


def road_scan(centre_y=1.0, half_width=3.0, n=4000, seed=0, curve=0.0):
    rng = np.random.default_rng(seed)
    r = rng.uniform(2, 30, n)
    a = rng.uniform(-np.pi, np.pi, n)
    pts = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    lab = np.abs(pts[:, 1] - centre_y - curve * pts[:, 0] ** 2) < half_width
    return pts, lab


def test_road_grid_signed_distance():
    pts, lab = road_scan(centre_y=0.0)
    g = RoadGrid(pts, lab, VariationalParams())
    d = g.lookup(np.array([[10.0, 0.0], [10.0, 8.0]]))
    assert d[0] == pytest.approx(-3.0, abs=0.6) and d[1] == pytest.approx(5.0, abs=0.6)


def test_goal_point_pulled_onto_the_road_and_path_to_centre():
    pts, lab = road_scan(centre_y=1.0)
    # the reference (registered map) runs 4 m to the right of the true road centre
    ref = np.stack([np.linspace(0, 40, 81), np.full(81, -3.0)], 1)
    plan = VariationalPlanner().plan(pts, lab, ref)
    assert plan is not None
    assert plan.goal[0] > 15 and abs(plan.goal[1] - 1.0) < 1.0        # on the road near its centre
    assert plan.path[0] == pytest.approx([0.0, 0.0])
    assert abs(plan.path[-1, 1] - 1.0) < 1.0
    assert np.all(np.abs(plan.path[:, 1] - 1.0) < 2.0)                 # never near the road edge (3 m)
    assert plan.terms[0] < 0.5 and plan.terms[1] == pytest.approx(1.0, abs=0.05)


def test_follows_a_curving_road():
    pts, lab = road_scan(centre_y=0.0, curve=0.02)                      # y = 0.02 x^2
    ref = np.stack([np.linspace(0, 30, 61), 0.02 * np.linspace(0, 30, 61) ** 2], 1)
    plan = VariationalPlanner().plan(pts, lab, ref)
    err = np.abs(plan.path[:, 1] - 0.02 * plan.path[:, 0] ** 2)
    assert np.max(err) < 2.0 and plan.terms[2] < 0.2


def test_no_road_or_no_reference_returns_none():
    pts, lab = road_scan()
    vp = VariationalPlanner()
    assert vp.plan(pts, np.zeros(len(pts), bool), [[0, 0], [10, 0]]) is None
    assert vp.plan(pts, lab, np.zeros((0, 2))) is None
    assert clip_reference(np.array([[0.0, 0.0], [10.0, 0.0], [40.0, 0.0]]), 22.0).shape == (2, 2)


def test_reference_far_off_the_road_still_plans_on_the_perceived_road():
    """Map 40 m to the left of the true road (no registration): the reference is wholly beyond the
    range, yet the plan stays on the perceived road (centre y = 0) heading its way."""
    pts, lab = road_scan(centre_y=0.0)
    ref = np.stack([np.linspace(-10, 60, 71), np.full(71, 40.0)], 1)
    clipped = clip_reference(ref, 22.0)
    assert clipped.shape == (2, 2) and np.allclose(np.linalg.norm(clipped, axis=1), 22.0)
    assert clipped[1, 0] > clipped[0, 0]                               # keeps the route's direction
    plan = VariationalPlanner().plan(pts, lab, ref)
    assert plan is not None and plan.goal[0] > 10.0
    assert np.max(np.abs(plan.path[:, 1])) < 3.0 - 0.5                 # inside the 6 m road


def test_false_positive_islands_off_the_road_are_not_free_space():
    pts, lab = road_scan(centre_y=0.0)
    island = (np.abs(pts[:, 0] - 12.0) < 1.5) & (np.abs(pts[:, 1] + 16.0) < 1.5)    # 16 m right of the road
    lab = lab | island
    g = RoadGrid(pts, lab, VariationalParams())
    assert g.lookup(np.array([[12.0, -16.0]]))[0] > 5.0                # not road: unreachable from the car
    assert g.lookup(np.array([[12.0, 0.0]]))[0] < -2.0
    ref = np.stack([np.linspace(0, 40, 41), np.full(41, -16.0)], 1)   # the reference runs over the island
    plan = VariationalPlanner().plan(pts, lab, ref)
    assert abs(plan.goal[1]) < 3.0
