"""Everything that needs torch: networks, LightningModules, datamodules, ONNX export (thesis 3.4.2, 4.3.2, 5.6)."""
