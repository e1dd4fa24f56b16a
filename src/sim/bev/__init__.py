"""The synthetic BEV world (thesis 4.3.2, 4.4.1): MapLite 2.0 perception frames {I, Z, R, G, B, SDT}
with {background, road, intersection, lane_line} labels, rendered from real HD maps
(``python simulate.py world=bev``).

``layout`` (what the world takes from an HD map), ``noise`` (world-anchored fields), ``materials``
(lidar reflectivity / colour of the ground), ``obstacles`` (parked cars, trees, poles, bushes,
buildings), ``scene`` (ground rasters around a drive), ``raycast`` (ground and box hits),
``lidar`` (four roof-corner units), ``cameras`` (six pinhole cameras), ``drive`` (routes through
intersections), ``sdt`` (the SD-map distance channel), ``world`` (the dataset through the runtime
BEV projection and src.data.bev.frames).
"""
