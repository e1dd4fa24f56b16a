"""Entry point: `python train.py [overrides]` (Hydra config `configs/train.yaml`).

Thin by design: the work is in `src/tasks/train.py`.
"""

import hydra
from omegaconf import DictConfig

from src.tasks.entry import CONFIG_DIR, set_project_root

set_project_root()


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
def main(cfg: DictConfig):
    from src.tasks.train import run

    return run(cfg)


if __name__ == "__main__":
    main()
