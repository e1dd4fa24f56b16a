"""src.geometry.polyline: arc length, unit vectors, points, tangents and projections (known answers)."""

import numpy as np
import pytest

from src.geometry.polyline import (
    PolylineFrame,
    arc_length,
    chord_window,
    distance_to_polyline,
    point_at,
    project_on_segments,
    rot90,
    unit,
)

L_SHAPE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])     # east 10 m, then north 10 m


def test_arc_length_is_cumulative_from_zero():
    assert arc_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])).tolist() == [0.0, 5.0, 11.0]
    assert arc_length(np.array([[1.0, 2.0]])).tolist() == [0.0]
    assert arc_length(np.array([[1.0, 2.0], [1.0, 2.0]])).tolist() == [0.0, 0.0]   # a repeated point adds nothing


def test_unit_and_rot90():
    assert np.allclose(unit(np.array([3.0, 4.0])), [0.6, 0.8])
    v = unit(np.array([[0.0, 2.0], [0.0, 0.0], [-5.0, 0.0]]))
    assert np.allclose(v, [[0.0, 1.0], [0.0, 0.0], [-1.0, 0.0]])         # a zero vector stays zero
    assert unit(np.array([1e-10, 0.0]), eps=1e-9).tolist() == [1e-10, 0.0]  # not longer than eps: unchanged
    assert rot90(np.array([1.0, 0.0])).tolist() == [0.0, 1.0]             # east -> north: the left normal
    assert rot90(np.array([[0.0, 1.0], [1.0, 1.0]])).tolist() == [[-1.0, 0.0], [-1.0, 1.0]]


def test_point_at_interpolates_and_holds_the_ends():
    s = arc_length(L_SHAPE)
    assert point_at(L_SHAPE, s, 2.5).tolist() == [2.5, 0.0]
    assert point_at(L_SHAPE, s, np.array([10.0, 15.0])).tolist() == [[10.0, 0.0], [10.0, 5.0]]
    assert point_at(L_SHAPE, s, np.array([-3.0, 25.0])).tolist() == [[0.0, 0.0], [10.0, 10.0]]
    assert point_at(L_SHAPE, s, np.zeros((2, 3))).shape == (2, 3, 2)


def test_chord_window_is_clipped_and_never_empty():
    assert chord_window(5.0, 1.0, 20.0) == (4.0, 6.0)
    assert chord_window(0.0, 1.0, 20.0) == (0.0, 1.0)
    assert chord_window(20.0, 1.0, 20.0) == (19.0, 20.0)
    a, b = chord_window(0.5, 1.0, 1.0)                                    # half at most length / 2
    assert (a, b) == (0.0, 1.0)
    a, b = chord_window(np.array([0.0, 20.0]), 0.0, 20.0)                 # no window: 1 mm after / before
    assert np.allclose(a, [0.0, 19.999]) and np.allclose(b, [0.001, 20.0])


def test_polyline_frame_points_tangents_and_normals():
    f = PolylineFrame(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), tangent_half_m=1.0)
    assert len(f.p) == 3 and f.length == 20.0 and f.cum.tolist() == [0.0, 10.0, 20.0]   # repeat dropped
    assert f.point(25.0).tolist() == [10.0, 10.0]                        # clipped to the end
    assert np.allclose(f.tangent(np.array([5.0, 15.0])), [[1.0, 0.0], [0.0, 1.0]])
    assert np.allclose(f.tangent(10.0), np.array([1.0, 1.0]) / np.sqrt(2))   # chord (9, 0) -> (10, 1)
    assert np.allclose(f.normal(5.0), [0.0, 1.0])                         # left of east is north
    assert np.allclose(f.tangent(0.0), [1.0, 0.0]) and np.allclose(f.tangent(20.0), [0.0, 1.0])


def test_projection_on_segments_and_distance_to_polyline():
    a, b = np.array([[0.0, 0.0], [10.0, 0.0], [3.0, 3.0]]), np.array([[10.0, 0.0], [10.0, 10.0], [3.0, 3.0]])
    t, d, ab, L2 = project_on_segments(np.array([5.0, 3.0]), a, b)
    assert np.allclose(t, [0.5, 0.3, 0.0]) and np.allclose(d, [3.0, 5.0, 2.0])
    assert ab.tolist() == [[10.0, 0.0], [0.0, 10.0], [0.0, 0.0]] and L2.tolist() == [100.0, 100.0, 1e-12]
    t, d, _, _ = project_on_segments(np.array([12.0, -1.0]), a[:1], b[:1])
    assert t.tolist() == [1.0] and d[0] == pytest.approx(np.sqrt(5.0))   # beyond the end: the end point
    assert distance_to_polyline(np.array([5.0, 3.0]), L_SHAPE) == pytest.approx(3.0)
    assert distance_to_polyline(np.array([12.0, 4.0]), L_SHAPE) == pytest.approx(2.0)
    assert distance_to_polyline(np.array([0.0, 0.0]), L_SHAPE[:1]) == np.inf
