"""Angle wrapping and interpolation (thesis 5.6.3: interpolation must wrap around +-pi).

All angles are radians. These are the only angle helpers in the project.
"""

from __future__ import annotations

import numpy as np


def wrap_to_pi(angle):
    """Wrap angles to [-pi, pi)."""
    a = np.asarray(angle, dtype=float)
    wrapped = (a + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped if wrapped.ndim else float(wrapped)


def angle_diff(a, b):
    """Smallest signed difference a - b, wrapped to [-pi, pi)."""
    return wrap_to_pi(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def interp_angle(t_query, t, angles):
    """Linearly interpolate angles sampled at increasing times ``t`` across the +-pi seam.

    The samples are unwrapped before interpolation so that e.g. 179 deg -> -179 deg passes
    through 180 deg and not through 0 deg. Result is wrapped to [-pi, pi).
    """
    unwrapped = np.unwrap(np.asarray(angles, dtype=float))
    return wrap_to_pi(np.interp(np.asarray(t_query, dtype=float), np.asarray(t, dtype=float), unwrapped))
