"""PID loop for the steering and speed actuators (thesis 3.4.1 and 5.3.4: "a pair of PID controllers").

u = kp e + ki integral(e) + kd de/dt with the derivative taken on the measurement (no kick when the
set-point jumps), output clamped to [u_min, u_max] and conditional integration as anti-windup
(the integral stops growing while the output saturates in the error's direction).
A non-finite set-point or measurement holds the last output (and is counted).
"""

from __future__ import annotations

import math


class PID:
    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0, u_min: float = -math.inf, u_max: float = math.inf):
        if u_min > u_max:
            raise ValueError(f"PID: u_min {u_min} > u_max {u_max}")
        self.kp, self.ki, self.kd = kp, ki, kd
        self.u_min, self.u_max = u_min, u_max
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.prev_meas: float | None = None
        self.u = 0.0
        self.faults = 0

    def step(self, setpoint: float, measurement: float, dt: float) -> float:
        if not (math.isfinite(setpoint) and math.isfinite(measurement)) or dt <= 0:
            self.faults += 1
            return self.u
        e = setpoint - measurement
        deriv = 0.0 if self.prev_meas is None else -(measurement - self.prev_meas) / dt
        self.prev_meas = measurement
        u_free = self.kp * e + self.ki * (self.integral + e * dt) + self.kd * deriv
        saturating = (u_free > self.u_max and e > 0) or (u_free < self.u_min and e < 0)
        if not saturating:
            self.integral += e * dt
        u = self.kp * e + self.ki * self.integral + self.kd * deriv
        self.u = min(max(u, self.u_min), self.u_max)
        return self.u
