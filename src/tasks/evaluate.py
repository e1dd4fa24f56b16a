"""`python evaluate.py benchmark=<name>`: run one benchmark (ARCHITECTURE.md, "Configuration").

Every ``configs/benchmark/<name>.yaml`` names its entry function in ``src/evaluation`` with
``_target_``; its other keys are that function's keyword arguments, so a key the function does not
take is an error. This task first builds what the benchmark reads and is missing
(src/tasks/requirements.py: the GROUNDED dataset, the MapLite prior, a trained checkpoint, ...),
passes the resolved input paths on top of the config, and calls the entry function. A benchmark
name without a config file is Hydra's error (``benchmark=...`` lists the available ones).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from src.tasks.requirements import benchmark_inputs


def run(cfg: DictConfig) -> dict:
    if "_target_" not in cfg.benchmark:
        raise ValueError(f"benchmark {cfg.benchmark.get('name', '?')!r}: config has no _target_ naming its "
                         "entry function in src/evaluation")
    inputs = benchmark_inputs(cfg)
    # _partial_: the entry function's own errors reach the user unwrapped (instantiate would wrap them)
    benchmark = hydra.utils.instantiate(cfg.benchmark, _partial_=True, **inputs)
    return benchmark()
