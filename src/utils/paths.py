"""Where the repository and the real data live, for code outside Hydra, and how results files name paths.

The real fixture data (OSM extracts, HD maps, SemanticKITTI scans, the GPR line, the KITTI drive,
the ROS bag) sit outside the repository. ``real_data_dir()`` follows the rule of
``paths.real_data_dir`` in configs/paths/default.yaml: ``$MAPLITE_REAL_DATA`` when set, else
``<repository>/../shared/data/real``. ``display_path`` writes a path the way a results file
records it (ARCHITECTURE.md): relative to the repository, or as ``${paths.real_data_dir}/...`` /
``${paths.data_dir}/...`` under those folders, so that committed results name no folder of the
machine they were made on. Torch-free and numpy-free.
"""

from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]
REAL_DATA_ENV = "MAPLITE_REAL_DATA"


def real_data_dir() -> Path:
    """The real data folder: ``$MAPLITE_REAL_DATA``, else ``<repository>/../shared/data/real``."""
    env = os.environ.get(REAL_DATA_ENV)
    return Path(env) if env else PROJECT_ROOT.parent / "shared" / "data" / "real"


def _forms(path) -> list[Path]:
    """The absolute path as written (``..`` folded, links kept) and with links resolved."""
    p = Path(os.path.expanduser(str(path)))
    return [Path(os.path.normpath(os.path.abspath(p))), p.resolve()]


def _relative(path: Path, base: Path) -> str | None:
    for p in _forms(path):
        for b in _forms(base):
            try:
                rel = p.relative_to(b).as_posix()
            except ValueError:
                continue
            return "" if rel == "." else rel
    return None


def display_path(path, data_dir=None) -> str | None:
    """``path`` as a results file records it: ``${paths.real_data_dir}/<rel>`` under the real data
    folder, ``${paths.data_dir}/<rel>`` under the data folder (``data_dir``, default
    ``<repository>/data``), ``<rel>`` elsewhere in the repository; a path outside all of them is
    returned absolute (it names this machine: pass such paths in relative form instead). Relative
    inputs are taken from the current directory; ``None`` and ``""`` (no path) are kept."""
    if path is None or str(path) == "":
        return path
    roots = (("${paths.real_data_dir}", real_data_dir()),
             ("${paths.data_dir}", Path(data_dir) if data_dir else PROJECT_ROOT / "data"),
             ("", PROJECT_ROOT))
    for prefix, base in roots:
        rel = _relative(path, base)
        if rel is not None:
            if not prefix:
                return rel or "."
            return f"{prefix}/{rel}" if rel else prefix
    return str(_forms(path)[0])
