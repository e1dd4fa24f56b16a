"""Window dataset: route split, pair rules, determinism, labels (src/learning/lgprnet/windows.py, Table A.1 spirit)."""

import numpy as np
import pytest

from src.learning.lgprnet.windows import RouteSplit, WindowSampler, select_pairs
from src.runtime.lgpr.windows import WindowGeometry
from tests.helpers.paths import GROUNDED, PACKED, needs_default_data

SPLIT = RouteSplit(train=(0, 1, 2, 3), val=(4,), test=(5,))


def test_overlapping_routes_refused():
    with pytest.raises(ValueError, match="route 4 is in both"):
        RouteSplit(train=(0, 4), val=(4,), test=(5,))


@needs_default_data
def test_pairs_follow_the_rule(runs):
    by_split = {w: select_pairs(runs, SPLIT, w) for w in ("train", "val", "test")}
    routes = {w: {r.route_id for p in ps for r in p} for w, ps in by_split.items()}
    assert routes == {"train": {0, 1, 2, 3}, "val": {4}, "test": {5}}  # no geographic overlap
    for m, t in by_split["train"]:
        assert m.weather != t.weather and m.route_id == t.route_id and m.lane == t.lane and m.direction == t.direction
    for w in ("val", "test"):
        maps = {m.run_id for m, _ in by_split[w]}
        assert len(maps) == 1 and all(m.weather == "clear" for m, _ in by_split[w])
        assert {t.weather for _, t in by_split[w]} == {"clear", "rain", "snow"}
    assert not any("changing" in (m.lane, t.lane) for ps in by_split.values() for m, t in ps)


@pytest.fixture(scope="module")
def val_sampler(runs):
    return WindowSampler(select_pairs(runs, SPLIT, "val"), PACKED, WindowGeometry(), miss_fraction=0.3)


@needs_default_data
def test_batches_deterministic_by_seed(val_sampler):
    a = val_sampler.batch(np.random.default_rng([7, 1, 3]), 32)
    b = val_sampler.batch(np.random.default_rng([7, 1, 3]), 32)
    c = val_sampler.batch(np.random.default_rng([8, 1, 3]), 32)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["x"], c["x"])


@needs_default_data
def test_batch_shapes_and_labels(val_sampler):
    b = val_sampler.batch(np.random.default_rng(0), 256)
    assert b["x"].shape == (256, 10, 11, 369) and b["x"].dtype == np.float32
    assert b["y"].shape == (256, 3) and (b["y"] >= 0).all() and (b["y"] <= 1).all()
    inside = b["inside"] > 0.5
    assert 0.55 < inside.mean() < 0.85  # miss_fraction 0.3 (+ a few beyond 50 % lateral overlap)
    lon = b["y"][inside, 0]
    assert lon.min() < 0.1 and lon.max() > 0.9  # target anywhere in the window
    np.testing.assert_allclose(b["scale"][:, 1], 1.52)
    assert set(np.unique(b["weather"])) <= {0, 1, 2}


@needs_default_data
def test_datamodule_fresh_batches_per_epoch(tmp_path):
    from src.learning.lgprnet.datamodule import LGPRWindowDataModule

    dm = LGPRWindowDataModule(root=str(GROUNDED), packed_dir=str(PACKED.parent),
                              routes={"train": [0, 1, 2, 3], "val": [4], "test": [5]},
                              geometry=WindowGeometry().__dict__, batch_size=4, train_batches=2, seed=3)
    dm.setup("fit")
    loader = dm.train_dataloader()
    first = next(iter(loader))["x"]
    loader.sampler.set_epoch(1)
    second = next(iter(loader))["x"]
    loader.sampler.set_epoch(0)
    assert np.array_equal(next(iter(loader))["x"].numpy(), first.numpy())
    assert not np.array_equal(first.numpy(), second.numpy())
