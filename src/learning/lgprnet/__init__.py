"""LGPRNet (thesis 5.6): the network, its LightningModule, the window samples and their datamodule."""
