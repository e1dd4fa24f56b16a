"""Run the MapLite benchmark (thesis Table 3.2, Fig. 3-5, random destinations) without the
evaluate.py dispatch: composes configs/evaluate.yaml with benchmark=maplite and calls
src.evaluation.maplite.run_benchmark. `python experiments/maplite_benchmark.py [overrides...]`
e.g. `benchmark.random_km=2 benchmark.workers=1`.
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAPLITE_ROOT", str(ROOT))

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf


def main(overrides):
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = compose(config_name="evaluate", overrides=["benchmark=maplite", *overrides])
    from src.evaluation.maplite import run_benchmark

    # the entry function's keys, without Hydra's own (_target_, _convert_: evaluate.py instantiates with them)
    bench = {k: v for k, v in OmegaConf.to_container(cfg.benchmark, resolve=True).items() if not k.startswith("_")}
    report = run_benchmark(bench)
    print(Path(bench["output"]).with_suffix(".md").read_text())
    return report


if __name__ == "__main__":
    main(sys.argv[1:])
