"""Emulated compute latency of the MapLite stack in the closed loop (thesis 3.3.4, 3.4.4).

On the car, perception and planning take real time; in simulated time they are instant. The
simulator therefore delays each scan's path by the compute time the car would have spent on it:
``perception`` (registration + variational planner) plus the route planner's cost,
``full_replan`` when A* ran (100 ms on the car, 3.3.4) or ``fast_update`` when only fast_update
did (1.5 ms). Perception and planning run as one serial pipeline: a scan that arrives while it is
busy waits, and a newer one replaces it (a queue of one, as a ROS subscriber keeps the latest), so
a planner slower than the scan rate both delays every path and skips scans. This is what the
'no smart replanning' ablation of 3.4.4 measures: A* on every scan costs 100 ms, more than the
10 Hz lidar's period. All three zero: scans go straight to the stack and paths apply at once.

``DelayedPipeline`` sits between the simulator and a ``MapLiteStack``: it receives the scans and
control ticks, hands the stack each scan when the pipeline is free (``take_scan`` at arrival,
``plan_scan`` when its turn comes) and gives the stack's path to the controller when its compute
time is over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from src.runtime.maplite.stack import MapLiteStack


@dataclass(frozen=True)
class ComputeLatency:
    perception: float = 0.0     # s per scan for registration + variational planner
    fast_update: float = 0.0    # s when only fast_update ran (3.3.4: 1.5 ms)
    full_replan: float = 0.0    # s when A* ran (3.3.4: 100 ms)

    @property
    def modelled(self) -> bool:
        return self.perception > 0 or self.fast_update > 0 or self.full_replan > 0


class DelayedPipeline:
    """A ``MapLiteStack`` whose scans cost ``latency`` of compute time (module doc)."""

    def __init__(self, stack: MapLiteStack, latency: ComputeLatency):
        self.stack, self.latency = stack, latency
        self.pending: list = []        # (time the path reaches the controller, path)
        self.waiting = None            # newest scan job waiting for the busy pipeline
        self.busy_until = -np.inf
        self.scans_skipped = 0         # scans replaced by a newer one while waiting

    def on_scan(self, t: float, points, labels) -> None:
        stack = self.stack
        if not self.latency.modelled:
            stack.on_scan(t, points, labels)
            return
        try:
            job = stack.take_scan(t, points, labels)
            self._deliver(t)
            if t >= self.busy_until:
                self._run(job, t)
            else:
                self.scans_skipped += self.waiting is not None
                self.waiting = job
        except Exception as exc:  # noqa: BLE001 - as MapLiteStack.on_scan: stop and record
            stack.scan_fault(t, exc)

    def control(self, t: float, v_meas: float, steer_meas: float, dt: float) -> tuple[float, float]:
        stack = self.stack
        if self.latency.modelled:
            try:
                stack.ekf.predict_to(t)        # the pipeline's work below sees the state at t
                self._deliver(t)
            except Exception as exc:  # noqa: BLE001 - as MapLiteStack.control: stop and record
                return stack.control_fault(t, exc)
        return stack.control(t, v_meas, steer_meas, dt)

    def _run(self, job, t_start: float) -> None:
        """Process one scan now; its path reaches the controller when the compute time is over."""
        stack, lat = self.stack, self.latency
        before, astar = stack.path_odom, stack.replanner.stats["astar"]
        stack.plan_scan(*job)
        full = stack.replanner.stats["astar"] > astar
        # the compute time first, then the start: the float sum decides ties with the scan clock
        compute = lat.perception + (lat.full_replan if full else lat.fast_update)
        self.busy_until = t_start + compute
        self.pending.append((self.busy_until, stack.path_odom))
        stack.path_odom = before

    def _deliver(self, t: float) -> None:
        while True:
            while self.pending and self.pending[0][0] <= t:
                self.stack.path_odom = self.pending.pop(0)[1]
            if self.waiting is None or self.busy_until > t:
                return
            job, self.waiting = self.waiting, None
            self._run(job, max(self.busy_until, job[0]))
