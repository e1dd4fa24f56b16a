"""Fault cases of the LGPR correlation localizer (src/runtime/lgpr/correlation.py, thesis 5.4.2):
live sweeps with NaN, inf, overflowing values or the wrong type, absurd priors and search levels.
A bad sweep or prior is "no fix" with a reason that says what was wrong (a NaN sweep: "NaN", not
a low correlation); an absurd search level is refused when the config is built, before any
allocation (``ConfigError``)."""

from __future__ import annotations

import numpy as np

from tests.faults.cases_lgpr_map import sweeps
from tests.faults.harness import Case

C = "lgpr_correlation"
NAN = float("nan")


def _localize(frame_edit=None, prior=None, levels=None, config=None):
    def run(tmp):
        from src.runtime.lgpr.correlation import CorrelationLocalizer
        from src.runtime.lgpr.map import LgprMap

        frames, x, y, yaw = sweeps()
        tunnel = LgprMap(frames, x, y, yaw)
        live = frames[40].copy()
        if frame_edit is not None:
            live = frame_edit(live)
        j = 40
        p = (x[j], y[j], yaw[j]) if prior is None else prior
        loc = CorrelationLocalizer(tunnel, config)
        return loc.localize(live, p, levels=levels or ["tracking"])
    return run


def _config(levels_edit):
    def run(tmp):
        from src.runtime.lgpr.correlation import CorrelationConfig

        level = {"name": "wide", "along_m": 2.0, "lateral_m": 2.0, "yaw_deg": 3.0, "roll_deg": 1.0, "pitch_deg": 1.0,
                 "particles": 16, "iterations": 5, "accept": 0.0, "min_correlation": 0.6, "lattice_step_m": 0.2}
        level.update(levels_edit)
        return CorrelationConfig.from_dict({"levels": [level]})
    return run


def _no_fix(*words):
    def check(fix):
        assert not fix.ok, f"ok: {fix}"
        for w in words:
            assert w in fix.reason, f"reason {fix.reason!r} lacks {w!r}"
        return True
    return check


def _fix(fix):
    assert fix.ok and np.isfinite([fix.x, fix.y, fix.yaw]).all() and abs(fix.x - 40 * 0.05) < 0.05, fix
    return True


def _put(index, value):
    def edit(frame):
        frame = frame.astype(np.float64)
        frame[index] = value
        return frame
    return edit


def cases() -> list[Case]:
    F = "The correlation localizer's no-fix reason is wrong for NaN frames"
    S = "search_m=1e9 tries to allocate 8.5 GiB"
    return [
        Case(C, "good_sweep_gives_a_fix", _localize(), "safe", _fix, finding="control: a map sweep at its own pose"),
        Case(C, "nan_bin_in_the_sweep", _localize(_put((3, 50), NAN)), "safe", _no_fix("NaN"), finding=F),
        Case(C, "all_nan_sweep", _localize(lambda f: np.full(f.shape, np.nan)), "safe", _no_fix("NaN"), finding=F),
        Case(C, "inf_bin_in_the_sweep", _localize(_put((0, 0), np.inf)), "safe", _no_fix("inf"), finding=F),
        Case(C, "sweep_1e30", _localize(_put((0, 0), 1e30)), "safe", _no_fix("beyond"),
             finding=F + " (energies overflow)"),
        Case(C, "sweep_as_text", _localize(lambda f: np.full(f.shape, "7")), "safe", _no_fix("dtype"),
             finding="bad input raises a bare exception"),
        Case(C, "sweep_transposed", _localize(lambda f: f.T), "safe", _no_fix("shape"),
             finding="bad input raises a bare exception"),
        Case(C, "sweep_all_zero", _localize(lambda f: np.zeros_like(f)), "safe", _no_fix("empty"),
             finding="an empty sweep"),
        Case(C, "prior_nan", _localize(prior=(NAN, 0.0, 0.0)), "safe", _no_fix("prior"), finding="a NaN prior"),
        Case(C, "prior_1e300", _localize(prior=(1e300, 0.0, 0.0)), "safe", _no_fix("from the map"),
             finding="a prior far off the map"),
        Case(C, "prior_two_values", _localize(prior=(1.0, 0.0)), "safe", _no_fix("prior"), finding="a bad prior"),
        Case(C, "unknown_level", _localize(levels=["huge"]), mentions=("huge", "levels"),
             finding="bad input raises a bare exception"),
        Case(C, "level_along_1e9", _config({"along_m": 1e9}), mentions=("along_m",), finding=S),
        Case(C, "level_lateral_nan", _config({"lateral_m": NAN}), mentions=("lateral_m",), finding=S),
        Case(C, "level_lattice_too_fine", _config({"lattice_step_m": 1e-5}), mentions=("lattice_step_m", "points"),
             finding=S),
        Case(C, "level_particles_1e9", _config({"particles": 10 ** 9}), mentions=("particles",), finding=S),
        Case(C, "level_iterations_negative", _config({"iterations": -1}), mentions=("iterations",),
             finding="impossible values accepted silently"),
        Case(C, "level_min_correlation_nan", _config({"min_correlation": NAN}), mentions=("min_correlation",),
             finding="impossible values accepted silently"),
        Case(C, "levels_empty", lambda tmp: __import__("src.runtime.lgpr.correlation", fromlist=["x"])
             .CorrelationConfig.from_dict({"levels": []}), mentions=("levels",), finding="a config with no level"),
    ]
