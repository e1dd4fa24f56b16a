"""Thesis Table 3.1 (3.4.2) on our data: `python experiments/road_segmentation.py [benchmark.<key>=...]`.

The same as `python evaluate.py benchmark=road_segmentation`: composes configs/evaluate.yaml with
benchmark=road_segmentation and runs it with the evaluate task (``src.tasks.evaluate.run``: the
lidar world and the checkpoints are built when missing, then
``src.evaluation.road_segmentation.run_benchmark`` scores them).
Writes experiments/results/road_segmentation.{json,md} and road_segmentation_bev.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import hydra
from omegaconf import DictConfig

from src.tasks.entry import CONFIG_DIR, set_project_root

set_project_root()


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="evaluate")
def main(cfg: DictConfig):
    from src.tasks.evaluate import run

    return run(cfg)


if __name__ == "__main__":
    if not any(a.startswith("benchmark=") for a in sys.argv[1:]):
        sys.argv.insert(1, "benchmark=road_segmentation")
    main()
