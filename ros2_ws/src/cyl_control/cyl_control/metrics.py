"""
Error-norm and torque metrics of one run, from samples at every control tick k = 0..N.

Integrals (iae, ise, itae) use the trapezoidal rule over the tick times.
"""

from __future__ import annotations

import numpy as np


SETTLING_THRESHOLD = (
    0.01  #: ||e|| bound for ``settling_time`` [rad / m, mixed as the paper's error norms]
)

METRIC_KEYS = (
    'rms_error',
    'iae',
    'ise',
    'itae',
    'max_abs_error',
    'final_error_norm',
    'settling_time',
    'rms_torque',
    'peak_torque',
    'torque_total_variation',
)


def _trapezoid(values: np.ndarray, time: np.ndarray) -> float:
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(time)))


def settling_time(time: np.ndarray, error_norm: np.ndarray, threshold: float = SETTLING_THRESHOLD):
    """
    Return the first t_k after which ||e|| stays below ``threshold`` up to the end.

    Return None if it never does.
    """
    above = np.flatnonzero(error_norm >= threshold)
    if above.size == 0:
        return float(time[0])
    if above[-1] == len(time) - 1:
        return None
    return float(time[above[-1] + 1])


def compute_metrics(time, error, torque) -> dict:
    """
    Return the metrics of METRIC_KEYS for tick times, errors and torques.

    The tick times are (N+1,) [s], the errors e = q_d - q (N+1, 3) and the torques (N+1, 3).
    """
    time, error, torque = (np.asarray(a, dtype=float) for a in (time, error, torque))
    if (
        time.ndim != 1
        or error.shape != (len(time), 3)
        or torque.shape != (len(time), 3)
        or len(time) < 2
    ):
        raise ValueError(
            'metrics need matching samples: time (N+1,), error and torque (N+1, 3); got '
            f'{time.shape}, {error.shape}, {torque.shape}'
        )
    error_norm = np.linalg.norm(error, axis=1)
    return {
        'rms_error': float(np.sqrt(np.mean(error_norm**2))),
        'iae': _trapezoid(error_norm, time),
        'ise': _trapezoid(error_norm**2, time),
        'itae': _trapezoid(time * error_norm, time),
        'max_abs_error': np.max(np.abs(error), axis=0).tolist(),
        'final_error_norm': float(error_norm[-1]),
        'settling_time': settling_time(time, error_norm),
        'rms_torque': np.sqrt(np.mean(torque**2, axis=0)).tolist(),
        'peak_torque': np.max(np.abs(torque), axis=0).tolist(),
        'torque_total_variation': float(np.sum(np.abs(np.diff(torque, axis=0)))),
    }
