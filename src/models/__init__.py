"""torch nn.Modules, LightningModules and ONNX export (SPEC section 5)."""
