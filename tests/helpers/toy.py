"""A tiny LightningModule + DataModule used to test the Hydra/Lightning entry points end to end."""

import lightning as L
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset


class ToyDataModule(L.LightningDataModule):
    """y = x @ w + 0.5 with fixed w; random x, deterministic by seed."""

    def __init__(self, n: int = 256, dim: int = 4, batch_size: int = 32, seed: int = 0):
        super().__init__()
        self.n, self.dim, self.batch_size, self.seed = n, dim, batch_size, seed

    def setup(self, stage=None):
        g = torch.Generator().manual_seed(self.seed)
        x = torch.randn(self.n, self.dim, generator=g)
        w = torch.arange(1, self.dim + 1, dtype=torch.float32)
        y = (x @ w + 0.5).unsqueeze(1)
        self.train_set = TensorDataset(x[: self.n * 3 // 4], y[: self.n * 3 // 4])
        self.val_set = TensorDataset(x[self.n * 3 // 4 :], y[self.n * 3 // 4 :])

    def train_dataloader(self):
        return DataLoader(self.train_set, batch_size=self.batch_size, shuffle=True)

    def val_dataloader(self):
        return DataLoader(self.val_set, batch_size=self.batch_size)

    def test_dataloader(self):
        return self.val_dataloader()


class ToyRegressor(L.LightningModule):
    def __init__(self, dim: int = 4, lr: float = 0.05, name: str = "toy"):
        super().__init__()
        self.save_hyperparameters()
        self.net = nn.Sequential(nn.Linear(dim, 8), nn.Tanh(), nn.Linear(8, 1))
        self.example_input_array = torch.zeros(2, dim)

    def forward(self, x):
        return self.net(x)

    def _loss(self, batch):
        x, y = batch
        return nn.functional.mse_loss(self(x), y)

    def training_step(self, batch, _):
        loss = self._loss(batch)
        self.log("train/loss", loss)
        return loss

    def validation_step(self, batch, _):
        self.log("val/loss", self._loss(batch))

    def test_step(self, batch, _):
        self.log("test/loss", self._loss(batch))

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr)

    def onnx_io_names(self):
        return ["x"], ["y"]

    def onnx_metadata(self):
        return {"input_shape": [None, self.hparams.dim], "class_names": []}
