"""
Grünwald–Letnikov fractional derivative and integral on a uniformly sampled signal.

D^alpha x(t_k) ~= h^-alpha * sum_{j=0}^{m} w_j x(t_{k-j}),  w_0 = 1,  w_j = w_{j-1} (1 - (alpha +
1) / j), with m = k (whole history) or m = min(k, memory - 1) (short memory). alpha < 0 is a
fractional integral of order -alpha. The approximation is first order in the step h; the signal is
taken as starting at t_0 = 0.

Two streaming forms compute that sum:

- ``GrunwaldLetnikov``, the exact sum: O(m) per sample. It is the reference
  (``GrunwaldLetnikovSum`` for a weighted sum of orders on one signal).
- ``FastGrunwaldLetnikov`` (of one order or a weighted sum of orders on one signal): the newest
  ``window`` samples exactly, the older ones through a sum of exponentials fitted to the weights,
  each exponential a recursive state: O(window + terms) per sample whatever the memory. Its
  difference from the exact sum is at most ``h^-alpha * weight_error * max|x|`` over the samples
  in memory (``bound``), with ``weight_error = sum_j |w_j - sum_i c_i exp(-s_i j)|`` computed over
  the whole memory when the operator is built; for the FOPID's orders it is about 1e-12 of the
  weights' total.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: step of the trapezoidal rule in u = ln s for the exponential fit (relative weight error ~1e-12)
QUADRATURE_STEP = 0.3
#: exponentials slower than this, over the memory (s * memory), are merged into one
MERGE_BELOW = 1e-5


def grunwald_letnikov_weights(alpha: float, count: int) -> np.ndarray:
    """Return the first ``count`` GL binomial weights (-1)^j binom(alpha, j)."""
    factors = 1.0 - (alpha + 1.0) / np.arange(1, max(count, 1))
    return np.concatenate(([1.0], np.cumprod(factors)))[:count]


def exponential_fit(alpha: float, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return rates s_i and coefficients c_i with w_j ~= sum_i c_i exp(-s_i j) for first <= j < last.

    From w_j = -sin(pi alpha) / pi * integral_0^inf exp(-s j) exp(alpha s) (1 - exp(-s))^alpha ds
    (Euler's Beta integral, alpha > -1, j > alpha), by the trapezoidal rule in u = ln s, which
    converges geometrically in the step; the exponentials too slow to change over the memory are
    merged into one (their mean rate). ``weight_error`` measures the fit.
    """
    if not (alpha > -1.0 and first > alpha):
        raise ValueError(f'no exponential fit of GL weights for order {alpha} from j = {first}')
    u_high = math.log(40.0 / first)  # exp(-s j) < 5e-18 beyond, for every j >= first
    u_low = math.log(1e-12 ** (1.0 / (1.0 + alpha)) / last)  # the mass below is < 1e-12
    s = np.exp(np.arange(u_high, u_low, -QUADRATURE_STEP)[::-1])
    c = -math.sin(math.pi * alpha) / math.pi * QUADRATURE_STEP * s * np.exp(alpha * s)
    c *= (-np.expm1(-s)) ** alpha
    slow = s * last < MERGE_BELOW
    if slow.any() and c[slow].sum() != 0.0:
        merged_rate = (c[slow] * s[slow]).sum() / c[slow].sum()
        s = np.concatenate(([merged_rate], s[~slow]))
        c = np.concatenate(([c[slow].sum()], c[~slow]))
    return s, c


def weight_error(alpha: float, first: int, last: int, rates, coefficients) -> float:
    """Return sum_{first <= j < last} |w_j - sum_i c_i exp(-s_i j)|, the fit's l1 error."""
    weights = grunwald_letnikov_weights(alpha, last)
    total = 0.0
    for start in range(first, last, 1 << 16):
        lags = np.arange(start, min(start + (1 << 16), last))
        fitted = np.exp(-np.outer(lags, rates)) @ coefficients
        total += float(np.abs(fitted - weights[lags]).sum())
    return total


@functools.lru_cache(maxsize=64)
def fitted_weights(alpha: float, window: int, horizon: int) -> tuple:
    """
    Return (rates, coefficients, l1 error) of ``exponential_fit`` for lags [window, horizon).

    Computed once per (alpha, window, horizon) in a process: every FOPID of one set of orders
    and run length shares it (a batch builds one per instance). The arrays are read-only.
    """
    rates, coefficients = exponential_fit(alpha, window, horizon)
    error = weight_error(alpha, window, horizon, rates, coefficients)
    for array in (rates, coefficients):
        array.setflags(write=False)
    return rates, coefficients, error


class GrunwaldLetnikov:
    """
    Streaming D^alpha of a vector signal sampled every ``step`` seconds, the exact GL sum.

    ``update(x_k)`` returns D^alpha x(t_k). With the whole history kept (``memory`` None) it holds
    ``capacity`` samples, doubled whenever they are used up.
    """

    def __init__(
        self,
        alpha: float,
        step: float,
        width: int,
        memory: int | None = None,
        capacity: int = 1024,
    ):
        if memory is not None and memory < 1:
            raise ValueError(f'GL memory length must be at least one sample, got {memory!r}')
        self.alpha, self.step, self.memory = float(alpha), float(step), memory
        self.scale = step**-alpha
        self._width = width
        self._weights = grunwald_letnikov_weights(self.alpha, memory or capacity)
        self._history = np.empty((memory or capacity, width))
        self.reset()

    def reset(self) -> None:
        self._count = 0

    def _grow(self) -> None:
        size = 2 * len(self._history)
        self._weights = grunwald_letnikov_weights(self.alpha, size)
        history = np.empty((size, self._width))
        history[: self._count] = self._history[: self._count]
        self._history = history

    def update(self, sample) -> np.ndarray:
        """Push x(t_k) and return D^alpha x(t_k)."""
        if self.memory is None:
            if self._count == len(self._history):
                self._grow()
            self._history[self._count] = sample
            self._count += 1
            used = self._count
            newest_first = self._history[used - 1::-1]
        else:
            # ring buffer of the last `memory` samples; slot k % memory holds x_k
            slot = self._count % self.memory
            self._history[slot] = sample
            self._count += 1
            used = min(self._count, self.memory)
            order = (slot - np.arange(used)) % self.memory
            newest_first = self._history[order]
        return self.scale * (self._weights[:used] @ newest_first)


class GrunwaldLetnikovSum:
    """
    Streaming sum_i g_i D^alpha_i of one signal from exact sums (``GrunwaldLetnikov``).

    The reference of ``FastGrunwaldLetnikov``, with its interface: ``orders``, ``gains``,
    ``update`` and ``reset``.
    """

    def __init__(
        self, orders, gains, step: float, width: int, memory: int | None = None,
        capacity: int = 1024,
    ):
        self.orders, self.gains = tuple(map(float, orders)), tuple(map(float, gains))
        self._operators = [GrunwaldLetnikov(a, step, width, memory, capacity)
                           for a in self.orders]

    def reset(self) -> None:
        for operator in self._operators:
            operator.reset()

    def update(self, sample) -> np.ndarray:
        """Push x(t_k) and return sum_i g_i D^alpha_i x(t_k)."""
        return sum(g * op.update(sample) for g, op in zip(self.gains, self._operators))


class FastGrunwaldLetnikov:
    """
    Streaming sum_i g_i D^alpha_i of one signal, fast: exact recent samples, exponentials beyond.

    The newest ``window`` samples are summed exactly, older ones through a sum of exponentials.

    ``orders`` and ``gains`` give alpha_i and g_i (one order: a single D^alpha). ``memory`` is the
    number of samples summed (None: the whole history). The fit is made for lags below
    ``memory``, or below ``horizon`` samples when the whole history is kept: beyond the horizon
    the fit is extrapolated and ``bound`` does not hold. Every alpha_i must be above -1
    (fractional integrals of order below 1).
    """

    DEFAULT_WINDOW = 16  #: samples summed exactly

    def __init__(
        self,
        orders,
        gains,
        step: float,
        width: int,
        memory: int | None = None,
        horizon: int | None = None,
        window: int = DEFAULT_WINDOW,
    ):
        if memory is not None and memory <= window:
            raise ValueError(f'fast GL memory must exceed its window of {window}, got {memory}')
        if memory is None and horizon is None:
            raise ValueError('fast GL with the whole history needs a horizon (samples)')
        self.orders, self.gains = tuple(map(float, orders)), tuple(map(float, gains))
        self.step, self.memory, self.window = float(step), memory, window
        self.horizon = memory or max(horizon, window + 1)
        newest_first, rates, coefficients = np.zeros(window), [], []
        #: per order, the sum over the fitted lags of |w_j - fitted w_j| (see ``bound``)
        self.weight_errors = []
        for alpha, gain in zip(self.orders, self.gains):
            scale = gain * step**-alpha
            newest_first += scale * grunwald_letnikov_weights(alpha, window)
            fitted_rates, fitted, error = fitted_weights(alpha, window, self.horizon)
            self.weight_errors.append(error)
            rates.append(fitted_rates)
            coefficients.append(scale * fitted)
        self._newest_last = newest_first[::-1].copy()
        self._coefficients = np.concatenate(coefficients)
        decay = np.exp(-np.concatenate(rates))
        self._decay = decay[:, None]
        # columns: the weight of x_{k-window} entering the tail, of x_{k-memory} leaving it
        self._transfer = np.stack([decay**window, -(decay ** (memory or 0)) * bool(memory)], 1)
        self._width = width
        self.reset()

    def reset(self) -> None:
        self._count = 0
        self._recent = np.zeros((2 * self.window, self._width))  # each sample at s and s + window
        self._tail = np.zeros((len(self._coefficients), self._width))
        self._history = np.zeros((self.memory, self._width)) if self.memory else None
        self._moving = np.zeros((2, self._width))

    def bound(self, max_abs: float) -> float:
        """Return the largest difference from the exact sums for samples bounded by ``max_abs``."""
        scales = (abs(g) * self.step**-a for a, g in zip(self.orders, self.gains))
        return sum(s * e for s, e in zip(scales, self.weight_errors)) * max_abs

    def update(self, sample) -> np.ndarray:
        """Push x(t_k) and return sum_i g_i D^alpha_i x(t_k)."""
        slot = self._count % self.window
        moving = self._moving
        moving[0] = self._recent[slot]  # x_{k-window}, entering the tail
        if self._history is not None:
            oldest = self._count % self.memory
            moving[1] = self._history[oldest]  # x_{k-memory}, leaving it
            self._history[oldest] = sample
        tail = self._tail
        tail *= self._decay
        tail += self._transfer @ moving
        self._recent[slot] = sample
        self._recent[slot + self.window] = sample
        self._count += 1
        recent = self._recent[slot + 1: slot + self.window + 1]  # oldest to newest
        return self._newest_last @ recent + self._coefficients @ tail


def polynomial_responses(alpha: float, step: float, count: int, memory: int | None = None):
    """
    Return the exact GL D^alpha of x = 1 and of x = t at t_k = k step, k < count, as two arrays.

    D^alpha 1 (t_k) = h^-alpha sum_{j<=m} w_j and D^alpha t (t_k) = h^-alpha sum_{j<=m} w_j (k - j)
    h with m = min(k, memory - 1); by linearity they turn a GL of e into one of e - e(0) - t de(0)
    (the Caputo form) without a second operator.
    """
    used = min(count, memory or count)
    weights = grunwald_letnikov_weights(alpha, used)
    sum_w, sum_jw = np.cumsum(weights), np.cumsum(np.arange(used) * weights)
    k = np.arange(count)
    last = np.minimum(k, used - 1)
    scale = step**-alpha
    return scale * sum_w[last], scale * step * (k * sum_w[last] - sum_jw[last])
