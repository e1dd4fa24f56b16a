"""Reader for GSSI DZT ground-penetrating-radar lines (a real GPR fixture, ARCHITECTURE.md "Paths": paths.real_data_dir).

The thesis's LGPR (5.4.1) is an impulse radar array of 11 channels; the one real GPR recording we
have is a single-channel GSSI line (400 MHz antenna), used to compare the synthetic B-scans of
``src.sim.lgpr`` with real radar data (experiments/lgpr_bscan_vs_real.py).

Layout (little-endian; the RADAN "tagRFHeader", one 1024-byte block per channel):

    offset  type     field          meaning
    0       u16      rh_tag         0x00FF header; 0xFnFF old format; 0x0700 seen in SIR-3000 files
    2       u16      rh_data        data offset: if < 1024, in units of 1024-byte blocks
    4       u16      rh_nsamp       samples per trace
    6       u16      rh_bits        bits per sample (8, 16: unsigned; 32: signed)
    8       i16      rh_zero        binary zero (0x80 / 0x8000 documented; often written as 0)
    10      f32      rhf_sps        scans per second
    14      f32      rhf_spm        scans per metre (0 when not distance-triggered)
    18      f32      rhf_mpm        metres per mark
    22      f32      rhf_position   position of the first sample (ns)
    26      f32      rhf_range      time window (ns)
    30      u16      rh_npass       passes (2-D files)
    32, 36  u32      rhb_cdt/mdt    creation / modification time, bit fields from bit 0:
                                    seconds/2 (5), minute (6), hour (5), day (5), month (4),
                                    year - 1980 (7)
    44..50  u16      rh_text, rh_ntext, rh_proc, rh_nproc   offsets/sizes of text and history
    52      u16      rh_nchan       channels
    54      f32      rhf_epsr       dielectric constant used for depth
    58      f32      rhf_top        top position (m)
    62      f32      rhf_depth      range (m)
    98      char[14] rh_antname     antenna name
    113     u8       rh_version (low 3 bits), rh_system (high 5 bits: 3 = SIR-3000, ...)
    114     char[12] rh_name        original file name

Traces follow the header(s), channels interleaved trace by trace. Conversion to amplitudes:
unsigned 8/16-bit samples are centred on the midpoint of their range (2**(bits-1)), because
``rh_zero`` is unreliable (0 in the fixture, whose data are centred on 32768); 32-bit samples
are already signed. The first ``header_words`` samples of each trace are not radar samples
(in the fixture sample 0 counts traces and sample 1 carries mark flags): they are returned in
``scan_words`` and zeroed in ``traces``. The sample interval is ``rhf_range / rh_nsamp`` ns.

Validation (ARCHITECTURE.md "Errors and safety"): every refusal is a ``DztFormatError`` (a
project error and a ValueError) naming the file, the header field and the expected form. The
header must be whole (1024 bytes), its tag, bits (8/16/32), sample and channel counts valid, its
float fields finite and within the bounds below, and rh_data must put the traces after the
header blocks (rh_data = 0 would read the header as trace 0). The data section must hold whole
traces; a cut inside a trace is refused. The format has no trace count, so a file cut exactly on
a trace boundary cannot be told from a shorter recording.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from src.utils.errors import MapliteError
from src.utils.files import read_bytes

MIN_HEADER_SIZE = 1024
#: rh_tag values accepted: the documented header tag, and tags seen in real files.
KNOWN_TAGS = {0x00FF: "RADAN header", 0x0700: "SIR-3000 header (seen in the GPRPy example line)"}
SUPPORTED_BITS = (8, 16, 32)
MAX_CHANNELS = 64          # ours: GSSI systems record 1 to 16 channels
MAX_WINDOW_NS = 100_000.0  # ours: 100 us (15 km in air); GSSI time windows end below 10,000 ns
MAX_DIELECTRIC = 100.0     # ours: water, the highest ground dielectric, is 81
MAX_DEPTH_M = 10_000.0     # ours


class DztFormatError(MapliteError, ValueError):
    """A DZT file does not have the documented form; names the file, the header field and the expected form."""

    def __init__(self, file, problem: str, *, expected: str | None = None, field: str | None = None):
        self.file = str(file)
        self.problem = problem
        self.expected = expected
        self.field = field
        super().__init__(f"{file}: {problem}" + (f"; expected {expected}" if expected else ""))

    def __reduce__(self):
        return (_rebuild, (self.file, self.problem, self.expected, self.field))


def _rebuild(file, problem, expected, field):
    return DztFormatError(file, problem, expected=expected, field=field)


def _bad_field(path, field: str, value, expected: str) -> DztFormatError:
    return DztFormatError(path, f"header field {field} is {value}", expected=expected, field=field)


def _tag_ok(tag: int) -> bool:
    return tag in KNOWN_TAGS or (tag & 0xF0FF) == 0xF0FF  # 0xFnFF: old-format files


def decode_date(word: int) -> datetime | None:
    """Decode a DZT rfDateByte word; None when it is empty or not a valid date."""
    if word == 0:
        return None
    try:
        return datetime(
            1980 + (word >> 25 & 0x7F), word >> 21 & 0x0F, word >> 16 & 0x1F,
            word >> 11 & 0x1F, word >> 5 & 0x3F, 2 * (word & 0x1F),
        )
    except ValueError:
        return None


def _text(raw: bytes) -> str:
    return raw.split(b"\x00", 1)[0].decode("latin-1").strip()


@dataclass(frozen=True)
class DztHeader:
    """Fields of the first channel's DZT header (names follow the RADAN ones, units in the name)."""

    tag: int
    data_offset: int  # byte offset of the first trace (rh_data resolved)
    samples_per_trace: int
    bits_per_sample: int
    zero: int
    scans_per_second: float
    scans_per_metre: float
    metres_per_mark: float
    position_ns: float
    range_ns: float
    n_passes: int
    created: datetime | None
    modified: datetime | None
    n_channels: int
    dielectric: float
    top_m: float
    depth_m: float
    antenna: str
    system: int
    version: int
    name: str

    @property
    def sample_interval_ns(self) -> float:
        return self.range_ns / self.samples_per_trace

    @property
    def trace_bytes(self) -> int:
        return self.samples_per_trace * self.bits_per_sample // 8


def parse_header(raw: bytes, path: Path | str = "<bytes>") -> DztHeader:
    """Parse and validate a DZT header; ``raw`` holds at least the first 1024 bytes of the file."""
    if len(raw) < MIN_HEADER_SIZE:
        raise DztFormatError(path, f"file has {len(raw)} bytes", expected=f"at least {MIN_HEADER_SIZE} (the DZT header)")
    tag, rh_data, nsamp, bits = struct.unpack_from("<4H", raw, 0)
    if not _tag_ok(tag):
        expected = ", ".join(f"0x{t:04X}" for t in KNOWN_TAGS) + " or 0xFnFF"
        raise _bad_field(path, "rh_tag", f"0x{tag:04X}", f"{expected} (not a GSSI DZT file?)")
    if bits not in SUPPORTED_BITS:
        raise _bad_field(path, "rh_bits", bits, f"one of {SUPPORTED_BITS}")
    if nsamp < 1:
        raise _bad_field(path, "rh_nsamp", nsamp, "a positive number of samples per trace")
    (zero,) = struct.unpack_from("<h", raw, 8)
    sps, spm, mpm, position, rng = struct.unpack_from("<5f", raw, 10)
    (npass,) = struct.unpack_from("<H", raw, 30)
    cdt, mdt = struct.unpack_from("<2I", raw, 32)
    (nchan,) = struct.unpack_from("<H", raw, 52)
    epsr, top, depth = struct.unpack_from("<3f", raw, 54)
    if not 1 <= nchan <= MAX_CHANNELS:
        raise _bad_field(path, "rh_nchan", nchan, f"1 to {MAX_CHANNELS} channels")
    if not (np.isfinite(rng) and 0 < rng <= MAX_WINDOW_NS):
        raise _bad_field(path, "rhf_range", rng, f"a positive time window in ns, up to {MAX_WINDOW_NS:g}")
    floats = (("rhf_sps", sps, 0.0, np.inf, "a finite non-negative scan rate (scans/s)"),
              ("rhf_spm", spm, 0.0, np.inf, "a finite non-negative scans per metre (0: time-triggered)"),
              ("rhf_mpm", mpm, -np.inf, np.inf, "a finite metres per mark"),
              ("rhf_position", position, -MAX_WINDOW_NS, MAX_WINDOW_NS,
               f"a finite time of the first sample in ns, within +-{MAX_WINDOW_NS:g}"),
              ("rhf_epsr", epsr, 0.0, MAX_DIELECTRIC, f"a finite dielectric constant in [0, {MAX_DIELECTRIC:g}]"),
              ("rhf_top", top, -MAX_DEPTH_M, MAX_DEPTH_M, f"a finite top position within +-{MAX_DEPTH_M:g} m"),
              ("rhf_depth", depth, -MAX_DEPTH_M, MAX_DEPTH_M, f"a finite depth range within +-{MAX_DEPTH_M:g} m"))
    for field, value, lo, hi, expected in floats:
        if not (np.isfinite(value) and lo <= value <= hi):
            raise _bad_field(path, field, value, expected)
    # rh_data < 1024 counts 1024-byte header blocks; otherwise every channel has its own block.
    offset = MIN_HEADER_SIZE * rh_data if rh_data < MIN_HEADER_SIZE else MIN_HEADER_SIZE * nchan
    if offset < MIN_HEADER_SIZE * nchan:
        raise _bad_field(path, "rh_data", rh_data,
                         f"a data offset past the {nchan} header block(s) of {MIN_HEADER_SIZE} bytes "
                         f"(rh_data >= rh_nchan={nchan} blocks, or >= {MIN_HEADER_SIZE}); "
                         f"offset {offset} would read the header as trace data")
    return DztHeader(
        tag=tag, data_offset=offset, samples_per_trace=nsamp, bits_per_sample=bits, zero=zero,
        scans_per_second=float(sps), scans_per_metre=float(spm), metres_per_mark=float(mpm),
        position_ns=float(position), range_ns=float(rng), n_passes=npass,
        created=decode_date(cdt), modified=decode_date(mdt), n_channels=nchan,
        dielectric=float(epsr), top_m=float(top), depth_m=float(depth),
        antenna=_text(raw[98:112]), system=raw[113] >> 3, version=raw[113] & 0x07, name=_text(raw[114:126]),
    )


@dataclass(frozen=True, eq=False)
class DztLine:
    """One channel of a DZT file: ``traces`` (n_traces, n_samples) signed amplitudes (float32,
    raw digitiser units), ``scan_words`` (n_traces, header_words) the non-radar leading samples."""

    path: Path
    header: DztHeader
    channel: int
    traces: np.ndarray
    scan_words: np.ndarray
    sample_interval_ns: float

    @property
    def n_traces(self) -> int:
        return self.traces.shape[0]

    @property
    def n_samples(self) -> int:
        return self.traces.shape[1]

    @property
    def time_ns(self) -> np.ndarray:
        """Two-way travel time of each sample (ns)."""
        return self.header.position_ns + self.sample_interval_ns * np.arange(self.n_samples)

    @property
    def trace_spacing_m(self) -> float | None:
        """Along-track spacing from rhf_spm, or None if the line was not distance-triggered."""
        spm = self.header.scans_per_metre
        return 1.0 / spm if spm > 0 else None


def read_dzt(path: Path | str, channel: int = 0, header_words: int = 2) -> DztLine:
    """Read one channel of a GSSI DZT file (see module docstring for the layout and conversion)."""
    path = Path(path)
    form = "a GSSI DZT file (1024-byte header per channel, then whole traces)"
    raw = read_bytes(path, lambda p, problem: DztFormatError(p, problem, expected=form))
    header = parse_header(raw[:MIN_HEADER_SIZE], path)
    if not 0 <= channel < header.n_channels:
        raise ValueError(f"{path}: channel {channel} requested; expected 0..{header.n_channels - 1} (rh_nchan)")
    if not 0 <= header_words < header.samples_per_trace:
        raise ValueError(f"header_words: {header_words}; expected 0..{header.samples_per_trace - 1}")
    for k in range(1, header.n_channels):  # every channel has its own header block, tag first
        (tag,) = struct.unpack_from("<H", raw, k * MIN_HEADER_SIZE) if len(raw) >= (k + 1) * MIN_HEADER_SIZE else (None,)
        if tag is None or not _tag_ok(tag):
            found = "absent" if tag is None else f"0x{tag:04X}"
            raise DztFormatError(path, f"header block of channel {k} (byte {k * MIN_HEADER_SIZE}) has rh_tag {found}",
                                 field="rh_nchan", expected=f"rh_nchan={header.n_channels} header blocks, each "
                                 "starting with a DZT tag")
    data = len(raw) - header.data_offset
    scan_bytes = header.trace_bytes * header.n_channels
    if data <= 0:
        raise DztFormatError(path, f"no trace data after the header (rh_data gives offset {header.data_offset}, "
                             f"file has {len(raw)} bytes)", field="rh_data",
                             expected=f"at least one trace of {scan_bytes} bytes")
    if data % scan_bytes:
        raise DztFormatError(
            path, f"data section has {data} bytes, not a multiple of the trace size {scan_bytes} "
            f"(rh_nsamp={header.samples_per_trace} x rh_bits/8={header.bits_per_sample // 8} x "
            f"rh_nchan={header.n_channels})", field="rh_nsamp", expected="whole traces (truncated file?)")
    bits = header.bits_per_sample
    dtype = {8: "<u1", 16: "<u2", 32: "<i4"}[bits]
    words = np.frombuffer(raw, dtype=dtype, offset=header.data_offset)
    words = words.reshape(-1, header.n_channels, header.samples_per_trace)[:, channel, :]
    midpoint = 2.0 ** (bits - 1) if bits < 32 else 0.0
    traces = words.astype(np.float32) - np.float32(midpoint)
    traces[:, :header_words] = 0.0
    return DztLine(
        path=path, header=header, channel=channel, traces=traces,
        scan_words=words[:, :header_words].copy(), sample_interval_ns=header.sample_interval_ns,
    )
