"""Occlusion-aware signed distance transforms (thesis 4.3.2): known distances, the missing-band case,
clipping at delta_max, all-missing input, agreement with scipy's exact EDT, and bad input."""

import numpy as np
import pytest
from scipy import ndimage

from src.runtime.maplite2.distance_transforms import class_distance_transforms, signed_distance_transform

RES = 0.2


def test_a_foreground_bar_gives_the_exact_distance_to_its_edge():
    mask = np.zeros((30, 20), bool)
    mask[10:15] = True                                   # rows 10..14; background rows 9 and 15 are nearest
    sdt = signed_distance_transform(mask, np.ones_like(mask), RES, delta_max=100.0)
    rows = np.arange(30)
    expected = np.where(mask[:, 0], np.minimum(rows - 9, 15 - rows), -np.maximum(10 - rows, rows - 14)) * RES
    np.testing.assert_allclose(sdt, np.repeat(expected[:, None], 20, axis=1), atol=1e-5)
    assert sdt.dtype == np.float32


def test_diagonal_distances_are_euclidean_and_match_scipy():
    mask = np.ones((15, 15), bool)
    mask[3, 4] = False
    sdt = signed_distance_transform(mask, np.ones_like(mask), 1.0, delta_max=100.0)
    assert sdt[10, 12] == pytest.approx(np.hypot(7, 8), abs=1e-4)
    assert sdt[3, 4] == pytest.approx(-1.0)
    rng = np.random.default_rng(0)
    blobs = ndimage.gaussian_filter(rng.random((64, 80)), 3) > 0.5
    sdt = signed_distance_transform(blobs, np.ones_like(blobs), RES, delta_max=1000.0)
    ref = (ndimage.distance_transform_edt(blobs) - ndimage.distance_transform_edt(~blobs)) * RES
    np.testing.assert_allclose(sdt, ref, atol=1e-4)


def _road_with_band():
    road = np.zeros((40, 40), bool)
    road[:, :20] = True                                  # true boundary between columns 19 and 20
    valid = np.ones_like(road)
    valid[15:20] = False                                 # a missing band across road and background
    return road, valid


def test_a_missing_band_adds_no_spurious_boundary():
    road, valid = _road_with_band()
    clean = signed_distance_transform(road, np.ones_like(road), RES)
    ours = signed_distance_transform(road, valid, RES)
    # every valid cell keeps the distance it has without the band (its nearest edge is in its own row)
    np.testing.assert_allclose(ours[valid], clean[valid], atol=1e-5)
    assert np.isnan(ours[~valid]).all()
    assert ours[14, 5] == pytest.approx(15 * RES) and ours[20, 30] == pytest.approx(-11 * RES)
    # the naive transform (missing = background) sees an edge along the band
    naive_fg = road & valid
    naive = (ndimage.distance_transform_edt(naive_fg) - ndimage.distance_transform_edt(~naive_fg)) * RES
    assert naive[14, 5] == pytest.approx(RES)
    # with values inside the band too, their sign still follows the true boundary only
    full = signed_distance_transform(road, valid, RES, missing="distance")
    np.testing.assert_allclose(full[valid], clean[valid], atol=1e-5)
    band = full[15:20]
    assert (band[:, :20] > 0).all() and (band[:, 20:] < 0).all()
    # a band cell in the road: distance to valid background (14, 20) minus distance to valid road (14, 5)
    assert full[17, 5] == pytest.approx((np.hypot(3, 15) - 3) * RES, abs=1e-4)


def test_values_are_clipped_at_delta_max():
    mask = np.zeros((30, 20), bool)
    mask[5:25] = True
    sdt = signed_distance_transform(mask, np.ones_like(mask), RES, delta_max=0.5)
    assert sdt.max() == pytest.approx(0.5) and sdt.min() == pytest.approx(-0.5)
    assert sdt[15, 10] == pytest.approx(0.5) and sdt[0, 0] == pytest.approx(-0.5)
    assert sdt[5, 3] == pytest.approx(0.2) and sdt[4, 3] == pytest.approx(-0.2)


def test_all_missing_and_absent_classes():
    mask = np.ones((8, 9), bool)
    assert np.isnan(signed_distance_transform(mask, np.zeros_like(mask), RES)).all()
    assert np.isnan(signed_distance_transform(mask, np.zeros_like(mask), RES, missing="distance")).all()
    valid = np.zeros_like(mask)
    valid[:, :4] = True
    none = signed_distance_transform(np.zeros_like(mask), valid, RES, delta_max=10.0)
    assert (none[valid] == -10.0).all() and np.isnan(none[~valid]).all()
    everywhere = signed_distance_transform(mask, valid, RES, delta_max=10.0)
    assert (everywhere[valid] == 10.0).all()


def test_class_transforms_equal_the_single_class_ones_and_the_crop_is_exact():
    rng = np.random.default_rng(5)
    labels = np.zeros((120, 100), np.int64)
    labels[:, 30:60] = 1
    labels[50:70, 30:90] = 2
    labels[:, 44:46] = 3
    labels[90:, 44:46] = 1
    valid = ndimage.gaussian_filter(rng.random(labels.shape), 2) > 0.45
    out = class_distance_transforms(labels, valid, 4, RES, 10.0)
    assert out.shape == (4, 120, 100) and out.dtype == np.float32
    for c in range(4):
        np.testing.assert_allclose(out[c], signed_distance_transform(labels == c, valid, RES, 10.0),
                                   atol=1e-5, equal_nan=True)
        full = signed_distance_transform(labels == c, valid, RES, 10.0, missing="distance")
        np.testing.assert_allclose(out[c][valid], full[valid], atol=1e-5)
    # a small intersection far from the rest: the cropped transform still reaches -delta_max elsewhere
    small = np.zeros((200, 200), np.int64)
    small[100:104, 100:104] = 2
    sdt = class_distance_transforms(small, np.ones((200, 200), bool), 4, 0.1, 1.0, classes=(2,))[0]
    ref = (ndimage.distance_transform_edt(small == 2) - ndimage.distance_transform_edt(small != 2)) * 0.1
    np.testing.assert_allclose(sdt, np.clip(ref, -1.0, 1.0), atol=1e-5)
    three = class_distance_transforms(labels, valid, classes=(1, 2, 3))
    np.testing.assert_allclose(three, out[1:], atol=1e-5, equal_nan=True)


def test_bad_input_is_named():
    lab = np.zeros((4, 5), int)
    ok = np.ones((4, 5), bool)
    with pytest.raises(ValueError, match=r"labels: shape \(4, 5, 1\)"):
        class_distance_transforms(lab[..., None], ok)
    with pytest.raises(ValueError, match=r"valid: shape \(5, 4\), expected \(4, 5\)"):
        class_distance_transforms(lab, ok.T)
    with pytest.raises(ValueError, match="valid: dtype"):
        class_distance_transforms(lab, ok.astype(int))
    with pytest.raises(ValueError, match="labels: values 0..7"):
        class_distance_transforms(lab + np.eye(4, 5, dtype=int) * 7, ok)
    with pytest.raises(ValueError, match="labels: dtype"):
        class_distance_transforms(lab.astype(float), ok)
    with pytest.raises(ValueError, match="resolution"):
        signed_distance_transform(ok, ok, resolution=0.0)
    with pytest.raises(ValueError, match="delta_max"):
        signed_distance_transform(ok, ok, delta_max=-1.0)
    with pytest.raises(ValueError, match="classes"):
        class_distance_transforms(lab, ok, classes=(4,))
    with pytest.raises(ValueError, match="missing"):
        signed_distance_transform(ok, ok, missing="zero")
    # labels outside the valid region are ignored
    junk = lab.copy()
    junk[0, 0] = 99
    valid = ok.copy()
    valid[0, 0] = False
    assert np.isnan(class_distance_transforms(junk, valid)[0, 0, 0])


def test_real_semantickitti_bev_has_fewer_edges_than_the_naive_transform():
    """Road cells of a real scan's BEV (SemanticKITTI labels 40 road / 44 parking), valid where the BEV
    has points: the occlusion-aware SDT keeps the sign of the mask and adds no edge along the gaps
    between lidar rings, which the naive transform (missing = background) is full of."""
    from src.runtime.maplite2.bev.projection import BevGridSpec, project_bev
    from tests.helpers.paths import SEMANTICKITTI, need

    path = need(SEMANTICKITTI / "000000.bin")
    scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    label = np.fromfile(path.with_suffix(".label"), dtype=np.uint32) & 0xFFFF
    spec = BevGridSpec(resolutions=(0.2,))                 # single resolution: gaps stay gaps
    frame = project_bev([(scan[:, :3], scan[:, 3], np.eye(4))], spec=spec)
    on_road = np.isin(label, (40, 44))
    road_frame = project_bev([(scan[on_road, :3], scan[on_road, 3], np.eye(4))], spec=spec)
    valid = frame.count > 0
    road = road_frame.count > 0
    assert 0.05 < road.mean() < valid.mean() < 0.9
    sdt = signed_distance_transform(road, valid, RES, 10.0)
    assert (sdt[road] > 0).all() and (sdt[valid & ~road] < 0).all() and np.isnan(sdt[~valid]).all()
    naive_fg = road & valid
    naive = (ndimage.distance_transform_edt(naive_fg) - ndimage.distance_transform_edt(~naive_fg)) * RES
    edge = lambda d: (np.abs(d) <= RES + 1e-6) & road     # road cells one cell from a "boundary"
    assert edge(sdt).sum() < 0.25 * edge(naive).sum()      # measured: 453 vs 4603 cells
