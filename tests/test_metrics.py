"""Metric definitions on signals with known answers."""

from cyl_control.metrics import compute_metrics, METRIC_KEYS, settling_time
import numpy as np
import pytest


def test_metrics_of_a_decaying_error():
    time = np.linspace(0.0, 2.0, 2001)
    error = np.stack([np.exp(-5 * time), np.zeros_like(time), np.zeros_like(time)], axis=1)
    torque = np.stack(
        [np.ones_like(time), -2 * np.ones_like(time), np.where(time < 1, 0.0, 3.0)], axis=1
    )
    m = compute_metrics(time, error, torque)
    assert set(m) == set(METRIC_KEYS)
    assert m['iae'] == pytest.approx((1 - np.exp(-10)) / 5, rel=1e-5)
    assert m['ise'] == pytest.approx((1 - np.exp(-20)) / 10, rel=1e-4)
    assert m['itae'] == pytest.approx(1 / 25 - np.exp(-10) * (2 / 5 + 1 / 25), rel=1e-4)
    assert m['rms_error'] == pytest.approx(np.sqrt(np.mean(np.exp(-10 * time))))
    assert m['max_abs_error'] == [1.0, 0.0, 0.0]
    assert m['final_error_norm'] == pytest.approx(np.exp(-10))
    assert m['settling_time'] == pytest.approx(np.log(100) / 5, abs=1e-3)
    assert m['rms_torque'] == pytest.approx([1.0, 2.0, np.sqrt(9 * 1001 / 2001)])
    assert m['peak_torque'] == [1.0, 2.0, 3.0]
    assert m['torque_total_variation'] == pytest.approx(3.0)


def test_settling_time_edge_cases():
    time = np.arange(5.0)
    assert settling_time(time, np.array([0.001] * 5)) == 0.0
    assert settling_time(time, np.array([1, 0, 1, 0, 0.5])) is None
    assert settling_time(time, np.array([1, 0, 1, 0, 0.0])) == 3.0


def test_mismatched_samples_are_refused():
    with pytest.raises(ValueError, match='matching samples'):
        compute_metrics(np.arange(3.0), np.zeros((3, 3)), np.zeros((2, 3)))
