"""BEV label rasters from HD maps: the grid convention and known cell counts (thesis 4.3.2, 4.4.3)."""

import numpy as np
import pytest

from src.maps.hd_raster import (
    INTERSECTION,
    LANE_LINE,
    ROAD,
    LabelRasterizer,
    fill_polygons,
    grid_coordinates,
    rasterize_labels,
    rasterize_road_mask,
    world_to_pixel,
)
from src.maps.hd_structure import assemble_hd_map


def test_grid_convention():
    g = grid_coordinates((10.0, 20.0), 0.0, (4, 6), 1.0)
    assert g.shape == (4, 6, 2)
    np.testing.assert_allclose(g[0, 0], [11.5, 22.5])       # row 0 farthest forward, column 0 farthest left
    np.testing.assert_allclose(g[3, 5], [8.5, 17.5])
    g = grid_coordinates((0.0, 0.0), np.pi / 2, (4, 6), 1.0)  # heading +y: forward is +y, left is -x
    np.testing.assert_allclose(g[0, 0], [-2.5, 1.5], atol=1e-12)
    g = grid_coordinates((3.0, -4.0), 0.7, (5, 7), 0.2)
    pix = world_to_pixel(g.reshape(-1, 2), (3.0, -4.0), 0.7, (5, 7), 0.2)
    rows, cols = np.meshgrid(np.arange(5), np.arange(7), indexing="ij")
    np.testing.assert_allclose(pix, np.stack([cols.ravel(), rows.ravel()], 1), atol=1e-9)


def test_fill_polygons_counts_cell_centres():
    square = np.array([[1.5, 1.5], [5.5, 1.5], [5.5, 3.5], [1.5, 3.5]])       # covers centres 2..5 x 2..3
    m = fill_polygons((8, 8), [square])
    assert m.sum() == 8 and m[2:4, 2:6].all()
    # two squares sharing an edge tile it: each cell once, union = the sum
    left = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [0.0, 4.0]])
    right = left + [3.0, 0.0]
    a, b, both = fill_polygons((6, 8), [left]), fill_polygons((6, 8), [right]), fill_polygons((6, 8), [left, right])
    assert not (a & b).any() and both.sum() == a.sum() + b.sum() == 24
    # a triangle over the half-plane row >= column; centres on its right edge (the diagonal)
    # belong to the cell to the right, outside it (half-open spans)
    tri = np.array([[-0.5, -0.5], [9.5, 9.5], [-0.5, 9.5]])
    t = fill_polygons((10, 10), [tri])
    rows, cols = np.mgrid[0:10, 0:10]
    np.testing.assert_array_equal(t, rows > cols)
    assert fill_polygons((3, 3), []).sum() == 0


@pytest.mark.parametrize("yaw", [0.0, np.pi / 2, np.pi])
def test_two_lane_road_known_counts(two_lane_lanes, yaw):
    """A 7 m road (two 3.5 m lanes) through a 20 m x 20 m grid at 0.1 m: 70 cells across, 200 along;
    the 0.4 m centre line covers 4 cells across. Rotating the vehicle rotates the picture."""
    hd = assemble_hd_map(two_lane_lanes)
    labels = rasterize_labels(hd, (0.0, 0.0), yaw, shape=(200, 200), resolution_m=0.1, lane_line_width_m=0.4)
    assert labels.dtype == np.uint8 and labels.shape == (200, 200)
    counts = np.bincount(labels.ravel(), minlength=4)
    assert counts[LANE_LINE] == 4 * 200
    assert counts[ROAD] == 70 * 200 - 4 * 200
    assert counts[INTERSECTION] == 0
    if yaw == 0.0:   # road along the vehicle's x: vertical band in the image, line in columns 98..101
        assert (labels[:, 98:102] == LANE_LINE).all() and (labels[:, 65:98] == ROAD).all()
        assert (labels[:, :65] == 0).all() and (labels[:, 135:] == 0).all()
    mask = rasterize_road_mask(hd, (0.0, 0.0), yaw, shape=(200, 200), resolution_m=0.1)
    assert mask.sum() == 70 * 200


def test_vehicle_offset_shifts_the_road(two_lane_lanes):
    hd = assemble_hd_map(two_lane_lanes)
    labels = rasterize_labels(hd, (0.0, 2.0), 0.0, shape=(100, 100), resolution_m=0.1, lane_line_width_m=0.4)
    # the vehicle 2 m left of the centre line: the line is 2 m (20 columns) to the right of the middle
    cols = np.flatnonzero((labels == LANE_LINE).any(axis=0))
    assert cols.tolist() == [68, 69, 70, 71]
    # the road's left edge (y = 3.5) is 1.5 m left of the vehicle: columns from 35 on
    assert np.flatnonzero((labels > 0).any(axis=0))[0] == 35


def test_intersection_drawn_over_road(t_junction_lanes):
    hd = assemble_hd_map(t_junction_lanes)
    labels = rasterize_labels(hd, (10.0, -3.0), 0.0, shape=(200, 200), resolution_m=0.2)
    counts = np.bincount(labels.ravel(), minlength=4)
    assert counts[INTERSECTION] > 0 and counts[ROAD] > 0 and counts[LANE_LINE] == 0
    # a point on the straight intersection lane is intersection; a point on lane 1 is road
    def cell(xy):
        (c, r), = np.round(world_to_pixel(np.array([xy]), (10.0, -3.0), 0.0, (200, 200), 0.2)).astype(int)
        return labels[r, c]
    assert cell((10.0, 0.0)) == INTERSECTION
    assert cell((-5.0, 0.0)) == ROAD
    assert cell((10.0, -20.0)) == ROAD
    assert cell((-5.0, -15.0)) == 0


def test_real_map_labels(hd_maps):
    hd = hd_maps["lanelet2_karlsruhe_mapping_example"]
    r = LabelRasterizer(hd)
    x = max((x for x in hd.intersections.values() if x.lane_ids), key=lambda x: len(x.lane_ids))
    labels = r.labels(x.centroid, 0.3, (256, 256), 0.2)
    counts = np.bincount(labels.ravel(), minlength=4)
    assert labels[128, 128] == INTERSECTION
    assert all(counts[c] > 0 for c in (0, ROAD, INTERSECTION, LANE_LINE))
    far = r.labels(hd.bounds()[1] + 500.0, 0.0, (64, 64), 0.2)       # far off the map: all background
    assert far.sum() == 0
    with pytest.raises(ValueError, match="resolution_m"):
        r.labels((0, 0), 0.0, (10, 10), 0.0)
