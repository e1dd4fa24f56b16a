"""No file of the repository names a folder of the machine it was made on (ARCHITECTURE.md, Paths).

Code and configs build paths from the repository root and ``paths.real_data_dir``; results record
them as ``src.utils.paths.display_path`` writes them (relative to the repository, or
``${paths.data_dir}/...`` / ``${paths.real_data_dir}/...``). Every file git tracks or would add
(``git ls-files --cached --others --exclude-standard``) is searched for absolute paths under the
usual machine roots and for this checkout's own absolute path. Markdown may show a user's example
path only where ``ALLOWED`` lists it.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tests.helpers.paths import ROOT

# machine roots; a path counts when the root starts it (not inside a longer relative path such as
# logs/<root>/ or a URL's path)
MACHINE_ROOTS = ("work", "home", "tmp", "root", "Users", "mnt", "scratch")
PATTERN = re.compile(r"(?<![\w.~/])/(?:" + "|".join(MACHINE_ROOTS) + r")/")
# Markdown file -> substrings of lines that may carry such a path (a documented user example).
ALLOWED: dict[str, tuple[str, ...]] = {}
BINARY_SUFFIXES = (".png", ".jpg", ".jpeg", ".pdf", ".onnx", ".ckpt", ".npy", ".npz", ".bin", ".pbf", ".bz2", ".gz")


def repository_files() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=ROOT,
                         capture_output=True, check=True).stdout
    return sorted({p for p in out.decode().split("\0") if p})


def machine_paths(text: str, own_root: str) -> list[tuple[int, str]]:
    """(line number, line) of every line naming a machine root or ``own_root``."""
    return [(i, line) for i, line in enumerate(text.splitlines(), 1)
            if PATTERN.search(line) or own_root in line]


def allowed(path: str, line: str) -> bool:
    return path.endswith(".md") and any(s in line for s in ALLOWED.get(path, ()))


def test_pattern_finds_machine_paths_and_passes_relative_ones():
    work, home, tmp = MACHINE_ROOTS[:3]     # spelled through variables, so that this file passes its own scan
    own = "/opt/checkout/maplite"
    hits = machine_paths("\n".join([
        f'"map": "/{work}/main/../shared/data/real/sd_maps/test.osm.pbf",',   # 1: machine root
        f"OUT=${{OUT:-/{tmp}/bev_full_out}}",                                  # 2: after a shell default
        f"prior /{home}/me/data/maplite_prior.json (fitted)",                   # 3
        f"ckpt: {own}/logs/best.ckpt",                                         # 4: this checkout
        '"map": "${paths.real_data_dir}/sd_maps/test.osm.pbf",',               # relative forms pass
        f"logs/{tmp}/run and data/cache/root/x",
        f"https://example.org/{home}/page",
        "python train.py data.root=/datasets/GROUNDED",                        # a user's own folder
    ]), own)
    assert [i for i, _ in hits] == [1, 2, 3, 4]


def test_no_file_names_a_machine_path():
    own_root = str(ROOT)
    found = []
    for rel in repository_files():
        path = ROOT / rel
        if rel.endswith(BINARY_SUFFIXES) or not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:
            continue
        text = data.decode("utf-8", errors="replace")
        found += [f"{rel}:{i}: {line.strip()[:160]}" for i, line in machine_paths(text, own_root)
                  if not allowed(rel, line)]
    assert not found, ("absolute paths of this machine (write them relative, or via src.utils.paths."
                       "display_path / ${paths.*}):\n" + "\n".join(found))


# ---- how results record paths (src.utils.paths) -----------------------------------------------
def test_real_data_dir_follows_the_environment_else_the_shared_folder(monkeypatch, tmp_path):
    from src.utils.paths import PROJECT_ROOT, real_data_dir

    monkeypatch.delenv("MAPLITE_REAL_DATA", raising=False)
    assert real_data_dir() == PROJECT_ROOT.parent / "shared" / "data" / "real"
    monkeypatch.setenv("MAPLITE_REAL_DATA", str(tmp_path))
    assert real_data_dir() == tmp_path


def test_display_path_names_the_folder_not_the_machine(monkeypatch, tmp_path):
    from src.utils.paths import PROJECT_ROOT, display_path

    real = tmp_path / "real"
    monkeypatch.setenv("MAPLITE_REAL_DATA", str(real))
    assert display_path(real / "sd_maps" / "test.osm.pbf") == "${paths.real_data_dir}/sd_maps/test.osm.pbf"
    assert display_path(f"{tmp_path}/x/../real/gpr/a.DZT") == "${paths.real_data_dir}/gpr/a.DZT"   # '..' folded
    assert display_path(PROJECT_ROOT / "data" / "grounded_synth") == "${paths.data_dir}/grounded_synth"
    assert display_path(PROJECT_ROOT / "logs" / "run" / "best.ckpt") == "logs/run/best.ckpt"
    assert display_path(tmp_path / "elsewhere.json") == str(tmp_path / "elsewhere.json")        # outside: as is
    assert display_path(tmp_path / "d" / "p.json", data_dir=tmp_path / "d") == "${paths.data_dir}/p.json"
    assert display_path(None) is None and display_path("") == ""
    monkeypatch.chdir(PROJECT_ROOT)
    assert display_path("data/cache/x") == "${paths.data_dir}/cache/x"                           # from the cwd
    monkeypatch.setenv("MAPLITE_REAL_DATA", str(PROJECT_ROOT / ".device_data" / "real"))          # inside the repo
    assert display_path(".device_data/real/hd_maps/m.xml") == "${paths.real_data_dir}/hd_maps/m.xml"
