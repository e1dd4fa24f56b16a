"""Multi-resolution BEV projection (thesis 4.3.2): grid, cameras and point painting, aggregation, SDT channel."""
