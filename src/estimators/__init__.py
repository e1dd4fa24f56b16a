"""numpy/scipy estimators (SPEC section 6). Never imports torch, lightning, hydra or wandb."""
