"""
Error-norm and torque metrics of one run, from samples at every control tick k = 0..N.

Integrals (iae, ise, itae) use the trapezoidal rule over the tick times. The error norm ||e||
mixes units as the paper's does: e1 in rad, e2 and e3 in m. ``rms_torque`` and ``peak_torque`` are
of the commanded torque at every tick; ``rms_torque_applied``, ``peak_torque_applied`` and
``saturation_fraction`` of the torque the plant applied over each of the N periods (None when the
record has no applied torque; ``saturation_fraction`` also when there is no actuator limit): the
fraction of periods in which joint i's applied torque was at its limit.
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
    'rms_torque_applied',
    'peak_torque_applied',
    'saturation_fraction',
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


def applied_metrics(applied, torque_limit=None) -> dict:
    """
    Return rms_torque_applied, peak_torque_applied, saturation_fraction per joint.

    ``applied`` (N+1, 3): the torque applied over the period ending at each tick (its row 0, before
    any period, is left out); ``torque_limit``: the per-joint actuator limit, or None.
    """
    if applied is None:
        return dict.fromkeys(('rms_torque_applied', 'peak_torque_applied', 'saturation_fraction'))
    periods = np.asarray(applied, dtype=float)[1:]
    magnitude = np.abs(periods)
    return {
        'rms_torque_applied': np.sqrt(np.mean(periods**2, axis=0)).tolist(),
        'peak_torque_applied': np.max(magnitude, axis=0).tolist(),
        'saturation_fraction': None
        if torque_limit is None
        else np.mean(magnitude >= np.asarray(torque_limit, dtype=float), axis=0).tolist(),
    }


def compute_metrics(time, error, torque, applied=None, torque_limit=None) -> dict:
    """
    Return the metrics of METRIC_KEYS for tick times, errors and torques.

    The tick times are (N+1,) [s], the errors e = q_d - q (N+1, 3), the commanded torques (N+1, 3)
    and, optional, the applied torques (N+1, 3) and the actuator's limit (``applied_metrics``).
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
    } | applied_metrics(applied, torque_limit)
