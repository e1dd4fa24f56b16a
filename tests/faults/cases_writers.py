"""Writer fault cases (ARCHITECTURE.md "Errors and safety"): a writer killed or failing mid-write
leaves its final path absent or the previous complete version, never a truncated file; a
GROUNDED ``overwrite=True`` killed between its two renames is recovered on the next open.

Two kinds of case:

- ``writers``: in-process faults (a write that raises half-way, the on-disk state a killed
  ``overwrite=True`` leaves at each of its steps) and what the next writer / reader makes of them;
- ``writers_sigkill``: a real SIGKILL of a writer process (the machinery below, also used by
  ``test_sigkill_writers.py``): ``kill_writer(name, dir, delay_s)`` prepares version 0 of the
  output, starts ``python -m tests.faults.cases_writers <name> <dir>``, which rewrites the output
  (versions 1, 2, ...) in a loop, SIGKILLs it ``delay_s`` after it is ready, and reads the final
  path back in full: ``("absent", None)`` or ``("whole", version)``; anything else raises.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from tests.faults.harness import Case

C = "writers"
K = "writers_sigkill"
CHILD_DEADLINE_S = 30.0   # a child never outlives a lost parent by much


# ---- the writers, each as (prepare, write version k, read back -> version or None) -------------
@dataclass(frozen=True)
class Writer:
    prepare: Callable[[Path], None]          # the old complete version (0), in the parent
    setup: Callable[[Path], object]          # in the child, before "ready" (imports, inputs)
    write: Callable[[Path, object, int], None]   # version k (k >= 1), in the child
    read: Callable[[Path], int | None]       # the version found, None if absent; raises if damaged


def _est_data(k: int, n: int = 20_000) -> dict:
    t = np.arange(n, dtype=np.float64)
    return {"timestamp": t, "x": np.full(n, float(k)), "y": np.full(n, -float(k)), "yaw": np.zeros(n),
            "ok": np.ones(n, bool)}


def _est_write(d: Path, _, k: int) -> None:
    from src.runtime.lgpr.correlation import write_estimates_csv

    write_estimates_csv(_est_data(k), d / "est.csv")


def _est_read(d: Path) -> int | None:
    from src.evaluation.grounded import read_estimates_csv

    if not (d / "est.csv").exists():
        return None
    t, xyz = read_estimates_csv(d / "est.csv")
    assert len(t) == 20_000, f"est.csv: {len(t)} of 20000 rows"
    assert (xyz[:, 0] == xyz[0, 0]).all(), "est.csv: rows of two versions"
    return int(xyz[0, 0])


# GROUNDED run: 200 frames of value k, overwrite=True
N_RUN = 60


T0 = 1_600_000_000.0


def _run_info():
    from src.data.grounded.layout import RunInfo

    return RunInfo(run_id=1, date="2021-02-03", road_type="rural", route_id=7, weather="clear", direction=1,
                   lane="right", length=0.04, duration=4.0, sensors=("lgpr", "gps", "odom"))


def _run_setup(d: Path) -> np.ndarray:
    """The GPS rows (computed once by the parent: the child need not import the geometry stack)."""
    _importing("src.data.grounded.writer")(d)
    return np.load(d / "gps.npy")


def _run_prepare(d: Path) -> None:
    from tests.helpers.grounded import gps_rows

    d.mkdir(parents=True, exist_ok=True)
    np.save(d / "gps.npy", gps_rows(T0 + np.arange(401) * 0.01))
    _run_write(d, _run_setup(d), 0)


def _run_write(d: Path, gps, k: int) -> None:
    from src.data.grounded.writer import GroundedWriter

    shape = (N_RUN, 11, 369)
    frames = np.full(shape, k % 100, np.int8)
    w = GroundedWriter(d / "ds")
    with w.open_run(_run_info(), overwrite=True) as run:
        run.write_lgpr(np.arange(N_RUN), T0 + 0.5 + np.arange(N_RUN) / 126.0, frames, frames)
        run.write_gps(gps)
        t_enc = gps[::2, 0]
        run.write_encoder(np.column_stack([t_enc, np.arange(len(t_enc)) * 0.2, np.arange(len(t_enc)) * 0.21]))
    if k == 0:
        w.write_runs_csv([_run_info()])


def _run_read(d: Path) -> int | None:
    from src.data.grounded.reader import GroundedDataset
    from src.data.grounded.writer import recover_interrupted_runs

    recover_interrupted_runs(d / "ds")
    leftovers = [p.name for p in (d / "ds" / "runs").iterdir() if p.name.startswith(".")]
    assert not leftovers, f"left after recovery: {leftovers}"
    if not (d / "ds" / "runs" / "run_0001").exists():
        return None
    frames = GroundedDataset(d / "ds").run(1).lgpr_frames()
    assert frames.shape == (N_RUN, 11, 369), f"run has {frames.shape}"
    assert (frames == frames.flat[0]).all(), "frames of two versions"
    return int(frames.flat[0])


# pack_run: a new chunking each version (a new fingerprint: the pack is redone)
def _pack_prepare(d: Path) -> None:
    from src.data.grounded.packer import pack_run
    from tests.helpers.grounded import build_dataset

    build_dataset(d / "ds", n_frames=200)
    pack_run(d / "ds", 1, d / "pack", kinds=("gmr", "gpr"), chunk_frames=7)


def _pack_write(d: Path, _, k: int) -> None:
    from src.data.grounded.packer import pack_run

    pack_run(d / "ds", 1, d / "pack", kinds=("gmr", "gpr"), chunk_frames=7 + k)


def _pack_read(d: Path) -> int | None:
    from src.data.grounded.errors import GroundedFormatError
    from src.data.grounded.packer import open_packed

    try:
        packed = open_packed(d / "pack", verify=True)
    except GroundedFormatError as err:
        assert "incomplete" in str(err), f"a damaged pack, not an incomplete one: {err}"
        return None
    assert len(packed) == 200 and packed.frames("gpr").shape == (200, 11, 369)
    return int(packed.manifest["source"]["chunk_frames"]) - 7


# PCD scan, 64 x 2048, intensity = k everywhere, xyz = base + k
def _pcd_base() -> np.ndarray:
    return np.random.default_rng(0).uniform(-40, 40, (64 * 2048, 3)).astype(np.float32)


def _pcd_write(d: Path, base, k: int) -> None:
    from src.data.lidar.pcd import write_scan_pcd

    n = len(base)
    ring = np.repeat(np.arange(64), 2048).astype(np.uint16)
    write_scan_pcd(d / "scan.pcd", base + k, np.full(n, k, np.float32), ring, np.ones(n, np.uint8), 2048, 64)


def _pcd_read(d: Path) -> int | None:
    from src.data.lidar.pcd import read_scan_pcd

    if not (d / "scan.pcd").exists():
        return None
    scan = read_scan_pcd(d / "scan.pcd")
    k = int(scan.intensity[0])
    assert len(scan.xyz) == 64 * 2048 and (scan.intensity == k).all(), "scan.pcd: points of two versions"
    np.testing.assert_allclose(scan.xyz - k, _pcd_base(), atol=1e-4)
    return k


N_LABELS = 2_000_000


def _label_write(d: Path, _, k: int) -> None:
    from src.data.lidar.labels import write_label_file

    write_label_file(d / "a.label", np.full(N_LABELS, k, np.uint32))


def _label_read(d: Path) -> int | None:
    from src.data.lidar.labels import read_label_file

    if not (d / "a.label").exists():
        return None
    lab = read_label_file(d / "a.label", N_LABELS)
    assert (lab == lab[0]).all(), "a.label: labels of two versions"
    return int(lab[0])


# BEV dataset: 120 frames of 6 x 48 x 48, every value k
def _bev_write(d: Path, _, k: int) -> None:
    from src.data.bev.frames import CHANNELS, BevDatasetWriter

    shape = (48, 48)
    with BevDatasetWriter(d / "bev", shape, generator={"version": k}, overwrite=True) as w:
        w.begin_map("m", "m.osm", "train")
        bev = np.full((len(CHANNELS), *shape), float(k % 1000), np.float32)
        for i in range(120):
            w.append("m", bev, np.ones(shape, np.uint8), 0.1 * i, float(i), 0.0, 0.0)
        w.end_map("m")


def _bev_read(d: Path) -> int | None:
    from src.data.bev.frames import BevFormatError, read_bev_dataset

    try:
        ds = read_bev_dataset(d / "bev")
    except BevFormatError as err:
        assert "no manifest" in str(err), f"a damaged BEV dataset, not an incomplete one: {err}"
        return None
    m = ds.maps["m"]
    k = int(ds.manifest["generator"]["version"])
    assert len(m) == 120 and (np.asarray(m.bev) == float(k % 1000)).all(), "bev.npy of another version"
    return k


def _posterior_model():
    from tests.faults.cases_hdmap_files import _posterior_model as model

    return model()


def _post_write(d: Path, model, k: int) -> None:
    from src.runtime.maplite2.hdmap.persist import save_posterior

    save_posterior(model, d / "post.json", {"version": k, "pad": "x" * 200_000})


def _post_read(d: Path) -> int | None:
    from src.runtime.maplite2.hdmap.persist import load_posterior

    if not (d / "post.json").exists():
        return None
    load_posterior(d / "post.json", _posterior_model())
    return int(json.loads((d / "post.json").read_text())["provenance"]["version"])


def _prior_object(_d=None):
    from src.runtime.maplite2.hdmap.prior import MapLitePrior
    from tests.faults.cases_hdmap_files import _prior_doc

    return MapLitePrior.from_json(json.loads(_prior_doc()), "prior")


def _prior_write(d: Path, prior, k: int) -> None:
    prior.provenance = {"version": k, "pad": ["x" * 100] * 2000}
    prior.save(d / "prior.json")


def _prior_read(d: Path) -> int | None:
    from src.runtime.maplite2.hdmap.prior import MapLitePrior

    if not (d / "prior.json").exists():
        return None
    return int(MapLitePrior.load(d / "prior.json").provenance["version"])


def _ll2_write(d: Path, model, k: int) -> None:
    from src.runtime.maplite2.hdmap.lanelet2_export import export_lanelet2

    export_lanelet2(model, d / "map.osm", origin_latlon=(49.0, 8.4 + 1e-4 * k))


def _ll2_read(d: Path) -> int | None:
    from src.maps.hd_loader import load_hd_map

    if not (d / "map.osm").exists():
        return None
    assert load_hd_map(d / "map.osm") is not None
    return 0   # whole (every version is the same map, shifted)


def _lgpr_json_write(d: Path, _, k: int) -> None:
    from src.sim.lgpr.dataset import _write_json

    _write_json(d / "manifest.json", {"version": k, "rows": list(range(300_000))})


def _lgpr_json_read(d: Path) -> int | None:
    path = d / "manifest.json"
    if not path.exists():
        return None
    doc = json.loads(path.read_text())
    assert len(doc["rows"]) == 300_000, "manifest.json: a shorter list"
    return int(doc["version"])


def _none(_d):
    return None


def _importing(*modules):
    """A child setup that imports the writer's modules before "ready", so that the kill delays
    count from the first write, not from inside an import."""
    def setup(_d):
        import importlib

        for m in modules:
            importlib.import_module(m)
    return setup


def _prep(write, setup=_none):
    return lambda d: write(d, setup(d), 0)


WRITERS: dict[str, Writer] = {
    "estimates_csv": Writer(_prep(_est_write), _importing("src.runtime.lgpr.correlation"), _est_write, _est_read),
    "grounded_run": Writer(_run_prepare, _run_setup, _run_write, _run_read),
    "pack_run": Writer(_pack_prepare, _importing("src.data.grounded.packer"), _pack_write, _pack_read),
    "pcd": Writer(lambda d: _pcd_write(d, _pcd_base(), 0), lambda d: _importing("src.data.lidar.pcd")(d) or _pcd_base(),
                  _pcd_write, _pcd_read),
    "label_file": Writer(_prep(_label_write), _importing("src.data.lidar.labels"), _label_write, _label_read),
    "bev_frames": Writer(_prep(_bev_write), _importing("src.data.bev.frames"), _bev_write, _bev_read),
    "hdmap_posterior": Writer(lambda d: _post_write(d, _posterior_model(), 0), lambda d: _posterior_model(),
                              _post_write, _post_read),
    "hdmap_prior": Writer(lambda d: _prior_write(d, _prior_object(), 0), _prior_object, _prior_write, _prior_read),
    "lanelet2_export": Writer(lambda d: _ll2_write(d, _posterior_model(), 0), lambda d: _posterior_model(),
                              _ll2_write, _ll2_read),
    "lgpr_dataset_json": Writer(_prep(_lgpr_json_write), _importing("src.sim.lgpr.dataset"), _lgpr_json_write,
                                _lgpr_json_read),
}


# ---- the kill points of GROUNDED overwrite=True (hooks installed in the child) -----------------
def _install_publish_hook(point: str) -> None:
    """SIGKILL this process at ``point`` of RunWriter._publish: 'before_first' (nothing renamed),
    'between' (old moved to .old-*, new not yet in place), 'after_second' (new in place, old not
    removed), 'mid_rmtree' (old half deleted)."""
    import shutil

    import src.data.grounded.writer as writer

    real_replace, real_rmtree = os.replace, shutil.rmtree

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    def replace(src, dst, *a, **kw):
        src_p, dst_p = Path(src), Path(dst)
        if src_p.name == "run_0001" and ".old-" in dst_p.name:
            if point == "before_first":
                die()
            real_replace(src, dst, *a, **kw)
            if point == "between":
                die()
            return
        real_replace(src, dst, *a, **kw)
        if dst_p.name == "run_0001" and ".partial-" in src_p.name and point == "after_second":
            die()

    def rmtree(path, *a, **kw):
        if ".old-" in Path(path).name and point == "mid_rmtree":
            files = sorted(p for p in Path(path).rglob("*") if p.is_file())
            for f in files[: len(files) // 2]:
                f.unlink()
            die()
        return real_rmtree(path, *a, **kw)

    writer.os = _Proxy(os, replace=replace)
    writer.shutil = _Proxy(shutil, rmtree=rmtree)


class _Proxy:
    """A module with some functions replaced (only the writer module sees it)."""

    def __init__(self, module, **overrides):
        self._module, self._overrides = module, overrides

    def __getattr__(self, name):
        return self._overrides.get(name) or getattr(self._module, name)


PUBLISH_POINTS = ("before_first", "between", "after_second", "mid_rmtree")


def _child(name: str, d: Path, hook: str) -> None:
    w = WRITERS[name]
    ctx = w.setup(d)
    if hook:
        _install_publish_hook(hook)
    print("ready", flush=True)
    t0, k = time.monotonic(), 1
    while time.monotonic() - t0 < CHILD_DEADLINE_S:
        w.write(d, ctx, k)
        k += 1
    sys.exit(3)   # never reached in a test: the parent kills first


def kill_writer(name: str, d: Path, delay_s: float, hook: str = "", read_back: bool = True) -> tuple[str, int | None]:
    """Prepare version 0 in ``d``, run the writer ``name`` in a child, SIGKILL it ``delay_s`` after
    it is ready (or let ``hook`` kill it), and read back the final path (module docstring);
    ``read_back=False`` leaves the killed state on disk (returns ``("killed", None)``)."""
    from tests.helpers.paths import ROOT

    d = Path(d)
    d.mkdir(parents=True, exist_ok=True)
    WRITERS[name].prepare(d)
    assert WRITERS[name].read(d) == 0, f"{name}: version 0 does not read back"
    with open(d / "child.err", "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "tests.faults.cases_writers", name, str(d), hook],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=err)
        try:
            line = proc.stdout.readline()
            if line.strip() != b"ready":
                proc.wait(5)
                raise AssertionError(f"{name}: child did not start ({(d / 'child.err').read_text()[-2000:]})")
            if hook:
                proc.wait(CHILD_DEADLINE_S)
            else:
                time.sleep(delay_s)
                proc.send_signal(signal.SIGKILL)
                proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            proc.stdout.close()
    if proc.returncode != -signal.SIGKILL:
        raise AssertionError(f"{name}: child ended with {proc.returncode}, not by SIGKILL "
                             f"({(d / 'child.err').read_text()[-2000:]})")
    if not read_back:
        return ("killed", None)
    version = WRITERS[name].read(d)
    return ("absent", None) if version is None else ("whole", version)


# ---- in-process writer faults ------------------------------------------------------------------
def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def _left_by_kill(point: str):
    """The on-disk state RunWriter._publish leaves when killed at ``point``, then the next open."""
    def run(tmp):
        import shutil

        _run_prepare(tmp)                   # old: frames of value 0
        runs = tmp / "ds" / "runs"
        pid = _dead_pid()
        partial = runs / f".run_0001.partial-{pid}-0123abcd"
        old = runs / f".run_0001.old-{pid}-0123abcd"
        shutil.copytree(runs / "run_0001", partial)
        for f in (partial / "lgpr" / "frames").iterdir():   # the new version: value 1 (.gmr and .gpr)
            f.write_text(f.read_text().replace("0", "1"))
        if point == "before_first":
            for f in list((partial / "lgpr" / "frames").iterdir())[:10]:
                f.unlink()                  # not published, and half-written
        elif point == "between":
            os.replace(runs / "run_0001", old)
        elif point in ("after_second", "mid_rmtree"):
            os.replace(runs / "run_0001", old)
            os.replace(partial, runs / "run_0001")
            if point == "mid_rmtree":
                shutil.rmtree(old / "lgpr")
        return _run_read(tmp)
    return run


def _live_partial_kept(tmp):
    """A live writer's partial directory is not touched by another process's recovery."""
    _run_prepare(tmp)
    runs = tmp / "ds" / "runs"
    mine = runs / f".run_0002.partial-{os.getpid()}-0123abcd"
    mine.mkdir()
    from src.data.grounded.writer import GroundedWriter

    GroundedWriter(tmp / "ds")
    return mine.is_dir()


def _pack_recovers(tmp):
    """pack_run of a run killed between the renames: the run is restored first, then packed."""
    from src.data.grounded.packer import pack_run

    _run_prepare(tmp)
    runs = tmp / "ds" / "runs"
    os.replace(runs / "run_0001", runs / f".run_0001.old-{_dead_pid()}-0123abcd")
    return len(pack_run(tmp / "ds", 1, tmp / "pack"))


def _raises_keeps_old(write_old, write_bad, read, exc=Exception):
    """``write_bad`` raises half-way (after some bytes); the final file is still the old version."""
    def run(tmp):
        write_old(tmp)
        before = read(tmp)
        try:
            write_bad(tmp)
        except exc:
            pass
        else:
            raise AssertionError("the failing write did not fail")
        leftovers = [p.name for p in tmp.iterdir() if p.name.endswith(".tmp")]
        return before, read(tmp), leftovers
    return run


def _same_no_leftovers(result):
    before, after, leftovers = result
    assert before == after, f"the old version changed: {before} -> {after}"
    assert not leftovers, f"temporary files left: {leftovers}"


class _Boom(RuntimeError):
    pass


def _failing_atomic(write):
    """``write`` with the atomic writer's fsync failing: the data is in the temporary file, the
    process dies before the rename (as a kill there would)."""
    def run(tmp):
        import src.utils.atomic as atomic

        def boom(fd):
            raise _Boom("killed before the rename")
        atomic.os = _Proxy(os, fsync=boom)
        try:
            write(tmp)
        finally:
            atomic.os = os
    return run


def _bev_nan_pose(tmp):
    from src.data.bev.frames import CHANNELS, BevDatasetWriter

    w = BevDatasetWriter(tmp / "bev2", (4, 4))
    w.begin_map("m", "m.osm", "train")
    try:
        w.append("m", np.zeros((len(CHANNELS), 4, 4)), np.zeros((4, 4), np.uint8), 0.0, float("nan"), 0.0, 0.0)
    except ValueError as err:
        return str(err), (tmp / "bev2" / "manifest.json").exists()
    return None, True


def _est_read_small(tmp):
    from src.evaluation.grounded import read_estimates_csv

    return float(read_estimates_csv(tmp / "est.csv")[1][0, 0])


def cases() -> list[Case]:
    over = "overwrite=True killed between its two renames leaves the run missing"
    out = [Case(C, f"overwrite_killed_{p}", _left_by_kill(p), expect="safe",
                check=(lambda want: lambda v: v == want)(0 if p in ("before_first", "between") else 1),
                finding=over) for p in PUBLISH_POINTS]
    out += [
        Case(C, "recovery_keeps_live_partial", _live_partial_kept, expect="safe", check=bool),
        Case(C, "pack_run_recovers_old_run", _pack_recovers, expect="safe", check=lambda n: n == N_RUN, finding=over),
        Case(C, "pcd_write_fails_before_rename", _raises_keeps_old(lambda t: _pcd_write(t, _pcd_base(), 0),
                                                                   _failing_atomic(lambda t: _pcd_write(t, _pcd_base(), 5)),
                                                                   _pcd_read, _Boom),
             expect="safe", check=_same_no_leftovers),
        Case(C, "label_write_fails_mid_write", _raises_keeps_old(lambda t: _label_write(t, None, 3),
                                                                 _failing_atomic(lambda t: _label_write(t, None, 4)),
                                                                 _label_read, _Boom),
             expect="safe", check=_same_no_leftovers),
        Case(C, "estimates_write_fails_mid_write", _raises_keeps_old(_est_write_small,
                                                                     _failing_atomic(_est_write_bad),
                                                                     _est_read_small, _Boom),
             expect="safe", check=_same_no_leftovers, finding="write_estimates_csv writes straight to its final path"),
        Case(C, "bev_writer_refuses_nan_pose", _bev_nan_pose, expect="safe",
             check=lambda r: r[0] is not None and "finite" in r[0] and not r[1],
             finding="BEV frames with NaN resolution or poses"),
        Case(C, "bev_writer_refuses_nan_resolution", _bev_nan_resolution, expect="safe", check=lambda r: r,
             finding="BEV frames with NaN resolution or poses"),
    ]
    out += [
        Case(K, "grounded_overwrite_between_renames", lambda tmp: kill_writer("grounded_run", tmp, 0, "between"),
             expect="safe", check=lambda r: r == ("whole", 0), finding=over, timeout_s=30),
        Case(K, "grounded_overwrite_after_second_rename",
             lambda tmp: kill_writer("grounded_run", tmp, 0, "after_second"),
             expect="safe", check=lambda r: r == ("whole", 1), finding=over, timeout_s=30),
        Case(K, "label_file_killed", lambda tmp: kill_writer("label_file", tmp, 0.15), expect="safe",
             check=lambda r: r[0] == "whole", timeout_s=30),
        Case(K, "estimates_csv_killed", lambda tmp: kill_writer("estimates_csv", tmp, 0.2), expect="safe",
             check=lambda r: r[0] == "whole", finding="write_estimates_csv writes straight to its final path",
             timeout_s=30),
    ]
    return out


def _est_write_small(tmp):
    from src.runtime.lgpr.correlation import write_estimates_csv

    write_estimates_csv(_est_data(4, 1000), tmp / "est.csv")


def _est_write_bad(tmp):
    from src.runtime.lgpr.correlation import write_estimates_csv

    write_estimates_csv(_est_data(9, 1000), tmp / "est.csv")


def _bev_nan_resolution(tmp):
    from src.data.bev.frames import BevDatasetWriter

    try:
        BevDatasetWriter(tmp / "bev", (4, 4), resolution_m=float("nan"))
    except ValueError as err:
        return "resolution_m" in str(err)
    return False


if __name__ == "__main__":
    _child(sys.argv[1], Path(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else "")
