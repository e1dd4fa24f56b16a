"""Fault cases of the GROUNDED runs.csv reader (thesis 6.4, Table 6.2; ARCHITECTURE.md "Errors and safety").

Each case copies a small dataset written by ``tests.helpers.grounded.build_dataset`` (two runs),
damages runs.csv and opens it with ``GroundedDataset``: impossible lengths, durations, dates and
ids, undecodable bytes, a directory in its place, broken CSV. Also the shared fixture helpers of
the GROUNDED case modules (``dataset_copy``, ``edit_field``) and the fuzz targets.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from src.data.grounded import layout
from src.data.grounded.reader import GroundedDataset
from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case

COMPONENT = "grounded_runs_csv"
N_FRAMES = 24  # the helper's second run writes 20 frames
_PRISTINE: dict = {}


# ---- shared fixture helpers (also used by cases_grounded_sensors, cases_calibration) -----------
def pristine_root() -> Path:
    """A dataset written once per process by the real writer (two runs, every sensor in run 1)."""
    if "root" not in _PRISTINE:
        from tests.helpers.grounded import build_dataset

        tmp = tempfile.TemporaryDirectory(prefix="grounded-pristine-")
        root = Path(tmp.name) / "ds"
        build_dataset(root, n_frames=N_FRAMES)
        _PRISTINE.update(tmp=tmp, root=root)
    return _PRISTINE["root"]


def dataset_copy(tmp: Path) -> Path:
    dst = Path(tmp) / "ds"
    shutil.copytree(pristine_root(), dst)
    return dst


def run1(root: Path) -> Path:
    return layout.run_path(root, 1)


def edit_field(path: Path, line: int, column: str | int, value: str) -> None:
    """Set one comma-separated value (by header name or 0-based index) on a 1-based line."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    pos = header.index(column) if isinstance(column, str) else column
    cells = lines[line - 1].split(",")
    cells[pos] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def replace_with_directory(path: Path) -> None:
    path.unlink()
    path.mkdir()


def insert_bytes(path: Path, at: int, data: bytes = b"\xff\xfe\x9c") -> None:
    raw = path.read_bytes()
    path.write_bytes(raw[:at] + data + raw[at:])


# ---- runs.csv cases ----------------------------------------------------------------------------
def _runs_csv(root: Path) -> Path:
    return root / layout.RUNS_CSV


def _open(tmp: Path, edit) -> GroundedDataset:
    root = dataset_copy(tmp)
    edit(_runs_csv(root))
    return GroundedDataset(root)


def _field_case(name, field, value, finding="", line=2):
    # runs.csv's sensors column is quoted ("lgpr,gps,odom"): edit by position before it.
    def edit(p: Path):
        lines = p.read_text().splitlines()
        pos = layout.RUNS_COLUMNS.index(field)
        cells = lines[line - 1].split(",")
        cells[pos] = value
        lines[line - 1] = ",".join(cells)
        p.write_text("\n".join(lines) + "\n")
    return Case(COMPONENT, name, lambda tmp: _open(tmp, edit), mentions=("runs.csv", field), finding=finding)


def _text_case(name, text: bytes | str, mentions=("runs.csv",), finding=""):
    def edit(p: Path):
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return Case(COMPONENT, name, lambda tmp: _open(tmp, edit), mentions=mentions, finding=finding)


HEADER = ",".join(layout.RUNS_COLUMNS)
ROW = '1,2021-02-03,rural,7,clear,1,right,0.04,4.0,"lgpr,gps,odom,camera,lidar"'


def _unquoted_sensors(tmp: Path):
    ds = _open(tmp, lambda p: p.write_text(HEADER + "\n" + ROW.replace('"', "") + "\n"))
    return ds.runs


def _run_dir_missing(tmp: Path):
    root = dataset_copy(tmp)
    shutil.rmtree(run1(root))
    return GroundedDataset(root).run(1)


def cases() -> list[Case]:
    out = [
        _field_case("length_nan", "length", "nan", "runs.csv with length NaN"),
        _field_case("length_negative", "length", "-5", "runs.csv with length -5"),
        _field_case("length_zero", "length", "0"),
        _field_case("length_inf", "length", "inf"),
        _field_case("length_1e300", "length", "1e300"),
        _field_case("duration_inf", "duration", "inf", "runs.csv with duration inf"),
        _field_case("duration_negative", "duration", "-4.0"),
        _field_case("duration_nan", "duration", "NaN"),
        _field_case("date_garbage", "date", "yesterday", "runs.csv with a garbage date"),
        _field_case("date_feb_30", "date", "2021-02-30"),
        _field_case("date_empty", "date", ""),
        _field_case("date_year_999", "date", "0999-01-01"),
        _field_case("run_id_negative", "run_id", "-1"),
        _field_case("run_id_1e20", "run_id", "1e20"),
        _field_case("run_id_inf", "run_id", "inf"),
        _field_case("run_id_fraction", "run_id", "1.5"),
        _field_case("route_id_nan", "route_id", "nan"),
        _field_case("direction_zero", "direction", "0"),
        _field_case("weather_unknown", "weather", "fog"),
        _field_case("lane_unknown", "lane", "middle"),
        _text_case("sensors_unknown", HEADER + "\n" + ROW.replace("lidar", "radar") + "\n", ("runs.csv", "sensors")),
        _text_case("sensors_lack_required", HEADER + '\n1,2021-02-03,rural,7,clear,1,right,0.04,4.0,"lgpr,gps"\n',
                   ("runs.csv", "sensors")),
        Case(COMPONENT, "non_utf8_bytes", lambda tmp: _open(tmp, lambda p: insert_bytes(p, 40)),
             mentions=("runs.csv", "UTF-8"), finding="non-UTF8 bytes raise UnicodeDecodeError from runs.csv"),
        Case(COMPONENT, "directory_in_place", lambda tmp: _open(tmp, replace_with_directory),
             mentions=("runs.csv", "directory"), finding="a directory in place of runs.csv raises IsADirectoryError"),
        _text_case("empty_file", b"", ("runs.csv", "empty")),
        _text_case("header_lacks_column", HEADER.replace(",lane", "") + "\n" + ROW + "\n", ("runs.csv", "lane")),
        _text_case("short_row", HEADER + "\n" + ROW.replace(",4.0,", ",") + "\n", ("runs.csv", "9 values")),
        _text_case("headerless_inf_first_cell", "inf" + ROW[1:] + "\n", ("runs.csv",)),
        _text_case("field_over_csv_limit", HEADER + '\n1,"' + "x" * 200_000 + '",rural\n', ("runs.csv",)),
        _text_case("nul_in_date", HEADER + "\n" + ROW.replace("2021-02-03", "2021-02\x00-03") + "\n", ("runs.csv", "date")),
        _text_case("duplicate_run_id", HEADER + "\n" + ROW + "\n" + ROW + "\n", ("runs.csv", "run_id")),
        Case(COMPONENT, "run_directory_missing", _run_dir_missing, mentions=("run_0001", "run_id")),
        Case(COMPONENT, "unquoted_sensors_variant", _unquoted_sensors, expect="safe",
             check=lambda runs: runs[0].sensors == layout.SENSORS and runs[0].length == 0.04),
    ]
    out += fuzz_cases(COMPONENT, "runs_csv", fuzz_build, fuzz_read, fuzz_check, seed=2106, n_flips=4, n_truncations=2)
    return out


# ---- fuzz target: runs.csv -----------------------------------------------------------------------
def fuzz_build(tmp: Path) -> Path:
    return _runs_csv(dataset_copy(tmp))


def fuzz_read(path: Path):
    """(runs, number of non-blank data lines in the file): CSV has no row count, so a file cut on a
    line boundary is a valid shorter file; a reader must still return every row the file holds."""
    infos = GroundedDataset(path.parent).runs
    lines = [ln for ln in path.read_bytes().splitlines() if ln.strip()]
    return infos, len(lines) - 1


def fuzz_check(result, reference) -> None:
    infos, n_lines = result
    assert len(infos) == n_lines, f"{len(infos)} runs from {n_lines} data lines"
    for info in infos:
        assert info.problem() is None, info.problem()
