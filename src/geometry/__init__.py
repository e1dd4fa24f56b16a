"""Shared geometry: frames, angle wrapping, rotations, pose interpolation, UTM conversion.

One meaning, one place (SPEC section 2): every other module imports these helpers instead of
re-deriving them. Depends on numpy, scipy and pyproj only, so the car runtime can use it.
"""
