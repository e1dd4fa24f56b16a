"""Ground materials of the BEV world and how a lidar and a camera see them (thesis 4.3.2).

Each material has a lidar reflectivity (near-infrared, so vegetation is bright and asphalt dark),
an RGB albedo, a height offset above the terrain (curbs raise everything beside the road) and a
height roughness. ``ground_reflectivity`` / ``ground_colour`` apply the scene's world-anchored texture (patchy,
worn asphalt, colour variation) at the hit points.
"""

from __future__ import annotations

import numpy as np

ASPHALT, PATCH, CRACK, PAINT_WHITE, PAINT_YELLOW, SIDEWALK, GRASS, DIRT, VEGETATION, GRAVEL = range(10)
NAMES = ("asphalt", "patch", "crack", "paint_white", "paint_yellow", "sidewalk", "grass", "dirt", "vegetation",
         "gravel")
ROAD_MATERIALS = (ASPHALT, PATCH, CRACK, PAINT_WHITE, PAINT_YELLOW)

# ours (no thesis values): typical 905 nm reflectivities and daylight albedos of these surfaces
REFLECTIVITY = np.array([0.12, 0.09, 0.06, 0.70, 0.60, 0.28, 0.42, 0.22, 0.50, 0.25])
ALBEDO = np.array([
    [0.30, 0.30, 0.31],   # asphalt
    [0.19, 0.19, 0.20],   # patch (fresh, darker)
    [0.12, 0.12, 0.12],   # crack (sealed)
    [0.88, 0.88, 0.85],   # white paint
    [0.88, 0.72, 0.22],   # yellow paint
    [0.60, 0.58, 0.55],   # sidewalk (concrete / pavers)
    [0.26, 0.44, 0.16],   # grass
    [0.46, 0.37, 0.26],   # dirt
    [0.14, 0.30, 0.10],   # low vegetation
    [0.52, 0.50, 0.46],   # gravel
])
# height above the terrain (before the curb step) and roughness std, metres (ours)
HEIGHT_OFFSET = np.array([0.0, 0.0, -0.005, 0.002, 0.002, 0.0, 0.03, 0.0, 0.12, 0.0])
HEIGHT_ROUGHNESS = np.array([0.004, 0.004, 0.004, 0.002, 0.002, 0.006, 0.03, 0.02, 0.10, 0.015])
# relative texture strength (coarse wear / fine grain) of reflectivity and colour (ours)
TEXTURE = np.array([0.15, 0.10, 0.10, 0.12, 0.12, 0.10, 0.25, 0.20, 0.30, 0.15])


def ground_reflectivity(material: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """Lidar reflectivity of ground points: material base x (1 + strength x texture in [-1, 1])."""
    return np.clip(REFLECTIVITY[material] * (1 + 1.5 * TEXTURE[material] * texture), 0.01, 1.0)


def ground_colour(material: np.ndarray, texture: np.ndarray, tint: np.ndarray) -> np.ndarray:
    """RGB albedo (n, 3) of ground points: material albedo with brightness texture and a slow hue drift."""
    hue = 1 + 0.06 * tint[:, None] * np.array([1.0, -0.3, -1.0])   # warmer / colder patches
    rgb = ALBEDO[material] * (1 + TEXTURE[material] * texture)[:, None] * hue
    return np.clip(rgb, 0.0, 1.0)
