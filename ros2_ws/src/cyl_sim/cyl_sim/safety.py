"""
The plant's safety boundary, ROS-free: command admission, torque limits, state bounds.

A command is admitted only if it belongs to the plant's run (its run id), answers the state the
plant is waiting on (or, with a ``max_age``, a state at most that much older and newer than the
last admitted command), names joint1..3 (in any order), has three finite efforts and was not
admitted before; everything else is refused and counted by reason. A second command of the run for
the last admitted stamp with other efforts is ``conflicting``: two controllers answer the run.
Admitted torques are clamped to the per-joint limits (counted as saturations). The state must stay
inside the workspace box (radial q2 in [r_min, r_max], vertical q3 in [z_min, z_max]) and finite.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import math

from cyl_msgs_util.interface import JOINT_NAMES, joint_order
from cyl_msgs_util.parameters import package_schema
import numpy as np


REFUSAL_REASONS = (
    'foreign_run',
    'non_finite',
    'wrong_length',
    'unknown_joints',
    'stale',
    'future',
    'duplicate',
    'conflicting',
    'malformed',
)
PLANT_PARAMETERS = package_schema('cyl_sim', 'plant')  #: the plant's schema: limits' defaults


@dataclass(frozen=True)
class SafetyLimits:
    """
    Torque limits and the workspace box.

    The defaults, the plant's parameter defaults, are generous: tighten them for a real robot.
    """

    torque_limit: tuple = PLANT_PARAMETERS['torque_limit'].default  #: |tau_i| bound [N m, N, N]
    radial_range: tuple = PLANT_PARAMETERS['radial_range'].default  #: [r_min, r_max] of q2 [m]
    vertical_range: tuple = PLANT_PARAMETERS['vertical_range'].default  #: [z_min, z_max] of q3

    def __post_init__(self):
        if len(self.torque_limit) != 3 or not all(
            v > 0 and math.isfinite(v) for v in self.torque_limit
        ):
            raise ValueError(
                f'torque_limit must be 3 positive finite numbers, got {self.torque_limit!r}'
            )
        for name in ('radial_range', 'vertical_range'):
            low, high = getattr(self, name)
            if not low < high:
                raise ValueError(
                    f'{name} must be [low, high] with low < high, got {getattr(self, name)!r}'
                )


class RunFailed(RuntimeError):
    """
    A closed-loop run ended before its last tick.

    The one-line message says why: the plant left its workspace, its state became non-finite, or
    (through the graph) the run stalled. Offline and through the graph alike.
    """


class StateOutOfBounds(RunFailed):
    """
    The plant left its workspace or its state became non-finite.

    The message says which and where.
    """


class CommandGate:
    """Admits, refuses (with a counted reason) and clamps torque commands."""

    def __init__(self, limits: SafetyLimits, run_id: str = ''):
        self.limits = limits
        self.run_id = run_id  #: the run whose commands are admitted
        self._limit = np.asarray(limits.torque_limit, dtype=float)
        self.refused = Counter()
        self.saturated = 0
        self.last_admitted_stamp = None
        self._last_admitted_effort = None  # joint1..3 order, as commanded (before clamping)

    def admit(
        self, expected_stamp: int, stamp: int, names, effort, max_age: int = 0, run_id: str = ''
    ):
        """
        Return (clamped torque, None) if the command is admissible, else (None, reason).

        Admissibility is judged against the state at ``expected_stamp`` [ns], accepting stamps
        down to ``max_age`` ns older; ``run_id`` is the command's (its header.frame_id).
        """
        if run_id != self.run_id:
            self.refused['foreign_run'] += 1
            return None, 'foreign_run'
        names = list(names)
        reason = self._refusal(expected_stamp, stamp, names, effort, max_age)
        if reason is not None:
            self.refused[reason] += 1
            return None, reason
        ordered = np.asarray(effort, dtype=float)[joint_order(names)]
        self.last_admitted_stamp, self._last_admitted_effort = stamp, ordered.tolist()
        return self.clamp(ordered), None

    def clamp(self, torque: np.ndarray) -> np.ndarray:
        """``torque`` limited to the per-joint bounds; a clamped command counts as a saturation."""
        if all(
            abs(value) <= limit for value, limit in zip(torque.tolist(), self.limits.torque_limit)
        ):
            return torque
        self.saturated += 1
        return np.clip(torque, -self._limit, self._limit)

    def _refusal(self, expected_stamp, stamp, names, effort, max_age):
        if joint_order(names) is None:
            return 'unknown_joints'
        if len(effort) != len(JOINT_NAMES):
            return 'wrong_length'
        if not all(math.isfinite(v) for v in effort):
            return 'non_finite'
        if stamp == self.last_admitted_stamp:
            ordered = [effort[i] for i in joint_order(names)]
            return 'duplicate' if ordered == self._last_admitted_effort else 'conflicting'
        if stamp < expected_stamp - max_age or (
            self.last_admitted_stamp is not None and stamp < self.last_admitted_stamp
        ):
            return 'stale'
        if stamp > expected_stamp:
            return 'future'
        return None

    def step(self, plant, torque):
        """
        Step ``plant`` (a ``cyl_sim.integrator.Plant``) one period under ``torque``, then check it.

        Return the new (q, dq). RunFailed for a non-finite torque or state; StateOutOfBounds (a
        RunFailed, raised after the step) when the state leaves the workspace box. The plant node's
        stepper and the offline engine both step through here, so they fail alike.
        """
        try:
            plant.step(torque)
        except FloatingPointError as error:
            raise RunFailed(str(error)) from None
        except ValueError as error:  # a non-finite torque, which the plant node never admits
            raise RunFailed(
                f'commanded torque at t = {plant.time_ns / 1e9:.6f} s: {error}') from None
        q, dq = plant.q, plant.dq
        self.check_state(plant.time_ns / 1e9, q, dq)
        return q, dq

    def check_state(self, time_s: float, q, dq) -> None:
        """Raise StateOutOfBounds when the state is non-finite or outside the workspace box."""
        (r_low, r_high), (z_low, z_high) = self.limits.radial_range, self.limits.vertical_range
        values = [*np.asarray(q, dtype=float).tolist(), *np.asarray(dq, dtype=float).tolist()]
        if r_low <= values[1] <= r_high and z_low <= values[2] <= z_high and all(
                map(math.isfinite, values)):
            return  # the common case, on floats: about 1 us
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise StateOutOfBounds(f'non-finite plant state at t = {time_s:.6f} s: '
                                   f'q = {values[:3]}, dq = {values[3:]}')
        for index, (label, (low, high)) in (
            (1, ('radial q2', self.limits.radial_range)),
            (2, ('vertical q3', self.limits.vertical_range)),
        ):
            if not low <= q[index] <= high:
                raise StateOutOfBounds(
                    f'{label} = {q[index]:.6g} m left [{low:g}, {high:g}] m at t = {time_s:.6f} s'
                )
