"""Fault cases of the GSSI DZT reader (src/data/gpr/dzt.py) on damaged copies of the real GPR line
(shared/data/real/gpr/FILE____032.DZT: 1,040 traces x 512 samples, 16-bit, one channel).

Header fields are patched at their documented offsets (see the module docstring of dzt.py):
rh_data = 0 (the header read as trace 0), NaN rhf_position, sample counts that do not fit the
file, unsupported bits, cut traces, a directory or a missing file. The fuzz target flips and cuts
the real file; its check is that every byte of the data section became a finite sample (the
format has no trace count, so a cut exactly on a trace boundary is a valid shorter line).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from src.data.gpr.dzt import read_dzt
from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case
from tests.helpers.paths import REAL_DATA

DZT = REAL_DATA / "gpr" / "FILE____032.DZT"
COMPONENT = "dzt"


def build(tmp: Path) -> Path:
    dst = Path(tmp) / "line.DZT"
    dst.write_bytes(DZT.read_bytes())
    return dst


def _patched(offset: int, fmt: str, value):
    def run(tmp: Path):
        p = build(tmp)
        raw = bytearray(p.read_bytes())
        struct.pack_into(fmt, raw, offset, value)
        p.write_bytes(bytes(raw))
        return read_dzt(p)
    return run


def _cut(n_bytes: int):
    def run(tmp: Path):
        p = build(tmp)
        p.write_bytes(DZT.read_bytes()[:n_bytes])
        return read_dzt(p)
    return run


def _directory(tmp: Path):
    p = Path(tmp) / "line.DZT"
    p.mkdir()
    return read_dzt(p)


def _text_file(tmp: Path):
    p = Path(tmp) / "line.DZT"
    p.write_text("trace,sample\n" * 200)
    return read_dzt(p)


def _whole(line) -> bool:
    assert line.traces.shape == (1040, 512) and np.isfinite(line.traces).all()
    return True


def cases() -> list[Case]:
    f, need = "line.DZT", (DZT,)
    nan = float("nan")

    def case(name, run, mentions=(), finding=""):
        return Case(COMPONENT, name, run, mentions=(f,) + tuple(mentions), finding=finding, needs=need)

    out = [
        case("rh_data_zero", _patched(2, "<H", 0), ("rh_data",), "DZT with rh_data=0 (the header read as trace 0)"),
        case("rhf_position_nan", _patched(22, "<f", nan), ("rhf_position",), "DZT with rhf_position=NaN"),
        case("rhf_position_inf", _patched(22, "<f", float("inf")), ("rhf_position",)),
        case("rhf_position_1e30", _patched(22, "<f", 1e30), ("rhf_position",)),
        case("rhf_range_zero", _patched(26, "<f", 0.0), ("rhf_range",)),
        case("rhf_range_nan", _patched(26, "<f", nan), ("rhf_range",)),
        case("rhf_sps_negative", _patched(10, "<f", -100.0), ("rhf_sps",)),
        case("rhf_spm_nan", _patched(14, "<f", nan), ("rhf_spm",)),
        case("rhf_epsr_nan", _patched(54, "<f", nan), ("rhf_epsr",)),
        case("rh_bits_12", _patched(6, "<H", 12), ("rh_bits",)),
        case("rh_bits_0", _patched(6, "<H", 0), ("rh_bits",)),
        case("rh_nsamp_0", _patched(4, "<H", 0), ("rh_nsamp",)),
        case("rh_nsamp_513_does_not_fit", _patched(4, "<H", 513), ("rh_nsamp", "not a multiple")),
        case("rh_nchan_0", _patched(52, "<H", 0), ("rh_nchan",)),
        case("rh_nchan_65535", _patched(52, "<H", 65535), ("rh_nchan",)),
        case("rh_nchan_3_without_channel_headers", _patched(52, "<H", 3), ("channel 1", "rh_tag")),
        case("rh_tag_zip", _patched(0, "<H", 0x4B50), ("rh_tag",)),
        case("cut_mid_trace", _cut(1024 + 500 * 1024 + 300), ("not a multiple", "truncated")),
        case("header_only", _cut(1024), ("no trace data",)),
        case("cut_inside_header", _cut(700), ("1024",)),
        case("empty_file", _cut(0), ("0 bytes",)),
        case("directory_in_place", _directory, ("directory",), "a directory in place of a DZT raises IsADirectoryError"),
        case("missing_file", lambda tmp: read_dzt(Path(tmp) / "line.DZT"), ("missing",)),
        case("text_file", _text_file, ("rh_tag",)),
        Case(COMPONENT, "real_line_whole", lambda tmp: read_dzt(build(tmp)), expect="safe", check=_whole, needs=need),
    ]
    out += fuzz_cases(COMPONENT, "real_line", build, read, check, seed=2132, n_flips=4, n_truncations=3, needs=need)
    return out


def read(path: Path):
    """(the line, the file size): the check needs the size after the file is gone."""
    return read_dzt(path), path.stat().st_size


def check(result, reference) -> None:
    """Every byte of the data section became a sample, all finite (see the module docstring)."""
    result, size = result
    h = result.header
    data = size - h.data_offset
    assert result.n_traces * h.trace_bytes * h.n_channels == data, "data section not read whole"
    assert np.isfinite(result.traces).all(), "non-finite samples"
    assert np.isfinite(result.time_ns).all(), "non-finite sample times"
