"""MapLite perception (thesis 3.3.2): the five lidar road features and the ONNX road segmenter."""
