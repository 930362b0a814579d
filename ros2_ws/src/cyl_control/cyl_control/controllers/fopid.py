"""
FOPID (PI^lambda D^mu) baseline: tau = kp e + ki D^-lambda e + kd D^mu e per joint, e = q_d - q.

Fractional operators are Grünwald–Letnikov on the error sampled at the control period
(``cyl_control.fractional``), first order in the step, with a configurable memory length (default:
the whole run). No model terms.

``gl_form``: ``fast`` (default) sums the newest samples exactly and the older ones through fitted
exponentials, both operators in one, O(1) per tick in the memory length, within
``FastGrunwaldLetnikov.bound`` (about 1e-12 of the weights' total) of ``exact``, the plain
O(memory) sums kept as the reference. An integral order lambda >= 1 is always summed exactly.

``derivative_form``: ``riemann_liouville`` (default) applies GL to e itself, as GL is defined and
as the paper's series is computed; an initial error then gives a derivative kick (kd h^-mu e(0) at
t = 0). ``caputo`` applies it to e - e(0) (and - t de(0) for mu > 1): a constant error has a zero
derivative and there is no kick; with e(0) = 0 (and de(0) = 0) the two agree. The integral has one
form (the Caputo and Riemann–Liouville integrals coincide).
"""

from __future__ import annotations

from .base import Controller, controller_schema
from ..fractional import FastGrunwaldLetnikov, GrunwaldLetnikovSum, polynomial_responses


class FopidController(Controller):
    """The paper's FOPID: kp = 30, ki = 2, kd = 30, lambda = 0.5, mu = 0.35."""

    name = 'fopid'
    schema = controller_schema(name)

    def __init__(self, scenario, params):
        super().__init__(scenario, params)
        self._memory = max(1, round(params.memory / self.period)) if params.memory > 0 else None
        self._ticks = scenario.num_ticks + 1
        #: the fractional terms ki D^-lambda e + kd D^mu e
        self.fractional = self.fractional_operator(
            (-params.lambda_order, params.mu_order), (params.ki, params.kd), 3
        )
        if params.derivative_form == 'caputo':
            self._caputo_responses(2 * self._ticks)
        self.reset()

    def fractional_operator(self, orders, gains, width: int):
        """
        Return the streaming sum_i gains_i D^orders_i of a ``width``-vector error.

        ``fast`` (``FastGrunwaldLetnikov``) where it applies, else the exact sums.
        """
        memory, ticks = self._memory, self._ticks
        fast = (
            self.params.gl_form == 'fast'
            and self.params.lambda_order < 1.0
            and (memory or ticks) > 4 * FastGrunwaldLetnikov.DEFAULT_WINDOW
        )
        if fast:
            return FastGrunwaldLetnikov(orders, gains, self.period, width, memory, 2 * ticks)
        return GrunwaldLetnikovSum(orders, gains, self.period, width, memory, capacity=ticks)

    def _caputo_responses(self, count):
        """Tabulate D^mu 1 and D^mu t for ``count`` ticks (``polynomial_responses``)."""
        self._of_one, self._of_t = polynomial_responses(
            self.params.mu_order, self.period, count, self._memory
        )

    def reset(self) -> None:
        self.fractional.reset()
        self._tick = 0
        self._initial = None  # (e, de) at the first call, for the Caputo form

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        gains = self.params
        error = q_d - q
        tau = gains.kp * error + self.fractional.update(error)
        if gains.derivative_form == 'caputo':
            if self._initial is None:
                self._initial = (error, dq_d - dq if gains.mu_order > 1.0 else 0.0 * error)
            error0, rate0 = self._initial
            if self._tick == len(self._of_one):
                self._caputo_responses(2 * self._tick)
            k = self._tick
            tau -= gains.kd * (self._of_one[k] * error0 + self._of_t[k] * rate0)
        self._tick += 1
        return tau
