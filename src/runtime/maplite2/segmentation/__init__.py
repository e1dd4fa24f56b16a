"""BEV semantic segmentation on the car (thesis 4.3.2): the ONNX segmenter and its decision rule."""
