"""Offline engine: a scenario's closed loop with one controller, no ROS.

Tick k = 0..N at t_k = k h: the plant's state (q_k, dq_k) and the desired at t_k go to the controller, its torque
tau_k, clamped to the plant's torque limits (``cyl_sim.safety``), is held over [t_k, t_k+1) (zero-order hold, RK4).
tau_N is computed for the metrics but not applied. The ROS graph in lockstep mode performs exactly this sequence with
the same core objects.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cyl_sim.integrator import seconds
from cyl_sim.safety import CommandGate, SafetyLimits

from .metrics import compute_metrics


@dataclass
class RunRecord:
    """Samples of one run at every control tick, arrays of shape (N+1,) or (N+1, 3)."""

    time: np.ndarray   #: t_k [s]
    q: np.ndarray
    dq: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    tau: np.ndarray    #: torque computed at t_k and applied over [t_k, t_k+1)

    @property
    def error(self) -> np.ndarray:
        """e = q_d - q (Eq. 10)."""
        return self.q_d - self.q

    def metrics(self) -> dict:
        return compute_metrics(self.time, self.error, self.tau)


def run_offline(scenario, controller, progress=None, limits: SafetyLimits = SafetyLimits(), plant=None) -> RunRecord:
    """Simulate ``scenario`` under ``controller``; ``progress(k, N)`` is called every 1000 ticks if given.

    ``tau`` in the record is the torque the controller commanded; the plant receives it clamped to ``limits``.
    ``plant``: another integrator of the scenario's plant with ``Plant``'s ``time_ns``, ``q``, ``dq`` and
    ``step(tau)`` (a reference integrator, say); default ``scenario.make_plant()``.
    """
    plant = scenario.make_plant() if plant is None else plant
    gate = CommandGate(limits)
    controller.reset()
    count = scenario.num_ticks + 1
    names = ('q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau')
    rows, times = [], []
    sample, compute = scenario.trajectory.sample, controller.compute
    for k in range(count):
        t = seconds(plant.time_ns)
        q, dq = plant.q, plant.dq
        q_d, dq_d, ddq_d = sample(t)
        tau = compute(t, q, dq, q_d, dq_d, ddq_d)
        times.append(t)
        rows.extend((q, dq, q_d, dq_d, ddq_d, tau))     # arrays only: nothing here for the cyclic GC to scan
        if k < count - 1:
            plant.step(gate.clamp(tau))
        if progress is not None and k % 1000 == 0:
            progress(k, count - 1)
    stacked = np.array(rows, dtype=float).reshape(count, len(names), 3)
    samples = {name: np.ascontiguousarray(stacked[:, i]) for i, name in enumerate(names)}
    return RunRecord(time=np.array(times), **samples)
