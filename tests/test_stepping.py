"""
Tests of the plant's stepping policy and the controller's desired buffer, without ROS.

Exact effects of each input.
"""

import math

from conftest import short
from cyl_control.controllers import make_controller
from cyl_control.desired_buffer import DesiredBuffer
from cyl_sim.model import gravity_vector
from cyl_sim.safety import REFUSAL_REASONS, SafetyLimits
from cyl_sim.scenario import load_scenario
from cyl_sim.stepping import hold_torque, PlantStepper
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest


NAMES = ['joint1', 'joint2', 'joint3']
SHORT_PAPER = short(load_scenario('paper'), 0.02)  # 20 ticks
effort_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-50, max_value=50),
)
commands = st.tuples(
    st.sampled_from(['current', 'past', 'future', 'previous']),
    st.one_of(
        st.permutations(NAMES), st.lists(st.sampled_from(NAMES + ['elbow', '']), max_size=4)
    ),
    st.lists(effort_values, min_size=0, max_size=5),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(commands, min_size=1, max_size=40))
def test_fuzzed_commands_step_exactly_when_valid_and_keep_the_state_finite(batch):
    stepper = PlantStepper(SHORT_PAPER)
    stepper.start(0.0)
    for when, names, effort in batch:
        now, period = stepper.time_ns, stepper.scenario.period_ns
        stamp = {
            'current': now,
            'past': now - 3 * period,
            'future': now + period,
            'previous': now - period,
        }[when]
        before, ended = stepper.plant.tick, stepper.done
        publish, refusal = stepper.offer(1.0, stamp, names, effort)
        if ended:  # a run that ended takes nothing more
            assert (publish, refusal) == (False, None) and stepper.plant.tick == before
            continue
        valid = (
            when == 'current'
            and sorted(names) == NAMES
            and len(effort) == 3
            and all(math.isfinite(v) for v in effort)
        )
        # a well-formed answer to the state just stepped from, with other efforts, ends the run
        assert (refusal == 'conflicting') == (stepper.done and not valid)
        assert np.isfinite(stepper.plant.q).all() and np.isfinite(stepper.plant.dq).all()
        assert stepper.plant.tick == before + (1 if valid and not stepper.done else 0)
        assert (refusal is None) == valid and publish == (valid and not stepper.done)
        assert refusal is None or refusal in REFUSAL_REASONS


def test_each_refusal_reason_is_counted_and_reordered_names_are_mapped():
    stepper = PlantStepper(SHORT_PAPER)
    period = stepper.scenario.period_ns
    cases = [
        ((0, NAMES, [1, 2, float('nan')]), 'non_finite'),
        ((0, NAMES, [1, 2]), 'wrong_length'),
        ((0, ['joint1', 'joint2', 'elbow'], [1, 2, 3]), 'unknown_joints'),
        ((period, NAMES, [0, 0, 0]), 'future'),
    ]
    for (stamp, names, effort), reason in cases:
        assert stepper.offer(0.0, stamp, names, effort).refusal == reason
        assert stepper.gate.refused[reason] == 1 and stepper.plant.tick == 0
    assert stepper.offer(0.0, 0, ['joint3', 'joint2', 'joint1'], [3.0, 2.0, 1.0]) == (True, None)
    assert stepper.plant.tick == 1 and stepper.held_torque.tolist() == [1.0, 2.0, 3.0]
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0]).refusal == 'duplicate'  # a re-answer
    assert stepper.offer(0.0, -period, NAMES, [3.0, 2.0, 1.0]).refusal == 'stale'
    assert stepper.offer(period, period, NAMES, [1, 2, 3], run_id='other').refusal == 'foreign_run'
    assert stepper.plant.tick == 1 and not stepper.done


def test_a_second_controller_of_the_run_ends_it_and_another_run_is_refused():
    stepper = PlantStepper(SHORT_PAPER, run_id='run-a')
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0]).refusal == 'foreign_run'  # run id ''
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0], run_id='run-b').refusal == 'foreign_run'
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0], run_id='run-a') == (True, None)
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.5], run_id='run-a').refusal == 'conflicting'
    assert stepper.done and stepper.plant.tick == 1
    assert stepper.failure.startswith("two controllers answer run 'run-a'")
    assert dict(stepper.gate.refused) == {'foreign_run': 2, 'conflicting': 1}


def test_torque_is_clamped_and_saturation_counted():
    stepper = PlantStepper(SHORT_PAPER, SafetyLimits(torque_limit=(5.0, 5.0, 5.0)))
    stepper.offer(0.0, 0, NAMES, [100.0, -100.0, 1.0])
    assert stepper.held_torque.tolist() == [5.0, -5.0, 1.0] and stepper.gate.saturated == 1


def test_lockstep_equals_the_integrator_and_the_last_tick_command_ends_the_run():
    scenario = SHORT_PAPER
    stepper, reference = PlantStepper(scenario), scenario.make_plant()
    for tick in range(scenario.num_ticks):
        torque = [0.1 * tick, 1.0, 12.0]
        assert stepper.offer(0.0, stepper.time_ns, NAMES, torque) == (True, None)
        reference.step(np.array(torque))
        assert np.array_equal(stepper.plant.q, reference.q) and np.array_equal(
            stepper.plant.dq, reference.dq
        )
    assert not stepper.done
    assert stepper.offer(0.0, stepper.time_ns, NAMES, [0.0, 0.0, 0.0]) == (False, None)
    assert stepper.done and stepper.failure is None and stepper.plant.tick == scenario.num_ticks
    assert stepper.offer(0.0, stepper.time_ns, NAMES, [0.0, 0.0, 0.0]) == (False, None)


def test_lockstep_resends_after_resend_period_and_fails_after_lockstep_timeout():
    stepper = PlantStepper(SHORT_PAPER, resend_period=0.2, lockstep_timeout=1.0)
    stepper.start(100.0)
    assert stepper.on_timer(100.1) is False
    assert stepper.on_timer(100.25) is True and stepper.on_timer(100.9) is True
    stepper.offer(100.95, 0, NAMES, [0.0, 0.0, 0.0])  # progress restarts the clock
    assert stepper.on_timer(101.5) is True and not stepper.done
    assert stepper.on_timer(102.0) is False
    assert (
        stepper.done
        and 'no command answered the state at t = 0.001 s within 1 s' in stepper.failure
    )


def test_leaving_the_workspace_fails_the_run_and_publishes_the_last_state():
    stepper = PlantStepper(short(SHORT_PAPER, 5.0), SafetyLimits(radial_range=(0.29, 0.31)))
    while not stepper.done:
        publish, _ = stepper.offer(0.0, stepper.time_ns, NAMES, [0.0, 200.0, 11.77])
    assert publish and 'radial q2' in stepper.failure and 'left [0.29, 0.31]' in stepper.failure
    assert stepper.plant.q[1] > 0.31
    tick = stepper.plant.tick
    assert stepper.offer(0.0, stepper.time_ns, NAMES, [0.0, 0.0, 0.0]) == (False, None)
    assert stepper.plant.tick == tick


@pytest.mark.parametrize('safe_action', ['hold', 'zero', 'gravity'])
def test_free_running_applies_the_newest_command_holds_it_then_the_watchdog_acts(safe_action):
    scenario = SHORT_PAPER
    period = scenario.period_ns
    stepper = PlantStepper(
        scenario, mode='free_running', command_timeout=2 * period / 1e9, safe_action=safe_action
    )
    stepper.start(0.0)
    # applied at the next timer tick
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0]) == (False, None)
    assert stepper.on_timer(0.001) is True and stepper.held_torque.tolist() == [1.0, 2.0, 3.0]
    assert stepper.offer(0.0, 0, NAMES, [1.0, 2.0, 3.0]).refusal == 'duplicate'
    for now in (0.002, 0.003):  # held while the state answered (t = 0) is at most 2 periods old
        stepper.on_timer(now)
        assert stepper.held_torque.tolist() == [1.0, 2.0, 3.0] and not stepper.watchdog_active
    taken_over = stepper.plant.q, stepper.plant.dq
    stepper.on_timer(0.004)  # at t = 3 periods the command is older than command_timeout
    safe = {'gravity': gravity_vector(scenario.nominal), 'zero': np.zeros(3),
            'hold': hold_torque(scenario.nominal, taken_over[0], *taken_over)}[safe_action]
    assert stepper.watchdog_active and np.array_equal(stepper.held_torque, safe)
    assert stepper.watchdog_since_ns == 3 * period
    assert stepper.offer(0.0, 3 * period, NAMES, [4.0, 5.0, 6.0]).refusal is None
    stepper.on_timer(0.005)
    assert not stepper.watchdog_active and stepper.held_torque.tolist() == [4.0, 5.0, 6.0]


def point(value):
    return (np.full(3, value), np.zeros(3), np.zeros(3))


def test_desired_buffer_exact_then_tolerated_then_none_and_prunes_older_points():
    buffer = DesiredBuffer(tolerance_ns=10)
    for stamp in (0, 5, 10, 20):
        buffer.add(stamp, *point(stamp))
    assert buffer.covers(0) and not buffer.covers(1)
    assert buffer.at(10)[0][0] == 10 and len(buffer) == 3  # 0 dropped, 5 kept as latest earlier
    assert buffer.at(18)[0][0] == 10 and len(buffer) == 2  # 10 is 8 ns older: used
    assert buffer.at(20)[0][0] == 20
    assert buffer.at(31) is None and len(buffer) == 1  # 20 is 11 ns older: not used


def test_hold_keeps_the_paper_robot_near_where_its_controller_stopped():
    """Lose the controller for 9 s of a 10 s paper run: the hold action keeps the robot still."""
    scenario = load_scenario('paper')
    stepper = PlantStepper(scenario, mode='free_running', command_timeout=0.05)
    stepper.start(0.0)
    controller = make_controller('robust', scenario)
    for _ in range(1000):              # one second of tracking, then the controller is gone
        q_d, dq_d, ddq_d = scenario.trajectory.sample(stepper.time_ns / 1e9)
        torque = controller.compute(stepper.time_ns / 1e9, stepper.plant.q, stepper.plant.dq, q_d,
                                    dq_d, ddq_d)
        stepper.offer(0.0, stepper.time_ns, NAMES, torque.tolist())
        stepper.on_timer(0.0)
    lost_at = stepper.plant.q
    while not stepper.done:
        stepper.on_timer(0.0)
    assert stepper.failure is None and stepper.watchdog_active
    assert np.abs(stepper.plant.q - stepper.hold_position).max() < 0.05
    # the robot moved on under the last command for command_timeout (50 ms at |dq| < 0.5)
    assert np.abs(stepper.hold_position - lost_at).max() < 0.025
