"""Bad GROUNDED input gets a GroundedFormatError naming file, line/field and expected form
(ARCHITECTURE.md, Errors and safety)."""

from __future__ import annotations

import pickle
import shutil

import numpy as np
import pytest

from src.data.grounded import layout
from src.data.grounded.csvio import format_frames, parse_frame
from src.data.grounded.errors import GroundedFormatError
from src.data.grounded.reader import GroundedDataset
from src.data.grounded.writer import GroundedWriter
from tests.helpers.grounded import build_dataset, make_info


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    root = tmp_path_factory.mktemp("grounded_err")
    return root, build_dataset(root, n_frames=40)


@pytest.fixture
def ds_root(pristine, tmp_path):
    dst = tmp_path / "ds"
    shutil.copytree(pristine[0], dst)
    return dst


def run1(root):
    return root / "runs" / "run_0001"


def frame_file(root, fid=1003, kind="gmr"):
    return run1(root) / "lgpr" / "frames" / f"{fid}.{kind}"


def edit_line(path, line_no, fn):
    lines = path.read_text().splitlines()
    lines[line_no - 1] = fn(lines[line_no - 1])
    path.write_text("\n".join(lines) + "\n")


def read_frame(root, fid=1003):
    return GroundedDataset(root).run(1).lgpr_frame(fid)


# ---- frame files -------------------------------------------------------------------------------
def test_truncated_frame(ds_root):
    p = frame_file(ds_root)
    p.write_bytes(p.read_bytes()[:-300])
    with pytest.raises(GroundedFormatError, match="truncated") as e:
        read_frame(ds_root)
    assert e.value.file == str(p) and "4059" in str(e.value)


def test_non_numeric_frame_value(ds_root):
    p = frame_file(ds_root)
    edit_line(p, 3, lambda s: ",".join(["1"] * 4 + ["abc"] + s.split(",")[5:]))
    with pytest.raises(GroundedFormatError, match="'abc' is not an integer") as e:
        read_frame(ds_root)
    assert (e.value.file, e.value.line, e.value.field) == (str(p), 3, "column 5")


def test_float_in_frame(ds_root):
    p = frame_file(ds_root, kind="gpr")
    edit_line(p, 11, lambda s: "1.5," + s.split(",", 1)[1])
    with pytest.raises(GroundedFormatError, match="'1.5' is not an integer") as e:
        GroundedDataset(ds_root).run(1).lgpr_frame(1003, "raw")
    assert e.value.line == 11


def test_value_outside_int8(ds_root):
    p = frame_file(ds_root)
    edit_line(p, 2, lambda s: ",".join(s.split(",")[:9] + ["200"] + s.split(",")[10:]))
    with pytest.raises(GroundedFormatError, match="200 is outside int8") as e:
        read_frame(ds_root)
    assert (e.value.line, e.value.field) == (2, "column 10") and "[-128, 127]" in str(e.value)


@pytest.mark.parametrize("shape", [(12, 369), (11, 370), (1, 4059)])
def test_wrong_frame_shape(shape):
    text = "\n".join(",".join(["0"] * shape[1]) for _ in range(shape[0])).encode()
    with pytest.raises(GroundedFormatError, match="11 lines x 369"):
        parse_frame(text, "x.gmr")


def test_ragged_frame_lines_with_right_total():
    rows = [["1"] * 369 for _ in range(11)]
    rows[0].append("1")
    rows[1].pop()
    with pytest.raises(GroundedFormatError, match="370 values") as e:
        parse_frame("\n".join(",".join(r) for r in rows).encode(), "x.gmr")
    assert e.value.line == 1


def test_missing_frame_file(ds_root):
    frame_file(ds_root).unlink()
    with pytest.raises(GroundedFormatError, match="frame file is missing"):
        read_frame(ds_root)


def test_writer_rejects_bad_frame_arrays(tmp_path):
    with pytest.raises(GroundedFormatError, match=r"\(N, 11, 369\) int8"):
        format_frames(np.zeros((2, 11, 368), np.int8))
    with pytest.raises(GroundedFormatError, match=r"\[-128, 127\]"):
        format_frames(np.full((1, 11, 369), 300, np.int16))
    with pytest.raises(GroundedFormatError, match="dtype float"):
        format_frames(np.zeros((1, 11, 369)))


# ---- run directory and index files -------------------------------------------------------------
def test_missing_sensor_directory(ds_root):
    shutil.rmtree(run1(ds_root) / "odom")
    with pytest.raises(GroundedFormatError, match=r"run 1: sensor 'odom'") as e:
        GroundedDataset(ds_root).run(1)
    assert e.value.file == str(run1(ds_root) / "odom") and e.value.field == "sensors"


@pytest.mark.parametrize("rel,line,edit,problem", [
    ("lgpr/frames.csv", 5, lambda s: ",".join([s.split(",")[0], "1.0"] + s.split(",")[2:]), "decreasing timestamp"),
    ("gps/gps.csv", 4, None, "duplicate timestamp"),
    ("gps/gps.csv", 10, lambda s: "1.0," + s.split(",", 1)[1], "decreasing timestamp"),
])
def test_non_monotonic_timestamps(ds_root, rel, line, edit, problem):
    p = run1(ds_root) / rel
    lines = p.read_text().splitlines()
    if edit is None:  # duplicate: copy the previous row's timestamp
        head, rest = lines[line - 1].split(",", 1)
        lines[line - 1] = lines[line - 2].split(",", 1)[0] + "," + rest
    else:
        lines[line - 1] = edit(lines[line - 1])
    p.write_text("\n".join(lines) + "\n")
    r = GroundedDataset(ds_root).run(1)
    with pytest.raises(GroundedFormatError, match=problem) as e:
        r.lgpr_index() if rel.startswith("lgpr") else r.gps()
    assert (e.value.file, e.value.line, e.value.field) == (str(p), line, "timestamp")


def test_duplicate_frame_id(ds_root):
    p = run1(ds_root) / "lgpr" / "frames.csv"
    edit_line(p, 6, lambda s: "1003," + s.split(",", 1)[1])
    with pytest.raises(GroundedFormatError, match="duplicate frame_id 1003") as e:
        GroundedDataset(ds_root).run(1).lgpr_index()
    assert e.value.line == 6


def test_nan_gps_row(ds_root):
    p = run1(ds_root) / "gps" / "gps.csv"
    edit_line(p, 8, lambda s: ",".join(s.split(",")[:4] + ["nan"] + s.split(",")[5:]))
    with pytest.raises(GroundedFormatError, match="NaN") as e:
        GroundedDataset(ds_root).run(1).gps()
    assert (e.value.line, e.value.field) == (8, "utm_x")


def test_non_numeric_and_ragged_gps_rows(ds_root):
    p = run1(ds_root) / "gps" / "gps.csv"
    edit_line(p, 3, lambda s: s.replace(",", ",x", 1))
    with pytest.raises(GroundedFormatError, match="not a number") as e:
        GroundedDataset(ds_root).run(1).gps()
    assert (e.value.line, e.value.field) == (3, "longitude")
    edit_line(p, 3, lambda s: s.replace(",x", ",") + ",7")
    with pytest.raises(GroundedFormatError, match="row has 18 values") as e:
        GroundedDataset(ds_root).run(1).gps()
    assert e.value.line == 3


def test_gps_header_missing_column(ds_root):
    p = run1(ds_root) / "gps" / "gps.csv"
    edit_line(p, 1, lambda s: s.replace("utm_x", "easting"))
    with pytest.raises(GroundedFormatError, match="lacks \\['utm_x'\\]"):
        GroundedDataset(ds_root).run(1).gps()


def test_frames_outside_gps_span(ds_root):
    p = run1(ds_root) / "gps" / "gps.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:1] + lines[70:]) + "\n")  # GPS now starts after the first frames
    r = GroundedDataset(ds_root).run(1)
    with pytest.raises(GroundedFormatError, match="outside the GPS span") as e:
        r.ground_truth()
    assert e.value.field == "timestamp" and e.value.line == 2
    gt = r.ground_truth(outside="flag")
    inside = gt["in_span"] == 1.0
    assert 0 < inside.sum() < len(gt) and np.isnan(gt["x"][~inside]).all() and np.isfinite(gt["x"][inside]).all()


# ---- runs.csv ----------------------------------------------------------------------------------
@pytest.mark.parametrize("field,bad", [("weather", "fog"), ("lane", "middle"), ("road_type", "gravel"),
                                       ("direction", "2")])
def test_unknown_value_in_runs_csv(ds_root, field, bad):
    p = ds_root / "runs.csv"
    pos = layout.RUNS_COLUMNS.index(field)
    edit_line(p, 3, lambda s: ",".join(s.split(",")[:pos] + [bad] + s.split(",")[pos + 1:]))
    with pytest.raises(GroundedFormatError, match=f"'{bad}'|{bad}") as e:
        GroundedDataset(ds_root)
    assert (e.value.file, e.value.line, e.value.field) == (str(p), 3, field)
    assert "one of" in str(e.value)


def test_runs_csv_bad_number_and_missing_file(ds_root):
    p = ds_root / "runs.csv"
    edit_line(p, 2, lambda s: s.replace(",7,", ",seven,", 1).replace(",8,", ",eight,", 1))
    with pytest.raises(GroundedFormatError, match="an integer") as e:
        GroundedDataset(ds_root)
    assert e.value.field == "route_id"
    p.unlink()
    with pytest.raises(GroundedFormatError, match="runs.csv is missing"):
        GroundedDataset(ds_root)


def test_runs_csv_duplicate_run(ds_root):
    p = ds_root / "runs.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines + [lines[1]]) + "\n")
    with pytest.raises(GroundedFormatError, match="repeats line 2") as e:
        GroundedDataset(ds_root)
    assert e.value.line == 4


# ---- writer ------------------------------------------------------------------------------------
def test_writer_validates_streams(tmp_path):
    w = GroundedWriter(tmp_path)
    gps = np.zeros((3, 17))
    gps[:, 0] = [1.0, 2.0, 3.0]
    gps[:, 10] = 1.0
    with pytest.raises(ValueError, match="NaN"):
        with w.open_run(make_info(1, sensors=("lgpr", "gps", "odom"))) as run:
            bad = gps.copy()
            bad[1, 4] = np.nan
            run.write_gps(bad)
    with pytest.raises(ValueError, match="strictly increasing"):
        with w.open_run(make_info(1, sensors=("lgpr", "gps", "odom"))) as run:
            run.write_gps(gps)
            run.write_gps(gps)  # second chunk starts before the first ended
    with pytest.raises(ValueError, match="'camera' is not in info.sensors"):
        with w.open_run(make_info(1, sensors=("lgpr", "gps", "odom"))) as run:
            run.write_camera(0, 1.0, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(GroundedFormatError, match=r"lists sensors \['lgpr', 'odom'\] but no data"):
        with w.open_run(make_info(1, sensors=("lgpr", "gps", "odom"))) as run:
            run.write_gps(gps)
    with pytest.raises(ValueError, match="weather"):
        w.open_run(make_info(1, weather="fog"))
    assert list((tmp_path / "runs").iterdir()) == []  # nothing published, no partial directories


def test_error_pickles():
    e = GroundedFormatError("a.csv", "bad", expected="good", line=3, field="x")
    e2 = pickle.loads(pickle.dumps(e))
    assert str(e2) == str(e) == "a.csv:3 field 'x': bad; expected good" and e2.line == 3
