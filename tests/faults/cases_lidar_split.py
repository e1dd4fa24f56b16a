"""Fault cases of the lidar world's split file reader (``read_split`` in src.learning.road_segmentation.dataset).

``split.csv`` (scan,split,kind rows, written by src.sim.lidar.dataset) names the scans of each
split. Bytes that are not UTF-8, a directory, a wrong header, rows with missing or extra fields,
an unknown split, a scan name that is a path, and duplicates must raise a LidarFormatError naming
the file (and the line).

Fuzzed files: "whole" means every name returned is one of the pristine file's names, in the
pristine order, none twice. A cut exactly at a row boundary leaves a valid shorter file that no
CSV reader can tell from a smaller world (the writer's atomic rename is what rules it out), so
a prefix of the reference is accepted; a cut inside a row is caught by its split or field count.
"""

from __future__ import annotations

from pathlib import Path

from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case

C = "lidar_split"
F_BARE = "`split.csv` bare UnicodeDecodeError / IsADirectoryError"
GOOD = "scan,split,kind\n" + "".join(f"{i:06d},{s},rural\n" for i, s in enumerate(["train"] * 6 + ["val"] * 2 + ["test"] * 2))
TIMEOUT_S = 60   # the first case imports torch (dataset.py is a torch module)


def _read(root: Path, split: str = "train"):
    from src.learning.road_segmentation.dataset import read_split

    return read_split(root, split)


def _with(data, split: str = "train"):
    def run(tmp):
        (tmp / "split.csv").write_bytes(data.encode() if isinstance(data, str) else data)
        return _read(tmp, split)
    return run


def _names_ok(expected):
    def check(names):
        assert names == expected, f"{names} != {expected}"
    return check


def _build(tmp):
    (tmp / "split.csv").write_text(GOOD)
    return tmp / "split.csv"


def _read_all(path: Path):
    return [n for s in ("train", "val", "test") for n in _read(path.parent, s)]


def _subsequence(result, reference) -> None:
    """Module doc: the pristine names, in order, none twice (a shorter prefix allowed)."""
    assert len(set(result)) == len(result), "a name twice"
    it = iter(reference)
    assert all(n in it for n in result), f"{result} is not a subsequence of {reference}"


def cases() -> list[Case]:
    kw = {"timeout_s": TIMEOUT_S}
    out = [
        Case(C, "non_utf8_bytes", _with(GOOD.encode().replace(b"rural", b"r\xffral", 1)), mentions=("split.csv", "UTF-8"),
             finding=F_BARE, **kw),
        Case(C, "utf16_file", _with(GOOD.encode("utf-16")), mentions=("split.csv",), finding=F_BARE, **kw),
        Case(C, "directory_in_place_of_file", lambda tmp: _read((tmp / "split.csv").mkdir() or tmp),
             mentions=("split.csv", "directory"), finding=F_BARE, **kw),
        Case(C, "missing_file", lambda tmp: _read(tmp), mentions=("split.csv", "not found"), finding=F_BARE, **kw),
        Case(C, "empty_file", _with(""), mentions=("split.csv", "header"), finding=F_BARE, **kw),
        Case(C, "header_only", _with("scan,split,kind\n"), mentions=("split.csv", "no scans"), finding=F_BARE, **kw),
        Case(C, "wrong_header", _with("name,set\n000001,train\n"), mentions=("split.csv", "header"), finding=F_BARE, **kw),
        Case(C, "row_missing_split", _with("scan,split,kind\n000001\n"), mentions=("split.csv", "line 2", "fields"),
             finding=F_BARE, **kw),
        Case(C, "row_with_extra_fields", _with("scan,split,kind\n000001,train,rural,000002,val,rural\n"),
             mentions=("split.csv", "line 2", "fields"), finding=F_BARE, **kw),
        Case(C, "unknown_split", _with("scan,split,kind\n000001,trian,rural\n"), mentions=("split.csv", "line 2", "split"),
             finding=F_BARE, **kw),
        Case(C, "scan_name_is_a_path", _with("scan,split,kind\n../../etc/passwd,train,rural\n"),
             mentions=("split.csv", "line 2", "scan"), finding=F_BARE, **kw),
        Case(C, "scan_name_empty", _with("scan,split,kind\n,train,rural\n"), mentions=("split.csv", "line 2", "scan"),
             finding=F_BARE, **kw),
        Case(C, "scan_listed_twice", _with("scan,split,kind\n000001,train,rural\n000001,test,rural\n"),
             mentions=("split.csv", "line 3", "twice"), finding=F_BARE, **kw),
        Case(C, "nul_bytes", _with(GOOD.replace("rural", "ru\0al", 1)), expect="any",
             check=_names_ok([f"{i:06d}" for i in range(6)]), mentions=("split.csv",), finding=F_BARE, **kw),
        Case(C, "good_file_val_split", _with(GOOD, "val"), expect="safe", check=_names_ok(["000006", "000007"]),
             finding="a valid file", **kw),
    ]
    out += fuzz_cases(C, "fuzz_split_csv", _build, _read_all, _subsequence, seed=71, **kw)
    return out
