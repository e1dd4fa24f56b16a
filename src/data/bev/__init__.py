"""BEV semantic segmentation data (thesis 4.3.2): the on-disk frame format and the training datamodule."""
