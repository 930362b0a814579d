"""
The sensor model: what a controller measures of the plant's state, ROS-free.

At tick k (t_k = k h) the controller receives, in place of the true (q_k, dq_k),

    q_m = Q_p(q_k + sigma_p n_k),   dq_m = Q_v(dq_k + sigma_v w_k)

with n_k, w_k independent standard normal 3-vectors (numpy ``default_rng(seed)``, drawn for every
tick of the run at once, so tick k's noise is the same whoever asks and however often) and
Q_r(x) = r round(x / r) the quantiser of resolution r per joint (an encoder's step; r = 0 leaves
that joint unquantised). Noise is added before quantisation: the encoder reads the noisy position.
Both are off by default (scenario keys ``sensor.noise`` and ``sensor.quantization``); the plant,
/joint_states and the record keep the true state, so the metrics measure the true tracking error.
The offline engine, the batch engine and the controller node all measure through ``Sensor``.
"""

from __future__ import annotations

import numpy as np


class Sensor:
    """
    Measurement noise and quantisation of q and dq per joint (module docstring).

    ``noise_std``: (sigma_p, sigma_v), per-joint standard deviations of q [rad, m, m] and dq
    [rad/s, m/s, m/s] (None: no noise); ``resolution``: (r_p, r_v), per-joint resolutions of q and
    dq (None: no quantisation); ``ticks``: the run's N (noise is drawn for k = 0..N).
    """

    def __init__(self, ticks: int, seed: int = 0, noise_std=None, resolution=None):
        self.noise = None
        if noise_std is not None:
            draws = np.random.default_rng(seed).standard_normal((ticks + 1, 2, 3))
            self.noise = draws * np.array(noise_std, dtype=float)[None]
        self.steps = None if resolution is None else np.array(resolution, dtype=float)

    @property
    def ideal(self) -> bool:
        """Return True when the controller measures the true state."""
        return self.noise is None and self.steps is None

    def measure(self, tick: int, q, dq):
        """
        Return (q_m, dq_m) measured at tick ``tick`` of the true (q, dq).

        q and dq are (3,) arrays, or (3, B) arrays of a batch (every instance the same noise).
        """
        if self.ideal:
            return q, dq
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        column = (slice(None),) + (None,) * (q.ndim - 1)  # (3,) or (3, 1): broadcast over B
        if self.noise is not None:
            q, dq = q + self.noise[tick, 0][column], dq + self.noise[tick, 1][column]
        if self.steps is not None:
            q, dq = (_quantised(x, step[column]) for x, step in zip((q, dq), self.steps))
        return q, dq


def _quantised(values: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Return r round(x / r) per joint, x itself where the resolution r is 0."""
    safe = np.where(step > 0.0, step, 1.0)
    return np.where(step > 0.0, safe * np.round(values / safe), values)


def sensor_of(config: dict, ticks: int) -> Sensor:
    """Return the ``Sensor`` of a resolved scenario mapping's ``sensor`` keys for N = ``ticks``."""
    noise, quantization = config['noise'], config['quantization']
    return Sensor(
        ticks,
        int(noise['seed']),
        (noise['position_std'], noise['velocity_std']) if noise['enabled'] else None,
        (quantization['position'], quantization['velocity']) if quantization['enabled'] else None,
    )
