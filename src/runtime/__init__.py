"""What runs on the car: ONNX sessions, pipelines, planners, controllers (ARCHITECTURE.md "Systems as folders").

Never imports torch, lightning, hydra or wandb; ``tests/test_runtime_imports.py`` proves it.
"""
