"""Synthetic LGPR world: the embedded default GROUNDED dataset (thesis 5.4, 5.6, 6.3-6.5).

Modules, one job each: ``fields`` (procedural random fields), ``subsurface`` (3-D reflectivity),
``weather`` (ground state per weather), ``calibration`` (per-day sensor drift and calibration
mean), ``radar`` (forward model to int8 frames), ``routes`` (real road shapes), ``vehicle``
(driving and sensors), ``runs`` (the run catalogue), ``dataset`` (the generator),
``properties`` (Eq. 5.1 correlation and stretch undoing, to measure the world).
"""

from src.sim.lgpr.dataset import generate_dataset, load_manifest
from src.sim.lgpr.radar import RadarModel, RadarParams, channel_offsets, depth_axis

__all__ = ["generate_dataset", "load_manifest", "RadarModel", "RadarParams", "channel_offsets", "depth_axis"]
