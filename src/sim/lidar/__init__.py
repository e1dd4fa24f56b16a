"""The synthetic lidar world (thesis 3.3.2, 3.4.2): rural and suburban road scenes seen by an
HDL-64-like sensor, written as PCD scans with SemanticKITTI labels (``python simulate.py world=lidar``).

``sensor`` (64 lasers, per-laser errors), ``scene`` (procedural roads, shoulders, curbs, markings,
trees, vehicles, buildings), ``raycast`` (hits), ``scan`` (one revolution: noise, intensity,
non-returns), ``dataset`` (the on-disk dataset and its split).
"""
