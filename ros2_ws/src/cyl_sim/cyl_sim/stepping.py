"""
The plant's stepping policy, ROS-free.

The policy decides when the plant steps, under which torque, when a state is re-sent and when the
run ends.

- ``lockstep``: an admitted command (it answers the current state's stamp exactly) advances the
  plant one control period at once. A state unanswered for ``resend_period`` s of wall time is to
  be published again; after ``lockstep_timeout`` s without an answer the run fails.
- ``free_running``: the plant advances on every wall-timer tick. It applies the newest admitted
  command (one answering a state at most ``command_timeout`` s of simulation time old) and holds
  the last applied torque when none newer arrived; once the newest admitted command answers a state
  older than ``command_timeout`` the watchdog applies ``safe_action`` until commands return:
  ``hold`` (``hold_torque``: the position at which the watchdog took over, held with nominal
  gravity compensation and a critically damped PD on the nominal inertia, as a robot holds on a
  lost link),
  ``zero`` torque or nominal ``gravity`` compensation alone.

A step that leaves the workspace box or makes the state non-finite ends the run with a failure, and
so does a command that conflicts with the one admitted for the same state (a second controller of
the run); the command that answers the last tick's state ends it without one. Commands of another
run are refused (``cyl_sim.safety``). Wall times are given by the caller
(seconds of a monotonic clock), so the policy is tested without a clock or ROS.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .model import gravity_vector, rigid_body_torque
from .safety import CommandGate, PLANT_PARAMETERS, RunFailed, SafetyLimits


MODES = PLANT_PARAMETERS['mode'].choices
SAFE_ACTIONS = PLANT_PARAMETERS['safe_action'].choices
_DEFAULTS = PLANT_PARAMETERS.defaults  #: the plant node's parameter defaults
HOLD_BANDWIDTH = 20.0  #: natural frequency of the ``hold`` action's PD, critically damped [rad/s]


def hold_torque(nominal, q_hold, q, dq) -> np.ndarray:
    """
    Return the ``hold`` safe action's torque [N m, N, N] for the state (q, dq).

    tau = M0(q) (w^2 (q_hold - q) - 2 w dq) + G0, w = ``HOLD_BANDWIDTH``: each joint a critically
    damped spring about ``q_hold`` on the nominal model (Eq. 31, 33); against the paper's
    disturbances (Eq. 34-36) it holds within a few centimetres.
    """
    stiffness, damping = HOLD_BANDWIDTH ** 2, 2.0 * HOLD_BANDWIDTH
    acceleration = [stiffness * (h - x) - damping * v for h, x, v in zip(q_hold, q, dq)]
    return np.array(rigid_body_torque(nominal, q, dq, (0.0, 0.0, 0.0), acceleration))


class CommandOutcome(NamedTuple):
    """
    What offering one command did.

    Whether a new state is to be published, and a refusal's reason.
    """

    publish: bool
    refusal: str | None


class PlantStepper:
    """
    Steps ``scenario``'s plant by the policy of ``mode`` (module docstring); holds the run's state.

    ``done`` and ``failure`` (None, or what went wrong) tell how the run ended; ``watchdog_active``
    whether the safe action is applied. ``command_timeout`` [s] and ``safe_action`` may be changed
    between calls.
    """

    def __init__(
        self,
        scenario,
        limits: SafetyLimits = SafetyLimits(),
        mode: str = _DEFAULTS['mode'],
        command_timeout: float = _DEFAULTS['command_timeout'],
        safe_action: str = _DEFAULTS['safe_action'],
        lockstep_timeout: float = _DEFAULTS['lockstep_timeout'],
        resend_period: float = _DEFAULTS['resend_period'],
        run_id: str = '',
    ):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        if safe_action not in SAFE_ACTIONS:
            raise ValueError(
                f'safe_action must be one of {", ".join(SAFE_ACTIONS)}, got {safe_action!r}')
        self.scenario = scenario
        self.plant = scenario.make_plant()
        self.gate = CommandGate(limits, run_id)
        self.mode = mode
        self.command_timeout = command_timeout
        self.safe_action = safe_action
        self.lockstep_timeout = lockstep_timeout
        self.resend_period = resend_period
        #: the command the plant stepped under last (its actuator's input; free running holds it)
        self.held_torque = np.zeros(3)
        self.pending_torque = None  #: free running: the newest admitted command, not yet applied
        self.watchdog_active = False
        #: the state time [ns] at which the safe action was last taken up
        self.watchdog_since_ns = None
        self.hold_position = None  #: the ``hold`` action's position, taken when the watchdog acts
        self.done = False
        self.failure = None
        self.last_progress = None  #: wall time [s] of the start or of the last step

    @property
    def time_ns(self) -> int:
        """Return the current state's simulation time [ns]."""
        return self.plant.time_ns

    def start(self, now: float) -> None:
        """Record that the initial state is published at wall time ``now`` [s]."""
        self.last_progress = now

    def offer(self, now: float, stamp: int, names, effort, run_id: str = '') -> CommandOutcome:
        """
        Offer a command of run ``run_id`` answering the state stamped ``stamp`` [ns].

        The command arrived at wall time ``now`` [s]. A ``conflicting`` one (another controller
        answers this run) ends the run with a failure.
        """
        if self.done:
            return CommandOutcome(False, None)
        max_age = 0 if self.mode == 'lockstep' else round(self.command_timeout * 1e9)
        torque, reason = self.gate.admit(
            self.plant.time_ns, stamp, names, effort, max_age, run_id
        )
        if reason == 'conflicting':
            self.fail(
                f'two controllers answer run {run_id!r}: the commands for the state at '
                f't = {stamp / 1e9:g} s differ (give each run its own run_id)'
            )
        if reason is not None:
            return CommandOutcome(False, reason)
        if self.mode == 'lockstep':
            return CommandOutcome(self.advance(now, torque), None)
        self.pending_torque = torque
        return CommandOutcome(False, None)

    def on_timer(self, now: float) -> bool:
        """
        Handle the wall timer firing at ``now`` [s].

        Returns True when a state is to be published (again).
        """
        if self.done:
            return False
        if self.mode == 'lockstep':
            waited = now - self.last_progress
            if waited > self.lockstep_timeout:
                refused = ', '.join(
                    f'{count} {reason}' for reason, count in sorted(self.gate.refused.items())
                )
                self.fail(
                    f'no command answered the state at t = {self.plant.time_ns / 1e9:g} s within '
                    f'{self.lockstep_timeout:g} s (lockstep_timeout); commands refused in the '
                    f'run: {refused or "none"}'
                )
                return False
            return waited >= self.resend_period
        return self.advance(now, self.free_running_torque())

    def free_running_torque(self) -> np.ndarray:
        """
        Return the newest admitted command, else the held torque, else the watchdog's safe action.

        The safe action applies once the newest admitted command is too old.
        """
        if self.pending_torque is not None:
            torque, self.pending_torque = self.pending_torque, None
            self.watchdog_active = False
            return torque
        if self.plant.time_ns - (self.gate.last_admitted_stamp or 0) > self.command_timeout * 1e9:
            if not self.watchdog_active:
                self.watchdog_active, self.watchdog_since_ns = True, self.plant.time_ns
                self.hold_position = self.plant.q
            return self.safe_torque()
        return self.held_torque

    def safe_torque(self) -> np.ndarray:
        """Return the torque of ``safe_action`` for the current state."""
        nominal = self.scenario.nominal
        if self.safe_action == 'hold':
            return hold_torque(nominal, self.hold_position, self.plant.q, self.plant.dq)
        return gravity_vector(nominal) if self.safe_action == 'gravity' else np.zeros(3)

    def advance(self, now: float, torque) -> bool:
        """
        Apply ``torque`` over one period.

        Returns True when the new state (or the last, on a failure) is to be published. The
        command answering the last tick's state ends the run instead.
        """
        if self.plant.tick >= self.scenario.num_ticks:
            self.done = True
            return False
        before = self.plant.tick
        try:
            self.gate.step(self.plant, torque)
            self.last_progress = now
        except RunFailed as error:
            self.fail(str(error))
        if self.plant.tick > before:  # stepped, even when the state it reached ends the run
            self.held_torque = torque
        return True

    def fail(self, failure: str) -> None:
        """End the run with ``failure``."""
        self.done, self.failure = True, failure
