"""The checkpoint callback of ``configs/callbacks/default.yaml`` (``best.ckpt`` and ``last.ckpt``;
their roles in ``src.learning.checkpoints``)."""

from __future__ import annotations

from lightning.pytorch.callbacks import ModelCheckpoint


class RunCheckpoint(ModelCheckpoint):
    """Lightning's ModelCheckpoint that also writes its file at the end of a fit that made no
    optimiser step. Lightning saves only once the global step has moved, so a model fitted in
    closed form at the start of the fit (the linear SVM, ``RoadSVMModule``) would leave no
    checkpoint at all."""

    def on_train_end(self, trainer, pl_module) -> None:
        super().on_train_end(trainer, pl_module)
        if not self.best_model_path and not trainer.fast_dev_run:
            path = self.format_checkpoint_name(self._monitor_candidates(trainer))
            trainer.save_checkpoint(path)  # on every rank, as ModelCheckpoint does: rank 0 writes, the rest sync
            self.best_model_path = path
