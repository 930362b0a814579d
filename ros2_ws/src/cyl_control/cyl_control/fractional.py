"""
Grünwald–Letnikov fractional derivative and integral on a uniformly sampled signal.

D^alpha x(t_k) ~= h^-alpha * sum_{j=0}^{m} w_j x(t_{k-j}),  w_0 = 1,  w_j = w_{j-1} (1 - (alpha +
1) / j), with m = k (whole history) or m = min(k, memory - 1) (short memory). alpha < 0 is a
fractional integral of order -alpha. The approximation is first order in the step h; the signal is
taken as starting at t_0 = 0.
"""

from __future__ import annotations

import numpy as np


def grunwald_letnikov_weights(alpha: float, count: int) -> np.ndarray:
    """Return the first ``count`` GL binomial weights (-1)^j binom(alpha, j)."""
    weights = np.empty(count)
    weights[0] = 1.0
    for j in range(1, count):
        weights[j] = weights[j - 1] * (1.0 - (alpha + 1.0) / j)
    return weights


class GrunwaldLetnikov:
    """
    Streaming D^alpha of a vector signal sampled every ``step`` seconds.

    ``update(x_k)`` returns D^alpha x(t_k).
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
