"""The model, fit and prior on the BEV world's real HD maps (thesis 4.3.1, 4.3.3; real fixtures): every
train map fits with a measured IoU floor; the prior regressed from them is sane on the val / heldout maps;
the evaluate task fits a missing prior file with the train task."""

import numpy as np
import pytest

from src.maps.hd_loader import load_hd_map
from src.maps.hd_to_sd import derive_sd_map
from src.runtime.maplite2.hdmap.fit import fit_hd_map, road_region_iou
from src.runtime.maplite2.hdmap.prior import MapLitePrior, fit_prior
from src.runtime.maplite2.hdmap.render import render
from tests.helpers.paths import need
from tests.helpers.real_maps import OTHER_MAPS, TRAIN_MAPS

pytestmark = pytest.mark.slow      # fits every real map (several seeds) and runs the train task
# measured (perturb_m 8, seeds 0-3, 0.5 m cells): Karlsruhe 0.902-0.914, A9 0.996-0.998
IOU_FLOOR = {"lanelet2_karlsruhe_mapping_example": 0.88, "DEU_A9-3_1_T-1": 0.98}


@pytest.mark.parametrize("name", sorted(TRAIN_MAPS))
def test_train_maps_fit_with_measured_iou(train_fits, name):
    _, fit = train_fits[name]
    assert fit.iou >= IOU_FLOOR[name], fit.stats
    assert fit.stats["ports_measured"] == fit.stats["ports"]          # every port found its GT road end
    assert fit.stats["knot_boundaries_measured"] > 0.5
    assert np.all(np.isfinite(fit.theta))


def test_prior_from_train_maps_is_sane_on_unseen_maps(train_fits):
    # seeds 0-3 as in configs/model/maplite_prior.yaml: one SD realisation biases the intercepts
    fits = [f for _, f in train_fits.values()]
    for name, (hd, _) in train_fits.items():
        fits += [fit_hd_map(hd, derive_sd_map(hd, 8.0, seed=s), iou_resolution_m=0, name=name) for s in (1, 2, 3)]
    prior = fit_prior(fits, {"train": sorted(train_fits)})
    rb = prior.types["rb"].groups["all"]
    assert -4.5 < rb.mean[1] < -2.8                                     # metres per lane (German lanes ~3-3.75 m)
    assert rb.var[0] > 1.0                                              # the 8 m SD error shows in the variance
    assert prior.types["line"].groups["all"].mean[1] == pytest.approx(-rb.mean[1], abs=0.6)
    for name, path in OTHER_MAPS.items():
        hd = load_hd_map(need(path))
        model, warnings = prior.model_for(derive_sd_map(hd, 0.0))
        assert all("degree" in w for w in warnings)                     # lane counts are all known
        # on exact centrelines the prior alone already covers most of the road (measured 0.94 / 0.96)
        assert road_region_iou(hd, render(model)) > 0.88, name


def test_a_missing_prior_is_fitted_by_the_train_task(tmp_path, capsys):
    """src.tasks.requirements.ensure_prior: `train.py model=maplite_prior` (composed and run in
    process) writes the missing file; a file in place is read as it is."""
    from src.tasks.requirements import ensure_prior

    for p in TRAIN_MAPS.values():
        need(p)
    out = tmp_path / "prior.json"
    assert ensure_prior(out, ["model.fit.seeds=[0]", "model.fit.report={}", f"paths.log_dir={tmp_path}/logs"]) == out
    prior = MapLitePrior.load(out)
    assert sorted(prior.provenance["train_maps"]) == sorted(TRAIN_MAPS)
    assert "fit_iou.train.lanelet2_karlsruhe_mapping_example" in capsys.readouterr().out
    written = out.stat().st_mtime_ns
    assert ensure_prior(out) == out and out.stat().st_mtime_ns == written
