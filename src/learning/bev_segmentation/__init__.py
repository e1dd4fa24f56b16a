"""The six-channel DeepLabv3 BEV segmenter of MapLite 2.0 (thesis 4.3.2): net, LightningModule, datamodule."""
