"""GSSI DZT reader on the real GPR fixture and its errors on damaged copies; the B-scan
statistics (autocorrelation length, depth spectrum) on arrays with known answers."""

from __future__ import annotations

import struct
from datetime import datetime

import numpy as np
import pytest

from src.data.gpr import read_dzt
from src.data.gpr.bscan import (
    along_track_autocorrelation,
    autocorrelation_length,
    depth_amplitude_spectrum,
    prepare_bscan,
    remove_mean_trace,
    resample_along_track,
    spectrum_summary,
)
from tests.helpers.paths import REAL_DATA

DZT = REAL_DATA / "gpr" / "FILE____032.DZT"

needs_dzt = pytest.mark.skipif(not DZT.exists(), reason=f"real GPR fixture not found at {DZT}")


@needs_dzt
def test_real_line_parses():
    line = read_dzt(DZT)
    h = line.header
    assert line.traces.shape == (1040, 512) and line.traces.dtype == np.float32
    assert (h.samples_per_trace, h.bits_per_sample, h.n_channels, h.data_offset) == (512, 16, 1, 1024)
    assert h.range_ns == pytest.approx(48.0)
    assert line.sample_interval_ns == pytest.approx(48.0 / 512)
    assert line.time_ns[-1] == pytest.approx(48.0 - 48.0 / 512)
    assert h.antenna == "400MHz"
    assert h.scans_per_metre == pytest.approx(50.0) and line.trace_spacing_m == pytest.approx(0.02)
    assert h.scans_per_second == pytest.approx(100.0)
    assert h.dielectric == pytest.approx(6.0)
    assert h.system == 3  # SIR-3000
    assert h.created == datetime(2017, 3, 21, 0, 36, 46)
    assert h.modified is not None and h.modified > h.created
    # Unsigned words are centred on 32768: the amplitudes are roughly zero-mean and signed.
    assert abs(float(np.median(line.traces[:, 2:]))) < 50
    assert line.traces.min() < -1000 < 1000 < line.traces.max()
    # The first sample of each trace counts traces: it is not a radar sample.
    assert np.array_equal(line.scan_words[:, 0], np.arange(1040))
    assert not line.traces[:, :2].any()


@needs_dzt
def test_truncated_copy_raises(tmp_path):
    bad = tmp_path / "cut.DZT"
    bad.write_bytes(DZT.read_bytes()[:-100])
    with pytest.raises(ValueError, match=r"cut\.DZT.*not a multiple of the trace size 1024.*rh_nsamp=512"):
        read_dzt(bad)


@needs_dzt
def test_header_only_copy_raises(tmp_path):
    bad = tmp_path / "empty.DZT"
    bad.write_bytes(DZT.read_bytes()[:1024])
    with pytest.raises(ValueError, match=r"empty\.DZT: no trace data.*expected at least one trace"):
        read_dzt(bad)


@needs_dzt
def test_short_file_raises(tmp_path):
    bad = tmp_path / "tiny.DZT"
    bad.write_bytes(b"\xff\x00" * 10)
    with pytest.raises(ValueError, match=r"tiny\.DZT: file has 20 bytes; expected at least 1024"):
        read_dzt(bad)


def _patched(tmp_path, name, offset, fmt, value):
    raw = bytearray(DZT.read_bytes())
    struct.pack_into(fmt, raw, offset, value)
    path = tmp_path / name
    path.write_bytes(bytes(raw))
    return path


@needs_dzt
def test_corrupted_tag_raises(tmp_path):
    bad = _patched(tmp_path, "tag.DZT", 0, "<H", 0x4B50)  # 'PK': a zip, not a DZT
    with pytest.raises(ValueError, match=r"tag\.DZT: header field rh_tag is 0x4B50; expected 0x00FF"):
        read_dzt(bad)


@needs_dzt
def test_unsupported_bits_raise(tmp_path):
    bad = _patched(tmp_path, "bits.DZT", 6, "<H", 12)
    with pytest.raises(ValueError, match=r"bits\.DZT: header field rh_bits is 12; expected one of \(8, 16, 32\)"):
        read_dzt(bad)


@needs_dzt
def test_bad_range_raises(tmp_path):
    bad = _patched(tmp_path, "range.DZT", 26, "<f", float("nan"))
    with pytest.raises(ValueError, match=r"range\.DZT: header field rhf_range is nan; expected a positive"):
        read_dzt(bad)


@needs_dzt
def test_real_line_statistics_are_those_of_a_400_mhz_radar():
    line = read_dzt(DZT)
    bscan = prepare_bscan(line.traces, skip_samples=2)
    f, amp = depth_amplitude_spectrum(bscan, line.sample_interval_ns)
    summary = spectrum_summary(f, amp)
    assert 300 < summary["peak_mhz"] < 500
    length = autocorrelation_length(along_track_autocorrelation(bscan, 200), line.trace_spacing_m)
    assert 0.05 < length < 1.0


# ---- B-scan statistics on arrays with known answers ---------------------------------------------
def _ar1_bscan(rho, n_traces=4000, n_samples=32, seed=0):
    rng = np.random.default_rng(seed)
    x = np.empty((n_traces, n_samples))
    x[0] = rng.normal(size=n_samples)
    noise = rng.normal(size=(n_traces, n_samples)) * np.sqrt(1 - rho**2)
    for i in range(1, n_traces):
        x[i] = rho * x[i - 1] + noise[i]
    return x


def test_autocorrelation_length_of_an_ar1_field():
    # r(k) = rho**k falls to 1/e at k = 10 traces = 0.5 m at 5 cm spacing.
    x = _ar1_bscan(np.exp(-1 / 10))
    layered = np.sin(np.linspace(0, 20, x.shape[1])) * 50  # same in every trace: removed as the mean trace
    r = along_track_autocorrelation(x + layered, max_lag=60)
    assert r[0] == pytest.approx(1.0)
    assert autocorrelation_length(r, 0.05) == pytest.approx(0.5, rel=0.1)
    assert np.isnan(autocorrelation_length(np.ones(5), 0.05))
    assert np.allclose(remove_mean_trace(x + layered).mean(axis=0), 0, atol=1e-9)


def test_autocorrelation_length_interpolates_between_lags():
    r = np.array([1.0, 0.5, 0.2])
    lag = 1 + (0.5 - np.exp(-1)) / (0.5 - 0.2)  # 1/e is crossed between lags 1 and 2
    assert autocorrelation_length(r, 2.0) == pytest.approx(2.0 * lag)


def test_depth_spectrum_peaks_at_the_tone_frequency():
    dt = 0.1  # ns -> 10 GHz sampling
    t = np.arange(400) * dt
    traces = np.tile(np.sin(2 * np.pi * 0.3 * t), (5, 1)) + 7.0  # 300 MHz tone on a DC offset
    f, amp = depth_amplitude_spectrum(traces, dt)
    assert f[1] - f[0] == pytest.approx(1e3 / (400 * dt))
    s = spectrum_summary(f, amp)
    assert s["peak_mhz"] == pytest.approx(300.0, abs=f[1] - f[0])
    assert s["band_low_mhz"] <= 300.0 <= s["band_high_mhz"]


def test_resample_and_prepare():
    d = np.array([0.0, 0.1, 0.3, 0.6])
    traces = np.column_stack([d, 2 * d])
    out, grid = resample_along_track(traces, d, 0.05)
    assert np.allclose(grid, np.arange(0, 0.6 + 1e-9, 0.05))
    assert np.allclose(out, np.column_stack([grid, 2 * grid]))
    with pytest.raises(ValueError, match="distance_m: expected strictly increasing"):
        resample_along_track(traces, d[::-1], 0.05)
    p = prepare_bscan(np.arange(12.0).reshape(3, 4), skip_samples=2)
    assert p.shape == (3, 2) and np.allclose(p.mean(axis=1), 0)
    with pytest.raises(ValueError, match=r"traces: got shape \(3,\)"):
        prepare_bscan(np.zeros(3))
