"""Fault cases of the LGPR map tunnel (src/runtime/lgpr/map.py, thesis 5.4.2 "Map Creation"): sweeps
with NaN / inf / overflowing values, non-finite or missing poses and degenerate runs are refused
when the ``LgprMap`` is built (``MapFormatError``), never turned into NaN correlations later."""

from __future__ import annotations

import numpy as np

from tests.faults.harness import Case

C = "lgpr_map"
NAN = float("nan")


def sweeps(n: int = 80, step: float = 0.05, seed: int = 0):
    """Random-texture sweeps (n, 11, 369) float32 on a straight track along +x, ``step`` m apart."""
    rng = np.random.default_rng(seed)
    frames = rng.normal(0.0, 30.0, (n, 11, 369)).astype(np.float32)
    x = np.arange(n) * step
    return frames, x, np.zeros(n), np.zeros(n)


def _build(edit=None, **kw):
    def run(tmp):
        from src.runtime.lgpr.map import LgprMap

        frames, x, y, yaw = sweeps()
        args = {"frames": frames, "x": x, "y": y, "yaw": yaw, **kw}
        if edit is not None:
            edit(args)
        return LgprMap(**args)
    return run


def _set(key, index, value):
    def edit(args):
        a = np.array(args[key], dtype=np.float64 if key != "frames" else np.float32)
        a[index] = value
        args[key] = a
    return edit


def _good(m):
    assert len(m) == 80 and np.isfinite(m.frames).all() and np.isfinite(m.e).all()
    return True


def cases() -> list[Case]:
    F = "NaN frames in an LgprMap"
    return [
        Case(C, "good_map_builds", _build(), "safe", _good, finding="control: a finite map"),
        Case(C, "nan_in_one_sweep", _build(_set("frames", (17, 4, 100), NAN)), mentions=("map frames", "NaN", "sweep 17"),
             finding=F),
        Case(C, "nan_sweep_whole", _build(_set("frames", 40, NAN)), mentions=("map frames", "sweep 40"), finding=F),
        Case(C, "inf_in_one_sweep", _build(_set("frames", (3, 0, 0), np.inf)), mentions=("map frames", "inf"),
             finding=F),
        Case(C, "values_1e30_overflow_energies", _build(_set("frames", (9, 2, 5), 1e30)), mentions=("map frames", "beyond"),
             finding=F + " (energies overflow float32)"),
        Case(C, "frames_as_text", _build(lambda a: a.update(frames=np.full((5, 11, 369), "x"))),
             mentions=("map frames", "dtype"), finding="bad input raises a bare exception"),
        Case(C, "frames_transposed", _build(lambda a: a.update(frames=np.zeros((5, 369, 11), np.float32))),
             mentions=("map frames", "shape"), finding="bad input raises a bare exception"),
        Case(C, "nan_pose_x", _build(_set("x", 5, NAN)), mentions=("map poses", "x"), finding=F),
        Case(C, "inf_pose_yaw", _build(_set("yaw", 5, np.inf)), mentions=("map poses", "yaw"), finding=F),
        Case(C, "poses_fewer_than_frames", _build(lambda a: a.update(y=np.zeros(3))), mentions=("map poses", "y"),
             finding="bad input raises a bare exception"),
        Case(C, "poses_as_text", _build(lambda a: a.update(x=["a"] * 80)), mentions=("map poses",),
             finding="bad input raises a bare exception"),
        Case(C, "one_sweep", _build(lambda a: a.update(frames=a["frames"][:1], x=a["x"][:1], y=a["y"][:1],
                                                        yaw=a["yaw"][:1])), mentions=("at least 2",),
             finding="a degenerate run"),
        Case(C, "stationary_vehicle", _build(lambda a: a.update(x=np.zeros(80))), mentions=("min_spacing_m",),
             finding="a degenerate run"),
        Case(C, "min_spacing_nan", _build(min_spacing_m=NAN), mentions=("min_spacing_m",),
             finding="impossible values accepted silently"),
        Case(C, "roll_nan", _build(roll=np.full(80, NAN)), mentions=("map poses", "roll"), finding=F),
    ]
