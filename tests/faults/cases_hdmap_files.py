"""Fault cases of the HD map files MapLite 2.0 writes and reads back (thesis 7.4): the prior JSON
(``MapLitePrior.save`` / ``load``), the saved posterior (``save_posterior`` / ``load_posterior``)
and the Lanelet2 export (``export_lanelet2``, read by ``src.maps.hd_loader``): cut short, not
UTF-8, a directory in their place, NaN or negative values, and seeded damage."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from tests.faults import fuzz
from tests.faults.harness import Case

C = "hdmap_files"


@lru_cache(maxsize=1)
def _posterior_model():
    from src.runtime.maplite2.hdmap.fit import fit_hd_map
    from tests.helpers.hd_maps import crossroads_map, exact_crossroads_sd
    from tests.helpers.hdmap_estimation import perturbed

    return perturbed(fit_hd_map(crossroads_map(), exact_crossroads_sd(), iou_resolution_m=0), seed=0)


def _save_posterior(tmp: Path) -> Path:
    from src.runtime.maplite2.hdmap.persist import save_posterior

    return save_posterior(_posterior_model(), tmp / "post.json")


def _load_posterior(path: Path):
    from src.runtime.maplite2.hdmap.persist import load_posterior

    model, _ = load_posterior(path, _posterior_model())
    return model


def _posterior(how):
    def run(tmp):
        path = _save_posterior(tmp)
        how(path)
        return _load_posterior(path)
    return run


def _edit_json(change):
    def how(path: Path):
        doc = json.loads(path.read_text())
        change(doc)
        path.write_text(json.dumps(doc))  # NaN goes out as the token NaN
    return how


def _bytes(fn):
    return lambda path: path.write_bytes(fn(path.read_bytes()))


def _to_dir(path: Path):
    path.unlink()
    path.mkdir()


def _set_item(key, index, value):
    def change(doc):
        doc[key][index] = value
    return change


def _model_result(model):
    return {"mean": np.asarray(model.mean), "var": np.asarray(model.var)}


def _check_model(result, reference):
    fuzz.same_finite_arrays(result, reference)
    assert np.all(result["var"] > 0), "non-positive variance"


@lru_cache(maxsize=1)
def _prior_doc() -> str:
    from src.runtime.maplite2.hdmap.fit import fit_hd_map
    from src.runtime.maplite2.hdmap.prior import fit_prior
    from tests.helpers.hd_maps import crossroads_map, exact_crossroads_sd

    fit = fit_hd_map(crossroads_map(), exact_crossroads_sd(), iou_resolution_m=0)
    return json.dumps(fit_prior([fit, fit], {"what": "fault suite"}).to_json())


def _save_prior(tmp: Path) -> Path:
    from src.runtime.maplite2.hdmap.prior import MapLitePrior

    prior = MapLitePrior.from_json(json.loads(_prior_doc()), "prior")
    return prior.save(tmp / "prior.json")


def _load_prior(path: Path):
    from src.runtime.maplite2.hdmap.prior import MapLitePrior

    return MapLitePrior.load(path)


def _prior(how):
    def run(tmp):
        path = _save_prior(tmp)
        how(path)
        return _load_prior(path)
    return run


def _prior_result(prior):
    from tests.helpers.hd_maps import exact_crossroads_sd

    model, _ = prior.model_for(exact_crossroads_sd())
    return _model_result(model)


def _export(tmp: Path) -> Path:
    from src.runtime.maplite2.hdmap.lanelet2_export import export_lanelet2

    export_lanelet2(_posterior_model(), tmp / "map.osm", origin_latlon=(49.0, 8.4))
    return tmp / "map.osm"


def _load_export(path: Path):
    from src.maps.hd_loader import load_hd_map

    return load_hd_map(path)


def _export_nan_theta(tmp):
    from src.runtime.maplite2.hdmap.lanelet2_export import export_lanelet2

    model = _posterior_model()
    theta = np.array(model.mean, dtype=float)
    theta[0] = np.nan
    return export_lanelet2(model, tmp / "map.osm", theta=theta, origin_latlon=(49.0, 8.4))


def _export_onto_dir(tmp):
    from src.runtime.maplite2.hdmap.lanelet2_export import export_lanelet2

    (tmp / "map.osm").mkdir()
    return export_lanelet2(_posterior_model(), tmp / "map.osm", origin_latlon=(49.0, 8.4))


def _save_zero_var(tmp):
    from src.runtime.maplite2.hdmap.persist import save_posterior

    m = _posterior_model()
    var = np.array(m.var)
    var[3] = 0.0
    return save_posterior(m.copy_values(np.array(m.mean), var), tmp / "post.json")


def _save_zero_var_keeps_old(tmp):
    """A refused save leaves the previous posterior whole."""
    path = _save_posterior(tmp)
    before = path.read_bytes()
    try:
        _save_zero_var(tmp)
    except Exception as err:  # noqa: BLE001 - the refusal itself is checked by save_zero_var
        del err
    return path.read_bytes() == before and _load_posterior(path) is not None


def cases() -> list[Case]:
    lanelet2_ok = _has_lanelet2()
    out = [
        Case(C, "posterior_truncated", _posterior(_bytes(lambda b: b[: len(b) // 2])), mentions=("post.json", "JSON"),
             finding="a reader sees the old file or the new one, never half"),
        Case(C, "posterior_non_utf8", _posterior(_bytes(lambda b: b[:20] + b"\xff\xfe" + b[22:])),
             mentions=("post.json", "UTF-8")),
        Case(C, "posterior_directory", _posterior(_to_dir), mentions=("post.json", "directory")),
        Case(C, "posterior_mean_nan", _posterior(_edit_json(_set_item("mean", 0, float("nan")))),
             mentions=("post.json", "mean")),
        Case(C, "posterior_var_negative", _posterior(_edit_json(_set_item("var", 1, -1.0))),
             mentions=("post.json", "var")),
        Case(C, "posterior_without_mean", _posterior(_edit_json(lambda d: d.pop("mean"))),
             mentions=("post.json", "mean")),
        Case(C, "posterior_wrong_format", _posterior(_edit_json(lambda d: d.update(format="other"))),
             mentions=("post.json", "format")),
        Case(C, "save_posterior_zero_var", _save_zero_var, mentions=("post.json", "var")),
        Case(C, "save_refused_keeps_old", _save_zero_var_keeps_old, expect="safe", check=bool),
        Case(C, "prior_truncated", _prior(_bytes(lambda b: b[: len(b) // 3])), mentions=("prior.json", "JSON")),
        Case(C, "prior_non_utf8", _prior(_bytes(lambda b: b"\xff" + b[1:])), mentions=("prior.json", "UTF-8")),
        Case(C, "prior_directory", _prior(_to_dir), mentions=("prior.json", "directory")),
        Case(C, "prior_knot_dist_nan", _prior(_edit_json(lambda d: d.update(knot_dist=float("nan")))),
             mentions=("prior.json", "knot_dist")),
        Case(C, "prior_empty_file", _prior(lambda p: p.write_bytes(b"")), mentions=("prior.json",)),
    ]
    if lanelet2_ok:
        out += [
            Case(C, "lanelet2_export_nan_theta", _export_nan_theta, mentions=("theta",)),
            Case(C, "lanelet2_export_onto_directory", _export_onto_dir, mentions=("map.osm",)),
            Case(C, "lanelet2_export_truncated", lambda tmp: _load_export(_cut_half(_export(tmp))),
                 mentions=("map.osm",)),
            Case(C, "lanelet2_export_reads_back", lambda tmp: _load_export(_export(tmp)), expect="safe",
                 check=lambda hd: hd is not None),
        ]
    out += fuzz.fuzz_cases(C, "fuzz_posterior", _save_posterior, lambda p: _model_result(_load_posterior(p)),
                           _check_model, seed=51)
    out += fuzz.fuzz_cases(C, "fuzz_prior", _save_prior, lambda p: _prior_result(_load_prior(p)), _check_model,
                           seed=52, n_flips=4, n_truncations=2)
    return out


def _cut_half(path: Path) -> Path:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return path


def _has_lanelet2() -> bool:
    import importlib.util

    return importlib.util.find_spec("lanelet2") is not None
