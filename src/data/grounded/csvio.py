"""Fast CSV I/O for GROUNDED: numeric tables and LGPR frame files (thesis 6.4.2).

Two jobs, both on the hot path of writing a synthetic dataset and packing a real one:

- ``Table``: a float64 array with column names (no pandas), read from and written to the
  sensor CSVs (gps.csv, encoder.csv, ...). Files may have the documented header or none.
- LGPR frames: 11 lines (channels) of 369 comma-separated int8 values. Formatting uses a
  lookup table of the 256 int8 strings (with ',' or '\\n' appended) gathered and compacted in
  numpy; parsing uses one ``np.fromstring`` call per file. Anything the fast path rejects is
  re-scanned slowly only to name the offending line and column.

Floats are written with ``repr`` (shortest round-trip form), so write -> read is exact.

Every file is read through ``read_file_bytes`` / ``decode_text``: a missing file, a directory
in its place, an unreadable file or bytes that are not UTF-8 raise GroundedFormatError naming the
file (and line), never a bare OSError / UnicodeDecodeError (ARCHITECTURE.md "Errors and safety").
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from src.data.grounded import layout
from src.data.grounded.errors import GroundedFormatError
from src.utils.files import read_bytes

FRAME_VALUES = layout.NUM_CHANNELS * layout.NUM_DEPTH_BINS
FRAME_FORM = (f"{layout.NUM_CHANNELS} lines x {layout.NUM_DEPTH_BINS} comma-separated integers in [-128, 127] "
              f"(or {layout.NUM_DEPTH_BINS} x {layout.NUM_CHANNELS})")


# ---- reading files ---------------------------------------------------------------------------
def read_file_bytes(path: Path | str, expected: str, missing: str = "file is missing") -> bytes:
    """The bytes of ``path``; a missing, unreadable or non-regular file is a GroundedFormatError."""
    return read_bytes(path, lambda p, problem: GroundedFormatError(p, problem, expected=expected), missing)


def decode_text(data: bytes, path, expected: str) -> str:
    """UTF-8 text of ``data`` (a byte-order mark is dropped); other bytes are a GroundedFormatError
    naming the line."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise GroundedFormatError(path, f"byte 0x{data[e.start]:02X} at offset {e.start} is not UTF-8 text",
                                  line=line, expected=expected) from None


def read_text_file(path: Path | str, expected: str, missing: str = "file is missing") -> str:
    """``decode_text(read_file_bytes(path))``."""
    return decode_text(read_file_bytes(path, expected, missing), path, expected)


# ---- Table -------------------------------------------------------------------------------------
class Table:
    """Named columns over one (N, C) float64 array.

    ``t["utm_x"]`` is a column (a view), ``t[rows]`` (int, int array, slice or bool mask) a new Table,
    ``t.array`` the (N, C) array, ``len(t)`` the row count. ``source`` and ``line0`` (the 1-based
    file line of row 0) let validation errors point at the file line.
    """

    __slots__ = ("columns", "array", "source", "line0", "_pos")

    def __init__(self, columns: Sequence[str], array, source: str | None = None, line0: int = 1):
        columns = tuple(str(c) for c in columns)
        arr = np.asarray(array, dtype=np.float64)
        if arr.ndim == 1 and len(columns) == 1:
            arr = arr[:, None]
        if arr.size == 0:
            arr = arr.reshape(0, len(columns))
        if arr.ndim != 2 or arr.shape[1] != len(columns):
            raise ValueError(f"Table: array shape {arr.shape} does not match {len(columns)} columns {columns}")
        if len(set(columns)) != len(columns):
            raise ValueError(f"Table: duplicate column names in {columns}")
        self.columns = columns
        self.array = arr
        self.source = source
        self.line0 = line0
        self._pos = {c: i for i, c in enumerate(columns)}

    def __len__(self) -> int:
        return self.array.shape[0]

    def __contains__(self, name) -> bool:
        return name in self._pos

    def __iter__(self):
        return iter(self.columns)  # like a dict: iterate names, ``in`` tests names

    def __getitem__(self, key):
        if isinstance(key, str):
            try:
                return self.array[:, self._pos[key]]
            except KeyError:
                raise KeyError(f"no column {key!r}; columns are {self.columns}") from None
        if isinstance(key, (int, np.integer)):
            return Table(self.columns, self.array[key][None, :], self.source, self.line0 + int(key) % max(len(self), 1))
        return Table(self.columns, self.array[key], self.source, self.line0)

    def select(self, names: Iterable[str]) -> "Table":
        names = tuple(names)
        return Table(names, np.stack([self[n] for n in names], axis=1) if names else np.empty((len(self), 0)),
                     self.source, self.line0)

    def to_dict(self) -> dict[str, np.ndarray]:
        return {c: self.array[:, i] for i, c in enumerate(self.columns)}

    def equals(self, other: "Table") -> bool:
        return (self.columns == other.columns and self.array.shape == other.array.shape
                and bool(np.array_equal(self.array, other.array, equal_nan=True)))

    def __repr__(self) -> str:
        return f"Table({len(self)} rows, columns={self.columns}, source={self.source!r})"


def _is_number(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def _split_first_line(text: bytes, path=None, expected: str = "a CSV header") -> tuple[list[str], bytes]:
    nl = text.find(b"\n")
    first, rest = (text, b"") if nl < 0 else (text[:nl], text[nl + 1:])
    tokens = [t.strip().strip('"').strip("'") for t in decode_text(first, path, expected).split(",")]
    return tokens, rest


def read_table(path: Path | str, columns: Sequence[str], optional: Sequence[str] = ()) -> Table:
    """Read a numeric CSV with documented ``columns`` (+ all of ``optional``, when present).

    With a header, columns are matched by name (any order; extra columns are kept after the
    documented ones). Without one (first row numeric), the count must be ``len(columns)`` or
    ``len(columns) + len(optional)`` and the documented order is assumed.
    """
    path = Path(path)
    form = f"a CSV with columns {tuple(columns)}"
    raw = read_file_bytes(path, form)
    text = raw.removeprefix(b"\xef\xbb\xbf").strip()  # drop a UTF-8 byte-order mark
    if not text:
        raise GroundedFormatError(path, "file is empty", expected=form)
    tokens, rest = _split_first_line(text, path, form)
    if all(_is_number(t) for t in tokens):
        body, line0 = text, 1
        n = len(tokens)
        if n == len(columns):
            names, order = tuple(columns), None
        elif optional and n == len(columns) + len(optional):
            names, order = tuple(columns) + tuple(optional), None
        else:
            forms = [str(len(columns))] + ([str(len(columns) + len(optional))] if optional else [])
            raise GroundedFormatError(path, f"header-less file has {n} columns", line=1,
                                      expected=f"{' or '.join(forms)} columns {tuple(columns) + tuple(optional)}")
    else:
        if b"\n" not in raw:
            # a header with no line end is a file cut inside its first line (its last name may be cut short)
            raise GroundedFormatError(path, f"ends inside its header line {tuple(tokens)} (no line end)", line=1,
                                      expected=f"a header line ending in a newline, then rows; {form}")
        body, line0 = rest.strip(b"\r\n"), 2
        missing = [c for c in columns if c not in tokens]
        if missing:
            raise GroundedFormatError(path, f"header {tuple(tokens)} lacks {missing}", line=1,
                                      expected=f"columns {tuple(columns)}")
        if len(set(tokens)) != len(tokens):
            raise GroundedFormatError(path, f"duplicate names in header {tuple(tokens)}", line=1)
        present_opt = [c for c in optional if c in tokens]
        if present_opt and len(present_opt) != len(optional):
            absent = [c for c in optional if c not in tokens]
            raise GroundedFormatError(path, f"header has {present_opt} but lacks {absent}", line=1,
                                      field=absent[0], expected=f"all of {tuple(optional)} or none of them")
        extras = [c for c in tokens if c not in columns and c not in optional]
        names = tuple(columns) + tuple(present_opt) + tuple(extras)
        order = [tokens.index(c) for c in names]
        n = len(tokens)
    array = parse_numeric(body, n, path, line0, names if order is None else tuple(tokens))
    if order is not None:
        array = array[:, order]
    return Table(names, array, str(path), line0)


def parse_numeric(body: bytes, ncols: int, path, line0: int = 1, names: Sequence[str] | None = None) -> np.ndarray:
    """Parse comma-separated numeric rows into an (N, ncols) float64 array (fast path + diagnosis)."""
    if not body:
        return np.empty((0, ncols))
    nrows = body.count(b"\n") + 1
    try:
        vals = np.fromstring(body.replace(b"\n", b","), dtype=np.float64, sep=",")
    except ValueError:
        vals = None
    if vals is not None and vals.size == nrows * ncols and _rows_have_width(body, ncols):
        return vals.reshape(nrows, ncols)
    _diagnose_rows(body, ncols, path, line0, names, float)
    raise GroundedFormatError(path, "could not parse numeric rows", expected=f"{ncols} comma-separated numbers per row")


def _rows_have_width(body: bytes, ncols: int) -> bool:
    # An equal total count can hide ragged rows that compensate; count separators per row.
    b = np.frombuffer(body, dtype=np.uint8)
    commas = np.cumsum(b == ord(","))
    ends = np.append(np.flatnonzero(b == ord("\n")), b.size - 1)
    per_row = np.diff(np.concatenate(([0], commas[ends])))
    return bool(np.all(per_row == ncols - 1))


def _diagnose_rows(body: bytes, ncols: int, path, line0: int, names, convert, allowed: str = "numbers") -> None:
    """Slow scan that raises a GroundedFormatError at the first malformed line/value."""
    try:
        body.decode("utf-8")
    except UnicodeDecodeError as e:
        raise GroundedFormatError(path, f"byte 0x{body[e.start]:02X} is not UTF-8 text",
                                  line=line0 + body[:e.start].count(b"\n"),
                                  expected=f"{ncols} comma-separated {allowed} per row") from None
    for i, raw in enumerate(body.split(b"\n")):
        line = raw.decode("utf-8", "replace").strip()
        fields = line.split(",")
        if line == "" or len(fields) != ncols:
            raise GroundedFormatError(path, f"row has {0 if line == '' else len(fields)} values", line=line0 + i,
                                      expected=f"{ncols} comma-separated {allowed}")
        for j, tok in enumerate(fields):
            try:
                convert(tok.strip())
            except ValueError:
                field = names[j] if names is not None and j < len(names) else f"column {j + 1}"
                raise GroundedFormatError(path, f"value {tok.strip()!r} is not a number", line=line0 + i,
                                          field=field, expected=allowed) from None


def format_table(columns: Sequence[str], array, integer_columns: Iterable[str] = ()) -> bytes:
    """CSV bytes with a header row; integer columns as ints, floats in shortest round-trip form."""
    arr = np.asarray(array, dtype=np.float64)
    columns = tuple(columns)
    if arr.ndim != 2 or arr.shape[1] != len(columns):
        raise ValueError(f"array of shape {arr.shape} does not match columns {columns}")
    ints = set(integer_columns)
    fmt = ",".join("%d" if c in ints else "%r" for c in columns)
    lines = [",".join(columns)]
    lines.extend(fmt % tuple(row) for row in arr.tolist())
    return ("\n".join(lines) + "\n").encode()


# ---- LGPR frames -------------------------------------------------------------------------------
def _frame_lut():
    # Tokens 0..255: "v," for int8 v = index - 128; tokens 256..511: "v\n" (end of a channel line).
    # Each token is packed into one little-endian uint64 whose unused bytes are 0, so gathering
    # uint64s and dropping zero bytes concatenates the tokens.
    tokens = [f"{v},".encode() for v in range(-128, 128)] + [f"{v}\n".encode() for v in range(-128, 128)]
    packed = np.zeros((512, 8), dtype=np.uint8)
    for i, tok in enumerate(tokens):
        packed[i, :len(tok)] = np.frombuffer(tok, dtype=np.uint8)
    return packed.view(np.uint64).ravel()


_FRAME_LUT = _frame_lut()
_FORMAT_BATCH = 8  # frames per gather; small batches stay in cache (measured fastest)


def check_frames(frames) -> np.ndarray:
    """Validate an (N, 11, 369) integer array (or one (11, 369) frame) and return it as int8."""
    arr = np.asarray(frames)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != layout.FRAME_SHAPE:
        raise GroundedFormatError(None, f"frame array has shape {arr.shape}",
                                  expected=f"(N, {layout.NUM_CHANNELS}, {layout.NUM_DEPTH_BINS}) int8")
    if arr.dtype != np.int8:
        if not np.issubdtype(arr.dtype, np.integer):
            raise GroundedFormatError(None, f"frame array has dtype {arr.dtype}", expected="int8 values")
        if arr.size and (arr.min() < -128 or arr.max() > 127):
            raise GroundedFormatError(None, f"frame values span [{arr.min()}, {arr.max()}]",
                                      expected="int8 values in [-128, 127]")
        arr = arr.astype(np.int8)
    return arr


def format_frames(frames) -> list[bytes]:
    """(N, 11, 369) int8 -> N CSV byte strings, one line per channel."""
    arr = check_frames(frames)
    out: list[bytes] = []
    n_total = arr.shape[0]
    for s in range(0, n_total, _FORMAT_BATCH):
        block = arr[s:s + _FORMAT_BATCH]
        n = block.shape[0]
        idx = block.reshape(n, -1).astype(np.intp) + 128
        idx.reshape(n, layout.NUM_CHANNELS, layout.NUM_DEPTH_BINS)[:, :, -1] += 256
        raw = _FRAME_LUT[idx].view(np.uint8).reshape(n, -1)
        keep = raw != 0
        buf = raw[keep].tobytes()
        ends = np.cumsum(np.count_nonzero(keep, axis=1)).tolist()
        starts = [0] + ends[:-1]
        out.extend(buf[a:b] for a, b in zip(starts, ends))
    return out


def write_lgpr_frames(paths: Sequence[Path | str], frames) -> None:
    """Write frames[i] to paths[i] (plain writes: the caller makes the enclosing run atomic)."""
    blobs = format_frames(frames)
    if len(blobs) != len(paths):
        raise ValueError(f"{len(paths)} paths for {len(blobs)} frames")
    for p, b in zip(paths, blobs):
        with open(p, "wb") as fh:
            fh.write(b)


def parse_frame(data: bytes, path=None) -> np.ndarray:
    """Parse one frame file's bytes into a (11, 369) int8 array (accepts the 369 x 11 layout)."""
    text = data.strip()
    if not text:
        raise GroundedFormatError(path, "frame file is empty", expected=FRAME_FORM)
    try:
        vals = np.fromstring(text.replace(b"\n", b","), dtype=np.int64, sep=",")
    except ValueError:
        vals = None
    if vals is None or vals.size != FRAME_VALUES:
        _diagnose_frame(text, path)
    lines = text.split(b"\n")
    nlines = len(lines)
    if nlines == layout.NUM_CHANNELS:
        width, transpose = layout.NUM_DEPTH_BINS, False
    elif nlines == layout.NUM_DEPTH_BINS:
        width, transpose = layout.NUM_CHANNELS, True
    else:
        raise GroundedFormatError(path, f"frame has {nlines} lines of {FRAME_VALUES} values in total",
                                  expected=FRAME_FORM)
    for i, line in enumerate(lines):
        if line.count(b",") != width - 1:
            raise GroundedFormatError(path, f"line has {line.count(b',') + 1} values", line=i + 1,
                                      expected=f"{width} values per line ({FRAME_FORM})")
    lo, hi = vals.min(), vals.max()
    if lo < -128 or hi > 127:
        k = int(np.flatnonzero((vals < -128) | (vals > 127))[0])
        line, col = divmod(k, width)
        raise GroundedFormatError(path, f"value {vals[k]} is outside int8", line=line + 1,
                                  field=f"column {col + 1}", expected="integers in [-128, 127]")
    frame = vals.astype(np.int8)
    if transpose:
        return np.ascontiguousarray(frame.reshape(layout.NUM_DEPTH_BINS, layout.NUM_CHANNELS).T)
    return frame.reshape(layout.FRAME_SHAPE)


def _diagnose_frame(text: bytes, path) -> None:
    decode_text(text, path, FRAME_FORM)
    total = 0
    text = text.rstrip(b", \t\r\n")  # a file cut mid-line ends in a separator: report it as truncated
    for i, raw in enumerate(text.split(b"\n")):
        line = raw.decode("utf-8", "replace").strip()
        for j, tok in enumerate(line.split(",")):
            tok = tok.strip()
            try:
                int(tok)
            except ValueError:
                problem = "empty value" if tok == "" else f"value {tok!r} is not an integer"
                raise GroundedFormatError(path, problem, line=i + 1, field=f"column {j + 1}",
                                          expected="integers in [-128, 127]") from None
            total += 1
    if total < FRAME_VALUES:
        raise GroundedFormatError(path, f"truncated frame: {total} values", expected=f"{FRAME_VALUES} values, {FRAME_FORM}")
    raise GroundedFormatError(path, f"frame has {total} values", expected=f"{FRAME_VALUES} values, {FRAME_FORM}")


def read_lgpr_frame(path: Path | str) -> np.ndarray:
    data = read_file_bytes(path, f"one file per frame listed in frames.csv: {FRAME_FORM}", missing="frame file is missing")
    return parse_frame(data, path)
