"""
Offline engine: a scenario's closed loop with one controller, no ROS.

Tick k = 0..N at t_k = k h: the plant's state (q_k, dq_k), as the scenario's sensor measures it
(``cyl_sim.sensing``), and the desired at t_k go to the controller; its torque tau_k, clamped to
the plant's torque limits (``cyl_sim.safety``), goes to the plant, whose actuator
(``cyl_sim.actuation``: delay, saturation) gives the torque held over [t_k, t_k+1) (zero-order
hold, RK4). tau_N is computed for the metrics but not applied. The ROS graph in lockstep mode
performs exactly this sequence with the same core objects.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from cyl_sim.integrator import seconds
from cyl_sim.safety import CommandGate, SafetyLimits
import numpy as np

from .metrics import compute_metrics


@dataclass
class RunRecord:
    """
    Samples at every control tick k = 0..N (t_k = k h) of one run, or of a batch of B runs.

    Axes: ``time`` is (N+1,) [s] in both cases. Every signal is (N+1, 3) (tick, joint) for one
    run and (B, N+1, 3) (instance, tick, joint) for a batch; ``batch_size`` is None, or B, and
    ``instance(i)`` is run i's own record. Joints in joint1..3 order: q [rad, m, m], dq [rad/s,
    m/s, m/s] (the true state), the desired q_d, dq_d, ddq_d (units of q, dq and per s^2), tau
    [N m, N, N], the torque commanded at t_k, and ``tau_applied`` (optional: None when not known),
    the torque the plant applied over the period that ended at t_k (/joint_states' effort; zero at
    t_0; tau_{k-1} unless the actuator delays or saturates it). ``torque_limit``: the actuator's
    per-joint limit [N m, N, N] (scenario key ``actuator.saturation``), None without one.
    """

    SIGNALS: ClassVar[tuple] = ('q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau')
    OPTIONAL_SIGNALS: ClassVar[tuple] = ('tau_applied',)

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray | None = None
    torque_limit: tuple | None = None

    @property
    def signal_names(self) -> tuple:
        """Return the names of the signals this record holds (SIGNALS and the optional ones)."""
        return self.SIGNALS + tuple(
            name for name in self.OPTIONAL_SIGNALS if getattr(self, name) is not None
        )

    def __post_init__(self):
        """Raise ValueError unless the tick (and batch) axes agree (the joint axis is free)."""
        shapes = [np.shape(getattr(self, name)) for name in self.signal_names]
        leading = shapes[0][:-1]  # (N+1,) or (B, N+1)
        if (
            np.ndim(self.time) != 1
            or len(leading) not in (1, 2)
            or leading[-1] != len(self.time)
            or any(shape[:-1] != leading for shape in shapes)
        ):
            named = ', '.join(
                f'{name} {shape}' for name, shape in zip(self.signal_names, shapes)
            )
            raise ValueError(
                'a record needs time (N+1,) and every signal (N+1, 3) or (B, N+1, 3); got time '
                f'{np.shape(self.time)}, {named}'
            )

    @property
    def batch_size(self) -> int | None:
        """B of a batch's record; None for one run's."""
        return len(self.q) if np.ndim(self.q) == 3 else None

    def instance(self, index: int) -> 'RunRecord':
        """Run ``index`` of a batch's record as one run's record (views of these arrays)."""
        if self.batch_size is None:
            raise ValueError("one run's record has no instances; instance() needs a batch's")
        signals = {name: getattr(self, name)[index] for name in self.signal_names}
        return RunRecord(time=self.time, torque_limit=self.torque_limit, **signals)

    @property
    def error(self) -> np.ndarray:
        """Tracking error e = q_d - q (Eq. 10), shaped as the signals."""
        return self.q_d - self.q

    def metrics(self):
        """``compute_metrics`` of one run: a dict; of a batch: a list of one per instance."""
        if self.batch_size is None:
            return compute_metrics(
                self.time, self.error, self.tau, self.tau_applied, self.torque_limit
            )
        return [self.instance(i).metrics() for i in range(self.batch_size)]


def run_offline(
    scenario, controller, progress=None, limits: SafetyLimits = SafetyLimits(), plant=None
) -> RunRecord:
    """
    Simulate ``scenario`` under ``controller``.

    ``progress(k, N)`` is called every 1000 ticks if given.

    ``tau`` in the record is the torque the controller commanded; the plant receives it clamped to
    ``limits`` and applies its actuator's torque for it (``tau_applied``). A state that leaves the
    workspace box of ``limits`` or becomes non-finite ends the run with ``RunFailed``, saying what
    the plant node says (``cyl_sim.stepping``). ``plant``: another integrator of the scenario's
    plant with ``Plant``'s ``time_ns``, ``q``, ``dq``, ``applied_torque`` and ``step(tau)`` (a
    reference integrator, say); default ``scenario.make_plant()``.
    """
    plant = scenario.make_plant() if plant is None else plant
    gate = CommandGate(limits)
    controller.reset()
    count = scenario.num_ticks + 1
    names = RunRecord.SIGNALS + RunRecord.OPTIONAL_SIGNALS
    rows, times = [], []
    sample, compute, measure = scenario.trajectory.sample, controller.compute, None
    sensor = scenario.make_sensor()
    if not sensor.ideal:
        measure = sensor.measure
    q, dq = plant.q, plant.dq
    for k in range(count):
        t = seconds(plant.time_ns)
        q_d, dq_d, ddq_d = sample(t)
        if measure is None:
            tau = compute(t, q, dq, q_d, dq_d, ddq_d)
        else:
            tau = compute(t, *measure(k, q, dq), q_d, dq_d, ddq_d)
        times.append(t)
        # arrays only: nothing here for the cyclic GC to scan
        rows.extend((q, dq, q_d, dq_d, ddq_d, tau, plant.applied_torque))
        if k < count - 1:
            q, dq = gate.step(plant, gate.clamp(tau))  # the plant node's step and checks
        if progress is not None and k % 1000 == 0:
            progress(k, count - 1)
    stacked = np.array(rows, dtype=float).reshape(count, len(names), 3)
    samples = {name: np.ascontiguousarray(stacked[:, i]) for i, name in enumerate(names)}
    return RunRecord(time=np.array(times), torque_limit=actuator_limit(scenario), **samples)


def actuator_limit(scenario) -> tuple | None:
    """Return the scenario's actuator torque limit per joint [N m, N, N], None without one."""
    saturation = scenario.config['actuator']['saturation']
    return tuple(saturation['limit']) if saturation['enabled'] else None


def torque_limit_notice(name: str, record: RunRecord, limits: SafetyLimits = SafetyLimits()):
    """
    Return one line saying how often ``limits`` clamped the run's commands, or None if never.

    Periods k = 0..N-1 (tau_N is not applied); the record's torque metrics are of the command,
    its ``*_applied`` ones of the torque the joints received.
    """
    limit = np.asarray(limits.torque_limit, dtype=float)
    magnitude = np.abs(record.tau[:-1])
    over = magnitude > limit
    clamped = int(over.any(axis=1).sum())
    if not clamped:
        return None
    peaks = ', '.join(
        f'joint {j + 1} peak |tau| {magnitude[:, j].max():.4g} > {limit[j]:g}'
        for j in range(3) if over[:, j].any()
    )
    return (f'{name}: the plant clamped the command to its torque limit in {clamped} of '
            f'{len(over)} periods ({peaks}); rms/peak torque are of the command, '
            '*_applied of the torque applied')
