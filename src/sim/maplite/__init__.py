"""Closed-loop MapLite world (thesis 3.4): a real OSM network as the SD map, displaced true roads,
a kinematic bicycle with noisy odometry, labelled lidar returns, and the benchmark of 3.4.3-3.4.4."""
