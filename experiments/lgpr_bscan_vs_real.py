"""Synthetic LGPR B-scans (clear / rain / snow) beside a real GPR line (thesis 5.4, 5.7).

One channel of the synthetic LGPR array along the same stretch of one route in the three
weathers, read through ``GroundedDataset`` from a dataset generated on disk, and the real GSSI
400 MHz line ``data/real/gpr/FILE____032.DZT`` read through ``src.data.gpr``. For each B-scan:

- along-track autocorrelation length: the distance at which the along-track autocorrelation of
  the traces, after removing the mean trace, falls to 1/e (``src.data.gpr.bscan``);
- depth amplitude spectrum: FFT of each trace along two-way time, in MHz from the sample
  interval (the DZT header's, and the simulator's nominal one for the synthetic world).

Writes ``<out>/lgpr_bscan_vs_real.png`` and ``.json``.

    .venv/bin/python experiments/lgpr_bscan_vs_real.py [--root data/grounded_synth] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from src.data.gpr import read_dzt  # noqa: E402
from src.data.gpr.bscan import (  # noqa: E402
    along_track_autocorrelation,
    autocorrelation_length,
    depth_amplitude_spectrum,
    prepare_bscan,
    remove_mean_trace,
    resample_along_track,
    spectrum_summary,
)
from src.utils.paths import display_path, real_data_dir  # noqa: E402

DEFAULT_DZT = real_data_dir() / "gpr" / "FILE____032.DZT"
WEATHERS = ("clear", "rain", "snow")
#: Assumed along-track spacing of a DZT line that was not distance-triggered (rhf_spm = 0).
ASSUMED_DZT_SPACING_M = 0.02
MAX_LAG_M = 4.0


# ---- synthetic: through the reader -------------------------------------------------------------
def pick_route(ds) -> int:
    """Lowest route id that has a non-'changing' run in every weather."""
    routes = sorted({r.route_id for r in ds.runs})
    for route in routes:
        if all([r for r in ds.select(weather=w, route_id=route) if r.lane != "changing"] for w in WEATHERS):
            return route
    raise SystemExit(f"{ds.root}: no route has runs in all of {WEATHERS}; generate a dataset with weather runs")


def pick_run(ds, route: int, weather: str, like=None):
    runs = [r for r in ds.select(weather=weather, route_id=route) if r.lane != "changing"]
    if like is not None:
        same = [r for r in runs if r.lane == like.lane and r.direction == like.direction]
        runs = same or runs
    return runs[0]


def along_track_distance(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def synthetic_bscan(run, channel: int, start_xy, length_m: float, spacing_m: float | None):
    """One channel of ``run``'s gmr frames over ``length_m`` from the frame nearest ``start_xy``,
    resampled to a uniform along-track spacing (the run's median spacing if None)."""
    gt = run.ground_truth()
    xy = np.column_stack([gt["x"], gt["y"]])
    d = along_track_distance(xy)
    i0 = int(np.argmin(np.hypot(*(xy - np.asarray(start_xy)).T))) if start_xy is not None else 0
    sel = np.flatnonzero((d >= d[i0]) & (d <= d[i0] + length_m))
    sel = sel[np.concatenate([[True], np.diff(d[sel]) > 1e-3])]  # drop stationary frames
    if sel.size < 10:
        raise SystemExit(f"run {run.info.run_id}: only {sel.size} moving frames in {length_m} m from {start_xy}")
    ids = gt["frame_id"][sel].astype(np.int64)
    traces = run.lgpr_frames(ids, kind="gmr")[:, channel, :].astype(np.float64)
    native = float(np.median(np.diff(d[sel])))
    spacing = native if spacing_m is None else spacing_m
    resampled, grid = resample_along_track(traces, d[sel] - d[sel][0], spacing)
    return resampled, spacing, {"run_id": run.info.run_id, "route_id": run.info.route_id,
                                "weather": run.info.weather, "lane": run.info.lane, "channel": channel,
                                "frames": int(sel.size), "native_spacing_m": native, "units": "int8 counts (.gmr)",
                                "start_xy": [float(v) for v in xy[sel[0]]]}


def synthetic_depth_axis(root: Path) -> dict:
    """The simulator's nominal depth axis for the radar parameters the dataset was made with
    (the simulator's defaults for a dataset without a generation manifest)."""
    from src.utils.config import from_mapping
    from src.sim.lgpr.dataset import MANIFEST, load_manifest
    from src.sim.lgpr.radar import RadarParams, depth_axis

    if not (root / MANIFEST).exists():
        return depth_axis()
    return depth_axis(from_mapping(RadarParams, load_manifest(root)["params"]["radar"], "manifest.radar"))


def ensure_dataset(root: Path, seed: int, regenerate: bool) -> bool | None:
    """Generate the default synthetic dataset at ``root`` if it has no runs.csv (or if
    ``regenerate``). Returns whether a generated root matches the simulator's current default
    parameters (None for a dataset without a generation manifest, e.g. a real one)."""
    from src.sim.lgpr.dataset import MANIFEST, WorldParams, generate_dataset, load_manifest

    if regenerate or not (root / "runs.csv").exists():
        print(f"{root}: generating the default synthetic dataset (seed={seed})", flush=True)
        try:
            generate_dataset(root, size="default", seed=seed, workers=2, overwrite=regenerate)
        except FileExistsError as exc:
            raise SystemExit(f"{exc}\n(run with --regenerate to replace it)") from None
    if not (root / MANIFEST).exists():
        return None
    current = load_manifest(root)["params"] == WorldParams.build("default", seed).as_json()
    if not current:
        print(f"warning: {root} was generated with other parameters than the simulator's current "
              "defaults (--regenerate replaces it)", flush=True)
    return current


def load_synthetic(root: Path, channel: int, length_m: float, skip_m: float, seed: int, regenerate: bool = False):
    from src.data.grounded import GroundedDataset

    current = ensure_dataset(root, seed, regenerate)
    ds = GroundedDataset(root)
    route = pick_route(ds)
    clear = ds.run(pick_run(ds, route, "clear"))
    gt = clear.ground_truth()
    d = along_track_distance(np.column_stack([gt["x"], gt["y"]]))
    k = int(np.searchsorted(d, min(skip_m, max(d[-1] - length_m, 0.0))))
    start = (float(gt["x"][k]), float(gt["y"][k]))
    out, spacing = {}, None
    for w in WEATHERS:
        run = clear if w == "clear" else ds.run(pick_run(ds, route, w, like=clear.info))
        traces, spacing, meta = synthetic_bscan(run, channel, start, length_m, spacing)
        out[w] = (traces, spacing, meta)
    return out, synthetic_depth_axis(root), current


# ---- real: the DZT line -------------------------------------------------------------------------
def load_real(path: Path):
    line = read_dzt(path)
    spacing = line.trace_spacing_m
    assumed = spacing is None
    traces = prepare_bscan(line.traces, skip_samples=line.scan_words.shape[1])
    meta = {"file": display_path(path), "antenna": line.header.antenna, "range_ns": line.header.range_ns,
            "scans_per_metre": line.header.scans_per_metre, "spacing_assumed": assumed,
            "dielectric": line.header.dielectric, "depth_m": line.header.depth_m, "traces": line.n_traces,
            "samples": line.n_samples, "units": "16-bit digitiser counts centred on 32768"}
    return traces, (ASSUMED_DZT_SPACING_M if assumed else spacing), line.sample_interval_ns, meta


# ---- statistics and figure ----------------------------------------------------------------------
def analyse(traces: np.ndarray, spacing_m: float, dt_ns: float) -> dict:
    bscan = prepare_bscan(traces)
    r = along_track_autocorrelation(bscan, max_lag=int(MAX_LAG_M / spacing_m))
    f, amp = depth_amplitude_spectrum(bscan, dt_ns)
    rms = np.sqrt(np.mean(remove_mean_trace(bscan) ** 2, axis=0))
    quarter = bscan.shape[1] // 4
    return {
        "autocorr_length_m": autocorrelation_length(r, spacing_m),
        "spectrum": spectrum_summary(f, amp),
        "spacing_m": spacing_m,
        "sample_interval_ns": dt_ns,
        "window_ns": dt_ns * bscan.shape[1],
        "n_traces": int(bscan.shape[0]),
        "n_samples": int(bscan.shape[1]),
        "deep_to_shallow_rms": float(rms[-quarter:].mean() / rms[:quarter].mean()),
        "_r": r, "_f": f, "_amp": amp, "_bscan": bscan,
    }


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig = plt.figure(figsize=(4 * len(names), 8.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2 * len(names))
    # Same along-track extent in every panel (the shortest line); the statistics use all traces.
    shown_m = min(results[n]["n_traces"] * results[n]["spacing_m"] for n in names)
    for k, name in enumerate(names):
        res = results[name]
        ax = fig.add_subplot(grid[0, 2 * k: 2 * k + 2])
        img = remove_mean_trace(res["_bscan"]).T
        lim = np.percentile(np.abs(img), 98) or 1.0
        extent = (0, res["n_traces"] * res["spacing_m"], res["window_ns"], 0)
        ax.imshow(img, aspect="auto", cmap="gray", vmin=-lim, vmax=lim, extent=extent, interpolation="nearest")
        ax.set_title(f"{name}\nL_1/e = {res['autocorr_length_m']:.2f} m, "
                     f"peak {res['spectrum']['peak_mhz']:.0f} MHz", fontsize=10)
        ax.set_xlim(0, shown_m)
        ax.set_xlabel(f"along track (m; {shown_m:.1f} of {extent[1]:.1f} m shown)")
        if k == 0:
            ax.set_ylabel("two-way time (ns)")
    ax_r = fig.add_subplot(grid[1, : len(names)])
    ax_f = fig.add_subplot(grid[1, len(names):])
    for name in names:
        res = results[name]
        lags = np.arange(res["_r"].size) * res["spacing_m"]
        ax_r.plot(lags, res["_r"], label=f"{name} ({res['autocorr_length_m']:.2f} m)")
        ax_f.plot(res["_f"], res["_amp"] / res["_amp"][1:].max(), label=name)
    ax_r.axhline(np.exp(-1), color="k", lw=0.8, ls="--")
    ax_r.set(xlim=(0, 2.0), xlabel="along-track lag (m)", ylabel="autocorrelation (mean trace removed)")
    ax_r.legend(fontsize=8)
    ax_f.set(xlim=(0, 1500), xlabel="frequency (MHz)", ylabel="mean amplitude (normalised)")
    ax_f.legend(fontsize=8)
    fig.suptitle("Synthetic LGPR (one channel, same route) vs real GSSI 400 MHz line")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--root", type=Path, default=Path("data/grounded_synth"))
    p.add_argument("--out", type=Path, default=Path("experiments/results"))
    p.add_argument("--dzt", type=Path, default=DEFAULT_DZT)
    p.add_argument("--channel", type=int, default=5, help="LGPR channel (0-10); 5 is the centre")
    p.add_argument("--length-m", type=float, default=60.0, help="stretch of route shown")
    p.add_argument("--skip-m", type=float, default=20.0, help="distance from the clear run's start")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--regenerate", action="store_true", help="replace a dataset made with other parameters")
    args = p.parse_args(argv)

    synth, axis, current = load_synthetic(args.root, args.channel, args.length_m, args.skip_m, args.seed,
                                 args.regenerate)
    dt_synth = float(axis["dt_ns"])
    results, meta = {}, {}
    for w, (traces, spacing, m) in synth.items():
        name = f"synthetic {w} (run {m['run_id']})"
        m = {**m, "dataset_root": display_path(args.root), "matches_current_sim_defaults": current,
             "nominal_velocity_m_per_ns": float(axis["velocity_m_per_ns"]),
             "wavelet_center_mhz": float(axis["wavelet_center_mhz"])}
        results[name], meta[name] = analyse(traces, spacing, dt_synth), m
    real, spacing, dt_real, m = load_real(args.dzt)
    results["real GSSI 400 MHz"], meta["real GSSI 400 MHz"] = analyse(real, spacing, dt_real), m

    args.out.mkdir(parents=True, exist_ok=True)
    png, js = args.out / "lgpr_bscan_vs_real.png", args.out / "lgpr_bscan_vs_real.json"
    plot(results, png)
    report = {name: {**{k: v for k, v in res.items() if not k.startswith("_")}, "source": meta[name]}
              for name, res in results.items()}
    report["_notes"] = {
        "autocorr_length": "distance where the along-track autocorrelation (mean trace removed) falls to 1/e",
        "spectrum": "mean |FFT| along two-way time of DC-removed, Hann-windowed traces; band = -6 dB",
        "deep_to_shallow_rms": "RMS amplitude (mean trace removed), last quarter of the window over the first",
        "synthetic_spacing": "frames resampled to a uniform spacing: the median frame spacing of the clear run",
        "real_spacing": "1 / rhf_spm from the DZT header" if not m["spacing_assumed"]
        else f"assumed {ASSUMED_DZT_SPACING_M} m (rhf_spm = 0)",
        "synthetic_sample_interval": "dt_ns of src.sim.lgpr.radar.depth_axis, radar parameters of the manifest",
    }
    js.write_text(json.dumps(report, indent=2))
    for name, res in report.items():
        if not name.startswith("_"):
            s = res["spectrum"]
            print(f"{name:34s} L_1/e={res['autocorr_length_m']:.3f} m  peak={s['peak_mhz']:.0f} MHz  "
                  f"band={s['band_low_mhz']:.0f}-{s['band_high_mhz']:.0f} MHz  dt={res['sample_interval_ns']:.4f} ns")
    print(f"wrote {png} and {js}")
    return report


if __name__ == "__main__":
    main()
