"""Driving the online HD map estimator on known maps, for its tests (thesis 4.3.3 "Belief Update",
4.4.3 metrics): ground-truth ("oracle") distance transforms at a pose, a perturbed copy of a fitted
model as the prior, a drive of update calls, and the road-region IoU in the swath of a path."""

import numpy as np
from scipy.spatial import cKDTree

from src.maps.hd_raster import BACKGROUND, LabelRasterizer, fill_polygons, grid_coordinates, world_to_pixel
from src.maps.sd_map import resample_polyline
from src.runtime.maplite2.distance_transforms import class_distance_transforms
from src.runtime.maplite2.hdmap.estimator import CLASSES
from src.runtime.maplite2.hdmap.model import LB, LINE, PORT_A, RB
from src.runtime.maplite2.hdmap.render import render

SHAPE, RES = (256, 256), 0.2      # the thesis's BEV: 51.2 m at 0.2 m


def oracle_dts(rasterizer: LabelRasterizer, pose, shape=SHAPE, res=RES, labels=None) -> dict:
    """The GT label raster around ``pose`` -> the three class SDTs the estimator reads (all cells valid)."""
    lab = rasterizer.labels(pose[:2], pose[2], shape, res) if labels is None else labels
    d = class_distance_transforms(lab, np.ones(shape, bool), resolution=res, classes=(1, 2, 3))
    return dict(zip(CLASSES, d))


def perturbed(fit, seed=0, knot_m=1.0, port_m=1.0, port_rad=0.1, var_m2=1.0, var_rad2=0.05):
    """The fitted (true) model with every mean moved by up to the given amounts, variances set."""
    m = fit.model
    rng = np.random.default_rng(seed)
    scale = np.where(np.isin(m.ptype, (RB, LB, LINE)), knot_m, np.where(m.ptype == PORT_A, port_rad, port_m))
    mean = fit.theta + rng.uniform(-1, 1, m.n_params) * scale
    var = np.where(m.ptype == PORT_A, var_rad2, var_m2)
    return m.copy_values(mean, var)


def drive(est, hd, poses):
    """One estimator update per pose on the oracle DTs of ``hd``: how often each parameter was in
    view, and the update reports (each must have succeeded)."""
    rast = LabelRasterizer(hd)
    seen = np.zeros(est.model.n_params, int)
    reports = []
    for pose in poses:
        rep = est.update(oracle_dts(rast, pose), RES, pose)
        assert rep.ok, rep.message
        seen[rep.in_view] += 1
        reports.append(rep)
    return seen, reports


def swath_iou(hd, model, path, half_width=15.0, res=0.5) -> float:
    """Road-region IoU of the rendered model against the GT drivable cells within ``half_width`` of the
    path (thesis 4.4.3: a 30 m swath around the vehicle)."""
    lo, hi = path.min(0) - half_width - 2, path.max(0) + half_width + 2
    centre = 0.5 * (lo + hi)
    shape = (int(np.ceil((hi[0] - lo[0]) / res)), int(np.ceil((hi[1] - lo[1]) / res)))
    dist, _ = cKDTree(resample_polyline(path, 0.25)).query(grid_coordinates(centre, 0.0, shape, res).reshape(-1, 2))
    swath = (dist <= half_width).reshape(shape)
    gt = LabelRasterizer(hd).labels(centre, 0.0, shape, res) != BACKGROUND
    est = fill_polygons(shape, [world_to_pixel(p, centre, 0.0, shape, res) for p in render(model).road_region()])
    return float(np.count_nonzero(gt & est & swath) / np.count_nonzero((gt | est) & swath))
