"""The memory needs ``cyl_control.budget`` announces are at least the traced peaks."""

import tracemalloc

from cyl_control import budget
from cyl_control.batch import Instance, run_batch
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_sim.scenario import load_scenario


def traced_peak(work) -> int:
    """Return the peak traced memory of ``work()`` [bytes]."""
    tracemalloc.start()
    try:
        work()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_sweep_s_instances_stay_within_their_announced_bytes():
    scenario = load_scenario({'duration': 0.1})
    for mode in ('linear', 'sign'):
        instances = [Instance(0.6 + 0.6 * i / 2048, 'robust', {'mode': mode}) for i in range(2048)]
        peak = traced_peak(lambda: run_batch(scenario, instances))
        assert 0.5 * budget.BATCH_BYTES_PER_INSTANCE < peak / len(instances)
        assert peak / len(instances) < budget.BATCH_BYTES_PER_INSTANCE, mode


def test_an_offline_run_stays_within_its_announced_bytes():
    scenario = load_scenario({'duration': 2.0})
    runs = [('robust', {}), ('fopid', {'gl_form': 'exact'}), ('adaptive_optimal', {})]
    for name, params in runs:
        controller = make_controller(name, scenario, **params)
        peak = traced_peak(lambda: run_offline(scenario, controller))
        assert peak < budget.OFFLINE_BYTES_PER_TICK * (scenario.num_ticks + 1), name
