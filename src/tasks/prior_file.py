"""The MapLite prior file (thesis 4.3.3 "HD Map Initialization"), fitted when missing.

Whatever needs ``data/maplite_prior.json`` before it exists (the hdmap benchmark; the OSM HD maps of
``world=bev_osm``, src.sim.bev.osm_hd_maps) runs ``python train.py model=maplite_prior`` for it, so
a fresh clone needs no manual step. The fit reads only the BEV world's train HD map files.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def ensure_prior(path, overrides=(), log=print) -> Path:
    """``path`` as a Path, after fitting the prior into it if the file is missing."""
    path = Path(path)
    if not path.is_file():
        log(f"{path} missing: python train.py model=maplite_prior")
        subprocess.run([sys.executable, "train.py", "model=maplite_prior", f"model.fit.out={path.resolve()}",
                        *(overrides or [])], cwd=ROOT, check=True)
    return path
