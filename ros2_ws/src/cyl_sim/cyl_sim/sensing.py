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
The offline engine, the batch engine and the controller node all measure through ``Sensor`` (a
batch whose instances differ in these keys through ``StackedSensor``, the same numbers per
instance).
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
            self.noise = _draws(seed, ticks) * np.array(noise_std, dtype=float)[None]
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


class StackedSensor:
    """
    The sensors of a batch's instances, each with its own ``sensor`` keys: ``measure`` on (3, B).

    Instance b measures as ``Sensor`` of its keys would: the standard normal draws of its noise
    seed times its standard deviations (0 without noise), quantised at its resolutions (0 without
    quantisation).
    """

    def __init__(self, configs: list, index, ticks: int):
        index = np.asarray(index)
        seeds = sorted({int(c['noise']['seed']) for c in configs if c['noise']['enabled']})
        self.draws = self.std = None
        if seeds:  # (N+1, 2, 3, S) draws of the distinct seeds, (2, 3, B) deviations
            self.draws = np.stack([_draws(seed, ticks) for seed in seeds], axis=-1)
            self.seed = np.array([seeds.index(int(c['noise']['seed'])) if c['noise']['enabled']
                                  else 0 for c in configs])[index]
            self.std = np.stack([
                np.array([c['noise']['position_std'], c['noise']['velocity_std']], dtype=float)
                if c['noise']['enabled'] else np.zeros((2, 3)) for c in configs
            ], axis=-1)[..., index]
        quantised = [c['quantization'] for c in configs]
        self.steps = None if not any(q['enabled'] for q in quantised) else np.stack([
            np.array([q['position'], q['velocity']], dtype=float) if q['enabled']
            else np.zeros((2, 3)) for q in quantised
        ], axis=-1)[..., index]  # (2, 3, B); a resolution of 0 leaves the value unquantised

    def measure(self, tick: int, q, dq):
        """Return (q_m, dq_m), (3, B) arrays, measured at tick ``tick`` of the true (q, dq)."""
        if self.draws is not None:
            noise = self.draws[tick][..., self.seed] * self.std
            q, dq = q + noise[0], dq + noise[1]
        if self.steps is not None:
            q, dq = _quantised(q, self.steps[0]), _quantised(dq, self.steps[1])
        return q, dq


def _draws(seed: int, ticks: int) -> np.ndarray:
    """Return the (N+1, 2, 3) standard normal draws of ``seed`` for ticks 0..N (q and dq rows)."""
    return np.random.default_rng(seed).standard_normal((ticks + 1, 2, 3))


def _quantised(values: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Return r round(x / r) per joint, x itself where the resolution r is 0."""
    safe = np.where(step > 0.0, step, 1.0)
    return np.where(step > 0.0, safe * np.round(values / safe), values)


def stacked_sensor(configs: list, index, ticks: int):
    """
    Return the sensor of a batch: ``Sensor`` when every instance has the same ``sensor`` keys.

    ``configs`` are the distinct ``sensor`` mappings, ``index`` (B,) the one of each instance.
    """
    if len(configs) == 1:
        return sensor_of(configs[0], ticks)
    return StackedSensor(configs, index, ticks)


def sensor_of(config: dict, ticks: int) -> Sensor:
    """Return the ``Sensor`` of a resolved scenario mapping's ``sensor`` keys for N = ``ticks``."""
    noise, quantization = config['noise'], config['quantization']
    return Sensor(
        ticks,
        int(noise['seed']),
        (noise['position_std'], noise['velocity_std']) if noise['enabled'] else None,
        (quantization['position'], quantization['velocity']) if quantization['enabled'] else None,
    )
