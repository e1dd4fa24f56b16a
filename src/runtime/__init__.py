"""What runs on the car: ONNX sessions, pipelines, planners, controllers (SPEC section 6).

Never imports torch, lightning, hydra or wandb; ``tests/test_runtime_imports.py`` proves it.
"""
