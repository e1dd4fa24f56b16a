"""Shared geometry: frames, angle wrapping, rotations, pose interpolation, UTM conversion.

One meaning, one place (ARCHITECTURE.md "Data flow"): every other module imports these helpers instead of
re-deriving them. Depends on numpy, scipy and pyproj only, so the car runtime can use it.
"""
