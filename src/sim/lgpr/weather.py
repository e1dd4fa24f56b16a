"""Weather as physics of the ground, not as a label (thesis 5.6 intro, 5.7.3, 5.7.4).

The thesis explains its results by physics: rain saturates the soil, raising its permittivity,
so the wave travels slower and "the entire frame" is scaled along depth, and the conductivity
rise shortens the penetration (5.6, 5.7.4); snow "sits mostly above the ground", a low
permittivity layer that "could introduce some signal attenuation, which would appear as sensor
noise" (5.7.4); clear weather has sensor noise only. ``GroundState`` holds these quantities for
one run, drawn from a severity in [0, 1]; the radar model turns them into frames.

- rain: soil permittivity eps = eps_clear + rain_permittivity_rise * severity, so the time-depth
  stretch is s = sqrt(eps / eps_clear) (> 1: features appear deeper); skin depth shrinks by
  1 / (1 + rain_attenuation_rise * severity); the wet surface transmits less energy.
- snow: a snow/slush layer of thickness snow_depth_max_m * severity and permittivity
  snow_permittivity delays every channel by h (sqrt(eps_snow) - 1) / sqrt(eps_clear) (nominal
  depth), attenuates the signal (transmission) and adds clutter that changes from run to run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.data.grounded.layout import WEATHERS


@dataclass(frozen=True)
class WeatherParams:
    soil_permittivity_clear: float = 6.25
    rain_permittivity_rise: float = 1.0
    rain_attenuation_rise: float = 0.3
    rain_surface_transmission_loss: float = 0.15
    snow_depth_max_m: float = 0.10
    snow_permittivity: float = 1.8
    snow_transmission_loss: float = 0.35
    snow_clutter: float = 0.35
    snow_clutter_depth_m: float = 0.6
    severity_range: tuple = (0.4, 1.0)


@dataclass(frozen=True)
class GroundState:
    """Physical state of the ground and surface during one run."""

    weather: str
    severity: float
    permittivity: float
    stretch: float
    skin_depth_factor: float
    transmission: float
    delay_m: float
    clutter: float
    clutter_depth_m: float

    def as_dict(self) -> dict:
        return {k: (float(v) if not isinstance(v, str) else v) for k, v in self.__dict__.items()}


def ground_state(weather: str, severity: float, params: WeatherParams | None = None) -> GroundState:
    """The ground state for ``weather`` in WEATHERS at ``severity`` in [0, 1]."""
    p = params or WeatherParams()
    if weather not in WEATHERS:
        raise ValueError(f"weather must be one of {WEATHERS}, got {weather!r}")
    sev = float(np.clip(severity, 0.0, 1.0))
    eps0 = p.soil_permittivity_clear
    if weather == "rain":
        eps = eps0 + p.rain_permittivity_rise * sev
        return GroundState(weather, sev, eps, float(np.sqrt(eps / eps0)), 1.0 / (1.0 + p.rain_attenuation_rise * sev),
                           1.0 - p.rain_surface_transmission_loss * sev, 0.0, 0.0, p.snow_clutter_depth_m)
    if weather == "snow":
        h = p.snow_depth_max_m * sev
        delay = h * (np.sqrt(p.snow_permittivity) - 1.0) / np.sqrt(eps0)
        return GroundState(weather, sev, eps0, 1.0, 1.0, 1.0 - p.snow_transmission_loss * sev, float(delay),
                           p.snow_clutter * sev, p.snow_clutter_depth_m)
    return GroundState("clear", 0.0, eps0, 1.0, 1.0, 1.0, 0.0, 0.0, p.snow_clutter_depth_m)
