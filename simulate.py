"""Entry point: `python simulate.py [overrides]` (Hydra config `configs/simulate.yaml`).

Thin by design: the work is in `src/tasks/simulate.py`.
"""

import hydra
from omegaconf import DictConfig

from src.tasks.entry import CONFIG_DIR, set_project_root

set_project_root()


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="simulate")
def main(cfg: DictConfig):
    from src.tasks.simulate import run

    return run(cfg)


if __name__ == "__main__":
    main()
